"""Track: follow the object until the human's hand is nearly still."""

from __future__ import annotations

import numpy as np

from fsm_handover.agent import AgentContext
from fsm_handover.perception.stillness_monitor import StillnessMonitor
from fsm_handover.states.h2r._base import H2RState
from fsm_handover.states.h2r.geometry import reach_distance_m


class Track(H2RState):
    """Outcomes: ``still`` (the tracked grasp point is nearly still for ``hold_s``),
    ``lost_track`` (no new estimate for ``lost_after_s`` since the last one or since Track
began), ``timeout``.

    ``speed_mps`` [m/s], ``hold_s`` [s]: the stillness test, once the object has been seen
    moving faster than ``moved_mps`` [m/s] (brought in by the human), or after it has been
    still for ``still_long_s`` [s] without moving (not after a grasp retry: then the object
    must be brought in again, as a person presenting it does); the estimate at the end goes to the
    blackboard as ``estimate``. A grasp point farther than ``max_reach_m`` [m] from the
    shoulder is never still enough: the object is out of reach (a person who withdrew it),
    and Track waits for it to come back (until its timeout).
    """

    outcomes = ("still", "lost_track")
    failures = ("lost_track",)

    def __init__(self, name: str = "track", *, speed_mps: float = 0.03, hold_s: float = 0.3,
                 lost_after_s: float = 0.6, moved_mps: float = 0.1, still_long_s: float = 1.5,
                 max_reach_m: float = 0.62, timeout_s: float = 10.0) -> None:
        super().__init__(name, timeout_s=timeout_s)
        self.max_reach_m = float(max_reach_m)
        self.monitor = StillnessMonitor(speed_mps, hold_s)
        self.long_monitor = StillnessMonitor(speed_mps, still_long_s)
        self.moved_mps = float(moved_mps)
        self._moved = False
        self.lost_after_s = float(lost_after_s)
        self._last_t: float | None = None

    def on_enter(self, ctx: AgentContext) -> None:
        self.monitor.reset()
        self.long_monitor.reset()
        self._moved = False
        self._last_t = None
        ctx.robot.perception_on(True)

    def step(self, ctx: AgentContext) -> str | None:
        io = ctx.robot
        seen = io.last_seen_s
        # an estimate from before Track began (the camera was off) gets lost_after_s of grace
        since = self.t_entered_s if seen is None else max(seen, self.t_entered_s)
        if ctx.t_s - since > self.lost_after_s:
            return "lost_track"
        est = io.latest
        if est is None or est.t_s == self._last_t or est.t_s < self.t_entered_s - self.lost_after_s:
            return None  # nothing new, or a stale estimate from before a back-off
        self._last_t = est.t_s
        still = self.monitor.update(est.t_s, est.p_base_grasp_m)
        still_long = self.long_monitor.update(est.t_s, est.p_base_grasp_m)
        v = self.monitor.filtered_speed_mps
        if np.isfinite(v) and v > self.moved_mps:
            self._moved = True
        # after a grasp on nothing only a presentation counts (brought in, then still): an
        # object held still where the person took it back is not offered again
        still_long = still_long and not ctx.blackboard.get("grasp_retries")
        if ((still and self._moved) or still_long) and (
                reach_distance_m(est.p_base_grasp_m) <= self.max_reach_m):
            ctx.blackboard["estimate"] = est
            return "still"
        return None
