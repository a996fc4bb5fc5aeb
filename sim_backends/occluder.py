"""A visual-only plate in a pybullet cell (fault injection: something hides a marker)."""

from __future__ import annotations

from collections.abc import Sequence

import pybullet as p


def add_visual_plate(client_id: int, center_world_m: Sequence[float],
                     half_extents_m: Sequence[float] = (0.15, 0.15, 0.003),
                     rgba: Sequence[float] = (0.3, 0.3, 0.3, 1.0)) -> int:
    """Add a static box that is seen by the cameras and collides with nothing.

    ``center_world_m``: its centre in the world [m]; ``half_extents_m``: half sizes [m].
    Returns the pybullet body id.
    """
    vis = p.createVisualShape(p.GEOM_BOX, halfExtents=list(half_extents_m),
                              rgbaColor=list(rgba), physicsClientId=client_id)
    return p.createMultiBody(baseMass=0.0, baseVisualShapeIndex=vis,
                             basePosition=list(center_world_m), physicsClientId=client_id)
