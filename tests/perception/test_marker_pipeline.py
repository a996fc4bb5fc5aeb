"""Tests of the receiver's marker pipeline on rendered views: pose error, stability on sim time."""

from __future__ import annotations

import numpy as np
import pytest

from fsm_handover.frames import make_T
from fsm_handover.perception import MarkerTracker, StabilityMonitor
from fsm_handover.perception.evaluation import R_HAND_FORWARD, evaluate_marker
from fsm_handover.sim_backends._kin import solve_ik
from fsm_handover.sim_backends.cell_config import CellConfig
from fsm_handover.sim_backends.pybullet_backend import PybulletBackend
from fsm_handover.sim_backends.scene_extras import render_view


@pytest.fixture(scope="module")
def backend():
    b = PybulletBackend(CellConfig())
    yield b
    b.close()


def test_marker_position_error_at_04_to_1_m(backend):
    """12 random receiver views at 0.4-1.0 m: marker always found, median error <= 10 mm."""
    ev = evaluate_marker(backend, 12, seed=11)
    assert ev.missed == 0
    assert len(ev.errors_m) == 12
    assert ev.distances_m.min() >= 0.38
    assert ev.distances_m.max() <= 1.02
    assert np.median(ev.errors_m) <= 0.010
    summary = ev.to_json()
    assert summary["views"] == 12
    assert summary["marker_err_mm"]["median"] == pytest.approx(
        1000 * np.median(ev.errors_m), abs=1e-3
    )


def test_evaluation_restores_the_scene(backend):
    """After the evaluation both arms and the shaft are back where they were."""
    q_g = backend.robot("giver").read().q_rad
    q_r = backend.robot("receiver").read().q_rad
    T_s = backend.truth.body_pose("shaft")
    evaluate_marker(backend, 2, seed=5)
    assert np.allclose(backend.robot("giver").read().q_rad, q_g)
    assert np.allclose(backend.robot("receiver").read().q_rad, q_r)
    assert np.allclose(backend.truth.body_pose("shaft"), T_s)


def test_stable_after_half_a_second_of_still_frames(backend):
    """Receiver frames of a still giver every 0.1 s (sim time) become stable at 0.5 s; a 3 cm
    move of the hand breaks the run."""
    giver = backend.robot("giver")
    q_save = giver.read().q_rad
    spec = backend.truth.marker
    tracker = MarkerTracker(marker_length_m=spec.size_m, marker_ids=[spec.marker_id])
    tracker.setup()
    monitor = StabilityMonitor(threshold_m=0.005, hold_s=0.5)
    q_init = np.array([0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.785])
    try:
        stable = []
        for k in range(8):
            x = 0.60 if k < 7 else 0.57
            T_goal = make_T(R_HAND_FORWARD, [x, 0.0, 0.55])
            giver.reset_joints(solve_ik(giver, "panda_hand_tcp", T_goal, q_init))
            view = render_view(backend, "receiver", segmentation=False)
            est = tracker.detect(view.rgb, view.K, t_s=0.1 * k)
            assert len(est) == 1
            p_world = (view.T_world_cam @ np.append(est[0].p_cam_marker_m, 1.0))[:3]
            truth = backend.truth.marker_pose()[:3, 3]
            assert np.linalg.norm(p_world - truth) < 0.01
            stable.append(monitor.update(0.1 * k, p_world))
        assert stable == [False] * 5 + [True, True, False]
    finally:
        giver.reset_joints(q_save)


@pytest.mark.slow
def test_marker_error_over_60_views(backend):
    """60 random views at 0.4-1.0 m: median error <= 10 mm, at most one view missed."""
    ev = evaluate_marker(backend, 60, seed=1234)
    assert ev.missed <= 1
    assert np.median(ev.errors_m) <= 0.010
