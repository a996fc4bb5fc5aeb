"""Grasp geometry of the reach: approach direction, grip goal and pre-grasp point.

The thumb (grip y) follows the object's axis ``u``; the remaining freedom, the rotation of the
hand about that axis, is chosen so that the wrist points back towards the robot's shoulder:
with ``w`` the direction from the grasp point to the shoulder made perpendicular to ``u``, the
palm normal (approach direction) is ``n = w x u`` and the fingers ``n x u = -w`` point away
from the robot. The arm then reaches out behind its hand and never sweeps its forearm under
or past the object: an upright object is taken from the side, a lying one from above. The
grip point's goal is the object's surface on the palm side, pressed in by ``press_m``; the
pre-grasp point is ``pre_m`` back along ``n``.
"""

from __future__ import annotations

import numpy as np

from fsm_handover.states.h2r.reach_qp import ReachGoal
from fsm_handover.states.h2r.tracker import ObjectEstimate

SHOULDER_BASE_M = (0.0, 0.0, 0.1519)


def approach_direction(p_base_grasp_m: np.ndarray, u_base_axis: np.ndarray) -> np.ndarray:
    """Unit palm normal at the grasp (3,), perpendicular to the axis ``u_base_axis``, such
    that the wrist points back towards the shoulder (see the module docstring)."""
    u = np.asarray(u_base_axis, dtype=float)
    w = np.asarray(SHOULDER_BASE_M) - np.asarray(p_base_grasp_m, dtype=float)
    w = w - (w @ u) * u
    if np.linalg.norm(w) < 1e-6:  # axis pointing at the shoulder: wrist up
        w = np.array([0.0, 0.0, 1.0]) - u[2] * u
    w /= np.linalg.norm(w)
    n = np.cross(w, u)
    return n / np.linalg.norm(n)


def grasp_goal(est: ObjectEstimate, press_m: float = 0.004) -> ReachGoal:
    """The reach goal of an estimate: grip point on the near surface, thumb on the axis."""
    u = np.asarray(est.u_base_axis, dtype=float)
    n = approach_direction(est.p_base_grasp_m, u)
    p = np.asarray(est.p_base_grasp_m, dtype=float) - n * (est.radius_m - press_m)
    return ReachGoal(p, u, n, est.p_base_hand_m)


def pre_grasp_point(goal: ReachGoal, pre_m: float) -> np.ndarray:
    """The pre-grasp point ``pre_m`` [m] back from the goal along the approach direction."""
    return goal.p_base_grip_m - pre_m * goal.n_base_approach


def reach_distance_m(p_base_m: np.ndarray, shoulder_z_m: float = 0.1519) -> float:
    """Distance [m] of a point from the UR3's shoulder (a quick reachability test)."""
    p = np.asarray(p_base_m, dtype=float)
    return float(np.linalg.norm(p - np.array([0.0, 0.0, shoulder_z_m])))
