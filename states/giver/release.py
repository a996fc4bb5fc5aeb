"""Release: open the gripper while holding the pose rigidly, then retreat."""

from __future__ import annotations

from typing import Any

from fsm_handover.controllers import MotionGoal
from fsm_handover.states.motion import WaitGripper, current_pose


class Release(WaitGripper):
    """Open the fingers (the receiver holds the shaft now); ``settled`` once open.

    ``clear_m``: ``settled`` already once the fingers stand this much [m] wider than they
    held the shaft (they no longer touch it; the gripper goes on opening during the
    retreat), so that the hand leaves before a partner who draws the shaft out through the
    open fingers brings a wider part of it (a bearing, the cogwheel) to them. None: once the
    gripper is fully open and still.
    """

    def __init__(self, name: str = "release", *, clear_m: float | None = None) -> None:
        super().__init__(name, "open", still_s=0.15)
        self.clear_m = clear_m
        self._w_held = 0.0

    def on_enter(self, ctx: Any) -> None:
        ctx.control.set_goal(MotionGoal(current_pose(ctx), label="release"))
        ctx.control.model.set_payload(0.0)
        self._w_held = ctx.robot.gripper.width_m
        super().on_enter(ctx)

    def step(self, ctx: Any) -> str | None:
        if self.clear_m is not None and ctx.robot.gripper.width_m >= self._w_held + self.clear_m:
            ctx.blackboard[f"{self.name}.width_m"] = ctx.robot.gripper.width_m
            return "settled"
        return super().step(ctx)
