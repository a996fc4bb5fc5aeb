"""Tests of the minimum-jerk SE(3) trajectory."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from fsm_handover.controllers import MinJerkSE3, min_jerk
from fsm_handover.errors import ConfigError
from fsm_handover.frames import pose_from_xyz_rpy

LIMITS = {"v_max_mps": 0.3, "a_max_mps2": 0.8, "w_max_radps": 0.9, "alpha_max_radps2": 2.0}


def random_motion(rng):
    T0 = pose_from_xyz_rpy(rng.uniform(-0.5, 0.5, 3), rng.uniform(-np.pi, np.pi, 3))
    T1 = pose_from_xyz_rpy(rng.uniform(-0.5, 0.5, 3), rng.uniform(-np.pi, np.pi, 3))
    return T0, T1


def test_boundary_conditions():
    """Start and goal poses at t0 and t0 + T with zero twist; before/after hold them."""
    rng = np.random.default_rng(60)
    T0, T1 = random_motion(rng)
    traj = MinJerkSE3(T0, T1, **LIMITS, t0_s=1.0)
    for t, T_exp in ((0.0, T0), (1.0, T0), (traj.t_end_s, T1), (traj.t_end_s + 5.0, T1)):
        T, twist = traj.sample(t)
        np.testing.assert_allclose(T, T_exp, atol=1e-12)
        np.testing.assert_allclose(twist, 0.0, atol=1e-12)
    s, ds, dds = min_jerk(1.0)
    assert (s, ds, dds) == pytest.approx((1.0, 0.0, 0.0))


def test_duration_respects_and_meets_the_limits():
    """Sampled speeds and accelerations stay within the limits, one of them reached (1 %)."""
    rng = np.random.default_rng(61)
    for _ in range(5):
        T0, T1 = random_motion(rng)
        traj = MinJerkSE3(T0, T1, **LIMITS)
        t = np.linspace(0.0, traj.duration_s, 2001)
        tw = np.array([traj.sample(ti).twist_base for ti in t])
        v = np.linalg.norm(tw[:, :3], axis=1)
        w = np.linalg.norm(tw[:, 3:], axis=1)
        dt = t[1] - t[0]
        a = np.abs(np.diff(v)) / dt
        alpha = np.abs(np.diff(w)) / dt
        ratios = [
            v.max() / LIMITS["v_max_mps"],
            a.max() / LIMITS["a_max_mps2"],
            w.max() / LIMITS["w_max_radps"],
            alpha.max() / LIMITS["alpha_max_radps2"],
        ]
        assert max(ratios) <= 1.0 + 1e-3
        assert max(ratios) >= 0.99


def test_numerical_derivative_matches_the_twist():
    """Central differences of p(t) and R(t) equal the sampled [v, w] (base axes)."""
    rng = np.random.default_rng(62)
    T0, T1 = random_motion(rng)
    traj = MinJerkSE3(T0, T1, **LIMITS)
    h = 1e-6
    for t in np.linspace(0.05, 0.95, 7) * traj.duration_s:
        Tp, Tm = traj.sample(t + h).T_base_ee, traj.sample(t - h).T_base_ee
        v = (Tp[:3, 3] - Tm[:3, 3]) / (2 * h)
        w = pin.log3(Tp[:3, :3] @ Tm[:3, :3].T) / (2 * h)
        np.testing.assert_allclose(traj.sample(t).twist_base, np.concatenate([v, w]), atol=1e-6)


def test_path_is_a_straight_line_and_a_geodesic():
    """Positions stay on the segment and the rotation axis of R0^T R(t) stays constant."""
    rng = np.random.default_rng(63)
    T0, T1 = random_motion(rng)
    traj = MinJerkSE3(T0, T1, **LIMITS)
    axis = pin.log3(T0[:3, :3].T @ T1[:3, :3])
    axis /= np.linalg.norm(axis)
    d = T1[:3, 3] - T0[:3, 3]
    for t in np.linspace(0.1, 0.9, 5) * traj.duration_s:
        T = traj.sample(t).T_base_ee
        np.testing.assert_allclose(np.cross(T[:3, 3] - T0[:3, 3], d), 0.0, atol=1e-12)
        w = pin.log3(T0[:3, :3].T @ T[:3, :3])
        np.testing.assert_allclose(w / np.linalg.norm(w), axis, atol=1e-9)
        np.testing.assert_allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-12)


def test_zero_motion_and_validation():
    """A null motion lasts min_duration_s; a non-rigid pose or a zero limit raises ConfigError."""
    T = np.eye(4)
    traj = MinJerkSE3(T, T, min_duration_s=0.5)
    assert traj.duration_s == 0.5
    np.testing.assert_allclose(traj.sample(0.2).T_base_ee, T)
    bad = np.eye(4)
    bad[0, 0] = 2.0
    with pytest.raises(ConfigError, match="T_goal"):
        MinJerkSE3(T, bad)
    with pytest.raises(ConfigError, match="v_max_mps"):
        MinJerkSE3(T, T, v_max_mps=0.0)
