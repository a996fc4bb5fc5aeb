"""Moved: the reach QP is :mod:`fsm_handover.controllers.reach_qp` (on the controllers' one
QP core). This re-export stays until ``states/h2r/geometry.py`` imports from there."""

from fsm_handover.controllers.reach_qp import (
    DEFAULT_ARM_POINTS,
    DEFAULT_AVOID_POINTS,
    ReachGoal,
    ReachOutput,
    ReachQP,
    axis_error_rad,
)

__all__ = [
    "DEFAULT_ARM_POINTS",
    "DEFAULT_AVOID_POINTS",
    "ReachGoal",
    "ReachOutput",
    "ReachQP",
    "axis_error_rad",
]
