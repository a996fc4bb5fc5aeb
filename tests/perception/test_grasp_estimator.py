"""Tests of the grasp estimator: pairing, δ rule at any angle, grasp point, 3D back-projection."""

import math

import numpy as np
import pytest

from fsm_handover.frames import inv_T, make_T, rot_x, rot_z
from fsm_handover.perception import Detection, GraspEstimationError, GraspEstimator
from fsm_handover.perception.synthetic_render import look_at

# -- 2D synthetic shafts -------------------------------------------------------------------
# Along-axis layout [px] from the shaft centre: body -120..120 (radius 6), bearings at -80
# and +40 (half-length 8, radius 12), cogwheel at +80..+110 (radius 22): the gap from the
# bearing to the shaft end is 40 px on the plain side and 80 px on the cogwheel side.
BODY = (-120.0, 120.0, 6.0)
COG = (80.0, 110.0, 22.0)
BEARINGS = ((-80.0, 8.0, 12.0), (40.0, 8.0, 12.0))


def _rect_corners(centre, u, s0, s1, r):
    n = np.array([-u[1], u[0]])
    return np.array([centre + s * u + q * n for s in (s0, s1) for q in (-r, r)])


def _aabb(points):
    return np.concatenate([points.min(axis=0), points.max(axis=0)])


def shaft_detections(theta_rad, centre=(320.0, 240.0), cls="CSI", rng=None, jitter_px=0.0):
    """Shaft and RB boxes of the synthetic shaft at in-plane angle theta (cogwheel at +u)."""
    c = np.asarray(centre)
    u = np.array([math.cos(theta_rad), math.sin(theta_rad)])
    shaft_pts = np.vstack([_rect_corners(c, u, *BODY), _rect_corners(c, u, *COG)])
    dets = [Detection(cls, _aabb(shaft_pts), 0.9)]
    for s, h, r in BEARINGS:
        box = _aabb(_rect_corners(c, u, s - h, s + h, r))
        if rng is not None:
            box = box + rng.uniform(-jitter_px, jitter_px, 4)
        dets.append(Detection("RB", box, 0.8))
    bearing_px = np.array([c + s * u for s, _, _ in BEARINGS])
    return dets, u, bearing_px


@pytest.mark.parametrize("theta_deg", np.arange(0.0, 360.0, 7.5))
def test_cogwheel_end_and_grasp_point_at_any_angle(theta_deg):
    """The δ rule finds the cogwheel end and the grasp point lies on the axis at the ratio."""
    rng = np.random.default_rng(int(theta_deg * 10))
    dets, u, bearing_px = shaft_detections(math.radians(theta_deg), rng=rng, jitter_px=1.5)
    est = GraspEstimator().estimate_image(dets)
    assert est.class_name == "CSI"
    assert float(est.axis_img @ u) > 0.999
    assert abs(math.remainder(est.angle_img_rad - math.radians(theta_deg), 2 * math.pi)) < 0.03
    assert est.delta_px[1] > est.delta_px[0]
    np.testing.assert_allclose(est.rb_centers_px, bearing_px, atol=1.6)
    expected = bearing_px[0] + 0.75 * (bearing_px[1] - bearing_px[0])
    np.testing.assert_allclose(est.p_img_grasp_px, expected, atol=1.6)


def test_horizontal_shaft_gives_the_paper_delta():
    """At 0° the gaps equal the box-edge-to-bearing distances (40 and 80 px, as built)."""
    dets, _, _ = shaft_detections(0.0)
    est = GraspEstimator().estimate_image(dets)
    np.testing.assert_allclose(est.delta_px, [40.0, 80.0])
    np.testing.assert_allclose(est.ends_px, [[200.0, 240.0], [440.0, 240.0]])
    flipped, _, _ = shaft_detections(math.pi)
    assert GraspEstimator().estimate_image(flipped).axis_img[0] == pytest.approx(-1.0)


def test_cse_grasps_midway_and_ratios_and_rule_are_configurable():
    """CSE grasps midway; a custom ratio moves the point; "smaller_gap" flips the direction."""
    dets, u, b = shaft_detections(0.3, cls="CSE")
    est = GraspEstimator().estimate_image(dets)
    np.testing.assert_allclose(est.p_img_grasp_px, b.mean(axis=0), atol=1e-9)
    est = GraspEstimator({"CSE": 0.9}).estimate_image(dets)
    np.testing.assert_allclose(est.p_img_grasp_px, b[0] + 0.9 * (b[1] - b[0]), atol=1e-9)
    est = GraspEstimator(cogwheel_at="smaller_gap").estimate_image(dets)
    assert float(est.axis_img @ u) == pytest.approx(-1.0)


def test_pairing_picks_the_shaft_with_two_bearings_and_refuses_otherwise():
    """RB boxes outside the shaft are ignored; missing shafts or bearings give reasons."""
    dets, _, _ = shaft_detections(0.0)
    stray = Detection("RB", [10, 10, 26, 34], 0.99)
    other_shaft = Detection("CSE", [0, 300, 100, 340], 0.95)  # higher score, no bearings
    est = GraspEstimator().estimate_image([other_shaft, stray, *dets])
    assert est.class_name == "CSI"
    assert all(b.score == 0.8 for b in est.bearings)
    with pytest.raises(GraspEstimationError, match="no_shaft") as info:
        GraspEstimator().estimate_image(dets[1:])
    assert info.value.reason == "no_shaft"
    with pytest.raises(GraspEstimationError) as info:
        GraspEstimator().estimate_image(dets[:2] + [stray])
    assert info.value.reason == "no_bearings"
    with pytest.raises(GraspEstimationError) as info:
        GraspEstimator().estimate_image(dets, class_name="CSE")
    assert info.value.reason == "no_shaft"


def test_symmetric_shaft_is_ambiguous():
    """Equal gaps at both ends cannot tell the cogwheel end and are refused."""
    dets = [
        Detection("CSE", [100, 100, 300, 120]),
        Detection("RB", [140, 98, 160, 122]),
        Detection("RB", [240, 98, 260, 122]),
    ]
    with pytest.raises(GraspEstimationError) as info:
        GraspEstimator().estimate_image(dets)
    assert info.value.reason == "ambiguous_orientation"


# -- 3D back-projection ----------------------------------------------------------------------

K = np.array([[600.0, 0.0, 319.5], [0.0, 600.0, 239.5], [0.0, 0.0, 1.0]])
W, H = 640, 480


def _rays_base(T_base_cam):
    """Base-frame ray directions of every pixel, scaled so that their camera z is 1."""
    u, v = np.meshgrid(np.arange(W, dtype=float), np.arange(H, dtype=float))
    d_cam = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], -1)
    return d_cam @ T_base_cam[:3, :3].T


def _depth_plane(T_base_cam, z_plane=0.0):
    d = _rays_base(T_base_cam)
    return ((z_plane - T_base_cam[2, 3]) / d[..., 2]).astype(np.float32)


def _depth_cylinder(T_base_cam, a, e, radius, s_range):
    """Depth of a finite cylinder (axis point a, unit e, radius) in front of a z = 0 table."""
    depth = _depth_plane(T_base_cam).astype(float)
    d = _rays_base(T_base_cam)
    w = T_base_cam[:3, 3] - a
    d_perp = d - (d @ e)[..., None] * e
    w_perp = w - (w @ e) * e
    A = np.sum(d_perp**2, -1)
    B = 2 * d_perp @ w_perp
    C = w_perp @ w_perp - radius**2
    disc = B**2 - 4 * A * C
    hit = disc >= 0
    lam = np.where(hit, (-B - np.sqrt(np.where(hit, disc, 0))) / (2 * A), np.inf)
    s = (w @ e) + lam * (d @ e)
    hit &= (s >= s_range[0]) & (s <= s_range[1]) & (lam > 0)
    return np.where(hit & (lam < depth), lam, depth).astype(np.float32)


def _project(T_base_cam, p_base):
    p = (np.atleast_2d(p_base) - T_base_cam[:3, 3]) @ T_base_cam[:3, :3]
    return (p[:, :2] / p[:, 2:3]) * [K[0, 0], K[1, 1]] + K[:2, 2]


def _box_of(T_base_cam, a, e, s0, s1, r):
    """Image box of the cylinder piece s0..s1 of radius r (sampled surface points)."""
    n1 = np.cross(e, [0.0, 0.0, 1.0])
    n1 /= np.linalg.norm(n1)
    n2 = np.cross(e, n1)
    ang = np.linspace(0, 2 * np.pi, 48, endpoint=False)
    pts = [a + s * e + r * (math.cos(t) * n1 + math.sin(t) * n2) for s in (s0, s1) for t in ang]
    return _aabb(_project(T_base_cam, np.array(pts)))


def _ray_axis_point(T_base_cam, px, a, e):
    """Point of the axis line closest to the viewing ray of pixel px."""
    o = T_base_cam[:3, 3]
    d = T_base_cam[:3, :3] @ np.array([(px[0] - K[0, 2]) / K[0, 0], (px[1] - K[1, 2]) / K[1, 1], 1])
    # minimise |o + lam d - (a + s e)| over lam, s
    M = np.array([[d @ d, -(d @ e)], [d @ e, -(e @ e)]])
    _lam, s = np.linalg.solve(M, [(a - o) @ d, (a - o) @ e])
    return a + s * e


def test_back_projection_onto_a_plane_recovers_known_points():
    """Bearings lying on a tilted-view table plane are recovered in the base to < 1 mm."""
    T_base_cam = look_at([0.45, -0.25, 0.65], [0.5, 0.05, 0.0], up=[1.0, 0.0, 0.0])
    depth = _depth_plane(T_base_cam)
    p_b = np.array([[0.42, 0.02, 0.0], [0.58, 0.10, 0.0]])
    e = (p_b[1] - p_b[0]) / np.linalg.norm(p_b[1] - p_b[0])
    px = _project(T_base_cam, p_b)
    u = (px[1] - px[0]) / np.linalg.norm(px[1] - px[0])
    ends = np.array([px[0] - 30 * u, px[1] + 60 * u])
    n = np.array([-u[1], u[0]])
    shaft_box = _aabb(np.vstack([ends + 5 * n, ends - 5 * n]))
    dets = [Detection("CSI", shaft_box, 0.9)] + [
        Detection("RB", [p[0] - 8, p[1] - 8, p[0] + 8, p[1] + 8], 0.9) for p in px
    ]
    est = GraspEstimator().estimate(dets, depth, K, T_base_cam, t_s=1.25)
    np.testing.assert_allclose(est.p_base_rb_m, p_b, atol=1e-3)
    np.testing.assert_allclose(est.cogwheel_dir_base, e, atol=5e-3)
    assert est.yaw_base_rad == pytest.approx(math.atan2(e[1], e[0]), abs=5e-3)
    g_px = px[0] + 0.75 * (px[1] - px[0])
    np.testing.assert_allclose(
        est.p_base_grasp_m, _ray_axis_point(T_base_cam, g_px, p_b[0], e), atol=1e-3
    )
    assert abs(est.p_base_grasp_m[2]) < 1e-3
    assert est.t_s == 1.25
    np.testing.assert_allclose(np.abs(est.axis_base), np.abs(e), atol=5e-3)
    T = est.T_base_grasp(approach_base=[0.0, 0.0, -1.0])
    np.testing.assert_allclose(T[:3, 0], est.cogwheel_dir_base)
    np.testing.assert_allclose(T[:3, 2], [0, 0, -1], atol=1e-3)
    assert abs(T[:3, 2] @ T[:3, 0]) < 1e-12
    np.testing.assert_allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-12)


@pytest.mark.parametrize("yaw_deg", [20.0, 135.0, 250.0])
def test_rendered_cylinder_grasp_point_lies_on_the_axis(yaw_deg):
    """On a ray-cast shaft (r = 15 mm) the estimate lands on the axis within 2 mm."""
    r = 0.015
    yaw = math.radians(yaw_deg)
    e = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    centre = np.array([0.5, 0.0, r])
    T_base_cam = look_at([0.5 - 0.25, -0.2, 0.6], [0.5, 0.0, 0.0], up=[1.0, 0.0, 0.0])
    depth = _depth_cylinder(T_base_cam, centre, e, r, (-0.12, 0.12))
    pieces = [
        _box_of(T_base_cam, centre, e, -0.12, 0.12, r),
        _box_of(T_base_cam, centre, e, 0.08, 0.11, 0.03),
    ]
    shaft_box = np.concatenate([np.min(pieces, 0)[:2], np.max(pieces, 0)[2:]])
    dets = [Detection("CSI", shaft_box, 0.9)]
    for s in (-0.08, 0.04):
        dets.append(Detection("RB", _box_of(T_base_cam, centre, e, s - 0.01, s + 0.01, r + 0.002)))
    est = GraspEstimator(shaft_radius_m=r).estimate(dets, depth, K, T_base_cam)
    assert float(est.cogwheel_dir_base @ e) > math.cos(math.radians(2.0))
    truth = _ray_axis_point(T_base_cam, est.image.p_img_grasp_px, centre, e)
    assert np.linalg.norm(est.p_base_grasp_m - truth) < 0.002
    s_grasp = (truth - centre) @ e
    assert -0.08 < s_grasp < 0.04  # between the bearings, nearer the cogwheel-side one
    assert s_grasp > -0.02
    naive = GraspEstimator(shaft_radius_m=0.0).estimate(dets, depth, K, T_base_cam)
    assert np.linalg.norm(naive.p_base_grasp_m - truth) > 0.8 * r


def test_missing_depth_is_refused():
    """An all-NaN (or out-of-range) depth image gives the "no_depth" reason."""
    dets, _, _ = shaft_detections(0.0)
    depth = np.full((H, W), np.nan, np.float32)
    T = make_T(rot_x(np.pi) @ rot_z(0.1), [0.5, 0.0, 0.6])
    with pytest.raises(GraspEstimationError) as info:
        GraspEstimator().estimate(dets, depth, K, T)
    assert info.value.reason == "no_depth"
    far = np.full((H, W), 50.0, np.float32)
    with pytest.raises(GraspEstimationError, match="no_depth"):
        GraspEstimator().estimate(dets, far, K, inv_T(inv_T(T)))
