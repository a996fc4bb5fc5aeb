"""Tests of RobotModel against finite differences, URDF values and pybullet."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pybullet as p
import pytest

from fsm_handover.controllers import RobotModel, erd_share_dir, panda_urdf_path
from fsm_handover.errors import ConfigError


def random_q(model, rng, margin=0.05):
    return rng.uniform(model.q_min_rad + margin, model.q_max_rad - margin)


def test_local_jacobian_matches_finite_differences_of_fk(model):
    """J_ee (LOCAL) equals central differences of log6(T(q)^-1 T(q +- h e_i)) / 2h."""
    rng = np.random.default_rng(0)
    h = 1e-6
    for _ in range(5):
        q = random_q(model, rng)
        T_inv = np.linalg.inv(model.fk(q))
        cols = []
        for i in range(model.nv):
            e = np.zeros(model.nv)
            e[i] = h
            plus = pin.log6(T_inv @ model.fk(q + e)).vector
            minus = pin.log6(T_inv @ model.fk(q - e)).vector
            cols.append((plus - minus) / (2 * h))
        np.testing.assert_allclose(model.jacobian(q, "local"), np.column_stack(cols), atol=1e-7)


def test_world_aligned_jacobian_matches_finite_differences_of_fk(model):
    """J_world: rows 0-2 are dp/dq, rows 3-5 the base-frame angular velocity of dR/dq."""
    rng = np.random.default_rng(1)
    h = 1e-6
    for _ in range(5):
        q = random_q(model, rng)
        J = model.jacobian(q, "local_world_aligned")
        for i in range(model.nv):
            e = np.zeros(model.nv)
            e[i] = h
            Tp, Tm = model.fk(q + e), model.fk(q - e)
            v = (Tp[:3, 3] - Tm[:3, 3]) / (2 * h)
            w = pin.log3(Tp[:3, :3] @ Tm[:3, :3].T) / (2 * h)
            np.testing.assert_allclose(J[:, i], np.concatenate([v, w]), atol=1e-7)


def test_mass_matrix_is_symmetric_positive_definite(model):
    """M(q) is exactly symmetric with strictly positive eigenvalues at random q."""
    rng = np.random.default_rng(2)
    for _ in range(10):
        M = model.mass(random_q(model, rng))
        np.testing.assert_array_equal(M, M.T)
        assert np.linalg.eigvalsh(M).min() > 1e-4


def test_coriolis_skew_property_and_rnea(model):
    """dM/dt - 2C is skew (dM/dt by central differences along dq) and C dq + g = RNEA(q, dq, 0)."""
    rng = np.random.default_rng(3)
    h = 1e-6
    for _ in range(5):
        q = random_q(model, rng, margin=0.1)
        dq = rng.uniform(-1.0, 1.0, model.nv)
        Mdot = (model.mass(q + h * dq) - model.mass(q - h * dq)) / (2 * h)
        N = Mdot - 2.0 * model.coriolis(q, dq)
        np.testing.assert_allclose(N + N.T, 0.0, atol=1e-6)
        rnea = pin.rnea(model.pin_model, model.pin_model.createData(), q, dq, np.zeros(model.nv))
        np.testing.assert_allclose(model.coriolis(q, dq) @ dq + model.gravity(q), rnea, atol=1e-10)


def test_gravity_matches_pybullet_inverse_dynamics(model):
    """g(q) equals pybullet's calculateInverseDynamics at zero velocity and acceleration."""
    cid = p.connect(p.DIRECT)
    try:
        p.setAdditionalSearchPath(str(erd_share_dir()), physicsClientId=cid)
        p.setGravity(0, 0, -9.81, physicsClientId=cid)
        body = p.loadURDF(
            str(panda_urdf_path()),
            useFixedBase=True,
            flags=p.URDF_USE_INERTIA_FROM_FILE,
            physicsClientId=cid,
        )
        movable = []
        for j in range(p.getNumJoints(body, physicsClientId=cid)):
            info = p.getJointInfo(body, j, physicsClientId=cid)
            if info[2] != p.JOINT_FIXED:
                movable.append(info[1].decode())
        arm = [movable.index(name) for name in model.joint_names]
        rng = np.random.default_rng(4)
        for _ in range(5):
            q = random_q(model, rng)
            q_all = [0.0] * len(movable)
            for name, value in model.locked_joints.items():
                q_all[movable.index(name)] = value
            for k, i in enumerate(arm):
                q_all[i] = float(q[k])
            zeros = [0.0] * len(movable)
            tau = p.calculateInverseDynamics(body, q_all, zeros, zeros, physicsClientId=cid)
            np.testing.assert_allclose(np.array(tau)[arm], model.gravity(q), atol=1e-8)
    finally:
        p.disconnect(cid)


def test_terms_equal_the_single_calls(model):
    """terms(q, dq) returns the same fk, Jacobians, M, C and g as the separate methods."""
    rng = np.random.default_rng(5)
    q = random_q(model, rng)
    dq = rng.uniform(-1, 1, model.nv)
    t = model.terms(q, dq)
    np.testing.assert_allclose(t.T_base_ee, model.fk(q), atol=1e-14)
    np.testing.assert_allclose(t.J_ee, model.jacobian(q, "local"), atol=1e-14)
    np.testing.assert_allclose(t.J_world, model.jacobian(q, "local_world_aligned"), atol=1e-14)
    np.testing.assert_allclose(t.M, model.mass(q), atol=1e-14)
    np.testing.assert_allclose(t.C, model.coriolis(q, dq), atol=1e-14)
    np.testing.assert_allclose(t.g, model.gravity(q), atol=1e-14)
    T, J = model.kinematics(q)
    np.testing.assert_allclose(T, t.T_base_ee, atol=1e-14)
    np.testing.assert_allclose(J, t.J_ee, atol=1e-14)


def test_limits_are_read_from_the_urdf(model):
    """Position, velocity and torque limits equal the URDF's <limit> values of the arm joints."""
    root = ET.parse(panda_urdf_path()).getroot()
    limits = {j.get("name"): j.find("limit") for j in root.iter("joint")}
    for i, name in enumerate(model.joint_names):
        lim = limits[name]
        assert model.q_min_rad[i] == pytest.approx(float(lim.get("lower")))
        assert model.q_max_rad[i] == pytest.approx(float(lim.get("upper")))
        assert model.dq_max_radps[i] == pytest.approx(float(lim.get("velocity")))
        assert model.tau_max_Nm[i] == pytest.approx(float(lim.get("effort")))
    assert model.nv == 7
    assert model.finger_opening_m == pytest.approx(0.08)


def test_unknown_frame_error_lists_valid_frames():
    """An unknown ee frame raises ConfigError whose message lists the valid frames."""
    with pytest.raises(ConfigError, match="panda_hand_tcp") as info:
        RobotModel(panda_urdf_path(), ee_frame="gripper_tip")
    assert "gripper_tip" in str(info.value)
    assert "panda_link7" in str(info.value)


def test_bad_locked_joints_are_refused():
    """Unknown locked joints list the joints; a locked position beyond the limits is refused."""
    with pytest.raises(ConfigError, match="panda_joint1"):
        RobotModel(panda_urdf_path(), locked_joints={"elbow": 0.0})
    with pytest.raises(ConfigError, match="outside its limits"):
        RobotModel(panda_urdf_path(), locked_joints={"panda_finger_joint1": 0.1})


def test_finger_opening_rebuilds_the_inertia():
    """set_finger_opening re-locks both fingers; M changes; a width > 8 cm is refused."""
    m = RobotModel(panda_urdf_path())
    q = np.array([0.3, -0.5, 0.2, -2.0, 0.4, 1.8, 0.6])
    M_open = m.mass(q)
    m.set_finger_opening(0.0)
    assert m.locked_joints == {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0}
    assert np.abs(m.mass(q) - M_open).max() > 1e-6
    with pytest.raises(ConfigError, match="exceeds"):
        m.set_finger_opening(0.1)


def test_payload_adds_its_gravity_torque():
    """A point payload of m kg at the ee origin adds J_world[2]^T m 9.81 to g(q)."""
    m = RobotModel(panda_urdf_path())
    q = np.array([0.3, -0.5, 0.2, -2.0, 0.4, 1.8, 0.6])
    g0 = m.gravity(q)
    m.set_payload(0.5)
    J = m.jacobian(q, "local_world_aligned")
    np.testing.assert_allclose(m.gravity(q) - g0, J[2] * 0.5 * 9.81, atol=1e-10)
    m.set_payload(0.0)
    np.testing.assert_allclose(m.gravity(q), g0, atol=1e-12)


def test_wrong_q_shape_is_refused(model):
    """A q of the wrong size raises ConfigError (not a Pinocchio crash)."""
    with pytest.raises(ConfigError, match="shape"):
        model.fk(np.zeros(9))
    with pytest.raises(ConfigError, match="reference"):
        model.jacobian(np.zeros(7), "world")
