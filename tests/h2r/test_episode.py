"""A whole human-to-robot episode in the simulator."""

import json

import pytest

from fsm_handover.h2r import load_h2r_scenario, run_h2r_episode, run_h2r_sweep
from fsm_handover.trace import read_trace

EXAMPLE = "examples/human_to_robot.yaml"


def test_episode_runs_to_an_outcome_and_writes_the_trace(tmp_path):
    """One episode ends with a truth-judged outcome, a trace and a summary file."""
    res = run_h2r_episode(load_h2r_scenario(EXAMPLE), 1, tmp_path)
    assert res["outcome"] in {"success", "wrong_contact", "miss", "unreachable", "lost_track",
                              "timeout_track", "timeout_reach", "timeout_detect", "fault",
                              "episode_timeout", "timeout_grasp", "timeout_take_load"}
    assert json.loads((tmp_path / "summary.json").read_text())["seed"] == 1
    assert any(getattr(r, "agent", "") == "receiver" for r in read_trace(tmp_path / "trace.jsonl"))


def test_same_seed_same_trace(tmp_path):
    """The same seed gives the same trace, record for record."""
    sc = load_h2r_scenario(EXAMPLE, ["episode_timeout_s=4"])
    run_h2r_episode(sc, 3, tmp_path / "a")
    run_h2r_episode(sc, 3, tmp_path / "b")
    assert read_trace(tmp_path / "a" / "trace.jsonl") == read_trace(tmp_path / "b" / "trace.jsonl")


def test_load_felt_at_release_is_the_objects_weight():
    """The load the receiver's observer feels when it decides the human has let go matches
    the simulator's object weight within 10 % (a lying bottle, held off its grip point)."""
    res = run_h2r_episode(load_h2r_scenario(EXAMPLE, ["tilt_deg=90"]), 213907198)
    assert res["success"], res
    w = res["object_weight_N"]
    assert w > 2.0
    assert abs(res["load_at_release_N"] - w) <= 0.1 * w, res


def check_sweep(s: dict) -> None:
    for g in s["groups"]:
        assert g["success_rate"] >= 0.9, g
        assert g["human_contact_trials"] == 0, g
        assert g["time_to_grasp_s"] is not None, g
        assert g["time_to_grasp_s"] <= 5.0, g


def test_short_tilt_sweep_meets_the_targets(tmp_path):
    """5 trials per tilt (CI): >= 90 % success each, no human contact, median grasp time
    <= 5 s of simulated time."""
    check_sweep(run_h2r_sweep(EXAMPLE, [], "tilt_deg=0,30,60,90,random", 5, 2, 0, tmp_path,
                              progress=False))


@pytest.mark.slow
def test_tilt_sweep_meets_the_targets(tmp_path):
    """The original protocol, 100 trials per tilt (slow: about 27 min on 2 cores)."""
    check_sweep(run_h2r_sweep(EXAMPLE, [], "tilt_deg=0,30,60,90,random", 100, 2, 0, tmp_path,
                              progress=False))
