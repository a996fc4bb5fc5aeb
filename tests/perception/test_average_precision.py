"""Tests of VOC average precision and mAP against hand-computed values."""

import math

import numpy as np
import pytest

from fsm_handover.errors import FsmHandoverError
from fsm_handover.perception import (
    Detection,
    average_precision,
    mean_average_precision,
    voc_ap,
)


def _box(x, y, w=10.0, h=10.0):
    return [x, y, x + w, y + h]


def _d(cls, box, score=1.0):
    return Detection(cls, box, score)


def test_perfect_detections_give_ap_one():
    """Every object found once, nothing else: AP = 1 for each class and mAP = 1."""
    truths = [[_d("CSE", _box(0, 0)), _d("RB", _box(50, 50))], [_d("CSI", _box(20, 20))]]
    dets = [[_d(t.class_name, t.box_xyxy_px, 0.9) for t in img] for img in truths]
    res = mean_average_precision(dets, truths)
    assert res.ap == {"CSE": 1.0, "CSI": 1.0, "RB": 1.0}
    assert res.map == 1.0


def test_duplicate_detection_counts_as_false_positive():
    """TP, duplicate, TP over two objects: precision 1, 1/2, 2/3 -> AP = 1/2 + 1/2 * 2/3."""
    truths = [[_d("RB", _box(0, 0))], [_d("RB", _box(0, 0))]]
    dets = [
        [_d("RB", _box(0, 0), 0.9), _d("RB", _box(1, 0), 0.8)],
        [_d("RB", _box(0, 1), 0.7)],
    ]
    r = average_precision(dets, truths, "RB")
    np.testing.assert_allclose(r.precision, [1.0, 0.5, 2 / 3])
    np.testing.assert_allclose(r.recall, [0.5, 0.5, 1.0])
    assert r.ap == pytest.approx(0.5 + 0.5 * 2 / 3)
    assert (r.n_true_positive, r.n_false_positive) == (2, 1)


def test_duplicate_on_matched_best_truth_is_false_even_if_another_truth_overlaps():
    """VOC rule: a detection whose best-IoU truth is taken is a FP, not re-matched."""
    t1, t2 = _d("CSE", [0, 0, 10, 10]), _d("CSE", [2, 0, 12, 10])
    dets = [[_d("CSE", [0, 0, 10, 10], 0.9), _d("CSE", [0.5, 0, 10.5, 10], 0.8)]]
    r = average_precision(dets, [[t1, t2]], "CSE")
    # second detection: IoU 0.905 with t1 (taken), 0.739 with t2 -> false positive
    assert (r.n_true_positive, r.n_false_positive) == (1, 1)
    assert r.ap == pytest.approx(0.5)


def test_missed_objects_lower_recall():
    """Two of three objects found perfectly: recall tops out at 2/3, AP = 2/3."""
    truths = [[_d("CSI", _box(0, 0)), _d("CSI", _box(30, 0)), _d("CSI", _box(60, 0))]]
    dets = [[_d("CSI", _box(0, 0), 0.9), _d("CSI", _box(30, 0), 0.6)]]
    r = average_precision(dets, truths, "CSI")
    assert r.ap == pytest.approx(2 / 3)
    assert r.recall[-1] == pytest.approx(2 / 3)


def test_no_detections_give_zero_and_no_truth_gives_nan():
    """A class with truth but no detection has AP 0; without truth it is nan and left out."""
    truths = [[_d("CSE", _box(0, 0)), _d("RB", _box(40, 40))]]
    dets = [[_d("RB", _box(40, 40), 0.8), _d("CSI", _box(80, 80), 0.8)]]
    res = mean_average_precision(dets, truths)
    assert res.ap["CSE"] == 0.0
    assert res.ap["RB"] == 1.0
    assert math.isnan(res.ap["CSI"])
    assert res.map == pytest.approx(0.5)
    assert res.per_class["CSI"].n_false_positive == 1


def test_interleaved_sequence_matches_hand_computation():
    """TP FP TP FP TP over 4 objects: envelope 1, 2/3, 0.6 -> AP = 0.25 + 0.25*2/3 + 0.25*0.6."""
    truths = [[_d("RB", _box(100 * k, 0)) for k in range(4)]]
    far = _box(0, 300)
    dets = [
        [
            _d("RB", _box(0, 0), 0.95),
            _d("RB", far, 0.9),
            _d("RB", _box(100, 0), 0.85),
            _d("RB", far, 0.8),
            _d("RB", _box(200, 0), 0.75),
        ]
    ]
    r = average_precision(dets, truths, "RB")
    np.testing.assert_allclose(r.precision, [1, 0.5, 2 / 3, 0.5, 0.6])
    assert r.ap == pytest.approx(0.25 + 0.25 * 2 / 3 + 0.25 * 0.6)


def test_score_order_not_input_order_decides_matching():
    """A poorly placed high-score detection is a FP; the lower-score good one is the TP."""
    truths = [[_d("CSE", _box(0, 0))]]
    dets = [[_d("CSE", _box(0, 0), 0.3), _d("CSE", _box(6, 6), 0.9)]]  # IoU 16/184
    r = average_precision(dets, truths, "CSE")
    np.testing.assert_allclose(r.precision, [0.0, 0.5])
    assert r.ap == pytest.approx(0.5)


def test_iou_exactly_at_threshold_matches_and_wrong_class_does_not():
    """IoU = 0.5 is a match (>=); a box of another class never matches."""
    truths = [[_d("RB", [0, 0, 10, 10])]]
    assert average_precision([[_d("RB", [0, 0, 10, 5])]], truths, "RB").ap == 1.0
    assert average_precision([[_d("RB", [0, 0, 10, 4.9])]], truths, "RB").ap == 0.0
    assert average_precision([[_d("CSE", [0, 0, 10, 10])]], truths, "RB").ap == 0.0


def test_voc_ap_of_a_simple_curve():
    """All-point interpolation of a two-step curve: 0.5 * 1 + 0.5 * 0.5."""
    assert voc_ap(np.array([0.5, 0.5, 1.0]), np.array([1.0, 0.5, 0.5])) == pytest.approx(0.75)
    assert voc_ap(np.array([]), np.array([])) == 0.0


def test_mismatched_inputs_raise():
    """Different image counts and unknown classes are refused with a clear message."""
    with pytest.raises(FsmHandoverError, match="images"):
        mean_average_precision([[]], [[], []])
    with pytest.raises(FsmHandoverError, match="DOG"):
        mean_average_precision([[_d("DOG", _box(0, 0))]], [[]])
