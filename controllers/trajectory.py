"""Minimum-jerk point-to-point motion in SE(3).

Position moves on the straight line, orientation by the geodesic (``R0 exp(s log(R0^T R1))``,
i.e. slerp), both with the same minimum-jerk time law
``s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5``, ``tau = t / T``. Its peak rate is
``1.875 / T`` and its peak acceleration ``5.7735 / T^2`` (``10 / sqrt(3)``), so the
shortest duration meeting the limits for a distance ``L`` and an angle ``theta`` is::

    T = max(1.875 L / v_max, sqrt(5.7735 L / a_max),
            1.875 theta / w_max, sqrt(5.7735 theta / alpha_max), min_duration)
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from ._validate import as_transform, positive

PEAK_VEL = 1.875
PEAK_ACC = 10.0 / math.sqrt(3.0)


class TrajectorySample(NamedTuple):
    """One sample: ``T_base_ee`` (4, 4) and ``twist_base`` ``[v (m/s), w (rad/s)]`` (6,).

    The twist is the velocity of the ee origin and the angular velocity, in base axes
    (Pinocchio's LOCAL_WORLD_ALIGNED convention).
    """

    T_base_ee: np.ndarray
    twist_base: np.ndarray


_new_sample = tuple.__new__  # TrajectorySample without its Python-level __new__ (1 kHz path)


def min_jerk(tau: float) -> tuple[float, float, float]:
    """``(s, ds/dtau, d2s/dtau2)`` of the minimum-jerk law at ``tau`` in [0, 1]."""
    t2 = tau * tau
    t3 = t2 * tau
    s = t3 * (10.0 - 15.0 * tau + 6.0 * t2)
    ds = 30.0 * t2 * (1.0 - 2.0 * tau + t2)
    dds = 60.0 * tau * (1.0 - 3.0 * tau + 2.0 * t2)
    return s, ds, dds


class MinJerkSE3:
    """Minimum-jerk SE(3) motion from ``T_start`` to ``T_goal`` (both (4, 4), base frame).

    Args:
        T_start: start pose of the ee in the base frame.
        T_goal: goal pose of the ee in the base frame.
        v_max_mps: peak linear speed [m/s].
        a_max_mps2: peak linear acceleration [m/s^2].
        w_max_radps: peak angular speed [rad/s].
        alpha_max_radps2: peak angular acceleration [rad/s^2].
        min_duration_s: lower bound on the duration [s] (>= 0).
        t0_s: time at which the motion starts [s] (``sample`` takes absolute time).
    """

    def __init__(
        self,
        T_start: np.ndarray,
        T_goal: np.ndarray,
        v_max_mps: float = 0.25,
        a_max_mps2: float = 0.5,
        w_max_radps: float = 0.8,
        alpha_max_radps2: float = 1.5,
        *,
        min_duration_s: float = 0.0,
        t0_s: float = 0.0,
    ) -> None:
        self._T0 = as_transform(T_start, "T_start")
        self._T1 = as_transform(T_goal, "T_goal")
        v_max = positive(v_max_mps, "v_max_mps")
        a_max = positive(a_max_mps2, "a_max_mps2")
        w_max = positive(w_max_radps, "w_max_radps")
        alpha_max = positive(alpha_max_radps2, "alpha_max_radps2")
        t_min = positive(min_duration_s, "min_duration_s", allow_zero=True)
        self._t0 = float(t0_s)
        self._p0 = self._T0[:3, 3].copy()
        self._dp = self._T1[:3, 3] - self._p0
        self._R0 = self._T0[:3, :3].copy()
        self._w_body = pin.log3(self._R0.T @ self._T1[:3, :3])  # axis * angle, start frame
        self._w_base = self._R0 @ self._w_body
        L = float(np.linalg.norm(self._dp))
        theta = float(np.linalg.norm(self._w_body))
        self._duration = max(
            PEAK_VEL * L / v_max,
            math.sqrt(PEAK_ACC * L / a_max),
            PEAK_VEL * theta / w_max,
            math.sqrt(PEAK_ACC * theta / alpha_max),
            t_min,
        )
        self._distance_m = L
        self._angle_rad = theta
        # T(s) = A + sin(s theta) B + (1 - cos(s theta)) C + s D (Rodrigues on the 4x4 pose)
        A = self._T0.copy()
        B = np.zeros((4, 4))
        C = np.zeros((4, 4))
        D = np.zeros((4, 4))
        if theta > 0.0:
            K = pin.skew(self._w_body / theta)
            B[:3, :3] = self._R0 @ K
            C[:3, :3] = self._R0 @ K @ K
        D[:3, 3] = self._dp
        self._A, self._B, self._C, self._D = A, B, C, D
        # ADBC[i, k, j] = (A, D, B, C)[k][i, j]: coef (4,) . ADBC is the 4x4 sum of the four
        # terms, one product per sample instead of six 4x4 operations
        self._ADBC = np.stack((A, D, B, C), axis=1)
        self._W = np.concatenate((self._dp, self._w_base))

    @property
    def duration_s(self) -> float:
        """Duration of the motion [s]."""
        return self._duration

    @property
    def t0_s(self) -> float:
        """Start time [s]."""
        return self._t0

    @property
    def t_end_s(self) -> float:
        """End time ``t0_s + duration_s`` [s]."""
        return self._t0 + self._duration

    @property
    def T_start(self) -> np.ndarray:
        """Start pose (4, 4) (a copy)."""
        return self._T0.copy()

    @property
    def T_goal(self) -> np.ndarray:
        """Goal pose (4, 4) (a copy)."""
        return self._T1.copy()

    @property
    def distance_m(self) -> float:
        """Straight-line distance [m]."""
        return self._distance_m

    @property
    def angle_rad(self) -> float:
        """Rotation angle [rad]."""
        return self._angle_rad

    def done(self, t_s: float) -> bool:
        """True once ``t_s`` [s] is at or past the end of the motion."""
        return t_s >= self._t0 + self._duration

    def sample(self, t_s: float) -> TrajectorySample:
        """Pose and twist at time ``t_s`` [s]; before ``t0_s`` the start, after the end the goal."""
        T = self._duration
        tau = 1.0 if T <= 0.0 else (t_s - self._t0) / T
        if tau >= 1.0:
            return TrajectorySample(self._T1.copy(), np.zeros(6))
        tau = max(tau, 0.0)
        s, ds, _ = min_jerk(tau)
        if self._angle_rad > 0.0:
            a = s * self._angle_rad
            coef = (1.0, s, math.sin(a), 1.0 - math.cos(a))
        else:
            coef = (1.0, s, 0.0, 0.0)
        out = np.array(coef).dot(self._ADBC)  # A + s D + sin(a) B + (1 - cos(a)) C, (4, 4)
        return _new_sample(TrajectorySample, (out, (ds / T) * self._W))
