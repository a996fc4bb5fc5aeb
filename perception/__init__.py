"""Perception plugins: detectors, grasp estimation, DLT calibration, ArUco tracking, mAP.

Importing this package registers the detector plugins ``"color"`` (the default: HSV
segmentation, no learned weights), ``"dnn"``, ``"oracle"`` and ``"h2r_color"`` (the
human-to-robot receiver's object colour detector, :class:`ObjectColorDetector`; its
:class:`ObjectTracker` turns a box and an RGB-D frame into an :class:`ObjectEstimate`).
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
from .calibration_scene import (
    CalibrationResult,
    add_calibration_target,
    calibrate_giver_camera,
    default_target,
    detect_target_points_precise,
    load_camera_model,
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
from .color_detector import ColorDetector, ShaftFinding, ShaftHypothesis, shaft_ratios_from_specs
from .dataset import (
    LabeledImage,
    SceneGenerator,
    SceneOptions,
    SceneSample,
    augment,
    generate_dataset,
    load_split,
    read_voc,
    read_yolo,
    voc_xml,
    yolo_lines,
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
from .dnn_detector import DnnDetector, LetterboxInfo, decode_yolo, learned_detector, letterbox
from .evaluation import (
    DetectorEvaluation,
    GraspEvaluation,
    GraspTrial,
    MarkerEvaluation,
    evaluate_detector,
    evaluate_grasps,
    evaluate_marker,
    format_table,
    make_detector,
)
from .frcnn_onnx import OnnxFasterRcnnDetector
from .grasp_estimator import (
    GraspEstimate,
    GraspEstimationError,
    GraspEstimator,
    ShaftImageEstimate,
)
from .grasp_pipeline import (
    FindingGraspEstimator,
    GiverGraspPipeline,
    giver_grasp_estimator,
    grasp_candidates,
    grasp_ratios_from_specs,
)
from .marker_tracker import MarkerEstimate, MarkerTracker
from .object_color_detector import ColorModel, ObjectColorDetector
from .object_tracker import ClassModel, ObjectEstimate, ObjectTracker
from .oracle_detector import OracleDetector
from .stability_monitor import StabilityMonitor
from .stillness_monitor import StillnessMonitor

__all__ = [
    "CLASSES",
    "OnnxFasterRcnnDetector",
    "learned_detector",
    "SHAFT_CLASSES",
    "ApResult",
    "CalibrationError",
    "CalibrationResult",
    "CalibrationTarget",
    "CameraCalibration",
    "ClassModel",
    "ColorDetector",
    "ColorModel",
    "Detection",
    "Detector",
    "DetectorEvaluation",
    "DltResult",
    "DnnDetector",
    "FindingGraspEstimator",
    "GiverGraspPipeline",
    "GraspEstimate",
    "GraspEstimationError",
    "GraspEstimator",
    "GraspEvaluation",
    "GraspTrial",
    "LabeledImage",
    "LetterboxInfo",
    "MapResult",
    "MarkerEstimate",
    "MarkerEvaluation",
    "MarkerTracker",
    "ObjectColorDetector",
    "ObjectEstimate",
    "ObjectTracker",
    "OracleDetector",
    "SceneGenerator",
    "SceneOptions",
    "SceneSample",
    "ShaftFinding",
    "ShaftHypothesis",
    "ShaftImageEstimate",
    "StabilityMonitor",
    "StillnessMonitor",
    "TargetPoints",
    "add_calibration_target",
    "augment",
    "average_precision",
    "box_iou",
    "box_ious",
    "calibrate_dlt",
    "calibrate_giver_camera",
    "camera_pose_from_target",
    "decode_yolo",
    "decompose_projection",
    "default_target",
    "detect_target_points",
    "detect_target_points_precise",
    "estimate_projection_dlt",
    "evaluate_detector",
    "evaluate_grasps",
    "evaluate_marker",
    "format_table",
    "generate_dataset",
    "giver_grasp_estimator",
    "grasp_candidates",
    "grasp_ratios_from_specs",
    "letterbox",
    "load_calibration",
    "load_camera_model",
    "load_split",
    "make_detector",
    "mean_average_precision",
    "read_voc",
    "read_yolo",
    "reprojection_errors",
    "save_calibration",
    "shaft_ratios_from_specs",
    "voc_ap",
    "voc_xml",
    "yolo_lines",
]
