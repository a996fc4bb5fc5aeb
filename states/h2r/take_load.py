"""TakeLoad: lift a little with a compliant arm until the human has let go (felt as the
full expected weight in the hand), never releasing the object."""

from __future__ import annotations

from fsm_handover.agent import AgentContext
from fsm_handover.states.h2r._base import H2RState


class TakeLoad(H2RState):
    """Outcomes: ``released`` (the load felt stays between ``load_fraction`` of the class's
    expected weight and the larger of ``max_load_fraction`` times it and the weight plus
    ``load_margin_N`` [N], for ``hold_s`` after the lift: far more than the weight means the
    lift presses against a hand that still holds the object, and carrying it off would be a
    tug-of-war), ``dropped`` (no finger touches any more), ``timeout`` (the human keeps
    holding: the caller holds safely).

    The absolute margin is the load estimate's own error: under the `lab` reality its error
    against the true force while the hand touches the object was 1.3-1.4 N (median of the
    per-trial medians) and 4-6 N (median of the per-trial p95) in the 20-per-tilt campaigns
    of 9a0fe92, against a 1.5 N banana, so a bound of twice the weight alone kept the robot
    holding a banana that the person had let go of (4 of 80 lab banana trials at 0-60 deg
    ended ``timeout``). A person who still holds on when the robot carries it off is met by
    Retract's tug check."""

    outcomes = ("released", "dropped")
    failures = ("dropped",)

    def __init__(self, name: str = "take_load", *, lift_m: float = 0.04,
                 speed_mps: float = 0.06, load_fraction: float = 0.7, hold_s: float = 0.15,
                 max_load_fraction: float = 2.0, load_margin_N: float = 3.5,
                 gravity_mps2: float = 9.81,
                 timeout_s: float = 5.0) -> None:
        super().__init__(name, timeout_s=timeout_s)
        self.max_load_fraction = float(max_load_fraction)
        self.load_margin_N = float(load_margin_N)
        self.lift_m, self.speed_mps = lift_m, speed_mps
        self.load_fraction, self.hold_s = load_fraction, hold_s
        self.gravity = gravity_mps2
        self._since: float | None = None

    def on_enter(self, ctx: AgentContext) -> None:
        self._since = None
        ctx.robot.set_compliant(True)
        ctx.robot.lift(self.lift_m, self.speed_mps)

    def step(self, ctx: AgentContext) -> str | None:
        io = ctx.robot
        tac = io.tactile()
        if tac.fingers == 0 and not tac.palm:
            return "dropped"
        weight = io.class_mass_kg * self.gravity
        load = io.load_N()
        top = max(self.max_load_fraction * weight, weight + self.load_margin_N)
        if io.reach_status().done and self.load_fraction * weight <= load <= top:
            if self._since is None:
                self._since = ctx.t_s
            if ctx.t_s - self._since >= self.hold_s:
                ctx.blackboard["load_N"] = load
                return "released"
        else:
            self._since = None
        return None
