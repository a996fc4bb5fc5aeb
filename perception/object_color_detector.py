"""The human-to-robot receiver's colour detector: one box per object class by its colour.

Registered as detector plugin ``"h2r_color"`` (the scenario key ``detector.name``).
:class:`ObjectColorDetector` finds the largest connected blob of each class's colour and
boxes it; the score grows with the blob's area (1 at ``4 * min_pixels`` pixels).

Colour models are hue intervals (OpenCV HSV, hue 0-179) with saturation/value floors:
:data:`CLASS_COLORS` holds the classes' (the "detector class -> object model" knowledge of
the receiver), :data:`SKIN` the human hand's. OpenCV is imported only when an image is
processed.

Not to be confused with :class:`~.color_detector.ColorDetector` (plugin ``"color"``), the
robot-to-robot giver's shaft and bearing detector.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from fsm_handover.errors import FsmHandoverError
from fsm_handover.plugins import register

from ._validate import check_rgb
from .detection import Detection


@dataclass(frozen=True)
class ColorModel:
    """A hue interval ``[hue_lo, hue_hi]`` (OpenCV, 0-179) with saturation/value floors
    (0-255)."""

    hue_lo: int
    hue_hi: int
    sat_min: int = 80
    val_min: int = 40

    def __post_init__(self) -> None:
        if not 0 <= self.hue_lo <= self.hue_hi <= 179:
            raise FsmHandoverError(
                f"ColorModel: need 0 <= hue_lo <= hue_hi <= 179, got {self.hue_lo}, {self.hue_hi}"
            )
        for name in ("sat_min", "val_min"):
            if not 0 <= getattr(self, name) <= 255:
                raise FsmHandoverError(
                    f"ColorModel: {name} must lie in [0, 255], got {getattr(self, name)}"
                )

    def mask(self, hsv: np.ndarray) -> np.ndarray:
        """Boolean (H, W) mask of the pixels of this colour in an HSV image (H, W, 3)."""
        h, s, v = hsv[..., 0], hsv[..., 1], hsv[..., 2]
        return (h >= self.hue_lo) & (h <= self.hue_hi) & (s >= self.sat_min) & (v >= self.val_min)


CLASS_COLORS: dict[str, ColorModel] = {
    "bottle": ColorModel(95, 115, 120, 40),
    "banana": ColorModel(22, 35, 120, 60),
}
SKIN = ColorModel(5, 17, 50, 80)


def hsv_image(rgb: np.ndarray) -> np.ndarray:
    """The OpenCV HSV image (H, W, 3) uint8 of a uint8 RGB image (H, W, 3)."""
    import cv2

    return cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2HSV)


@register("detector", "h2r_color")
class ObjectColorDetector:
    """Boxes of the pixels of each class colour (largest blob per class).

    ``min_pixels``: fewest pixels for a detection (>= 1); ``classes``: the class colour
    models (default :data:`CLASS_COLORS`).
    """

    def __init__(self, min_pixels: int = 25, classes: Mapping[str, ColorModel] | None = None
                 ) -> None:
        if int(min_pixels) < 1:
            raise FsmHandoverError(f"min_pixels must be >= 1, got {min_pixels!r}")
        self.min_pixels = int(min_pixels)
        self.classes = dict(CLASS_COLORS if classes is None else classes)

    def setup(self) -> None:
        """Nothing to acquire."""

    def detect(self, rgb: np.ndarray) -> list[Detection]:
        """One detection per class whose colour covers at least ``min_pixels`` pixels,
        best score first."""
        import cv2

        hsv = hsv_image(check_rgb(rgb))
        out = []
        for name, model in self.classes.items():
            m = model.mask(hsv).astype(np.uint8)
            n, _, stats, _ = cv2.connectedComponentsWithStats(m, connectivity=8)
            if n <= 1:
                continue
            k = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
            area = int(stats[k, cv2.CC_STAT_AREA])
            if area < self.min_pixels:
                continue
            x, y, w, h = (int(v) for v in stats[k, :4])
            score = float(min(1.0, area / (4.0 * self.min_pixels)))
            out.append(Detection(name, np.array([x, y, x + w, y + h], dtype=float), score))
        out.sort(key=lambda d: -d.score)
        return out
