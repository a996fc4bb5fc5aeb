"""Close: stop where the contact was felt (still compliant) and close the gripper."""

from __future__ import annotations

from typing import Any

from fsm_handover.controllers import MotionGoal
from fsm_handover.states.motion import WaitGripper, current_pose

S_R = (1.0,) * 6


class Close(WaitGripper):
    """Close at the receiver's grip force; ``empty`` if the fingers meet nothing."""

    def __init__(self, name: str = "close") -> None:
        super().__init__(name, "close", force_N=lambda c: c.cfg.robots.receiver.grip_force_N,
                         timeout_s=3.0)

    def on_enter(self, ctx: Any) -> None:
        ctx.control.set_goal(MotionGoal(current_pose(ctx), S=S_R, mode="compliant",
                                        label="close"))
        super().on_enter(ctx)
