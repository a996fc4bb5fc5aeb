"""The human-to-robot receiver with the learned detector (``perception.detector.name: dnn``):
the shipped model of the kind by default; bad models exit 2 naming the file."""

from __future__ import annotations

from pathlib import Path

import pytest

from fsm_handover.cli import main
from fsm_handover.perception.dnn_detector import shipped_model

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = str(ROOT / "examples" / "human_to_robot.yaml")


@pytest.mark.parametrize("model", ["missing", "r2r"])
def test_a_bad_model_exits_2_naming_the_file(model, tmp_path, capsys):
    """A missing file, or the robot-to-robot model (CSE/CSI/RB, not bottle/banana)."""
    path = tmp_path / "missing.onnx" if model == "missing" else shipped_model("shaft_r2r")
    rc = main(["run", SCENARIO, "--out", str(tmp_path / "run"),
               "--set", "perception.detector.name=dnn",
               "--set", f"perception.detector.model_path={path}"])
    assert rc == 2
    err = capsys.readouterr().err
    assert str(path) in err
    if model == "r2r":
        assert "bottle" in err
        assert "CSE" in err


@pytest.mark.parametrize(("name", "margin", "want"), [
    ("h2r_color", None, 3), ("oracle", None, 3), ("dnn", None, 8), ("dnn", 5, 5),
    ("h2r_color", 0, 0)])
def test_the_tracker_box_margin_follows_the_detector(name, margin, want):
    """A learned box's edges jitter: the tracker looks 8 px beyond it (3 px beyond a colour
    or oracle box, as before) unless perception.detector.box_margin_px says otherwise."""
    from fsm_handover.scenarios import load_scenario
    from fsm_handover.scenarios.h2r.build import tracker_box_margin_px

    sets = [f"perception.detector.name={name}"]
    if margin is not None:
        sets.append(f"perception.detector.box_margin_px={margin}")
    sc = load_scenario(SCENARIO, sets)
    assert tracker_box_margin_px(sc.perception.detector) == want


def test_a_negative_box_margin_is_refused(tmp_path, capsys):
    rc = main(["run", SCENARIO, "--out", str(tmp_path / "run"),
               "--set", "perception.detector.box_margin_px=-1"])
    assert rc == 2
    assert "box_margin_px" in capsys.readouterr().err
