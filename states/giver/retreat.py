"""Retreat: move the open hand up and back, away from the shaft."""

from __future__ import annotations

from typing import Any

import numpy as np

from fsm_handover.states.motion import MoveTo, current_pose

RETREAT_BACK_M = 0.12
RETREAT_DOWN_M = 0.05


def retreat_pose(ctx: Any) -> np.ndarray:
    """Back along -z_e (the open fingers slide off the shaft sideways), then a little down."""
    T = current_pose(ctx)
    T[:3, 3] += -T[:3, 2] * RETREAT_BACK_M - np.array([0.0, 0.0, RETREAT_DOWN_M])
    return T


class Retreat(MoveTo):
    """Rigid retreat after the release; ``arrived`` when clear."""

    def __init__(self, name: str = "retreat", **kw: Any) -> None:
        super().__init__(name, retreat_pose, speed_mps=0.15, tol_m=0.01, tol_rad=0.05,
                         timeout_s=10.0, **kw)
