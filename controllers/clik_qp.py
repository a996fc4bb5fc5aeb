"""Closed-loop inverse kinematics as one QP over joint velocities per control step.

Cost (ee-frame task, Pinocchio ``LOCAL`` Jacobian)::

    min_dq  ||J_ee dq - v_des||^2 + damping ||dq||^2 + w_post ||dq - k_post (q_post - q)||^2
    v_des = gain * log6(T_base_ee(q)^-1 T_ref) + v_ff_ee

subject to ``lb <= dq <= ub`` with (``m`` a small margin)::

    lb = max(-s dq_max, (q_min + m - q) / dt),  ub = min(s dq_max, (q_max - m - q) / dt)

both then clamped into ``[-s dq_max, s dq_max]`` so the box is never empty (a joint found
beyond a limit is driven back at the velocity limit). The task error ``log6`` is the
SE(3) logarithm of the pose of the reference in the current ee frame: ``[v (m), w (rad)]``.

Solvers go through :func:`qpsolvers.solve_qp` by name. For ``solver="daqp"`` the same
problem is by default handed to ``daqp.solve`` directly (``direct_daqp=True``: identical
solution, a third of the call overhead, see the benchmark notes); OSQP gets tight
tolerances, polishing and a high iteration cap unless overridden (OSQP 1.x prints
"Polishing not needed" on some solves even with ``verbose=False``; use DAQP in loops).
"""

from __future__ import annotations

import warnings
from ctypes import c_int
from dataclasses import dataclass
from operator import gt as _gt
from typing import Any

import numpy as np
import pinocchio as pin
import qpsolvers

from fsm_handover.errors import ConfigError, SolverError
from fsm_handover.plugins import register

from ._records import fast_constructor
from ._validate import as_vector, positive
from .robot_model import RobotModel

try:
    from qpsolvers.warnings import SparseConversionWarning as _SparseConversionWarning
except ImportError:  # older qpsolvers
    _SparseConversionWarning = UserWarning


def _osqp_defaults() -> dict[str, Any]:
    """Tight OSQP settings: with eps 1e-7 it stops 1e-2 rad/s away on these ill-conditioned QPs."""
    try:
        import osqp

        major = int(str(osqp.__version__).split(".")[0])
    except (ImportError, ValueError, AttributeError):
        major = 0
    polish = "polishing" if major >= 1 else "polish"  # renamed in OSQP 1.0
    return {"eps_abs": 1e-9, "eps_rel": 1e-9, polish: True, "max_iter": 100000, "verbose": False}


@dataclass(frozen=True, slots=True)
class ClikOutput:
    """One CLIK step.

    ``dq_radps``: joint velocity command [rad/s] (n,); ``q_ref_rad``: ``q + dq dt`` [rad]
    (n,); ``err_twist``: ``log6(T_cur^-1 T_ref)`` in the ee frame ``[m, m, m, rad, rad, rad]``.
    """

    dq_radps: np.ndarray
    q_ref_rad: np.ndarray
    err_twist: np.ndarray


_make_output = fast_constructor(ClikOutput)


def pose_error_ee(T_cur: np.ndarray, T_ref: np.ndarray) -> np.ndarray:
    """``log6(T_cur^-1 T_ref)``: the reference pose seen from the current ee frame (6,) [m, rad]."""
    Rt = T_cur[:3, :3].T
    E = np.empty((4, 4))
    E[:3, :3] = Rt.dot(T_ref[:3, :3])
    E[:3, 3] = Rt.dot(T_ref[:3, 3] - T_cur[:3, 3])
    E[3] = (0.0, 0.0, 0.0, 1.0)
    return pin.log6(E).vector


@register("ik", "clik_qp")
class ClikQP:
    """Differential IK: one velocity QP per step, joint position and velocity limits.

    Args:
        model: the arm model (joint limits are read from it).
        dt_s: control period [s], used for the position-limit bounds and ``q_ref``.
        gain: task gain [1/s] on the pose error (``gain * dt_s`` must be <= 1).
        solver: a :data:`qpsolvers.available_solvers` name.
        damping: Levenberg-Marquardt regularisation on ``||dq||^2`` [(m/rad)^2 -> unitless].
        posture_weight: weight of the posture task (relative to the ee task, unitless).
        q_posture: posture [rad] (n,); default: the middle of the joint range.
        posture_gain: gain of the posture task [1/s].
        velocity_scale: fraction of the URDF velocity limits used, in (0, 1].
        limit_margin_rad: margin kept from the position limits [rad].
        solver_options: extra keyword arguments for the solver.
        direct_daqp: with ``solver="daqp"``, call ``daqp.solve`` directly (same problem).
    """

    def __init__(
        self,
        model: RobotModel,
        dt_s: float = 0.001,
        gain: float = 10.0,
        solver: str = "daqp",
        damping: float = 1e-6,
        posture_weight: float = 1e-5,
        q_posture: np.ndarray | None = None,
        *,
        posture_gain: float = 1.0,
        velocity_scale: float = 1.0,
        limit_margin_rad: float = 0.01,
        solver_options: dict[str, Any] | None = None,
        direct_daqp: bool = True,
    ) -> None:
        if not isinstance(model, RobotModel):
            raise ConfigError(
                f"model must be a RobotModel, got {type(model).__name__}", key="model"
            )
        self._model = model
        self._dt = positive(dt_s, "dt_s")
        self._dt_vec = np.full(model.nv, self._dt)  # array x array beats float x array
        self.gain = gain
        if solver not in qpsolvers.available_solvers:
            raise ConfigError(
                f"unknown or unavailable QP solver '{solver}'; available: "
                f"{', '.join(qpsolvers.available_solvers)}",
                key="solver",
            )
        self._solver = solver
        self._damping = positive(damping, "damping", allow_zero=True)
        self._w_post = positive(posture_weight, "posture_weight", allow_zero=True)
        self._k_post = positive(posture_gain, "posture_gain", allow_zero=True)
        n = model.nv
        q_lo, q_hi = model.q_min_rad, model.q_max_rad
        self._q_post = (
            0.5 * (q_lo + q_hi) if q_posture is None else as_vector(q_posture, n, "q_posture")
        )
        scale = positive(velocity_scale, "velocity_scale")
        if scale > 1.0:
            raise ConfigError(
                f"velocity_scale must be in (0, 1], got {scale}", key="velocity_scale"
            )
        margin = positive(limit_margin_rad, "limit_margin_rad", allow_zero=True)
        if np.any(q_hi - q_lo <= 2.0 * margin):
            raise ConfigError(
                "limit_margin_rad leaves an empty joint range", key="limit_margin_rad"
            )
        self._dq_hi = scale * model.dq_max_radps
        self._dq_lo = -self._dq_hi
        self._q_lo = q_lo + margin
        self._q_hi = q_hi - margin
        self._inv_dt = 1.0 / self._dt
        self._q_lo_dt = self._q_lo * self._inv_dt
        self._q_hi_dt = self._q_hi * self._inv_dt
        # beyond these, the position bounds cannot bind within one step
        self._far_lo = (self._q_lo + self._dq_hi * self._dt).tolist()
        self._far_hi = (self._q_hi - self._dq_hi * self._dt).tolist()
        self._reg = np.eye(n) * (self._damping + self._w_post)
        if self._damping + self._w_post <= 0.0:
            raise ConfigError(
                "damping + posture_weight must be > 0 (a 7-joint arm has a redundant direction)",
                key="damping",
            )
        self._n = n
        self._wk_vec = np.full(n, self._w_post * self._k_post)
        opts = _osqp_defaults() if solver == "osqp" else {}
        opts.update(solver_options or {})
        self._options = opts
        self._direct = bool(direct_daqp) and solver == "daqp"
        if self._direct:
            import daqp

            self._daqp_solve = daqp.solve
            self._A_none = np.zeros((0, n))
            self._sense_box = np.zeros(n, dtype=c_int)
            self._sense_eq: dict[int, np.ndarray] = {}
            self._bounds_eq: dict[int, tuple[np.ndarray, np.ndarray, list]] = {}  # buffers

    # ------------------------------------------------------------------ properties
    @property
    def model(self) -> RobotModel:
        """The arm model."""
        return self._model

    @property
    def dt_s(self) -> float:
        """Control period [s]."""
        return self._dt

    @property
    def solver(self) -> str:
        """The QP solver name."""
        return self._solver

    @property
    def q_posture(self) -> np.ndarray:
        """Posture of the posture task [rad] (n,) (a copy)."""
        return self._q_post.copy()

    @q_posture.setter
    def q_posture(self, value: np.ndarray) -> None:
        self._q_post = as_vector(value, self._n, "q_posture")

    @property
    def gain(self) -> float:
        """Task gain [1/s]."""
        return self._gain

    @gain.setter
    def gain(self, value: float) -> None:
        g = positive(value, "gain", allow_zero=True)
        if g * self._dt > 1.0:
            raise ConfigError(f"gain * dt_s must be <= 1, got {g} * {self._dt}", key="gain")
        self._gain = g
        self._gain_vec = np.full(6, g)

    # ------------------------------------------------------------------ building blocks
    def velocity_bounds(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(lb, ub)`` [rad/s] (n,): velocity limits intersected with the position limits.

        Away from the limits (the usual case) these are the velocity limits themselves.
        """
        lb, ub = self._bounds(q)
        if lb is self._dq_lo:
            return lb.copy(), ub.copy()
        return lb, ub

    def _bounds(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # velocity_bounds without the copies: away from the limits it returns the limit
        # arrays themselves (read, never written, by the solvers)
        ql = q.tolist()
        if not (any(map(_gt, self._far_lo, ql)) or any(map(_gt, ql, self._far_hi))):
            # every joint farther than dq_max * dt from its bounds
            return self._dq_lo, self._dq_hi
        qs = q * self._inv_dt
        lb = self._q_lo_dt - qs
        np.maximum(lb, self._dq_lo, out=lb)
        np.minimum(lb, self._dq_hi, out=lb)
        ub = self._q_hi_dt - qs
        np.minimum(ub, self._dq_hi, out=ub)
        np.maximum(ub, self._dq_lo, out=ub)
        return lb, ub

    def task_cost(
        self, q: np.ndarray, J: np.ndarray, v_des: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(P, c)`` of ``0.5 dq^T P dq + c^T dq`` for the ee task (rows of ``J``) + posture.

        ``J``: task Jacobian (m, n); ``v_des``: desired task velocity (m,) [m/s, rad/s].
        """
        JT = J.T
        P = JT.dot(J)
        P += self._reg
        c = JT.dot(v_des)
        if self._w_post:
            # -(J^T v) - w k (q_post - q) computed as -(J^T v + w k (q_post - q)): the same bits
            post = np.subtract(self._q_post, q)
            post *= self._wk_vec
            c += post
        np.negative(c, out=c)
        return P, c

    def solve(
        self,
        P: np.ndarray,
        c: np.ndarray,
        lb: np.ndarray,
        ub: np.ndarray,
        A: np.ndarray | None = None,
        b: np.ndarray | None = None,
    ) -> np.ndarray:
        """Solve ``min 0.5 x^T P x + c^T x`` s.t. ``A x = b``, ``lb <= x <= ub`` (dense).

        Raises :class:`SolverError` carrying the :class:`qpsolvers.Problem` if no solution.
        """
        if self._direct:
            if A is None or A.shape[0] == 0:
                x, _, flag, _ = self._daqp_solve(P, c, self._A_none, ub, lb, self._sense_box)
            else:
                m, n = A.shape[0], self._n
                sense = self._sense_eq.get(m)
                if sense is None:
                    sense = self._sense_eq[m] = np.zeros(n + m, dtype=c_int)
                    sense[n:] = 5
                    self._bounds_eq[m] = (np.empty(n + m), np.empty(n + m), [False])
                bu, bl, last = self._bounds_eq[m]  # [ub; b], [lb; b] (daqp keeps no reference)
                if not (ub is self._dq_hi and lb is self._dq_lo and last[0]):
                    # the velocity limits themselves (the usual bounds) are copied only once
                    bu[:n] = ub
                    bl[:n] = lb
                    last[0] = ub is self._dq_hi and lb is self._dq_lo
                bu[n:] = b
                bl[n:] = b
                x, _, flag, _ = self._daqp_solve(P, c, np.ascontiguousarray(A), bu, bl, sense)
            if flag > 0:
                return x
            x = None
            detail = f"daqp exit flag {flag}"
        else:
            if A is not None and A.shape[0] == 0:
                A = b = None
            with warnings.catch_warnings(record=True) as caught:
                # dense P handed to a sparse solver is converted by qpsolvers (fine here), and
                # qpsolvers' OSQP call triggers OSQP's raise_error pending-deprecation notice
                warnings.simplefilter("always", UserWarning)
                warnings.simplefilter("ignore", _SparseConversionWarning)
                warnings.simplefilter("ignore", PendingDeprecationWarning)
                try:
                    x = qpsolvers.solve_qp(
                        P, c, A=A, b=b, lb=lb, ub=ub, solver=self._solver, **self._options
                    )
                    detail = "no solution returned"
                except qpsolvers.QPError as exc:
                    x = None
                    detail = f"{type(exc).__name__}: {exc}"
            if caught and x is None:
                detail += "; " + "; ".join(str(w.message) for w in caught)
            elif caught:
                for w in caught:
                    warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
        if x is None or not np.all(np.isfinite(x)):
            problem = qpsolvers.Problem(P.copy(), c.copy(), A=A, b=b, lb=lb.copy(), ub=ub.copy())
            raise SolverError(
                f"QP infeasible or not solved by '{self._solver}' ({detail}); "
                f"lb={np.round(lb, 4).tolist()}, ub={np.round(ub, 4).tolist()}",
                problem=problem,
            )
        return x

    # ------------------------------------------------------------------ step
    def step(
        self,
        q: np.ndarray,
        T_ref: np.ndarray,
        twist_ff_base: np.ndarray | None = None,
        *,
        twist_ff_ee: np.ndarray | None = None,
        rigid: RigidAxes | None = None,
    ) -> ClikOutput:
        """One CLIK step from joint positions ``q`` [rad] towards the pose ``T_ref`` (4, 4).

        Args:
            q: joint positions [rad], a float array (n,) (checked once where the joint
                state enters the stack, :meth:`AgentController.tick`; not again here).
            T_ref: reference ee pose in the base frame (4, 4).
            twist_ff_base: optional feed-forward twist of the reference ``[v (m/s),
                w (rad/s)]`` in base axes at the ee origin (as :meth:`MinJerkSE3.sample`
                gives); it is rotated into the ee frame.
            twist_ff_ee: optional feed-forward twist already in ee axes ``[m/s, rad/s]``
                (6,) (the admittance's relative twist).
            rigid: ee axes held rigid (:class:`RigidAxes`): their task rows become
                equalities (or heavily weighted rows); ``None``: every row in the cost.
        """
        M_cur, J = self._model.kinematics_se3(q)
        err = pin.log6(M_cur.inverse().homogeneous.dot(T_ref)).vector
        v = self._gain_vec * err
        if twist_ff_ee is not None:
            v += twist_ff_ee
        if twist_ff_base is not None:
            v += ee_twist_R(M_cur.rotation, twist_ff_base)
        lb, ub = self._bounds(q)
        if rigid is None or rigid.rigid_rows is None:
            P, c = self.task_cost(q, J, v)
            dq = self.solve(P, c, lb, ub)
        elif rigid.weight is None:
            rows_c, rows_r = rigid.compliant_rows, rigid.rigid_rows
            P, c = self.task_cost(q, J[rows_c], v[rows_c])
            dq = self.solve(P, c, lb, ub, A=J[rows_r], b=v[rows_r])
        else:
            w = rigid.row_weights
            P, c = self.task_cost(q, J * w[:, None], v * w)
            dq = self.solve(P, c, lb, ub)
        return _make_output(dq, q + self._dt_vec * dq, err)


class RigidAxes:
    """Which ee axes a CLIK step holds rigid, and how (built once per pattern, then reused).

    Args:
        rigid: six flags, ``True`` for an axis held rigid (ee frame ``[x, y, z, rx, ry, rz]``).
        weight: ``None`` to hold the rigid axes with equalities; a weight (> 0, unitless)
            to put their rows in the cost with it instead (soft, never infeasible).

    Attributes: ``mask`` (6,) bool (read-only); ``rigid_rows`` / ``compliant_rows``: row
    selectors of the task (a slice where the rows are contiguous, else indices;
    ``rigid_rows`` is ``None`` when no axis is rigid); ``row_weights`` (6,): ``sqrt(weight)``
    on the rigid rows, 1 elsewhere (``None`` without a weight).
    """

    __slots__ = ("mask", "weight", "rigid_rows", "compliant_rows", "row_weights")

    def __init__(self, rigid: tuple[bool, ...], weight: float | None = None) -> None:
        mask = np.array(rigid, dtype=bool)
        if mask.shape != (6,):
            raise ConfigError(f"expected 6 flags, got shape {mask.shape}", key="rigid")
        mask.flags.writeable = False
        self.mask = mask
        self.weight = None if weight is None else positive(weight, "rigid_weight")
        self.rigid_rows = _rows(np.flatnonzero(mask)) if mask.any() else None
        self.compliant_rows = _rows(np.flatnonzero(~mask))
        self.row_weights = (
            None if self.weight is None else np.where(mask, np.sqrt(self.weight), 1.0)
        )


def _rows(idx: np.ndarray) -> slice | np.ndarray:
    """``slice(a, b)`` if ``idx`` is ``a, a+1, ..., b-1`` (selects the same rows), else ``idx``."""
    if idx.size and np.array_equal(idx, np.arange(idx[0], idx[0] + idx.size)):
        return slice(int(idx[0]), int(idx[0]) + int(idx.size))
    return idx


def ee_twist(T_base_ee: np.ndarray, twist_base: np.ndarray) -> np.ndarray:
    """A twist in base axes ``[v, w]`` (6,) re-expressed in the axes of ``T_base_ee``."""
    return ee_twist_R(T_base_ee[:3, :3], twist_base)


def ee_twist_R(R_base_ee: np.ndarray, twist_base: np.ndarray) -> np.ndarray:
    """A twist in base axes ``[v, w]`` (6,) re-expressed in the axes of ``R_base_ee`` (3, 3)."""
    # each 3-vector (a row) times R is R^T v
    if type(twist_base) is not np.ndarray or twist_base.dtype != np.float64:
        twist_base = np.asarray(twist_base, dtype=float)
    return twist_base.reshape(2, 3).dot(R_base_ee).ravel()
