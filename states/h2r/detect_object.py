"""DetectObject: switch perception on and wait for the first detection of the object."""

from __future__ import annotations

from fsm_handover.agent import AgentContext
from fsm_handover.states.h2r._base import H2RState


class DetectObject(H2RState):
    """Outcomes: ``detected`` (first estimate; its time goes to ``t_detected_s``), ``timeout``."""

    outcomes = ("detected",)

    def __init__(self, name: str = "detect", *, timeout_s: float = 10.0) -> None:
        super().__init__(name, timeout_s=timeout_s)

    def on_enter(self, ctx: AgentContext) -> None:
        ctx.robot.perception_on(True)
        ctx.robot.open_hand()

    def step(self, ctx: AgentContext) -> str | None:
        if ctx.robot.latest is not None:
            ctx.blackboard["t_detected_s"] = ctx.t_s
            return "detected"
        return None
