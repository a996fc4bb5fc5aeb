"""VOC-style average precision (AP) per class and its mean over classes (mAP).

The protocol (PASCAL VOC 2010+ devkit, as used for the paper's Table I):

1. All detections of a class, over all images, are sorted by score, highest first
   (ties keep their input order).
2. Greedy matching: each detection takes the ground-truth box of the same class *in its
   image* with which its IoU is largest. If that IoU is at least ``iou_threshold`` and
   the box is not yet matched, the detection is a true positive and the box becomes
   matched; otherwise (too little overlap, or a duplicate of an already matched box) it
   is a false positive. Missed ground-truth boxes lower the recall.
3. Precision and recall after each detection; AP is the area under the precision
   envelope (precision made monotonically non-increasing from the right), integrated at
   every recall step ("all-point interpolation", not the 11-point variant).

IoU uses continuous coordinates (no VOC "+1" pixel). A class without any ground-truth
box has AP ``nan`` and is left out of the mAP; a class with ground truth but no
detection has AP 0.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from fsm_handover.errors import FsmHandoverError

from .detection import CLASSES, Detection, box_ious


@dataclass(frozen=True, eq=False)
class ApResult:
    """AP of one class.

    ``ap``: average precision in [0, 1] (``nan`` without ground truth); ``precision``,
    ``recall``: the curves after each detection in score order, shape (n_detections,);
    ``n_truth``, ``n_detections``, ``n_true_positive``, ``n_false_positive``: counts.
    """

    class_name: str
    ap: float
    precision: np.ndarray
    recall: np.ndarray
    n_truth: int
    n_detections: int
    n_true_positive: int
    n_false_positive: int


@dataclass(frozen=True)
class MapResult:
    """Per-class AP and their mean over the classes that have ground truth."""

    per_class: dict[str, ApResult]
    iou_threshold: float

    @property
    def ap(self) -> dict[str, float]:
        """AP per class name."""
        return {name: r.ap for name, r in self.per_class.items()}

    @property
    def map(self) -> float:
        """Mean AP over the classes with ground truth (``nan`` if none has any)."""
        values = [r.ap for r in self.per_class.values() if not math.isnan(r.ap)]
        return float(np.mean(values)) if values else float("nan")


def voc_ap(recall: np.ndarray, precision: np.ndarray) -> float:
    """All-point interpolated area under a precision-recall curve (VOC 2010+)."""
    rec = np.concatenate([[0.0], np.asarray(recall, dtype=float), [1.0]])
    pre = np.concatenate([[0.0], np.asarray(precision, dtype=float), [0.0]])
    pre = np.maximum.accumulate(pre[::-1])[::-1]
    steps = np.flatnonzero(rec[1:] != rec[:-1])
    return float(np.sum((rec[steps + 1] - rec[steps]) * pre[steps + 1]))


def _check_images(
    detections: Sequence[Sequence[Detection]], truths: Sequence[Sequence[Detection]]
) -> None:
    if len(detections) != len(truths):
        raise FsmHandoverError(
            f"detections cover {len(detections)} images but truths {len(truths)}; "
            "give one list per image in both"
        )


def average_precision(
    detections: Sequence[Sequence[Detection]],
    truths: Sequence[Sequence[Detection]],
    class_name: str,
    iou_threshold: float = 0.5,
) -> ApResult:
    """AP of ``class_name``; ``detections[i]`` and ``truths[i]`` belong to image ``i``."""
    _check_images(detections, truths)
    if not 0.0 < iou_threshold <= 1.0:
        raise FsmHandoverError(f"iou_threshold must lie in (0, 1], got {iou_threshold}")
    gt_boxes = [
        np.array([t.box_xyxy_px for t in img if t.class_name == class_name]).reshape(-1, 4)
        for img in truths
    ]
    matched = [np.zeros(len(b), dtype=bool) for b in gt_boxes]
    n_truth = int(sum(len(b) for b in gt_boxes))
    dets: list[tuple[float, int, int, np.ndarray]] = []
    for i, img in enumerate(detections):
        for d in img:
            if d.class_name == class_name:
                dets.append((d.score, len(dets), i, d.box_xyxy_px))
    dets.sort(key=lambda x: (-x[0], x[1]))
    tp = np.zeros(len(dets))
    for k, (_, _, img, box) in enumerate(dets):
        if len(gt_boxes[img]) == 0:
            continue
        ious = box_ious(box, gt_boxes[img])
        j = int(np.argmax(ious))
        if ious[j] >= iou_threshold and not matched[img][j]:
            matched[img][j] = True
            tp[k] = 1.0
    ctp = np.cumsum(tp)
    cfp = np.cumsum(1.0 - tp)
    precision = ctp / np.maximum(ctp + cfp, np.finfo(float).eps)
    if n_truth == 0:
        recall = np.full(len(dets), np.nan)
        ap = float("nan")
    else:
        recall = ctp / n_truth
        ap = voc_ap(recall, precision) if len(dets) else 0.0
    return ApResult(
        class_name=class_name,
        ap=ap,
        precision=precision,
        recall=recall,
        n_truth=n_truth,
        n_detections=len(dets),
        n_true_positive=int(ctp[-1]) if len(dets) else 0,
        n_false_positive=int(cfp[-1]) if len(dets) else 0,
    )


def mean_average_precision(
    detections: Sequence[Sequence[Detection]],
    truths: Sequence[Sequence[Detection]],
    class_names: Sequence[str] = CLASSES,
    iou_threshold: float = 0.5,
) -> MapResult:
    """AP of every class in ``class_names`` and their mean (see :class:`MapResult`)."""
    _check_images(detections, truths)
    known = set(class_names)
    unknown = sorted(
        {d.class_name for img in (*detections, *truths) for d in img if d.class_name not in known}
    )
    if unknown:
        raise FsmHandoverError(f"classes {unknown} are not among class_names {list(class_names)}")
    return MapResult(
        per_class={c: average_precision(detections, truths, c, iou_threshold) for c in class_names},
        iou_threshold=float(iou_threshold),
    )
