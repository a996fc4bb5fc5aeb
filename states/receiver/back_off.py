"""BackOff: the receiver's safe retreat of its empty hand after a failed approach."""

from __future__ import annotations

from typing import Any

import numpy as np

from fsm_handover.states.motion import MoveTo, current_pose


def back_off_pose(ctx: Any) -> np.ndarray:
    """Back along -z_e by 0.10 m (after a failed approach), orientation kept."""
    T = current_pose(ctx)
    T[:3, 3] -= T[:3, 2] * 0.10
    return T


class BackOff(MoveTo):
    """Safe retreat of the empty hand after a failed approach or grasp."""

    def __init__(self, name: str = "back_off", **kw: Any) -> None:
        super().__init__(name, back_off_pose, speed_mps=0.1, tol_m=0.01, tol_rad=0.05,
                         timeout_s=10.0, **kw)
