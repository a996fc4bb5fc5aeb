"""Tests of ``fsm-handover dataset --randomize`` (domain randomisation of the renders)."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from fsm_handover.cli import main
from fsm_handover.perception.dataset import read_voc
from fsm_handover.perception.domain_randomization import camera_effects, kelvin_rgb

STANDARD_SHA256 = "7c657631facf587f8cd36ff1f77c32e15f7cbffddd64bca4e8c978ee6715fbaa"
"""sha256 over the sorted per-file sha256 lines of ``dataset --images 4 --seed 3 --augment``,
written by the code before domain randomisation existed (commit fbf6416)."""


def _tree_sha256(root: Path) -> str:
    lines = "".join(
        f"{hashlib.sha256(p.read_bytes()).hexdigest()}  ./{p.relative_to(root)}\n"
        for p in sorted(root.rglob("*"), key=lambda q: str(q.relative_to(root)))
        if p.is_file()
    )
    return hashlib.sha256(lines.encode()).hexdigest()


def _render(out: Path, *extra: str, images: int = 4, seed: int = 3) -> Path:
    argv = ["dataset", "--out", str(out), "--images", str(images), "--seed", str(seed), "--quiet"]
    assert main([*argv, *extra]) == 0
    return out


def test_standard_set_is_byte_for_byte_unchanged(tmp_path):
    """Without --randomize the renders, labels, split and meta are those of before."""
    assert _tree_sha256(_render(tmp_path / "std", "--augment")) == STANDARD_SHA256


@pytest.fixture(scope="module")
def randomized(tmp_path_factory):
    return _render(tmp_path_factory.mktemp("rnd") / "r", "--randomize", images=2)


def test_randomized_set_is_seeded_and_differs_from_the_standard(randomized, tmp_path):
    """Same seed, same bytes; the looks differ from the standard set, the geometry of the
    first scene (drawn before the looks) and so its labels do not."""
    again = _render(tmp_path / "again", "--randomize", images=2)
    assert _tree_sha256(again) == _tree_sha256(randomized)
    std = _render(tmp_path / "std", images=2)
    import cv2

    a = cv2.imread(str(randomized / "images" / "000000.png")).astype(float)
    b = cv2.imread(str(std / "images" / "000000.png")).astype(float)
    assert np.abs(a - b).mean() > 10.0
    _, boxes_r = read_voc(randomized / "Annotations" / "000000.xml")
    _, boxes_s = read_voc(std / "Annotations" / "000000.xml")
    got = sorted((d.class_name, tuple(d.box_xyxy_px)) for d in boxes_r)
    assert got == sorted((d.class_name, tuple(d.box_xyxy_px)) for d in boxes_s)
    meta = [json.loads(line) for line in (randomized / "meta.jsonl").read_text().splitlines()]
    for m in meta:
        r = m["randomized"]
        assert set(r) == {"box", "finishes", "distractors", "camera"}
        assert 2700.0 <= m["lighting"]["kelvin"] <= 8000.0
        assert len(r["finishes"]) == 10  # 5 parts of each shaft


def test_kelvin_rgb_runs_from_warm_to_cool():
    """A black body is reddish at 2700 K, about white at 6600 K, bluish at 8000 K."""
    warm, white, cool = kelvin_rgb(2700), kelvin_rgb(6600), kelvin_rgb(8000)
    assert warm[0] == 1.0
    assert warm[2] < 0.6
    assert min(white) > 0.97
    assert cool[2] == 1.0
    assert cool[0] < 0.95


def test_camera_effects_keep_the_image_and_are_seeded():
    """Camera effects change pixels but keep size, type and the scene's layout."""
    rng_img = np.random.default_rng(0)
    img = np.zeros((60, 80, 3), np.uint8)
    img[20:40, 30:50] = 200
    img = np.clip(img + rng_img.integers(0, 20, img.shape), 0, 255).astype(np.uint8)
    a, meta = camera_effects(img, np.random.default_rng(4))
    b, _ = camera_effects(img, np.random.default_rng(4))
    assert a.shape == img.shape
    assert a.dtype == np.uint8
    assert np.array_equal(a, b)
    assert {"gain", "gamma", "shot_noise", "read_noise"} <= set(meta)
    inside, outside = a[22:38, 32:48].mean(), a[:15].mean()
    assert inside > outside + 40
