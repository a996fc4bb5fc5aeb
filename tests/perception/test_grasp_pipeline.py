"""Tests of the giver's grasp pipeline on rendered views: grasp point, cogwheel end, calibration."""

from __future__ import annotations

import numpy as np
import pytest

from fsm_handover.frames import make_T
from fsm_handover.perception import Detection, GraspEstimator, OracleDetector
from fsm_handover.perception.calibration_scene import calibrate_giver_camera
from fsm_handover.perception.color_detector import ColorDetector, ShaftFinding
from fsm_handover.perception.dataset import PARK_XYZ_M
from fsm_handover.perception.evaluation import evaluate_grasps
from fsm_handover.perception.grasp_pipeline import (
    GiverGraspPipeline,
    giver_grasp_estimator,
    grasp_candidates,
    grasp_ratios_from_specs,
)
from fsm_handover.sim_backends.assets import SHAFT_SPECS

N_SCENES = 20
SEED = 31337


@pytest.fixture(scope="module")
def detector():
    d = ColorDetector()
    d.setup()
    return d


@pytest.fixture(scope="module")
def samples(gen):
    rng = np.random.default_rng(SEED)
    return [gen.sample(rng) for _ in range(N_SCENES)]


@pytest.fixture(scope="module")
def candidates(samples, detector):
    return [grasp_candidates(detector, s.rgb) for s in samples]


@pytest.fixture(scope="module")
def calibration(gen):
    return calibrate_giver_camera(gen.backend)


def test_grasp_ratios_match_the_specs():
    """CSE grasps midway between the bearings, CSI at 0.7 towards the cogwheel (the spec's s)."""
    ratios = grasp_ratios_from_specs()
    assert ratios["CSE"] == pytest.approx(0.5)
    assert ratios["CSI"] == pytest.approx(0.7)
    for name, spec in SHAFT_SPECS.items():
        b0, b1 = spec.bearing_s_m
        assert b0 + ratios[name] * (b1 - b0) == pytest.approx(spec.giver_grasp_s_m)
    est = giver_grasp_estimator()
    assert est.grasp_ratio["CSI"] == pytest.approx(0.7)
    assert 0.012 <= est.shaft_radius_m <= 0.013
    assert 0.024 <= est.bearing_radius_m <= 0.026


def test_grasp_point_and_cogwheel_end_on_random_scenes(samples, detector, candidates):
    """20 random scenes: all whole shafts found, cogwheel ends right, median <= 5 mm, p95 <= 10."""
    ev = evaluate_grasps(samples, detector, candidates=candidates)
    assert len(ev.trials) >= 30
    assert all(t.detected and t.estimated for t in ev.trials)
    assert ev.cogwheel_correct_rate == 1.0
    assert all(t.class_correct for t in ev.trials)
    assert ev.percentile_mm(50) <= 5.0
    assert ev.percentile_mm(95) <= 10.0


def test_calibrated_camera_is_nearly_as_good(samples, detector, candidates, calibration):
    """With the DLT camera model the grasp error stays within 1.5x of the true camera's."""
    true = evaluate_grasps(samples, detector, candidates=candidates)
    model = (calibration.K, calibration.T_hand_cam)
    cal = evaluate_grasps(samples, detector, camera_model=model, candidates=candidates)
    assert cal.percentile_mm(50) <= 1.5 * true.percentile_mm(50)
    assert cal.percentile_mm(95) <= 1.5 * true.percentile_mm(95)
    assert cal.cogwheel_correct_rate == true.cogwheel_correct_rate


def test_delta_rule_alone_misses_cogwheel_ends(samples, detector, candidates):
    """Feeding only the boxes to the base estimator's δ rule is worse than the findings."""
    plain = [[(s, None, rbs) for s, _, rbs in c] for c in candidates]
    base = evaluate_grasps(samples, detector, GraspEstimator(**_spec_kwargs()), candidates=plain)
    ours = evaluate_grasps(samples, detector, candidates=candidates)
    assert base.cogwheel_correct_rate < ours.cogwheel_correct_rate


def _spec_kwargs() -> dict:
    est = giver_grasp_estimator()
    return {
        "grasp_ratio": est.grasp_ratio,
        "shaft_radius_m": est.shaft_radius_m,
        "bearing_radius_m": est.bearing_radius_m,
    }


def _default_scene_frame(gen):
    """The cell's default view: CSE lying in the box, giver at q0; frame and shaft pose."""
    b = gen.backend
    b.set_body_pose(gen.shaft_bodies["CSI"], make_T(np.eye(3), PARK_XYZ_M))
    T_ws = gen._T_world_shaft("CSE", 0.02, -0.01, 2.8)
    b.set_body_pose(gen.shaft_bodies["CSE"], T_ws)
    giver = b.robot("giver")
    giver.reset_joints(np.array(b.cell.giver.q0_rad))
    for _ in range(50):  # past the camera's rate limit: a fresh frame
        b.step()
    frame = giver.cameras["wrist"].capture()
    T_base_hand = np.linalg.inv(giver.T_world_base) @ giver.T_world_link("panda_hand")
    T_bs = np.linalg.inv(giver.T_world_base) @ T_ws
    return frame, T_base_hand, T_bs


def test_pipeline_on_a_wrist_camera_frame(gen, calibration):
    """GiverGraspPipeline on the wrist camera's frame: grasp within 5 mm, cogwheel end right."""
    frame, T_base_hand, T_bs = _default_scene_frame(gen)
    spec = SHAFT_SPECS["CSE"]
    p_true = (T_bs @ np.array([spec.giver_grasp_s_m, 0.0, 0.0, 1.0]))[:3]
    for model in (None, (calibration.K, calibration.T_hand_cam)):
        pipe = GiverGraspPipeline(camera_model=model)
        g = pipe.estimate(frame, T_base_hand=T_base_hand)
        assert g.class_name == "CSE"
        assert np.linalg.norm(g.p_base_grasp_m - p_true) <= 0.005
        assert g.cogwheel_dir_base @ T_bs[:3, 0] > 0.99
        assert g.t_s == frame.t_s


def test_pipeline_with_a_box_only_detector(gen):
    """With a detector that gives only boxes (the oracle) the estimator's own δ rule is used."""
    frame, T_base_hand, T_bs = _default_scene_frame(gen)
    truths = gen.backend.truth.gt_boxes("giver")
    oracle = OracleDetector(lambda: [Detection(t.class_name, t.box_xyxy_px) for t in truths])
    pipe = GiverGraspPipeline(detector=oracle)
    cands = pipe.candidates(frame.rgb)
    assert [c[1] for c in cands] == [None]
    g = pipe.estimate(frame)
    spec = SHAFT_SPECS["CSE"]
    p_true = (T_bs @ np.array([spec.giver_grasp_s_m, 0.0, 0.0, 1.0]))[:3]
    assert np.linalg.norm(g.p_base_grasp_m - p_true) <= 0.006


def test_finding_keeps_its_order_where_delta_agrees():
    """On a clear horizontal shaft the finding's image estimate equals the δ rule's."""
    shaft = Detection("CSI", np.array([80.0, 228.0, 320.0, 252.0]), 0.9)
    rb_plain = Detection("RB", np.array([112.0, 228.0, 128.0, 252.0]), 0.8)
    rb_cog = Detection("RB", np.array([232.0, 228.0, 248.0, 252.0]), 0.8)
    est = giver_grasp_estimator()
    finding = ShaftFinding(shaft, (rb_plain, rb_cog), np.array([320.0, 240.0]), True)
    a = est.image_from_finding(finding)
    b = GraspEstimator(grasp_ratio=est.grasp_ratio).estimate_image([shaft, rb_plain, rb_cog])
    assert np.allclose(a.rb_centers_px, b.rb_centers_px)
    assert np.allclose(a.p_img_grasp_px, b.p_img_grasp_px)
    assert np.allclose(a.delta_px, b.delta_px)
    assert a.axis_img @ b.axis_img == pytest.approx(1.0)
    # the finding's order wins where the boxes would say otherwise
    flipped = ShaftFinding(shaft, (rb_cog, rb_plain), np.array([80.0, 240.0]), True)
    c = est.image_from_finding(flipped)
    assert c.axis_img @ b.axis_img == pytest.approx(-1.0)
    assert c.p_img_grasp_px[0] == pytest.approx(240.0 - 0.7 * 120.0)


@pytest.mark.slow
def test_grasps_over_100_placements(gen, detector, calibration):
    """100 placements: cogwheel end >= 99 %, median <= 5 mm, p95 <= 10 mm, calibrated <= 1.5x."""
    rng = np.random.default_rng(2718)
    samples = [gen.sample(rng) for _ in range(100)]
    cands = [grasp_candidates(detector, s.rgb) for s in samples]
    true = evaluate_grasps(samples, detector, candidates=cands)
    cal = evaluate_grasps(
        samples, detector, camera_model=(calibration.K, calibration.T_hand_cam), candidates=cands
    )
    assert true.cogwheel_correct_rate >= 0.99
    assert true.percentile_mm(50) <= 5.0
    assert true.percentile_mm(95) <= 10.0
    assert cal.percentile_mm(50) <= 1.5 * true.percentile_mm(50)
