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

from fsm_handover.controllers.reach_qp import ReachGoal
from fsm_handover.perception.object_tracker import ObjectEstimate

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


def front_approach(p_base_grasp_m: np.ndarray, u_base_axis: np.ndarray,
                   weights: tuple[float, ...] = (1.0, 1.0, 0.3, 2.0, 0.0),
                   n_angles: int = 72) -> tuple[np.ndarray, np.ndarray]:
    """``(n, u)`` of the front grasp: the palm normal ``n`` and the thumb ``u`` (the object's
    axis, either sign). Over the hand's roll about the axis and the two thumb signs it
    maximises ``a n.r - b f_z + c f.r + d s`` with ``r`` the horizontal direction from the
    robot's base axis to the grasp point, ``f = n x u`` the fingers and ``s = +1`` when the
    thumb points away from the human's hand (the estimate's axis sign), ``-1`` otherwise.

    The palm faces the object from the robot's side (``a``), the wrist is above the hand
    (``b``) and not between the hand and the robot's base axis, where the UR3 cannot put its
    wrist at these short distances (``c < 0``); the thumb points away from the human unless
    that puts the wrist below the object. An upright object is taken from the front with
    the fingers around it, a lying one from the front with the fingers hanging down."""
    return front_approaches(p_base_grasp_m, u_base_axis, weights, n_angles, 1)[0]


def front_approaches(p_base_grasp_m: np.ndarray, u_base_axis: np.ndarray,
                     weights: tuple[float, ...] = (1.0, 1.0, 0.3, 2.0, 0.0),
                     n_angles: int = 72, k: int = 6, min_sep_deg: float = 30.0
                     ) -> list[tuple[np.ndarray, np.ndarray]]:
    """The ``k`` best ``(n, u)`` of :func:`front_approach`'s score, best first, each hand roll
    at least ``min_sep_deg`` away from those before it with the same thumb sign (fallbacks
    for when the best one turns out out of the arm's reach)."""
    u0 = np.asarray(u_base_axis, dtype=float)
    p = np.asarray(p_base_grasp_m, dtype=float)
    r = np.array([p[0], p[1], 0.0])
    r = r / max(np.linalg.norm(r), 1e-9)
    a, b, c, d, e = weights
    t = np.cross([0.0, 0.0, 1.0], r)
    cands = []
    for sgn in (1.0, -1.0):
        u = sgn * u0
        e1 = np.cross(u, [0.0, 0.0, 1.0]) if abs(u[2]) < 0.9 else np.cross(u, [1.0, 0.0, 0.0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(u, e1)
        ang = np.linspace(0.0, 2 * np.pi, int(n_angles), endpoint=False)
        N = np.cos(ang)[:, None] * e1 + np.sin(ang)[:, None] * e2
        F = np.cross(N, u)
        score = a * (N @ r) - b * F[:, 2] + c * (F @ r) + d * sgn - e * (F @ t) ** 2
        cands += [(float(score[i]), sgn, N[i] / np.linalg.norm(N[i]), u) for i in range(len(N))]
    cands.sort(key=lambda x: -x[0])  # stable: ties keep the first thumb sign, lowest angle
    cos_sep = float(np.cos(np.radians(min_sep_deg)))
    picked: list[tuple[float, np.ndarray, np.ndarray]] = []
    for _, sgn, n, u in cands:
        if all(s != sgn or float(n @ m) < cos_sep for s, m, _ in picked):
            picked.append((sgn, n, u))
            if len(picked) >= k:
                break
    return [(n, u) for _, n, u in picked]


def grasp_goal(est: ObjectEstimate, press_m: float = 0.004, mode: str = "side",
               obj_extent_m: tuple[float, float] | None = None, shift_m: float = 0.0
               ) -> ReachGoal:
    """The reach goal of an estimate: grip point on the near surface, thumb on the axis
    (``mode``: ``side``, :func:`approach_direction`, or ``front``, :func:`front_approach`);
    ``obj_extent_m``: (towards the top, towards the hand) extent of the object's axis from
    the grasp point [m], a capsule the arm links keep off (``None``: none); ``shift_m``: the
    grasp point moved this far [m] along the axis away from the human's hand."""
    return grasp_goals(est, press_m, mode, obj_extent_m, shift_m, k=1)[0]


def grasp_goals(est: ObjectEstimate, press_m: float = 0.004, mode: str = "side",
                obj_extent_m: tuple[float, float] | None = None, shift_m: float = 0.0,
                k: int = 6, finger_shift_m: float = 0.0) -> list[ReachGoal]:
    """:func:`grasp_goal` and, for ``mode="front"``, up to ``k - 1`` fallbacks with other hand
    rolls (:func:`front_approaches`), best first; ``finger_shift_m``: the grip point's goal
    moved this far [m] along the fingers (``n x u``), i.e. the object held that much nearer
    the fingertips."""
    u_est = np.asarray(est.u_base_axis, dtype=float)
    g0 = np.asarray(est.p_base_grasp_m, dtype=float) + shift_m * u_est
    if mode == "front":
        axes = front_approaches(g0, u_est, k=k)
    else:
        axes = [(approach_direction(g0, u_est), u_est)]
    seg = None
    if obj_extent_m is not None:
        g = np.asarray(est.p_base_grasp_m, dtype=float)
        seg = np.array([g + obj_extent_m[0] * u_est, g - obj_extent_m[1] * u_est])
    return [ReachGoal(g0 - n * (est.radius_m - press_m) - finger_shift_m * np.cross(n, u), u, n,
                      est.p_base_hand_m, seg, float(est.radius_m)) for n, u in axes]


def pre_grasp_point(goal: ReachGoal, pre_m: float) -> np.ndarray:
    """The pre-grasp point ``pre_m`` [m] back from the goal along the approach direction."""
    return goal.p_base_grip_m - pre_m * goal.n_base_approach


def reach_distance_m(p_base_m: np.ndarray, shoulder_z_m: float = 0.1519) -> float:
    """Distance [m] of a point from the UR3's shoulder (a quick reachability test)."""
    p = np.asarray(p_base_m, dtype=float)
    return float(np.linalg.norm(p - np.array([0.0, 0.0, shoulder_z_m])))
