"""Robot-to-human episodes end to end, judged from the simulator's truth: a steady person
takes the shaft (CI), one that never takes it leaves it in the giver's hand (CI), and each
behaviour ends in the outcome it sets up (slow)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from fsm_handover import load_scenario, run_episode
from fsm_handover.runner import OUTPUT_FILES, SUMMARY_CORE
from fsm_handover.trace import TransitionRecord

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "robot_to_human.yaml"


def _giver_path(records) -> list[tuple[str, str, str]]:
    return [(r.source, r.outcome, r.target) for r in records
            if isinstance(r, TransitionRecord) and r.agent == "giver" and "." not in r.source
            and "." not in r.target]


def test_steady_person_takes_the_shaft(tmp_path):
    """A steady person: the giver sees the hand, plans, grasps, carries, releases only when
    its f_x passes -3 N while the person's grip holds the shaft (true pull above the dead
    zone), retreats; the person holds it, without slip, for over 1 s; no robot-person
    contact; the six files are written."""
    sc = load_scenario(EXAMPLE)
    res = run_episode(sc, out_dir=tmp_path)
    s = res.summary
    assert s["outcome"] == "success", {k: s[k] for k in ("outcome", "finals", "events")}
    assert _giver_path(res.records) == [
        ("detect", "found", "plan_exchange"), ("plan_exchange", "planned", "grasp"),
        ("grasp", "grasped", "transport"), ("transport", "arrived", "hold"),
        ("hold", "pulled", "release"), ("release", "settled", "retreat"),
        ("retreat", "arrived", "done")]
    assert s["released_while_human_held"] is True
    assert s["release_force_N"] < -3.0
    assert 0.0 <= s["giver_hold_noise_N"] <= sc.handover.noise_limit_N  # trusted estimate
    assert 3.0 < s["pull_at_release_N"] < s["pull_peak_N"]
    assert s["held_after_release_s"] >= 1.0
    assert s["max_slip_m"] < 0.01
    assert s["robot_human_contacts"] == []
    assert not s["object_dropped"]
    assert s["plan_feasible"] is True
    assert s["hand_locate_error_m"] < 0.06
    assert s["affordance_gap_m"] >= 0.05
    assert 0.0 < s["time_touch_to_release_s"] < 3.0
    assert s["max_grip_force_50ms_N"] < sc.handover.pull_bound_N
    assert s["max_grip_force_50ms_N"] <= s["max_grip_force_N"]
    # the exchange follows the seen hand (not a constant): its xy lies on the line to it
    ex, hand = s["exchange_xyz_m"], s["hand_seen_base_m"]
    cross = ex[0] * hand[1] - ex[1] * hand[0]
    assert abs(cross) < 0.02 * (ex[0] ** 2 + ex[1] ** 2) ** 0.5 + 1e-9
    for name in OUTPUT_FILES:
        assert (tmp_path / name).stat().st_size > 0, name
    written = json.loads((tmp_path / "summary.json").read_text())
    assert set(SUMMARY_CORE) <= set(written)
    assert written["kind"] == "r2h"


def test_person_who_never_takes_leaves_it_held():
    """A person who never reaches: the giver's hold times out, it keeps holding the shaft
    rigidly (receiver_absent), never opens, nothing drops: `not_taken`."""
    sc = load_scenario(EXAMPLE, ["human.behaviour=never_takes", "handover.hold_timeout_s=3"])
    res = run_episode(sc, seed=1)
    s = res.summary
    assert s["outcome"] == "not_taken", {k: s[k] for k in ("outcome", "finals", "events")}
    assert s["finals"] == {"giver": "receiver_absent"}
    assert ("hold", "timeout", "receiver_absent") in _giver_path(res.records)
    assert s["t_giver_released_s"] is None
    assert not s["object_dropped"]
    assert s["human_grips"] == 0
    assert s["robot_human_contacts"] == []


# seeds chosen at random once; each behaviour's expected outcome from the kind
BEHAVIOURS = ["steady", "hesitant", "weak_then_strong", "sideways", "takes_and_lets_go",
              "never_takes"]


@pytest.mark.slow
@pytest.mark.parametrize("behaviour", BEHAVIOURS)
def test_each_behaviour_ends_as_it_sets_up(behaviour):
    """Every behaviour on two seeds: its expected outcome (success; not_taken for a person
    who never takes it), never a drop, a premature release or a robot-person contact; a
    weak first pull does not release; a person who lets go is not dropped on."""
    for seed in (3, 4):
        sc = load_scenario(EXAMPLE, [f"human.behaviour={behaviour}"])
        s = run_episode(sc, seed=seed).summary
        assert s["outcome"] == s["expected_outcome"], (seed, s["outcome"], s["events"])
        assert not s["object_dropped"]
        assert s["robot_human_contacts"] == []
        assert s["released_while_human_held"] in (True, None)
        if behaviour == "takes_and_lets_go":
            assert s["human_grips"] == 2
        if behaviour == "weak_then_strong":
            closed = next(t for t, ph, _ in s["human_phases"] if ph == "pull")
            assert s["t_giver_released_s"] - closed > sc.human.weak_s


@pytest.mark.slow
def test_steady_campaign_hands_over_nearly_always(tmp_path):
    """The issue's protocol: 100 steady trials with random hand places, at least 95
    successes, and no drop, no premature release, no robot-person contact."""
    from fsm_handover import run_campaign

    s = run_campaign(str(EXAMPLE), trials=100, workers=2, seed=15, out_dir=tmp_path)
    assert s["success_rate"] >= 0.95, s["outcomes"]
    assert s["drops"] == 0
    assert s["premature_releases"] == 0
    assert s["robot_human_contact_trials"] == 0


@pytest.mark.slow
def test_every_behaviour_in_a_20_trial_group_fails_safe(tmp_path):
    """20 trials per behaviour: across all of them no drop, no premature release, no
    robot-person contact; a person who never takes it leaves it held (`not_taken`)."""
    from fsm_handover import run_campaign

    s = run_campaign(str(EXAMPLE), trials=20, workers=2, seed=16, out_dir=tmp_path,
                     sweep=f"human.behaviour={','.join(BEHAVIOURS)}")
    assert s["drops"] == 0
    assert s["premature_releases"] == 0
    assert s["robot_human_contact_trials"] == 0
    never = next(g for g in s["groups"] if g["params"]["human.behaviour"] == "never_takes")
    assert set(never["outcomes"]) == {"not_taken"}
