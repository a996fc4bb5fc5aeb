"""The seeded presentation of one human-to-robot episode (the original spawn region).

Azimuth 17/12 pi <= phi <= 19/12 pi in x-y, elevation 0 <= theta <= pi/6 in x-z, distance
``rho`` from the UR3's base; the object rolled by ``tilt_deg`` about the robot-to-object
direction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fsm_handover.frames import make_T, rot_x
from fsm_handover.scenarios.h2r.schema import HumanToRobotScenario


@dataclass(frozen=True)
class Presentation:
    """A sampled presentation: object, angles [rad], distance [m], tilt [deg], pose."""

    object_name: str
    phi_rad: float
    theta_rad: float
    rho_m: float
    tilt_deg: float
    T_base_obj: np.ndarray


def presentation_pose(phi_rad: float, theta_rad: float, rho_m: float, tilt_rad: float,
                      origin_z_m: float = 0.0) -> np.ndarray:
    """``T_base_obj`` at azimuth ``phi`` / elevation ``theta`` / distance ``rho`` from the base,
    object x towards the robot (horizontal), z up, then rolled by ``tilt`` about x."""
    c = math.cos(theta_rad)
    p = np.array([rho_m * c * math.cos(phi_rad), rho_m * c * math.sin(phi_rad),
                  origin_z_m + rho_m * math.sin(theta_rad)])
    x = -np.array([p[0], p[1], 0.0])
    x /= np.linalg.norm(x)
    z = np.array([0.0, 0.0, 1.0])
    R = np.column_stack([x, np.cross(z, x), z]) @ rot_x(tilt_rad)
    return make_T(R, p)


def sample_presentation(sc: HumanToRobotScenario, seed: int) -> Presentation:
    """The seeded presentation of one episode."""
    rng = np.random.default_rng([int(seed), 6])
    s = sc.spawn
    obj = sc.object if sc.object != "random" else ("bottle", "banana")[int(rng.integers(2))]
    phi = math.radians(rng.uniform(*s.phi_deg))
    theta = math.radians(rng.uniform(*s.theta_deg))
    rho = float(rng.uniform(*s.rho_m))
    tilt = float(rng.uniform(0.0, 90.0)) if sc.tilt_mode == "random" else float(sc.tilt_deg)
    T = presentation_pose(phi, theta, rho, math.radians(tilt), s.origin_z_m)
    return Presentation(obj, phi, theta, rho, tilt, T)
