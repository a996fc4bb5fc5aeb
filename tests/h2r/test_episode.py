"""Whole human-to-robot episodes and campaigns through the one loop and campaign."""

import json
from pathlib import Path

import numpy as np
import pytest

from fsm_handover import run_episode, selftest
from fsm_handover.runner import OUTPUT_FILES, SUMMARY_CORE
from fsm_handover.scenarios import load_scenario
from fsm_handover.trace import SignalRecord, TransitionRecord, read_trace

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "human_to_robot.yaml"


def test_episode_succeeds_and_writes_the_run_files(tmp_path):
    """The example's episode hands the bottle over (judged from the truth) and writes the
    six files of every run, with the common summary core."""
    res = run_episode(load_scenario(EXAMPLE), seed=1, out_dir=tmp_path)
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["outcome"] == "success", s
    assert s["finals"] == {"receiver": "done"}
    assert s["human_contacts"] == []
    assert s["wrong_contacts"] == []
    assert s["human_release"] is not None
    for key in SUMMARY_CORE:
        assert key in s, key
    assert s["kind"] == "h2r"
    assert s["seed"] == 1
    for name in OUTPUT_FILES:
        assert (tmp_path / name).stat().st_size > 0, name
    records = read_trace(tmp_path / "trace.jsonl")
    assert records == res.records
    assert {r.agent for r in records if isinstance(r, TransitionRecord)} == {"receiver",
                                                                           "human"}
    panels = [r for r in records if isinstance(r, SignalRecord) and r.name == "force_panel"]
    assert [p.value[0] for p in panels] == ["load_N"]
    assert sum(s["profile_s"].values()) == pytest.approx(s["wall_s"], abs=0.02)
    assert s["observer_force_error_N"]["receiver"]["n"] > 10
    # while the human presents the object and the robot has not touched it, the human's
    # grip carries its weight, in truth (10 ms means of the constraint force)
    t_touch = min((tr.t_s for tr in records if isinstance(tr, TransitionRecord)
                   and tr.agent == "receiver" and tr.source == "reach"), default=None)
    support = [r.value for r in records if isinstance(r, SignalRecord) and r.agent == "human"
               and r.name == "true_support_N" and 1.0 < r.t_s < t_touch - 0.5]
    assert len(support) > 5
    assert np.median(support) == pytest.approx(s["object_weight_N"], rel=0.03)
    assert "h2r/receiver" not in (tmp_path / "machines.mmd").read_text()  # titled by agent
    assert "%% receiver" in (tmp_path / "machines.mmd").read_text()


def test_same_seed_same_trace(tmp_path):
    """The same seed gives the same trace, record for record."""
    sc = load_scenario(EXAMPLE, ["episode_timeout_s=4"])
    a = run_episode(sc, seed=3).records
    b = run_episode(sc, seed=3).records
    assert a == b


def test_episode_timeout_is_an_outcome():
    """An episode that ends before the machine does is judged `episode_timeout`, the machine
    stopped without a crash."""
    s = run_episode(load_scenario(EXAMPLE, ["episode_timeout_s=1"]), seed=1).summary
    assert s["outcome"] == "episode_timeout"
    assert s["finals"] == {"receiver": None}
    assert s["duration_s"] == pytest.approx(1.0, abs=2e-3)


def test_load_felt_at_release_is_the_objects_weight():
    """In the ideal world, the load the receiver's observer feels when it decides the human
    has let go matches the simulator's object weight within 10 % (a lying bottle, held off its
    grip point)."""
    s = run_episode(load_scenario(EXAMPLE, ["tilt_deg=90", "reality.profile=ideal",
                                            "controllers.friction_compensation=false"]),
                    seed=213907198).summary
    assert s["success"], s
    w = s["object_weight_N"]
    assert w > 2.0
    assert abs(s["load_at_release_N"] - w) <= 0.1 * w, s


def test_friction_compensation_keeps_the_lab_load_estimate_near_the_truth():
    """Under `lab` the UR3's current-based torques carry its joint friction (the stated model
    times a seeded per-joint factor the robot does not know). With the stated model fed
    forward from the commanded joint velocity, the load estimate's error against the true
    force of the robot on the object stays within 2 N (median) while the robot touches the
    object; without it the same episode's median error was 9.3 N (p95 12.7 N)."""
    s = run_episode(load_scenario(EXAMPLE, ["tilt_deg=90"]), seed=213907198).summary
    assert s["success"], s
    err = s["observer_force_error_N"]["receiver"]
    assert err["n"] > 100
    assert err["median"] <= 2.0, err


def check_sweep(s: dict, trials: int) -> None:
    """The selftest's targets for every tilt (success >= 90 %, no trial touching the human,
    median detection to grasp <= 5 s simulated), the paper's figures beside them."""
    assert [g["params"]["tilt_deg"] for g in s["groups"]] == ["0", "30", "60", "90", "random"]
    assert [g["paper_success_rate"] for g in s["groups"]] == [0.81, 0.77, 0.54, 0.0, 0.63]
    assert [g["trials"] for g in s["groups"]] == [trials] * 5
    rows = selftest.check(selftest.headline("h2r_tilt"), s)
    assert {r.group for r in rows} == {f"tilt_deg={t}" for t in ("0", "30", "60", "90", "random")}
    assert all(r.ok for r in rows), selftest.format_rows(rows)


def test_short_tilt_sweep_meets_the_targets(tmp_path):
    """5 trials per tilt (CI), the selftest's short version: every target met (>= 90 % with
    5 trials is 5 of 5); one trials.jsonl line per trial."""
    s, _ = selftest.run_headline(selftest.headline("h2r_tilt"), slow=False, workers=2,
                                 out_dir=tmp_path)
    check_sweep(s, 5)
    lines = (tmp_path / "trials.jsonl").read_text().splitlines()
    assert len(lines) == 25
    assert json.loads((tmp_path / "summary.json").read_text())["groups"] == s["groups"]


@pytest.mark.slow
def test_tilt_sweep_meets_the_targets(tmp_path):
    """The original protocol, 100 trials per tilt (slow: about 27 min on 2 cores)."""
    s, _ = selftest.run_headline(selftest.headline("h2r_tilt"), slow=True, workers=2,
                                 out_dir=tmp_path)
    check_sweep(s, 100)
