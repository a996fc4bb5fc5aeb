"""Transport: minimum-jerk move to the exchange pose, rigid; watches for a lost object."""

from __future__ import annotations

from typing import Any

from fsm_handover.states.motion import MoveTo

LOST_WIDTH_M = 0.008


class Transport(MoveTo):
    """Carry the shaft to the planned exchange pose; ``lost`` if the fingers close on air."""

    outcomes = ("arrived", "unreachable", "lost")

    def __init__(self, name: str = "transport", **kw: Any) -> None:
        kw.setdefault("tol_m", 0.006)
        kw.setdefault("tol_rad", 0.04)
        kw.setdefault("w_max_radps", 1.0)
        super().__init__(name, lambda c: c.knowledge.T_base_exchange,
                         speed_mps=lambda c: c.cfg.handover.transport_speed_mps, **kw)

    def step(self, ctx: Any) -> str | None:
        if ctx.robot.gripper.width_m < LOST_WIDTH_M:
            return "lost"
        return super().step(ctx)
