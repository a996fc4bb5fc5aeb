"""Frames and units convention, written once.

- ``T_a_b``: homogeneous 4x4 pose of frame ``b`` expressed in frame ``a``, so that
  compositions cancel: ``T_base_obj = T_base_cam @ T_cam_obj``.
- Vectors are named ``<quantity>_<frame>_<unit>``: ``p_base_ee_m`` (position of the ee in
  the base frame, metres), ``f_ee_N`` (force in the ee frame, newtons), ``tau_Nm``,
  ``q_rad``, ``dq_radps``, ``dt_s``, ``t_s``.
- A quaternion is ``(x, y, z, w)`` (pybullet's and scipy's order); rotation conversions
  (quaternion, roll-pitch-yaw) are written once here, on Pinocchio.
- A wrench is ``[f_x, f_y, f_z, m_x, m_y, m_z]`` (force first), a twist
  ``[v_x, v_y, v_z, w_x, w_y, w_z]`` (linear first), matching Pinocchio.
- Simulation time ``t_s`` is read from the backend; nothing in the framework reads the
  wall clock for behaviour.
"""

from __future__ import annotations

from functools import cache
from types import ModuleType

import numpy as np


@cache
def _pinocchio() -> ModuleType:
    """Pinocchio, imported on first use (the engine's import stays light)."""
    import pinocchio

    return pinocchio


def make_T(R: np.ndarray, p_m: np.ndarray) -> np.ndarray:
    """Homogeneous transform from a rotation ``R`` (3x3) and a translation ``p_m`` [m] (3,)."""
    T = np.eye(4)
    T[:3, :3] = np.asarray(R, dtype=float)
    T[:3, 3] = np.asarray(p_m, dtype=float)
    return T


def inv_T(T: np.ndarray) -> np.ndarray:
    """Inverse of a homogeneous transform: ``inv_T(T_a_b) == T_b_a``."""
    R = T[:3, :3]
    p = T[:3, 3]
    return make_T(R.T, -R.T @ p)


def rot_x(a_rad: float) -> np.ndarray:
    """Rotation matrix about x by ``a_rad`` [rad]."""
    c, s = np.cos(a_rad), np.sin(a_rad)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a_rad: float) -> np.ndarray:
    """Rotation matrix about y by ``a_rad`` [rad]."""
    c, s = np.cos(a_rad), np.sin(a_rad)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a_rad: float) -> np.ndarray:
    """Rotation matrix about z by ``a_rad`` [rad]."""
    c, s = np.cos(a_rad), np.sin(a_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rpy_to_R(rpy_rad: np.ndarray) -> np.ndarray:
    """Rotation from roll-pitch-yaw [rad] (fixed axes x, then y, then z): ``Rz @ Ry @ Rx``."""
    r, p, y = (float(v) for v in rpy_rad)
    return rot_z(y) @ rot_y(p) @ rot_x(r)


def R_to_rpy(R: np.ndarray) -> np.ndarray:
    """Roll-pitch-yaw [rad] of a rotation ``R`` (3, 3): ``rpy_to_R(R_to_rpy(R)) == R`` for
    every rotation, the gimbal-lock poses (pitch +-90 deg) included (Pinocchio's
    ``rpy.matrixToRpy``; roll in [-pi, pi], pitch in [-pi/2, pi/2], yaw in [-pi, pi])."""
    return np.asarray(_pinocchio().rpy.matrixToRpy(np.asarray(R, dtype=float)), dtype=float)


def quat_from_R(R: np.ndarray) -> np.ndarray:
    """Unit quaternion ``(x, y, z, w)`` (pybullet's and scipy's order) of a rotation
    ``R`` (3, 3), shape (4,). Pinocchio's (Eigen's) conversion: ``w >= 0`` when the trace
    is positive, otherwise the component of the largest diagonal entry is positive."""
    return _pinocchio().Quaternion(np.asarray(R, dtype=float)).coeffs()


def R_from_quat(quat_xyzw) -> np.ndarray:
    """Rotation matrix (3, 3) of a quaternion ``(x, y, z, w)`` (normalised first)."""
    q = np.asarray(quat_xyzw, dtype=float)
    if q.shape != (4,) or not np.all(np.isfinite(q)) or not q.any():
        raise ValueError(f"a quaternion needs 4 finite values, not all 0, got {quat_xyzw!r}")
    return _pinocchio().Quaternion(q).normalized().toRotationMatrix()


def T_from_pos_quat(pos_m, quat_xyzw) -> np.ndarray:
    """Homogeneous transform from a position [m] (3,) and a quaternion ``(x, y, z, w)``
    (pybullet's ``getBasePositionAndOrientation`` / ``getLinkState`` pair)."""
    return make_T(R_from_quat(quat_xyzw), pos_m)


def pose_from_xyz_rpy(xyz_m: np.ndarray, rpy_rad: np.ndarray) -> np.ndarray:
    """Homogeneous transform from a position [m] and roll-pitch-yaw [rad]."""
    return make_T(rpy_to_R(rpy_rad), xyz_m)
