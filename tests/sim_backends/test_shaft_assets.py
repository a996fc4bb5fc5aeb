"""Tests of the generated scene assets (shafts, marker texture, URDFs)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from fsm_handover.sim_backends.assets import (
    PANDA_MAX_WIDTH_M,
    SHAFT_SPECS,
    gear_obj_text,
    marker_image,
    shaft_spec,
)
from fsm_handover.sim_backends.errors import UnknownNameError


@pytest.mark.parametrize("name", ["CSE", "CSI"])
def test_shaft_mass_in_range_and_parts_coloured(name):
    """Each shaft weighs 0.3-1 kg; body, bearings and cogwheel have distinct colours."""
    spec = shaft_spec(name)
    assert 0.3 <= spec.mass_kg <= 1.0
    colours = {p.kind: p.rgba for p in spec.parts}
    assert len({colours["body"], colours["bearing"], colours["cogwheel"]}) == 3
    assert spec.bearing_radius_m > spec.radius_m
    assert spec.cogwheel_radius_m > spec.radius_m


@pytest.mark.parametrize("name", ["CSE", "CSI"])
def test_shaft_is_graspable_between_the_bearings(name):
    """The giver's grasp point lies on the bare shaft with room for the 22 mm finger pads."""
    spec = shaft_spec(name)
    assert 2 * spec.max_radius_m < PANDA_MAX_WIDTH_M
    s = spec.giver_grasp_s_m
    for part in spec.parts:
        if part.kind != "body":
            lo, hi = part.s_range_m
            assert hi < s - 0.011 or lo > s + 0.011, part.name
    b0, b1 = spec.bearing_s_m
    if name == "CSE":
        assert s == pytest.approx((b0 + b1) / 2)
    else:
        assert abs(s - spec.cogwheel_s_m) < abs((b0 + b1) / 2 - spec.cogwheel_s_m)


def test_shafts_differ_in_length_and_shape():
    """CSE is longer than CSI and their bearing layouts differ."""
    cse, csi = SHAFT_SPECS["CSE"], SHAFT_SPECS["CSI"]
    assert cse.length_m > csi.length_m + 0.03
    assert cse.bearing_s_m != csi.bearing_s_m


def test_unknown_shaft_lists_valid_names():
    """Asking for an unknown shaft type names the valid ones."""
    with pytest.raises(UnknownNameError, match="CSE, CSI"):
        shaft_spec("RB")


def test_marker_texture_decodes_to_its_id():
    """The generated marker texture is detected by cv2.aruco with the right id."""
    img = marker_image(23, 0.10, 0.012)
    det = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50))
    _, ids, _ = det.detectMarkers(img)
    assert ids is not None
    assert ids.ravel().tolist() == [23]
    assert img[0, 0] == 255
    assert img[img.shape[0] // 2, 2] == 255


def test_gear_obj_is_closed_with_teeth():
    """The cogwheel OBJ has 4 ring vertices per tooth on each face and tip radius as given."""
    text = gear_obj_text(0.025, 0.021, 0.02, 24)
    verts = np.array(
        [[float(v) for v in ln.split()[1:]] for ln in text.splitlines() if ln.startswith("v ")]
    )
    assert len(verts) == 2 * (1 + 4 * 24)
    r = np.hypot(verts[:, 0], verts[:, 1])
    assert r.max() == pytest.approx(0.025)
    assert np.min(r[r > 0]) == pytest.approx(0.021)
