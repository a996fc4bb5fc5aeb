"""WaitStableMarker: render at the camera's rate until the giver's marker is still for 0.5 s."""

from __future__ import annotations

from typing import Any

from fsm_handover.machine import State


class WaitStableMarker(State):
    """Feed marker positions (base frame) to the stability monitor; ``stable`` when it says so.

    A frame without the marker resets the monitor; so does a jump.
    """

    outcomes = ("stable",)

    def __init__(self, name: str = "wait_marker", *, timeout_s: float | None = None) -> None:
        super().__init__(name, timeout_s=timeout_s)
        self._last_t = -1.0

    def on_enter(self, ctx: Any) -> None:
        ctx.perception.stability.reset()
        self._last_t = -1.0
        ctx.blackboard["marker_seen"] = 0

    def step(self, ctx: Any) -> str | None:
        frame = ctx.camera.capture()
        if frame.t_s <= self._last_t:
            return None
        self._last_t = frame.t_s
        est = ctx.perception.marker_tracker.track(frame, ctx.cfg.perception.marker.id)
        if est is None:
            ctx.perception.stability.update(frame.t_s, None)
            return None
        T_base_marker = frame.T_base_cam @ est.T_cam_marker
        ctx.blackboard["marker_seen"] += 1
        ctx.blackboard["T_base_marker"] = T_base_marker
        if ctx.perception.stability.update(frame.t_s, T_base_marker[:3, 3]):
            return "stable"
        return None
