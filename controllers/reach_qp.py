"""QP closed-loop IK of the reach: grip point to a goal, thumb axis along the object's axis,
a distance margin to the human's hand as a hard constraint.

One velocity QP per call, in base-frame axes (Pinocchio ``LOCAL_WORLD_ALIGNED`` Jacobians
at the grip frame), made of the shared tasks and limits over the one
:meth:`QPSolver.solve`::

    min_dq  ||J_p dq - v_p||^2                               PositionTask (grip point)
            + ||W^1/2 (J_w dq - w_des)||^2                   AxisAlignmentTask (grip y)
            + lam ||dq||^2                                   DampingTask
            + w_post ||dq - k_post (q_post - q)||^2          PostureTask
    s.t.    lb <= dq <= ub                                   JointLimits ("stop")
            -n_i^T J_i dq <= max(k_d (d_i - d_margin), 0)    DistanceDamper, per point i

- ``v_p = k_p clip(p_goal - p_grip, e_max)``: the grip point's velocity toward the goal.
- ``w_des = k_r log3(R_goal R^T)`` with ``R_goal = [n, u, n x u]``: ``u`` is the object's long
  axis (the paper's orientation objective: the grip y axis, along the thumb, on the object
  z axis) and ``n`` the approach direction (palm normal) chosen on the robot's side;
  ``W = w_axis (I - y y^T) + w_about y y^T`` weighs the two axis-alignment directions by
  ``w_axis`` and the rotation about the grip y axis (free in the paper) by ``w_about``.
- ``d_i``: distance of avoidance point ``i`` of the hand (fingertips, palm corners, grip
  point; a sphere of radius ``r_i``) to the nearest point of the perceived human hand,
  ``n_i`` the unit vector from that point to point ``i``: a velocity damper that lets the
  distance shrink at most at rate ``k_d (d_i - d_margin)``, and never below the margin.
  ``dq = 0`` always satisfies it, so the QP stays feasible.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from fsm_handover.errors import ConfigError, SolverError

from ._validate import positive
from .axis_task import AxisAlignmentTask
from .damping_task import DampingTask
from .distance_damper import DistanceDamper, segment_offset
from .joint_limits import JointLimits
from .position_task import PositionTask
from .posture_task import PostureTask
from .qp_solver import QPSolver
from .robot_model import RobotModel

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

# avoidance points of the hand: frame name -> radius [m] of the sphere around it
DEFAULT_AVOID_POINTS: dict[str, float] = {
    "grip_frame": 0.015,
    "link_3.0_tip": 0.014,
    "link_7.0_tip": 0.014,
    "link_11.0_tip": 0.014,
    "link_15.0_tip": 0.014,
    "link_2.0": 0.015,
    "link_6.0": 0.015,
    "link_10.0": 0.015,
    "link_14.0": 0.015,
    "palm_corner_top_index": 0.012,
    "palm_corner_top_ring": 0.012,
    "palm_corner_bottom_index": 0.012,
    "palm_corner_bottom_ring": 0.012,
    "palm_back_centre": 0.03,
}

# points of the arm kept off the object: (frame a, frame b, fraction from a to b) -> radius
# [m]; a point between two frames of the same link moves rigidly with it (its Jacobian is
# the same affine combination of theirs)
DEFAULT_ARM_POINTS: dict[tuple[str, str, float], float] = {
    ("upper_arm_link", "forearm_link", 0.5): 0.05,
    ("upper_arm_link", "forearm_link", 1.0): 0.05,
    ("forearm_link", "wrist_1_link", 0.25): 0.04,
    ("forearm_link", "wrist_1_link", 0.5): 0.04,
    ("forearm_link", "wrist_1_link", 0.75): 0.04,
    ("wrist_1_link", "wrist_1_link", 0.0): 0.045,
    ("wrist_2_link", "wrist_2_link", 0.0): 0.045,
}


@dataclass(frozen=True)
class ReachGoal:
    """Where the reach goes.

    ``p_base_grip_m``: goal of the grip point [m] (3,); ``u_base_axis``: the object's long
    axis (unit, (3,)) that the grip y axis must follow; ``n_base_approach``: approach
    direction (unit, (3,), perpendicular to the axis), the palm normal at the goal;
    ``p_base_human_m``: points of the perceived human hand [m] (k, 3) (may be empty);
    ``p_base_obj_seg_m``: the object's axis segment [m] (2, 3) or ``None``, with
    ``obj_radius_m`` [m]: a capsule the arm links (not the hand) are kept off, by
    ``obj_margin_m`` [m] (also the margin to the QP's fixed obstacles; ``None``: the QP's
    ``obj_margin_m``).
    """

    p_base_grip_m: np.ndarray
    u_base_axis: np.ndarray
    n_base_approach: np.ndarray
    p_base_human_m: np.ndarray
    p_base_obj_seg_m: np.ndarray | None = None
    obj_radius_m: float = 0.0
    obj_margin_m: float | None = None

    def __post_init__(self) -> None:
        for name in ("p_base_grip_m", "u_base_axis", "n_base_approach"):
            v = np.array(getattr(self, name), dtype=float)
            if v.shape != (3,) or not np.all(np.isfinite(v)):
                raise ConfigError(f"expected 3 finite numbers, got {v!r}", key=name)
            v.flags.writeable = False
            object.__setattr__(self, name, v)
        for name in ("u_base_axis", "n_base_approach"):
            v = getattr(self, name)
            if abs(np.linalg.norm(v) - 1.0) > 1e-6:
                raise ConfigError(f"expected a unit vector, got norm {np.linalg.norm(v)}", key=name)
        if abs(float(self.u_base_axis @ self.n_base_approach)) > 1e-6:
            raise ConfigError("n_base_approach must be perpendicular to u_base_axis",
                              key="n_base_approach")
        if self.obj_margin_m is not None and not (float(self.obj_margin_m) >= 0.0
                                                  and np.isfinite(self.obj_margin_m)):
            raise ConfigError(f"expected a margin >= 0 [m], got {self.obj_margin_m!r}",
                              key="obj_margin_m")
        h = np.array(self.p_base_human_m, dtype=float).reshape(-1, 3)
        h.flags.writeable = False
        object.__setattr__(self, "p_base_human_m", h)
        if self.p_base_obj_seg_m is not None:
            seg = np.array(self.p_base_obj_seg_m, dtype=float).reshape(2, 3)
            seg.flags.writeable = False
            object.__setattr__(self, "p_base_obj_seg_m", seg)
        n, u = self.n_base_approach, self.u_base_axis
        R = np.column_stack([n, u, np.cross(n, u)])
        R.flags.writeable = False
        object.__setattr__(self, "_R", R)

    @property
    def R_base_goal(self) -> np.ndarray:
        """Goal orientation of the grip frame: ``[n, u, n x u]`` (3, 3)."""
        return self._R  # type: ignore[attr-defined]


@dataclass(frozen=True)
class ReachOutput:
    """One reach step: ``dq_radps`` (6,), position error [m], axis error [rad] (angle
    between grip y and the object axis), approach error [rad], the smallest clearance to the
    human hand [m] (``inf`` without hand points) and ``active`` avoidance constraints."""

    dq_radps: np.ndarray
    pos_err_m: float
    axis_err_rad: float
    approach_err_rad: float
    clearance_m: float
    active: int


def axis_error_rad(R_base_grip: np.ndarray, u_base_axis: np.ndarray) -> float:
    """Angle between the grip y axis and the object axis [rad] (0 = the paper's optimum)."""
    c = float(np.clip(R_base_grip[:, 1] @ np.asarray(u_base_axis, dtype=float), -1.0, 1.0))
    return float(np.arccos(c))


class ReachQP:
    """The reach QP (see the module docstring).

    Args:
        model: the arm model (ee frame: the grip frame; hand joints locked).
        dt_s: step used for the position-limit bounds [s].
        gain_pos_per_s / gain_rot_per_s: task gains [1/s].
        max_pos_err_m / max_rot_err_rad: error clipping (sets the cruise speed).
        w_axis / w_about: weights of the axis alignment and of the rotation about grip y.
        damping: ``lam`` [unitless]; posture_weight / posture_gain / q_posture: posture task.
        velocity_scale: fraction of the URDF velocity limits used.
        margin_m: kept distance between the hand's avoidance spheres and the human [m].
        arm_points / obj_margin_m: spheres on the arm links kept ``obj_margin_m`` [m] off the
            object's capsule (and ``margin_m`` off the human's hand).
        q_window_rad: per joint ``(lo, hi)`` [rad] (``None`` = the URDF limit) narrowing the
            joint range (keeps the arm in one posture family, e.g. elbow up).
        obstacles: fixed capsules ``((p0, p1), radius)`` in the base frame [m] (the robot's
            own mount) that the arm points keep ``obj_margin_m`` off.
        damper_gain_per_s: ``k_d`` [1/s]; activation_m: constraints only within this
            distance [m]; avoid_points: frame -> sphere radius [m].
        solver: a qpsolvers solver name.
    """

    def __init__(
        self,
        model: RobotModel,
        dt_s: float = 0.002,
        *,
        gain_pos_per_s: float = 6.0,
        gain_rot_per_s: float = 5.0,
        max_pos_err_m: float = 0.05,
        max_rot_err_rad: float = 0.4,
        w_axis: float = 0.1,
        w_about: float = 0.05,
        damping: float = 1e-4,
        posture_weight: float = 1e-4,
        posture_gain: float = 1.0,
        q_posture: np.ndarray | None = None,
        velocity_scale: float = 0.8,
        margin_m: float = 0.03,
        damper_gain_per_s: float = 5.0,
        activation_m: float = 0.12,
        avoid_points: dict[str, float] | None = None,
        arm_points: dict[tuple[str, str, float], float] | None = None,
        obj_margin_m: float = 0.015,
        q_window_rad: tuple | None = None,
        obstacles: tuple = (),
        solver: str = "daqp",
    ) -> None:
        if not isinstance(model, RobotModel):
            raise ConfigError(
                f"model must be a RobotModel, got {type(model).__name__}", key="model"
            )
        self.model = model
        self._pm = model.pin_model
        self._pd = self._pm.createData()
        self.dt_s = positive(dt_s, "dt_s")
        n = model.nv
        self._qp = QPSolver(n, solver)
        self._position = PositionTask(gain_pos_per_s, max_pos_err_m)
        self._axis = AxisAlignmentTask(gain_rot_per_s, max_rot_err_rad, w_axis, w_about, axis=1)
        self._posture = PostureTask(n, posture_weight, posture_gain,
                                    np.zeros(n) if q_posture is None else q_posture)
        # the Hessians that do not depend on q, summed once
        self._H_reg = DampingTask(n, damping).H + self._posture.H
        q_lo, q_hi = model.q_min_rad + 0.02, model.q_max_rad - 0.02
        if q_window_rad is not None:  # a narrower joint window (lo, hi) per joint: a posture
            lo, hi = (np.array([np.nan if v is None else v for v in w], dtype=float)
                      for w in zip(*q_window_rad, strict=True))
            q_lo = np.where(np.isnan(lo), q_lo, np.maximum(q_lo, lo))
            q_hi = np.where(np.isnan(hi), q_hi, np.minimum(q_hi, hi))
        self._limits = JointLimits(
            q_lo, q_hi, positive(velocity_scale, "velocity_scale")
            * np.minimum(model.dq_max_radps, 3.0), self.dt_s, beyond="stop",
        )  # fmt: skip
        self._qp.constant_box(*self._limits.velocity_box)
        self.margin_m = positive(margin_m, "margin_m", allow_zero=True)
        self._damper = DistanceDamper(damper_gain_per_s, activation_m)
        pts = DEFAULT_AVOID_POINTS if avoid_points is None else avoid_points
        for name in pts:
            if not self._pm.existFrame(name):
                raise ConfigError(
                    f"avoidance frame '{name}' not in the model; frames: "
                    f"{', '.join(f.name for f in self._pm.frames)}",
                    key="avoid_points",
                )
        self._avoid = [(self._pm.getFrameId(k), float(r)) for k, r in pts.items()]
        self._avoid_ids = [f for f, _ in self._avoid]
        self._avoid_r = np.array([r for _, r in self._avoid])
        arm = DEFAULT_ARM_POINTS if arm_points is None else arm_points
        for a, b, _ in arm:
            for name in (a, b):
                if not self._pm.existFrame(name):
                    raise ConfigError(f"arm point frame '{name}' not in the model",
                                      key="arm_points")
        self._arm = [(self._pm.getFrameId(a), self._pm.getFrameId(b), float(f), float(r))
                     for (a, b, f), r in arm.items()]
        self.obj_margin_m = positive(obj_margin_m, "obj_margin_m", allow_zero=True)
        self._obstacles = []
        for item in obstacles:
            try:
                seg_o, r_o = item
                seg_o = np.array(seg_o, dtype=float).reshape(2, 3)
                r_o = float(r_o)
            except (TypeError, ValueError) as exc:
                raise ConfigError(f"an obstacle is ((p0, p1), radius) [m], got {item!r}",
                                  key="obstacles") from exc
            if not (np.all(np.isfinite(seg_o)) and r_o >= 0.0):
                raise ConfigError(f"an obstacle needs finite points and a radius >= 0, got "
                                  f"{item!r}", key="obstacles")
            ab_o = seg_o[1] - seg_o[0]
            self._obstacles.append((seg_o[0], ab_o, float(ab_o @ ab_o), r_o))
        self._fid = self._pm.getFrameId(model.ee_frame)

    # ------------------------------------------------------------------ settings
    @property
    def solver(self) -> str:
        """The QP solver name."""
        return self._qp.name

    @property
    def kp(self) -> float:
        """Position gain ``k_p`` [1/s]."""
        return self._position.gain_per_s

    @property
    def kr(self) -> float:
        """Rotation gain ``k_r`` [1/s]."""
        return self._axis.gain_per_s

    @property
    def e_max(self) -> float:
        """Position error clipping [m] (the cruise speed is ``kp * e_max``); settable."""
        return self._position.max_error_m

    @e_max.setter
    def e_max(self, value: float) -> None:
        self._position.max_error_m = value

    @property
    def r_max(self) -> float:
        """Rotation error clipping [rad]."""
        return self._axis.max_error_rad

    @property
    def w_axis(self) -> float:
        """Weight of the axis alignment."""
        return self._axis.w_axis

    @property
    def w_about(self) -> float:
        """Weight of the rotation about the grip y axis."""
        return self._axis.w_about

    @property
    def k_d(self) -> float:
        """Damper gain [1/s]."""
        return self._damper.gain_per_s

    @property
    def activation_m(self) -> float:
        """Damper activation distance [m]."""
        return self._damper.activation_m

    # ------------------------------------------------------------------ kinematics
    def grip_pose(self, q: np.ndarray) -> np.ndarray:
        """``T_base_grip`` (4, 4) at ``q`` [rad]."""
        pin.framesForwardKinematics(self._pm, self._pd, np.asarray(q, dtype=float))
        return self._pd.oMf[self._fid].homogeneous

    def clearance_m(self, q: np.ndarray, p_base_human_m: np.ndarray) -> float:
        """Smallest distance between the avoidance spheres and the human points [m]."""
        h = np.asarray(p_base_human_m, dtype=float).reshape(-1, 3)
        if h.shape[0] == 0:
            return float("inf")
        pin.framesForwardKinematics(self._pm, self._pd, np.asarray(q, dtype=float))
        best = float("inf")
        for fid, r in self._avoid:
            d = np.linalg.norm(h - self._pd.oMf[fid].translation, axis=1).min() - r
            best = min(best, float(d))
        return best

    # ------------------------------------------------------------------ step
    def step(self, q: np.ndarray, goal: ReachGoal,
             p_goal_m: np.ndarray | None = None, *, dq_prev: np.ndarray | None = None,
             max_dv_radps: float | None = None) -> ReachOutput:
        """One QP from joint positions ``q`` [rad] (6,); ``p_goal_m`` overrides the goal point
        (an intermediate point: then the hand's avoidance spheres keep off the object too).

        With ``dq_prev`` (the previous solution, (6,) [rad/s]) and ``max_dv_radps``, the
        solution differs from it by at most that much per joint (an acceleration bound, as a
        box in the QP, so the distance dampers still hold); where that box leaves the joint
        limits' box or the dampers no solution, the QP is solved without it (its constraints
        come first).

        Raises :class:`SolverError` (with the problem) when the solver fails.
        """
        q = np.asarray(q, dtype=float)
        pm, d = self._pm, self._pd
        pin.computeJointJacobians(pm, d, q)
        M = pin.updateFramePlacement(pm, d, self._fid)
        R, p_g = M.rotation, M.translation
        J = pin.getFrameJacobian(pm, d, self._fid, _LWA)
        p_goal = goal.p_base_grip_m if p_goal_m is None else np.asarray(p_goal_m, dtype=float)
        v_p, ne = self._position.velocity(p_g, p_goal)
        w_des = self._axis.velocity(R, goal.R_base_goal)
        pos = self._position.objective(J[:3], v_p)
        axis = self._axis.objective(R, J[3:], w_des)
        H = pos.H + axis.H + self._H_reg
        c = pos.c + axis.c
        c_post = self._posture.gradient(q)
        if c_post is not None:
            c += c_post
        lb, ub = self._limits.box(q)
        rows, clearance = self._damper_rows(goal, p_goal_m)
        ineq = self._damper.inequalities(rows)
        G, h = (None, None) if ineq is None else (ineq.G, ineq.h)
        dq = None
        if dq_prev is not None and max_dv_radps is not None:
            lo = np.maximum(lb, dq_prev - max_dv_radps)
            hi = np.minimum(ub, dq_prev + max_dv_radps)
            if np.all(lo <= hi):
                try:
                    dq = self._qp.solve(H, c, lo, hi, G=G, h=h)
                except SolverError:
                    pass  # the QP's own constraints come first: solved without the bound
        if dq is None:
            dq = self._qp.solve(H, c, lb, ub, G=G, h=h)
        approach_err = float(np.arccos(np.clip(R[:, 0] @ goal.n_base_approach, -1.0, 1.0)))
        return ReachOutput(
            dq_radps=dq,
            pos_err_m=float(ne),
            axis_err_rad=axis_error_rad(R, goal.u_base_axis),
            approach_err_rad=approach_err,
            clearance_m=clearance,
            active=0 if ineq is None else int(ineq.h.shape[0]),
        )

    def _damper_rows(self, goal: ReachGoal, p_goal_m: np.ndarray | None
                     ) -> tuple[list[tuple[np.ndarray, float]], float]:
        """The capsule-distance damper rows at the configuration whose kinematics
        :meth:`step` just computed, and the smallest clearance to the human's hand [m]."""
        pm, d, damper = self._pm, self._pd, self._damper
        rows: list[tuple[np.ndarray, float]] = []
        obj_margin = self.obj_margin_m if goal.obj_margin_m is None else goal.obj_margin_m
        clearance = float("inf")
        H = goal.p_base_human_m
        if H.shape[0]:  # the hand's avoidance spheres and the human's hand
            pts = np.array([pin.updateFramePlacement(pm, d, f).translation
                            for f in self._avoid_ids])
            diff = pts[:, None, :] - H[None, :, :]
            dist = np.sqrt((diff * diff).sum(axis=2))
            k = dist.argmin(axis=1)
            idx = np.arange(len(self._avoid_ids))
            dmin = dist[idx, k]
            di = dmin - self._avoid_r
            clearance = float(di.min())
            for i in np.nonzero((di < damper.activation_m) & (dmin > 1e-9))[0]:
                Ji = pin.getFrameJacobian(pm, d, self._avoid_ids[i], _LWA)[:3]
                rows.append(damper.row(diff[i, k[i]] / dmin[i], Ji, float(di[i]), self.margin_m))
        seg = goal.p_base_obj_seg_m
        if seg is not None:
            a0, ab = seg[0], seg[1] - seg[0]
            L2 = float(ab @ ab)
        if (seg is not None or H.shape[0] or self._obstacles) and self._arm:
            cache: dict[int, tuple[np.ndarray, np.ndarray]] = {}

            def frame(fid: int) -> tuple[np.ndarray, np.ndarray]:
                if fid not in cache:
                    cache[fid] = (pin.updateFramePlacement(pm, d, fid).translation.copy(),
                                  pin.getFrameJacobian(pm, d, fid, _LWA)[:3])
                return cache[fid]

            for fa, fb, f, r in self._arm:
                pa, Ja = frame(fa)
                pb, Jb = frame(fb)
                pt = (1 - f) * pa + f * pb
                Ji = (1 - f) * Ja + f * Jb
                if seg is not None:  # the object's capsule
                    off, dst = segment_offset(pt, a0, ab, L2)
                    di_ = dst - r - goal.obj_radius_m
                    if damper.active(di_, dst):
                        rows.append(damper.row(off / dst, Ji, di_, obj_margin))
                for o0, oab, oL2, o_r in self._obstacles:  # fixed obstacles (the mount)
                    off, dst = segment_offset(pt, o0, oab, oL2)
                    di_ = dst - r - o_r
                    if damper.active(di_, dst):
                        rows.append(damper.row(off / dst, Ji, di_, obj_margin))
                if H.shape[0]:  # the human's hand
                    dh = pt[None, :] - H
                    dd = np.sqrt((dh * dh).sum(axis=1))
                    j = int(dd.argmin())
                    di_ = float(dd[j]) - r
                    clearance = min(clearance, di_)
                    if damper.active(di_, dd[j]):
                        rows.append(damper.row(dh[j] / dd[j], Ji, di_, self.margin_m))
        if seg is not None and p_goal_m is not None:  # an intermediate point: the whole
            for j, fid in enumerate(self._avoid_ids):  # hand keeps off the object too
                if fid == self._fid:
                    continue
                pt = pin.updateFramePlacement(pm, d, fid).translation
                off, dst = segment_offset(pt, a0, ab, L2)
                di_ = dst - self._avoid_r[j] - goal.obj_radius_m
                if damper.active(di_, dst):
                    rows.append(damper.row(off / dst, pin.getFrameJacobian(pm, d, fid, _LWA)[:3],
                                           di_, obj_margin))
        return rows, clearance
