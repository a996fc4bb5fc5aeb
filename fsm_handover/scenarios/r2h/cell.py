"""Robot-to-human scenario -> simulated cell: the seeded draw and the backend's config.

What is random (from the episode seed alone): the box pose and the shaft in it (as in the
shaft cell, :func:`~fsm_handover.scenarios.shaft_r2r.cell.draw_episode`), where the
person's hand comes to (uniform in ``human.region``), when it starts, and its force
profile (peak, ramp; the weak first pull, the sideways angle and its side, the hesitation,
each from its range). The giver is told none of it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fsm_handover.reality import world_draw
from fsm_handover.scenarios.r2h.schema import RobotToHumanScenario
from fsm_handover.scenarios.shaft_r2r.cell import (
    BOX_INNER_SIZE_M,
    GIVER_CAMERA_MOUNT,
    MARKER_RPY_IN_HAND_RAD,
    MARKER_XYZ_IN_HAND_M,
    EpisodeDraw,
    _robot,
    draw_episode,
)
from fsm_handover.sim_backends.taking_human import TakerConfig, hand_frame


@dataclass(frozen=True)
class R2HDraw:
    """The random draw of one episode (the simulator's truth of the set-up)."""

    scene: EpisodeDraw
    p_world_place_m: tuple[float, float, float]
    taker: TakerConfig


def _u(rng: np.random.Generator, lo_hi: tuple[float, float]) -> float:
    lo, hi = lo_hi
    return float(rng.uniform(lo, hi)) if hi > lo else float(lo)


def region_box_m(region) -> tuple[np.ndarray, np.ndarray]:
    """The low and high corners [m] (world) of the box the person's hand point is drawn in:
    the region's, or the half of it that ``region.part`` names."""
    a, b = np.array(region.xyz_min_m, dtype=float), np.array(region.xyz_max_m, dtype=float)
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    if region.part != "all":
        axis, half = "xyz".index(region.part[0]), region.part[2:]
        mid = 0.5 * (lo[axis] + hi[axis])
        if half == "low":
            hi[axis] = mid
        else:
            lo[axis] = mid
    return lo, hi


def draw_r2h(sc: RobotToHumanScenario, seed: int) -> R2HDraw:
    """The scene, the person's place and its behaviour's parameters from ``seed``."""
    scene = draw_episode(sc, seed)
    rng = np.random.default_rng([seed, 15])
    h = sc.human
    lo, hi = region_box_m(h.region)
    place = tuple(float(v) for v in rng.uniform(lo, hi))
    side = 1.0 if rng.random() < 0.5 else -1.0
    taker = TakerConfig(
        behaviour=h.behaviour,
        start_delay_s=_u(rng, h.start_delay_s),
        pull_peak_N=_u(rng, h.pull_peak_N),
        pull_ramp_s=_u(rng, h.pull_ramp_s),
        weak_pull_N=_u(rng, h.weak_pull_N),
        weak_s=h.weak_s,
        pull_angle_deg=side * _u(rng, h.sideways_deg) if h.behaviour == "sideways" else 0.0,
        hesitate_s=_u(rng, h.hesitate_s),
        grip_force_N=h.grip_force_N,
        arm_damping_Nspm=h.arm_damping_Nspm,
        tremor_amplitude_m=h.tremor_amplitude_m,
    )
    return R2HDraw(scene, place, taker)


def T_world_place(sc: RobotToHumanScenario, draw: R2HDraw) -> np.ndarray:
    """The person's hand frame at its place: x towards the giver's base, z up."""
    p = np.array(draw.p_world_place_m)
    base = np.array(sc.robots.giver.base.xyz_m, dtype=float)
    return hand_frame(p, base - p)


def cell_config(sc: RobotToHumanScenario, draw: R2HDraw) -> object:
    """The backend's :class:`CellConfig` (one arm: no receiver)."""
    from fsm_handover.sim_backends.cell_config import CellConfig

    d = draw.scene
    return CellConfig(
        dt_s=sc.backend.dt_s,
        gui=sc.backend.gui,
        shaft_sleeping=sc.backend.shaft_sleeping,
        giver=_robot(sc.robots.giver, "D435", d.seed * 2 + 1, GIVER_CAMERA_MOUNT),
        receiver=None,
        box_xy_m=d.box_xy_m,
        box_inner_size_m=BOX_INNER_SIZE_M,
        box_yaw_rad=d.box_yaw_rad,
        shaft_type=d.shaft_type,
        shaft_xy_yaw_in_box=d.shaft_xy_yaw_in_box,
        marker_xyz_in_hand_m=MARKER_XYZ_IN_HAND_M,
        marker_rpy_in_hand_rad=MARKER_RPY_IN_HAND_RAD,
        reality=world_draw(sc.reality, d.seed),
    )


def region_centre_base_m(sc: RobotToHumanScenario) -> np.ndarray:
    """The centre of the person's region in the giver's base frame [m] (what the giver is
    told: where people come to the cell)."""
    from fsm_handover.frames import inv_T, pose_from_xyz_rpy

    g = sc.robots.giver.base
    T_wb = pose_from_xyz_rpy(g.xyz_m, np.radians(g.rpy_deg))
    c = 0.5 * (np.array(sc.human.region.xyz_min_m) + np.array(sc.human.region.xyz_max_m))
    return (inv_T(T_wb) @ np.array([*c, 1.0]))[:3]


__all__ = ["R2HDraw", "T_world_place", "cell_config", "draw_r2h", "region_box_m",
           "region_centre_base_m"]
