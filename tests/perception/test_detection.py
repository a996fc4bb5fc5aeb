"""Tests of the detection record, the IoU helpers and the detector protocol."""

import numpy as np
import pytest

from fsm_handover.errors import FsmHandoverError
from fsm_handover.perception import CLASSES, Detection, Detector, box_iou, box_ious


def test_detection_stores_read_only_float_box():
    """A detection copies its box into a read-only float array of shape (4,)."""
    src = [1, 2, 30, 40]
    d = Detection("CSE", src, 0.9)
    assert d.box_xyxy_px.dtype == float
    assert d.box_xyxy_px.shape == (4,)
    with pytest.raises(ValueError, match="read-only"):
        d.box_xyxy_px[0] = 5.0
    np.testing.assert_allclose(d.center_px, [15.5, 21.0])
    np.testing.assert_allclose(d.size_px, [29.0, 38.0])
    assert d.area_px2 == pytest.approx(29.0 * 38.0)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"class_name": "", "box_xyxy_px": [0, 0, 1, 1]}, "class_name"),
        ({"class_name": "RB", "box_xyxy_px": [0, 0, 1]}, "shape"),
        ({"class_name": "RB", "box_xyxy_px": [5, 0, 1, 1]}, "max >= min"),
        ({"class_name": "RB", "box_xyxy_px": [0, 0, np.nan, 1]}, "finite"),
        ({"class_name": "RB", "box_xyxy_px": [0, 0, 1, 1], "score": 1.5}, "score"),
    ],
)
def test_detection_refuses_bad_input(kwargs, match):
    """Bad class names, box shapes, inverted boxes, NaN and out-of-range scores raise."""
    with pytest.raises(FsmHandoverError, match=match):
        Detection(**kwargs)


def test_detection_equality_and_dict_round_trip():
    """Detections compare by value and survive to_dict / from_dict."""
    d = Detection("RB", [1.5, 2.0, 3.0, 4.25], 0.5)
    assert d == Detection("RB", np.array([1.5, 2.0, 3.0, 4.25]), 0.5)
    assert d != Detection("RB", [1.5, 2.0, 3.0, 4.0], 0.5)
    assert Detection.from_dict(d.to_dict()) == d
    with pytest.raises(FsmHandoverError, match="class_name"):
        Detection.from_dict({"box_xyxy_px": [0, 0, 1, 1]})


def test_box_iou_matches_hand_computed_values():
    """IoU of overlapping, disjoint, nested and identical boxes equals the hand values."""
    a = np.array([0.0, 0.0, 10.0, 10.0])
    assert box_iou(a, a) == 1.0
    assert box_iou(a, [5, 0, 15, 10]) == pytest.approx(50 / 150)
    assert box_iou(a, [20, 20, 30, 30]) == 0.0
    assert box_iou(a, [0, 0, 10, 5]) == pytest.approx(0.5)
    assert box_iou([0, 0, 0, 0], [0, 0, 0, 0]) == 0.0
    many = box_ious(a, np.array([[5, 0, 15, 10], [20, 20, 30, 30], [0, 0, 10, 10]]))
    np.testing.assert_allclose(many, [1 / 3, 0.0, 1.0])


def test_detector_protocol_accepts_a_colour_style_detector():
    """Any object with setup() and detect(rgb) -> list[Detection] is a Detector."""

    class ColourDetector:
        def setup(self) -> None:
            self.ready = True

        def detect(self, rgb: np.ndarray) -> list[Detection]:
            ys, xs = np.nonzero(rgb[:, :, 0] > 200)
            if len(xs) == 0:
                return []
            box = [xs.min() - 0.5, ys.min() - 0.5, xs.max() + 0.5, ys.max() + 0.5]
            return [Detection("RB", box, 1.0)]

    det = ColourDetector()
    assert isinstance(det, Detector)
    det.setup()
    img = np.zeros((20, 30, 3), np.uint8)
    img[5:8, 10:14, 0] = 255
    (d,) = det.detect(img)
    np.testing.assert_allclose(d.box_xyxy_px, [9.5, 4.5, 13.5, 7.5])
    assert CLASSES == ("CSE", "CSI", "RB")
