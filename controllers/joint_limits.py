"""Joint position and velocity limits as the box ``lb <= dq <= ub`` of a velocity QP.

Over one step ``dt`` the position limits bound the velocity::

    lb = max(-dq_max, (q_lo - q) / dt),  ub = min(dq_max, (q_hi - q) / dt)

A joint found beyond a limit would make the box empty; ``beyond`` says what the box is
then:

- ``"return"`` (the CLIK's): both bounds are clamped into ``[-dq_max, dq_max]``, so the
  joint is driven back at the velocity limit;
- ``"stop"`` (the reach's): ``lb <= 0 <= ub`` always holds, so the joint may come back but
  is not pushed (``dq = 0`` is always feasible).

Away from the limits (every joint farther than ``dq_max dt`` from its bounds, the usual
case) the box is the velocity limits themselves: the two arrays of :attr:`velocity_box`,
handed out without a copy (they must only be read; declared to the solver with
:meth:`QPSolver.constant_box`, they are copied into its buffers only once).
"""

from __future__ import annotations

from operator import gt as _gt

import numpy as np

from fsm_handover.errors import ConfigError

from ._validate import positive

BEYOND = ("return", "stop")


class JointLimits:
    """The box of a joint-velocity QP (see the module docstring).

    Args:
        q_lo_rad / q_hi_rad: position bounds [rad] (n,) (margins already applied).
        dq_max_radps: velocity limits [rad/s] (n,), > 0.
        dt_s: the step over which the position bounds are enforced [s].
        beyond: ``"return"`` or ``"stop"``.
    """

    def __init__(
        self,
        q_lo_rad: np.ndarray,
        q_hi_rad: np.ndarray,
        dq_max_radps: np.ndarray,
        dt_s: float,
        *,
        beyond: str = "return",
    ) -> None:
        q_lo = np.array(q_lo_rad, dtype=float)
        q_hi = np.array(q_hi_rad, dtype=float)
        dq_hi = np.array(dq_max_radps, dtype=float)
        n = dq_hi.shape[0]
        if q_lo.shape != (n,) or q_hi.shape != (n,) or dq_hi.ndim != 1:
            raise ConfigError(
                f"expected limits of one shape (n,), got {q_lo.shape}, {q_hi.shape}, "
                f"{dq_hi.shape}",
                key="limits",
            )
        if np.any(q_hi <= q_lo):
            raise ConfigError("an empty joint range (q_hi <= q_lo)", key="limits")
        if not np.all(dq_hi > 0.0):
            raise ConfigError(f"velocity limits must be > 0, got {dq_hi.tolist()}", key="limits")
        if beyond not in BEYOND:
            raise ConfigError(f"unknown value {beyond!r}; expected one of {list(BEYOND)}",
                              key="beyond")
        self._dt = positive(dt_s, "dt_s")
        self._stop = beyond == "stop"
        self._q_lo, self._q_hi = q_lo, q_hi
        self._dq_hi = dq_hi
        self._dq_lo = -dq_hi
        self._inv_dt = 1.0 / self._dt
        self._q_lo_dt = q_lo * self._inv_dt
        self._q_hi_dt = q_hi * self._inv_dt
        # beyond these, the position bounds cannot bind within one step
        self._far_lo = (q_lo + dq_hi * self._dt).tolist()
        self._far_hi = (q_hi - dq_hi * self._dt).tolist()

    @property
    def dq_max_radps(self) -> np.ndarray:
        """The velocity limits [rad/s] (n,) (a copy)."""
        return self._dq_hi.copy()

    @property
    def velocity_box(self) -> tuple[np.ndarray, np.ndarray]:
        """``(-dq_max, dq_max)``: the arrays :meth:`box` returns away from the limits (read
        them, never write them)."""
        return self._dq_lo, self._dq_hi

    @property
    def q_lo_rad(self) -> np.ndarray:
        """Lower position bounds [rad] (n,) (a copy)."""
        return self._q_lo.copy()

    @property
    def q_hi_rad(self) -> np.ndarray:
        """Upper position bounds [rad] (n,) (a copy)."""
        return self._q_hi.copy()

    def box(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(lb, ub)`` [rad/s] (n,) at joint positions ``q`` [rad] (a float array (n,)).

        Away from the limits these are the :attr:`velocity_box` arrays themselves (read them,
        never write them); near a limit, fresh arrays.
        """
        ql = q.tolist()
        if not (any(map(_gt, self._far_lo, ql)) or any(map(_gt, ql, self._far_hi))):
            return self._dq_lo, self._dq_hi
        if self._stop:
            lb = np.minimum(np.maximum(self._dq_lo, (self._q_lo - q) / self._dt), 0.0)
            ub = np.maximum(np.minimum(self._dq_hi, (self._q_hi - q) / self._dt), 0.0)
            return lb, ub
        qs = q * self._inv_dt
        lb = self._q_lo_dt - qs
        np.maximum(lb, self._dq_lo, out=lb)
        np.minimum(lb, self._dq_hi, out=lb)
        ub = self._q_hi_dt - qs
        np.minimum(ub, self._dq_hi, out=ub)
        np.maximum(ub, self._dq_lo, out=ub)
        return lb, ub
