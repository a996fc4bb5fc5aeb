"""The human-to-robot judge's categories, from the truth at an episode's end."""

from __future__ import annotations

import pytest

from fsm_handover.scenarios.h2r import OUTCOMES, judge_outcome

BASE = dict(fault=False, touched=False, machine_outcome="failed", in_hand=False,
            released=True, release_reason=None, human_away_holding=False, on_floor=False,
            failure=None)


@pytest.mark.parametrize(("change", "want"), [
    ({"machine_outcome": "done", "in_hand": True, "release_reason": "load_taken"}, "success"),
    ({"fault": True, "machine_outcome": "done", "in_hand": True}, "fault"),
    ({"touched": True, "machine_outcome": "done", "in_hand": True}, "wrong_contact"),
    # a fault never masks a safety outcome
    ({"touched": True, "fault": True}, "wrong_contact"),
    ({"fault": True, "release_reason": "pulled", "on_floor": True}, "robot_dropped"),
    ({"release_reason": "early", "on_floor": True}, "human_let_go_early"),
    ({"human_away_holding": True, "released": False, "failure": "grasp:miss"}, "human_kept"),
    # the person let go because of the robot and the object fell: the robot's drop, whatever
    # the machine then did (a palm that lifted the object out of the person's hand and let it
    # slide off was judged `lost_track` before, by the machine's later failure)
    ({"release_reason": "pulled", "on_floor": True, "failure": "grasp:wrong_contact"},
     "robot_dropped"),
    ({"release_reason": "load_taken", "on_floor": True, "failure": "track:lost_track"},
     "robot_dropped"),
    ({"release_reason": "late", "on_floor": True, "failure": "take_load:dropped"},
     "robot_dropped"),
    # an arm link touched while the hand gripped: the machine kept the grip, the robot holds
    # the object the person let go of on the closing's pull; its own category, not a bare
    # failure reason
    ({"release_reason": "pulled", "in_hand": True, "failure": "grasp:wrong_contact_gripping"},
     "wrong_contact"),
    # still held by the person, or caught off the floor: not a drop
    ({"release_reason": None, "released": False, "failure": "track:lost_track"},
     "lost_track"),
    ({"release_reason": "load_taken", "failure": "take_load:timeout"}, "timeout_take_load"),
    # a grasp that timed out with the hand on the object (kept closed, not opened): the
    # same category as one that timed out on nothing
    ({"release_reason": "pulled", "in_hand": True, "failure": "grasp:timeout_touching"},
     "timeout_grasp"),
    ({"failure": "grasp:timeout"}, "timeout_grasp"),
    # settled on the object without a grip, the hand kept closed: a miss, unless the object
    # then fell (the drop is judged first)
    ({"release_reason": None, "released": False, "failure": "grasp:partial_grip"}, "miss"),
    ({"release_reason": "pulled", "on_floor": True, "failure": "grasp:partial_grip"},
     "robot_dropped"),
    ({"machine_outcome": "done", "release_reason": "load_taken"}, "miss"),
    ({"machine_outcome": None, "released": False}, "episode_timeout"),
])
def test_outcome(change, want):
    assert want in OUTCOMES
    assert judge_outcome(**{**BASE, **change}) == want
