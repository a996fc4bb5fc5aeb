"""The same commands for every scenario kind: run, plot, campaign --sweep, the examples."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from fsm_handover.runner import OUTPUT_FILES, SUMMARY_CORE

ROOT = Path(__file__).resolve().parents[1]
H2R = ROOT / "examples" / "human_to_robot.yaml"
CSI = ROOT / "examples" / "shaft_handover_csi.yaml"
CAMPAIGN_CORE = ("kind", "scenario", "seed", "trials", "success_rate", "success_ci95",
                 "outcomes", "duration_s", "wall_s", "groups")
# a robot-to-robot episode that ends within seconds: nothing to detect
R2R_QUICK = ("scene.shaft_present=false", "perception.detect_retries=0",
             "handover.marker_timeout_s=1", "episode_timeout_s=6")


def cli(*args: str, timeout: float = 600) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "fsm_handover", *map(str, args)],
                          capture_output=True, text=True, timeout=timeout, cwd=ROOT)


def test_h2r_run_writes_the_six_files_and_plot_redraws_them(tmp_path):
    """`run` on the human-to-robot example exits 0 with the common summary; `plot` redraws
    its figures from the trace alone."""
    r = cli("run", H2R, "--out", tmp_path / "run")
    assert r.returncode == 0, r.stdout + r.stderr
    assert "(h2r) seed 0: SUCCESS" in r.stdout
    assert "receiver take_load --released--> retract" in r.stderr
    for name in OUTPUT_FILES:
        assert (tmp_path / "run" / name).stat().st_size > 0, name
    s = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert set(SUMMARY_CORE) <= set(s)
    scenario = json.loads((tmp_path / "run" / "scenario.json").read_text())
    assert (scenario["kind"], scenario["tilt_deg"]) == ("h2r", 30.0)
    r = cli("plot", tmp_path / "run" / "trace.jsonl", "--out", tmp_path / "plots")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "plots" / "forces.png").stat().st_size > 0


def test_run_without_success_exits_1(tmp_path):
    """A robot-to-robot run that ends without a handover exits 1 and names its category."""
    args = [x for o in R2R_QUICK for x in ("--set", o)]
    r = cli("run", CSI, "--out", tmp_path, *args)
    assert r.returncode == 1, r.stdout + r.stderr
    assert "DETECT_FAILED" in r.stdout
    assert json.loads((tmp_path / "summary.json").read_text())["outcome"] == "detect_failed"


@pytest.mark.parametrize(("scenario", "overrides", "sweep", "values"), [
    (CSI, R2R_QUICK, "handover.marker_timeout_s=0.5,1", ["0.5", "1"]),
    (H2R, ("episode_timeout_s=2",), "human.approach_s=0.5,1.0", ["0.5", "1.0"]),
], ids=["shaft_r2r", "h2r"])
def test_campaign_sweep_writes_the_same_summary_for_every_kind(tmp_path, scenario, overrides,
                                                               sweep, values):
    """`campaign --sweep` over a key of each kind: one group per value, one trials.jsonl
    line per trial, the same campaign summary core; exit 1 when not every trial succeeded."""
    args = [x for o in overrides for x in ("--set", o)]
    r = cli("campaign", scenario, "--trials", 1, "--workers", 1, "--sweep", sweep,
            "--out", tmp_path, *args)
    assert r.returncode == 1, r.stdout + r.stderr
    s = json.loads((tmp_path / "summary.json").read_text())
    for key in CAMPAIGN_CORE:
        assert key in s, key
    key = sweep.split("=")[0]
    assert [g["params"] for g in s["groups"]] == [{key: v} for v in values]
    lines = (tmp_path / "trials.jsonl").read_text().splitlines()
    assert len(lines) == 2
    assert {json.loads(x)["kind"] for x in lines} == {s["kind"]}


@pytest.mark.parametrize(("args", "expect"), [
    (("--sweep", "tilt=1,2"), "key 'tilt': --sweep: unknown key"),
    (("--sweep", "human=1,2"), "key 'human': --sweep works on scalar keys only"),
    (("--sweep", "tilt_deg=10,200"), "key 'tilt_deg': expected a value <= 90"),
    (("--trials", "0"), "key '--trials': --trials must be >= 1"),
])
def test_bad_campaign_input_exits_2_before_anything_runs(tmp_path, args, expect):
    """A bad sweep key, a bad sweep value or a bad trial count is exit 2 naming the key, and
    no trial runs."""
    r = cli("campaign", H2R, "--out", tmp_path, *args)
    assert r.returncode == 2, r.stdout + r.stderr
    assert expect in r.stderr, r.stderr
    assert not (tmp_path / "trials.jsonl").exists()


def test_human_to_robot_example_script_runs_to_success(tmp_path):
    """`examples/human_to_robot.py` walks through the API to a successful handover."""
    r = subprocess.run([sys.executable, str(ROOT / "examples" / "human_to_robot.py"),
                        "--out", str(tmp_path)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "success: bottle at tilt 30 deg" in r.stdout
    assert (tmp_path / "summary.json").is_file()


@pytest.mark.slow
def test_cse_example_script_runs_to_success(tmp_path):
    """`examples/shaft_handover_cse.py` hands the CSE shaft over (slow: about a minute)."""
    r = subprocess.run([sys.executable, str(ROOT / "examples" / "shaft_handover_cse.py"),
                        "--out", str(tmp_path)], capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "success:" in r.stdout
