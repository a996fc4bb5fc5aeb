"""The simulation clock and the clock/step-guard base shared by both pybullet cells.

:class:`SimClock` counts physics steps; it is the only time source handed to the robot
interfaces, cameras and tactile skins (``clock=sim_clock.now``), so nothing reachable from
an agent leads back to the cell, its truth or the other robot. :class:`SteppedCell` gives
a cell the backend protocol's clock properties (``t_s``, ``dt_s``, ``n_steps``) and the
guard that refuses to step a closed cell.
"""

from __future__ import annotations

from fsm_handover.sim_backends.errors import BackendError


class SimClock:
    """Physics steps taken times ``dt_s`` [s], nothing else."""

    __slots__ = ("dt_s", "n")

    def __init__(self, dt_s: float) -> None:
        dt = float(dt_s)
        if not dt > 0.0:
            raise BackendError(f"the physics step must be > 0 s, got {dt_s!r}")
        self.dt_s = dt
        self.n = 0

    def now(self) -> float:
        """Simulation time [s]."""
        return self.n * self.dt_s


class SteppedCell:
    """Clock properties and the closed-cell guard of a backend (a base class).

    A subclass calls :meth:`_start_clock` in its constructor, :meth:`_check_open` at the
    start of ``step()``, :meth:`_tick` after its physics step and :meth:`_mark_closed` when
    it disconnects.
    """

    _clock: SimClock
    _closed: bool

    def _start_clock(self, dt_s: float) -> None:
        self._clock = SimClock(dt_s)
        self._closed = False

    def _check_open(self) -> None:
        if self._closed:
            raise BackendError(f"step() on a closed {type(self).__name__}")

    def _tick(self) -> None:
        self._clock.n += 1

    def _mark_closed(self) -> bool:
        """Mark closed; True if it was open (so the caller disconnects exactly once)."""
        was_open = not self._closed
        self._closed = True
        return was_open

    @property
    def clock(self) -> SimClock:
        """The simulation clock (what robot interfaces and cameras read time from)."""
        return self._clock

    @property
    def t_s(self) -> float:
        """Simulation time [s] (physics steps taken times ``dt_s``)."""
        return self._clock.n * self._clock.dt_s

    @property
    def dt_s(self) -> float:
        """Physics step [s]."""
        return self._clock.dt_s

    @property
    def n_steps(self) -> int:
        """Physics steps taken so far."""
        return self._clock.n

    @property
    def closed(self) -> bool:
        """Whether the cell has been closed (its physics client disconnected)."""
        return self._closed
