"""Tests of the admittance filter (eqs. 7-9) against closed-form responses."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from fsm_handover.controllers import (
    Admittance,
    MotionGoal,
    as_selection,
    giver_selection,
    rpy_matrix,
    rpy_rate_matrix,
)
from fsm_handover.errors import ConfigError
from fsm_handover.frames import pose_from_xyz_rpy, rpy_to_R

DT = 0.001


def step_response(t, x_final):
    """Closed form of 15 x'' + 30 x' + 45 x = 45 x_final, x(0) = x'(0) = 0 (zeta = 1/sqrt 3)."""
    wd = np.sqrt(2.0)  # s^2 + 2 s + 3 = 0 -> s = -1 +- i sqrt(2)
    return x_final * (1.0 - np.exp(-t) * (np.cos(wd * t) + np.sin(wd * t) / wd))


def simulate(adm, T_plan, wrench, S_of, n):
    outs = []
    for _ in range(n):
        outs.append(adm.step(T_plan, wrench, S_of(wrench)))
    return outs


@pytest.fixture
def T_plan():
    return pose_from_xyz_rpy([0.4, -0.1, 0.5], [np.pi, 0.2, -0.4])


def test_receiver_force_step_matches_the_closed_form(T_plan):
    """S = I6, 3 N along x_e: dx -> 3/45 m (+-5 %), RMS error to the ODE solution <= 5 % of it."""
    adm = Admittance(dt_s=DT)
    outs = simulate(adm, T_plan, np.array([3.0, 0, 0, 0, 0, 0]), lambda h: np.ones(6), 10000)
    x = np.array([o.dx[0] for o in outs])
    t = DT * np.arange(1, len(x) + 1)
    final = 3.0 / 45.0
    assert x[-1] == pytest.approx(final, rel=0.05)
    assert np.sqrt(np.mean((x - step_response(t, final)) ** 2)) <= 0.05 * final
    assert np.abs(outs[-1].dx[1:]).max() < 1e-12
    p_ref = outs[-1].T_ref[:3, 3]
    np.testing.assert_allclose(p_ref, T_plan[:3, 3] + T_plan[:3, 0] * x[-1], atol=1e-12)
    np.testing.assert_allclose(outs[-1].T_ref[:3, :3], T_plan[:3, :3], atol=1e-12)


def test_moment_about_z_yields_the_expected_yaw(T_plan):
    """S = I6, m_z = 0.3 Nm: yaw -> 0.3/1.5 rad and R_ref = R_plan Rz(yaw)."""
    adm = Admittance(dt_s=DT)
    out = simulate(adm, T_plan, np.array([0, 0, 0, 0, 0, 0.3]), lambda h: np.ones(6), 10000)[-1]
    assert out.dx[5] == pytest.approx(0.2, rel=0.01)
    np.testing.assert_allclose(out.T_ref[:3, :3], T_plan[:3, :3] @ rpy_to_R([0, 0, out.dx[5]]))


@pytest.mark.parametrize(
    "wrench",
    [
        [5.0, 0, 0, 0, 0, 0],
        [0, 6.0, 0, 0, 0, 0],
        [0, -6.0, 0, 0, 0, 0],
        [0, 0, 7.0, 0, 0, 0],
        [0, 0, -7.0, 0, 0, 0],
        [0, 0, 0, 2.0, -2.0, 2.0],
        [4.0, 3.0, -3.0, 1.0, 1.0, -1.0],
    ],
)
def test_giver_is_rigid_except_for_a_pull_along_minus_x(T_plan, wrench):
    """With S_g(f_x), forces along +x, y, z and moments move the reference <= 1 mm / 0.1 deg."""
    adm = Admittance(dt_s=DT)
    for out in simulate(adm, T_plan, np.array(wrench), lambda h: giver_selection(h[0]), 3000):
        E = np.linalg.inv(T_plan) @ out.T_ref
        assert np.linalg.norm(E[:3, 3]) <= 1e-3
        assert np.degrees(np.linalg.norm(pin.log3(E[:3, :3]))) <= 0.1


def test_giver_follows_a_pull_along_minus_x_as_the_model_says(T_plan):
    """f_x = -3 N: S_g = 1 and dx_x follows the closed form to -3/45 m; other axes stay put."""
    adm = Admittance(dt_s=DT)
    h = np.array([-3.0, 0, 0, 0, 0, 0])
    outs = simulate(adm, T_plan, h, lambda w: giver_selection(w[0]), 8000)
    x = np.array([o.dx[0] for o in outs])
    t = DT * np.arange(1, len(x) + 1)
    final = -3.0 / 45.0
    assert np.sqrt(np.mean((x - step_response(t, final)) ** 2)) <= 0.05 * abs(final)
    assert x[-1] == pytest.approx(final, rel=0.05)
    assert np.abs(outs[-1].dx[1:]).max() == 0.0


def test_giver_selection_follows_eq_9():
    """S_g(1,1) = (1 - sgn f_x)/2: 1 for a pull, 0 for a push, 0.5 at zero; all else 0."""
    assert giver_selection(-0.1).tolist() == [1.0, 0, 0, 0, 0, 0]
    assert giver_selection(2.0).tolist() == [0.0] * 6
    assert giver_selection(0.0).tolist() == [0.5, 0, 0, 0, 0, 0]


def test_rpy_rate_matrix_maps_rates_to_angular_velocity():
    """w = T(phi) phi' with w = vee(dR R^T) from finite differences of R(phi(t))."""
    rng = np.random.default_rng(30)
    for _ in range(5):
        phi = rng.uniform(-1.0, 1.0, 3)
        rate = rng.uniform(-1.0, 1.0, 3)
        h = 1e-6
        Rp, Rm = rpy_matrix(*(phi + h * rate)), rpy_matrix(*(phi - h * rate))
        w = pin.log3(Rp @ Rm.T) / (2 * h)
        np.testing.assert_allclose(rpy_rate_matrix(phi[1], phi[2]) @ rate, w, atol=1e-7)
        np.testing.assert_allclose(rpy_matrix(*phi), rpy_to_R(phi), atol=1e-14)


def test_displacement_saturates(T_plan):
    """A huge force drives dx only up to dx_max (0.25 m by default)."""
    adm = Admittance(dt_s=DT)
    out = simulate(adm, T_plan, np.array([0, 0, 100.0, 0, 0, 0]), lambda h: np.ones(6), 3000)[-1]
    assert out.dx[2] == pytest.approx(0.25)


def test_constructor_and_selection_validation():
    """A non-PD M_a or an unstable dt raise ConfigError; a selection outside [0, 1] or not
    diagonal is refused where it enters the stack (as_selection, MotionGoal), not by step."""
    with pytest.raises(ConfigError, match="M_a"):
        Admittance(M_a=np.zeros(6))
    with pytest.raises(ConfigError, match="dt_s"):
        Admittance(dt_s=1.0)
    with pytest.raises(ConfigError, match="S"):
        as_selection(np.full(6, 2.0))
    with pytest.raises(ConfigError, match="diagonal"):
        as_selection(np.ones((6, 6)))
    with pytest.raises(ConfigError, match="S"):
        MotionGoal(np.eye(4), S=np.full(6, 2.0), mode="compliant")
    np.testing.assert_array_equal(as_selection(np.diag([1.0, 0, 0, 0, 0, 0.5])),
                                  [1.0, 0, 0, 0, 0, 0.5])
