"""Moved to :mod:`fsm_handover.perception`: the human-to-robot colour detector
(:mod:`~fsm_handover.perception.object_color_detector`, class ``ObjectColorDetector``, plugin
``"h2r_color"``), the object tracker (:mod:`~fsm_handover.perception.object_tracker`) and the
stillness monitor (:mod:`~fsm_handover.perception.stillness_monitor`).

This module only re-exports them for the importers that have not switched yet; delete it
once nothing imports ``fsm_handover.states.h2r.tracker``.
"""

from __future__ import annotations

from fsm_handover.perception.object_color_detector import (
    CLASS_COLORS,
    SKIN,
    ColorModel,
    ObjectColorDetector,
)
from fsm_handover.perception.object_tracker import (
    CLASS_MODELS,
    ClassModel,
    ObjectEstimate,
    ObjectTracker,
    backproject,
)
from fsm_handover.perception.stillness_monitor import StillnessMonitor

__all__ = [
    "CLASS_COLORS",
    "CLASS_MODELS",
    "SKIN",
    "ClassModel",
    "ColorModel",
    "ObjectColorDetector",
    "ObjectEstimate",
    "ObjectTracker",
    "StillnessMonitor",
    "backproject",
]
