"""Tests of the one-QP admittance: rigid axes hold the plan, compliant axes follow."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from fsm_handover.controllers import Admittance, AdmittanceQP, ClikQP, giver_selection
from fsm_handover.errors import ConfigError

DT = 0.001


def plan_frame_error(model, q, T_plan):
    """(translation in plan axes [m], rotation vector [rad]) of the ee relative to T_plan."""
    E = np.linalg.inv(T_plan) @ model.fk(q)
    return E[:3, 3], pin.log3(E[:3, :3])


def run(model, aqp, q, T_plan, wrench, S_of, n):
    outs = []
    for _ in range(n):
        out = aqp.step(q, T_plan, wrench, S_of(wrench))
        q = out.q_ref_rad
        outs.append((q, out))
    return outs


def test_giver_rigid_axes_do_not_move_while_x_follows(model, q_home):
    """Pulled along -x_e (S_g = 1 there): y, z and rotation stay put, x tracks the admittance."""
    aqp = AdmittanceQP(ClikQP(model, dt_s=DT, gain=50.0))
    T_plan = model.fk(q_home)
    h = np.array([-6.0, 0, 0, 0, 0, 0])
    outs = run(model, aqp, q_home.copy(), T_plan, h, lambda w: giver_selection(w[0]), 1500)
    for q, out in outs:
        dp, dr = plan_frame_error(model, q, T_plan)
        assert np.abs(dp[1:]).max() < 1e-6
        assert np.abs(dr).max() < 1e-6
        assert out.rigid.tolist() == [False, True, True, True, True, True]
    q, out = outs[-1]
    dp, _ = plan_frame_error(model, q, T_plan)
    assert dp[0] < -0.05  # moved towards -6/45 m along -x_e
    assert dp[0] == pytest.approx(out.dx[0], abs=1e-3)


def test_receiver_follows_the_reference_on_every_axis(model, q_home):
    """S = I6: the ee tracks T_ref (all axes compliant) within 1 mm after the transient."""
    aqp = AdmittanceQP(ClikQP(model, dt_s=DT, gain=50.0))
    T_plan = model.fk(q_home)
    h = np.array([2.0, -4.0, 5.0, 0.4, -0.3, 0.5])
    q, out = run(model, aqp, q_home.copy(), T_plan, h, lambda w: np.ones(6), 1500)[-1]
    E = np.linalg.inv(out.T_ref) @ model.fk(q)
    assert np.linalg.norm(E[:3, 3]) < 1e-3
    assert np.linalg.norm(pin.log3(E[:3, :3])) < 1e-3
    assert np.linalg.norm(out.dx[:3]) > 0.05


def test_all_rigid_holds_the_plan_under_any_wrench(model, q_home):
    """S = 0: nothing moves whatever the wrench."""
    aqp = AdmittanceQP(ClikQP(model, dt_s=DT))
    T_plan = model.fk(q_home)
    rng = np.random.default_rng(40)
    h = rng.uniform(-10, 10, 6)
    for q, _ in run(model, aqp, q_home.copy(), T_plan, h, lambda w: np.zeros(6), 300):
        dp, dr = plan_frame_error(model, q, T_plan)
        assert np.abs(dp).max() < 1e-6
        assert np.abs(dr).max() < 1e-6


def test_weighted_rigid_axes_match_the_equalities(model, q_home):
    """rigid_weight=1e6 (soft) gives the same motion as the hard equalities within 1e-5 rad."""
    T_plan = model.fk(q_home)
    h = np.array([-6.0, 2.0, 0, 0, 0.5, 0])
    hard = AdmittanceQP(ClikQP(model, dt_s=DT, gain=50.0))
    soft = AdmittanceQP(ClikQP(model, dt_s=DT, gain=50.0), rigid_weight=1e6)
    S_of = lambda w: giver_selection(w[0])  # noqa: E731
    q_hard = run(model, hard, q_home.copy(), T_plan, h, S_of, 300)[-1][0]
    q_soft = run(model, soft, q_home.copy(), T_plan, h, S_of, 300)[-1][0]
    np.testing.assert_allclose(q_soft, q_hard, atol=1e-5)


def test_mismatched_periods_are_refused(model):
    """An admittance integrated at another dt than the IK raises ConfigError."""
    with pytest.raises(ConfigError, match="dt_s"):
        AdmittanceQP(ClikQP(model, dt_s=0.001), Admittance(dt_s=0.002))
