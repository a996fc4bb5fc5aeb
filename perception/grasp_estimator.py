"""Grasp point and shaft orientation from shaft and roller-bearing boxes plus depth.

The paper's procedure (Sec. V), generalised from its horizontal shafts to any in-plane
angle:

1. **Pairing.** A shaft box (class CSE or CSI) owns the roller-bearing (RB) boxes that
   lie mostly inside it (intersection over RB area at least ``min_rb_overlap``); the two
   highest-scored ones with distinct centres are its bearings.
2. **Axis.** The shaft axis is the image line through the two RB box centres.
3. **Which end carries the cogwheel (δ rule).** The paper measures δ, the distance
   between the shaft box's top-left corner and the left RB box, for horizontal shafts.
   For any angle the axis line is clipped to the shaft box (for a thin shaft the clipped
   segment runs from one shaft end to the other, whatever the angle), and at each end
   ``δ_i`` is the distance along the axis from bearing centre ``i`` to that end. The
   cogwheel sits beyond one bearing, so that end's gap is the larger one
   (``cogwheel_at="larger_gap"``; ``"smaller_gap"`` for the opposite geometry). Gaps
   closer than ``min_delta_diff_px`` are refused as ambiguous. For a horizontal shaft
   this is the paper's δ compared against the same distance at the other end.
4. **Grasp point** on the axis: ``p = c_plain + r (c_cog - c_plain)`` from the plain-end
   bearing centre ``c_plain`` towards the cogwheel-end one ``c_cog``, with
   ``r = grasp_ratio[class]``: 0.5 for CSE (midway), nearer the cogwheel for CSI.
5. **3D.** The depth [m] (along the optical axis) at a point is the median of the valid
   depth pixels in a thin strip centred on the point and running along the image axis
   (so that it stays on the shaft; a square window would catch the background beside a
   thin shaft). The pixel is back-projected with ``K`` to the surface point, then moved
   along the viewing ray by ``radius / sin(φ)`` (φ the angle between ray and shaft axis)
   from the surface to the axis: ``shaft_radius_m`` at the grasp point, and
   ``bearing_radius_m`` at the bearing centres. Everything is then mapped to the robot
   base frame with ``T_base_cam``.

Failures (no shaft with two bearings, ambiguous δ, no valid depth) raise
:class:`GraspEstimationError`, whose ``reason`` names the fault so that a state can turn
it into an outcome.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from fsm_handover.errors import FsmHandoverError

from ._validate import (
    check_fraction,
    check_K,
    check_positive,
    check_T,
    frozen_array,
)
from .detection import SHAFT_CLASSES, Detection

if TYPE_CHECKING:
    from fsm_handover.sim_backends.base import RGBDFrame

DEFAULT_GRASP_RATIO: dict[str, float] = {"CSE": 0.5, "CSI": 0.75}


class GraspEstimationError(FsmHandoverError):
    """No grasp could be estimated; ``reason`` is one of :data:`GraspEstimationError.REASONS`."""

    REASONS = ("no_shaft", "no_bearings", "ambiguous_orientation", "no_depth")

    def __init__(self, reason: str, message: str) -> None:
        super().__init__(f"{reason}: {message}")
        self.reason = reason


@dataclass(frozen=True, eq=False)
class ShaftImageEstimate:
    """The image-plane part of a grasp estimate (all in pixels of the detector's image).

    ``shaft``: the shaft detection used; ``rb_centers_px``: (2, 2) bearing centres, row 0
    at the plain end, row 1 at the cogwheel end; ``ends_px``: (2, 2) shaft ends along the
    axis in the same order; ``delta_px``: (2,) gap from each bearing centre to its end;
    ``p_img_grasp_px``: (2,) grasp point; ``axis_img``: (2,) unit axis pointing to the
    cogwheel; ``angle_img_rad``: its angle in [0, 2π), measured from image +x towards +y.
    """

    shaft: Detection
    bearings: tuple[Detection, Detection]
    rb_centers_px: np.ndarray
    ends_px: np.ndarray
    delta_px: np.ndarray
    p_img_grasp_px: np.ndarray
    axis_img: np.ndarray
    angle_img_rad: float

    @property
    def class_name(self) -> str:
        """The shaft's class."""
        return self.shaft.class_name


@dataclass(frozen=True, eq=False)
class GraspEstimate:
    """A grasp in the robot base frame.

    ``p_base_grasp_m``: (3,) grasp point on the shaft axis [m]; ``axis_base``: (3,) unit
    shaft axis as an unsigned line, its sign made canonical (first non-zero component of
    x, y, z positive); ``cogwheel_dir_base``: (3,) unit axis pointing
    from the plain end to the cogwheel (``±axis_base``); ``yaw_base_rad``: angle of
    ``cogwheel_dir_base`` in the base x-y plane, ``atan2(y, x)``; ``p_base_rb_m``: (2, 3)
    bearing centres on the axis, plain end first; ``depth_m``: median depth at the grasp
    pixel [m]; ``image``: the image-plane estimate; ``t_s``: capture time of the frame [s];
    ``p_base_cam_m``: (3,) camera position [m] the estimate was seen from.
    """

    class_name: str
    p_base_grasp_m: np.ndarray
    axis_base: np.ndarray
    cogwheel_dir_base: np.ndarray
    yaw_base_rad: float
    p_base_rb_m: np.ndarray
    depth_m: float
    image: ShaftImageEstimate
    t_s: float
    p_base_cam_m: np.ndarray

    def T_base_grasp(self, approach_base: np.ndarray | None = None) -> np.ndarray:
        """Grasp frame: x along ``cogwheel_dir_base``, z along the approach, at the grasp point.

        ``approach_base``: (3,) direction the gripper moves in to grasp; default the camera's
        line of sight to the grasp point. Its component along the axis is removed.
        """
        x = self.cogwheel_dir_base
        a = (
            self.p_base_grasp_m - self.p_base_cam_m
            if approach_base is None
            else np.asarray(approach_base, dtype=float)
        )
        z = a - (a @ x) * x
        if np.linalg.norm(z) < 1e-9:
            raise FsmHandoverError(f"approach {a.tolist()} is parallel to the shaft axis")
        z = z / np.linalg.norm(z)
        y = np.cross(z, x)
        T = np.eye(4)
        T[:3, :3] = np.column_stack([x, y, z])
        T[:3, 3] = self.p_base_grasp_m
        return T


def _clip_line_to_box(p0: np.ndarray, u: np.ndarray, box: np.ndarray) -> tuple[float, float] | None:
    """Parameters ``(s_min, s_max)`` where the line ``p0 + s u`` crosses ``box``, or None."""
    lo, hi = -math.inf, math.inf
    for k, (bmin, bmax) in enumerate(((box[0], box[2]), (box[1], box[3]))):
        if abs(u[k]) < 1e-12:
            if not bmin <= p0[k] <= bmax:
                return None
            continue
        s1, s2 = (bmin - p0[k]) / u[k], (bmax - p0[k]) / u[k]
        lo, hi = max(lo, min(s1, s2)), min(hi, max(s1, s2))
    return (lo, hi) if lo <= hi else None


def _canonical_sign(v: np.ndarray) -> np.ndarray:
    for c in v:
        if abs(c) > 1e-12:
            return v if c > 0 else -v
    return v


def axis_span_and_gaps(
    box: np.ndarray, c: np.ndarray, u: np.ndarray
) -> tuple[np.ndarray, tuple[float, float], np.ndarray]:
    """The δ geometry of one shaft, generalised to any in-plane angle.

    ``box``: the shaft's box (4,) [px]; ``c``: the two bearing centres (2, 2) [px] in the
    order of the unit axis ``u`` (2,). Returns ``mid`` (their midpoint), ``span`` (the
    shaft box's extent along the axis through ``mid``, as coordinates along ``u``) and
    ``delta`` (2,): the gap between each bearing centre and that end of the shaft [px].
    """
    mid = c.mean(axis=0)
    span = _clip_line_to_box(mid, u, box)
    if span is None:
        corners = np.array([[box[0], box[1]], [box[2], box[1]], [box[2], box[3]], [box[0], box[3]]])
        proj = (corners - mid) @ u
        span = (float(proj.min()), float(proj.max()))
    s0, s1 = (c - mid) @ u  # s0 < 0 < s1
    delta = np.array([max(s0 - span[0], 0.0), max(span[1] - s1, 0.0)])
    return mid, span, delta


class GraspEstimator:
    """Grasp point and shaft orientation (see the module docstring).

    ``grasp_ratio``: per shaft class, where the grasp lies between the plain-end (0) and
    cogwheel-end (1) bearing centres (merged over :data:`DEFAULT_GRASP_RATIO`);
    ``cogwheel_at``: ``"larger_gap"`` or ``"smaller_gap"``; ``min_delta_diff_px``:
    smallest gap difference accepted [px];
    ``min_rb_overlap``: fraction of an RB box inside the shaft box for it to belong to
    the shaft; ``min_bearing_sep_px``: smallest distance between the two bearing centres
    [px]; ``shaft_radius_m`` / ``bearing_radius_m``: radius [m] added from the seen
    surface to the axis at the grasp point / bearings (``bearing_radius_m=None``: same as
    the shaft); ``window_px``: half-length of the depth strip along the axis [px];
    ``strip_halfwidth_px``: its half-width across [px]; ``depth_range_m``: valid depths
    [m]; ``min_depth_samples``: fewest valid depth pixels accepted.
    """

    def __init__(
        self,
        grasp_ratio: Mapping[str, float] | None = None,
        *,
        cogwheel_at: str = "larger_gap",
        min_delta_diff_px: float = 1.0,
        min_rb_overlap: float = 0.5,
        min_bearing_sep_px: float = 4.0,
        shaft_radius_m: float = 0.0,
        bearing_radius_m: float | None = None,
        window_px: float = 6.0,
        strip_halfwidth_px: int = 1,
        depth_range_m: tuple[float, float] = (0.05, 10.0),
        min_depth_samples: int = 3,
    ) -> None:
        ratios = {**DEFAULT_GRASP_RATIO, **(grasp_ratio or {})}
        for name, r in ratios.items():
            check_fraction(r, f"grasp_ratio['{name}']")
        self.grasp_ratio = {k: float(v) for k, v in ratios.items()}
        if cogwheel_at not in ("larger_gap", "smaller_gap"):
            raise FsmHandoverError(
                f"cogwheel_at must be 'larger_gap' or 'smaller_gap', got {cogwheel_at!r}"
            )
        self.cogwheel_at = cogwheel_at
        self.min_delta_diff_px = check_positive(
            min_delta_diff_px, "min_delta_diff_px", allow_zero=True
        )
        self.min_rb_overlap = check_fraction(min_rb_overlap, "min_rb_overlap")
        self.min_bearing_sep_px = check_positive(min_bearing_sep_px, "min_bearing_sep_px")
        self.shaft_radius_m = check_positive(shaft_radius_m, "shaft_radius_m", allow_zero=True)
        self.bearing_radius_m = (
            self.shaft_radius_m
            if bearing_radius_m is None
            else check_positive(bearing_radius_m, "bearing_radius_m", allow_zero=True)
        )
        self.window_px = check_positive(window_px, "window_px", allow_zero=True)
        if int(strip_halfwidth_px) < 0:
            raise FsmHandoverError(f"strip_halfwidth_px must be >= 0, got {strip_halfwidth_px}")
        self.strip_halfwidth_px = int(strip_halfwidth_px)
        lo, hi = (float(v) for v in depth_range_m)
        if not 0 <= lo < hi:
            raise FsmHandoverError(
                f"depth_range_m must be (min, max) with 0 <= min < max, got {depth_range_m}"
            )
        self.depth_range_m = (lo, hi)
        if int(min_depth_samples) < 1:
            raise FsmHandoverError(f"min_depth_samples must be >= 1, got {min_depth_samples}")
        self.min_depth_samples = int(min_depth_samples)

    # -- image plane -------------------------------------------------------------------

    def bearings_of(
        self, shaft: Detection, detections: Sequence[Detection]
    ) -> tuple[Detection, Detection] | None:
        """The two RB detections belonging to ``shaft`` (highest scores first), or None."""
        s = shaft.box_xyxy_px
        owned = []
        for d in detections:
            if d.class_name != "RB":
                continue
            b = d.box_xyxy_px
            iw = max(0.0, min(s[2], b[2]) - max(s[0], b[0]))
            ih = max(0.0, min(s[3], b[3]) - max(s[1], b[1]))
            area = d.area_px2
            frac = (
                (iw * ih / area)
                if area > 0
                else float(s[0] <= b[0] <= s[2] and s[1] <= b[1] <= s[3])
            )
            if frac >= self.min_rb_overlap:
                owned.append(d)
        owned.sort(key=lambda d: -d.score)
        for i, first in enumerate(owned):
            for second in owned[i + 1 :]:
                if np.linalg.norm(first.center_px - second.center_px) >= self.min_bearing_sep_px:
                    return first, second
        return None

    def estimate_image(
        self, detections: Sequence[Detection], class_name: str | None = None
    ) -> ShaftImageEstimate:
        """Axis, cogwheel end and grasp pixel of the best-scored shaft with two bearings.

        ``class_name``: only consider shafts of this class (default: any of CSE, CSI that
        has a grasp ratio).
        """
        wanted = (class_name,) if class_name is not None else SHAFT_CLASSES
        shafts = sorted((d for d in detections if d.class_name in wanted), key=lambda d: -d.score)
        if not shafts:
            raise GraspEstimationError(
                "no_shaft",
                f"no detection of class {list(wanted)} among "
                f"{sorted({d.class_name for d in detections})}",
            )
        for shaft in shafts:
            if shaft.class_name not in self.grasp_ratio:
                raise GraspEstimationError(
                    "no_shaft",
                    f"no grasp_ratio for class '{shaft.class_name}'; "
                    f"known: {sorted(self.grasp_ratio)}",
                )
            pair = self.bearings_of(shaft, detections)
            if pair is not None:
                return self._from_pair(shaft, pair)
        n_rb = sum(d.class_name == "RB" for d in detections)
        raise GraspEstimationError(
            "no_bearings",
            f"none of {len(shafts)} shaft box(es) holds two distinct RB boxes "
            f"({n_rb} RB detections; min_rb_overlap={self.min_rb_overlap})",
        )

    def _from_pair(self, shaft: Detection, pair: tuple[Detection, Detection]) -> ShaftImageEstimate:
        c = np.array([pair[0].center_px, pair[1].center_px])
        u = c[1] - c[0]
        u = u / np.linalg.norm(u)
        mid, span, delta = axis_span_and_gaps(shaft.box_xyxy_px, c, u)
        if abs(delta[1] - delta[0]) < self.min_delta_diff_px or delta[0] == delta[1]:
            raise GraspEstimationError(
                "ambiguous_orientation",
                f"gaps between the bearings and the shaft ends are {delta.round(2).tolist()} px, "
                f"closer than min_delta_diff_px={self.min_delta_diff_px}",
            )
        cog = int(np.argmax(delta)) if self.cogwheel_at == "larger_gap" else int(np.argmin(delta))
        order = [1 - cog, cog]  # plain end first
        ends = np.array([mid + span[0] * u, mid + span[1] * u])
        rb = c[order]
        axis = rb[1] - rb[0]
        axis = axis / np.linalg.norm(axis)
        r = self.grasp_ratio[shaft.class_name]
        p = rb[0] + r * (rb[1] - rb[0])
        angle = math.atan2(axis[1], axis[0]) % (2 * math.pi)
        return ShaftImageEstimate(
            shaft=shaft,
            bearings=(pair[order[0]], pair[order[1]]),
            rb_centers_px=frozen_array(rb, (2, 2), "rb_centers_px"),
            ends_px=frozen_array(ends[order], (2, 2), "ends_px"),
            delta_px=frozen_array(delta[order], (2,), "delta_px"),
            p_img_grasp_px=frozen_array(p, (2,), "p_img_grasp_px"),
            axis_img=frozen_array(axis, (2,), "axis_img"),
            angle_img_rad=float(angle),
        )

    # -- depth and 3D ------------------------------------------------------------------

    def depth_at(
        self, depth_m: np.ndarray, p_px: np.ndarray, axis_img: np.ndarray, half_len_px: float
    ) -> float:
        """Median valid depth [m] in a strip along ``axis_img`` centred on ``p_px``."""
        h, w = depth_m.shape
        n_along = max(1, 2 * math.ceil(half_len_px) + 1)
        s = np.linspace(-half_len_px, half_len_px, n_along)
        perp = np.array([-axis_img[1], axis_img[0]])
        q = np.arange(-self.strip_halfwidth_px, self.strip_halfwidth_px + 1)
        pts = p_px[None, None, :] + s[:, None, None] * axis_img + q[None, :, None] * perp
        uv = np.rint(pts.reshape(-1, 2)).astype(int)
        uv = np.unique(uv, axis=0)
        inside = (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h)
        z = depth_m[uv[inside, 1], uv[inside, 0]].astype(float)
        z = z[np.isfinite(z) & (z >= self.depth_range_m[0]) & (z <= self.depth_range_m[1])]
        if len(z) < self.min_depth_samples:
            raise GraspEstimationError(
                "no_depth",
                f"only {len(z)} valid depth pixels (need {self.min_depth_samples}) around "
                f"pixel {np.round(p_px, 1).tolist()} within {self.depth_range_m} m",
            )
        return float(np.median(z))

    def estimate(
        self,
        detections: Sequence[Detection],
        depth_m: np.ndarray,
        K: np.ndarray,
        T_base_cam: np.ndarray,
        *,
        t_s: float = 0.0,
        class_name: str | None = None,
    ) -> GraspEstimate:
        """Full 3D estimate from detections and a depth image.

        ``depth_m``: (H, W) depth along the optical axis [m]; ``K``: 3x3 intrinsics [px];
        ``T_base_cam``: pose of the optical frame (x right, y down, z forward) in the base.
        """
        img = self.estimate_image(detections, class_name)
        depth = np.asarray(depth_m)
        if depth.ndim != 2:
            raise FsmHandoverError(f"depth_m must be (H, W), got shape {depth.shape}")
        K = check_K(K)
        T = check_T(T_base_cam, "T_base_cam")
        Kinv = np.linalg.inv(K)
        u = img.axis_img

        rb_half = [0.25 * float(min(b.size_px)) for b in img.bearings]
        half_lens = [
            min(self.window_px, rb_half[0]),
            min(self.window_px, rb_half[1]),
            self.window_px,
        ]
        pixels = [img.rb_centers_px[0], img.rb_centers_px[1], img.p_img_grasp_px]
        radii = [self.bearing_radius_m, self.bearing_radius_m, self.shaft_radius_m]
        zs = [self.depth_at(depth, p, u, hl) for p, hl in zip(pixels, half_lens, strict=True)]
        rays = [Kinv @ np.array([p[0], p[1], 1.0]) for p in pixels]
        surf = [z * r for z, r in zip(zs, rays, strict=True)]  # K^-1 [u v 1] has z = 1
        units = [r / np.linalg.norm(r) for r in rays]

        # First pass: rays assumed perpendicular to the axis; second pass: exact 1/sin(φ).
        pts = [p + rad * e for p, rad, e in zip(surf, radii, units, strict=True)]
        for _ in range(2):
            a = pts[1] - pts[0]
            n = np.linalg.norm(a)
            if n < 1e-9:
                raise GraspEstimationError(
                    "no_depth", "the two bearing centres back-project to the same 3D point"
                )
            a = a / n
            sin_phi = [max(math.sqrt(max(0.0, 1.0 - float(e @ a) ** 2)), 0.2) for e in units]
            pts = [
                p + rad / s * e for p, rad, s, e in zip(surf, radii, sin_phi, units, strict=True)
            ]

        R, t = T[:3, :3], T[:3, 3]
        p_base = [R @ p + t for p in pts]
        cog_dir = p_base[1] - p_base[0]
        cog_dir = cog_dir / np.linalg.norm(cog_dir)
        g = p_base[2]
        return GraspEstimate(
            class_name=img.class_name,
            p_base_grasp_m=frozen_array(g, (3,), "p_base_grasp_m"),
            axis_base=frozen_array(_canonical_sign(cog_dir), (3,), "axis_base"),
            cogwheel_dir_base=frozen_array(cog_dir, (3,), "cogwheel_dir_base"),
            yaw_base_rad=float(math.atan2(cog_dir[1], cog_dir[0])),
            p_base_rb_m=frozen_array(np.array(p_base[:2]), (2, 3), "p_base_rb_m"),
            depth_m=float(zs[2]),
            image=img,
            t_s=float(t_s),
            p_base_cam_m=frozen_array(t, (3,), "p_base_cam_m"),
        )

    def estimate_frame(
        self, detections: Sequence[Detection], frame: RGBDFrame, class_name: str | None = None
    ) -> GraspEstimate:
        """:meth:`estimate` on an ``RGBDFrame`` (``depth_m``, ``K``, ``T_base_cam``, ``t_s``)."""
        return self.estimate(
            detections,
            frame.depth_m,
            frame.K,
            frame.T_base_cam,
            t_s=frame.t_s,
            class_name=class_name,
        )
