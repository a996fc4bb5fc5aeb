"""The detection record and the detector protocol.

A detector turns one RGB image into axis-aligned boxes with a class name and a score.
Anything that can do that fits: a CNN run through OpenCV DNN (:mod:`.dnn_detector`), an
oracle fed from simulator truth (:mod:`.oracle_detector`), or a colour-segmentation
detector that thresholds the image and boxes its connected components.

Image coordinates are pixels with the origin at the *centre* of the top-left pixel
(OpenCV's convention), ``x`` to the right and ``y`` down. A box is
``[x_min, y_min, x_max, y_max]``; its area is ``(x_max - x_min) * (y_max - y_min)``
(continuous coordinates, no "+1").
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from fsm_handover.errors import FsmHandoverError

from ._validate import frozen_array

CLASSES: tuple[str, ...] = ("CSE", "CSI", "RB")
"""The paper's classes: counter-rotating shaft exhaust, shaft intake, roller bearing."""

H2R_CLASSES: tuple[str, ...] = ("bottle", "banana")
"""The human-to-robot detector's classes, in model order (the receiver's object models)."""

SHAFT_CLASSES: tuple[str, ...] = ("CSE", "CSI")
"""The classes that are shafts (the others are their parts)."""


@dataclass(frozen=True, eq=False)
class Detection:
    """One detected (or ground-truth) object in an image.

    ``class_name``: the class label (e.g. one of :data:`CLASSES`).
    ``box_xyxy_px``: ``[x_min, y_min, x_max, y_max]`` [px], shape (4,), read-only.
    ``score``: confidence in [0, 1] (1 for ground truth).
    """

    class_name: str
    box_xyxy_px: np.ndarray
    score: float = 1.0

    def __post_init__(self) -> None:
        if not isinstance(self.class_name, str) or not self.class_name:
            raise FsmHandoverError(
                f"class_name must be a non-empty string, got {self.class_name!r}"
            )
        box = frozen_array(self.box_xyxy_px, (4,), "box_xyxy_px")
        if box[2] < box[0] or box[3] < box[1]:
            raise FsmHandoverError(
                f"box_xyxy_px must be [x_min, y_min, x_max, y_max] with max >= min, "
                f"got {box.tolist()}"
            )
        score = float(self.score)
        if not 0.0 <= score <= 1.0:
            raise FsmHandoverError(f"score must lie in [0, 1], got {self.score!r}")
        object.__setattr__(self, "box_xyxy_px", box)
        object.__setattr__(self, "score", score)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Detection):
            return NotImplemented
        return (
            self.class_name == other.class_name
            and self.score == other.score
            and bool(np.array_equal(self.box_xyxy_px, other.box_xyxy_px))
        )

    __hash__ = None  # type: ignore[assignment]

    @property
    def center_px(self) -> np.ndarray:
        """Box centre ``[x, y]`` [px], shape (2,)."""
        b = self.box_xyxy_px
        return np.array([(b[0] + b[2]) / 2.0, (b[1] + b[3]) / 2.0])

    @property
    def size_px(self) -> np.ndarray:
        """Box ``[width, height]`` [px], shape (2,)."""
        b = self.box_xyxy_px
        return np.array([b[2] - b[0], b[3] - b[1]])

    @property
    def area_px2(self) -> float:
        """Box area [px²]."""
        w, h = self.size_px
        return float(w * h)

    def to_dict(self) -> dict[str, object]:
        """A JSON-friendly dict (for traces and dataset files)."""
        return {
            "class_name": self.class_name,
            "box_xyxy_px": [float(v) for v in self.box_xyxy_px],
            "score": self.score,
        }

    @classmethod
    def from_dict(cls, data: dict[str, object]) -> Detection:
        """Inverse of :meth:`to_dict`."""
        try:
            return cls(
                str(data["class_name"]),
                np.asarray(data["box_xyxy_px"], dtype=float),
                float(data.get("score", 1.0)),  # type: ignore[arg-type]
            )
        except KeyError as exc:
            raise FsmHandoverError(f"detection record lacks key {exc}; got {sorted(data)}") from exc


@runtime_checkable
class Detector(Protocol):
    """What every detector plugin provides.

    ``setup()`` acquires resources once (loads a network, seeds a generator);
    ``detect(rgb)`` takes a uint8 (H, W, 3) RGB image and returns its detections,
    never blocking beyond the computation itself.
    """

    def setup(self) -> None: ...

    def detect(self, rgb: np.ndarray) -> list[Detection]: ...


def box_iou(a_xyxy: np.ndarray, b_xyxy: np.ndarray) -> float:
    """Intersection over union of two ``[x_min, y_min, x_max, y_max]`` boxes (0 if both empty)."""
    a = np.asarray(a_xyxy, dtype=float)
    b = np.asarray(b_xyxy, dtype=float)
    iw = min(a[2], b[2]) - max(a[0], b[0])
    ih = min(a[3], b[3]) - max(a[1], b[1])
    inter = max(iw, 0.0) * max(ih, 0.0)
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return float(inter / union) if union > 0 else 0.0


def box_ious(box_xyxy: np.ndarray, boxes_xyxy: np.ndarray) -> np.ndarray:
    """IoU of one box against each row of ``boxes_xyxy`` (N, 4); shape (N,)."""
    a = np.asarray(box_xyxy, dtype=float)
    b = np.asarray(boxes_xyxy, dtype=float).reshape(-1, 4)
    iw = np.clip(np.minimum(a[2], b[:, 2]) - np.maximum(a[0], b[:, 0]), 0.0, None)
    ih = np.clip(np.minimum(a[3], b[:, 3]) - np.maximum(a[1], b[:, 1]), 0.0, None)
    inter = iw * ih
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1]) - inter
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(union > 0, inter / np.where(union > 0, union, 1.0), 0.0)


def filter_class(detections: Sequence[Detection], class_name: str) -> list[Detection]:
    """The detections of one class, in their original order."""
    return [d for d in detections if d.class_name == class_name]
