"""Tests of the momentum observer on a pure-Pinocchio simulated Panda."""

from __future__ import annotations

import numpy as np
import pytest

from fsm_handover.controllers import MomentumObserver, RobotModel, deadzone, panda_urdf_path
from fsm_handover.errors import ConfigError

KP = np.array([300.0, 300, 300, 300, 100, 60, 20])
KD = np.array([30.0, 30, 30, 30, 10, 8, 3])


def run(model, arm, observer, n_ticks, wrench_world=None, t_on_s=0.0, motion=True, on_tick=None):
    """Simulate a PD-driven arm (moving sinusoidally) and return the observer outputs."""
    q0 = arm.q.copy()
    tau_prev = np.zeros(model.nv)
    outs = []
    for k in range(n_ticks):
        t = k * arm.dt
        if on_tick is not None:
            on_tick(k)
        terms = model.terms(arm.q, arm.dq)
        outs.append(observer.update(arm.q, arm.dq, tau_prev, terms))
        amp = 0.3 if motion else 0.0
        q_des = q0 + amp * np.sin(2 * np.pi * 0.8 * t + np.arange(model.nv))
        tau = terms.g + KP * (q_des - arm.q) - KD * arm.dq
        w = wrench_world if (wrench_world is not None and t >= t_on_s) else None
        arm.step(tau, w)
        tau_prev = tau
    return outs


def test_estimates_a_constant_wrench_within_half_a_newton(model, pin_arm, q_home):
    """A wrench J_world^T h applied from t = 50 ms is estimated within 0.5 N / 0.2 Nm by 0.3 s."""
    rng = np.random.default_rng(10)
    h = np.concatenate([rng.uniform(-10, 10, 3), rng.uniform(-1.5, 1.5, 3)])
    arm = pin_arm(model, q_home)
    obs = MomentumObserver(K_o=100.0, dt_s=arm.dt)
    outs = run(model, arm, obs, 351, wrench_world=h, t_on_s=0.05)
    last = outs[-1]
    np.testing.assert_allclose(last.wrench_base_raw[:3], h[:3], atol=0.5)
    np.testing.assert_allclose(last.wrench_base_raw[3:], h[3:], atol=0.2)
    R = arm.R_base_ee()
    np.testing.assert_allclose(last.wrench_ee_raw[:3], R.T @ h[:3], atol=0.5)
    np.testing.assert_allclose(last.wrench_ee_raw[3:], R.T @ h[3:], atol=0.2)
    np.testing.assert_allclose(last.wrench_base, deadzone(last.wrench_base_raw, [3, 3, 3, 1, 1, 1]))


def test_first_order_response_to_a_step(model, pin_arm, q_home):
    """After a step load the residual follows 1 - exp(-K_o t) (eq. 5) within 2 % of the step."""
    arm = pin_arm(model, q_home)
    obs = MomentumObserver(K_o=50.0, dt_s=arm.dt)
    h = np.array([0.0, 0.0, -8.0, 0.0, 0.0, 0.0])
    outs = run(model, arm, obs, 150, wrench_world=h, t_on_s=0.05, motion=False)
    fz = np.array([o.wrench_base_raw[2] for o in outs])
    k_on = 50
    k = np.arange(len(fz)) - k_on
    # discrete form: r_k = (1 - K dt) r_{k-1} + K dt tau_e, the load acting from tick k_on + 1
    expected = np.where(k >= 1, -8.0 * (1.0 - (1.0 - 50.0 * arm.dt) ** np.maximum(k, 0)), 0.0)
    assert np.max(np.abs(fz - expected)) < 0.02 * 8.0


def test_free_motion_gives_exactly_zero_wrench(model, pin_arm, q_home):
    """With no external load the dead-zoned wrench is exactly zero on every tick."""
    arm = pin_arm(model, q_home)
    obs = MomentumObserver(dt_s=arm.dt)
    outs = run(model, arm, obs, 400)
    assert max(np.abs(o.tau_ext_Nm).max() for o in outs) < 0.1
    assert all(not o.wrench_base.any() and not o.wrench_ee.any() for o in outs)
    assert max(np.abs(o.wrench_ee_raw).max() for o in outs) > 0.0  # raw is not clamped


def test_deadzone_is_continuous_and_subtracts_the_threshold():
    """|x| <= thr -> 0; otherwise sign(x)(|x| - thr), continuous at the threshold."""
    x = np.array([3.5, -3.5, 2.9, -3.0, 1.2, -0.99])
    np.testing.assert_allclose(deadzone(x, np.array([3, 3, 3, 3, 1, 1])), [0.5, -0.5, 0, 0, 0.2, 0])
    eps = 1e-9
    assert deadzone(np.array([3.0 + eps]), 3.0)[0] == pytest.approx(0.0, abs=1e-8)


def test_calibrate_bias_removes_a_model_mismatch(model, pin_arm, q_home):
    """An unmodelled 0.4 kg payload shows as a residual; calibrate_bias at rest removes it."""
    true_model = RobotModel(panda_urdf_path())
    true_model.set_payload(0.4)
    arm = pin_arm(true_model, q_home)
    obs = MomentumObserver(dt_s=arm.dt)
    calibrated_at = []

    def calibrate_once_settled(k):
        if k == 400:  # the arm has finished sagging under the unmodelled load
            obs.calibrate_bias(50)
            assert obs.calibrating
            calibrated_at.append(k)

    outs = run(model, arm, obs, 600, motion=False, on_tick=calibrate_once_settled)
    assert calibrated_at
    assert not obs.calibrating
    assert obs.bias_Nm is not None
    assert np.abs(obs.bias_Nm).max() > 0.5  # the payload's gravity torque
    assert np.abs(outs[-1].tau_ext_Nm).max() < 0.02
    assert outs[399].wrench_base_raw[2] == pytest.approx(-0.4 * 9.81, abs=0.1)  # weight: down
    auto = MomentumObserver(dt_s=arm.dt, bias_ticks=50)
    assert auto.calibrating
    run(model, pin_arm(true_model, q_home), auto, 200, motion=False)
    assert not auto.calibrating
    assert np.abs(auto.bias_Nm).max() > 0.5


def test_constructor_validation():
    """Unstable gains, negative thresholds and bad bias_ticks raise ConfigError."""
    with pytest.raises(ConfigError, match="K_o"):
        MomentumObserver(K_o=2000.0, dt_s=0.001)
    with pytest.raises(ConfigError, match="deadzone_N"):
        MomentumObserver(deadzone_N=-1.0)
    with pytest.raises(ConfigError, match="bias_ticks"):
        MomentumObserver(bias_ticks=-3)
