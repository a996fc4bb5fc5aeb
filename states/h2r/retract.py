"""Retract: carry the object back towards the robot, stiff again."""

from __future__ import annotations

import numpy as np

from fsm_handover.agent import AgentContext
from fsm_handover.states.h2r._base import H2RState


class Retract(H2RState):
    """Outcomes: ``done`` (the motion ended with the object still in the hand), ``dropped``,
    ``tug`` (the force on the hand has changed by more than ``tug_N`` [N] since the retract
    began: someone still holds the object, and carrying on would be a tug-of-war; the machine
    holds, compliant), ``timeout``. ``back_m`` [m] along the approach direction, ``up_m``
    [m] upwards."""

    outcomes = ("done", "dropped", "tug")
    failures = ("dropped", "tug")

    def __init__(self, name: str = "retract", *, back_m: float = 0.12, up_m: float = 0.04,
                 speed_mps: float = 0.2, tug_N: float = 15.0, timeout_s: float = 4.0) -> None:
        super().__init__(name, timeout_s=timeout_s)
        self.back_m, self.up_m, self.speed_mps = back_m, up_m, speed_mps
        self.tug_N = float(tug_N)
        self._f0 = np.zeros(3)

    def on_enter(self, ctx: AgentContext) -> None:
        ctx.robot.set_compliant(False)
        self._f0 = ctx.robot.hand_force_N()
        goal = ctx.blackboard.get("goal")
        n = np.zeros(3) if goal is None else np.asarray(goal.n_base_approach)
        ctx.robot.move_linear(-self.back_m * n + np.array([0.0, 0.0, self.up_m]), self.speed_mps)

    def step(self, ctx: AgentContext) -> str | None:
        tac = ctx.robot.tactile()
        if tac.fingers == 0 and not tac.palm:
            return "dropped"
        pulled = float(np.linalg.norm(ctx.robot.hand_force_N() - self._f0))
        if pulled > self.tug_N:
            ctx.blackboard["tug_N"] = pulled
            ctx.robot.hold()
            return "tug"
        if ctx.robot.reach_status().done:
            return "done"
        return None
