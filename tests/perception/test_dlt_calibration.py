"""Tests of the normalised DLT, its decomposition, the ArUco cube target and the YAML file."""

import numpy as np
import pytest

from fsm_handover.errors import ConfigError
from fsm_handover.frames import inv_T, make_T, rot_x, rot_z
from fsm_handover.perception import (
    CalibrationError,
    CalibrationTarget,
    CameraCalibration,
    calibrate_dlt,
    camera_pose_from_target,
    decompose_projection,
    detect_target_points,
    load_calibration,
    save_calibration,
)
from fsm_handover.perception.dlt_calibration import project, rq3
from fsm_handover.perception.synthetic_render import look_at, marker_texture, render_textures

K_TRUE = np.array([[610.0, 0.0, 322.0], [0.0, 604.0, 236.5], [0.0, 0.0, 1.0]])
CUBE_CENTRE = np.array([0.15, 0.15, 0.15])


def _camera(rng, distance_m=1.0):
    """T_cam_target of a camera looking at the cube target from around (1, 1, 1)."""
    d = np.array([1.0, 1.0, 1.0]) / np.sqrt(3) + rng.uniform(-0.2, 0.2, 3)
    d /= np.linalg.norm(d)
    T_target_cam = look_at(CUBE_CENTRE + distance_m * d, CUBE_CENTRE + rng.uniform(-0.02, 0.02, 3))
    return inv_T(T_target_cam)


def _P(K, T_cam_target):
    return K @ T_cam_target[:3, :]


def _focal_error(K):
    return max(abs(K[0, 0] / K_TRUE[0, 0] - 1), abs(K[1, 1] / K_TRUE[1, 1] - 1))


def test_noise_free_points_recover_the_camera_exactly():
    """Without noise K, R and t come back to numerical precision and the RMS is ~0."""
    rng = np.random.default_rng(0)
    T = make_T(rot_z(0.3) @ rot_x(2.6), [0.05, -0.02, 1.1])
    X = rng.uniform(-0.2, 0.2, (30, 3))
    x = project(_P(K_TRUE, T), X)
    res = calibrate_dlt(X, x)
    np.testing.assert_allclose(res.K, K_TRUE, atol=1e-6)
    np.testing.assert_allclose(res.R, T[:3, :3], atol=1e-9)
    np.testing.assert_allclose(res.t_m, T[:3, 3], atol=1e-8)
    np.testing.assert_allclose(res.T_cam_target @ res.T_target_cam, np.eye(4), atol=1e-12)
    assert res.rms_px < 1e-8


def test_noisy_cube_target_points_recover_focal_within_one_percent():
    """0.2 px noise on the 108 cube-target corners: focal within 1 %, pose close, RMS <= 0.5 px."""
    rng = np.random.default_rng(1)
    target = CalibrationTarget.cube_corner()
    n = len(target.points_m)
    for _ in range(10):
        T = _camera(rng, distance_m=rng.uniform(0.8, 1.0))
        x = project(_P(K_TRUE, T), target.points_m) + rng.normal(0.0, 0.2, (n, 2))
        res = calibrate_dlt(target.points_m, x)
        assert _focal_error(res.K) <= 0.01
        assert abs(res.K[0, 2] - K_TRUE[0, 2]) < 5.0
        assert abs(res.K[1, 2] - K_TRUE[1, 2]) < 5.0
        assert np.linalg.norm(res.T_target_cam[:3, 3] - inv_T(T)[:3, 3]) < 0.01
        assert np.degrees(np.arccos((np.trace(res.R.T @ T[:3, :3]) - 1) / 2)) < 0.5
        assert res.rms_px <= 0.5
        assert np.linalg.det(res.R) == pytest.approx(1.0)


def test_refinement_lowers_the_reprojection_error():
    """Levenberg-Marquardt refinement never raises the RMS of the linear DLT."""
    rng = np.random.default_rng(2)
    target = CalibrationTarget.cube_corner(markers_per_side=2)
    x = project(_P(K_TRUE, _camera(rng)), target.points_m) + rng.normal(0.0, 0.5, (48, 2))
    linear = calibrate_dlt(target.points_m, x, refine=False)
    refined = calibrate_dlt(target.points_m, x)
    assert refined.rms_px <= linear.rms_px + 1e-12


def test_rendered_aruco_cube_target_calibrates_the_camera():
    """Markers rendered on three cube faces are found and calibrate K to within 1 %, RMS < 1 px."""
    rng = np.random.default_rng(3)
    target = CalibrationTarget.cube_corner(edge_m=0.30, markers_per_side=2, first_id=10)
    T = _camera(rng, distance_m=0.9)
    items = []
    for mid in target.ids:
        tex, ratio = marker_texture(mid, target.dictionary)
        items.append((tex, T @ target.marker_poses[mid], target.marker_length_m * ratio))
    img = render_textures((640, 480), K_TRUE, items, noise_sigma=1.0, rng=rng)
    found = detect_target_points(img, target)
    assert len(found.marker_ids) == 12
    res = calibrate_dlt(found.points_m, found.points_px)
    assert _focal_error(res.K) <= 0.01
    assert res.rms_px <= 1.0
    assert np.linalg.norm(res.T_target_cam[:3, 3] - inv_T(T)[:3, 3]) < 0.01


def test_degenerate_inputs_raise_clear_errors():
    """Too few, coplanar, collinear or mismatched correspondences raise CalibrationError."""
    rng = np.random.default_rng(4)
    T = make_T(rot_x(np.pi), [0.0, 0.0, 1.0])
    X = rng.uniform(-0.2, 0.2, (5, 3))
    with pytest.raises(CalibrationError, match="at least 6"):
        calibrate_dlt(X, project(_P(K_TRUE, T), X))
    plane = np.column_stack([rng.uniform(-0.2, 0.2, (20, 2)), np.zeros(20)])
    with pytest.raises(CalibrationError, match="coplanar"):
        calibrate_dlt(plane, project(_P(K_TRUE, T), plane))
    line = np.outer(np.linspace(0, 1, 10), [0.1, 0.2, 0.3])
    with pytest.raises(CalibrationError, match="collinear"):
        calibrate_dlt(line, project(_P(K_TRUE, T), line))
    with pytest.raises(CalibrationError, match="image points"):
        calibrate_dlt(rng.uniform(size=(8, 3)), rng.uniform(size=(7, 2)))


def test_decomposition_fixes_signs_and_rq_is_exact():
    """P scaled by a negative factor still gives det R = +1 and a positive-diagonal K."""
    T = make_T(rot_z(-1.0) @ rot_x(2.0), [0.1, 0.2, 0.9])
    K, R, t = decompose_projection(-3.7 * _P(K_TRUE, T))
    np.testing.assert_allclose(K, K_TRUE, atol=1e-9)
    np.testing.assert_allclose(R, T[:3, :3], atol=1e-12)
    np.testing.assert_allclose(t, T[:3, 3], atol=1e-12)
    M = np.random.default_rng(5).normal(size=(3, 3))
    U, Q = rq3(M)
    np.testing.assert_allclose(U @ Q, M, atol=1e-12)
    np.testing.assert_allclose(np.tril(U, -1), 0.0, atol=1e-12)
    assert np.all(np.diag(U) > 0)
    np.testing.assert_allclose(Q @ Q.T, np.eye(3), atol=1e-12)


def test_cube_target_geometry():
    """The cube target has 4 corners per marker on three orthogonal outward faces."""
    target = CalibrationTarget.cube_corner(edge_m=0.2, markers_per_side=2, first_id=3)
    assert target.ids == tuple(range(3, 15))
    pts = target.points_m
    assert pts.shape == (48, 3)
    on_face = np.isclose(pts, 0.2)
    assert np.all(on_face.sum(axis=1) == 1)
    assert np.all((pts >= 0) & (pts <= 0.2 + 1e-12))
    for mid in target.ids:
        T = target.marker_poses[mid]
        assert np.isclose(T[:3, 3] @ T[:3, 2], 0.2)  # normal points outward
    with pytest.raises(Exception, match="marker_length_m"):
        CalibrationTarget.cube_corner(edge_m=0.2, markers_per_side=2, marker_length_m=0.15)


def test_calibration_yaml_round_trip_and_errors(tmp_path):
    """save/load keep K, poses and RMS; bad files raise ConfigError naming file and key."""
    T_base_target = make_T(rot_z(0.5), [0.6, 0.1, 0.0])
    T_cam_target = make_T(rot_x(2.5), [0.0, 0.05, 0.8])
    T_base_cam = camera_pose_from_target(T_cam_target, T_base_target)
    np.testing.assert_allclose(T_base_cam @ T_cam_target, T_base_target, atol=1e-12)
    calib = CameraCalibration(K_TRUE, T_base_cam=T_base_cam, rms_px=0.21, image_size_wh=(640, 480))
    path = save_calibration(tmp_path / "cam.yaml", calib)
    back = load_calibration(path)
    np.testing.assert_allclose(back.K, K_TRUE)
    np.testing.assert_allclose(back.T_base_cam, T_base_cam)
    assert back.T_hand_cam is None
    assert back.rms_px == 0.21
    assert back.image_size_wh == (640, 480)
    bad = tmp_path / "bad.yaml"
    bad.write_text("K: [[1, 0, 0], [0, 1, 0]]\n")
    with pytest.raises(ConfigError, match=r"bad\.yaml: key 'K'"):
        load_calibration(bad)
    bad.write_text("K: [[600, 0, 320], [0, 600, 240], [0, 0, 1]]\nT_cam: 3\n")
    with pytest.raises(ConfigError, match="unknown keys"):
        load_calibration(bad)
    bad.write_text("K: [[600, 0, 320], [0, 600, 240], [0, 0, 1]]\nT_hand_cam: [[2, 0, 0, 0]]\n")
    with pytest.raises(ConfigError, match="T_hand_cam"):
        load_calibration(bad)
    with pytest.raises(ConfigError, match="does not exist"):
        load_calibration(tmp_path / "missing.yaml")
