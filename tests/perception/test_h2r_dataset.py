"""The human-to-robot dataset (``fsm-handover dataset --kind h2r``): labels from the
renderer's segmentation checked against the truth's projection of the object's surface,
determinism, randomisation, and the class checks of train-detector / eval-detector."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fsm_handover.cli import main
from fsm_handover.perception.dataset import dataset_classes, load_split
from fsm_handover.perception.detection import H2R_CLASSES
from fsm_handover.perception.h2r_dataset import H2RSceneGenerator

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def samples():
    with H2RSceneGenerator() as gen:
        return list(gen.samples(10, seed=5))


def test_boxes_lie_within_the_projection_of_the_true_object(samples):
    """Each label (visible pixels) lies inside the box of the object's projected surface
    points (the truth, computed from the object's pose and the camera model), and covers
    most of it: the person's hand hides a part, never most of it."""
    labelled = 0
    for s in samples:
        proj = s.meta["projected_box"]
        if not s.truths:
            continue
        labelled += 1
        (d,) = s.truths
        assert d.class_name == s.meta["object"]
        b = d.box_xyxy_px
        assert b[0] >= proj[0] - 2.0
        assert b[1] >= proj[1] - 2.0
        assert b[2] <= proj[2] + 2.0
        assert b[3] <= proj[3] + 2.0
        area = (b[2] - b[0]) * (b[3] - b[1])
        proj_area = (proj[2] - proj[0]) * (proj[3] - proj[1])
        assert area > 0.3 * proj_area, (s.meta, b, proj)
    assert labelled >= 8


def test_both_classes_and_tilts_are_drawn(samples):
    assert {s.meta["object"] for s in samples} == set(H2R_CLASSES)
    tilts = [s.meta["tilt_deg"] for s in samples]
    assert min(tilts) < 30.0
    assert max(tilts) > 60.0


def test_same_seed_same_images_and_randomisation_changes_them():
    with H2RSceneGenerator() as gen:
        a = next(gen.samples(1, seed=9))
        b = next(gen.samples(1, seed=9))
    with H2RSceneGenerator(randomize=True) as gen:
        r = next(gen.samples(1, seed=9))
    assert np.array_equal(a.rgb, b.rgb)
    assert a.meta["presentation_seed"] == r.meta["presentation_seed"]
    assert np.abs(a.rgb.astype(int) - r.rgb.astype(int)).mean() > 10.0
    assert "lighting" in r.meta
    assert "finish" in r.meta


def test_cli_writes_an_h2r_dataset(tmp_path, capsys):
    out = tmp_path / "h2r"
    assert main(["dataset", "--kind", "h2r", "--out", str(out), "--images", "4", "--seed",
                 "3", "--quiet"]) == 0
    assert dataset_classes(out) == H2R_CLASSES
    items = load_split(out, "all")
    assert len(items) == 4
    assert all(t.class_name in H2R_CLASSES for it in items for t in it.truths)
    assert "bottle" in capsys.readouterr().out


def test_train_detector_refuses_datasets_of_different_classes(tmp_path, capsys):
    """Checked before torch is needed: exit 2 naming the classes file that differs."""
    h2r, r2r = tmp_path / "h2r", tmp_path / "r2r"
    assert main(["dataset", "--kind", "h2r", "--out", str(h2r), "--images", "1",
                 "--quiet"]) == 0
    assert main(["dataset", "--out", str(r2r), "--images", "1", "--quiet"]) == 0
    capsys.readouterr()
    rc = main(["train-detector", str(h2r), str(r2r), "--out", str(tmp_path / "m.onnx")])
    assert rc == 2
    err = capsys.readouterr().err
    assert "classes.txt" in err
    assert "CSE" in err


def test_h2r_kind_needs_an_h2r_scenario(tmp_path, capsys):
    rc = main(["dataset", "--kind", "h2r", "--out", str(tmp_path / "x"), "--images", "1",
               "--scenario", str(ROOT / "examples" / "shaft_handover_csi.yaml")])
    assert rc == 2
    assert "human-to-robot" in capsys.readouterr().err
