"""A helper base class of the human-to-robot receiver's states.

The states get the framework's one :class:`~fsm_handover.agent.AgentContext`; its ``robot``
is the receiver's :class:`~fsm_handover.states.h2r.agent.ReceiverIO`.
"""

from __future__ import annotations

from fsm_handover.agent import AgentContext
from fsm_handover.machine import State


class H2RState(State):
    """A receiver state: records a failure reason on the blackboard when it returns one."""

    failures: tuple[str, ...] = ()

    def on_exit(self, ctx: AgentContext, outcome: str) -> None:
        if outcome in self.failures or outcome == "timeout":
            ctx.blackboard.setdefault("failure", f"{self.name}:{outcome}")
