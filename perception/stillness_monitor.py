"""Is a tracked point nearly still? The human-to-robot receiver's "the hand holds the object
still" test, on simulation time.

Unlike :class:`~.stability_monitor.StabilityMonitor` (the marker test: every frame-to-frame
change below a threshold), :class:`StillnessMonitor` measures a speed over a long baseline,
so that a few millimetres of estimate noise per frame do not read as motion.
"""

from __future__ import annotations

import numpy as np

from fsm_handover.errors import FsmHandoverError


class StillnessMonitor:
    """Says when a tracked point is nearly still: its speed, measured over the last
    ``window_s`` [s] of samples (a long baseline, so that a few millimetres of estimate noise
    per frame do not read as motion), stays below ``speed_mps`` [m/s] for ``hold_s`` [s]
    (simulation time)."""

    def __init__(self, speed_mps: float = 0.03, hold_s: float = 0.3,
                 window_s: float = 0.3) -> None:
        if speed_mps <= 0 or hold_s < 0 or window_s <= 0:
            raise FsmHandoverError("speed_mps and window_s must be > 0 and hold_s >= 0")
        self.speed_mps, self.hold_s, self.window_s = float(speed_mps), float(hold_s), float(
            window_s)
        self.reset()

    def reset(self) -> None:
        """Forget the history."""
        self._hist: list[tuple[float, np.ndarray]] = []
        self._v = float("inf")
        self._still_since: float | None = None

    @property
    def speed_mps(self) -> float:
        """Speed threshold [m/s]."""
        return self._speed

    @speed_mps.setter
    def speed_mps(self, v: float) -> None:
        self._speed = float(v)

    @property
    def filtered_speed_mps(self) -> float:
        """The current speed over the window [m/s] (``inf`` before two samples)."""
        return self._v

    def update(self, t_s: float, p_m: np.ndarray) -> bool:
        """Feed a position sample [m] at ``t_s`` [s]; True once still for ``hold_s``."""
        p = np.asarray(p_m, dtype=float)
        t_s = float(t_s)
        if self._hist and t_s <= self._hist[-1][0]:
            return self._still_since is not None and t_s - self._still_since >= self.hold_s
        self._hist.append((t_s, p))
        while len(self._hist) > 2 and t_s - self._hist[1][0] >= self.window_s - 1e-9:
            self._hist.pop(0)
        if len(self._hist) >= 2:
            t0, p0 = self._hist[0]
            self._v = float(np.linalg.norm(p - p0)) / (t_s - t0)
        if self._v < self._speed:
            if self._still_since is None:
                self._still_since = float(t_s)
        else:
            self._still_since = None
        return self._still_since is not None and t_s - self._still_since >= self.hold_s
