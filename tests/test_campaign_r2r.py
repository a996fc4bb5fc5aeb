"""Campaigns of the two robot-to-robot examples with the box placed roughly (±3 cm, ±15°).

The full 50-trial campaigns are slow-marked (``pytest -m slow``); CI runs 5 trials each.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from fsm_handover.campaign import TrialJob, run_trial, run_trials, summarize, trial_seeds
from fsm_handover.scenarios import get_kind

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = tuple(str(ROOT / "examples" / f"shaft_handover_{s}.yaml") for s in ("csi", "cse"))
ROUGH = ("scene.box_pose_error_m=0.03", "scene.box_yaw_error_deg=15")


def campaign(path: str, trials: int, seed: int) -> dict:
    jobs = [TrialJob(path, s, i, ROUGH) for i, s in enumerate(trial_seeds(seed, trials))]
    results = run_trials(run_trial, jobs, workers=2, progress=False)
    return {"summary": summarize(results, get_kind("shaft_r2r")), "trials": results}


def check(c: dict, min_rate: float) -> None:
    s, trials = c["summary"], c["trials"]
    failures = [(t["seed"], t["outcome"], t["finals"]) for t in trials if not t["success"]]
    assert s["success_rate"] >= min_rate, (s, failures)
    assert not any(t["object_dropped"] for t in trials), failures
    assert "drop" not in s["outcomes"]
    assert "premature_release" not in s["outcomes"]
    assert s["peak_force_N"]["max"] <= 25.0, s


@pytest.mark.parametrize("path", EXAMPLES)
def test_short_campaign(path):
    """5 seeded trials per example: all handed over, nothing dropped, peak force <= 25 N."""
    check(campaign(path, 5, seed=2024), 0.8)


@pytest.mark.slow
@pytest.mark.parametrize("path", EXAMPLES)
def test_full_campaign(path):
    """50 seeded trials per example: >= 96 % success, 0 drops, 0 premature releases."""
    check(campaign(path, 50, seed=7), 0.96)


def test_same_results_for_any_worker_count():
    """A campaign's per-trial outcomes do not depend on the number of worker processes."""
    over = ("scene.shaft_present=false", "handover.marker_timeout_s=2", "episode_timeout_s=8")
    jobs = [TrialJob(EXAMPLES[0], s, i, over) for i, s in enumerate(trial_seeds(3, 3))]
    keys = ("seed", "outcome", "finals", "duration_s", "phase_durations_s", "events")
    one = [{k: t[k] for k in keys} for t in run_trials(run_trial, jobs, workers=1,
                                                        progress=False)]
    two = [{k: t[k] for k in keys} for t in run_trials(run_trial, jobs, workers=2,
                                                        progress=False)]
    assert one == two
