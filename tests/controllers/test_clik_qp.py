"""Tests of the QP differential IK: convergence, limits, solver agreement, errors."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from fsm_handover.controllers import ClikQP
from fsm_handover.errors import ConfigError, SolverError


def pose_errors(T, T_ref):
    E = np.linalg.inv(T) @ T_ref
    return np.linalg.norm(E[:3, 3]), np.linalg.norm(pin.log3(E[:3, :3]))


def test_random_reachable_targets_converge_within_limits(model, q_home):
    """20 targets fk(q_rand) reach <= 1 mm / 0.5 deg, the error falling every step, in limits."""
    rng = np.random.default_rng(20)
    ik = ClikQP(model, dt_s=0.01, gain=20.0)
    lo, hi = model.q_min_rad, model.q_max_rad
    for _ in range(20):
        q_target = np.clip(q_home + rng.uniform(-1.0, 1.0, model.nv), lo + 0.05, hi - 0.05)
        T_target = model.fk(q_target)
        q = q_home.copy()
        prev = np.inf
        for _ in range(600):
            out = ik.step(q, T_target)
            err = float(np.linalg.norm(out.err_twist))
            if err > 1e-5:  # until the motion stops
                assert err < prev + 1e-12
            prev = err
            assert np.all(np.abs(out.dq_radps) <= model.dq_max_radps + 1e-9)
            q = out.q_ref_rad
            assert np.all(q >= lo)
            assert np.all(q <= hi)
        dp, dr = pose_errors(model.fk(q), T_target)
        assert dp <= 1e-3
        assert np.degrees(dr) <= 0.5


def test_unreachable_target_stays_bounded(model, q_home):
    """A target 2 m away: q stays in its limits, dq within the velocity limits, error finite."""
    ik = ClikQP(model, dt_s=0.01, gain=20.0)
    T = model.fk(q_home)
    T[:3, 3] += [2.0, 0.5, 0.3]
    q = q_home.copy()
    d0 = np.linalg.norm(T[:3, 3] - model.fk(q)[:3, 3])
    for _ in range(400):
        out = ik.step(q, T)
        assert np.all(np.isfinite(out.dq_radps))
        assert np.all(np.abs(out.dq_radps) <= model.dq_max_radps + 1e-9)
        q = out.q_ref_rad
        assert np.all(q >= model.q_min_rad)
        assert np.all(q <= model.q_max_rad)
    d1 = np.linalg.norm(T[:3, 3] - model.fk(q)[:3, 3])
    assert d1 < d0
    assert d1 > 1.0


def test_daqp_and_osqp_agree(model, q_home):
    """OSQP (tight eps, polished) and DAQP give the same dq within 1e-4, with active bounds."""
    rng = np.random.default_rng(21)
    daqp_ik = ClikQP(model, solver="daqp")
    osqp_ik = ClikQP(model, solver="osqp")
    via_qpsolvers = ClikQP(model, solver="daqp", direct_daqp=False)
    n_active = 0
    for _ in range(10):
        q = q_home + rng.uniform(-0.5, 0.5, model.nv)
        T = model.fk(q + rng.uniform(-0.3, 0.3, model.nv))
        a = daqp_ik.step(q, T).dq_radps
        np.testing.assert_allclose(osqp_ik.step(q, T).dq_radps, a, atol=1e-4)
        np.testing.assert_allclose(via_qpsolvers.step(q, T).dq_radps, a, atol=1e-10)
        n_active += int(np.any(np.isclose(np.abs(a), model.dq_max_radps)))
    assert n_active > 0


def test_position_limit_bounds_intersect_velocity_limits(model, q_home):
    """Near a position limit the bound is (q_max - margin - q)/dt, beyond it dq is pushed back."""
    ik = ClikQP(model, dt_s=0.001, limit_margin_rad=0.01)
    q = q_home.copy()
    q[3] = model.q_max_rad[3] - 0.0105  # 0.5 mrad inside the margin
    lb, ub = ik.velocity_bounds(q)
    assert ub[3] == pytest.approx(0.5, abs=1e-6)
    assert lb[3] == -model.dq_max_radps[3]
    q[3] = model.q_max_rad[3] + 0.1  # beyond the limit: only moving back is allowed
    lb, ub = ik.velocity_bounds(q)
    assert lb[3] == ub[3] == -model.dq_max_radps[3]


def test_feed_forward_twist_is_tracked(model, q_home):
    """With T_ref = current pose and a feed-forward twist, J dq reproduces that twist."""
    ik = ClikQP(model, dt_s=0.001, gain=10.0)
    T = model.fk(q_home)
    twist_base = np.array([0.05, -0.02, 0.03, 0.1, 0.0, -0.2])
    out = ik.step(q_home, T, twist_base)
    J_world = model.jacobian(q_home, "local_world_aligned")
    np.testing.assert_allclose(J_world @ out.dq_radps, twist_base, atol=1e-4)


def test_unknown_solver_lists_the_available_ones(model):
    """An unknown solver name raises ConfigError listing qpsolvers.available_solvers."""
    with pytest.raises(ConfigError, match="daqp") as info:
        ClikQP(model, solver="gurobi-magic")
    assert "osqp" in str(info.value)


@pytest.mark.parametrize(("solver", "direct"), [("daqp", True), ("daqp", False), ("osqp", False)])
def test_infeasible_problem_raises_solver_error_with_the_problem(model, solver, direct):
    """An equality outside the bounds raises SolverError carrying the qpsolvers Problem."""
    ik = ClikQP(model, solver=solver, direct_daqp=direct)
    n = model.nv
    A = np.zeros((1, n))
    A[0, 0] = 1.0
    with pytest.raises(SolverError) as info:
        ik.solve(np.eye(n), np.zeros(n), -np.ones(n), np.ones(n), A=A, b=np.array([5.0]))
    assert info.value.problem is not None
    assert info.value.problem.A.shape == (1, n)


def test_constructor_validation(model):
    """gain * dt > 1, velocity_scale > 1 and a wrong posture shape raise ConfigError."""
    with pytest.raises(ConfigError, match="gain"):
        ClikQP(model, dt_s=0.01, gain=200.0)
    with pytest.raises(ConfigError, match="velocity_scale"):
        ClikQP(model, velocity_scale=1.5)
    with pytest.raises(ConfigError, match="q_posture"):
        ClikQP(model, q_posture=np.zeros(3))
