"""Close: back off the contact a few millimetres (still compliant), then close the gripper.

The contact was felt with the shaft's tip against the palm; clamping it there would leave
the tip knocking on the palm while the shaft is carried, so the hand first moves back by
``backoff_m`` along -z_e, then closes on the cogwheel.
"""

from __future__ import annotations

from typing import Any

from fsm_handover.controllers import MotionGoal
from fsm_handover.states.motion import WaitGripper, current_pose

S_R = (1.0,) * 6


class Close(WaitGripper):
    """Back off, then close at the receiver's grip force; ``empty`` if nothing is caught."""

    def __init__(self, name: str = "close", *, backoff_m: float = 0.005,
                 backoff_s: float = 0.3) -> None:
        super().__init__(name, "close", force_N=lambda c: c.cfg.robots.receiver.grip_force_N,
                         timeout_s=3.0 + backoff_s)
        self.backoff_m, self.backoff_s = backoff_m, backoff_s
        self._closing = False

    def on_enter(self, ctx: Any) -> None:
        T = current_pose(ctx)
        T[:3, 3] -= T[:3, 2] * self.backoff_m
        ctx.control.set_goal(MotionGoal(T, S=S_R, mode="compliant", v_max_mps=0.05,
                                        label="close"))
        self._closing = False

    def step(self, ctx: Any) -> str | None:
        if not self._closing:
            if ctx.t_s - self.t_entered_s < self.backoff_s:
                return None
            self._closing = True
            super().on_enter(ctx)
            return None
        return super().step(ctx)
