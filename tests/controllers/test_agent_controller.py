"""Tests of the composed per-robot controller on a pure-Pinocchio simulated Panda."""

from __future__ import annotations

import numpy as np
import pytest

from fsm_handover import plugins
from fsm_handover.controllers import (
    AdmittanceQP,
    AgentController,
    ClikQP,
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
