"""Align (composite): orient x_e, y_e to the marker frame, then put z_e on the shaft axis.

From the stable marker pose and the known marker-to-TCP offset of the giver's hand, the
shaft axis is the giver's x_hand through its TCP; the shaft's free (cogwheel) end points
along -x_hand (the marker's normal), toward the receiver. The receiver's approach axis z_e
is set along +x_hand (toward the giver), its fingers close along the marker's x axis, and
the start point is ``handover.approach_standoff_m`` from the giver's TCP along the axis.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from fsm_handover.machine import CompositeState, StateMachine
from fsm_handover.states.motion import MoveTo, current_pose, frame_from_axes


def shaft_axis(ctx: Any) -> tuple[np.ndarray, np.ndarray]:
    """``(p_base_tcp_giver_m, d_base)``: a point on the shaft axis and its direction toward
    the receiver, in the receiver's base frame."""
    T = ctx.blackboard["T_base_marker"] @ ctx.knowledge.T_marker_tcp
    return T[:3, 3].copy(), -T[:3, 0]


def approach_frame(ctx: Any, p_m: np.ndarray) -> np.ndarray:
    """Receiver TCP pose at ``p_m``: z_e along the axis toward the giver, y_e (the closing
    direction) along the marker's x axis."""
    _, d = shaft_axis(ctx)
    z = -d
    y = ctx.blackboard["T_base_marker"][:3, 0]
    return frame_from_axes(p_m, np.cross(y, z), z)


def start_point(ctx: Any) -> np.ndarray:
    p, d = shaft_axis(ctx)
    return p + d * ctx.cfg.handover.approach_standoff_m


def make_align(name: str = "align") -> CompositeState:
    """Orient in place, then move onto the axis at the approach start."""
    states = [
        MoveTo("orient", lambda c: approach_frame(c, current_pose(c)[:3, 3]), speed_mps=0.2,
               w_max_radps=1.2, timeout_s=10.0),
        MoveTo("onto_axis", lambda c: approach_frame(c, start_point(c)), speed_mps=0.2,
               tol_m=0.002, timeout_s=10.0),
    ]
    table = {("orient", "arrived"): "onto_axis", ("onto_axis", "arrived"): "aligned"}
    inner = StateMachine(states, table, initial="orient", final=("aligned",), name=name,
                         nested=True)
    return CompositeState(name, inner)
