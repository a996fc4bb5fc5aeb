"""A colour-segmentation shaft detector: OpenCV only, no learned weights.

Registered as detector plugin ``"color"``. It finds the shafts of
:mod:`fsm_handover.sim_backends.assets` (steel body, two gold roller bearings, a green
cogwheel near one end, a collar at the other: dark steel on the CSE, magenta on the CSI)
at any in-plane angle and scale:

1. **Masks** (HSV, OpenCV's full-range hue 0-255): *gold* (bearings), *green*
   (cogwheel), *mark* (the CSI's magenta flange), *grey* (steel: low saturation). A
   label image holds 1 = gold, 2 = green, 3 = grey, 4 = mark, 0 = anything else.
2. **Axis candidates** (on a half-resolution copy of the masks). Grey connected
   components that touch a gold or green one are pieces of shaft bodies cut apart by the
   bearings and the cogwheel; elongated ones are line segments (centroid, direction and
   width from their second moments). Collinear segments are merged into one axis line
   (their moments pooled).
3. **Profile.** Along each line the full-resolution label image is sampled in a thin
   strip across the axis. Runs of gold are bearings; a pair of gold runs with steel
   between them is a shaft, its bearing spacing ``S`` [px] the scale. The cogwheel is the
   green run 0.35-0.9 S beyond one bearing; failing that the mark run, which sits at the
   plain end; failing both, the larger overhang is the cogwheel end (as the paper's δ
   rule). The shaft ends are where the shaft labels stop. The axis is then refitted
   through the two bearings' gold centroids and the profile read again. With more than
   one shaft found, every profile is read a third time knowing the neighbours: a green
   or mark blob counts for a shaft only if its centroid lies nearer to that shaft's axis
   than to the others' (its long side, the part's diameter, across the axis), so that a
   touching neighbour's cogwheel or flange is not taken for this shaft's.
4. **Class.** With ``collar_mark`` (default) mark pixels 0.3-0.8 S beyond the plain
   bearing (the CSI's flange sits at 0.47-0.55 S) make a CSI, none a CSE. Without it
   (``collar_mark=False``) a scale-free geometric vote: where the collar's inner edge
   (the steel gets wider or darker) lies between the plain bearing and the plain end,
   about half way on a CSE (0.29 S of 0.58 S) and near the end on a CSI (0.47 S of
   0.55 S). With both collars dark steel (the original
   assets) geometry alone misclassified 12 of 312 shafts (3.8 %) on rendered views up
   to 35° tilt (the collars' faces shift the edge and the end), which is why the CSI's
   flange is now magenta; the geometric vote is kept as a fallback.
5. **Boxes.** RB: the gold pixels near each bearing (a pixel goes to the bearing in
   whose neighbourhood it lies deepest, which splits touching bearings); CSE/CSI: the
   bearings plus the labelled pixels of the shaft's two end pieces (those nearer to
   another shaft's axis excluded). Both axis-aligned, like the ground truth.
   :meth:`ColorDetector.detect_shafts` also returns each shaft with its own two bearings
   in order and its cogwheel end (:class:`ShaftFinding`), for the grasp pipeline.

Scores lie in [0, 1] and grow with how complete the pattern is (cogwheel found on one
side, steel between the bearings, ends where the geometry expects them, a clear class
cue). Gold blobs that no shaft claims are reported as RB with a lower score.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np

from fsm_handover.errors import FsmHandoverError
from fsm_handover.plugins import register

from ._validate import check_rgb
from .detection import Detection

GOLD, GREEN, GREY, MARK = 1, 2, 3, 4

SHAFT_RATIOS = {
    "CSE": {
        "plain_end": 0.583,
        "cog_end": 0.917,
        "cog": 0.625,
        "collar": 0.292,
        "collar_in": 0.292,
    },
    "CSI": {"plain_end": 0.55, "cog_end": 0.95, "cog": 0.60, "collar": 0.08, "collar_in": 0.47},
}
"""Scale-free shaft geometry: distances from a bearing centre in units of the bearing
spacing S. ``plain_end`` / ``cog_end``: shaft tip beyond the plain / cogwheel bearing;
``cog``: cogwheel centre beyond the cogwheel bearing; ``collar``: collar length;
``collar_in``: collar inner edge beyond the plain bearing (see
:func:`shaft_ratios_from_specs`)."""

COLLAR_RATIO_THRESHOLD = 0.55
"""Geometric vote: collar inner edge's distance from the plain bearing over the plain
overhang; below it a CSE, above it a CSI."""


def shaft_ratios_from_specs() -> dict[str, dict[str, float]]:
    """:data:`SHAFT_RATIOS` recomputed from the backend's ``ShaftSpec`` geometry."""
    from fsm_handover.sim_backends.assets import SHAFT_SPECS

    out = {}
    for name, spec in SHAFT_SPECS.items():
        b0, b1 = spec.bearing_s_m
        s = b1 - b0
        collar = spec.part("collar")
        out[name] = {
            "plain_end": (b0 + spec.length_m / 2) / s,
            "cog_end": (spec.length_m / 2 - b1) / s,
            "cog": (spec.cogwheel_s_m - b1) / s,
            "collar": collar.length_m / s,
            "collar_in": (b0 - collar.s_range_m[1]) / s,
        }
    return out


@dataclass(frozen=True)
class _Line:
    """An axis hypothesis: point ``c`` (2,), unit direction ``u`` (2,), body width ``w``
    [px] and the extent ``(t0, t1)`` of its grey pieces along ``u`` [px]."""

    c: np.ndarray
    u: np.ndarray
    w: float
    t0: float
    t1: float


@dataclass
class ShaftHypothesis:
    """A shaft found along a line, in profile coordinates ``t`` [px] along ``u`` from ``c``.

    ``u`` points from the plain bearing to the cogwheel bearing; ``t_rb``: (plain, cog)
    bearing centres; ``half_rb``: half-lengths of their gold runs; ``t_ends``: (plain end,
    cog end); ``S``: bearing spacing [px]; ``cog_found``: the cogwheel was seen;
    ``mark_px``: mark samples at the plain end; ``features``: the geometric class cues.
    """

    c: np.ndarray
    u: np.ndarray
    w: float
    t_rb: tuple[float, float]
    half_rb: tuple[float, float]
    t_ends: tuple[float, float]
    S: float
    class_name: str
    score: float
    cog_found: bool
    mark_px: int = 0
    features: dict[str, float] = field(default_factory=dict)

    def point(self, t: float) -> np.ndarray:
        """Image point [px] at profile coordinate ``t``."""
        return self.c + t * self.u


@dataclass(frozen=True, eq=False)
class ShaftFinding:
    """A detected shaft with its own two bearings, plain-end bearing first.

    ``cog_end_px``: (2,) image point of the shaft's cogwheel-end tip [px];
    ``cogwheel_seen``: the cogwheel's green was found (else the end comes from the
    collar mark or the larger overhang).
    """

    shaft: Detection
    bearings: tuple[Detection, Detection]
    cog_end_px: np.ndarray
    cogwheel_seen: bool


def _runs(labels: np.ndarray) -> list[tuple[int, int, int]]:
    """Run-length encoding: (value, start index, end index exclusive)."""
    if len(labels) == 0:
        return []
    change = np.flatnonzero(np.diff(labels)) + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change, [len(labels)]])
    return [(int(labels[s]), int(s), int(e)) for s, e in zip(starts, ends, strict=True)]


@register("detector", "color")
class ColorDetector:
    """HSV colour-segmentation detector of CSE, CSI and RB (see the module docstring).

    ``gold_hue``, ``green_hue``, ``mark_hue``: (low, high) hue ranges on OpenCV's full
    0-255 scale of pixels at least ``min_colour_s`` saturated and ``min_colour_v`` bright;
    ``grey_max_s``: largest saturation of steel; ``min_v``: darkest steel;
    ``collar_mark``: classify by the CSI's coloured flange (False: by the geometric
    vote); ``min_mark_px``: mark samples needed at the plain end; ``min_rb_px``: smallest
    bearing gold area [px]; ``loose_rb_score``: score factor of gold blobs no shaft claims.
    """

    def __init__(
        self,
        *,
        gold_hue: tuple[int, int] = (16, 54),
        green_hue: tuple[int, int] = (78, 120),
        mark_hue: tuple[int, int] = (196, 238),
        min_colour_s: int = 120,
        min_colour_v: int = 18,
        grey_max_s: int = 105,
        min_v: int = 12,
        collar_mark: bool = True,
        min_mark_px: int = 3,
        min_rb_px: int = 12,
        loose_rb_score: float = 0.3,
    ) -> None:
        hues = {"gold_hue": gold_hue, "green_hue": green_hue, "mark_hue": mark_hue}
        for name, (lo, hi) in hues.items():
            if not 0 <= int(lo) <= int(hi) <= 255:
                raise FsmHandoverError(f"{name} must be (low, high) in 0..255, got {(lo, hi)}")
        for name, v in (
            ("min_colour_s", min_colour_s),
            ("min_colour_v", min_colour_v),
            ("grey_max_s", grey_max_s),
            ("min_v", min_v),
        ):
            if not 0 <= int(v) <= 255:
                raise FsmHandoverError(f"{name} must lie in [0, 255], got {v}")
        if int(grey_max_s) >= int(min_colour_s):
            raise FsmHandoverError(
                f"grey_max_s ({grey_max_s}) must be below min_colour_s ({min_colour_s})"
            )
        if not 0.0 <= loose_rb_score <= 1.0:
            raise FsmHandoverError(f"loose_rb_score must lie in [0, 1], got {loose_rb_score}")
        if int(min_rb_px) < 1 or int(min_mark_px) < 1:
            raise FsmHandoverError(
                f"min_rb_px and min_mark_px must be >= 1, got {min_rb_px}, {min_mark_px}"
            )
        lut = np.zeros(256, dtype=np.uint8)
        for (lo, hi), value in ((gold_hue, GOLD), (green_hue, GREEN), (mark_hue, MARK)):
            lut[int(lo) : int(hi) + 1] = value
        self._hue_lut = lut
        self.gold_hue, self.green_hue, self.mark_hue = gold_hue, green_hue, mark_hue
        self.min_colour_s = int(min_colour_s)
        self.min_colour_v = int(min_colour_v)
        self.grey_max_s = int(grey_max_s)
        self.min_v = int(min_v)
        self.collar_mark = bool(collar_mark)
        self.min_mark_px = int(min_mark_px)
        self.min_rb_px = int(min_rb_px)
        self.loose_rb_score = float(loose_rb_score)
        self._kernel = None
        self.last_shafts: list[ShaftHypothesis] = []
        self.last_findings: list[ShaftFinding] = []

    def setup(self) -> None:
        """Nothing to load; builds the morphology kernel."""
        import cv2

        self._kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (3, 3))

    # -- masks -----------------------------------------------------------------------------

    def _masks(self, rgb: np.ndarray):
        """(V channel, gold, green, grey masks (0/255), label image) of an RGB image."""
        import cv2

        hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV_FULL)
        H, S, V = cv2.split(hsv)
        colour = cv2.bitwise_and(
            cv2.threshold(S, self.min_colour_s - 1, 255, cv2.THRESH_BINARY)[1],
            cv2.threshold(V, self.min_colour_v - 1, 255, cv2.THRESH_BINARY)[1],
        )
        grey = cv2.bitwise_and(
            cv2.threshold(S, self.grey_max_s, 255, cv2.THRESH_BINARY_INV)[1],
            cv2.threshold(V, self.min_v - 1, 255, cv2.THRESH_BINARY)[1],
        )
        label = cv2.bitwise_or(
            cv2.bitwise_and(cv2.LUT(H, self._hue_lut), colour), cv2.bitwise_and(grey, GREY)
        )
        gold = cv2.compare(label, GOLD, cv2.CMP_EQ)
        green = cv2.compare(label, GREEN, cv2.CMP_EQ)
        return V, gold, green, grey, label

    def _lines(self, gold, green, grey) -> list[_Line]:
        """Axis lines from the grey pieces touching gold or green (half resolution)."""
        import cv2

        h, w = grey.shape
        half = (w // 2, h // 2)
        grey2 = cv2.resize(grey, half, interpolation=cv2.INTER_NEAREST)
        gg2 = cv2.resize(cv2.bitwise_or(gold, green), half, interpolation=cv2.INTER_AREA)
        gg2 = cv2.dilate(gg2, self._kernel)
        n, lab, stats, _ = cv2.connectedComponentsWithStatsWithAlgorithm(
            grey2, 8, cv2.CV_32S, cv2.CCL_GRANA
        )
        if n <= 1:
            return []
        adj = np.bincount(lab[gg2 > 0], minlength=n)
        areas = stats[:, cv2.CC_STAT_AREA]
        cand = np.flatnonzero((adj > 0) & (areas >= 6) & (areas <= 15000))
        cand = cand[cand > 0]
        segs = []
        for k in cand:
            area = float(areas[k])
            x, y, bw, bh = stats[k, :4]
            m = cv2.moments((lab[y : y + bh, x : x + bw] == k).view(np.uint8), binaryImage=True)
            mu20, mu02, mu11 = m["mu20"] / area, m["mu02"] / area, m["mu11"] / area
            tr, det = mu20 + mu02, mu20 * mu02 - mu11 * mu11
            disc = math.sqrt(max(tr * tr / 4 - det, 0.0))
            l1, l2 = tr / 2 + disc, max(tr / 2 - disc, 1e-3)
            if l1 / l2 < 1.8**2:
                continue
            ang = 0.5 * math.atan2(2 * mu11, mu20 - mu02)
            # full-resolution coordinates (pixel centres): x_full = 2 x_half + 0.5
            c = 2.0 * np.array([x + m["m10"] / area, y + m["m01"] / area]) + 0.5
            cov = 4.0 * np.array([[mu20, mu11], [mu11, mu02]])
            segs.append((4.0 * area, c, ang, 2 * math.sqrt(12 * l1), 2 * math.sqrt(12 * l2), cov))
        segs.sort(key=lambda s: -s[0])
        clusters: list[tuple[np.ndarray, np.ndarray, float, list]] = []
        for seg in segs:
            _, c, ang, _, width, _ = seg
            for cu, cc, cw, members in clusters:
                d_ang = abs(math.remainder(ang - math.atan2(cu[1], cu[0]), math.pi))
                off = abs((c - cc) @ np.array([-cu[1], cu[0]]))
                if d_ang < math.radians(8.0) and off < max(0.6 * cw, 3.0):
                    members.append(seg)
                    break
            else:
                clusters.append((np.array([math.cos(ang), math.sin(ang)]), c, width, [seg]))
        lines = []
        for _, _, width, members in clusters:
            M = sum(s[0] for s in members)
            C = sum(s[0] * s[1] for s in members) / M
            cov = np.zeros((2, 2))
            for area, c, _, _, _, cv in members:
                d = c - C
                cov += area * (cv + np.outer(d, d))
            _, evecs = np.linalg.eigh(cov / M)
            u = evecs[:, 1]
            ts = [((s[1] - C) @ u, s[3]) for s in members]
            t0 = min(t - length / 2 for t, length in ts)
            t1 = max(t + length / 2 for t, length in ts)
            lines.append(_Line(C, u, float(width), float(t0), float(t1)))
        return lines

    # -- profiles --------------------------------------------------------------------------

    @staticmethod
    def _sample(label, V, c, u, t, q):
        """Labels and values at ``c + t u + q n`` (T, Q); outside the image: label 0."""
        h, w = label.shape
        n = np.array([-u[1], u[0]])
        xi = np.rint(c[0] + t[:, None] * u[0] + q[None, :] * n[0]).astype(np.int32)
        yi = np.rint(c[1] + t[:, None] * u[1] + q[None, :] * n[1]).astype(np.int32)
        inside = (xi >= 0) & (xi < w) & (yi >= 0) & (yi < h)
        xi = np.clip(xi, 0, w - 1)
        yi = np.clip(yi, 0, h - 1)
        lab = np.where(inside, label[yi, xi], 0)
        val = np.where(inside, V[yi, xi], 0) if V is not None else None
        return lab, val

    def _profile(self, label, c, u, w, t0, t1):
        """Per-sample class along the line (the majority in a 5-sample strip across) and
        whether any sample of the strip is mark (a flange partly hidden by a neighbour)."""
        t = np.arange(t0, t1 + 0.5, 1.0)
        hq = max(0.3 * w, 0.6)
        lab, _ = self._sample(label, None, c, u, t, np.linspace(-hq, hq, 5))
        counts = np.stack([(lab == k).sum(axis=1) for k in (GOLD, GREEN, GREY, MARK)], axis=1)
        cls = np.where(counts.max(axis=1) >= 3, counts.argmax(axis=1) + 1, 0)
        return t, cls, counts[:, 3] > 0

    def _parse(self, label, V, line: _Line, owners=None) -> list[ShaftHypothesis]:
        """Shafts along one line (pairs of gold runs with steel between).

        ``owners``: ``({kind: (blob labels, centroids)}, other shafts)``; a green or mark run
        then counts only if its blob's centroid is nearer to this line than to the axis
        of every other shaft (a neighbour's cogwheel or flange beside this shaft's end).
        """
        span = line.t1 - line.t0
        t, cls, any_mark = self._profile(
            label, line.c, line.u, line.w, line.t0 - 1.4 * span - 10, line.t1 + 1.4 * span + 10
        )
        merged: list[list[int]] = []
        for k, s, e in _runs(cls):
            if k != GOLD or e - s < 2:
                continue
            if merged and s - merged[-1][1] <= 2:  # one or two stray samples inside
                merged[-1][1] = e
            else:
                merged.append([s, e])
        out = []
        for i in range(len(merged)):
            for j in range(i + 1, min(i + 3, len(merged))):
                sh = self._shaft_from_runs(
                    label, V, t, cls, any_mark, merged[i], merged[j], line, owners
                )
                if sh is not None:
                    out.append(sh)
        return out

    def _shaft_from_runs(
        self, label, V, t, cls, any_mark, ga, gb, line: _Line, owners=None
    ) -> ShaftHypothesis | None:
        ta = 0.5 * (t[ga[0]] + t[ga[1] - 1])
        tb = 0.5 * (t[gb[0]] + t[gb[1] - 1])
        S = tb - ta
        la, lb = ga[1] - ga[0], gb[1] - gb[0]
        if S < 12 or not 0.4 <= la / lb <= 2.5 or max(la, lb) > 0.7 * S:
            return None
        mid = cls[ga[1] : gb[0]]
        if len(mid) < 2:
            return None
        grey_frac = float(np.mean(mid == GREY))
        if grey_frac < 0.6 or np.mean(mid == GREEN) > 0.1 or np.mean(mid == GOLD) > 0.1:
            return None

        def beyond(edge: int, direction: int, kind: int, limit_S: float) -> tuple[float, int]:
            """(distance in S from the bearing centre to the first run of ``kind``, its
            length) within ``limit_S``; (nan, 0) if none before another bearing."""
            centre = tb if direction > 0 else ta
            idx = edge + direction * np.arange(int(limit_S * S))
            idx = idx[(idx >= 0) & (idx < len(cls))]
            seg = np.where(any_mark[idx], MARK, cls[idx]) if kind == MARK else cls[idx]
            hits = np.flatnonzero(seg == kind)
            if len(hits) == 0:
                return math.nan, 0
            golds = np.flatnonzero(seg == GOLD)
            if len(golds) and golds[0] < hits[0]:
                if abs(t[edge + direction * golds[0]] - centre) > 0.5 * S:
                    return math.nan, 0
            first = hits[0]
            run_end = first
            while run_end + 1 < len(seg) and seg[run_end + 1] == kind:
                run_end += 1
            mid_k = edge + direction * ((first + run_end) // 2)
            p_run = line.c + t[mid_k] * line.u
            if owners is not None and not self._owns(owners, kind, line, p_run, S):
                return math.nan, 0
            return abs(t[mid_k] - centre) / S, int(run_end - first + 1)

        def extent(edge: int, direction: int, limit_S: float) -> float:
            """Distance [px] from the bearing centre to where the shaft labels stop."""
            centre = tb if direction > 0 else ta
            lim = int(limit_S * S)
            last, gap, k = edge - direction, 0, edge
            while 0 <= k < len(cls) and abs(k - edge) <= lim:
                if cls[k] != 0:
                    last, gap = k, 0
                else:
                    gap += 1
                    if gap > 2:
                        break
                k += direction
            return abs(t[last] - centre) + 0.5

        ca, _ = beyond(ga[0] - 1, -1, GREEN, 1.0)
        cb, _ = beyond(gb[1], +1, GREEN, 1.0)
        ok_a = 0.35 <= ca <= 0.9
        ok_b = 0.35 <= cb <= 0.9
        if ok_a and ok_b:  # green on both sides: another shaft's cogwheel lies on the line
            fa = self._cog_fit(label, line, ta - ca * S, S)
            fb = self._cog_fit(label, line, tb + cb * S, S)
            if abs(fa - fb) > 0.1:
                ok_a = fa > fb
            else:
                ok_a = abs(ca - 0.61) < abs(cb - 0.61)
            ok_b = not ok_a
        ea = extent(ga[0] - 1, -1, 1.3)
        eb = extent(gb[1], +1, 1.3)

        def mark_at_end(direction: int, e_px: float) -> int:
            """Mark pixels where a CSI's flange sits: 0.3-0.8 S beyond the bearing (0.47-
            0.55 S, perspective allowed for), within 0.3 S of the axis. Without ``owners``
            they must also lie before the shaft's measured end (+0.1 S); with them, in
            blobs nearer to this axis than to the other shafts'."""
            centre = tb if direction > 0 else ta
            hi = 0.8 * S if owners is not None else min(0.8 * S, e_px + 0.1 * S)
            return self._mark_pixels(label, line, centre, direction, S, hi, owners)

        ma = mark_at_end(-1, ea)
        mb = mark_at_end(+1, eb)
        if ok_a != ok_b:
            cog_b, cog_found = ok_b, True
        elif max(ma, mb) >= self.min_mark_px and min(ma, mb) == 0:
            cog_b, cog_found = ma > 0, False  # the mark sits at the plain end
        else:  # the larger overhang is the cogwheel end (the δ rule)
            cog_b, cog_found = eb >= ea, False
        if cog_b:
            u, t_rb, half = line.u, (ta, tb), (0.5 * la, 0.5 * lb)
            e_plain, e_cog, mark = ea, eb, ma
        else:
            u, t_rb, half = -line.u, (-tb, -ta), (0.5 * lb, 0.5 * la)
            e_plain, e_cog, mark = eb, ea, mb
        c = np.asarray(line.c, dtype=float)
        feats: dict[str, float] = {}
        if self.collar_mark:
            name = "CSI" if mark >= self.min_mark_px else "CSE"
            margin = 1.0 if (mark >= self.min_mark_px or mark == 0) else 0.5
        else:
            name, margin, feats = self._classify_geometry(
                label, V, c + t_rb[0] * u, -u, S, half[0], e_plain
            )
        end_ok = 0
        exp_plain = SHAFT_RATIOS[name]["plain_end"] * S
        exp_cog = SHAFT_RATIOS[name]["cog_end"] * S
        if abs(e_plain - exp_plain) > 0.2 * S:
            e_plain = exp_plain
        else:
            end_ok += 1
        if abs(e_cog - exp_cog) > 0.2 * S:
            e_cog = exp_cog
        else:
            end_ok += 1
        score = 0.35 + 0.25 * float(cog_found) + 0.15 * grey_frac + 0.05 * end_ok + 0.15 * margin
        return ShaftHypothesis(
            c=c,
            u=np.asarray(u, dtype=float),
            w=line.w,
            t_rb=t_rb,
            half_rb=half,
            t_ends=(t_rb[0] - e_plain, t_rb[1] + e_cog),
            S=float(S),
            class_name=name,
            score=float(min(max(score, 0.0), 1.0)),
            cog_found=cog_found,
            mark_px=int(mark),
            features=feats,
        )

    def _owns(self, owners, kind: int, line: _Line, p: np.ndarray, S: float) -> bool:
        """Is the ``kind`` (green/mark) blob at ``p`` this line's rather than another
        shaft's (see :meth:`_blob_is_mine`)?"""
        by_kind, others = owners
        if not others or kind not in by_kind:
            return True
        blobs, _, _, (ox, oy) = by_kind[kind]
        h, w = blobs.shape
        x, y = int(round(p[0])) - ox, int(round(p[1])) - oy
        patch = blobs[max(y - 1, 0) : min(y + 2, h), max(x - 1, 0) : min(x + 2, w)]
        ids = patch[patch > 0]
        if len(ids) == 0:
            return True
        return self._blob_is_mine(by_kind[kind], int(np.bincount(ids).argmax()), line, S, others)

    def _blob_is_mine(self, blobs_cents, b: int, line: _Line, S: float, others) -> bool:
        """A cogwheel or flange blob belongs to the shaft whose axis passes nearest to its
        centroid, each distance [px] plus a penalty of 0.3 S times the cosine between the
        blob's long side (the part's diameter) and that axis, for elongated blobs."""
        import cv2

        blobs, cents, stats, _ = blobs_cents
        c = cents[b]
        x, y, bw, bh = stats[b, :4]
        m = cv2.moments((blobs[y : y + bh, x : x + bw] == b).view(np.uint8), binaryImage=True)
        e, elong = None, 0.0
        if m["m00"] > 5:
            mu20, mu02, mu11 = (m[k] / m["m00"] for k in ("mu20", "mu02", "mu11"))
            tr, det = mu20 + mu02, mu20 * mu02 - mu11 * mu11
            disc = math.sqrt(max(tr * tr / 4 - det, 0.0))
            l1, l2 = tr / 2 + disc, max(tr / 2 - disc, 1e-6)
            ang = 0.5 * math.atan2(2 * mu11, mu20 - mu02)
            e = np.array([math.cos(ang), math.sin(ang)])
            elong = float(np.clip((math.sqrt(l1 / l2) - 1.0) / 0.5, 0.0, 1.0))

        def cost(dist: float, u: np.ndarray, S: float) -> float:
            return dist + (0.3 * S * elong * abs(float(e @ u)) if e is not None else 0.0)

        n = np.array([-line.u[1], line.u[0]])
        mine = cost(abs((c - line.c) @ n), line.u, S)
        theirs = min(cost(float(self._seg_dist(c[None, :], o)[0]), o.u, o.S) for o in others)
        return mine <= theirs

    def _mark_pixels(self, label, line: _Line, t_c, direction, S, hi, owners) -> int:
        """Mark pixels at ``t_c + direction * [0.3 S, hi]`` along the line within 0.3 S of
        it (in blobs this line owns, with ``owners``)."""
        lo, q_max = 0.3 * S, 0.3 * S
        if hi <= lo:
            return 0
        h, w = label.shape
        ends = np.array([line.c + (t_c + direction * d) * line.u for d in (lo, hi)])
        x0 = int(max(ends[:, 0].min() - q_max - 1, 0))
        x1 = int(min(ends[:, 0].max() + q_max + 2, w))
        y0 = int(max(ends[:, 1].min() - q_max - 1, 0))
        y1 = int(min(ends[:, 1].max() + q_max + 2, h))
        if x1 <= x0 or y1 <= y0:
            return 0
        ys, xs = np.nonzero(label[y0:y1, x0:x1] == MARK)
        if len(xs) == 0:
            return 0
        pts = np.column_stack([xs + x0, ys + y0]).astype(float)
        d = pts - line.c
        tt = direction * (d @ line.u - t_c)
        qq = np.abs(d @ np.array([-line.u[1], line.u[0]]))
        sel = (tt >= lo) & (tt <= hi) & (qq <= q_max)
        if owners is not None and np.any(sel) and MARK in owners[0]:
            blobs, _, _, (ox, oy) = owners[0][MARK]
            ids = blobs[pts[sel, 1].astype(int) - oy, pts[sel, 0].astype(int) - ox]
            keep = np.zeros(len(ids), dtype=bool)
            for b in np.unique(ids):
                keep[ids == b] = not owners[1] or self._blob_is_mine(
                    owners[0][MARK], int(b), line, S, owners[1]
                )
            return int(keep.sum())
        return int(sel.sum())

    @staticmethod
    def _cog_fit(label, line: _Line, t_cog: float, S: float) -> float:
        """How well the green blob at ``t_cog`` on the line looks like this shaft's own
        cogwheel: its long side (the gear's diameter) lies across the axis. 1: across,
        0: along, 0.5 for a round blob (no evidence)."""
        h, w = label.shape
        p = line.c + t_cog * line.u
        r = 0.4 * S + 2
        x0, x1 = int(max(p[0] - r, 0)), int(min(p[0] + r + 1, w))
        y0, y1 = int(max(p[1] - r, 0)), int(min(p[1] + r + 1, h))
        if x1 <= x0 or y1 <= y0:
            return 0.5
        ys, xs = np.nonzero(label[y0:y1, x0:x1] == GREEN)
        if len(xs) < 6:
            return 0.5
        pts = np.column_stack([xs, ys]).astype(float)
        evals, evecs = np.linalg.eigh(np.cov(pts.T))
        if evals[0] <= 0 or evals[1] / evals[0] < 1.3**2:
            return 0.5
        n = np.array([-line.u[1], line.u[0]])
        return float(abs(evecs[:, 1] @ n))

    def _classify_geometry(self, label, V, p_plain, u_out, S, half_plain, e_plain):
        """Class, a vote margin in [0, 1] and the cues, from the collar's inner edge.

        ``p_plain``: plain bearing centre [px]; ``u_out``: unit axis towards the plain end;
        ``S``: bearing spacing [px]; ``half_plain``: half-length of its gold run [px];
        ``e_plain``: measured distance from the bearing centre to the end [px].

        The edge is where the steel, going outwards, gets wider (the collars are 1.46x /
        1.75x the body's diameter) or darker (largest drop of brightness). Its distance
        from the bearing over the distance to the end is about 0.5 on a CSE and 0.85 on a
        CSI; seeing the collar's inner face moves the edge inwards and seeing its outer
        face moves the end outwards, so the measured ratios spread over about 0.26-0.50
        (CSE) and 0.52-0.86 (CSI).
        """
        qh = max(int(round(0.35 * S)), 3)
        q = np.arange(-qh, qh + 1, dtype=float)
        ci = qh
        t_in = np.arange(-0.45 * S, -(half_plain + 1.0), 1.0)
        t_out = np.arange(half_plain + 1.0, e_plain + 0.12 * S, 1.0)
        feats: dict[str, float] = {}
        if len(t_out) < 4 or len(t_in) < 3:
            return "CSE", 0.0, feats
        lab, val = self._sample(label, V, p_plain, u_out, np.concatenate([t_in, t_out]), q)
        G = (lab == GREY) | (lab == MARK)
        Gc = G.copy()
        Gc[:, ci] = G[:, ci - 2 : ci + 3].any(axis=1)
        right = np.cumprod(Gc[:, ci:], axis=1).sum(axis=1)
        left = np.cumprod(Gc[:, ci::-1], axis=1).sum(axis=1)
        width = np.maximum(left + right - 1, 0).astype(float)
        kc = max(1, int(round(0.05 * S)))
        cen_g = G[:, ci - kc : ci + kc + 1]
        n_g = cen_g.sum(axis=1)
        cen_v = np.where(cen_g, val[:, ci - kc : ci + kc + 1], 0).astype(float).sum(axis=1)
        vc = np.where(n_g > 0, cen_v / np.maximum(n_g, 1), np.nan)
        n_in = len(t_in)
        w_body = float(np.median(width[:n_in]))
        fin = np.isfinite(vc[:n_in])
        v_ref = float(np.median(vc[:n_in][fin])) if np.any(fin) else math.nan
        if w_body < 1.5 or not v_ref > 0:
            return "CSE", 0.0, feats
        w_out, v_out = width[n_in:], vc[n_in:]
        wide = np.flatnonzero(w_out >= 0.5 * w_body)
        e = max(float(t_out[wide[-1]] + 0.5) if len(wide) else float(e_plain), 1.0)
        big = w_out >= 1.2 * w_body
        two = np.flatnonzero(big[:-1] & big[1:])
        if len(two):
            feats["r_w"] = float(t_out[two[0]]) / e
        vv = np.concatenate([[1.0, 1.0], v_out / v_ref])
        pairs_b = np.stack([vv[:-3], vv[1:-2]])
        pairs_a = np.stack([vv[2:-1], vv[3:]])
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # all-nan pairs
            drop = np.nanmean(pairs_b, axis=0) - np.nanmean(pairs_a, axis=0)
        drop = np.where(np.isfinite(drop), drop, -np.inf)
        if len(drop):
            k = int(np.argmax(drop))
            if drop[k] >= 0.08:
                feats["r_v"] = float(t_out[k]) / e
        rs = [feats[k] for k in ("r_w", "r_v") if k in feats]
        if not rs:
            return "CSE", 0.0, feats
        ratio = float(np.mean(rs))
        feats["ratio"] = ratio
        vote = (COLLAR_RATIO_THRESHOLD - ratio) / 0.1
        return ("CSE" if vote > 0 else "CSI"), float(min(abs(vote), 1.0)), feats

    # -- boxes -----------------------------------------------------------------------------

    @staticmethod
    def _dedupe(shafts: list[ShaftHypothesis]) -> list[ShaftHypothesis]:
        """Drop hypotheses sharing a bearing with a better-scored one."""
        kept: list[ShaftHypothesis] = []
        for s in sorted(shafts, key=lambda s: -s.score):
            pa = [s.point(tr) for tr in s.t_rb]
            if not any(
                min(np.linalg.norm(a - b) for a in pa for b in (k.point(tr) for tr in k.t_rb))
                < 0.15 * max(s.S, k.S)
                for k in kept
            ):
                kept.append(s)
        return kept

    @staticmethod
    def _seg_dist(pts: np.ndarray, s: ShaftHypothesis) -> np.ndarray:
        """Distance of points (N, 2) to the shaft's axis segment between its ends."""
        d = pts - s.c
        tt = np.clip(d @ s.u, s.t_ends[0], s.t_ends[1])
        return np.linalg.norm(d - tt[:, None] * s.u, axis=1)

    @staticmethod
    def _gold_pixels(gold, s: ShaftHypothesis, t_b: float, half: float) -> np.ndarray:
        """Gold pixels (N, 2) in the bearing's window around ``t_b``."""
        h, w = gold.shape
        p = s.point(t_b)
        r = 0.45 * s.S + half + 2
        x0, x1 = int(max(p[0] - r, 0)), int(min(p[0] + r + 1, w))
        y0, y1 = int(max(p[1] - r, 0)), int(min(p[1] + r + 1, h))
        if x1 <= x0 or y1 <= y0:
            return np.zeros((0, 2))
        ys, xs = np.nonzero(gold[y0:y1, x0:x1])
        pts = np.column_stack([xs + x0, ys + y0]).astype(float)
        d = pts - s.c
        tt = d @ s.u - t_b
        qq = d @ np.array([-s.u[1], s.u[0]])
        keep = (np.abs(tt) <= half + 0.22 * s.S + 1.5) & (np.abs(qq) <= 0.34 * s.S + 1.5)
        return pts[keep]

    def _refine(self, label, V, s: ShaftHypothesis, gold, owners=None) -> ShaftHypothesis:
        """Axis through the two bearings' gold centroids, then the profile again
        (``owners``: see :meth:`_parse`)."""
        cents = []
        for tr, hr in zip(s.t_rb, s.half_rb, strict=True):
            pts = self._gold_pixels(gold, s, tr, hr)
            if len(pts) < 3:
                return s
            cents.append(pts.mean(axis=0))
        d = cents[1] - cents[0]
        n = float(np.linalg.norm(d))
        if n < 5:
            return s
        line = _Line(0.5 * (cents[0] + cents[1]), d / n, s.w, -0.5 * n, 0.5 * n)
        best = None
        for cand in self._parse(label, V, line, owners):
            err = min(np.linalg.norm(cand.point(cand.t_rb[0]) - c) for c in cents)
            if err < 0.3 * s.S and (best is None or cand.score > best.score):
                best = cand
        return best if best is not None else s

    def _bearing_pixels(self, gold, shafts: list[ShaftHypothesis]) -> dict:
        """Gold pixels of every bearing: each pixel goes to the bearing in whose box-shaped
        neighbourhood (along-axis half-length of its gold run, radius 0.24 S across) it
        lies deepest, so that touching bearings of two shafts are split."""
        bearings = []
        for i, s in enumerate(shafts):
            for k, (tr, hr) in enumerate(zip(s.t_rb, s.half_rb, strict=True)):
                bearings.append((i, k, s, tr, hr))
        if not bearings:
            return {}
        # candidate pixels: the union of the bearings' windows
        keys = [(i, k) for i, k, *_ in bearings]
        # (a pixel in two windows appears twice; both copies go to the same bearing)
        pts = np.vstack([self._gold_pixels(gold, s, tr, hr) for _, _, s, tr, hr in bearings])
        depth = np.empty((len(pts), len(bearings)))
        for j, (_, _, s, tr, hr) in enumerate(bearings):
            d = pts - s.c
            tt = np.abs(d @ s.u - tr) / (hr + 1.5)
            qq = np.abs(d @ np.array([-s.u[1], s.u[0]])) / (0.24 * s.S + 1.5)
            depth[:, j] = np.maximum(tt, qq)
        best = np.argmin(depth, axis=1)
        out = {}
        for j, key in enumerate(keys):
            sel = (best == j) & (depth[:, j] <= 1.6)
            out[key] = pts[sel]
        return out

    def _boxes(
        self, label, gold, shafts: list[ShaftHypothesis]
    ) -> tuple[list[Detection], list[ShaftFinding]]:
        import cv2

        h, w = label.shape
        out: list[Detection] = []
        findings: list[ShaftFinding] = []
        claimed = np.zeros_like(gold)
        rb_pixels = self._bearing_pixels(gold, shafts)
        for i, s in enumerate(shafts):
            others = [o for j, o in enumerate(shafts) if j != i]

            def mine(pts: np.ndarray, s=s, others=others) -> np.ndarray:
                if not others or len(pts) == 0:
                    return np.ones(len(pts), dtype=bool)
                d_other = np.min([self._seg_dist(pts, o) for o in others], axis=0)
                return self._seg_dist(pts, s) <= d_other

            rb_boxes = []
            rb_dets: list[Detection] = []
            for k in range(2):
                pts = rb_pixels.get((i, k), np.zeros((0, 2)))
                if len(pts) < self.min_rb_px:
                    continue
                box = np.concatenate([pts.min(axis=0) - 0.5, pts.max(axis=0) + 0.5])
                rb_boxes.append(box)
                claimed[pts[:, 1].astype(int), pts[:, 0].astype(int)] = 255
                rb_dets.append(Detection("RB", box, min(1.0, 0.3 + 0.7 * s.score)))
            out.extend(rb_dets)
            # The whole shaft: the bearings plus the labelled pixels of its two end pieces
            # (between a bearing and the shaft's end); the body between the bearings is
            # narrower than them and so never extends the box.
            parts = [b.reshape(2, 2) + np.array([[0.5], [-0.5]]) for b in rb_boxes]
            n = np.array([-s.u[1], s.u[0]])
            for ta, tb in ((s.t_ends[0] - 1.0, s.t_rb[0]), (s.t_rb[1], s.t_ends[1] + 1.0)):
                r = 0.3 * s.S + 2
                corners = np.array([s.point(ta), s.point(tb)])
                x0 = int(max(corners[:, 0].min() - r, 0))
                x1 = int(min(corners[:, 0].max() + r + 1, w))
                y0 = int(max(corners[:, 1].min() - r, 0))
                y1 = int(min(corners[:, 1].max() + r + 1, h))
                if x1 <= x0 or y1 <= y0:
                    continue
                sub = label[y0:y1, x0:x1]
                ys, xs = np.nonzero((sub == GREY) | (sub == GREEN) | (sub == MARK))
                if len(xs) == 0:
                    continue
                pts = np.column_stack([xs + x0, ys + y0]).astype(float)
                d = pts - s.c
                tt = d @ s.u
                qq = np.abs(d @ n)
                lim_q = np.where(sub[ys, xs] == GREY, 0.23 * s.S, 0.3 * s.S) + 1.0
                pts = pts[(tt >= ta) & (tt <= tb) & (qq <= lim_q)]
                parts.append(pts[mine(pts)])
            P = np.vstack([p for p in parts if len(p)]) if any(len(p) for p in parts) else None
            if P is None:
                continue
            box = np.concatenate([P.min(axis=0) - 0.5, P.max(axis=0) + 0.5])
            shaft_det = Detection(s.class_name, box, s.score)
            out.append(shaft_det)
            if len(rb_dets) == 2:
                findings.append(
                    ShaftFinding(
                        shaft_det, (rb_dets[0], rb_dets[1]), s.point(s.t_ends[1]), s.cog_found
                    )
                )
        # gold blobs no shaft claimed
        rest = cv2.bitwise_and(gold, cv2.bitwise_not(claimed))
        pts = cv2.findNonZero(rest)
        if pts is not None and len(pts) >= 3 * self.min_rb_px:
            x, y, bw, bh = cv2.boundingRect(pts)
            n, _, stats, _ = cv2.connectedComponentsWithStats(
                rest[y : y + bh, x : x + bw], connectivity=8
            )
            for k in range(1, n):
                sx, sy, sw, sh, area = stats[k]
                if area < 3 * self.min_rb_px:
                    continue
                box = np.array([x + sx - 0.5, y + sy - 0.5, x + sx + sw - 0.5, y + sy + sh - 0.5])
                out.append(Detection("RB", box, self.loose_rb_score * min(1.0, area / 200.0)))
        return out, findings

    # -- protocol ------------------------------------------------------------------------

    @staticmethod
    def _colour_blobs(label) -> dict[int, tuple]:
        """Per kind (green, mark): connected components within the bounding box of that
        colour's pixels: (labels, centroids [px], stats, (x0, y0) offset of the box)."""
        import cv2

        out = {}
        for kind in (GREEN, MARK):
            mask = cv2.compare(label, kind, cv2.CMP_EQ)
            pts = cv2.findNonZero(mask)
            if pts is None:
                continue
            x, y, bw, bh = cv2.boundingRect(pts)
            _, blobs, stats, cents = cv2.connectedComponentsWithStatsWithAlgorithm(
                mask[y : y + bh, x : x + bw], 8, cv2.CV_32S, cv2.CCL_GRANA
            )
            out[kind] = (blobs, cents + (x, y), stats, (x, y))
        return out

    def _close(self, a: ShaftHypothesis, b: ShaftHypothesis) -> bool:
        """Do the two shafts' bands (axis segments widened by 0.4 S) come near each other?"""
        pts = np.array([b.point(t) for t in np.linspace(b.t_ends[0], b.t_ends[1], 9)])
        return bool(self._seg_dist(pts, a).min() < 0.4 * (a.S + b.S))

    def _gold_pair_lines(self, gold, shafts: list[ShaftHypothesis]) -> list[_Line]:
        """Fallback axis lines through pairs of gold blobs that no shaft explains yet."""
        import cv2

        if shafts:  # nothing to do if the found bearings hold (nearly) all the gold
            held = np.zeros_like(gold)
            for pts in self._bearing_pixels(gold, shafts).values():
                held[pts[:, 1].astype(int), pts[:, 0].astype(int)] = 255
            if cv2.countNonZero(gold) - cv2.countNonZero(held) < 3 * self.min_rb_px:
                return []
        pts = cv2.findNonZero(gold)
        if pts is None:
            return []
        x, y, bw, bh = cv2.boundingRect(pts)
        n, _, stats, cents = cv2.connectedComponentsWithStats(
            gold[y : y + bh, x : x + bw], connectivity=8
        )
        blobs = [
            (cents[k] + (x, y), float(stats[k, cv2.CC_STAT_AREA]))
            for k in range(1, n)
            if stats[k, cv2.CC_STAT_AREA] >= 3 * self.min_rb_px
        ]
        if len(blobs) < 2:
            return []
        centres = [s.point(t) for s in shafts for t in s.t_rb]

        def explained(c: np.ndarray, area: float) -> bool:
            return any(np.linalg.norm(c - b) < 0.6 * math.sqrt(area) for b in centres)

        flags = [explained(c, a) for c, a in blobs]
        lines = []
        for i, (ci, ai) in enumerate(blobs):
            if flags[i]:
                continue
            for j, (cj, aj) in enumerate(blobs):
                if j == i or (flags[j] is False and j < i):
                    continue
                d = cj - ci
                dist = float(np.linalg.norm(d))
                if not 1.3 <= dist / math.sqrt(max(ai, aj)) <= 6.0 or not 0.3 <= ai / aj <= 3.3:
                    continue
                lines.append(_Line(0.5 * (ci + cj), d / dist, 0.22 * dist, -0.5 * dist, 0.5 * dist))
        return lines

    def detect(self, rgb: np.ndarray) -> list[Detection]:
        """CSE / CSI / RB detections in a uint8 RGB image (H, W, 3), best first."""
        if self._kernel is None:
            raise FsmHandoverError("ColorDetector.detect called before setup()")
        V, gold, green, grey, label = self._masks(check_rgb(rgb))
        shafts: list[ShaftHypothesis] = []
        for line in self._lines(gold, green, grey):
            shafts.extend(self._parse(label, V, line))
        shafts = self._dedupe(shafts)
        shafts = self._dedupe([self._refine(label, V, s, gold) for s in shafts])
        extra: list[ShaftHypothesis] = []
        for line in self._gold_pair_lines(gold, shafts):
            extra.extend(self._parse(label, V, line))
        if extra:
            extra = [self._refine(label, V, s, gold) for s in self._dedupe(extra)]
            shafts = self._dedupe(shafts + extra)
        if len(shafts) > 1:  # neighbours known: read close shafts again, blobs by owner
            blobs = None
            again = []
            for s in shafts:
                near = [o for o in shafts if o is not s and self._close(s, o)]
                if near:
                    blobs = blobs if blobs is not None else self._colour_blobs(label)
                    s = self._refine(label, V, s, gold, (blobs, near))
                again.append(s)
            shafts = self._dedupe(again)
        self.last_shafts = shafts
        dets, self.last_findings = self._boxes(label, gold, shafts)
        dets.sort(key=lambda d: -d.score)
        return dets

    def detect_shafts(self, rgb: np.ndarray) -> list[ShaftFinding]:
        """The shafts in ``rgb``, each with its own bearings and cogwheel end, best first."""
        self.detect(rgb)
        return sorted(self.last_findings, key=lambda f: -f.shaft.score)
