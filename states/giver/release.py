"""Release: open the gripper while holding the pose rigidly, then retreat."""

from __future__ import annotations

from typing import Any

from fsm_handover.controllers import MotionGoal
from fsm_handover.states.motion import WaitGripper, current_pose


class Release(WaitGripper):
    """Open the fingers (the receiver holds the shaft now); ``settled`` once open."""

    def __init__(self, name: str = "release") -> None:
        super().__init__(name, "open", still_s=0.15)

    def on_enter(self, ctx: Any) -> None:
        ctx.control.set_goal(MotionGoal(current_pose(ctx), label="release"))
        ctx.control.model.set_payload(0.0)
        super().on_enter(ctx)
