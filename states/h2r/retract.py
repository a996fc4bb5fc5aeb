"""Retract: carry the object back towards the robot, stiff again."""

from __future__ import annotations

import numpy as np

from fsm_handover.agent import AgentContext
from fsm_handover.states.h2r._base import H2RState


class Retract(H2RState):
    """Outcomes: ``done`` (the motion ended with the object still in the hand), ``dropped``,
    ``tug`` (for ``tug_hold_s`` [s] on end, the force on the hand has grown by more than
    ``tug_N`` [N] against the retract's motion since it began: someone still holds the
    object, and carrying on would be a tug-of-war; the machine holds, compliant),
    ``timeout``. ``back_m`` [m] along the approach direction, ``up_m`` [m] upwards.

    Only the component that resists the motion counts, and only while it lasts: a person
    holding on pulls against the retract, while the estimate's error under the `lab` arm's
    joint friction and model error (a wrist joint that sticks as its reference starts, the
    dynamics at 2 rad/s) swings by 10-15 N in any direction for a few tens of
    milliseconds."""

    outcomes = ("done", "dropped", "tug")
    failures = ("dropped", "tug")

    def __init__(self, name: str = "retract", *, back_m: float = 0.12, up_m: float = 0.04,
                 speed_mps: float = 0.2, tug_N: float = 15.0, tug_hold_s: float = 0.03,
                 timeout_s: float = 4.0) -> None:
        super().__init__(name, timeout_s=timeout_s)
        self.back_m, self.up_m, self.speed_mps = back_m, up_m, speed_mps
        self.tug_N, self.tug_hold_s = float(tug_N), float(tug_hold_s)
        self._f0 = np.zeros(3)
        self._u = np.zeros(3)  # the motion's unit direction
        self._tug_since: float | None = None

    def on_enter(self, ctx: AgentContext) -> None:
        ctx.robot.set_compliant(False)
        self._f0 = ctx.robot.hand_force_N()
        goal = ctx.blackboard.get("goal")
        n = np.zeros(3) if goal is None else np.asarray(goal.n_base_approach)
        dp = -self.back_m * n + np.array([0.0, 0.0, self.up_m])
        norm = float(np.linalg.norm(dp))
        self._u = dp / norm if norm > 0.0 else np.zeros(3)
        self._tug_since = None
        ctx.robot.move_linear(dp, self.speed_mps)

    def step(self, ctx: AgentContext) -> str | None:
        tac = ctx.robot.tactile()
        if tac.fingers == 0 and not tac.palm:
            return "dropped"
        pulled = -float((ctx.robot.hand_force_N() - self._f0) @ self._u)  # against the motion
        if pulled <= self.tug_N:
            self._tug_since = None
        else:
            if self._tug_since is None:
                self._tug_since = ctx.t_s
            if ctx.t_s - self._tug_since >= self.tug_hold_s - 1e-9:
                ctx.blackboard["tug_N"] = pulled
                ctx.robot.hold()
                return "tug"
        if ctx.robot.reach_status().done:
            return "done"
        return None
