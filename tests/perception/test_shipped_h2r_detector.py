"""The shipped one-stage human-to-robot detector (bottle, banana) on the default install.

It is evaluated on a small standard h2r set rendered fresh (a seed no training, validation
or test set used) through ``eval-detector --detector dnn`` (no ``--model``: the dataset's
classes pick the h2r kind's shipped model); one human-to-robot episode runs with it.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from fsm_handover.cli import main
from fsm_handover.perception.detection import H2R_CLASSES
from fsm_handover.perception.dnn_detector import SHIPPED_MODELS, learned_detector, shipped_model

ROOT = Path(__file__).resolve().parents[2]
FRESH_IMAGES = 10
MAP_BOUND = 0.8
"""On 10 freshly rendered standard images (one object each) the mAP@0.5 must exceed this.
The model scores 0.997 on the 340-image standard test split; over 300 random 10-image
subsets of it the mAP ranged 0.833-1.0 (1st percentile 0.899, median 1.0). The bound sits
below that minimum and far above what a broken pipeline gives: an untrained or mis-decoded
model scores ~0, the two classes swapped score 0."""


@pytest.fixture(scope="module")
def fresh(tmp_path_factory):
    out = tmp_path_factory.mktemp("fresh_h2r") / "ds"
    argv = ["dataset", "--kind", "h2r", "--out", str(out), "--images", str(FRESH_IMAGES),
            "--seed", "4242", "--quiet"]
    assert main(argv) == 0
    return out


def test_shipped_h2r_model_and_card_are_in_the_package():
    path = shipped_model("h2r")
    assert path.name == SHIPPED_MODELS["h2r"]
    assert path.stat().st_size <= 15 * 2**20
    assert path.with_suffix(".pt").is_file()  # its weights, for train-detector --init
    card = json.loads(path.with_suffix(".json").read_text())
    assert tuple(card["classes"]) == H2R_CLASSES
    assert 0.0 < card["score_threshold"] < 1.0
    det = learned_detector(None, "h2r", H2R_CLASSES, conf_threshold=None)
    assert det.input_size_wh == tuple(card["input_size_wh"])
    assert det.conf_threshold == card["score_threshold"]


def test_shipped_h2r_detector_finds_the_objects_on_a_fresh_set(fresh, tmp_path, capsys):
    js = tmp_path / "eval.json"
    argv = ["eval-detector", str(fresh), "--split", "all", "--detector", "dnn",
            "--json", str(js), "--quiet"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "bottle" in out
    data = json.loads(js.read_text())
    assert data["images"] == FRESH_IMAGES
    assert data["map50"] > MAP_BOUND, data


def test_an_h2r_episode_with_the_learned_detector(tmp_path):
    """The receiver detects with the shipped model (no model_path) and hands over."""
    out = tmp_path / "run"
    rc = main(["run", str(ROOT / "examples" / "human_to_robot.yaml"), "--seed", "1",
               "--out", str(out), "--set", "perception.detector.name=dnn"])
    scenario = json.loads((out / "scenario.json").read_text())
    assert scenario["perception"]["detector"]["name"] == "dnn"
    summary = json.loads((out / "summary.json").read_text())
    assert summary["t_detected_s"] is not None
    assert summary["outcome"] == "success", summary.get("failure")
    assert rc == 0
