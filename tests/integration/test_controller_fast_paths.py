"""The controllers' 1 kHz paths give what their plain formulations give.

The parts' public steps reuse buffers, caches and skip work; each check here compares
such a path with a direct computation (seeded random inputs).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import qpsolvers

from fsm_handover.controllers import (
    Admittance,
    AdmittanceQP,
    AgentController,
    ClikQP,
    ControllerStatus,
    JointImpedance,
    MomentumObserver,
    MotionGoal,
    ObserverOutput,
    RobotModel,
    deadzone,
    panda_urdf_path,
)
from fsm_handover.controllers._records import fast_constructor
from fsm_handover.controllers.momentum_observer import _deadzone_pair
from fsm_handover.sim_backends.base import JointState

Q_HOME = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])


@pytest.fixture(scope="module")
def model() -> RobotModel:
    return RobotModel(panda_urdf_path())


def test_deadzone_pair_equals_the_public_deadzone_in_both_frames():
    """Inside, outside and on the dead zone, both frames match deadzone() exactly."""
    rng = np.random.default_rng(3)
    thr = [3.0] * 3 + [1.0] * 3
    thr_sq = (9.0 * (1 - 1e-12), 1.0 * (1 - 1e-12))
    thr12 = np.array(thr * 2)
    cases = [rng.normal(0.0, s, 6) for s in (0.3, 1.0, 3.0, 10.0) for _ in range(50)]
    cases += [np.array([3.0, 0, 0, 0, 0, 0]), np.array([0, 0, 0, 0, 0, -1.0]), np.zeros(6)]
    for h_base in cases:
        R = np.linalg.qr(rng.normal(size=(3, 3)))[0]
        h_ee = h_base.reshape(2, 3).dot(R).ravel()
        dz_base, dz_ee = _deadzone_pair(h_base, h_ee, (-thr12, thr12), thr_sq)
        np.testing.assert_array_equal(dz_base, deadzone(h_base, thr))
        np.testing.assert_array_equal(dz_ee, deadzone(h_ee, thr))


def test_fast_constructor_builds_equal_frozen_records():
    """The fast constructor gives the class's own record, field for field, still frozen."""
    make = fast_constructor(ObserverOutput)
    a = [np.arange(7.0), np.ones(6), np.zeros(6), np.full(6, 2.0), np.full(6, 3.0)]
    fast, ref = make(*a), ObserverOutput(*a)
    assert type(fast) is ObserverOutput
    for f in dataclasses.fields(ObserverOutput):
        assert getattr(fast, f.name) is getattr(ref, f.name)
    with pytest.raises(dataclasses.FrozenInstanceError):
        fast.tau_ext_Nm = None
    assert len(dataclasses.fields(ControllerStatus)) == 13
    with pytest.raises(TypeError):
        fast_constructor(Admittance)


def test_velocity_bounds_are_copies_and_match_the_formula(model):
    """velocity_bounds never hands out the limit arrays; near a limit it clips as documented."""
    ik = ClikQP(model)
    lb, ub = ik.velocity_bounds(Q_HOME)
    lb[:] = 0.0
    ub[:] = 0.0
    lb2, ub2 = ik.velocity_bounds(Q_HOME)
    np.testing.assert_array_equal(ub2, model.dq_max_radps)
    np.testing.assert_array_equal(lb2, -model.dq_max_radps)
    q = Q_HOME.copy()
    q[3] = model.q_max_rad[3] - 0.0105  # 0.5 mrad inside the 10 mrad margin band
    lb3, ub3 = ik.velocity_bounds(q)
    assert ub3[3] == pytest.approx((model.q_max_rad[3] - 0.01 - q[3]) / 0.001)
    assert lb3[3] == -model.dq_max_radps[3]


def test_equality_qp_with_reused_buffers_matches_qpsolvers(model):
    """Successive daqp solves with equalities (buffers reused) equal fresh qpsolvers solves."""
    rng = np.random.default_rng(5)
    ik = ClikQP(model)
    ref = ClikQP(model, direct_daqp=False)
    active = 0
    for k in range(40):
        q = Q_HOME + rng.normal(0.0, 0.2, 7)
        J = model.kinematics(q)[1]
        v = rng.normal(0.0, 0.03, 6)
        m = 1 + k % 5
        P, c = ik.task_cost(q, J[m:], v[m:])
        bounds = ik.velocity_bounds(q) if k % 2 else (-0.2 * np.ones(7), 0.2 * np.ones(7))
        x = ik.solve(P, c, *bounds, A=J[:m], b=v[:m])
        active += int(np.any(np.isclose(np.abs(x), 0.2)))
        x_ref = ref.solve(P, c, *bounds, A=J[:m], b=v[:m])
        np.testing.assert_allclose(x, x_ref, atol=1e-7)
        np.testing.assert_allclose(J[:m] @ x, v[:m], atol=1e-9)
    assert active >= 5  # some solves had a velocity bound active
    assert "daqp" in qpsolvers.available_solvers


def test_task_cost_is_the_documented_quadratic(model):
    """P = J^T J + (damping + w) I and c = -J^T v - w k (q_post - q)."""
    ik = ClikQP(model, damping=1e-4, posture_weight=1e-3, posture_gain=2.0)
    rng = np.random.default_rng(8)
    q = Q_HOME + rng.normal(0.0, 0.1, 7)
    J = rng.normal(size=(4, 7))
    v = rng.normal(size=4)
    P, c = ik.task_cost(q, J, v)
    np.testing.assert_allclose(P, J.T @ J + 1.1e-3 * np.eye(7), rtol=1e-15, atol=1e-15)
    np.testing.assert_allclose(c, -J.T @ v - 2e-3 * (ik.q_posture - q), rtol=1e-14, atol=1e-15)


def test_admittance_rotation_cache_matches_a_fresh_filter():
    """A filter stepped with rotations equals one whose cache is cleared before every step."""
    rng = np.random.default_rng(9)
    a, b = Admittance(dt_s=0.001), Admittance(dt_s=0.001)
    T_plan = np.eye(4)
    for k in range(300):
        h = rng.normal(0.0, 5.0, 6) if k < 200 else np.zeros(6)
        b._rot_cache = None
        out_a = a.step(T_plan, h, np.ones(6))
        out_b = b.step(T_plan, h, np.ones(6))
        np.testing.assert_array_equal(out_a.T_ref, out_b.T_ref)
        np.testing.assert_array_equal(out_a.twist_rel_ref, out_b.twist_rel_ref)
    assert np.any(a.dx[3:])


def test_parts_that_override_step_are_used_by_the_controller():
    """Subclasses that override ``step`` are called in every mode (one public path per part)
    and, doing the same computation, give the torques of the stock parts, bit for bit."""
    calls: dict[str, int] = {}

    def counted(cls: type) -> type:
        def step(self, *args, **kwargs):
            calls[cls.__name__] = calls.get(cls.__name__, 0) + 1
            return cls.step(self, *args, **kwargs)

        return type(f"Counted{cls.__name__}", (cls,), {"step": step})

    def build(custom: bool) -> AgentController:
        wrap = counted if custom else (lambda cls: cls)
        m = RobotModel(panda_urdf_path())
        ik = wrap(ClikQP)(m, dt_s=0.001)
        return AgentController(
            m,
            MomentumObserver(dt_s=0.001),
            ik,
            wrap(JointImpedance)(dt_s=0.001),
            wrap(AdmittanceQP)(ik, wrap(Admittance)(dt_s=0.001)),
        )

    stock, custom = build(False), build(True)
    T0 = None
    rng = np.random.default_rng(11)
    tau = np.zeros(7)
    for k in range(90):
        q = Q_HOME + 0.01 * np.sin(0.05 * k + np.arange(7))
        dq = 0.05 * np.cos(0.05 * k + np.arange(7))
        js = JointState(q, dq, tau)
        if k == 1:
            T0 = stock.status.T_plan.copy()
        if k in (1, 30, 60):
            T = T0.copy()
            T[2, 3] += 0.01 * k / 30
            mode, S = {1: ("rigid", (0.0,) * 6), 30: ("compliant", (1, 1, 1, 0, 0, 0)),
                       60: ("giver", (0.0,) * 6)}[k]  # fmt: skip
            for ac in (stock, custom):
                ac.set_goal(MotionGoal(T, S=S, mode=mode))
        tau_stock = stock.tick(js)
        tau_custom = custom.tick(JointState(q.copy(), dq.copy(), tau.copy()))
        np.testing.assert_array_equal(tau_custom, tau_stock)
        tau = tau_stock + rng.normal(0.0, 0.5, 7)  # a torque the observer sees as external
    assert calls["ClikQP"] == 90  # rigid, compliant and giver ticks alike
    assert calls["AdmittanceQP"] >= 55
    assert calls["JointImpedance"] == 90
    assert calls["Admittance"] == calls["AdmittanceQP"]
