"""Tests of the composed per-robot controller on a pure-Pinocchio simulated Panda."""

from __future__ import annotations

import numpy as np
import pytest

from fsm_handover import plugins
from fsm_handover.controllers import (
    Admittance,
    AdmittanceQP,
    AgentController,
    ClikOutput,
    ClikQP,
    ImpedanceOutput,
    JointImpedance,
    MomentumObserver,
    MotionGoal,
)
from fsm_handover.errors import ConfigError, SolverError
from fsm_handover.sim_backends.base import JointState


def make_controller(model):
    ik = ClikQP(model, dt_s=0.001, gain=10.0)
    return AgentController(model, MomentumObserver(dt_s=0.001), ik, JointImpedance(dt_s=0.001))


def run(ac, arm, n, wrench_ee=None):
    """Tick the controller and the simulated arm ``n`` times; an optional ee-frame wrench."""
    tau = np.zeros(arm.q.size)
    for _ in range(n):
        tau = ac.tick(JointState(arm.q.copy(), arm.dq.copy(), tau.copy()))
        w = None
        if wrench_ee is not None:
            R = arm.R_base_ee()
            w = np.concatenate([R @ wrench_ee[:3], R @ wrench_ee[3:]])
        arm.step(tau, w)
    return tau


def test_reaches_a_goal_and_holds_it(model, pin_arm, q_home):
    """A 12 cm / 20 deg goal is reached within 1 mm / 0.2 deg after its min-jerk motion."""
    ac = make_controller(model)
    arm = pin_arm(model, q_home)
    T_goal = model.fk(q_home)
    T_goal[:3, 3] += [0.08, -0.05, 0.07]
    c, s = np.cos(0.35), np.sin(0.35)
    T_goal[:3, :3] = T_goal[:3, :3] @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    ac.set_goal(MotionGoal(T_goal, v_max_mps=0.3, w_max_radps=0.8))
    run(ac, arm, 1)
    duration = ac._traj.duration_s
    run(ac, arm, int(duration / 0.001) + 300)
    assert ac.trajectory_done
    dp, dr = ac.pose_error()
    assert dp < 1e-3
    assert np.degrees(dr) < 0.2
    assert not ac.status.qp_failed
    assert not np.any(ac.wrench_ee)


def test_giver_mode_yields_to_a_pull_along_minus_x_only(model, pin_arm, q_home):
    """In giver mode an 8 N pull along -x_e moves the ee along -x_e; a push along +y does not."""
    ac = make_controller(model)
    arm = pin_arm(model, q_home)
    T0 = model.fk(q_home)
    ac.set_goal(MotionGoal(T0, mode="giver"))
    run(ac, arm, 200)
    run(ac, arm, 1500, wrench_ee=np.array([-8.0, 0, 0, 0, 0, 0]))
    E = np.linalg.inv(T0) @ model.fk(arm.q)
    assert ac.wrench_ee[0] == pytest.approx(-5.0, abs=0.3)  # 8 N minus the 3 N dead zone
    assert ac.status.S[0] == 1.0
    assert -0.12 < E[0, 3] < -0.04
    assert np.abs(E[1:3, 3]).max() < 5e-3  # only the joints' own compliance
    ac2 = make_controller(model)
    arm2 = pin_arm(model, q_home)
    ac2.set_goal(MotionGoal(T0, mode="giver"))
    run(ac2, arm2, 1500, wrench_ee=np.array([0, 8.0, 0, 0, 0, 0]))
    E2 = np.linalg.inv(T0) @ model.fk(arm2.q)
    assert np.abs(E2[:3, 3]).max() < 5e-3


def test_resending_the_same_goal_does_not_restart_the_motion(model, pin_arm, q_home):
    """set_goal with the same motion keeps the trajectory; a new goal starts from the reference."""
    ac = make_controller(model)
    arm = pin_arm(model, q_home)
    T_goal = model.fk(q_home)
    T_goal[:3, 3] += [0.0, 0.1, 0.0]
    ac.set_goal(MotionGoal(T_goal))
    run(ac, arm, 300)
    traj = ac._traj
    ac.set_goal(MotionGoal(T_goal.copy(), label="again"))
    assert ac._traj is traj
    assert ac.goal.label == "again"
    T_ref_before = ac.status.T_ref.copy()
    T_new = T_goal.copy()
    T_new[:3, 3] += [0.05, 0.0, 0.0]
    ac.set_goal(MotionGoal(T_new))
    assert ac._traj is not traj
    run(ac, arm, 1)
    np.testing.assert_allclose(ac.status.T_plan, T_ref_before, atol=1e-12)


def test_qp_failure_holds_the_reference_and_is_flagged(model, pin_arm, q_home, monkeypatch):
    """A SolverError in the IK holds q_ref for that tick and sets status.qp_failed."""
    ac = make_controller(model)
    arm = pin_arm(model, q_home)
    run(ac, arm, 5)
    q_ref = ac.status.q_ref_rad.copy()

    def fail(*args, **kwargs):
        raise SolverError("scripted failure")

    monkeypatch.setattr(ac._ik, "solve", fail)  # the QP solver fails
    run(ac, arm, 1)
    assert ac.status.qp_failed
    np.testing.assert_array_equal(ac.status.q_ref_rad, q_ref)
    np.testing.assert_array_equal(ac.status.dq_ref_radps, 0.0)


def test_motion_goal_and_joint_state_validation(model):
    """Bad modes, S in rigid mode, non-rigid poses and wrong joint counts raise ConfigError."""
    with pytest.raises(ConfigError, match="mode"):
        MotionGoal(np.eye(4), mode="floppy")
    with pytest.raises(ConfigError, match="S"):
        MotionGoal(np.eye(4), S=np.ones(6))
    with pytest.raises(ConfigError, match="T_base_goal"):
        MotionGoal(np.ones((4, 4)))
    ac = make_controller(model)
    with pytest.raises(ConfigError, match="joint_state"):
        ac.tick(JointState(np.zeros(9), np.zeros(9), np.zeros(9)))
    with pytest.raises(ConfigError, match="dt_s"):
        AgentController(
            model,
            MomentumObserver(dt_s=0.002),
            ClikQP(model, dt_s=0.001),
            JointImpedance(),
        )


def test_plugins_are_registered():
    """Importing the package registers observer, ik, admittance and controller plugins."""
    assert plugins.get("observer", "momentum") is MomentumObserver
    assert plugins.get("ik", "clik_qp") is ClikQP
    assert plugins.get("admittance", "qp") is AdmittanceQP
    assert plugins.get("controller", "joint_impedance") is JointImpedance
    assert plugins.get("controller", "agent") is AgentController


def test_for_panda_builds_a_working_controller(q_home):
    """AgentController.for_panda() holds the arm at rest with zero estimated wrench."""
    ac = AgentController.for_panda()
    tau = ac.tick(JointState(q_home, np.zeros(7), np.zeros(7)))
    np.testing.assert_allclose(tau, ac.model.gravity(q_home), atol=1e-9)


class FrozenIK(ClikQP):
    """A CLIK whose step is overridden: it calls the stock step, then commands no motion."""

    calls = 0

    def step(self, q, T_ref, twist_ff_base=None, **kwargs):
        self.calls += 1
        out = super().step(q, T_ref, twist_ff_base, **kwargs)
        return ClikOutput(np.zeros_like(out.dq_radps), q.copy(), out.err_twist)


class CountedAdmittance(Admittance):
    """An admittance filter whose overridden step counts its calls."""

    calls = 0

    def step(self, T_plan, wrench_ee, S):
        self.calls += 1
        return super().step(T_plan, wrench_ee, S)


class CountedAdmittanceQP(AdmittanceQP):
    """An admittance QP whose overridden step counts its calls."""

    calls = 0

    def step(self, *args, **kwargs):
        self.calls += 1
        return super().step(*args, **kwargs)


class OffsetImpedance(JointImpedance):
    """A joint impedance whose overridden step adds 0.25 Nm to every joint's command."""

    calls = 0

    def step(self, q, dq, q_ref, terms, dq_ref=None):
        self.calls += 1
        out = super().step(q, dq, q_ref, terms, dq_ref)
        self.last = out.tau_Nm + 0.25
        return ImpedanceOutput(self.last, out.tau_unclipped_Nm, out.saturated)


MODE_GOALS = {
    # mode: (S, wrench on the ee in ee axes [N, Nm] while the goal runs)
    "rigid": ((0.0,) * 6, None),
    "compliant": ((1.0, 1.0, 1.0, 0.0, 0.0, 0.0), np.array([0.0, 0.0, -8.0, 0.0, 0.0, 0.0])),
    "giver": ((0.0,) * 6, np.array([-8.0, 0.0, 0.0, 0.0, 0.0, 0.0])),
}


@pytest.mark.parametrize("mode", list(MODE_GOALS))
def test_overridden_parts_are_used_in_every_mode(model, pin_arm, q_home, mode):
    """Subclasses overriding ClikQP.step, Admittance.step, AdmittanceQP.step and
    JointImpedance.step are called at every tick of the mode that uses them, and their
    results are what the controller commands (a frozen IK holds q_ref in every mode)."""
    ik = FrozenIK(model, dt_s=0.001, gain=10.0)
    adm = CountedAdmittance(dt_s=0.001)
    aqp = CountedAdmittanceQP(ik, adm)
    imp = OffsetImpedance(dt_s=0.001)
    ac = AgentController(model, MomentumObserver(dt_s=0.001), ik, imp, aqp)
    arm = pin_arm(model, q_home)
    run(ac, arm, 20)
    q_ref0 = ac.status.q_ref_rad.copy()
    T_goal = model.fk(q_home)
    T_goal[:3, 3] += [0.0, 0.05, 0.0]
    S, wrench = MODE_GOALS[mode]
    ac.set_goal(MotionGoal(T_goal, S=S, mode=mode))
    counts0 = (ik.calls, adm.calls, aqp.calls, imp.calls)
    n = 400
    run(ac, arm, n, wrench_ee=wrench)
    ticks = [c - c0 for c, c0 in zip((ik.calls, adm.calls, aqp.calls, imp.calls), counts0,
                                     strict=True)]
    compliant = 0 if mode == "rigid" else n
    assert ticks == [n, compliant, compliant, n]
    assert not ac.status.qp_failed
    np.testing.assert_array_equal(ac.status.q_ref_rad, q_ref0)  # the override's q_ref
    np.testing.assert_array_equal(ac.status.dq_ref_radps, 0.0)
    np.testing.assert_array_equal(ac.status.tau_Nm, imp.last)  # the override's torque
    if mode == "giver":
        assert ac.status.S[0] == 1.0  # the pull was felt: the compliant pattern ran
    if mode != "rigid":
        assert np.any(ac.status.T_ref != ac.status.T_plan)  # the admittance moved the ref


def test_admittance_qp_must_share_the_controllers_ik(model):
    """An admittance QP built on another ClikQP is refused (one IK part in every mode)."""
    ik = ClikQP(model, dt_s=0.001)
    with pytest.raises(ConfigError, match="admittance_qp"):
        AgentController(model, MomentumObserver(dt_s=0.001), ik, JointImpedance(dt_s=0.001),
                        AdmittanceQP(ClikQP(model, dt_s=0.001)))
