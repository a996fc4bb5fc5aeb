"""Perception plugins: detectors, grasp estimation, DLT calibration, ArUco tracking, mAP.

Importing this package registers the detector plugins ``"dnn"`` and ``"oracle"``.
OpenCV and PyYAML are imported only when a function that needs them runs, so importing
the package stays cheap.
"""

from .average_precision import (
    ApResult,
    MapResult,
    average_precision,
    mean_average_precision,
    voc_ap,
)
from .calibration_target import (
    CalibrationTarget,
    TargetPoints,
    detect_target_points,
)
from .camera_calibration import (
    CameraCalibration,
    camera_pose_from_target,
    load_calibration,
    save_calibration,
)
from .detection import (
    CLASSES,
    SHAFT_CLASSES,
    Detection,
    Detector,
    box_iou,
    box_ious,
)
from .dlt_calibration import (
    CalibrationError,
    DltResult,
    calibrate_dlt,
    decompose_projection,
    estimate_projection_dlt,
    reprojection_errors,
)
from .dnn_detector import DnnDetector, LetterboxInfo, decode_yolo, letterbox
from .grasp_estimator import (
    GraspEstimate,
    GraspEstimationError,
    GraspEstimator,
    ShaftImageEstimate,
)
from .marker_tracker import MarkerEstimate, MarkerTracker
from .oracle_detector import OracleDetector
from .stability_monitor import StabilityMonitor

__all__ = [
    "CLASSES",
    "SHAFT_CLASSES",
    "ApResult",
    "CalibrationError",
    "CalibrationTarget",
    "CameraCalibration",
    "Detection",
    "Detector",
    "DltResult",
    "DnnDetector",
    "GraspEstimate",
    "GraspEstimationError",
    "GraspEstimator",
    "LetterboxInfo",
    "MapResult",
    "MarkerEstimate",
    "MarkerTracker",
    "OracleDetector",
    "ShaftImageEstimate",
    "StabilityMonitor",
    "TargetPoints",
    "average_precision",
    "box_iou",
    "box_ious",
    "calibrate_dlt",
    "camera_pose_from_target",
    "decode_yolo",
    "decompose_projection",
    "detect_target_points",
    "estimate_projection_dlt",
    "letterbox",
    "load_calibration",
    "mean_average_precision",
    "reprojection_errors",
    "save_calibration",
    "voc_ap",
]
