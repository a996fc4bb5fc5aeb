"""Evaluation of the perception pipeline: detector mAP, grasp points, marker poses.

- :func:`evaluate_detector` runs a detector over labelled images and reports VOC AP@0.5
  per class, the mAP and the median time per image; :func:`format_table` lays it out
  like Table I of the robot-to-robot paper, with the paper's YOLOv4 and Faster R-CNN rows.
- :func:`evaluate_grasps` runs detector + :class:`GraspEstimator` on rendered giver
  views (:class:`~.dataset.SceneSample`: depth, ``K``, ``T_base_cam``) and compares the
  3D grasp point with the truth (``ShaftSpec.giver_grasp_s_m`` on the true shaft pose)
  and the cogwheel end with the shaft's true axis; optionally with a calibrated camera
  model ``(K, T_hand_cam)`` instead of the renderer's.
- :func:`evaluate_marker` renders the receiver's view of the giver's ArUco marker at
  0.4-1.0 m and reports the position error of :class:`MarkerTracker`.

Timings use the wall clock (``time.perf_counter``): they measure the computer, not the
simulation.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from fsm_handover.errors import ConfigError, FsmHandoverError
from fsm_handover.frames import inv_T, make_T, rot_x, rot_y, rot_z

from .average_precision import ApResult, mean_average_precision
from .detection import CLASSES, SHAFT_CLASSES, Detection, Detector, box_iou
from .grasp_estimator import GraspEstimationError, GraspEstimator

PAPER_ROWS: tuple[tuple[str, dict[str, float], float, str], ...] = (
    ("YOLOv4 (paper)", {"CSE": 0.952, "CSI": 0.966, "RB": 1.000}, 44.0, "GPU"),
    ("Faster R-CNN (paper)", {"CSE": 0.928, "CSI": 0.855, "RB": 1.000}, 58.0, "GPU"),
)
"""Table I of the paper: AP per class, time per image [ms] and where it ran."""

PAPER_MAP = {"YOLOv4 (paper)": 0.973, "Faster R-CNN (paper)": 0.914}


# ---------------------------------------------------------------------------------- detector


def make_detector(name: str, **kwargs) -> Detector:
    """The detector plugin ``name`` built with ``kwargs`` and set up.

    Unknown names raise :class:`~fsm_handover.errors.PluginError` listing the known ones.
    """
    from fsm_handover import plugins

    cls = plugins.get("detector", name)
    try:
        det = cls(**kwargs)
    except TypeError as exc:
        raise ConfigError(
            f"detector '{name}' cannot be built with {sorted(kwargs)}: {exc}"
        ) from exc
    det.setup()
    return det


@dataclass(frozen=True, eq=False)
class DetectorEvaluation:
    """Detector quality over a set of images.

    ``ap``: AP@``iou_threshold`` per class; ``map50``: their mean; ``ms_per_image``:
    median detection time [ms]; ``images``: how many; ``per_class``: the full AP records.
    """

    ap: dict[str, float]
    map50: float
    ms_per_image: float
    images: int
    per_class: dict[str, ApResult] = field(repr=False)
    iou_threshold: float = 0.5

    def to_json(self) -> dict[str, object]:
        """``{"ap": {...}, "map50", "ms_per_image", "images"}`` (JSON-friendly)."""

        def r(v: float) -> float | None:
            return None if math.isnan(v) else round(float(v), 4)

        return {
            "ap": {k: r(v) for k, v in self.ap.items()},
            "map50": r(self.map50),
            "ms_per_image": round(float(self.ms_per_image), 3),
            "images": int(self.images),
        }


def evaluate_detector(
    detector: Detector,
    images: Iterable[tuple[np.ndarray, Sequence[Detection]]],
    *,
    iou_threshold: float = 0.5,
    classes: Sequence[str] = CLASSES,
    on_image: Callable[[int], None] | None = None,
) -> DetectorEvaluation:
    """AP per class, mAP and median ms per image of ``detector`` over ``(rgb, truths)``.

    ``on_image(i)`` is called after each image (e.g. a progress bar).
    """
    dets: list[list[Detection]] = []
    truths: list[list[Detection]] = []
    times = []
    for i, (rgb, truth) in enumerate(images):
        t0 = time.perf_counter()
        out = detector.detect(rgb)
        times.append(time.perf_counter() - t0)
        dets.append([d for d in out if d.class_name in classes])
        truths.append([t for t in truth if t.class_name in classes])
        if on_image is not None:
            on_image(i)
    if not dets:
        raise FsmHandoverError("no images to evaluate")
    res = mean_average_precision(dets, truths, classes, iou_threshold)
    return DetectorEvaluation(
        ap=res.ap,
        map50=res.map,
        ms_per_image=1000.0 * float(np.median(times)),
        images=len(dets),
        per_class=res.per_class,
        iou_threshold=iou_threshold,
    )


def format_table(ev: DetectorEvaluation, name: str = "color (ours)", where: str = "CPU") -> str:
    """Table I of the paper with our row: CSE, CSI, RB, mAP@0.5, time/image."""
    return format_rows([(name, ev)], where)


def format_rows(rows: Sequence[tuple[str, DetectorEvaluation]], where: str = "CPU",
                classes: Sequence[str] = CLASSES) -> str:
    """Table I of the paper with one row per ``(name, evaluation)`` of ours; for other
    ``classes`` than the shafts' (the human-to-robot set) the same table without the
    paper's rows, which are Table I's (robot-to-robot) only."""
    ev = rows[0][1]
    classes = tuple(classes)
    cols = " ".join(f"{c:>6s}" for c in classes)
    head = f"{'detector':24s} {cols} {'mAP@0.5':>8s} {'time/image':>16s}"
    lines = [
        f"AVERAGE PRECISION FOR IOU VALUE OF {ev.iou_threshold:g} ({ev.images} images)",
        head,
        "-" * len(head),
    ]

    def fmt(v: float) -> str:
        return "   n/a" if v is None or math.isnan(v) else f"{v:6.3f}"

    for label, ap, ms, hw in PAPER_ROWS if classes == tuple(CLASSES) else ():
        cells = " ".join(fmt(ap[c]) for c in CLASSES)
        lines.append(f"{label:24s} {cells} {PAPER_MAP[label]:8.3f} {f'{ms:.0f} ms ({hw})':>16s}")
    for name, ev in rows:
        cells = " ".join(fmt(ev.ap.get(c, math.nan)) for c in classes)
        mp = "     n/a" if math.isnan(ev.map50) else f"{ev.map50:8.3f}"
        lines.append(f"{name:24s} {cells} {mp} {f'{ev.ms_per_image:.1f} ms ({where})':>16s}")
    return "\n".join(lines)


# ---------------------------------------------------------------------------------- grasps


@dataclass(frozen=True)
class GraspTrial:
    """One whole shaft in one image: true class, what was found, the errors.

    ``detected``: a shaft box with IoU >= 0.5 was found; ``estimated``: the estimator
    returned a grasp (else ``reason``); ``class_correct``; ``cogwheel_correct``: the
    estimated cogwheel direction points along the true one; ``error_m``: 3D grasp point
    error [m] (nan without an estimate); ``distance_m``: camera to the true grasp point.
    """

    image: int
    true_class: str
    detected: bool
    estimated: bool
    class_correct: bool
    cogwheel_correct: bool
    error_m: float
    distance_m: float
    reason: str = ""


@dataclass(frozen=True)
class GraspEvaluation:
    """Grasp-point statistics over :class:`GraspTrial` records."""

    trials: tuple[GraspTrial, ...]

    @property
    def errors_mm(self) -> np.ndarray:
        """3D errors [mm] of the trials with an estimate."""
        return np.array([1000 * t.error_m for t in self.trials if t.estimated])

    def percentile_mm(self, q: float) -> float:
        """``q``-th percentile of the errors [mm] (nan without estimates)."""
        e = self.errors_mm
        return float(np.percentile(e, q)) if len(e) else math.nan

    @property
    def cogwheel_correct_rate(self) -> float:
        """Share of whole shafts whose cogwheel end was found correctly (misses count)."""
        return (
            float(np.mean([t.cogwheel_correct for t in self.trials])) if self.trials else math.nan
        )

    def to_json(self) -> dict[str, object]:
        """Summary figures."""
        n = len(self.trials)
        return {
            "shafts": n,
            "images": len({t.image for t in self.trials}),
            "detected": sum(t.detected for t in self.trials),
            "estimated": sum(t.estimated for t in self.trials),
            "class_correct_rate": round(float(np.mean([t.class_correct for t in self.trials])), 4)
            if n
            else None,
            "cogwheel_correct_rate": round(self.cogwheel_correct_rate, 4) if n else None,
            "grasp_err_mm": {
                "median": round(self.percentile_mm(50), 3),
                "p95": round(self.percentile_mm(95), 3),
                "max": round(float(self.errors_mm.max()), 3) if len(self.errors_mm) else None,
            },
        }


def evaluate_grasps(
    samples: Iterable,
    detector: Detector,
    estimator: GraspEstimator | None = None,
    *,
    camera_model: tuple[np.ndarray, np.ndarray] | None = None,
    candidates: Sequence[list] | None = None,
) -> GraspEvaluation:
    """Grasp trials over rendered samples (:class:`~.dataset.SceneSample`).

    Each ground-truth shaft not touching the image border is one trial: the detected
    shaft overlapping it most (IoU >= 0.5) goes, with its finding or the RB detections
    (:func:`~.grasp_pipeline.grasp_candidates`), to the estimator (default
    :func:`~.grasp_pipeline.giver_grasp_estimator`). ``camera_model``: ``(K,
    T_hand_cam)`` from a calibration, used with the sample's ``T_base_hand`` instead of
    the renderer's ``K`` and ``T_base_cam``; ``candidates``: per-sample output of
    :func:`~.grasp_pipeline.grasp_candidates` to reuse (same order) instead of detecting.
    """
    from fsm_handover.sim_backends.assets import shaft_spec

    from .grasp_pipeline import estimate_candidate, giver_grasp_estimator, grasp_candidates

    est = estimator if estimator is not None else giver_grasp_estimator()
    trials = []
    for i, s in enumerate(samples):
        cands = candidates[i] if candidates is not None else grasp_candidates(detector, s.rgb)
        if camera_model is None:
            K, T_base_cam = s.K, s.T_base_cam
        else:
            K = np.asarray(camera_model[0])
            T_base_cam = s.T_base_hand @ np.asarray(camera_model[1])
        poses = {p.body: p for p in s.shafts}
        for truth, trunc, src in zip(s.truths, s.truncated, s.sources, strict=True):
            if truth.class_name not in SHAFT_CLASSES or trunc or src not in poses:
                continue
            pose = poses[src]
            spec = shaft_spec(pose.shaft_type)
            T_bs = s.T_base_shaft(pose)
            p_true = (T_bs @ np.array([spec.giver_grasp_s_m, 0.0, 0.0, 1.0]))[:3]
            dist = float(np.linalg.norm(p_true - s.T_base_cam[:3, 3]))
            ious = [box_iou(c[0].box_xyxy_px, truth.box_xyxy_px) for c in cands]
            if not ious or max(ious) < 0.5:
                trials.append(
                    GraspTrial(
                        i, truth.class_name, False, False, False, False, math.nan, dist, "no_shaft"
                    )
                )
                continue
            shaft, finding, rbs = cands[int(np.argmax(ious))]
            ok_class = shaft.class_name == truth.class_name
            try:
                g = estimate_candidate(est, shaft, finding, rbs, s.depth_m, K, T_base_cam)
            except GraspEstimationError as exc:
                trials.append(
                    GraspTrial(
                        i,
                        truth.class_name,
                        True,
                        False,
                        ok_class,
                        False,
                        math.nan,
                        dist,
                        exc.reason,
                    )
                )
                continue
            trials.append(
                GraspTrial(
                    i,
                    truth.class_name,
                    True,
                    True,
                    ok_class,
                    bool(g.cogwheel_dir_base @ T_bs[:3, 0] > 0),
                    float(np.linalg.norm(g.p_base_grasp_m - p_true)),
                    dist,
                )
            )
    return GraspEvaluation(tuple(trials))


# ---------------------------------------------------------------------------------- marker


@dataclass(frozen=True)
class MarkerEvaluation:
    """Marker position errors [m] at the camera distances [m] of the trials; ``missed``:
    renders in which the marker was not found."""

    errors_m: np.ndarray
    distances_m: np.ndarray
    missed: int

    def to_json(self) -> dict[str, object]:
        """Summary figures."""
        e = 1000 * self.errors_m
        return {
            "views": int(len(e) + self.missed),
            "missed": int(self.missed),
            "distance_m": [
                round(float(self.distances_m.min()), 3),
                round(float(self.distances_m.max()), 3),
            ]
            if len(e)
            else None,
            "marker_err_mm": {
                "median": round(float(np.median(e)), 3) if len(e) else None,
                "p95": round(float(np.percentile(e, 95)), 3) if len(e) else None,
                "max": round(float(e.max()), 3) if len(e) else None,
            },
        }


R_HAND_FORWARD = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])
"""Giver hand pointing down with x_hand along world +x: the marker faces the receiver."""


def evaluate_marker(
    backend,
    n_views: int = 30,
    seed: int = 0,
    *,
    distance_range_m: tuple[float, float] = (0.4, 1.0),
    max_off_axis_deg: float = 25.0,
    with_shaft: bool = True,
    lighting_rng: bool = True,
) -> MarkerEvaluation:
    """Marker position error in the receiver's rendered view of the giver's marker.

    For each view the giver's hand goes to a random pose in front of it (x 0.30-0.60 m,
    y ±0.15 m, z 0.40-0.60 m, ±15° about each axis; holding the shaft with
    ``with_shaft``) and the receiver's camera to a random distance in
    ``distance_range_m`` from the marker, within ``max_off_axis_deg`` of its normal,
    looking at it (both arms by IK). Arms and shaft are put back afterwards.
    """
    from fsm_handover.sim_backends._kin import solve_ik
    from fsm_handover.sim_backends.assets import T_hand_shaft_grasp
    from fsm_handover.sim_backends.errors import BackendError
    from fsm_handover.sim_backends.scene_extras import (
        Lighting,
        place_camera,
        random_lighting,
        render_view,
    )

    from .marker_tracker import MarkerTracker
    from .synthetic_render import look_at

    rng = np.random.default_rng(seed)
    giver, receiver = backend.robot("giver"), backend.robot("receiver")
    q_g, q_r = giver.read().q_rad, receiver.read().q_rad
    T_shaft_save = backend.truth.body_pose("shaft")
    spec = backend.truth.marker
    tracker = MarkerTracker(marker_length_m=spec.size_m, marker_ids=[spec.marker_id])
    tracker.setup()
    q_g_init = np.array([0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.785])
    q_r_inits = [q_r, np.array([0.0, -0.5, 0.0, -2.2, 0.0, 2.4, 0.785])]
    errors, dists = [], []
    missed = 0
    try:
        tries = 0
        while len(errors) + missed < n_views:
            tries += 1
            if tries > 50 * n_views:
                raise FsmHandoverError(f"could not reach {n_views} marker views in {tries} tries")
            p = np.array(
                [rng.uniform(0.30, 0.60), rng.uniform(-0.15, 0.15), rng.uniform(0.40, 0.60)]
            )
            a = np.radians(rng.uniform(-15.0, 15.0, 3))
            R = rot_z(a[2]) @ rot_y(a[1]) @ rot_x(a[0]) @ R_HAND_FORWARD
            try:
                q = solve_ik(giver, "panda_hand_tcp", make_T(R, p), q_g_init, iters=300)
            except BackendError:
                continue
            giver.reset_joints(q)
            if with_shaft:
                T_hs = T_hand_shaft_grasp(backend.truth.shaft_spec())
                backend.set_body_pose("shaft", backend.truth.ee_pose("giver") @ T_hs)
            T_wm = backend.truth.marker_pose()
            d = rng.uniform(*distance_range_m)
            off = math.radians(rng.uniform(0.0, max_off_axis_deg))
            az = rng.uniform(0.0, 2 * math.pi)
            n_m = T_wm[:3, 2]
            e1 = np.cross(n_m, [0.0, 0.0, 1.0])
            e1 = e1 / np.linalg.norm(e1) if np.linalg.norm(e1) > 1e-6 else np.array([0.0, 1.0, 0.0])
            e2 = np.cross(n_m, e1)
            view_dir = math.cos(off) * n_m + math.sin(off) * (math.cos(az) * e1 + math.sin(az) * e2)
            T_wc = look_at(T_wm[:3, 3] + d * view_dir, T_wm[:3, 3], up=np.array([0.0, 0.0, 1.0]))
            try:
                place_camera(backend, "receiver", T_wc, q_r_inits)
            except BackendError:
                continue
            light = random_lighting(rng) if lighting_rng else Lighting()
            view = render_view(backend, "receiver", lighting=light, segmentation=False)
            found = tracker.detect(view.rgb, view.K)
            T_cm_true = inv_T(view.T_world_cam) @ T_wm
            if not found:
                missed += 1
                continue
            errors.append(float(np.linalg.norm(found[0].T_cam_marker[:3, 3] - T_cm_true[:3, 3])))
            dists.append(float(np.linalg.norm(T_cm_true[:3, 3])))
    finally:
        giver.reset_joints(q_g)
        receiver.reset_joints(q_r)
        backend.set_body_pose("shaft", T_shaft_save)
    return MarkerEvaluation(np.array(errors), np.array(dists), missed)
