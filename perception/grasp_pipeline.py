"""The giver's grasp pipeline: detector findings + :class:`GraspEstimator`, assets' geometry.

:class:`GraspEstimator` pairs bearings with a shaft by box overlap and tells the
cogwheel end by the δ rule on the boxes. On the rendered views both can fail: two shafts
whose boxes overlap can lend each other a bearing, and under perspective (a tilted
camera makes the near end larger) the δ gaps of a diagonal shaft can come out equal or
swapped (measured: 86 % correct ends on 69 shafts). The colour detector knows more: each
:class:`~.color_detector.ShaftFinding` carries the shaft's own two bearings in order
(plain end first, from the cogwheel's green, else the collar mark, else the overhang).
:class:`FindingGraspEstimator` uses that order and otherwise runs the estimator's own
axis, grasp-ratio and depth/back-projection steps unchanged.

:func:`giver_grasp_estimator` sets the estimator up for the assets: grasp ratios from
``ShaftSpec.giver_grasp_s_m`` (CSE 0.5, CSI 0.7) and the mean body / bearing radii.
:class:`GiverGraspPipeline` is what the giver's state calls on a frame.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ._validate import frozen_array
from .color_detector import ShaftFinding
from .detection import SHAFT_CLASSES, Detection, Detector
from .grasp_estimator import (
    GraspEstimate,
    GraspEstimationError,
    GraspEstimator,
    ShaftImageEstimate,
    axis_span_and_gaps,
)


def grasp_ratios_from_specs() -> dict[str, float]:
    """Per shaft class, where ``ShaftSpec.giver_grasp_s_m`` lies between the plain-end (0)
    and the cogwheel-end (1) bearing: CSE 0.5 (midway), CSI 0.7 (nearer the cogwheel)."""
    from fsm_handover.sim_backends.assets import SHAFT_SPECS

    out = {}
    for name, spec in SHAFT_SPECS.items():
        b0, b1 = spec.bearing_s_m
        out[name] = float((spec.giver_grasp_s_m - b0) / (b1 - b0))
    return out


class FindingGraspEstimator(GraspEstimator):
    """A :class:`GraspEstimator` that can take a shaft's bearings and end from a finding.

    :meth:`estimate_finding` builds the image-plane estimate from the finding's ordered
    bearings (the δ gaps are still reported) and then runs :meth:`estimate`'s depth and
    back-projection steps. Everything else behaves as the base class.
    """

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._preset: ShaftImageEstimate | None = None

    def image_from_finding(self, finding: ShaftFinding) -> ShaftImageEstimate:
        """Image-plane estimate with the finding's order (plain bearing first)."""
        shaft = finding.shaft
        if shaft.class_name not in self.grasp_ratio:
            raise GraspEstimationError(
                "no_shaft",
                f"no grasp_ratio for class '{shaft.class_name}'; known: {sorted(self.grasp_ratio)}",
            )
        c = np.array([finding.bearings[0].center_px, finding.bearings[1].center_px])
        d = c[1] - c[0]
        n = float(np.linalg.norm(d))
        if n < self.min_bearing_sep_px:
            raise GraspEstimationError(
                "no_bearings",
                f"the two bearings are {n:.1f} px apart (< {self.min_bearing_sep_px})",
            )
        u = d / n
        mid, span, delta = axis_span_and_gaps(shaft.box_xyxy_px, c, u)
        p = c[0] + self.grasp_ratio[shaft.class_name] * d
        return ShaftImageEstimate(
            shaft=shaft,
            bearings=finding.bearings,
            rb_centers_px=frozen_array(c, (2, 2), "rb_centers_px"),
            ends_px=frozen_array(
                np.array([mid + span[0] * u, mid + span[1] * u]), (2, 2), "ends_px"
            ),
            delta_px=frozen_array(delta, (2,), "delta_px"),
            p_img_grasp_px=frozen_array(p, (2,), "p_img_grasp_px"),
            axis_img=frozen_array(u, (2,), "axis_img"),
            angle_img_rad=float(math.atan2(u[1], u[0]) % (2 * math.pi)),
        )

    def estimate_image(
        self, detections: Sequence[Detection], class_name: str | None = None
    ) -> ShaftImageEstimate:
        """The preset image estimate inside :meth:`estimate_finding`, else the base class's."""
        if self._preset is not None:
            return self._preset
        return super().estimate_image(detections, class_name)

    def estimate_finding(
        self,
        finding: ShaftFinding,
        depth_m: np.ndarray,
        K: np.ndarray,
        T_base_cam: np.ndarray,
        *,
        t_s: float = 0.0,
    ) -> GraspEstimate:
        """:meth:`estimate` for one finding (its bearings and cogwheel end)."""
        self._preset = self.image_from_finding(finding)
        try:
            return self.estimate(
                [finding.shaft, *finding.bearings],
                depth_m,
                K,
                T_base_cam,
                t_s=t_s,
                class_name=finding.shaft.class_name,
            )
        finally:
            self._preset = None


def giver_grasp_estimator(**kwargs) -> FindingGraspEstimator:
    """A :class:`FindingGraspEstimator` matching the assets: grasp ratios from the specs
    (CSE 0.5, CSI 0.7), surface-to-axis offsets the mean body and bearing radii of the two
    shafts (each within 1 mm of either shaft's); ``kwargs`` override."""
    from fsm_handover.sim_backends.assets import SHAFT_SPECS

    specs = list(SHAFT_SPECS.values())
    kw: dict[str, object] = {
        "grasp_ratio": grasp_ratios_from_specs(),
        "shaft_radius_m": float(np.mean([s.radius_m for s in specs])),
        "bearing_radius_m": float(np.mean([s.bearing_radius_m for s in specs])),
    }
    kw.update(kwargs)
    return FindingGraspEstimator(**kw)  # type: ignore[arg-type]


class GiverGraspPipeline:
    """Frame → grasp: the detector's best shaft, its bearings and the 3D grasp.

    ``detector``: any :class:`Detector` (default: the ``"color"`` plugin); with
    ``detect_shafts`` (the colour detector) its findings are used, otherwise the
    detections go to the estimator's own pairing and δ rule. ``estimator``: default
    :func:`giver_grasp_estimator`. ``camera_model``: ``(K, T_hand_cam)`` from a
    calibration file (:func:`~.calibration_scene.load_camera_model`) used instead of the
    frame's ``K`` and ``T_base_cam``; then :meth:`estimate` needs ``T_base_hand``.
    """

    def __init__(
        self,
        detector: Detector | None = None,
        estimator: GraspEstimator | None = None,
        camera_model: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> None:
        if detector is None:
            from .color_detector import ColorDetector

            detector = ColorDetector()
        self.detector = detector
        self.estimator = estimator if estimator is not None else giver_grasp_estimator()
        self.camera_model = camera_model
        self._ready = False

    def setup(self) -> None:
        """Set the detector up (once)."""
        self.detector.setup()
        self._ready = True

    def candidates(
        self, rgb: np.ndarray
    ) -> list[tuple[Detection, ShaftFinding | None, list[Detection]]]:
        """``(shaft detection, finding or None, RB detections)`` per detected shaft, best first."""
        if not self._ready:
            self.setup()
        return grasp_candidates(self.detector, rgb)

    def camera(self, frame, T_base_hand: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """``(K, T_base_cam)``: the calibrated model (with ``T_base_hand``) or the frame's."""
        if self.camera_model is None:
            return np.asarray(frame.K), np.asarray(frame.T_base_cam)
        if T_base_hand is None:
            raise GraspEstimationError("no_shaft", "a calibrated camera model needs T_base_hand")
        return np.asarray(self.camera_model[0]), np.asarray(T_base_hand) @ np.asarray(
            self.camera_model[1]
        )

    def estimate(
        self, frame, T_base_hand: np.ndarray | None = None, class_name: str | None = None
    ) -> GraspEstimate:
        """The grasp of the best-scored shaft (of ``class_name`` if given) in an ``RGBDFrame``.

        Raises :class:`GraspEstimationError` (``reason`` names the fault) if none works.
        """
        K, T = self.camera(frame, T_base_hand)
        cands = [c for c in self.candidates(frame.rgb) if class_name in (None, c[0].class_name)]
        if not cands:
            raise GraspEstimationError("no_shaft", f"no shaft detected (class filter {class_name})")
        last: GraspEstimationError | None = None
        for shaft, finding, rbs in cands:
            try:
                return estimate_candidate(
                    self.estimator, shaft, finding, rbs, frame.depth_m, K, T, t_s=frame.t_s
                )
            except GraspEstimationError as exc:
                last = exc
        raise last if last is not None else GraspEstimationError("no_shaft", "no candidate")


def grasp_candidates(
    detector: Detector, rgb: np.ndarray
) -> list[tuple[Detection, ShaftFinding | None, list[Detection]]]:
    """``(shaft detection, finding or None, RB detections)`` per detected shaft, best first."""
    if hasattr(detector, "detect_shafts"):
        findings = detector.detect_shafts(rgb)  # type: ignore[attr-defined]
        rbs = [d for f in findings for d in f.bearings]
        return [(f.shaft, f, rbs) for f in findings]
    dets = detector.detect(rgb)
    rbs = [d for d in dets if d.class_name == "RB"]
    shafts = sorted((d for d in dets if d.class_name in SHAFT_CLASSES), key=lambda d: -d.score)
    return [(s, None, rbs) for s in shafts]


def estimate_candidate(
    estimator: GraspEstimator,
    shaft: Detection,
    finding: ShaftFinding | None,
    rbs: Sequence[Detection],
    depth_m: np.ndarray,
    K: np.ndarray,
    T_base_cam: np.ndarray,
    *,
    t_s: float = 0.0,
) -> GraspEstimate:
    """One candidate's grasp: from its finding if the estimator can use one, else from the
    detections (the estimator's pairing and δ rule)."""
    if finding is not None and isinstance(estimator, FindingGraspEstimator):
        return estimator.estimate_finding(finding, depth_m, K, T_base_cam, t_s=t_s)
    return estimator.estimate([shaft, *rbs], depth_m, K, T_base_cam, t_s=t_s)
