"""Axis-alignment task: turn a frame so that one of its axes follows a goal orientation,
with the rotation about that axis weighted apart.

With ``R`` the frame's rotation and ``R_goal`` the goal (base frame), its cost is::

    ||W^1/2 (J_w dq - w_des)||^2,   w_des = k_r clip(log3(R_goal R^T), r_max)
    W = w_axis (I - a a^T) + w_about a a^T

``a`` the frame's axis (column ``axis`` of ``R``), ``J_w`` (3, n) the angular rows of the
frame's Jacobian in base-aligned axes. ``w_axis`` weighs the two directions that tilt the
axis, ``w_about`` the rotation about it (free when 0).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from fsm_handover.errors import ConfigError

from ._records import fast_constructor
from ._validate import positive
from .qp_solver import Objective

_make_objective = fast_constructor(Objective)


class AxisAlignmentTask:
    """Orientation task with a weighted axis (see the module docstring).

    Args:
        gain_per_s: ``k_r`` [1/s].
        max_error_rad: ``r_max`` [rad] (> 0): the rotation error is clipped to this angle.
        w_axis / w_about: weights (unitless, >= 0).
        axis: which column of the frame's rotation is the axis (0, 1 or 2).
    """

    def __init__(self, gain_per_s: float, max_error_rad: float, w_axis: float, w_about: float,
                 axis: int = 1) -> None:
        self.gain_per_s = positive(gain_per_s, "gain_rot_per_s", allow_zero=True)
        self.max_error_rad = positive(max_error_rad, "max_rot_err_rad")
        self.w_axis = positive(w_axis, "w_axis", allow_zero=True)
        self.w_about = positive(w_about, "w_about", allow_zero=True)
        if axis not in (0, 1, 2):
            raise ConfigError(f"axis must be 0, 1 or 2, got {axis!r}", key="axis")
        self.axis = axis
        self._I3 = np.eye(3)

    def velocity(self, R: np.ndarray, R_goal: np.ndarray) -> np.ndarray:
        """``w_des`` [rad/s] (3,), base axes, at rotation ``R`` towards ``R_goal`` (3, 3)."""
        w_err = pin.log3(R_goal @ R.T)
        nw = float(np.sqrt(w_err @ w_err))
        r_max = self.max_error_rad
        return self.gain_per_s * (w_err if nw <= r_max else w_err * (r_max / nw))

    def weights(self, R: np.ndarray) -> np.ndarray:
        """``W`` (3, 3) at rotation ``R``."""
        a = R[:, self.axis]
        aa = np.outer(a, a)
        return self.w_axis * (self._I3 - aa) + self.w_about * aa

    def objective(self, R: np.ndarray, J_w: np.ndarray, w_des: np.ndarray) -> Objective:
        """``||W^1/2 (J_w dq - w_des)||^2`` as ``H = J_w^T W J_w``, ``c = -(W J_w)^T w_des``."""
        WJw = self.weights(R) @ J_w
        return _make_objective(J_w.T @ WJw, -(WJw.T @ w_des))
