"""The human-to-robot receiver's object tracker: from a detection box and an RGB-D frame to
the object's 3D pose and a grasp point (:class:`ObjectEstimate`).

The detector (any plugin of kind ``detector``; ``oracle`` or ``h2r_color``, see
:mod:`.object_color_detector`) gives a class and a box. :class:`ObjectTracker`:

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
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from fsm_handover.errors import FsmHandoverError
from fsm_handover.frames import make_T, quat_from_R

from .detection import Detection
from .object_color_detector import CLASS_COLORS, SKIN, ColorModel, hsv_image

if TYPE_CHECKING:  # the frame record only; importing sim_backends would import pybullet
    from fsm_handover.sim_backends.base import RGBDFrame


@dataclass(frozen=True)
class ClassModel:
    """What the receiver knows of a class.

    ``radius_m``: radius of the graspable part [m]; ``mass_kg``: expected mass [kg];
    ``grasp_from_top_m``: grasp point below the visible top (the end away from the hand)
    [m]; ``fit_exclude_top_m`` / ``fit_exclude_bottom_m``: lengths at the top and at the
    bottom (the hand's end) left out of the axis fit [m]: a bottle's narrower neck, and the
    part the hand's fingers hide at the sides, would tilt it.

    ``grasp_shift_m``: how far the reach moves the grasp point along the axis away from the
    human's hand [m]. At 3 cm the bottle's palm lay 2.6 cm below its body's shoulder and two
    fingertips on the neck, 0.9 and 1.9 cm above it (`lab` seed 1224462 at 30 deg); that
    bottle, and 233227757's, slid out of the grip along its axis once the person had let go.
    At 1.5 cm both succeed, but the forearm then grazed an upright bottle in CI's ideal-world
    sweep (3757552657) and the sweep's median time to grasp at 90 deg rose over 5 s, so it
    stays 3 cm pending a campaign.

    ``seek_m``: how far the reach's last leg goes on past its goal when it arrives without a
    touch [m] (the camera may put the surface nearer than it is). A thin object gets none:
    pushed on, the banana meets the thumb's base together with the palm (`lab` campaigns of
    2026-12-23: 92/100 at 60 deg with a 4 cm seek, 97/100 without).
    """

    radius_m: float
    mass_kg: float
    grasp_from_top_m: float
    fit_exclude_top_m: float = 0.0
    fit_exclude_bottom_m: float = 0.0
    seek_m: float = 0.04
    grasp_shift_m: float = 0.03


CLASS_MODELS: dict[str, ClassModel] = {
    "bottle": ClassModel(0.032, 0.30, 0.098, 0.055, 0.06),
    "banana": ClassModel(0.019, 0.15, 0.080, 0.0, 0.0, seek_m=0.0),
}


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
        """The paper's 7-D object pose (7,): position [m] and quaternion ``(x, y, z, w)``
        (:func:`~fsm_handover.frames.quat_from_R`, as in the reach environment's state)."""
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

    ``classes``: class models (radius, mass, grasp offset; default :data:`CLASS_MODELS`);
    ``colors``: the classes' colour models (default
    :data:`~.object_color_detector.CLASS_COLORS`; one per class of ``classes``);
    ``box_margin_px``: box enlargement for the object pixels [px]; ``hand_window``: the hand
    window as a multiple of the box size; ``min_pixels``: fewest object pixels;
    ``max_hand_points``: hand points kept (subsampled).
    """

    def __init__(
        self,
        classes: Mapping[str, ClassModel] | None = None,
        *,
        colors: Mapping[str, ColorModel] | None = None,
        box_margin_px: int = 3,
        hand_window: float = 1.6,
        min_pixels: int = 25,
        max_hand_points: int = 60,
    ) -> None:
        self.classes = dict(CLASS_MODELS if classes is None else classes)
        self.colors = dict(CLASS_COLORS if colors is None else colors)
        missing = sorted(set(self.classes) - set(self.colors))
        if missing:
            raise FsmHandoverError(
                f"ObjectTracker: no colour model for classes {missing}; "
                f"colour models exist for {sorted(self.colors)}"
            )
        if int(box_margin_px) < 0 or not float(hand_window) > 0.0 or int(min_pixels) < 1 \
                or int(max_hand_points) < 1:
            raise FsmHandoverError(
                "ObjectTracker: need box_margin_px >= 0, hand_window > 0, min_pixels >= 1 and "
                f"max_hand_points >= 1, got {box_margin_px!r}, {hand_window!r}, "
                f"{min_pixels!r}, {max_hand_points!r}"
            )
        self.box_margin_px = int(box_margin_px)
        self.hand_window = float(hand_window)
        self.min_pixels = int(min_pixels)
        self.max_hand_points = int(max_hand_points)

    def update(self, frame: RGBDFrame, detections: Sequence[Detection]) -> ObjectEstimate | None:
        """The estimate from one frame, or ``None`` when the object is not found."""
        dets = [d for d in detections if d.class_name in self.classes]
        if not dets:
            return None
        det = max(dets, key=lambda d: d.score)
        model = self.classes[det.class_name]
        color = self.colors[det.class_name]
        H, W = frame.depth_m.shape
        x0, y0, x1, y1 = det.box_xyxy_px
        m = self.box_margin_px
        c0, r0 = max(int(x0) - m, 0), max(int(y0) - m, 0)
        c1, r1 = min(int(np.ceil(x1)) + m + 1, W), min(int(np.ceil(y1)) + m + 1, H)
        hsv = hsv_image(frame.rgb)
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
