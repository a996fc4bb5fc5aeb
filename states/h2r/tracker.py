"""Perception of the human-to-robot receiver: a colour detector plugin and the object tracker.

The detector (any plugin of kind ``detector``; ``oracle`` or ``h2r_color``) gives a class and a
box. The tracker turns box + RGB-D frame into the object's 3D pose and a grasp point:

1. Inside the (slightly enlarged) box, the pixels of the class's colour with a depth
   return are the object; the skin-coloured pixels in a larger window are the human hand.
2. Back-projected with ``K`` and mapped to the base frame (``T_base_cam``), the object's
   points give its axis by PCA (the long axis, signed to point away from the hand) and
   its visible extent along that axis.
3. The visible points lie on the surface facing the camera; on average they sit
   ``r pi / 4`` in front of the axis (a cylinder seen side-on), so the axis point is found
   by moving that far along the viewing ray.
4. The grasp point is on the axis, ``grasp_from_top_m`` below the visible end away from
   the hand — on the side away from the human's hand, as in the original work.

Colour models are hue intervals (OpenCV HSV, hue 0-179) with saturation/value floors.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from fsm_handover.errors import FsmHandoverError
from fsm_handover.frames import make_T
from fsm_handover.perception import Detection
from fsm_handover.plugins import register
from fsm_handover.sim_backends.base import RGBDFrame


@dataclass(frozen=True)
class ColorModel:
    """A hue interval ``[hue_lo, hue_hi]`` (OpenCV, 0-179) with saturation/value floors."""

    hue_lo: int
    hue_hi: int
    sat_min: int = 80
    val_min: int = 40

    def mask(self, hsv: np.ndarray) -> np.ndarray:
        """Boolean (H, W) mask of the pixels of this colour in an HSV image."""
        h, s, v = hsv[..., 0], hsv[..., 1], hsv[..., 2]
        return (h >= self.hue_lo) & (h <= self.hue_hi) & (s >= self.sat_min) & (v >= self.val_min)


# class colour models (the "YOLO class -> object model" knowledge of the receiver)
CLASS_COLORS: dict[str, ColorModel] = {
    "bottle": ColorModel(95, 115, 120, 40),
    "banana": ColorModel(22, 35, 120, 60),
}
SKIN = ColorModel(5, 17, 50, 80)


@dataclass(frozen=True)
class ClassModel:
    """What the receiver knows of a class.

    ``radius_m``: radius of the graspable part [m]; ``mass_kg``: expected mass [kg];
    ``grasp_from_top_m``: grasp point below the visible top (the end away from the hand)
    [m]; ``fit_exclude_top_m`` / ``fit_exclude_bottom_m``: lengths at the top and at the
    bottom (the hand's end) left out of the axis fit [m]: a bottle's narrower neck, and the
    part the hand's fingers hide at the sides, would tilt it.
    """

    radius_m: float
    mass_kg: float
    grasp_from_top_m: float
    fit_exclude_top_m: float = 0.0
    fit_exclude_bottom_m: float = 0.0


CLASS_MODELS: dict[str, ClassModel] = {
    "bottle": ClassModel(0.032, 0.30, 0.098, 0.055, 0.06),
    "banana": ClassModel(0.019, 0.15, 0.080, 0.0, 0.0),
}


def _hsv(rgb: np.ndarray) -> np.ndarray:
    import cv2

    return cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2HSV)


@register("detector", "h2r_color")
class ColorDetector:
    """Boxes of the pixels of each class colour (largest blob per class).

    ``min_pixels``: fewest pixels for a detection; ``classes``: the class colour models.
    """

    def __init__(self, min_pixels: int = 25, classes: Mapping[str, ColorModel] | None = None
                 ) -> None:
        self.min_pixels = int(min_pixels)
        self.classes = dict(CLASS_COLORS if classes is None else classes)

    def setup(self) -> None:
        """Nothing to acquire."""

    def detect(self, rgb: np.ndarray) -> list[Detection]:
        """One detection per class whose colour covers at least ``min_pixels`` pixels."""
        import cv2

        hsv = _hsv(rgb)
        out = []
        for name, model in self.classes.items():
            m = model.mask(hsv).astype(np.uint8)
            n, labels, stats, _ = cv2.connectedComponentsWithStats(m, connectivity=8)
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


@dataclass(frozen=True, eq=False)
class ObjectEstimate:
    """The tracked object at ``t_s`` (base frame).

    ``class_name``; ``p_base_obj_m`` (3,): centre of the visible axis segment [m];
    ``u_base_axis`` (3,): unit long axis, pointing away from the human's hand;
    ``p_base_grasp_m`` (3,): grasp point on the axis [m]; ``radius_m``: class radius [m];
    ``p_base_hand_m`` (k, 3): points of the human hand [m] (k may be 0);
    ``n_pixels``: object pixels used.
    """

    t_s: float
    class_name: str
    p_base_obj_m: np.ndarray
    u_base_axis: np.ndarray
    p_base_grasp_m: np.ndarray
    radius_m: float
    p_base_hand_m: np.ndarray
    n_pixels: int

    @property
    def p_base_hand_centre_m(self) -> np.ndarray | None:
        """Centroid of the hand points [m] (3,), or ``None`` if no hand was seen."""
        if self.p_base_hand_m.shape[0] == 0:
            return None
        return self.p_base_hand_m.mean(axis=0)

    def T_base_obj(self) -> np.ndarray:
        """Object pose (z = long axis, x towards the robot base side) (4, 4)."""
        z = self.u_base_axis
        ref = -self.p_base_obj_m.copy()
        ref -= (ref @ z) * z
        if np.linalg.norm(ref) < 1e-6:
            ref = np.array([1.0, 0.0, 0.0]) - z[0] * z
        x = ref / np.linalg.norm(ref)
        return make_T(np.column_stack([x, np.cross(z, x), z]), self.p_base_obj_m)

    def pose7(self) -> np.ndarray:
        """The paper's 7-D object pose: position [m] and quaternion ``(x, y, z, w)``."""
        from fsm_handover.sim_backends.h2r_cell import quat_from_R

        T = self.T_base_obj()
        return np.concatenate([T[:3, 3], quat_from_R(T[:3, :3])])


def backproject(K: np.ndarray, T_base_cam: np.ndarray, v_px: np.ndarray, u_px: np.ndarray,
                depth_m: np.ndarray) -> np.ndarray:
    """Base-frame points (n, 3) [m] of pixels (row ``v_px``, column ``u_px``) at ``depth_m``."""
    x = (u_px - K[0, 2]) / K[0, 0] * depth_m
    y = (v_px - K[1, 2]) / K[1, 1] * depth_m
    pc = np.column_stack([x, y, depth_m])
    return pc @ T_base_cam[:3, :3].T + T_base_cam[:3, 3]


class ObjectTracker:
    """RGB-D object tracker (see the module docstring).

    ``classes``: class models (radius, mass, grasp offset); ``box_margin_px``: box enlargement
    for the object pixels; ``hand_window``: the hand window as a multiple of the box size;
    ``min_pixels``: fewest object pixels; ``max_hand_points``: hand points kept (subsampled).
    """

    def __init__(
        self,
        classes: Mapping[str, ClassModel] | None = None,
        *,
        box_margin_px: int = 3,
        hand_window: float = 1.6,
        min_pixels: int = 25,
        max_hand_points: int = 60,
    ) -> None:
        self.classes = dict(CLASS_MODELS if classes is None else classes)
        self.box_margin_px = int(box_margin_px)
        self.hand_window = float(hand_window)
        self.min_pixels = int(min_pixels)
        self.max_hand_points = int(max_hand_points)
        self.colors = dict(CLASS_COLORS)

    def update(self, frame: RGBDFrame, detections: Sequence[Detection]) -> ObjectEstimate | None:
        """The estimate from one frame, or ``None`` when the object is not found."""
        dets = [d for d in detections if d.class_name in self.classes]
        if not dets:
            return None
        det = max(dets, key=lambda d: d.score)
        model = self.classes[det.class_name]
        color = self.colors.get(det.class_name)
        if color is None:
            raise FsmHandoverError(f"no colour model for class '{det.class_name}'")
        H, W = frame.depth_m.shape
        x0, y0, x1, y1 = det.box_xyxy_px
        m = self.box_margin_px
        c0, r0 = max(int(x0) - m, 0), max(int(y0) - m, 0)
        c1, r1 = min(int(np.ceil(x1)) + m + 1, W), min(int(np.ceil(y1)) + m + 1, H)
        hsv = _hsv(frame.rgb)
        sub = hsv[r0:r1, c0:c1]
        dep = frame.depth_m[r0:r1, c0:c1]
        obj = color.mask(sub) & (dep > 0.0)
        vv, uu = np.nonzero(obj)
        if vv.size < self.min_pixels:
            return None
        pts = backproject(frame.K, frame.T_base_cam, vv + r0, uu + c0, dep[vv, uu].astype(float))
        # hand: skin pixels in a larger window around the box
        cx, cy = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
        hw, hh = 0.5 * self.hand_window * (x1 - x0 + 8), 0.5 * self.hand_window * (y1 - y0 + 8)
        hc0, hr0 = max(int(cx - hw), 0), max(int(cy - hh), 0)
        hc1, hr1 = min(int(cx + hw) + 1, W), min(int(cy + hh) + 1, H)
        hsub = hsv[hr0:hr1, hc0:hc1]
        hdep = frame.depth_m[hr0:hr1, hc0:hc1]
        hv, hu = np.nonzero(SKIN.mask(hsub) & (hdep > 0.0))
        hand = np.zeros((0, 3))
        if hv.size:
            if hv.size > self.max_hand_points:
                idx = np.linspace(0, hv.size - 1, self.max_hand_points).astype(int)
                hv, hu = hv[idx], hu[idx]
            hand = backproject(frame.K, frame.T_base_cam, hv + hr0, hu + hc0,
                               hdep[hv, hu].astype(float))
        centroid = np.median(pts, axis=0)
        X = pts - pts.mean(axis=0)
        _, _, Vt = np.linalg.svd(X, full_matrices=False)
        u = Vt[0] / np.linalg.norm(Vt[0])
        if hand.shape[0]:
            if (hand.mean(axis=0) - centroid) @ u > 0.0:
                u = -u
        elif u[2] < 0.0:
            u = -u
        # surface -> axis: move along the viewing ray (perpendicular to the axis)
        ray = centroid - frame.T_base_cam[:3, 3]
        ray -= (ray @ u) * u
        nr = np.linalg.norm(ray)
        shift = (np.pi / 4.0) * model.radius_m * (ray / nr if nr > 1e-9 else np.zeros(3))
        s = (pts - centroid) @ u
        s_lo, s_hi = np.percentile(s, [2.0, 98.0])
        if model.fit_exclude_top_m > 0.0 or model.fit_exclude_bottom_m > 0.0:
            keep = (s <= s_hi - model.fit_exclude_top_m) & (s >= s_lo + model.fit_exclude_bottom_m)
            body = pts[keep]
            if body.shape[0] >= self.min_pixels:
                _, _, Vt = np.linalg.svd(body - body.mean(axis=0), full_matrices=False)
                u_body = Vt[0] / np.linalg.norm(Vt[0])
                u = u_body if u_body @ u > 0.0 else -u_body
                centroid = np.median(body, axis=0)
                s = (pts - centroid) @ u
                s_lo, s_hi = np.percentile(s, [2.0, 98.0])
        axis_c = centroid + shift
        p_obj = axis_c + u * (0.5 * (s_lo + s_hi))
        p_grasp = axis_c + u * (s_hi - model.grasp_from_top_m)
        for arr in (p_obj, u, p_grasp, hand):
            arr.flags.writeable = False
        return ObjectEstimate(
            t_s=float(frame.t_s),
            class_name=det.class_name,
            p_base_obj_m=p_obj,
            u_base_axis=u,
            p_base_grasp_m=p_grasp,
            radius_m=model.radius_m,
            p_base_hand_m=hand,
            n_pixels=int(vv.size),
        )


class StillnessMonitor:
    """Says when a tracked point is nearly still: its speed, measured over the last
    ``window_s`` [s] of samples (a long baseline, so that a few millimetres of estimate noise
    per frame do not read as motion), stays below ``speed_mps`` [m/s] for ``hold_s`` [s]
    (simulation time)."""

    def __init__(self, speed_mps: float = 0.03, hold_s: float = 0.3,
                 window_s: float = 0.3) -> None:
        if speed_mps <= 0 or hold_s < 0 or window_s <= 0:
            raise FsmHandoverError("speed_mps and window_s must be > 0 and hold_s >= 0")
        self.speed_mps, self.hold_s, self.window_s = float(speed_mps), float(hold_s), float(
            window_s)
        self.reset()

    def reset(self) -> None:
        """Forget the history."""
        self._hist: list[tuple[float, np.ndarray]] = []
        self._v = float("inf")
        self._still_since: float | None = None

    @property
    def speed_mps(self) -> float:
        """Speed threshold [m/s]."""
        return self._speed

    @speed_mps.setter
    def speed_mps(self, v: float) -> None:
        self._speed = float(v)

    @property
    def filtered_speed_mps(self) -> float:
        """The current speed over the window [m/s] (``inf`` before two samples)."""
        return self._v

    def update(self, t_s: float, p_m: np.ndarray) -> bool:
        """Feed a position sample [m] at ``t_s`` [s]; True once still for ``hold_s``."""
        p = np.asarray(p_m, dtype=float)
        t_s = float(t_s)
        if self._hist and t_s <= self._hist[-1][0]:
            return self._still_since is not None and t_s - self._still_since >= self.hold_s
        self._hist.append((t_s, p))
        while len(self._hist) > 2 and t_s - self._hist[1][0] >= self.window_s - 1e-9:
            self._hist.pop(0)
        if len(self._hist) >= 2:
            t0, p0 = self._hist[0]
            self._v = float(np.linalg.norm(p - p0)) / (t_s - t0)
        if self._v < self._speed:
            if self._still_since is None:
                self._still_since = float(t_s)
        else:
            self._still_since = None
        return self._still_since is not None and t_s - self._still_since >= self.hold_s
