"""A detector fed from simulator truth, with configurable imperfections.

``project_fn`` returns the ground-truth boxes of the current camera view (the backend
projects the objects it knows with the camera's ``K`` and pose). Each truth box is
missed with probability ``miss_rate``; otherwise each of its four coordinates gets
independent Gaussian jitter of standard deviation ``jitter_px``, it is clipped to the
image (dropped if nothing is left) and scored uniformly in ``true_score_range``. On top,
a Poisson number of false positives with mean ``false_positive_rate`` per frame is added:
a class drawn from ``class_names``, a size uniform in ``fp_size_range_px`` and a
position uniform in the image, scored in ``false_score_range``. All draws come from one
``numpy.random.default_rng(seed)`` created in :meth:`OracleDetector.setup`, so a run is
reproducible.

This detector reads truth and therefore belongs to oracle baselines and tests only.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from fsm_handover.errors import FsmHandoverError
from fsm_handover.plugins import register

from ._validate import check_fraction, check_positive, check_rgb
from .detection import CLASSES, Detection


def _check_range(r: tuple[float, float], name: str, lo: float, hi: float) -> tuple[float, float]:
    a, b = (float(v) for v in r)
    if not lo <= a <= b <= hi:
        raise FsmHandoverError(
            f"{name} must be (low, high) with {lo} <= low <= high <= {hi}, got {r}"
        )
    return a, b


@register("detector", "oracle")
class OracleDetector:
    """Truth boxes turned into detections (see the module docstring).

    ``project_fn``: callable returning the truth :class:`Detection` list of the current
    view; ``miss_rate``: probability of missing a truth box; ``jitter_px``: standard
    deviation of the box-coordinate noise [px]; ``false_positive_rate``: mean number of
    false positives per frame; ``seed``: generator seed; ``class_names``: classes for the
    false positives; ``true_score_range`` / ``false_score_range``: score intervals;
    ``fp_size_range_px``: side length interval of false-positive boxes [px].
    """

    def __init__(
        self,
        project_fn: Callable[[], Sequence[Detection]],
        miss_rate: float = 0.0,
        jitter_px: float = 0.0,
        false_positive_rate: float = 0.0,
        seed: int = 0,
        *,
        class_names: Sequence[str] = CLASSES,
        true_score_range: tuple[float, float] = (0.8, 1.0),
        false_score_range: tuple[float, float] = (0.3, 0.6),
        fp_size_range_px: tuple[float, float] = (10.0, 80.0),
    ) -> None:
        if not callable(project_fn):
            raise FsmHandoverError(f"project_fn must be callable, got {type(project_fn).__name__}")
        self.project_fn = project_fn
        self.miss_rate = check_fraction(miss_rate, "miss_rate")
        self.jitter_px = check_positive(jitter_px, "jitter_px", allow_zero=True)
        self.false_positive_rate = check_positive(
            false_positive_rate, "false_positive_rate", allow_zero=True
        )
        self.seed = int(seed)
        self.class_names = tuple(str(c) for c in class_names)
        if not self.class_names:
            raise FsmHandoverError("class_names must not be empty")
        self.true_score_range = _check_range(true_score_range, "true_score_range", 0.0, 1.0)
        self.false_score_range = _check_range(false_score_range, "false_score_range", 0.0, 1.0)
        self.fp_size_range_px = _check_range(fp_size_range_px, "fp_size_range_px", 1e-9, 1e9)
        self._rng: np.random.Generator | None = None

    def setup(self) -> None:
        """(Re)seed the generator: the same seed gives the same detections."""
        self._rng = np.random.default_rng(self.seed)

    def detect(self, rgb: np.ndarray) -> list[Detection]:
        """Detections for the current view; ``rgb`` gives only the image size."""
        if self._rng is None:
            raise FsmHandoverError("OracleDetector.detect called before setup()")
        h, w = check_rgb(rgb).shape[:2]
        rng = self._rng
        truth = list(self.project_fn())
        out: list[Detection] = []
        for d in truth:
            if not isinstance(d, Detection):
                raise FsmHandoverError(
                    f"project_fn must return Detection records, got {type(d).__name__}"
                )
            missed = rng.random() < self.miss_rate
            noise = rng.normal(0.0, self.jitter_px, 4) if self.jitter_px > 0 else np.zeros(4)
            score = rng.uniform(*self.true_score_range)
            if missed:
                continue
            b = d.box_xyxy_px + noise
            box = np.array([min(b[0], b[2]), min(b[1], b[3]), max(b[0], b[2]), max(b[1], b[3])])
            box[[0, 2]] = np.clip(box[[0, 2]], 0.0, float(w))
            box[[1, 3]] = np.clip(box[[1, 3]], 0.0, float(h))
            if box[2] - box[0] <= 0 or box[3] - box[1] <= 0:
                continue
            out.append(Detection(d.class_name, box, float(score)))
        n_fp = int(rng.poisson(self.false_positive_rate)) if self.false_positive_rate > 0 else 0
        for _ in range(n_fp):
            cls = self.class_names[int(rng.integers(len(self.class_names)))]
            bw, bh = rng.uniform(*self.fp_size_range_px, size=2)
            cx, cy = rng.uniform(0.0, w), rng.uniform(0.0, h)
            box = np.array([cx - bw / 2, cy - bh / 2, cx + bw / 2, cy + bh / 2])
            box[[0, 2]] = np.clip(box[[0, 2]], 0.0, float(w))
            box[[1, 3]] = np.clip(box[[1, 3]], 0.0, float(h))
            score = rng.uniform(*self.false_score_range)
            out.append(Detection(cls, box, float(score)))
        out.sort(key=lambda d: -d.score)
        return out
