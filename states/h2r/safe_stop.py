"""The safe states: SafeRetreat (nothing held: open the hand, back away) and SafeHold
(something may be held: keep the grip and the pose, never a silent release); BackOff is
SafeRetreat's motion before a second try, with the camera on."""

from __future__ import annotations

import numpy as np

from fsm_handover.agent import AgentContext
from fsm_handover.states.h2r._base import H2RState


class SafeRetreat(H2RState):
    """Open the hand, holding still, then back away from where the hand is. Outcome ``done``
    (or ``timeout``).

    The arm moves only once the hand has opened (its joints settled, at least ``open_min_s``
    [s] after the command, at most ``open_max_s``): a hand that backs away while its fingers
    still close round the object drags whatever they hold, and a person who feels that pull
    lets go."""

    outcomes = ("done",)

    def __init__(self, name: str = "safe_retreat", *, back_m: float = 0.08,
                 speed_mps: float = 0.15, open_min_s: float = 0.15, open_max_s: float = 1.0,
                 timeout_s: float = 3.0) -> None:
        super().__init__(name, timeout_s=timeout_s)
        self.back_m, self.speed_mps = back_m, speed_mps
        self.open_min_s, self.open_max_s = float(open_min_s), float(open_max_s)
        self._moving = False

    def on_enter(self, ctx: AgentContext) -> None:
        io = ctx.robot
        io.perception_on(False)
        io.set_compliant(False)
        io.hold()
        io.open_hand()
        self._moving = False

    def step(self, ctx: AgentContext) -> str | None:
        io = ctx.robot
        if not self._moving:
            waited = ctx.t_s - self.t_entered_s
            if waited < self.open_min_s - 1e-9 or (waited < self.open_max_s - 1e-9
                                                  and not io.hand_status().settled):
                return None
            T = io.grip_pose()
            io.move_linear(-self.back_m * np.asarray(T[:3, 0]) + np.array([0.0, 0.0, 0.02]),
                           self.speed_mps)
            self._moving = True
            return None
        return "done" if io.reach_status().done else None


class BackOff(SafeRetreat):
    """Open the hand and back away as :class:`SafeRetreat`, watching the object meanwhile
    (the machine tracks it again next). Outcome ``done`` (or ``timeout``)."""

    def __init__(self, name: str = "back_off", **kwargs) -> None:
        super().__init__(name, **kwargs)

    def on_enter(self, ctx: AgentContext) -> None:
        super().on_enter(ctx)
        ctx.blackboard.pop("estimate", None)
        ctx.robot.perception_on(True)


class SafeHold(H2RState):
    """Keep the grip, squeezed at the hand's holding force, and hold still (compliant) for
    ``hold_s`` [s]; outcome ``done``."""

    outcomes = ("done",)

    def __init__(self, name: str = "safe_hold", *, hold_s: float = 0.5) -> None:
        super().__init__(name)
        self.hold_s = float(hold_s)

    def on_enter(self, ctx: AgentContext) -> None:
        ctx.robot.set_compliant(True)
        ctx.robot.hold()
        ctx.robot.squeeze_hand()

    def step(self, ctx: AgentContext) -> str | None:
        return "done" if ctx.t_s - self.t_entered_s >= self.hold_s else None
