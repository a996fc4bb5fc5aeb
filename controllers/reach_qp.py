"""QP closed-loop IK of the reach: grip point to a goal, thumb axis along the object's axis,
a distance margin to the human's hand as a hard constraint.

One velocity QP per call, in base-frame axes (Pinocchio ``LOCAL_WORLD_ALIGNED`` Jacobians
at the grip frame)::

    min_dq  ||J_p dq - v_p||^2 + ||W^1/2 (J_w dq - w_des)||^2 + lam ||dq||^2
            + w_post ||dq - k_post (q_post - q)||^2
    s.t.    lb <= dq <= ub                                   (position and velocity limits)
            -n_i^T J_i dq <= max(k_d (d_i - d_margin), 0)    (for each avoidance point i)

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

from ctypes import c_int
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import qpsolvers

from fsm_handover.controllers import RobotModel
from fsm_handover.errors import ConfigError, SolverError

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


def _off_segment(pt: np.ndarray, a0: np.ndarray, ab: np.ndarray, L2: float
                 ) -> tuple[np.ndarray, float]:
    """The vector from the nearest point of the segment ``a0 + s ab`` (``s`` in [0, 1],
    ``L2 = |ab|^2``) to ``pt``, and its length [m]."""
    s_ = 0.0 if L2 < 1e-12 else min(max(float((pt - a0) @ ab) / L2, 0.0), 1.0)
    diff = pt - (a0 + s_ * ab)
    return diff, float(np.sqrt(diff @ diff))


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
        if solver not in qpsolvers.available_solvers:
            raise ConfigError(
                f"unknown or unavailable QP solver '{solver}'; available: "
                f"{', '.join(qpsolvers.available_solvers)}",
                key="solver",
            )
        self.model = model
        self._pm = model.pin_model
        self._pd = self._pm.createData()
        self.dt_s = float(dt_s)
        self.kp, self.kr = float(gain_pos_per_s), float(gain_rot_per_s)
        self.e_max, self.r_max = float(max_pos_err_m), float(max_rot_err_rad)
        self.w_axis, self.w_about = float(w_axis), float(w_about)
        n = model.nv
        self._reg = np.eye(n) * (float(damping) + float(posture_weight))
        self._w_post, self._k_post = float(posture_weight), float(posture_gain)
        self._q_post = np.zeros(n) if q_posture is None else np.array(q_posture, dtype=float)
        self._dq_max = float(velocity_scale) * np.minimum(model.dq_max_radps, 3.0)
        self._q_lo, self._q_hi = model.q_min_rad + 0.02, model.q_max_rad - 0.02
        if q_window_rad is not None:  # a narrower joint window (lo, hi) per joint: a posture
            lo, hi = (np.array([np.nan if v is None else v for v in w], dtype=float)
                      for w in zip(*q_window_rad, strict=True))
            self._q_lo = np.where(np.isnan(lo), self._q_lo, np.maximum(self._q_lo, lo))
            self._q_hi = np.where(np.isnan(hi), self._q_hi, np.minimum(self._q_hi, hi))
        self.margin_m = float(margin_m)
        self.k_d = float(damper_gain_per_s)
        self.activation_m = float(activation_m)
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
        self.obj_margin_m = float(obj_margin_m)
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
        self._I3 = np.eye(3)
        self._fid = self._pm.getFrameId(model.ee_frame)
        self.solver = solver
        self._daqp = None
        if solver == "daqp":  # the same problem handed to daqp directly (a third of the cost)
            import daqp

            self._daqp = daqp.solve
            self._A_none = np.zeros((0, n))
            self._sense: dict[int, np.ndarray] = {}

    def _solve(self, P, c, G, h, lb, ub) -> tuple[np.ndarray | None, str]:
        if self._daqp is not None:
            n = P.shape[0]
            m = 0 if G is None else G.shape[0]
            A = self._A_none if G is None else np.ascontiguousarray(G)
            bu = ub if G is None else np.concatenate((ub, h))
            bl = lb if G is None else np.concatenate((lb, np.full(m, -1e30)))
            sense = self._sense.get(m)
            if sense is None:
                sense = self._sense[m] = np.zeros(n + m, dtype=c_int)
            x, _, flag, _ = self._daqp(np.ascontiguousarray(P), c, A, bu, bl, sense)
            return (x if flag > 0 else None), f"daqp exit flag {flag}"
        try:
            x = qpsolvers.solve_qp(P, c, G=G, h=h, lb=lb, ub=ub, solver=self.solver)
        except Exception as exc:  # a solver's own error types vary
            return None, f"{type(exc).__name__}: {exc}"
        return x, "no solution"

    def _kin(self, q: np.ndarray) -> None:
        pin.computeJointJacobians(self._pm, self._pd, q)
        pin.updateFramePlacements(self._pm, self._pd)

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

    def step(self, q: np.ndarray, goal: ReachGoal,
             p_goal_m: np.ndarray | None = None) -> ReachOutput:
        """One QP from joint positions ``q`` [rad] (6,); ``p_goal_m`` overrides the goal point
        (an intermediate point: then the hand's avoidance spheres keep off the object too).

        Raises :class:`SolverError` (with the problem) when the solver fails.
        """
        q = np.asarray(q, dtype=float)
        pm, d = self._pm, self._pd
        pin.computeJointJacobians(pm, d, q)
        M = pin.updateFramePlacement(pm, d, self._fid)
        R, p_g = M.rotation, M.translation
        J = pin.getFrameJacobian(pm, d, self._fid, _LWA)
        p_goal = goal.p_base_grip_m if p_goal_m is None else np.asarray(p_goal_m, dtype=float)
        e_p = p_goal - p_g
        ne = float(np.sqrt(e_p @ e_p))
        v_p = self.kp * (e_p if ne <= self.e_max else e_p * (self.e_max / ne))
        R_goal = goal.R_base_goal
        w_err = pin.log3(R_goal @ R.T)
        nw = float(np.sqrt(w_err @ w_err))
        w_des = self.kr * (w_err if nw <= self.r_max else w_err * (self.r_max / nw))
        y = R[:, 1]
        yy = np.outer(y, y)
        W = self.w_axis * (self._I3 - yy) + self.w_about * yy
        Jp, Jw = J[:3], J[3:]
        WJw = W @ Jw
        P = Jp.T @ Jp + Jw.T @ WJw + self._reg
        c = -(Jp.T @ v_p) - (WJw.T @ w_des)
        if self._w_post:
            c -= (self._w_post * self._k_post) * (self._q_post - q)
        lb = np.minimum(np.maximum(-self._dq_max, (self._q_lo - q) / self.dt_s), 0.0)
        ub = np.maximum(np.minimum(self._dq_max, (self._q_hi - q) / self.dt_s), 0.0)
        G_rows, h_rows = [], []

        def keep_off(normal: np.ndarray, Ji: np.ndarray, di: float, margin: float) -> None:
            # the velocity damper: the distance di may shrink at most at k_d (di - margin)
            G_rows.append(-(normal @ Ji))
            h_rows.append(max(self.k_d * (di - margin), 0.0))

        obj_margin = self.obj_margin_m if goal.obj_margin_m is None else goal.obj_margin_m
        clearance = float("inf")
        H = goal.p_base_human_m
        if H.shape[0]:
            pts = np.array([pin.updateFramePlacement(pm, d, f).translation
                            for f in self._avoid_ids])
            diff = pts[:, None, :] - H[None, :, :]
            dist = np.sqrt((diff * diff).sum(axis=2))
            k = dist.argmin(axis=1)
            rows = np.arange(len(self._avoid_ids))
            dmin = dist[rows, k]
            di = dmin - self._avoid_r
            clearance = float(di.min())
            for i in np.nonzero((di < self.activation_m) & (dmin > 1e-9))[0]:
                nvec = diff[i, k[i]] / dmin[i]
                Ji = pin.getFrameJacobian(pm, d, self._avoid_ids[i], _LWA)[:3]
                keep_off(nvec, Ji, float(di[i]), self.margin_m)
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
                    diff, dist = _off_segment(pt, a0, ab, L2)
                    di = dist - r - goal.obj_radius_m
                    if di < self.activation_m and dist > 1e-9:
                        keep_off(diff / dist, Ji, di, obj_margin)
                for o0, oab, oL2, o_r in self._obstacles:  # fixed obstacles (the mount)
                    diff, dist = _off_segment(pt, o0, oab, oL2)
                    di = dist - r - o_r
                    if di < self.activation_m and dist > 1e-9:
                        keep_off(diff / dist, Ji, di, obj_margin)
                if H.shape[0]:  # the human's hand
                    dh = pt[None, :] - H
                    dd = np.sqrt((dh * dh).sum(axis=1))
                    j = int(dd.argmin())
                    di = float(dd[j]) - r
                    clearance = min(clearance, di)
                    if di < self.activation_m and dd[j] > 1e-9:
                        keep_off(dh[j] / dd[j], Ji, di, self.margin_m)
        if seg is not None and p_goal_m is not None:  # an intermediate point: the whole
            for j, fid in enumerate(self._avoid_ids):  # hand keeps off the object too
                if fid == self._fid:
                    continue
                pt = pin.updateFramePlacement(pm, d, fid).translation
                diff, dist = _off_segment(pt, a0, ab, L2)
                di = dist - self._avoid_r[j] - goal.obj_radius_m
                if di < self.activation_m and dist > 1e-9:
                    keep_off(diff / dist, pin.getFrameJacobian(pm, d, fid, _LWA)[:3], di,
                             obj_margin)
        G = np.array(G_rows) if G_rows else None
        h = np.array(h_rows) if h_rows else None
        dq, detail = self._solve(P, c, G, h, lb, ub)
        if dq is None or not np.all(np.isfinite(dq)):
            raise SolverError(
                f"reach QP not solved by '{self.solver}' ({detail})",
                problem=qpsolvers.Problem(P, c, G=G, h=h, lb=lb, ub=ub),
            )
        approach_err = float(np.arccos(np.clip(R[:, 0] @ goal.n_base_approach, -1.0, 1.0)))
        return ReachOutput(
            dq_radps=dq,
            pos_err_m=float(ne),
            axis_err_rad=axis_error_rad(R, goal.u_base_axis),
            approach_err_rad=approach_err,
            clearance_m=clearance,
            active=len(h_rows),
        )
