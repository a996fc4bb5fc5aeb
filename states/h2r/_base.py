"""The context of the receiver's states and a helper base class."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from fsm_handover.machine import State
from fsm_handover.states.h2r.agent import ReceiverIO


@dataclass
class H2RContext:
    """Simulation time, the agent's name, its blackboard and its robot (``io``)."""

    io: ReceiverIO
    t_s: float = 0.0
    agent: str = "receiver"
    blackboard: dict[str, Any] = field(default_factory=dict)


class H2RState(State):
    """A receiver state: records a failure reason on the blackboard when it returns one."""

    failures: tuple[str, ...] = ()

    def on_exit(self, ctx: H2RContext, outcome: str) -> None:
        if outcome in self.failures or outcome == "timeout":
            ctx.blackboard.setdefault("failure", f"{self.name}:{outcome}")
