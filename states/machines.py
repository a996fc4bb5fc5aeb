"""The giver's and the receiver's machines, as data (states + transition tables)."""

from __future__ import annotations

from typing import Any, NamedTuple

from fsm_handover.machine import TIMEOUT, Branch, CompositeState, State, StateMachine
from fsm_handover.scenarios.shaft_r2r.schema import ShaftScenario
from fsm_handover.states.giver.detect import Detect
from fsm_handover.states.giver.grasp import make_grasp
from fsm_handover.states.giver.hold import Hold, keep_holding, withdraw_object
from fsm_handover.states.giver.release import Release
from fsm_handover.states.giver.retreat import Retreat
from fsm_handover.states.giver.transport import Transport
from fsm_handover.states.motion import WaitGripper
from fsm_handover.states.receiver.align import make_align
from fsm_handover.states.receiver.approach import ApproachUntilContact
from fsm_handover.states.receiver.back_off import BackOff
from fsm_handover.states.receiver.close import Close
from fsm_handover.states.receiver.pull_away import PullAway, stop_pulling
from fsm_handover.states.receiver.wait_stable_marker import WaitStableMarker

GIVER_FINALS = ("done", "detect_failed", "grasp_failed", "object_lost", "transport_failed",
                "receiver_absent", "retreat_failed")
RECEIVER_FINALS = ("done", "marker_never_stable", "align_failed", "no_contact",
                   "grasp_failed", "object_lost", "giver_kept", "grip_slipping")


class Edge(NamedTuple):
    """One transition of a machine at any depth: the state's dotted ``path``, the
    ``outcome`` it returns and the dotted ``target`` the machine then enters."""

    path: str
    outcome: str
    target: str


def edges(machine: StateMachine) -> list[Edge]:
    """Every ``(state, outcome) -> target`` edge of ``machine``, at every depth.

    A leaf outcome that its nested table leaves unmapped bubbles up: its edge goes to the
    target of the first enclosing table that maps it. A composite's own edges are the
    finals of its nested machine (and its own timeout); the outcomes that bubble through
    it are the edges of the leaves that return them. A guarded table entry gives one edge
    per branch.
    """
    out: list[Edge] = []

    def walk(m: StateMachine, prefix: str, resolve: Any) -> None:
        def targets(name: str, outcome: str) -> list[str]:
            branches = m.table.get((name, outcome))
            if branches is None:
                return resolve(outcome)
            return [f"{prefix}{b.target}" for b in branches]

        for s in m.states.values():
            path = f"{prefix}{s.name}"
            outcomes = list(s.declared_outcomes)
            if isinstance(s, CompositeState):
                bubbled = set(s.machine.exit_outcomes) - set(s.machine.final)
                outcomes = [o for o in outcomes if o not in bubbled
                            or (o == TIMEOUT and s.timeout_s is not None)]
                walk(s.machine, f"{path}.", lambda o, n=s.name: targets(n, o))
            for o in outcomes:
                out.extend(Edge(path, o, t) for t in targets(s.name, o))

    def top(outcome: str) -> list[str]:  # pragma: no cover - a top-level table maps all
        raise ValueError(f"machine '{machine.name}': outcome '{outcome}' is unmapped")

    walk(machine, "", top)
    return out


def giver_machine(sc: ShaftScenario, *, plan_exchange: State | None = None) -> StateMachine:
    """Detect -> Grasp -> Transport -> Hold -> Release -> Retreat -> done.

    ``plan_exchange``: a state with the outcome ``planned`` run between ``detect`` and
    ``grasp`` that puts the exchange pose on the blackboard (``T_base_exchange``), as the
    robot-to-human kind's plans it from where it sees the person's hand; its timeout keeps
    the giver where it is (``receiver_absent``). Without it, this is the robot-to-robot
    table (the exchange pose from the giver's prior knowledge).

    A retreat that stalls or times out ends in ``retreat_failed``: the receiver has the
    shaft, but the giver's open hand may still be around it (judged as its own outcome).
    """
    h = sc.handover
    states = [
        Detect("detect", timeout_s=30.0),
        make_grasp("grasp"),
        WaitGripper("recover", "open"),
        Transport("transport", timeout_s=30.0),
        Hold("hold", confirm_s=h.release_confirm_s,
             noise_check_s=h.noise_check_s, noise_limit_N=h.noise_limit_N,
             timeout_s=h.hold_timeout_s),
        Release("release", clear_m=h.release_clear_m),
        Retreat("retreat"),
    ]
    table = {
        ("detect", "found"): "grasp",
        ("detect", "not_found"): "detect_failed",
        ("detect", "timeout"): "detect_failed",
        ("grasp", "grasped"): "transport",
        ("grasp", "missed_grip"): "recover",
        ("grasp", "unreachable"): "recover",
        ("grasp", "timeout"): "recover",
        ("recover", "settled"): "grasp_failed",
        ("recover", "timeout"): "grasp_failed",
        ("transport", "arrived"): "hold",
        ("transport", "unreachable"): "transport_failed",
        ("transport", "timeout"): "transport_failed",
        ("transport", "lost"): "object_lost",
        ("hold", "pulled"): "release",
        ("hold", "lost"): "object_lost",
        ("hold", "timeout"): Branch("receiver_absent", action=keep_holding),
        # no usable pull sensor: never a release; a robot partner finds it held
        ("hold", "too_noisy"): Branch("receiver_absent", action=keep_holding),
        ("release", "settled"): "retreat",
        ("release", "timeout"): "retreat",
        ("retreat", "arrived"): "done",
        # the shaft is handed over, but the open hand did not get clear of it
        ("retreat", "unreachable"): "retreat_failed",
        ("retreat", "timeout"): "retreat_failed",
    }
    if plan_exchange is not None:
        states.insert(1, plan_exchange)
        table[("detect", "found")] = plan_exchange.name
        table[(plan_exchange.name, "planned")] = "grasp"
        table[(plan_exchange.name, "timeout")] = Branch("receiver_absent", action=keep_holding)
        # a person would pull on what is never let go: take it back out of reach
        table[("hold", "too_noisy")] = Branch("receiver_absent", action=withdraw_object)
    return StateMachine(states, table, initial="detect", final=GIVER_FINALS, name="giver",
                        max_chain=sc.fsm.max_chain)


def receiver_machine(sc: ShaftScenario) -> StateMachine:
    """WaitStableMarker -> Align -> ApproachUntilContact -> Close -> PullAway -> done."""
    h = sc.handover
    states = [
        WaitStableMarker("wait_marker", timeout_s=h.marker_timeout_s),
        make_align("align"),
        ApproachUntilContact("approach", confirm_s=h.contact_confirm_s),
        Close("close"),
        PullAway("pull_away", timeout_s=h.hold_timeout_s),
        BackOff("back_off"),
        WaitGripper("open_empty", "open"),
    ]
    table = {
        ("wait_marker", "stable"): "align",
        ("wait_marker", "timeout"): "marker_never_stable",
        ("align", "aligned"): "approach",
        ("align", "unreachable"): "align_failed",
        ("align", "timeout"): "align_failed",
        ("approach", "contact"): "close",
        ("approach", "no_contact"): "back_off",
        ("back_off", "arrived"): "no_contact",
        ("back_off", "unreachable"): "no_contact",
        ("back_off", "timeout"): "no_contact",
        ("close", "settled"): "pull_away",
        ("close", "empty"): "open_empty",
        ("close", "timeout"): "open_empty",
        ("open_empty", "settled"): "grasp_failed",
        ("open_empty", "timeout"): "grasp_failed",
        ("pull_away", "holding"): "done",
        ("pull_away", "lost"): "object_lost",
        ("pull_away", "slipping"): Branch("grip_slipping", action=stop_pulling),
        ("pull_away", "timeout"): Branch("giver_kept", action=stop_pulling),
    }
    return StateMachine(states, table, initial="wait_marker", final=RECEIVER_FINALS,
                        name="receiver", max_chain=sc.fsm.max_chain)
