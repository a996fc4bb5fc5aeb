"""Position task: a point of the arm moves towards a goal point, in base axes.

Its cost is ``||J_p dq - v_p||^2`` with ``v_p = k_p clip(p_goal - p, e_max)`` (the error
clipped to length ``e_max``, which sets the cruise speed ``k_p e_max``); ``J_p`` (3, n)
is the point's Jacobian in base-aligned axes (Pinocchio ``LOCAL_WORLD_ALIGNED``, top rows).
"""

from __future__ import annotations

import numpy as np

from ._records import fast_constructor
from ._validate import positive
from .qp_solver import Objective

_make_objective = fast_constructor(Objective)


class PositionTask:
    """Point-to-goal task (see the module docstring).

    Args:
        gain_per_s: ``k_p`` [1/s].
        max_error_m: ``e_max`` [m] (>= 0).
    """

    def __init__(self, gain_per_s: float, max_error_m: float) -> None:
        self.gain_per_s = positive(gain_per_s, "gain_pos_per_s", allow_zero=True)
        self.max_error_m = max_error_m

    @property
    def max_error_m(self) -> float:
        """``e_max`` [m]: the error is clipped to this length."""
        return self._e_max

    @max_error_m.setter
    def max_error_m(self, value: float) -> None:
        self._e_max = positive(value, "max_pos_err_m", allow_zero=True)

    def velocity(self, p_m: np.ndarray, p_goal_m: np.ndarray) -> tuple[np.ndarray, float]:
        """``(v_p, |e|)``: the desired point velocity [m/s] (3,) and the distance [m] from the
        point ``p_m`` to ``p_goal_m`` (both (3,), base frame)."""
        e_p = p_goal_m - p_m
        ne = float(np.sqrt(e_p @ e_p))
        e_max = self._e_max
        return self.gain_per_s * (e_p if ne <= e_max else e_p * (e_max / ne)), ne

    @staticmethod
    def objective(J_p: np.ndarray, v_p: np.ndarray) -> Objective:
        """``||J_p dq - v_p||^2`` as ``H = J_p^T J_p``, ``c = -J_p^T v_p``."""
        return _make_objective(J_p.T @ J_p, -(J_p.T @ v_p))
