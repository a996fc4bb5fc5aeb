"""Executors: the same campaign with Ray tasks and with the process pool, with one or two
workers, gives the same trials.jsonl and summary.json up to the run fields."""

from __future__ import annotations

import json
from pathlib import Path

import dice_kind  # noqa: F401 - registers the `dice` kind
import pytest
from run_fields import strip

from fsm_handover.campaign import run_campaign

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def campaign_files(out: Path) -> tuple[list, dict]:
    lines = (out / "trials.jsonl").read_text().splitlines()
    return [strip(json.loads(line)) for line in lines], strip(
        json.loads((out / "summary.json").read_text()))


def run(path: Path, out: Path, **kw) -> tuple[list, dict]:
    run_campaign(path, out_dir=out, progress=False, report=False, **kw)
    return campaign_files(out)


def test_ray_and_the_process_pool_give_identical_campaigns(tmp_path):
    """A swept campaign (2 groups x 5 trials) on a local Ray instance with 2 CPUs and in the
    process pool with 2 workers: identical trials.jsonl (index order) and summary (the
    process pool with 1 and 2 workers: tests/test_campaign.py)."""
    pytest.importorskip("ray")
    path = tmp_path / "dice.yaml"
    path.write_text("kind: dice\n")
    kw = {"trials": 5, "sweep": "p_success=0.3,0.8", "seed": 4}
    ray_trials, ray_summary = run(path, tmp_path / "ray", executor="ray", workers=2, **kw)
    pool_trials, pool_summary = run(path, tmp_path / "pool", workers=2, **kw)
    assert [t["index"] for t in ray_trials] == list(range(10))
    assert ray_trials == pool_trials
    assert ray_summary == pool_summary
    assert [g["trials"] for g in ray_summary["groups"]] == [5, 5]
    assert json.loads((tmp_path / "ray" / "summary.json").read_text())["executor"] == "ray"


@pytest.mark.slow
def test_ray_and_the_process_pool_give_identical_h2r_campaigns(tmp_path):
    """Three human-to-robot trials (real episodes) with Ray and with the process pool."""
    pytest.importorskip("ray")
    path = EXAMPLES / "human_to_robot.yaml"
    a = run(path, tmp_path / "ray", executor="ray", workers=2, trials=3)
    b = run(path, tmp_path / "proc", workers=2, trials=3)
    assert a == b
