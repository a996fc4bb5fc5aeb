"""Is a tracked position still? The receiver's "marker stable for 0.5 s" test.

:class:`StabilityMonitor` runs on simulation time. A *run* starts at a detection; it
goes on while each new detection lies less than ``threshold_m`` from the previous one
(a strict ``<``). The position is stable once the current run has lasted at least
``hold_s`` (``t_s - t_run_start >= hold_s``, with a 1 ns tolerance for accumulated
time steps). A missed frame (``None``) ends the run; a jump (a change at or above the
threshold) ends it and starts a new run at the jumped-to detection.
"""

from __future__ import annotations

import math

import numpy as np

from fsm_handover.errors import FsmHandoverError

from ._validate import check_positive

TIME_TOLERANCE_S = 1e-9


class StabilityMonitor:
    """Reports whether consecutive detections have stayed within ``threshold_m`` for ``hold_s``.

    ``threshold_m``: largest position change between consecutive detections [m] that
    still counts as still; ``hold_s``: how long the position must stay still [s].
    """

    def __init__(self, threshold_m: float, hold_s: float = 0.5) -> None:
        self.threshold_m = check_positive(threshold_m, "threshold_m")
        self.hold_s = check_positive(hold_s, "hold_s", allow_zero=True)
        self._last_p: np.ndarray | None = None
        self._last_t: float | None = None
        self._run_start_s: float | None = None
        self._stable = False

    def reset(self) -> None:
        """Forget everything (as after a missed frame)."""
        self._last_p = None
        self._run_start_s = None
        self._stable = False

    @property
    def stable(self) -> bool:
        """The result of the last :meth:`update`."""
        return self._stable

    @property
    def run_start_s(self) -> float | None:
        """Start time [s] of the current still run, None without one."""
        return self._run_start_s

    @property
    def last_position_m(self) -> np.ndarray | None:
        """The last detected position [m] (a copy), None after a miss."""
        return None if self._last_p is None else self._last_p.copy()

    def update(self, t_s: float, p_m: np.ndarray | None) -> bool:
        """Feed the detection at ``t_s`` [s] (position ``p_m`` [m], or None if missed).

        Returns whether the position is stable now. Times must not decrease.
        """
        t = float(t_s)
        if not math.isfinite(t):
            raise FsmHandoverError(f"t_s must be finite, got {t_s!r}")
        if self._last_t is not None and t < self._last_t:
            raise FsmHandoverError(
                f"time went backwards: t_s={t} after {self._last_t}; the monitor runs on "
                "simulation time"
            )
        self._last_t = t
        if p_m is None:
            self.reset()
            return False
        p = np.asarray(p_m, dtype=float).reshape(-1)
        if not np.all(np.isfinite(p)):
            raise FsmHandoverError(f"p_m must be finite, got {p.tolist()}")
        if self._last_p is not None and p.shape != self._last_p.shape:
            raise FsmHandoverError(f"p_m changed shape from {self._last_p.shape} to {p.shape}")
        start = self._run_start_s
        if (
            start is None
            or self._last_p is None
            or (np.linalg.norm(p - self._last_p) >= self.threshold_m)
        ):
            start = t
        self._run_start_s = start
        self._last_p = p
        self._stable = t - start >= self.hold_s - TIME_TOLERANCE_S
        return self._stable
