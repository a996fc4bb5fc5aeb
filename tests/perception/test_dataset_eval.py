"""Tests of the dataset writer (VOC/YOLO labels, split, augmentation) and eval-detector."""

from __future__ import annotations

import io
import json
import sys

import numpy as np
import pytest
from tqdm import tqdm

from fsm_handover.cli import main
from fsm_handover.errors import ConfigError
from fsm_handover.perception import Detection
from fsm_handover.perception.dataset import (
    AUGMENTATIONS,
    augment,
    load_split,
    progress_bar,
    read_voc,
    read_yolo,
    split_indices,
    voc_xml,
    yolo_lines,
)
from fsm_handover.perception.evaluation import (
    PAPER_ROWS,
    evaluate_detector,
    format_table,
)

N_IMAGES = 10


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("ds") / "shafts"
    rc = main(
        [
            "dataset",
            "--out",
            str(out),
            "--images",
            str(N_IMAGES),
            "--seed",
            "5",
            "--augment",
            "--quiet",
        ]
    )
    assert rc == 0
    return out


def _boxes(*rows):
    return [Detection(c, np.array(b, dtype=float)) for c, b in rows]


def test_voc_and_yolo_round_trip_exactly(tmp_path):
    """Half-integer truth boxes survive VOC (1-based pixels) and YOLO (normalised) files."""
    truths = _boxes(("CSE", [10.5, 20.5, 300.5, 90.5]), ("RB", [-0.5, -0.5, 15.5, 40.5]))
    (tmp_path / "a.xml").write_text(voc_xml("a.png", (640, 480), truths, [False, True]))
    (tmp_path / "a.txt").write_text(yolo_lines((640, 480), truths))
    wh, back = read_voc(tmp_path / "a.xml")
    assert wh == (640, 480)
    for a, b in zip(truths, back, strict=True):
        assert a == b
    for a, b in zip(truths, read_yolo(tmp_path / "a.txt", (640, 480)), strict=True):
        assert a.class_name == b.class_name
        assert np.allclose(a.box_xyxy_px, b.box_xyxy_px, atol=1e-3)
    assert "<truncated>1</truncated>" in (tmp_path / "a.xml").read_text()
    assert (tmp_path / "a.txt").read_text().splitlines()[1].startswith("2 ")


def test_bad_label_files_name_the_file(tmp_path):
    """A broken VOC file raises ConfigError naming it."""
    bad = tmp_path / "bad.xml"
    bad.write_text("<annotation><size><width>x</width></size></annotation>")
    with pytest.raises(ConfigError, match="bad.xml"):
        read_voc(bad)


def test_split_keeps_the_papers_ratio():
    """342 images split 245 / 97, disjoint and complete."""
    train, test = split_indices(342, np.random.default_rng(0))
    assert (len(train), len(test)) == (245, 97)
    assert sorted(train + test) == list(range(342))


@pytest.mark.parametrize("kind", AUGMENTATIONS)
def test_augmented_boxes_follow_the_pixels(kind):
    """After flip / crop / zoom each box still encloses its (moved) coloured rectangle."""
    rng = np.random.default_rng(3)
    img = np.zeros((480, 640, 3), np.uint8)
    rects = [((100, 150, 260, 200), (255, 0, 0)), ((400, 300, 430, 380), (0, 255, 0))]
    truths = []
    for (x0, y0, x1, y1), colour in rects:
        img[y0 : y1 + 1, x0 : x1 + 1] = colour
        truths.append(Detection("RB", np.array([x0 - 0.5, y0 - 0.5, x1 + 0.5, y1 + 0.5])))
    out, boxes = augment(img, truths, kind, rng)
    assert out.shape == img.shape
    assert len(boxes) == 2
    for (_, colour), box in zip(rects, boxes, strict=True):
        mask = np.all(np.abs(out.astype(int) - colour) < 60, axis=2)
        ys, xs = np.nonzero(mask)
        seen = np.array([xs.min() - 0.5, ys.min() - 0.5, xs.max() + 0.5, ys.max() + 0.5])
        assert np.allclose(box.box_xyxy_px, seen, atol=1.6), (kind, box.box_xyxy_px, seen)


def test_unknown_augmentation_is_refused():
    """An unknown augmentation name lists the known ones."""
    with pytest.raises(Exception, match="flip"):
        augment(np.zeros((8, 8, 3), np.uint8), [], "rotate", np.random.default_rng(0))


def test_dataset_layout_and_split(dataset):
    """The dataset holds images, VOC and YOLO labels, classes and a 72/28 split, train x4."""
    train = (dataset / "train.txt").read_text().split()
    test = (dataset / "test.txt").read_text().split()
    n_train = round(N_IMAGES * 245 / 342)
    assert len(train) == 4 * n_train
    assert len(test) == N_IMAGES - n_train
    assert (dataset / "classes.txt").read_text().split() == ["CSE", "CSI", "RB"]
    assert not set(train) & set(test)
    assert not any("_flip" in t or "_crop" in t or "_zoom" in t for t in test)
    for rel in train + test:
        stem = rel.split("/")[-1][:-4]
        assert (dataset / rel).is_file()
        assert (dataset / "Annotations" / f"{stem}.xml").is_file()
        assert (dataset / "labels" / f"{stem}.txt").is_file()
    metas = [json.loads(line) for line in (dataset / "meta.jsonl").read_text().splitlines()]
    assert len(metas) == len(train) + len(test)
    dist = [m["camera"]["distance_m"] for m in metas]
    assert 0.3 <= min(dist)
    assert max(dist) <= 0.9
    assert {m["mode"] for m in metas} <= {"single", "apart", "touching"}


def test_labels_are_whole_shafts_with_two_bearings(dataset):
    """Every rendered image labels each shaft once with its two bearings inside its box."""
    for item in load_split(dataset, "test"):
        shafts = [t for t in item.truths if t.class_name in ("CSE", "CSI")]
        rbs = [t for t in item.truths if t.class_name == "RB"]
        assert 1 <= len(shafts) <= 2
        assert len(rbs) == 2 * len(shafts)
        for rb in rbs:
            assert any(
                np.all(rb.box_xyxy_px[:2] >= s.box_xyxy_px[:2] - 0.5)
                and np.all(rb.box_xyxy_px[2:] <= s.box_xyxy_px[2:] + 0.5)
                for s in shafts
            )


def test_eval_detector_cli_table_and_json(dataset, tmp_path, capsys):
    """eval-detector prints Table I with the paper's rows and writes the JSON figures."""
    out = tmp_path / "eval.json"
    rc = main(["eval-detector", str(dataset), "--split", "all", "--json", str(out), "--quiet"])
    assert rc == 0
    text = capsys.readouterr().out
    for label, *_ in PAPER_ROWS:
        assert label in text
    assert "color (ours)" in text
    data = json.loads(out.read_text())
    assert set(data) >= {"ap", "map50", "ms_per_image", "images"}
    assert set(data["ap"]) == {"CSE", "CSI", "RB"}
    assert data["images"] == len(load_split(dataset, "all"))
    assert data["map50"] >= 0.95
    assert data["ms_per_image"] > 0


def test_oracle_on_its_own_labels_scores_one(dataset, capsys):
    """The oracle detector fed with each image's labels reaches AP 1 in every class."""
    assert main(["eval-detector", str(dataset), "--detector", "oracle", "--quiet"]) == 0
    row = [line for line in capsys.readouterr().out.splitlines() if line.startswith("oracle")][0]
    assert row.split()[2:6] == ["1.000", "1.000", "1.000", "1.000"]


@pytest.mark.parametrize(
    "argv",
    [
        ["dataset", "--out", "{tmp}/x", "--images", "0"],
        ["dataset", "--out", "{tmp}/x", "--images", "2", "--seed", "-1"],
        ["dataset", "--out", "{tmp}/x", "--images", "2", "--set", "seed=1"],
        ["eval-detector", "{tmp}/missing"],
        ["eval-detector", "{ds}", "--detector", "nope"],
        ["eval-detector", "{ds}", "--detector", "dnn", "--model", "{tmp}/missing.onnx"],
        ["dataset", "--out", "{ds}", "--images", "2"],
    ],
)
def test_cli_refuses_bad_input(argv, tmp_path, dataset, capsys):
    """Bad counts, seeds, folders, detectors and a reused dataset folder exit 2 with a reason."""
    args = [a.format(tmp=tmp_path, ds=dataset) for a in argv]
    assert main(args) == 2
    assert "error:" in capsys.readouterr().err


class _Terminal(io.StringIO):
    """A text stream that says it is a terminal."""

    def isatty(self) -> bool:
        return True


def test_same_seed_same_dataset_progress_bar_only_on_a_terminal(tmp_path, capsys, monkeypatch):
    """Two runs with one seed write identical labels; the progress bar goes to stderr when it
    is a terminal, and stays off when it is not."""
    texts = []
    tty = _Terminal()
    for name in ("a", "b"):
        with monkeypatch.context() as m:
            if name == "a":
                m.setattr(sys, "stderr", tty)
            args = ["dataset", "--out", str(tmp_path / name), "--images", "2", "--seed", "9"]
            assert main(args) == 0
        texts.append(
            sorted((p.name, p.read_text()) for p in (tmp_path / name / "labels").iterdir())
        )
    assert "rendering" in tty.getvalue()
    assert "2/2" in tty.getvalue()
    assert "rendering" not in capsys.readouterr().err
    assert texts[0] == texts[1]


def test_progress_bar_is_tqdm_off_when_quiet_or_not_a_terminal():
    """progress_bar counts to its total on a terminal; quiet, or on a plain stream, it
    writes nothing."""
    shown, quiet, plain = _Terminal(), _Terminal(), io.StringIO()
    for stream, kw in ((shown, {}), (quiet, {"quiet": True}), (plain, {})):
        bar = progress_bar(3, "detecting", stream=stream, **kw)
        for _ in range(3):
            bar.update()
        bar.close()
    assert isinstance(bar, tqdm)
    assert "detecting" in shown.getvalue()
    assert "3/3" in shown.getvalue()
    assert quiet.getvalue() == ""
    assert plain.getvalue() == ""


def test_evaluate_detector_and_table():
    """A detector returning the truths scores AP 1; the table shows all three rows."""

    class Echo:
        truths: list = []

        def setup(self):
            pass

        def detect(self, rgb):
            return list(self.truths)

    echo = Echo()
    truths = _boxes(("CSE", [0, 0, 50, 10]), ("RB", [5, 0, 10, 10]), ("RB", [30, 0, 35, 10]))

    def images():
        for _ in range(3):
            echo.truths = truths
            yield np.zeros((20, 60, 3), np.uint8), truths

    ev = evaluate_detector(echo, images())
    assert ev.ap["CSE"] == 1.0
    assert ev.ap["RB"] == 1.0
    assert np.isnan(ev.ap["CSI"])
    assert ev.map50 == 1.0
    assert ev.to_json()["ap"]["CSI"] is None
    table = format_table(ev)
    assert len(table.splitlines()) == 6
    assert "YOLOv4" in table
    assert "Faster R-CNN" in table
