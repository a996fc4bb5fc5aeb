"""The human-to-robot receiver machine, as data.

DetectObject -> Track -> Reach -> Grasp -> TakeLoad -> Retract -> done. An object that moves
during the reach (Reach ``moved``) is tracked again; a grasp that closes on nothing the first
time (Grasp ``retry``) backs off (BackOff) and tracks again. Failures before the object is
held lead to SafeRetreat (open, back away), later ones to SafeHold (keep the grip); both end
in the final state ``failed``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from fsm_handover.machine import StateMachine
from fsm_handover.states.h2r.detect_object import DetectObject
from fsm_handover.states.h2r.grasp import Grasp
from fsm_handover.states.h2r.reach import Reach
from fsm_handover.states.h2r.retract import Retract
from fsm_handover.states.h2r.safe_stop import BackOff, SafeHold, SafeRetreat
from fsm_handover.states.h2r.take_load import TakeLoad
from fsm_handover.states.h2r.track import Track

TRANSITIONS: dict[tuple[str, str], str] = {
    ("detect", "detected"): "track",
    ("detect", "timeout"): "safe_retreat",
    ("track", "still"): "reach",
    ("track", "lost_track"): "safe_retreat",
    ("track", "timeout"): "safe_retreat",
    ("reach", "reached"): "grasp",
    ("reach", "moved"): "track",
    ("reach", "unreachable"): "safe_retreat",
    ("reach", "wrong_contact"): "safe_retreat",
    ("reach", "timeout"): "safe_retreat",
    ("grasp", "grasped"): "take_load",
    ("grasp", "retry"): "back_off",
    ("back_off", "done"): "track",
    ("back_off", "timeout"): "safe_retreat",
    ("grasp", "miss"): "safe_retreat",
    ("grasp", "partial_grip"): "safe_hold",
    ("grasp", "wrong_contact"): "safe_retreat",
    ("grasp", "wrong_contact_gripping"): "safe_hold",
    ("grasp", "timeout"): "safe_retreat",
    ("grasp", "timeout_touching"): "safe_hold",
    ("take_load", "released"): "retract",
    ("take_load", "dropped"): "safe_retreat",
    ("take_load", "timeout"): "safe_hold",
    ("retract", "done"): "done",
    ("retract", "dropped"): "safe_retreat",
    ("retract", "tug"): "safe_hold",
    ("retract", "timeout"): "safe_hold",
    ("safe_retreat", "done"): "failed",
    ("safe_retreat", "timeout"): "failed",
    ("safe_hold", "done"): "failed",
}


def build_receiver_machine(params: Mapping[str, Mapping[str, Any]] | None = None,
                           reach_state: Any | None = None, *, max_chain: int = 32
                           ) -> StateMachine:
    """The receiver machine; ``params[state_name]`` are keyword arguments of that state;
    ``reach_state`` replaces the QP Reach (e.g. a policy reach, same outcomes)."""
    p = {k: dict(v) for k, v in (params or {}).items()}
    states = [
        DetectObject(**p.get("detect", {})),
        Track(**p.get("track", {})),
        reach_state if reach_state is not None else Reach(**p.get("reach", {})),
        Grasp(**p.get("grasp", {})),
        TakeLoad(**p.get("take_load", {})),
        Retract(**p.get("retract", {})),
        BackOff(**p.get("back_off", {})),
        SafeRetreat(**p.get("safe_retreat", {})),
        SafeHold(**p.get("safe_hold", {})),
    ]
    reach = states[2]
    # a reach that does not watch the object (a policy) has no ``moved`` edge
    table = {k: v for k, v in TRANSITIONS.items()
             if k[0] != "reach" or k[1] in (*reach.outcomes, "timeout")}
    return StateMachine(states, table, initial="detect", final=("done", "failed"),
                        name="receiver", max_chain=max_chain)
