"""Admittance + differential IK in one QP per control step, rigid axes as equalities.

Each step: the :class:`Admittance` filter turns the planned pose and the estimated ee
wrench into the reference pose ``T_ref``; then one :meth:`ClikQP.step` (the same tasks,
limits and solve) with the rigid axes of ``S`` as :class:`RigidAxes`, i.e. one QP over the
joint velocities::

    min_dq  sum_{i compliant} (J_i dq - v_i)^2 + damping ||dq||^2 + posture term
    s.t.    J_i dq = v_i                       for every rigid axis i (S_ii = 0)
            lb <= dq <= ub                     (ClikQP.velocity_bounds: same limits)
    v = gain * log6(T_cur^-1 T_ref) + v_ff + v_adm  (ee frame, LOCAL Jacobian rows J_i)

(``v_ff``: the plan's twist; ``v_adm``: the admittance's relative twist, both as
feed-forward, so the compliant motion is tracked without lag.)

On a rigid axis the admittance forcing is masked by ``S``, so the reference there is the
plan itself (a displacement left over from an earlier compliant phase decays with the
admittance dynamics instead of jumping back); the equality makes the ee follow it
exactly to first order. With ``rigid_weight`` set, the rigid rows are instead put in the
cost with that weight (a soft version that can never be infeasible).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fsm_handover.errors import ConfigError
from fsm_handover.plugins import register

from ._records import fast_constructor
from ._validate import positive
from .admittance import Admittance
from .clik_qp import ClikQP, RigidAxes


@dataclass(frozen=True, slots=True)
class AdmittanceQPOutput:
    """One admittance-QP step.

    ``dq_radps``: joint velocity command [rad/s] (n,); ``q_ref_rad``: ``q + dq dt`` [rad];
    ``T_ref``: admittance reference pose (4, 4); ``dx``/``dxd``: compliant displacement
    ``[m, rad]`` and rate (6,); ``err_twist``: ``log6(T_cur^-1 T_ref)`` [m, rad] (6,);
    ``rigid``: which ee axes were held rigid (6,) bool.
    """

    dq_radps: np.ndarray
    q_ref_rad: np.ndarray
    T_ref: np.ndarray
    dx: np.ndarray
    dxd: np.ndarray
    err_twist: np.ndarray
    rigid: np.ndarray


_make_output = fast_constructor(AdmittanceQPOutput)


@register("admittance", "qp")
class AdmittanceQP:
    """Compliant-axis tracking and rigid-axis holding in a single velocity QP.

    Args:
        clik: the differential-IK QP whose model, gain, limits, regularisation and
            solver are used.
        admittance: the admittance filter (default :class:`Admittance` with the paper's
            matrices at ``clik.dt_s``); its ``dt_s`` must equal ``clik.dt_s``.
        rigid_weight: ``None`` for hard equalities on the rigid axes, or a weight (> 0,
            e.g. 1e4, unitless) to put them in the cost instead.
    """

    def __init__(
        self,
        clik: ClikQP,
        admittance: Admittance | None = None,
        *,
        rigid_weight: float | None = None,
    ) -> None:
        if not isinstance(clik, ClikQP):
            raise ConfigError(f"clik must be a ClikQP, got {type(clik).__name__}", key="clik")
        self._clik = clik
        self._adm = Admittance(dt_s=clik.dt_s) if admittance is None else admittance
        if not isinstance(self._adm, Admittance):
            raise ConfigError("admittance must be an Admittance", key="admittance")
        if abs(self._adm.dt_s - clik.dt_s) > 1e-12:
            raise ConfigError(
                f"admittance dt_s {self._adm.dt_s} differs from clik dt_s {clik.dt_s}", key="dt_s"
            )
        self._w_rigid = None if rigid_weight is None else positive(rigid_weight, "rigid_weight")
        self._patterns: dict[tuple[bool, ...], RigidAxes] = {}
        self._by_s: dict[tuple[float, ...], RigidAxes] = {}  # selection values -> pattern

    @property
    def clik(self) -> ClikQP:
        """The underlying differential-IK QP."""
        return self._clik

    @property
    def admittance(self) -> Admittance:
        """The admittance filter."""
        return self._adm

    def reset(self) -> None:
        """Zero the admittance displacement."""
        self._adm.reset()

    def step(
        self,
        q: np.ndarray,
        T_plan: np.ndarray,
        wrench_ee: np.ndarray,
        S: np.ndarray,
        twist_ff_base: np.ndarray | None = None,
    ) -> AdmittanceQPOutput:
        """One step from joint positions ``q`` [rad]: the admittance, then the CLIK step.

        Args:
            q: joint positions [rad], a float array (n,).
            T_plan: planned ee pose in the base frame (4, 4).
            wrench_ee: wrench on the ee, ee axes ``[N, Nm]``, a float array (6,).
            S: selection diagonal, 6 floats in [0, 1] (1 compliant, 0 rigid) in the ee
                frame (a list or an array (6,)).
            twist_ff_base: optional planned twist ``[m/s, rad/s]`` in base axes (6,).

        The inputs are checked where they enter the stack (:meth:`AgentController.tick`,
        :class:`MotionGoal`), not here. Calls :meth:`Admittance.step` and
        :meth:`ClikQP.step` (so a subclass overriding either is used).
        """
        s = S if type(S) is list else np.asarray(S, dtype=float).tolist()
        adm = self._adm.step(T_plan, wrench_ee, s)
        s_key = tuple(s)
        rigid = self._by_s.get(s_key)
        if rigid is None:
            rigid = self._pattern(s_key)
        ik = self._clik.step(
            q, adm.T_ref, twist_ff_base, twist_ff_ee=adm.twist_rel_ref, rigid=rigid
        )
        return _make_output(
            ik.dq_radps, ik.q_ref_rad, adm.T_ref, adm.dx, adm.dxd, ik.err_twist, rigid.mask
        )

    def _pattern(self, s_key: tuple[float, ...]) -> RigidAxes:
        key = tuple(si == 0.0 for si in s_key)
        pattern = self._patterns.get(key)
        if pattern is None:
            pattern = self._patterns[key] = RigidAxes(key, self._w_rigid)
        if len(self._by_s) >= 256:  # S varies continuously: keep the cache small
            self._by_s.clear()
        self._by_s[s_key] = pattern
        return pattern
