"""The shipped one-stage robot-to-robot detector on the default install (no torch).

It is evaluated on a small standard set rendered fresh (a seed no training, validation or
test set used) through ``eval-detector --detector dnn`` (no ``--model``: the shipped
model); bad models are refused through the CLI with exit 2 naming the file.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from fsm_handover.cli import main
from fsm_handover.perception.dnn_detector import SHIPPED_MODELS, learned_detector, shipped_model

DATA = Path(__file__).resolve().parent / "data"
FRESH_IMAGES = 8
MAP_BOUND = 0.9
"""On 8 freshly rendered standard images (about 40 boxes) the mAP@0.5 must exceed this. The
model scores 0.997 on the 227-image standard test set; over 300 random 8-image subsets of
it the mAP ranged 0.966-1.0 (1st percentile 0.968; the model card's ``ci_bound``). The bound
sits below that minimum and above what a broken pipeline gives: an untrained or
mis-decoded model scores ~0, CSE and CSI swapped leave at most RB's third plus chance
(< 0.5), and the previous shipped model's subsets went down to 0.889. (On randomised images
the 8-image spread is wider: minimum 0.81, median 0.99, around the held-back set's 0.975.)"""


@pytest.fixture(scope="module")
def fresh(tmp_path_factory):
    out = tmp_path_factory.mktemp("fresh") / "ds"
    argv = ["dataset", "--out", str(out), "--images", str(FRESH_IMAGES), "--seed", "4242",
            "--quiet"]
    assert main(argv) == 0
    return out


def test_shipped_model_and_card_are_in_the_package():
    """The shipped model of the robot-to-robot kind exists, with its card (classes, size)."""
    path = shipped_model("shaft_r2r")
    assert path.name == SHIPPED_MODELS["shaft_r2r"]
    assert path.is_file()
    assert path.stat().st_size <= 15 * 2**20
    assert path.with_suffix(".pt").is_file()  # its weights, for train-detector --init
    card = json.loads(path.with_suffix(".json").read_text())
    assert card["classes"] == ["CSE", "CSI", "RB"]
    assert learned_detector(None).input_size_wh == tuple(card["input_size_wh"])


def test_shipped_detector_finds_the_shafts_on_a_fresh_set(fresh, tmp_path, capsys):
    """eval-detector --detector dnn uses the shipped model; its mAP@0.5 clears the bound."""
    js = tmp_path / "eval.json"
    argv = ["eval-detector", str(fresh), "--split", "all", "--detector", "dnn",
            "--json", str(js), "--quiet"]
    assert main(argv) == 0
    assert "dnn (ours)" in capsys.readouterr().out
    data = json.loads(js.read_text())
    assert data["images"] == FRESH_IMAGES
    assert data["map50"] > MAP_BOUND, data


def _bad(tmp_path: Path, kind: str) -> Path:
    if kind == "missing":
        return tmp_path / "missing.onnx"
    if kind == "two_classes":  # an ONNX YOLO with 2 classes, no card
        return DATA / "yolo_2classes.onnx"
    # the shipped model with a card that claims two classes
    model = tmp_path / "card.onnx"
    shutil.copy(shipped_model("shaft_r2r"), model)
    card = json.loads(shipped_model("shaft_r2r").with_suffix(".json").read_text())
    card["classes"] = ["CSE", "CSI"]
    model.with_suffix(".json").write_text(json.dumps(card))
    return model


@pytest.mark.parametrize("kind", ["missing", "two_classes", "card_classes"])
def test_eval_detector_refuses_a_bad_model_naming_the_file(kind, fresh, tmp_path, capsys):
    """A missing model or one whose classes do not fit CSE/CSI/RB: exit 2, the file named."""
    model = _bad(tmp_path, kind)
    argv = ["eval-detector", str(fresh), "--detector", "dnn", "--model", str(model), "--quiet"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert str(model) in err
    if kind != "missing":
        assert "classes" in err


def test_scenario_with_a_bad_model_path_exits_2(tmp_path, capsys):
    """perception.detector.model_path naming a missing file: the run exits 2 naming it."""
    scenario = Path(__file__).resolve().parents[2] / "examples" / "shaft_handover_cse.yaml"
    model = tmp_path / "nope.onnx"
    argv = ["run", str(scenario), "--set", "perception.detector.name=dnn",
            "--set", f"perception.detector.model_path={model}", "--out", str(tmp_path / "run")]
    assert main(argv) == 2
    assert str(model) in capsys.readouterr().err
