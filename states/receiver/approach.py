"""ApproachUntilContact: move along the shaft axis, compliant (S_r = I6), until f_z < -1 N.

First it stands still for ``handover.rebias_s`` while its observer's bias is re-estimated at
the aligned pose (the model error there is not a contact), then it moves. The contact is the
estimate beyond the threshold at every FSM tick over ``handover.contact_confirm_s``: a noisy
torque sensor crosses -1 N for single ticks (at 0.8 Nm of torque noise 2 of 5 CSI receivers,
at 1.6 Nm 5 of 5, "touched" early, most within 0.3 s of starting, closed on nothing and
ended ``receiver_missed``), a touch lasts.
"""

from __future__ import annotations

from typing import Any

from fsm_handover.controllers import MotionGoal
from fsm_handover.machine import State
from fsm_handover.states.motion import Sustained, current_pose, start_rebias

S_R = (1.0,) * 6


class ApproachUntilContact(State):
    """``contact`` when the estimated force along z_e passes the threshold; ``no_contact``
    when the travel limit is reached without one."""

    outcomes = ("contact", "no_contact")

    def __init__(self, name: str = "approach", *, confirm_s: float = 0.0,
                 timeout_s: float | None = None) -> None:
        super().__init__(name, timeout_s=timeout_s)
        self._touch = Sustained(confirm_s)

    def on_enter(self, ctx: Any) -> None:
        self._moving = False
        self._touch.reset()
        if start_rebias(ctx):  # stand still while the bias is re-estimated, then move
            ctx.control.set_goal(MotionGoal(current_pose(ctx), label="rebias"))
        else:
            self._move(ctx)

    def _move(self, ctx: Any) -> None:
        T = current_pose(ctx)
        T[:3, 3] += T[:3, 2] * ctx.cfg.handover.approach_travel_m
        ctx.control.set_goal(MotionGoal(T, S=S_R, mode="compliant", label="approach",
                                        v_max_mps=ctx.cfg.handover.approach_speed_mps))
        self._moving = True

    def step(self, ctx: Any) -> str | None:
        if not self._moving:
            if ctx.control.observer.calibrating:
                return None
            self._move(ctx)
        f_z = float(ctx.control.wrench_ee[2])
        if self._touch.update(f_z < ctx.cfg.handover.contact_threshold_N, ctx.t_s):
            ctx.blackboard["contact_force_N"] = f_z
            ctx.blackboard["contact_t_s"] = self._touch.since  # when the touch began
            return "contact"
        if ctx.control.trajectory_done:
            return "no_contact"
        return None
