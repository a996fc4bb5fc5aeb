"""Tests of the campaign runner: seeds independent of the worker count, summary figures."""

from __future__ import annotations

import numpy as np

from fsm_handover.campaign import TrialJob, run_trials, summarize, trial_seeds
from fsm_handover.scenarios import get_kind


def fake_trial(job: TrialJob) -> dict:
    """A deterministic stand-in for an episode: outcome drawn from the trial's own seed."""
    rng = np.random.default_rng(job.seed)
    ok = bool(rng.random() < 0.7)
    return {
        "index": job.index,
        "seed": job.seed,
        "success": ok,
        "outcome": "success" if ok else "drop",
        "duration_s": float(rng.uniform(10, 20)),
        "peak_force_N": {"giver": float(rng.uniform(0, 10)), "receiver": 1.0},
    }


def test_seeds_depend_only_on_campaign_seed_and_index():
    """Trial seeds are reproducible and a longer campaign extends a shorter one."""
    assert trial_seeds(5, 4) == trial_seeds(5, 4)
    assert trial_seeds(5, 6)[:4] == trial_seeds(5, 4)
    assert len(set(trial_seeds(5, 100))) == 100
    assert trial_seeds(5, 3) != trial_seeds(6, 3)


def test_same_results_for_any_worker_count():
    """One worker and two workers give the same per-trial results, in job order."""
    jobs = [TrialJob("x.yaml", s, i) for i, s in enumerate(trial_seeds(11, 6))]
    one = run_trials(fake_trial, jobs, workers=1, progress=False)
    two = run_trials(fake_trial, jobs, workers=2, progress=False)
    assert one == two
    assert [r["index"] for r in two] == list(range(6))


def test_summary_counts_and_interval():
    """The summary counts outcomes and gives the rate with a Wilson interval around it."""
    trials = [fake_trial(TrialJob("x", s, i)) for i, s in enumerate(trial_seeds(2, 40))]
    s = summarize(trials, get_kind("shaft_r2r"))
    wins = sum(t["success"] for t in trials)
    assert s["trials"] == 40
    assert s["success_rate"] == wins / 40
    assert s["success_ci95"][0] < s["success_rate"] < s["success_ci95"][1]
    assert sum(s["outcomes"].values()) == 40
    assert s["peak_force_N"]["max"] == max(max(t["peak_force_N"].values()) for t in trials)
