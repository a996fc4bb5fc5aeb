"""The rotation conversions of fsm_handover.frames against the hand-written ones they
replace (pybullet_backend._quat, h2r_cell.quat_from_R / T_from_pos_quat, frames.R_to_rpy,
scene_extras.rpy_of), kept here verbatim as the reference, on seeded random rotations."""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest

from fsm_handover.frames import R_from_quat, R_to_rpy, T_from_pos_quat, quat_from_R, rpy_to_R


def _old_quat(R: np.ndarray) -> list[float]:
    """The former ``pybullet_backend._quat`` (= ``h2r_cell.quat_from_R``), verbatim."""
    m = np.asarray(R, dtype=float)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0.0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, s / 4]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [s / 4, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s]
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = [(m[0, 1] + m[1, 0]) / s, s / 4, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = [(m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, s / 4, (m[1, 0] - m[0, 1]) / s]
    return [float(v) for v in q]


def _old_R_to_rpy(R: np.ndarray) -> np.ndarray:
    """The former ``frames.R_to_rpy``, verbatim."""
    pitch = np.arctan2(-R[2, 0], np.hypot(R[0, 0], R[1, 0]))
    roll = np.arctan2(R[2, 1], R[2, 2])
    yaw = np.arctan2(R[1, 0], R[0, 0])
    return np.array([roll, pitch, yaw])


def _old_rpy_of(R: np.ndarray) -> np.ndarray:
    """The former ``scene_extras.rpy_of``, verbatim."""
    R = np.asarray(R, dtype=float)
    sp = -R[2, 0]
    if abs(sp) < 1.0 - 1e-9:
        pitch = math.asin(sp)
        roll = math.atan2(R[2, 1], R[2, 2])
        yaw = math.atan2(R[1, 0], R[0, 0])
    else:
        pitch = math.copysign(math.pi / 2, sp)
        roll = 0.0
        yaw = math.atan2(-R[0, 1], R[1, 1])
    return np.array([roll, pitch, yaw])


def _random_rotations(n: int, seed: int) -> list[np.ndarray]:
    """``n`` uniformly random rotations (normalised Gaussian quaternions through pybullet's
    own conversion, an independent implementation)."""
    rng = np.random.default_rng(seed)
    out = []
    for q in rng.normal(size=(n, 4)):
        q /= np.linalg.norm(q)
        out.append(np.array(p.getMatrixFromQuaternion(q.tolist())).reshape(3, 3))
    return out


def _special_rotations() -> list[np.ndarray]:
    """Identity, half turns, gimbal-locked and nearly locked roll-pitch-yaw rotations."""
    out = [np.eye(3), np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0]),
           np.diag([-1.0, -1.0, 1.0])]
    for y in np.linspace(-3.0, 3.0, 7):
        for r in np.linspace(-3.0, 3.0, 5):
            for pitch in (math.pi / 2, -math.pi / 2, math.pi / 2 - 1e-7, 1.0):
                out.append(rpy_to_R([r, pitch, y]))
    return out


def test_quat_from_R_equals_the_old_conversion_sign_included():
    """quat_from_R gives the old hand-written quaternion (same sign convention, so
    observations holding a quaternion do not flip) on 2000 random rotations."""
    for R in _random_rotations(2000, seed=11) + _special_rotations():
        q = quat_from_R(R)
        assert q.shape == (4,)
        np.testing.assert_allclose(q, _old_quat(R), atol=1e-12)
        assert abs(np.linalg.norm(q) - 1.0) < 1e-12


def test_R_from_quat_and_T_from_pos_quat_equal_pybullets_matrix():
    """R_from_quat / T_from_pos_quat equal pybullet's getMatrixFromQuaternion (the old
    T_from_pos_quat) and invert quat_from_R, also for an unnormalised quaternion."""
    rng = np.random.default_rng(12)
    for R in _random_rotations(1000, seed=13):
        q = quat_from_R(R)
        np.testing.assert_allclose(R_from_quat(q), R, atol=1e-12)
        q_big = 3.0 * np.asarray(q)
        R_pb = np.array(p.getMatrixFromQuaternion(q_big.tolist())).reshape(3, 3)
        pos = rng.normal(size=3)
        T = T_from_pos_quat(pos, q_big)
        np.testing.assert_allclose(T[:3, :3], R_pb, atol=1e-12)
        np.testing.assert_array_equal(T[:3, 3], pos)
        np.testing.assert_array_equal(T[3], [0.0, 0.0, 0.0, 1.0])


def test_R_from_quat_refuses_a_non_quaternion():
    """A zero, short or non-finite quaternion is refused with a clear error."""
    for bad in ([0.0, 0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [np.nan, 0.0, 0.0, 1.0]):
        with pytest.raises(ValueError, match="quaternion"):
            R_from_quat(bad)


def test_R_to_rpy_equals_both_old_conversions_and_inverts_rpy_to_R_everywhere():
    """R_to_rpy gives the old R_to_rpy and rpy_of angles away from gimbal lock, and
    rpy_to_R(R_to_rpy(R)) == R everywhere, the locked and nearly locked poses included
    (where the old rpy_of was off by up to the distance from the lock)."""
    for R in _random_rotations(2000, seed=14):
        rpy = R_to_rpy(R)
        np.testing.assert_allclose(rpy, _old_R_to_rpy(R), atol=1e-12)
        np.testing.assert_allclose(rpy, _old_rpy_of(R), atol=1e-9)
    for R in _random_rotations(500, seed=15) + _special_rotations():
        np.testing.assert_allclose(rpy_to_R(R_to_rpy(R)), R, atol=1e-12)
        if abs(R[2, 0]) >= 1.0 - 1e-9:  # locked: the old rpy_of put all of it in the yaw
            np.testing.assert_allclose(rpy_to_R(_old_rpy_of(R)), R, atol=1e-6)


def test_quat_from_R_is_accepted_by_pybullet():
    """pybullet takes the quaternion array as an orientation and returns the same one."""
    cid = p.connect(p.DIRECT)
    try:
        shape = p.createCollisionShape(p.GEOM_SPHERE, radius=0.1, physicsClientId=cid)
        for R in _random_rotations(20, seed=16):
            q = quat_from_R(R)
            uid = p.createMultiBody(1.0, shape, basePosition=[0, 0, 1], baseOrientation=q,
                                    physicsClientId=cid)
            _, orn = p.getBasePositionAndOrientation(uid, physicsClientId=cid)
            np.testing.assert_allclose(np.abs(np.dot(orn, q)), 1.0, atol=1e-9)
    finally:
        p.disconnect(physicsClientId=cid)
