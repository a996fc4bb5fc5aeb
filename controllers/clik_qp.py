"""Closed-loop inverse kinematics as one QP over joint velocities per control step.

Tasks and limits (each its own module) over the one :meth:`QPSolver.solve`::

    min_dq  ||J_ee dq - v_des||^2                                 FrameTask (ee frame)
            + damping ||dq||^2                                    DampingTask
            + w_post ||dq - k_post (q_post - q)||^2               PostureTask
    s.t.    lb <= dq <= ub                                        JointLimits ("return")
            J_i dq = v_i   for the rigid axes i, if any           FrameTask.split
    v_des = gain * log6(T_base_ee(q)^-1 T_ref) + v_ff_ee

with the box (``m`` a small margin)::

    lb = max(-s dq_max, (q_min + m - q) / dt),  ub = min(s dq_max, (q_max - m - q) / dt)

both then clamped into ``[-s dq_max, s dq_max]`` so the box is never empty (a joint found
beyond a limit is driven back at the velocity limit). The task error ``log6`` is the
SE(3) logarithm of the pose of the reference in the current ee frame: ``[v (m), w (rad)]``.

The solver is picked by name (:class:`QPSolver`: ``daqp`` called directly by default, any
qpsolvers backend otherwise).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from fsm_handover.errors import ConfigError
from fsm_handover.plugins import register

from ._records import fast_constructor
from ._validate import positive
from .damping_task import DampingTask
from .frame_task import FrameTask, RigidAxes, ee_twist, ee_twist_R, pose_error_ee
from .joint_limits import JointLimits
from .posture_task import PostureTask
from .qp_solver import QPSolver
from .robot_model import RobotModel

__all__ = [
    "ClikOutput",
    "ClikQP",
    "RigidAxes",
    "ee_twist",
    "ee_twist_R",
    "pose_error_ee",
]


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
        n = model.nv
        self._n = n
        self._dt_vec = np.full(n, self._dt)  # array x array beats float x array
        self._frame = FrameTask(0.0)
        self.gain = gain
        self._qp = QPSolver(n, solver, options=solver_options, direct_daqp=direct_daqp)
        q_lo, q_hi = model.q_min_rad, model.q_max_rad
        self._damping = DampingTask(n, damping)
        self._posture = PostureTask(
            n, posture_weight, posture_gain, 0.5 * (q_lo + q_hi) if q_posture is None else q_posture
        )
        if self._damping.weight + self._posture.weight <= 0.0:
            raise ConfigError(
                "damping + posture_weight must be > 0 (a 7-joint arm has a redundant direction)",
                key="damping",
            )
        # the Hessians that do not depend on q, summed once
        self._H_reg = self._damping.H + self._posture.H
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
        self._limits = JointLimits(
            q_lo + margin, q_hi - margin, scale * model.dq_max_radps, self._dt, beyond="return"
        )
        self._qp.constant_box(*self._limits.velocity_box)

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
        return self._qp.name

    @property
    def qp(self) -> QPSolver:
        """The QP solver."""
        return self._qp

    @property
    def limits(self) -> JointLimits:
        """The joint limits (the QP's box)."""
        return self._limits

    @property
    def q_posture(self) -> np.ndarray:
        """Posture of the posture task [rad] (n,) (a copy)."""
        return self._posture.q_posture

    @q_posture.setter
    def q_posture(self, value: np.ndarray) -> None:
        self._posture.q_posture = value

    @property
    def gain(self) -> float:
        """Task gain [1/s]."""
        return self._frame.gain

    @gain.setter
    def gain(self, value: float) -> None:
        g = positive(value, "gain", allow_zero=True)
        if g * self._dt > 1.0:
            raise ConfigError(f"gain * dt_s must be <= 1, got {g} * {self._dt}", key="gain")
        self._frame.gain = g

    # ------------------------------------------------------------------ building blocks
    def velocity_bounds(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(lb, ub)`` [rad/s] (n,): velocity limits intersected with the position limits.

        Away from the limits (the usual case) these are (copies of) the velocity limits.
        """
        lb, ub = self._limits.box(np.asarray(q, dtype=float))
        if lb is self._limits.velocity_box[0]:
            return lb.copy(), ub.copy()
        return lb, ub

    def task_cost(
        self, q: np.ndarray, J: np.ndarray, v_des: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(P, c)`` of ``0.5 dq^T P dq + c^T dq`` for the ee task (rows of ``J``) + posture
        + damping.

        ``J``: task Jacobian (m, n); ``v_des``: desired task velocity (m,) [m/s, rad/s].
        """
        obj = self._frame.objective(J, v_des)
        return self._total(obj.H, obj.c, q)

    def _total(
        self, H: np.ndarray, c: np.ndarray, q: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        # the frame task's objective plus the constant Hessians and the posture's gradient
        # (task_cost and step alike)
        c_post = self._posture.gradient(q)
        return H + self._H_reg, (c if c_post is None else c + c_post)

    def solve(
        self,
        P: np.ndarray,
        c: np.ndarray,
        lb: np.ndarray,
        ub: np.ndarray,
        A: np.ndarray | None = None,
        b: np.ndarray | None = None,
    ) -> np.ndarray:
        """Solve ``min 0.5 x^T P x + c^T x`` s.t. ``A x = b``, ``lb <= x <= ub`` (dense), with
        :meth:`QPSolver.solve`.

        Raises :class:`SolverError` carrying the :class:`qpsolvers.Problem` if no solution.
        """
        return self._qp.solve(P, c, lb, ub, A, b)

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
        err, v = self._frame.velocity(M_cur, T_ref, twist_ff_base, twist_ff_ee)
        obj, eq = self._frame.split(J, v, rigid)
        P, c = self._total(obj.H, obj.c, q)
        lb, ub = self._limits.box(q)
        if eq is None:
            dq = self.solve(P, c, lb, ub)
        else:
            dq = self.solve(P, c, lb, ub, A=eq.A, b=eq.b)
        return _make_output(dq, q + self._dt_vec * dq, err)
