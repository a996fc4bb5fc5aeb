"""Tests of the joint impedance law and its torque / torque-rate limits."""

from __future__ import annotations

import numpy as np
import pytest

from fsm_handover.controllers import JointImpedance
from fsm_handover.errors import ConfigError

KP = np.array([600.0, 600, 600, 600, 250, 150, 50])
KD = np.array([50.0, 50, 50, 50, 30, 25, 15])
TAU_MAX = np.array([87.0, 87, 87, 87, 12, 12, 12])


def test_unsaturated_command_is_the_impedance_law(model, q_home):
    """tau = g + C dq + Kp (q_ref - q) - Kd dq when no limit is hit (first call)."""
    rng = np.random.default_rng(50)
    imp = JointImpedance(K_p=KP, K_d=KD)
    dq = rng.uniform(-0.1, 0.1, 7)
    q_ref = q_home + rng.uniform(-0.005, 0.005, 7)
    terms = model.terms(q_home, dq)
    out = imp.step(q_home, dq, q_ref, terms)
    expected = terms.g + terms.C @ dq + KP * (q_ref - q_home) - KD * dq
    np.testing.assert_allclose(out.tau_Nm, expected, atol=1e-12)
    assert not out.saturated


def test_torque_is_clipped_to_the_limits(model, q_home):
    """A large position error saturates at +-tau_max and is flagged."""
    imp = JointImpedance()
    terms = model.terms(q_home, np.zeros(7))
    out = imp.step(q_home, np.zeros(7), q_home + 1.0, terms)
    assert out.saturated
    np.testing.assert_allclose(out.tau_Nm, np.clip(out.tau_unclipped_Nm, -TAU_MAX, TAU_MAX))
    assert np.all(np.abs(out.tau_Nm) <= TAU_MAX)


def test_torque_rate_is_limited(model, q_home):
    """After the first command, each step changes tau by at most 1000 Nm/s * dt."""
    imp = JointImpedance(dt_s=0.001)
    terms = model.terms(q_home, np.zeros(7))
    first = imp.step(q_home, np.zeros(7), q_home, terms).tau_Nm
    np.testing.assert_allclose(first, terms.g)  # not rate-limited from zero
    out = imp.step(q_home, np.zeros(7), q_home + 0.05, terms)
    assert out.saturated
    np.testing.assert_allclose(np.abs(out.tau_Nm - first), 1.0, atol=1e-12)
    imp.reset(tau_prev_Nm=np.zeros(7))
    out = imp.step(q_home, np.zeros(7), q_home, terms)
    assert np.abs(out.tau_Nm).max() == pytest.approx(1.0)


def test_reference_velocity_enters_the_damping(model, q_home):
    """With dq_ref = dq the damping term vanishes."""
    imp = JointImpedance()
    dq = np.full(7, 0.05)
    terms = model.terms(q_home, dq)
    out = imp.step(q_home, dq, q_home, terms, dq_ref=dq)
    np.testing.assert_allclose(out.tau_Nm, terms.g + terms.C @ dq, atol=1e-12)


def test_validation():
    """Negative gains, zero limits and wrong shapes raise ConfigError."""
    with pytest.raises(ConfigError, match="K_p"):
        JointImpedance(K_p=-1.0)
    with pytest.raises(ConfigError, match="tau_max"):
        JointImpedance(tau_max=np.zeros(7))
    with pytest.raises(ConfigError, match="K_d"):
        JointImpedance(K_d=np.ones(3))
