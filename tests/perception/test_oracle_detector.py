"""Tests of the oracle detector on a scripted ground truth."""

import numpy as np
import pytest

from fsm_handover import plugins
from fsm_handover.errors import FsmHandoverError
from fsm_handover.perception import Detection, Detector, OracleDetector

IMG = np.zeros((480, 640, 3), np.uint8)
TRUTH = [
    Detection("CSI", [100, 100, 400, 160]),
    Detection("RB", [150, 105, 190, 155]),
    Detection("RB", [300, 105, 340, 155]),
]


def _oracle(**kw):
    det = OracleDetector(lambda: TRUTH, **kw)
    det.setup()
    return det


def test_perfect_oracle_returns_the_truth_boxes():
    """With no noise every truth box comes back unchanged, scored in the true range."""
    det = _oracle()
    assert isinstance(det, Detector)
    out = det.detect(IMG)
    assert sorted(tuple(d.box_xyxy_px) for d in out) == sorted(tuple(t.box_xyxy_px) for t in TRUTH)
    assert all(0.8 <= d.score <= 1.0 for d in out)
    assert [d.score for d in out] == sorted((d.score for d in out), reverse=True)


def test_miss_rate_is_respected_on_average():
    """Missed boxes follow miss_rate (binomial 4-sigma band); 1.0 misses everything."""
    det = _oracle(miss_rate=0.3, seed=4)
    n = 600
    found = sum(len(det.detect(IMG)) for _ in range(n // 3))
    assert abs(found / n - 0.7) < 4 * np.sqrt(0.21 / n)
    assert _oracle(miss_rate=1.0).detect(IMG) == []


def test_jitter_has_the_configured_spread():
    """Box coordinates get zero-mean noise with standard deviation jitter_px."""
    det = OracleDetector(lambda: [Detection("CSE", [200, 200, 300, 260])], jitter_px=2.0, seed=7)
    det.setup()
    err = np.array([det.detect(IMG)[0].box_xyxy_px - [200, 200, 300, 260] for _ in range(2000)])
    assert np.abs(err.mean(axis=0)).max() < 0.2
    np.testing.assert_allclose(err.std(axis=0), 2.0, rtol=0.08)


def test_false_positives_have_the_configured_rate_and_stay_in_the_image():
    """False positives average the configured rate per frame, lie in the image, use the classes."""
    det = OracleDetector(lambda: [], false_positive_rate=0.5, seed=3, class_names=("CSE", "RB"))
    det.setup()
    frames = [det.detect(IMG) for _ in range(1000)]
    mean = np.mean([len(f) for f in frames])
    assert abs(mean - 0.5) < 4 * np.sqrt(0.5 / 1000)
    fps = [d for f in frames for d in f]
    assert {d.class_name for d in fps} == {"CSE", "RB"}
    boxes = np.array([d.box_xyxy_px for d in fps])
    assert boxes[:, [0, 1]].min() >= 0
    assert boxes[:, 2].max() <= 640
    assert boxes[:, 3].max() <= 480
    assert all(0.3 <= d.score <= 0.6 for d in fps)


def test_same_seed_gives_same_detections_and_boxes_are_clipped():
    """setup() reseeds (reproducible); boxes are clipped and off-image truth is dropped."""
    truth = [Detection("RB", [-20, 10, 30, 60]), Detection("RB", [700, 10, 720, 60])]
    det = OracleDetector(lambda: truth, jitter_px=1.0, false_positive_rate=1.0, seed=11)
    det.setup()
    first = [det.detect(IMG) for _ in range(5)]
    det.setup()
    again = [det.detect(IMG) for _ in range(5)]
    assert first == again
    clean = OracleDetector(lambda: truth)
    clean.setup()
    (d,) = clean.detect(IMG)
    np.testing.assert_allclose(d.box_xyxy_px, [0, 10, 30, 60])


def test_bad_configuration_and_missing_setup_raise():
    """Rates out of range, a non-callable truth source and detect before setup raise."""
    with pytest.raises(FsmHandoverError, match="miss_rate"):
        OracleDetector(lambda: [], miss_rate=1.5)
    with pytest.raises(FsmHandoverError, match="callable"):
        OracleDetector([])
    with pytest.raises(FsmHandoverError, match="setup"):
        OracleDetector(lambda: []).detect(IMG)


def test_oracle_is_registered_by_name():
    """Importing the package registers OracleDetector as detector "oracle"."""
    assert plugins._REGISTRY["detector"]["oracle"] is OracleDetector
