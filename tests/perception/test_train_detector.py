"""Smoke runs of ``fsm-handover train-detector`` (the learn extra; marker ``train``, not in CI).

One epoch of each architecture on a tiny rendered set: the command writes an ONNX model and
its card, the curve log has the epoch, and the exported model runs in the run-time adapter
(OpenCV DNN for yolo, onnxruntime for frcnn) with the training classes.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from fsm_handover.cli import main

pytestmark = pytest.mark.train


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    pytest.importorskip("torch")
    out = tmp_path_factory.mktemp("tiny") / "ds"
    argv = ["dataset", "--out", str(out), "--images", "6", "--seed", "9", "--randomize", "--quiet"]
    assert main(argv) == 0
    return out


@pytest.mark.parametrize("arch", ["yolo", "frcnn"])
def test_one_epoch_trains_exports_and_runs(arch, tiny, tmp_path, capsys):
    """One epoch: model + card + curve written; the model runs in its run-time adapter."""
    model = tmp_path / f"{arch}.onnx"
    argv = ["train-detector", str(tiny), "--arch", arch, "--out", str(model), "--epochs", "1",
            "--batch", "2"]
    assert main(argv) == 0
    card = json.loads(model.with_suffix(".json").read_text())
    assert card["arch"] == arch
    assert card["classes"] == ["CSE", "CSI", "RB"]
    assert card["epochs"] == 1
    curve = [json.loads(x) for x in model.with_suffix(".log.jsonl").read_text().splitlines()]
    assert curve[0]["epoch"] == 1
    assert np.isfinite(curve[0]["loss"])
    assert 0.0 <= curve[0]["val_map50"] <= 1.0
    from fsm_handover.perception.dataset import load_split
    from fsm_handover.perception.evaluation import make_detector

    if arch == "yolo":
        from fsm_handover.perception.dnn_detector import learned_detector

        det = learned_detector(model)
        assert det.input_size_wh == tuple(card["input_size_wh"])
    else:
        pytest.importorskip("onnxruntime")
        det = make_detector("frcnn_onnx", model_path=model)
    dets = det.detect(load_split(tiny, "all")[0].load_rgb())
    assert all(d.class_name in card["classes"] for d in dets)


def test_h2r_dataset_trains_a_bottle_banana_model(tmp_path, capsys):
    """The classes come from the dataset (bottle, banana), the input size from --input; the
    model is then the kind's: the h2r scenario's dnn detector loads it."""
    pytest.importorskip("torch")
    ds = tmp_path / "h2r"
    assert main(["dataset", "--kind", "h2r", "--out", str(ds), "--images", "6", "--seed",
                 "9", "--randomize", "--quiet"]) == 0
    model = tmp_path / "h2r.onnx"
    assert main(["train-detector", str(ds), "--out", str(model), "--epochs", "1",
                 "--batch", "2", "--input", "256x192"]) == 0
    card = json.loads(model.with_suffix(".json").read_text())
    assert card["classes"] == ["bottle", "banana"]
    assert card["input_size_wh"] == [256, 192]
    from fsm_handover.perception.detection import H2R_CLASSES
    from fsm_handover.perception.dnn_detector import learned_detector

    det = learned_detector(model, "h2r", H2R_CLASSES)
    assert det.input_size_wh == (256, 192)
    assert main(["train-detector", str(ds), "--out", str(model), "--input", "250x192"]) == 2
    assert "multiples of 32" in capsys.readouterr().err


def test_the_time_budget_stops_training_within_an_epoch(tiny, tmp_path, monkeypatch):
    """--minutes ends training at the step where the budget is spent, not at the end of the
    epoch: with a budget shorter than one step, the first epoch stops after one of its
    steps (6 images, 4 of them for training, batch 1) and records how many it took."""
    model = tmp_path / "budget.onnx"
    argv = ["train-detector", str(tiny), "--arch", "yolo", "--out", str(model), "--epochs",
            "3", "--batch", "1", "--minutes", "0.00001"]
    assert main(argv) == 0
    curve = [json.loads(x) for x in model.with_suffix(".log.jsonl").read_text().splitlines()]
    assert [r["epoch"] for r in curve] == [1]
    assert curve[0]["steps"] == 1
    assert json.loads(model.with_suffix(".json").read_text())["epochs"] == 1


def test_init_fine_tunes_from_the_weights_saved_beside_a_model(tiny, tmp_path, capsys):
    """Every training saves MODEL.pt; ``--init`` starts from it: with the same seed, an epoch
    started from a 3-epoch model's weights has a lower loss than a fresh model's first epoch,
    and the card and checkpoint count the epochs before it; a checkpoint of another width, a
    negative --lr and a --minutes that is no number are refused (exit 2, naming the flag)."""
    first = tmp_path / "first.onnx"
    base = ["train-detector", str(tiny), "--batch", "2", "--width", "8"]
    assert main([*base, "--out", str(first), "--epochs", "3"]) == 0
    ck = first.with_suffix(".pt")
    assert ck.is_file()
    loss = lambda m: [json.loads(x)["loss"]  # noqa: E731
                      for x in m.with_suffix(".log.jsonl").read_text().splitlines()]
    fresh, tuned = tmp_path / "fresh.onnx", tmp_path / "tuned.onnx"
    assert main([*base, "--out", str(fresh), "--epochs", "1"]) == 0
    assert main([*base, "--out", str(tuned), "--epochs", "1", "--init", str(ck),
                 "--lr", "0.0005"]) == 0
    card = json.loads(tuned.with_suffix(".json").read_text())
    assert card["init"] == str(ck)
    assert card["epochs_before_init"] == 3
    assert loss(tuned)[0] < loss(fresh)[0]
    import torch

    assert torch.load(str(tuned.with_suffix(".pt")), weights_only=True)["epochs_total"] == 4
    capsys.readouterr()
    assert main(["train-detector", str(tiny), "--batch", "2", "--width", "16", "--out",
                 str(tmp_path / "w16.onnx"), "--epochs", "1", "--init", str(ck)]) == 2
    err = capsys.readouterr().err
    assert "--init" in err
    assert "width" in err
    assert str(ck) in err
    assert main([*base, "--out", str(fresh), "--lr", "-1"]) == 2
    assert "--lr" in capsys.readouterr().err
    assert main([*base, "--out", str(fresh), "--minutes", "abc"]) == 2
    assert "--minutes" in capsys.readouterr().err
