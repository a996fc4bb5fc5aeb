"""The human-to-robot object colour detector (plugin "h2r_color") on synthetic images."""

import numpy as np
import pytest

from fsm_handover import plugins
from fsm_handover.errors import FsmHandoverError
from fsm_handover.perception import ColorDetector, ObjectColorDetector
from fsm_handover.perception.object_color_detector import CLASS_COLORS, SKIN, ColorModel, hsv_image

BOTTLE_RGB = (30, 120, 220)  # OpenCV hue ~105, inside the bottle's 95-115
BANANA_RGB = (230, 210, 40)  # hue ~27, inside the banana's 22-35
SKIN_RGB = (220, 150, 110)  # hue ~11, the skin model's 5-17


def _image(blobs, shape=(120, 160)):
    img = np.full((*shape, 3), 90, np.uint8)  # grey: no saturation, no class
    for (r0, r1, c0, c1), rgb in blobs:
        img[r0:r1, c0:c1] = rgb
    return img


def test_reference_colours_fall_in_their_models():
    """The test colours lie in the bottle, banana and skin models and in no other."""
    hsv = hsv_image(_image([((0, 1, 0, 1), BOTTLE_RGB), ((0, 1, 1, 2), BANANA_RGB),
                            ((0, 1, 2, 3), SKIN_RGB)]))[:1, :3]
    assert CLASS_COLORS["bottle"].mask(hsv).tolist() == [[True, False, False]]
    assert CLASS_COLORS["banana"].mask(hsv).tolist() == [[False, True, False]]
    assert SKIN.mask(hsv).tolist() == [[False, False, True]]


def test_one_box_per_class_around_its_blob():
    """A bottle blob gives one "bottle" detection whose box spans exactly its pixels."""
    (d,) = ObjectColorDetector().detect(_image([((20, 70, 40, 55), BOTTLE_RGB)]))
    assert d.class_name == "bottle"
    assert d.box_xyxy_px.tolist() == [40.0, 20.0, 55.0, 70.0]
    assert d.score == 1.0


def test_largest_blob_of_a_class_wins_and_classes_sort_by_score():
    """Of two bottle blobs the larger is boxed; a small banana blob scores lower, so last."""
    img = _image([((10, 20, 10, 20), BOTTLE_RGB), ((40, 90, 60, 80), BOTTLE_RGB),
                  ((100, 105, 100, 108), BANANA_RGB)])
    dets = ObjectColorDetector(min_pixels=25).detect(img)
    assert [d.class_name for d in dets] == ["bottle", "banana"]
    assert dets[0].box_xyxy_px.tolist() == [60.0, 40.0, 80.0, 90.0]
    assert dets[1].score == pytest.approx(40 / 100)


def test_blob_below_min_pixels_is_not_detected():
    """A blob of fewer than ``min_pixels`` pixels, or no coloured pixel, gives nothing."""
    det = ObjectColorDetector(min_pixels=50)
    assert det.detect(_image([((10, 16, 10, 18), BOTTLE_RGB)])) == []  # 48 pixels
    assert det.detect(_image([])) == []


def test_registered_as_h2r_color_apart_from_the_shaft_detector():
    """Plugin "h2r_color" is ObjectColorDetector; "color" stays the shaft ColorDetector."""
    assert plugins.get("detector", "h2r_color") is ObjectColorDetector
    assert plugins.get("detector", "color") is ColorDetector
    assert ObjectColorDetector is not ColorDetector


@pytest.mark.parametrize("bad", [np.zeros((8, 8, 3)), np.zeros((8, 8), np.uint8),
                                 np.zeros((8, 8, 4), np.uint8)])
def test_non_rgb_images_are_refused(bad):
    """Anything but a uint8 (H, W, 3) image raises, naming the shape it got."""
    with pytest.raises(FsmHandoverError, match="uint8"):
        ObjectColorDetector().detect(bad)


@pytest.mark.parametrize("kwargs", [{"hue_lo": 20, "hue_hi": 10}, {"hue_lo": 0, "hue_hi": 180},
                                    {"hue_lo": 0, "hue_hi": 10, "sat_min": 300}])
def test_bad_colour_models_are_refused(kwargs):
    """A hue interval outside 0-179 or reversed, or a floor outside 0-255, raises."""
    with pytest.raises(FsmHandoverError, match="ColorModel"):
        ColorModel(**kwargs)


def test_min_pixels_must_be_positive():
    """``min_pixels`` < 1 is refused at construction."""
    with pytest.raises(FsmHandoverError, match="min_pixels"):
        ObjectColorDetector(min_pixels=0)
