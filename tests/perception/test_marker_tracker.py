"""Tests of ArUco marker tracking on synthetic images rendered from a known pose."""

import numpy as np
import pytest

from fsm_handover.errors import FsmHandoverError
from fsm_handover.frames import make_T, rot_x, rot_y, rot_z
from fsm_handover.perception import MarkerTracker
from fsm_handover.perception.marker_tracker import marker_object_points
from fsm_handover.perception.synthetic_render import render_markers
from fsm_handover.sim_backends.base import RGBDFrame

K = np.array([[600.0, 0.0, 319.5], [0.0, 600.0, 239.5], [0.0, 0.0, 1.0]])
SIZE = (640, 480)
L_M = 0.10


def _random_pose(rng, distance_m):
    """A marker facing the camera (its z towards the camera) within ±35° tilt, any roll."""
    R = rot_z(rng.uniform(-np.pi, np.pi)) @ rot_x(np.pi + rng.uniform(-0.6, 0.6))
    R = R @ rot_y(rng.uniform(-0.6, 0.6))
    p = [rng.uniform(-0.12, 0.12) * distance_m, rng.uniform(-0.08, 0.08) * distance_m, distance_m]
    return make_T(R, p)


def _tracker(**kw):
    tr = MarkerTracker(**kw)
    tr.setup()
    return tr


def test_pose_error_is_small_from_0_4_to_1_0_m():
    """Rendered 10 cm markers at 0.4-1.0 m: median position error <= 10 mm, normal < 2°."""
    rng = np.random.default_rng(0)
    tr = _tracker()
    pos_err, ang_err = [], []
    for k in range(30):
        T = _random_pose(rng, 0.4 + 0.6 * k / 29)
        img = render_markers(SIZE, K, [(7, T)], L_M, noise_sigma=2.0, rng=rng)
        (est,) = tr.detect(img, K, t_s=0.1 * k)
        assert est.marker_id == 7
        assert est.t_s == pytest.approx(0.1 * k)
        pos_err.append(np.linalg.norm(est.p_cam_marker_m - T[:3, 3]))
        R_err = est.T_cam_marker[:3, :3].T @ T[:3, :3]
        ang_err.append(np.degrees(np.arccos(np.clip((np.trace(R_err) - 1) / 2, -1, 1))))
        assert est.reprojection_error_px < 1.0
    assert np.median(pos_err) <= 0.010
    assert np.max(pos_err) <= 0.025
    assert np.median(ang_err) < 2.0


def test_corners_come_in_aruco_order():
    """Corner 0 is the marker's top-left (-L/2, +L/2) projected, then clockwise."""
    T = make_T(rot_x(np.pi) @ rot_z(0.4), [0.02, -0.01, 0.6])
    img = render_markers(SIZE, K, [(3, T)], L_M)
    (est,) = _tracker().detect(img, K)
    obj = marker_object_points(L_M)
    cam = obj @ T[:3, :3].T + T[:3, 3]
    px = cam[:, :2] / cam[:, 2:3] * [K[0, 0], K[1, 1]] + K[:2, 2]
    np.testing.assert_allclose(est.corners_px, px, atol=0.5)


def test_several_markers_are_sorted_and_filtered_by_id():
    """Markers come sorted by id; marker_ids restricts the report; track() picks one or None."""
    Ta = make_T(rot_x(np.pi), [-0.12, 0.0, 0.7])
    Tb = make_T(rot_x(np.pi), [0.12, 0.0, 0.7])
    img = render_markers(SIZE, K, [(9, Ta), (2, Tb)], L_M)
    assert [m.marker_id for m in _tracker().detect(img, K)] == [2, 9]
    assert [m.marker_id for m in _tracker(marker_ids=[9]).detect(img, K)] == [9]
    T_base_cam = make_T(rot_z(0.3), [0.5, 0.0, 1.0])
    frame = RGBDFrame(img, np.ones(img.shape[:2], np.float32), K, T_base_cam, 2.5)
    tr = _tracker()
    est = tr.track(frame, 9)
    assert est.t_s == 2.5
    np.testing.assert_allclose(est.T_base_marker(T_base_cam), T_base_cam @ est.T_cam_marker)
    assert tr.track(frame, 4) is None


def test_blank_image_and_lifecycle_errors():
    """No marker gives an empty list; detect before setup and unknown dictionaries raise."""
    blank = np.full((480, 640, 3), 128, np.uint8)
    assert _tracker().detect(blank, K) == []
    with pytest.raises(FsmHandoverError, match="setup"):
        MarkerTracker().detect(blank, K)
    with pytest.raises(FsmHandoverError, match="DICT_4X4_50"):
        MarkerTracker(dictionary="DICT_9X9_1")
    with pytest.raises(FsmHandoverError, match="marker_length_m"):
        MarkerTracker(marker_length_m=0.0)
    with pytest.raises(FsmHandoverError, match="uint8"):
        _tracker().detect(blank.astype(float), K)
