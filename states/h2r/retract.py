"""Retract: carry the object back towards the robot, stiff again."""

from __future__ import annotations

import numpy as np

from fsm_handover.agent import AgentContext
from fsm_handover.states.h2r._base import H2RState


class Retract(H2RState):
    """Outcomes: ``done`` (the motion ended with the object still in the hand), ``dropped``,
    ``timeout``. ``back_m`` [m] along the approach direction, ``up_m`` [m] upwards."""

    outcomes = ("done", "dropped")
    failures = ("dropped",)

    def __init__(self, name: str = "retract", *, back_m: float = 0.12, up_m: float = 0.04,
                 speed_mps: float = 0.2, timeout_s: float = 4.0) -> None:
        super().__init__(name, timeout_s=timeout_s)
        self.back_m, self.up_m, self.speed_mps = back_m, up_m, speed_mps

    def on_enter(self, ctx: AgentContext) -> None:
        ctx.robot.set_compliant(False)
        goal = ctx.blackboard.get("goal")
        n = np.zeros(3) if goal is None else np.asarray(goal.n_base_approach)
        ctx.robot.move_linear(-self.back_m * n + np.array([0.0, 0.0, self.up_m]), self.speed_mps)

    def step(self, ctx: AgentContext) -> str | None:
        tac = ctx.robot.tactile()
        if tac.fingers == 0 and not tac.palm:
            return "dropped"
        if ctx.robot.reach_status().done:
            return "done"
        return None
