"""Grasp: close the fingers around the object."""

from __future__ import annotations

from fsm_handover.agent import AgentContext
from fsm_handover.states.h2r._base import H2RState


class Grasp(H2RState):
    """Outcomes: ``grasped`` (the palm and at least ``min_fingers`` fingers touching, with the
    hand settled or such a grip kept for ``grip_hold_s``; ``t_grasped_s`` on the blackboard),
    ``retry`` (settled without it and with nothing on the palm or a finger, the first
    ``retries`` times in an episode: the object was not where the reach went, e.g. a person
    who took it back; the machine backs off and tracks again), ``miss`` (the same after
    that), ``partial_grip`` (settled without such a grip but with the palm or a finger on the
    object: the machine keeps the hand as it is, since the closing's pull may have made the
    person let go; opening it to try again dropped a banana under 25 mm of hand-eye error,
    seed 3389259093 at 30 deg), ``wrong_contact`` (an arm link touches
    while neither the palm nor a finger does: the machine opens the hand and backs away),
    ``wrong_contact_gripping`` (an arm link touches while the palm or a finger touches the
    object too: the machine keeps the grip, since opening would drop an object the person may
    have let go of; under the `lab` reality a bottle that the closing's pull had made the
    person let go touched the wrist as it slid in a three-finger grip, and the opened hand
    dropped it: seed 233227757 at 30 deg), ``timeout`` (``timeout_s``
    after entry with nothing touching the hand: the machine opens it and backs away) and
    ``timeout_touching`` (the same with the palm or a finger on the object: the machine keeps
    the hand as it is, for the same reason as ``wrong_contact_gripping``).

    The fingers close at the hand's closing force; on ``grasped`` the hand squeezes at its
    holding force (:meth:`~.agent.ReceiverAgent.squeeze_hand`).

    The arm is compliant while the fingers close (the soft joint gains of TakeLoad, switched
    bumplessly), and with ``yield_s`` (a time constant [s]; ``None`` or 0: off, the default)
    it yields to the hand's contacts (:meth:`~.agent.ReceiverAgent.yield_to_contact`, up to
    ``yield_max_m`` [m]): fingers that close on an object off the hand's centre then move the
    hand to it, where a stiff arm drags the object out of the person's grip (under the `lab`
    reality that pull reached the person's 12 N release threshold before the grip held, and
    the bottle fell: lab seed 996269399 at 90 deg; the compliant arm alone still let the
    pull reach it under camera errors, the arm's friction holding the hand back)."""

    outcomes = ("grasped", "retry", "miss", "partial_grip", "wrong_contact",
                "wrong_contact_gripping", "timeout", "timeout_touching")
    failures = ("miss", "partial_grip", "wrong_contact", "wrong_contact_gripping",
                "timeout_touching")

    def __init__(self, name: str = "grasp", *, min_fingers: int = 2, min_close_s: float = 0.25,
                 grip_hold_s: float = 0.2, retries: int = 1, timeout_s: float = 2.0,
                 yield_s: float | None = None, yield_max_m: float = 0.02) -> None:
        # the state keeps its own deadline (not the machine's timeout, which would end it
        # ``timeout`` whatever the hand touches)
        super().__init__(name)
        if not timeout_s > 0:
            raise ValueError(f"grasp timeout_s must be > 0, got {timeout_s!r}")
        self.deadline_s = float(timeout_s)
        self.retries = int(retries)
        self.grip_hold_s = float(grip_hold_s)
        self._grip_since: float | None = None
        self.min_fingers = int(min_fingers)
        self.min_close_s = float(min_close_s)
        self.yield_s, self.yield_max_m = yield_s, float(yield_max_m)

    def on_enter(self, ctx: AgentContext) -> None:
        self._grip_since = None
        ctx.robot.hold()
        ctx.robot.set_compliant(True)
        if self.yield_s:
            ctx.robot.yield_to_contact(self.yield_s, self.yield_max_m)
        ctx.robot.close_hand()

    def step(self, ctx: AgentContext) -> str | None:
        io = ctx.robot
        tac = io.tactile()
        gripping = tac.fingers >= self.min_fingers and (tac.palm or tac.fingers >= 3)
        touching = tac.palm or tac.fingers > 0
        if tac.arm:
            ctx.blackboard["wrong_links"] = tac.links
            return "wrong_contact_gripping" if touching else "wrong_contact"
        if ctx.t_s - self.t_entered_s >= self.deadline_s:
            return "timeout_touching" if touching else "timeout"
        if not gripping:
            self._grip_since = None
        elif self._grip_since is None:
            self._grip_since = ctx.t_s
        if ctx.t_s - self.t_entered_s < self.min_close_s:
            return None
        held = gripping and ctx.t_s - self._grip_since >= self.grip_hold_s
        if not (held or io.hand_status().settled):
            return None
        if gripping:
            ctx.blackboard["t_grasped_s"] = ctx.t_s
            ctx.note("grasp.grip", f"fingers {tac.fingers} palm {int(tac.palm)} "
                                   f"pad {int(tac.grip)}")
            io.squeeze_hand()
            return "grasped"
        if touching:
            return "partial_grip"
        done = ctx.blackboard.get("grasp_retries", 0)
        if done < self.retries:
            ctx.blackboard["grasp_retries"] = done + 1
            return "retry"
        return "miss"
