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
