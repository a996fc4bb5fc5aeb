"""Frames and units convention, written once.

- ``T_a_b``: homogeneous 4x4 pose of frame ``b`` expressed in frame ``a``, so that
  compositions cancel: ``T_base_obj = T_base_cam @ T_cam_obj``.
- Vectors are named ``<quantity>_<frame>_<unit>``: ``p_base_ee_m`` (position of the ee in
  the base frame, metres), ``f_ee_N`` (force in the ee frame, newtons), ``tau_Nm``,
  ``q_rad``, ``dq_radps``, ``dt_s``, ``t_s``.
- A wrench is ``[f_x, f_y, f_z, m_x, m_y, m_z]`` (force first), a twist
  ``[v_x, v_y, v_z, w_x, w_y, w_z]`` (linear first), matching Pinocchio.
- Simulation time ``t_s`` is read from the backend; nothing in the framework reads the
  wall clock for behaviour.
"""

from __future__ import annotations

import numpy as np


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
    """Roll-pitch-yaw [rad] of ``R``; inverse of :func:`rpy_to_R` away from gimbal lock."""
    pitch = np.arctan2(-R[2, 0], np.hypot(R[0, 0], R[1, 0]))
    roll = np.arctan2(R[2, 1], R[2, 2])
    yaw = np.arctan2(R[1, 0], R[0, 0])
    return np.array([roll, pitch, yaw])


def pose_from_xyz_rpy(xyz_m: np.ndarray, rpy_rad: np.ndarray) -> np.ndarray:
    """Homogeneous transform from a position [m] and roll-pitch-yaw [rad]."""
    return make_T(rpy_to_R(rpy_rad), xyz_m)
