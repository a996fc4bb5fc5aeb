"""Smoke tests of benchmarks/episode_speed.py and benchmarks/render_paths.py: a --quick run
ends with the JSON object each promises."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from fsm_handover.runner import PROFILE_PHASES

BENCH = Path(__file__).resolve().parents[2] / "benchmarks"


def _last_json(script: str, *args: str) -> dict:
    proc = subprocess.run([sys.executable, str(BENCH / script), "--quick", *args],
                          capture_output=True, text=True, timeout=600, check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_episode_speed_quick_prints_rounds_and_their_ratio():
    """One quick round: both rates positive, the ratio their quotient, the episode's profile
    with every phase adding up to its wall time."""
    out = _last_json("episode_speed.py", "--rounds", "1")
    (row,) = out["rounds"]
    assert row["rtf"] > 0
    assert row["rtf_two_robots"] > 0
    assert row["ratio"] == pytest.approx(row["rtf"] / row["rtf_two_robots"], abs=2e-3)
    assert tuple(row["profile_s"]) == PROFILE_PHASES
    assert sum(row["profile_s"].values()) == pytest.approx(row["wall_s"], abs=0.02)
    assert out["median"]["ratio"] == row["ratio"]


def test_render_paths_quick_compares_every_path():
    """Every TinyRenderer path renders the quick views; the segmentation flag leaves the
    image unchanged, and so does the frustum culling; shadows change it; the marker is found
    at full resolution."""
    out = _last_json("render_paths.py")
    paths = out["paths"]
    assert {"tiny_640x480", "tiny_640x480_seg", "tiny_640x480_shadow", "tiny_320x240"} <= set(
        paths)
    assert paths["tiny_640x480_seg"]["pixels_differ"]["max"] == 0.0
    assert paths["tiny_640x480_culled"]["pixels_differ"]["max"] == 0.0
    assert paths["tiny_320x240_culled"]["pos_err_mm"] == paths["tiny_320x240"]["pos_err_mm"]
    assert paths["tiny_640x480_shadow"]["pixels_differ"]["median"] > 0.0
    assert paths["tiny_640x480"]["found"] == out["views"]
    assert paths["tiny_640x480"]["pos_err_mm"]["max"] < 10.0
