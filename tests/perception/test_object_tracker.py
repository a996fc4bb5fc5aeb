"""The human-to-robot object tracker against a ray-cast cylinder of known pose."""

import numpy as np
import pytest

from fsm_handover.errors import FsmHandoverError
from fsm_handover.frames import make_T
from fsm_handover.perception import ClassModel, ObjectColorDetector, ObjectTracker
from fsm_handover.perception.object_tracker import backproject
from fsm_handover.sim_backends.base import RGBDFrame

BOTTLE_RGB = (30, 120, 220)
SKIN_RGB = (220, 150, 110)
K = np.array([[150.0, 0.0, 80.0], [0.0, 150.0, 60.0], [0.0, 0.0, 1.0]])
# camera 0.6 m in front of the object, looking along base -y (x right, y down, z forward)
T_BASE_CAM = make_T(np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, -1.0, 0.0]]).T,
                    [0.0, 0.3, 0.25])
CYLINDER = ClassModel(radius_m=0.03, mass_kg=0.3, grasp_from_top_m=0.05)


def _render(c_cam_m, u_cam, length_m, radius_m, hand_rows=None, shape=(120, 160)):
    """RGB-D image of a bottle-coloured cylinder (centre ``c_cam_m``, axis ``u_cam``, camera
    frame) by ray casting, with an optional skin patch (rows, cols) at the cylinder's depth."""
    H, W = shape
    v, u = np.mgrid[0:H, 0:W].astype(float)
    d = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], -1)
    a = np.asarray(u_cam, float) / np.linalg.norm(u_cam)
    c = np.asarray(c_cam_m, float)
    dp = d - (d @ a)[..., None] * a  # ray direction perpendicular to the axis
    cp = -c + (c @ a) * a  # camera origin minus c, perpendicular part
    A = np.sum(dp * dp, -1)
    B = 2.0 * (dp @ cp)
    C = cp @ cp - radius_m ** 2
    disc = B * B - 4 * A * C
    ok = disc >= 0
    t = np.where(ok, (-B - np.sqrt(np.maximum(disc, 0.0))) / (2 * A), 0.0)
    along = (t[..., None] * d - c) @ a
    hit = ok & (np.abs(along) <= 0.5 * length_m)
    rgb = np.full((H, W, 3), 90, np.uint8)
    depth = np.zeros((H, W), np.float32)
    rgb[hit] = BOTTLE_RGB
    depth[hit] = t[hit]  # d has z = 1: the ray parameter is the depth
    if hand_rows is not None:
        (r0, r1), (c0, c1) = hand_rows
        rgb[r0:r1, c0:c1] = SKIN_RGB
        depth[r0:r1, c0:c1] = c[2]
    return RGBDFrame(rgb=rgb, depth_m=depth, K=K, T_base_cam=T_BASE_CAM, t_s=1.25)


def _track(frame):
    dets = ObjectColorDetector().detect(frame.rgb)
    return ObjectTracker({"bottle": CYLINDER}).update(frame, dets)


def _to_base(p_cam):
    return T_BASE_CAM[:3, :3] @ np.asarray(p_cam) + T_BASE_CAM[:3, 3]


def test_backproject_inverts_the_pinhole_projection():
    """Base points projected with K and T_base_cam and back-projected at their depth return."""
    rng = np.random.default_rng(3)
    p_cam = rng.uniform([-0.1, -0.1, 0.4], [0.1, 0.1, 0.9], (20, 3))
    uv = (K @ p_cam.T).T
    u_px, v_px = uv[:, 0] / uv[:, 2], uv[:, 1] / uv[:, 2]
    got = backproject(K, T_BASE_CAM, v_px, u_px, p_cam[:, 2])
    assert np.allclose(got, p_cam @ T_BASE_CAM[:3, :3].T + T_BASE_CAM[:3, 3])


def test_upright_cylinder_axis_centre_and_grasp_point():
    """An upright cylinder held at its bottom: axis up (away from the hand) within 2 degrees,
    centre on the axis within 5 mm, grasp point ``grasp_from_top_m`` below the top within 1 cm."""
    c_cam = np.array([0.0, 0.0, 0.6])
    u_cam = np.array([0.0, -1.0, 0.0])  # image up = base +z
    L = 0.2
    est = _track(_render(c_cam, u_cam, L, 0.03, hand_rows=((88, 100), (72, 88))))
    assert est is not None
    assert est.class_name == "bottle"
    assert est.t_s == 1.25
    u_true = T_BASE_CAM[:3, :3] @ u_cam
    assert np.degrees(np.arccos(est.u_base_axis @ u_true)) < 2.0
    c_base = _to_base(c_cam)
    off = est.p_base_obj_m - c_base
    assert np.linalg.norm(off - (off @ u_true) * u_true) < 0.005
    grasp_true = c_base + u_true * (0.5 * L - CYLINDER.grasp_from_top_m)
    assert np.linalg.norm(est.p_base_grasp_m - grasp_true) < 0.01
    assert est.p_base_hand_m.shape[0] > 0
    assert est.p_base_hand_centre_m[2] < c_base[2]
    assert est.radius_m == CYLINDER.radius_m
    assert est.n_pixels > 200


def test_axis_points_away_from_the_hand():
    """The same cylinder held at its top: the estimated axis flips to point down."""
    c_cam = np.array([0.0, 0.0, 0.6])
    est = _track(_render(c_cam, [0.0, -1.0, 0.0], 0.2, 0.03, hand_rows=((20, 32), (72, 88))))
    assert est.u_base_axis @ (T_BASE_CAM[:3, :3] @ [0.0, -1.0, 0.0]) < -0.99


def test_tilted_cylinder_axis():
    """A cylinder tilted 30 degrees in the image plane: the axis is found within 3 degrees."""
    th = np.radians(30.0)
    u_cam = np.array([np.sin(th), -np.cos(th), 0.0])
    est = _track(_render([0.0, 0.0, 0.6], u_cam, 0.2, 0.03))
    u_true = T_BASE_CAM[:3, :3] @ u_cam
    assert np.degrees(np.arccos(abs(est.u_base_axis @ u_true))) < 3.0


def test_estimate_is_read_only_and_has_a_pose():
    """The estimate's arrays are read-only; its pose has z along the axis at the centre."""
    est = _track(_render([0.0, 0.0, 0.6], [0.0, -1.0, 0.0], 0.2, 0.03))
    with pytest.raises(ValueError, match="read-only"):
        est.u_base_axis[0] = 1.0
    T = est.T_base_obj()
    assert np.allclose(T[:3, 2], est.u_base_axis)
    assert np.allclose(T[:3, 3], est.p_base_obj_m)
    assert np.allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-9)


def test_no_estimate_without_a_known_class_or_enough_pixels():
    """No detection of a modelled class, or too few object pixels, gives ``None``."""
    frame = _render([0.0, 0.0, 0.6], [0.0, -1.0, 0.0], 0.2, 0.03)
    dets = ObjectColorDetector().detect(frame.rgb)
    assert ObjectTracker({"bottle": CYLINDER}).update(frame, []) is None
    assert ObjectTracker({"banana": CYLINDER}).update(frame, dets) is None
    assert ObjectTracker({"bottle": CYLINDER}, min_pixels=10_000).update(frame, dets) is None


def test_bad_tracker_arguments_are_refused():
    """A class without a colour model, or a non-positive size, raises at construction."""
    with pytest.raises(FsmHandoverError, match="no colour model for classes \\['mug'\\]"):
        ObjectTracker({"mug": CYLINDER})
    with pytest.raises(FsmHandoverError, match="min_pixels"):
        ObjectTracker(min_pixels=0)
