"""Admittance + differential IK in one QP per control step, rigid axes as equalities.

Each step: the :class:`Admittance` filter turns the planned pose and the estimated ee
wrench into the reference pose ``T_ref``; then one QP over the joint velocities::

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
import pinocchio as pin

from fsm_handover.errors import ConfigError
from fsm_handover.plugins import register

from ._records import fast_constructor, unchecked
from ._validate import positive
from .admittance import Admittance, selection_list
from .clik_qp import ClikQP, ee_twist_R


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
        self._patterns: dict[tuple[bool, ...], _Pattern] = {}
        # the filter's step without re-checking S, its output as a tuple
        self._adm_step = unchecked(
            self._adm, Admittance, "step", ("T_ref", "dx", "dxd", "twist_rel_ref")
        )
        self._by_s: dict[tuple[float, ...], _Pattern] = {}  # selection values -> pattern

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
        """One step from joint positions ``q`` [rad].

        Args:
            q: joint positions [rad] (n,).
            T_plan: planned ee pose in the base frame (4, 4).
            wrench_ee: wrench on the ee, ee axes ``[N, Nm]`` (6,).
            S: selection diagonal (6,) (1 compliant, 0 rigid) in the ee frame.
            twist_ff_base: optional planned twist ``[m/s, rad/s]`` in base axes (6,).
        """
        return _make_output(
            *self._step(self._clik.model._q(q), T_plan, wrench_ee, selection_list(S), twist_ff_base)
        )

    def _step(
        self,
        q: np.ndarray,
        T_plan: np.ndarray,
        wrench_ee: np.ndarray,
        s: list[float],
        twist_ff_base: np.ndarray | None,
    ) -> tuple:
        # step() for a float array q of shape (n,) and the selection as 6 floats in [0, 1]
        # (checked); the output's fields as a tuple
        T_ref, dx, dxd, twist_rel = self._adm_step(T_plan, wrench_ee, s)
        clik = self._clik
        M_cur, J = clik._kin(q)
        err = pin.log6(M_cur.inverse().homogeneous.dot(T_ref)).vector
        v = clik._gain_vec * err
        v += twist_rel
        if twist_ff_base is not None:
            v += ee_twist_R(M_cur.rotation, twist_ff_base)
        s_key = tuple(s)
        pattern = self._by_s.get(s_key)
        if pattern is None:
            pattern = self._pattern(s_key)
        lb, ub = clik._bounds(q)
        if pattern.rigid_idx is None:
            P, c = clik.task_cost(q, J, v)
            dq = clik.solve(P, c, lb, ub)
        elif self._w_rigid is None:
            rows_c, rows_r = pattern.compliant_rows, pattern.rigid_rows
            P, c = clik.task_cost(q, J[rows_c], v[rows_c])
            dq = clik.solve(P, c, lb, ub, A=J[rows_r], b=v[rows_r])
        else:
            w = pattern.weights(self._w_rigid)
            P, c = clik.task_cost(q, J * w[:, None], v * w)
            dq = clik.solve(P, c, lb, ub)
        return dq, q + clik._dt_vec * dq, T_ref, dx, dxd, err, pattern.rigid_mask

    def _pattern(self, s_key: tuple[float, ...]) -> _Pattern:
        key = tuple(si == 0.0 for si in s_key)
        pattern = self._patterns.get(key)
        if pattern is None:
            pattern = self._patterns[key] = _Pattern(key)
        if len(self._by_s) >= 256:  # S varies continuously: keep the cache small
            self._by_s.clear()
        self._by_s[s_key] = pattern
        return pattern


class _Pattern:
    """Index arrays of one rigid/compliant pattern (cached: S takes few distinct values)."""

    __slots__ = (
        "compliant_idx",
        "rigid_idx",
        "rigid_mask",
        "perm",
        "n_compliant",
        "compliant_rows",
        "rigid_rows",
        "_weights",
    )

    def __init__(self, rigid: tuple[bool, ...]) -> None:
        mask = np.array(rigid, dtype=bool)
        mask.flags.writeable = False
        self.rigid_mask = mask
        self.rigid_idx = np.flatnonzero(mask) if mask.any() else None
        self.compliant_idx = np.flatnonzero(~mask)
        self.n_compliant = int(self.compliant_idx.size)
        self.perm = np.concatenate((self.compliant_idx, np.flatnonzero(mask)))
        # row selectors: a slice where the rows are contiguous (a view, no copy), else indices
        self.compliant_rows = _rows(self.compliant_idx)
        self.rigid_rows = _rows(np.flatnonzero(mask))
        self._weights: dict[float, np.ndarray] = {}

    def weights(self, w_rigid: float) -> np.ndarray:
        w = self._weights.get(w_rigid)
        if w is None:
            w = self._weights[w_rigid] = np.where(self.rigid_mask, np.sqrt(w_rigid), 1.0)
        return w


def _rows(idx: np.ndarray) -> slice | np.ndarray:
    """``slice(a, b)`` if ``idx`` is ``a, a+1, ..., b-1`` (selects the same rows), else ``idx``."""
    if idx.size and np.array_equal(idx, np.arange(idx[0], idx[0] + idx.size)):
        return slice(int(idx[0]), int(idx[0]) + int(idx.size))
    return idx
