"""Synthetic shaft dataset: giver wrist-camera renders with Pascal VOC and YOLO labels.

:class:`SceneGenerator` owns one pybullet backend with both shafts (a CSE as body
``"shaft"`` and a CSI as ``"shaft_1"``) and, for every sample, without rebuilding
anything:

1. places one shaft, two shafts apart, or two shafts *touching* (the second slid
   towards the first until their collision shapes are 0.5 mm apart), lying in the box at
   random positions and yaws in [0, 2π); an unused shaft is parked far below the table;
2. picks a camera pose: distance ``distance_range_m`` (0.3-0.9 m) from a point near the
   shafts, tilt up to ``max_tilt_deg`` from the vertical (azimuth towards the giver's
   base ± 100°, where the arm can reach), any roll; the pose is kept only if every
   shaft lies wholly inside the image (its bounding cylinder projected, ``margin_px``
   from the border) and the giver's arm reaches it (IK teleports the arm, so the image
   is the real wrist camera's);
3. draws a table look (plain colour or a procedural texture, saturation <= 0.45), a
   lighting (:func:`~fsm_handover.sim_backends.scene_extras.random_lighting`) and pixel
   noise (σ up to ``pixel_noise_max`` grey levels);
4. renders RGB, depth and segmentation in one call; the labels are the backend's
   ground-truth boxes (``truth.gt_boxes``: whole shafts as CSE/CSI, each bearing RB).

:func:`generate_dataset` writes ``N`` samples::

    DIR/images/000000.png        RGB image, 640x480
    DIR/Annotations/000000.xml   Pascal VOC (LabelImg layout)
    DIR/labels/000000.txt        YOLO: "class cx cy w h", normalised to the image size
    DIR/classes.txt              class names, one per line, in YOLO id order
    DIR/train.txt, DIR/test.txt  image paths relative to DIR, one per line
    DIR/meta.jsonl               one JSON object per image: scene, camera, lighting

The split keeps the paper's ratio (245 train / 97 test of 342). With ``augment`` every
*training* image also gets a horizontally flipped, a cropped (window 70-95 % of each
side, aspect free, resized back) and a zoomed (1.15-1.6×) variant, whose labels are
transformed with the image (245 → 980 in the paper).

Box coordinates follow :mod:`.detection` (pixel centres at integers). VOC files hold
1-based inclusive pixel indices, ``xmin = x_min + 1.5`` and ``xmax = x_max + 0.5``
(exact for the half-integer truth boxes; augmented boxes are rounded to the nearest
pixel).
"""

from __future__ import annotations

import json
import math
import sys
import xml.etree.ElementTree as ET
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

import numpy as np

from fsm_handover.errors import ConfigError, FsmHandoverError
from fsm_handover.frames import inv_T, make_T, rot_z

from ._validate import check_rgb
from .detection import CLASSES, Detection

if TYPE_CHECKING:
    from tqdm import tqdm
from .synthetic_render import look_at

TRAIN_FRACTION = 245.0 / 342.0
"""The paper's split: 245 of its 342 images for training."""

AUGMENTATIONS = ("flip", "crop", "zoom")
PARK_XYZ_M = (50.0, 50.0, -10.0)


# ---------------------------------------------------------------------------------- records


@dataclass(frozen=True)
class SceneOptions:
    """What :class:`SceneGenerator` randomises.

    ``distance_range_m``: camera distance to the look-at point near the shafts [m];
    ``max_tilt_deg``: largest angle between the optical axis and the downward vertical
    [deg]; ``p_single`` / ``p_touching``: probabilities of one shaft / two touching
    shafts (the rest: two shafts apart); ``pixel_noise_max``: largest Gaussian pixel
    noise σ [grey levels]; ``p_texture``: probability of a textured table;
    ``margin_px``: smallest distance of a shaft from the image border [px];
    ``max_tries``: camera poses tried per scene before a new scene is drawn.
    """

    distance_range_m: tuple[float, float] = (0.3, 0.9)
    max_tilt_deg: float = 35.0
    p_single: float = 0.4
    p_touching: float = 0.3
    pixel_noise_max: float = 3.0
    p_texture: float = 0.5
    margin_px: float = 4.0
    max_tries: int = 40

    def __post_init__(self) -> None:
        lo, hi = (float(v) for v in self.distance_range_m)
        if not 0.05 < lo <= hi:
            raise FsmHandoverError(f"distance_range_m must be (min, max) > 0.05 m, got {(lo, hi)}")
        if not 0.0 <= self.max_tilt_deg < 80.0:
            raise FsmHandoverError(f"max_tilt_deg must lie in [0, 80), got {self.max_tilt_deg}")
        for name in ("p_single", "p_touching", "p_texture"):
            v = float(getattr(self, name))
            if not 0.0 <= v <= 1.0:
                raise FsmHandoverError(f"{name} must lie in [0, 1], got {v}")
        if self.p_single + self.p_touching > 1.0:
            raise FsmHandoverError("p_single + p_touching must not exceed 1")


@dataclass(frozen=True, eq=False)
class ShaftPose:
    """A shaft in a sample: backend body name, type ("CSE"/"CSI"), world pose (4, 4)."""

    body: str
    shaft_type: str
    T_world_shaft: np.ndarray


@dataclass(frozen=True, eq=False)
class SceneSample:
    """One rendered sample.

    ``rgb`` uint8 (H, W, 3); ``depth_m`` float32 (H, W) [m]; ``K`` (3, 3) [px];
    ``T_base_cam`` / ``T_world_cam`` (4, 4) the giver camera; ``T_world_base`` (4, 4) the
    giver's base; ``T_base_hand`` (4, 4) its ``panda_hand`` (the arm's kinematics, for a
    calibrated ``T_hand_cam``); ``truths`` the ground-truth boxes (score 1) and
    ``truncated`` whether each touches the border; ``sources`` the body/link each box
    came from; ``shafts`` the shafts placed; ``meta`` a JSON-friendly description.
    """

    rgb: np.ndarray
    depth_m: np.ndarray
    K: np.ndarray
    T_base_cam: np.ndarray
    T_world_cam: np.ndarray
    T_world_base: np.ndarray
    T_base_hand: np.ndarray
    truths: tuple[Detection, ...]
    truncated: tuple[bool, ...]
    sources: tuple[str, ...]
    shafts: tuple[ShaftPose, ...]
    meta: dict[str, Any] = field(default_factory=dict)

    def T_base_shaft(self, shaft: ShaftPose) -> np.ndarray:
        """Pose of ``shaft`` in the giver's base frame."""
        return inv_T(self.T_world_base) @ shaft.T_world_shaft


# ---------------------------------------------------------------------------------- scenes


def _shaft_envelope_points(spec, T_world_shaft: np.ndarray) -> np.ndarray:
    """(8, 3) corners of the shaft's bounding cylinder box in the world [m]."""
    r = spec.max_radius_m
    a = spec.length_m / 2
    pts = np.array([[s, y, z, 1.0] for s in (-a, a) for y in (-r, r) for z in (-r, r)])
    return (pts @ np.asarray(T_world_shaft).T)[:, :3]


class SceneGenerator:
    """Random giver-camera views of the shafts in the box (see the module docstring).

    ``backend``: a :class:`~fsm_handover.sim_backends.PybulletBackend` holding one CSE
    and one CSI (default: one is built, with the CSI as an extra shaft, and closed by
    :meth:`close`); ``options``: :class:`SceneOptions`; ``texture_seed``: seed of the
    procedural table textures (and of the distractors' shapes); ``randomize``: domain
    randomisation (:mod:`.domain_randomization`) instead of the standard looks.
    """

    def __init__(
        self,
        backend=None,
        options: SceneOptions | None = None,
        texture_seed: int = 0,
        *,
        randomize: bool = False,
    ):
        from fsm_handover.sim_backends import scene_extras
        from fsm_handover.sim_backends.cell_config import CellConfig, ShaftPlacement
        from fsm_handover.sim_backends.pybullet_backend import PybulletBackend

        self.options = options if options is not None else SceneOptions()
        self._own = backend is None
        if backend is None:
            backend = PybulletBackend(
                CellConfig(shaft_type="CSE", extra_shafts=(ShaftPlacement("CSI"),))
            )
        self.backend = backend
        self._extras = scene_extras
        by_type: dict[str, str] = {}
        for name, spec in backend.shaft_specs.items():
            by_type.setdefault(spec.name, name)
        missing = [t for t in ("CSE", "CSI") if t not in by_type]
        if missing:
            raise FsmHandoverError(
                f"the backend needs one shaft of each type; missing {missing} "
                f"(has {dict(backend.shaft_specs)})"
            )
        self.shaft_bodies = by_type
        self.specs = {t: backend.shaft_specs[n] for t, n in by_type.items()}
        self.textures = scene_extras.TextureBank(backend, n=12, seed=texture_seed)
        giver = backend.robot("giver")
        self._q_home = np.asarray(backend.cell.giver.q0_rad, dtype=float)
        self._q_inits = [
            self._q_home,
            np.array([0.7, -0.3, 0.0, -1.5, 0.0, 1.2, 0.8]),
            np.array([0.7, -0.6, 0.0, -1.2, 0.0, 0.6, 0.8]),
        ]
        cfg = giver.cameras["wrist"].config
        self.image_size_wh = (cfg.width_px, cfg.height_px)
        self.T_world_box = backend.T_world_box
        c = backend.cell
        self._inner = np.asarray(c.box_inner_size_m, dtype=float)
        self._wall = float(c.box_wall_m)
        self.randomizer = None
        if randomize:
            from .domain_randomization import SceneRandomizer

            self.randomizer = SceneRandomizer(backend, self.textures, seed=texture_seed)

    def close(self) -> None:
        """Close the backend if this generator built it."""
        if self._own:
            self.backend.close()

    def __enter__(self) -> SceneGenerator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- shaft placement -------------------------------------------------------------------

    def _T_world_shaft(self, shaft_type: str, x: float, y: float, yaw: float) -> np.ndarray:
        spec = self.specs[shaft_type]
        T_box = make_T(rot_z(yaw), [x, y, self._wall + spec.max_radius_m])
        return self.T_world_box @ T_box

    def _fits(self, shaft_type: str, x: float, y: float, yaw: float, margin: float = 0.002) -> bool:
        spec = self.specs[shaft_type]
        a, r = spec.length_m / 2, spec.max_radius_m
        c, s = math.cos(yaw), math.sin(yaw)
        for u in (-a, a):
            for v in (-r, r):
                px, py = x + u * c - v * s, y + u * s + v * c
                if abs(px) > self._inner[0] / 2 - margin or abs(py) > self._inner[1] / 2 - margin:
                    return False
        return True

    def _random_in_box(
        self, rng: np.random.Generator, shaft_type: str
    ) -> tuple[float, float, float]:
        for _ in range(1000):
            yaw = rng.uniform(0.0, 2 * math.pi)
            x = rng.uniform(-self._inner[0] / 2, self._inner[0] / 2)
            y = rng.uniform(-self._inner[1] / 2, self._inner[1] / 2)
            if self._fits(shaft_type, x, y, yaw):
                return x, y, yaw
        raise FsmHandoverError(f"could not place a {shaft_type} in the box")  # pragma: no cover

    def _set(self, shaft_type: str, pose: tuple[float, float, float] | None) -> None:
        body = self.shaft_bodies[shaft_type]
        if pose is None:
            self.backend.set_body_pose(body, make_T(np.eye(3), PARK_XYZ_M))
        else:
            self.backend.set_body_pose(body, self._T_world_shaft(shaft_type, *pose))

    def _gap_m(self) -> float:
        import pybullet as p

        a = self.backend.body(self.shaft_bodies["CSE"]).uid
        b = self.backend.body(self.shaft_bodies["CSI"]).uid
        pts = p.getClosestPoints(a, b, 0.5, physicsClientId=self.backend.client_id)
        return min((c[8] for c in pts), default=0.5)

    def _place(self, rng: np.random.Generator) -> tuple[str, dict[str, tuple[float, float, float]]]:
        """Place the shafts; returns the mode and the (x, y, yaw) in the box of each."""
        o = self.options
        u = rng.random()
        if u < o.p_single:
            t = "CSE" if rng.random() < 0.5 else "CSI"
            pose = self._random_in_box(rng, t)
            self._set(t, pose)
            self._set("CSI" if t == "CSE" else "CSE", None)
            return "single", {t: pose}
        touching = u < o.p_single + o.p_touching
        for _ in range(200):
            first, second = ("CSE", "CSI") if rng.random() < 0.5 else ("CSI", "CSE")
            pa = self._random_in_box(rng, first)
            self._set(first, pa)
            if not touching:
                pb = self._random_in_box(rng, second)
                self._set(second, pb)
                if self._gap_m() > 0.005:
                    return "apart", {first: pa, second: pb}
                continue
            if rng.random() < 0.5:
                yaw_b = pa[2] + (math.pi if rng.random() < 0.5 else 0.0) + rng.normal(0, 0.05)
            else:
                yaw_b = rng.uniform(0.0, 2 * math.pi)
            ang = rng.uniform(0.0, 2 * math.pi)
            d = np.array([math.cos(ang), math.sin(ang)])
            start = np.array(pa[:2]) + rng.uniform(-0.03, 0.03, 2)
            # Slide the second shaft towards the first until they (almost) touch.
            lo, hi = 0.0, 0.35
            self._set(second, (*(start + hi * d), yaw_b))
            if self._gap_m() < 0.001:
                continue
            self._set(second, (*(start + lo * d), yaw_b))
            if self._gap_m() > 0.001:
                continue
            for _ in range(20):
                mid = 0.5 * (lo + hi)
                self._set(second, (*(start + mid * d), yaw_b))
                if self._gap_m() < 0.0005:
                    lo = mid
                else:
                    hi = mid
            pb = (*(start + hi * d), yaw_b)
            if not self._fits(second, *pb):
                continue
            self._set(second, pb)
            return "touching", {first: pa, second: pb}
        raise FsmHandoverError("could not place two shafts in the box")  # pragma: no cover

    # -- camera ----------------------------------------------------------------------------

    def _project_ok(self, T_world_cam: np.ndarray, K: np.ndarray, pts_world: np.ndarray) -> bool:
        w, h = self.image_size_wh
        m = self.options.margin_px
        pc = (np.column_stack([pts_world, np.ones(len(pts_world))]) @ inv_T(T_world_cam).T)[:, :3]
        if np.any(pc[:, 2] < 0.05):
            return False
        uv = (pc @ K.T)[:, :2] / pc[:, 2:3]
        return bool(
            np.all(uv[:, 0] >= m)
            and np.all(uv[:, 0] <= w - 1 - m)
            and np.all(uv[:, 1] >= m)
            and np.all(uv[:, 1] <= h - 1 - m)
        )

    def _camera(
        self, rng: np.random.Generator, poses: dict[str, tuple[float, float, float]]
    ) -> tuple[np.ndarray, dict[str, float]] | None:
        from fsm_handover.sim_backends.errors import BackendError

        o = self.options
        giver = self.backend.robot("giver")
        K = giver.cameras["wrist"].K
        T_w = {t: self._T_world_shaft(t, *pose) for t, pose in poses.items()}
        pts = np.vstack([_shaft_envelope_points(self.specs[t], T) for t, T in T_w.items()])
        centre = np.mean([T[:3, 3] for T in T_w.values()], axis=0)
        base_xy = giver.T_world_base[:2, 3]
        for _ in range(o.max_tries):
            target = centre + np.r_[rng.uniform(-0.03, 0.03, 2), 0.0]
            dist = rng.uniform(*o.distance_range_m)
            tilt = math.radians(rng.uniform(0.0, o.max_tilt_deg))
            to_base = base_xy - target[:2]
            az = math.atan2(to_base[1], to_base[0]) + math.radians(rng.uniform(-100.0, 100.0))
            roll = rng.uniform(0.0, 2 * math.pi)
            dvec = np.array(
                [math.sin(tilt) * math.cos(az), math.sin(tilt) * math.sin(az), math.cos(tilt)]
            )
            p_cam = target + dist * dvec
            T_wc = look_at(p_cam, target, up=np.array([math.cos(roll), math.sin(roll), 0.0]))
            if not self._project_ok(T_wc, K, pts):
                continue
            try:
                self._extras.place_camera(self.backend, "giver", T_wc, self._q_inits)
            except BackendError:
                continue
            return T_wc, {
                "distance_m": round(dist, 4),
                "tilt_deg": round(math.degrees(tilt), 2),
                "roll_deg": round(math.degrees(roll) % 360.0, 2),
            }
        return None

    # -- sampling --------------------------------------------------------------------------

    def sample(self, rng: np.random.Generator) -> SceneSample:
        """Place, aim, light and render one sample (see the module docstring)."""
        o = self.options
        ex = self._extras
        while True:
            mode, poses = self._place(rng)
            cam = self._camera(rng, poses)
            if cam is not None:
                break
        _, cam_meta = cam
        if self.randomizer is not None:
            return self._finish(rng, mode, poses, cam_meta)
        textured = rng.random() < o.p_texture
        if textured:
            tex = int(rng.integers(len(self.textures.texture_ids)))
            ex.set_table_look(self.backend, (1.0, 1.0, 1.0, 1.0), self.textures.texture_ids[tex])
            table = {"texture": tex, "pattern": self.textures.patterns[tex]}
        else:
            rgb_t = ex.random_surface_rgb(rng)
            ex.set_table_look(self.backend, (*rgb_t.tolist(), 1.0), None)
            table = {"rgb": [round(float(v), 3) for v in rgb_t]}
        light = ex.random_lighting(rng)
        view = ex.render_view(self.backend, "giver", lighting=light)
        sigma = float(rng.uniform(0.0, o.pixel_noise_max))
        rgb = view.rgb
        if sigma > 0:
            noisy = rgb.astype(np.float32) + rng.normal(0.0, sigma, rgb.shape).astype(np.float32)
            rgb = np.clip(np.rint(noisy), 0, 255).astype(np.uint8)
        meta = {
            "mode": mode,
            "shafts": {t: [round(float(v), 4) for v in pose] for t, pose in poses.items()},
            "camera": cam_meta,
            "table": table,
            "lighting": light.to_dict(),
            "pixel_noise_std": round(sigma, 3),
        }
        return self._sample_record(rgb, view, poses, meta)

    def _finish(self, rng: np.random.Generator, mode: str, poses: dict, cam_meta: dict):
        """The randomised looks, render and camera (:mod:`.domain_randomization`)."""
        from .domain_randomization import camera_effects, random_lighting_wide

        ex = self._extras
        if rng.random() < 0.5:
            tex = int(rng.integers(len(self.textures.texture_ids)))
            ex.set_table_look(self.backend, (1.0, 1.0, 1.0, 1.0), self.textures.texture_ids[tex])
            table: dict = {"texture": tex, "pattern": self.textures.patterns[tex]}
        else:
            rgb_t = ex.random_surface_rgb(rng, max_saturation=0.7)
            ex.set_table_look(self.backend, (*rgb_t.tolist(), 1.0), None)
            table = {"rgb": [round(float(v), 3) for v in rgb_t]}
        light, kelvin = random_lighting_wide(rng)
        outer = self._inner[:2] + 2 * self._wall
        looks = self.randomizer.apply(rng, self.T_world_box, outer)  # type: ignore[union-attr]
        view = ex.render_view(self.backend, "giver", lighting=light)
        rgb, cam_fx = camera_effects(view.rgb, rng)
        meta = {
            "mode": mode,
            "shafts": {t: [round(float(v), 4) for v in pose] for t, pose in poses.items()},
            "camera": cam_meta,
            "table": table,
            "lighting": {**light.to_dict(), "kelvin": round(kelvin, 1)},
            "randomized": {**looks, "camera": cam_fx},
        }
        return self._sample_record(rgb, view, poses, meta)

    def _sample_record(self, rgb: np.ndarray, view, poses: dict, meta: dict) -> SceneSample:
        gt = self.backend.truth.gt_boxes("giver", seg=view.seg)
        giver = self.backend.robot("giver")
        truths = tuple(Detection(g.class_name, g.box_xyxy_px, 1.0) for g in gt)
        shafts = tuple(
            ShaftPose(self.shaft_bodies[t], t, self._T_world_shaft(t, *pose))
            for t, pose in poses.items()
        )
        return SceneSample(
            rgb=rgb,
            depth_m=view.depth_m,
            K=np.asarray(view.K),
            T_base_cam=view.T_base_cam,
            T_world_cam=view.T_world_cam,
            T_world_base=giver.T_world_base,
            T_base_hand=inv_T(giver.T_world_base) @ giver.T_world_link("panda_hand"),
            truths=truths,
            truncated=tuple(g.truncated for g in gt),
            sources=tuple(g.source for g in gt),
            shafts=shafts,
            meta=meta,
        )

    def samples(self, n: int, seed: int) -> Iterator[SceneSample]:
        """``n`` samples from ``numpy.random.default_rng(seed)``."""
        rng = np.random.default_rng(seed)
        for _ in range(int(n)):
            yield self.sample(rng)


# ---------------------------------------------------------------------------------- labels


def voc_xml(
    filename: str,
    image_size_wh: tuple[int, int],
    truths: Sequence[Detection],
    truncated: Sequence[bool] | None = None,
    folder: str = "images",
) -> str:
    """Pascal VOC annotation text (LabelImg layout) of ``truths``."""
    w, h = image_size_wh
    root = ET.Element("annotation")
    ET.SubElement(root, "folder").text = folder
    ET.SubElement(root, "filename").text = filename
    ET.SubElement(root, "path").text = f"{folder}/{filename}"
    src = ET.SubElement(root, "source")
    ET.SubElement(src, "database").text = "fsm_handover synthetic"
    size = ET.SubElement(root, "size")
    ET.SubElement(size, "width").text = str(int(w))
    ET.SubElement(size, "height").text = str(int(h))
    ET.SubElement(size, "depth").text = "3"
    ET.SubElement(root, "segmented").text = "0"
    trunc = list(truncated) if truncated is not None else [False] * len(truths)
    for d, tr in zip(truths, trunc, strict=True):
        b = d.box_xyxy_px
        obj = ET.SubElement(root, "object")
        ET.SubElement(obj, "name").text = d.class_name
        ET.SubElement(obj, "pose").text = "Unspecified"
        ET.SubElement(obj, "truncated").text = "1" if tr else "0"
        ET.SubElement(obj, "difficult").text = "0"
        bb = ET.SubElement(obj, "bndbox")
        ET.SubElement(bb, "xmin").text = str(int(round(b[0] + 1.5)))
        ET.SubElement(bb, "ymin").text = str(int(round(b[1] + 1.5)))
        ET.SubElement(bb, "xmax").text = str(int(round(b[2] + 0.5)))
        ET.SubElement(bb, "ymax").text = str(int(round(b[3] + 0.5)))
    ET.indent(root, space="\t")
    return ET.tostring(root, encoding="unicode") + "\n"


def read_voc(path: str | Path) -> tuple[tuple[int, int], list[Detection]]:
    """Image size (W, H) and boxes of a VOC annotation file (inverse of :func:`voc_xml`)."""
    p = Path(path)
    try:
        root = ET.parse(p).getroot()
        size = root.find("size")
        wh = (int(size.findtext("width")), int(size.findtext("height")))  # type: ignore[union-attr,arg-type]
        out = []
        for obj in root.iter("object"):
            bb = obj.find("bndbox")
            vals = [float(bb.findtext(k)) for k in ("xmin", "ymin", "xmax", "ymax")]  # type: ignore[union-attr,arg-type]
            box = np.array([vals[0] - 1.5, vals[1] - 1.5, vals[2] - 0.5, vals[3] - 0.5])
            out.append(Detection(str(obj.findtext("name")), box, 1.0))
    except (ET.ParseError, AttributeError, TypeError, ValueError, FsmHandoverError) as exc:
        raise ConfigError(f"not a valid Pascal VOC annotation: {exc}", file=str(p)) from None
    return wh, out


def yolo_lines(
    image_size_wh: tuple[int, int], truths: Sequence[Detection], classes: Sequence[str] = CLASSES
) -> str:
    """YOLO label text: one ``class_id cx cy w h`` line per box, normalised to the image."""
    w, h = image_size_wh
    lines = []
    for d in truths:
        if d.class_name not in classes:
            raise FsmHandoverError(f"class {d.class_name!r} is not among {list(classes)}")
        b = d.box_xyxy_px
        cx = ((b[0] + b[2]) / 2 + 0.5) / w
        cy = ((b[1] + b[3]) / 2 + 0.5) / h
        lines.append(
            f"{classes.index(d.class_name)} {cx:.6f} {cy:.6f} "
            f"{(b[2] - b[0]) / w:.6f} {(b[3] - b[1]) / h:.6f}"
        )
    return "\n".join(lines) + ("\n" if lines else "")


def read_yolo(
    path: str | Path, image_size_wh: tuple[int, int], classes: Sequence[str] = CLASSES
) -> list[Detection]:
    """Boxes of a YOLO label file (inverse of :func:`yolo_lines`)."""
    w, h = image_size_wh
    out = []
    for k, line in enumerate(Path(path).read_text().splitlines()):
        if not line.strip():
            continue
        try:
            cid, cx, cy, bw, bh = line.split()
            name = classes[int(cid)]
            cxp, cyp = float(cx) * w - 0.5, float(cy) * h - 0.5
            wp, hp = float(bw) * w, float(bh) * h
        except (ValueError, IndexError) as exc:
            raise ConfigError(
                f"line {k + 1}: not 'class cx cy w h': {exc}", file=str(path)
            ) from None
        box = np.array([cxp - wp / 2, cyp - hp / 2, cxp + wp / 2, cyp + hp / 2])
        out.append(Detection(name, box, 1.0))
    return out


# ---------------------------------------------------------------------------------- augment


def _affine_boxes(
    truths: Sequence[Detection], M: np.ndarray, wh: tuple[int, int]
) -> list[Detection]:
    """Boxes mapped by an axis-preserving affine ``M`` (2, 3) (sx, sy > 0 or a flip in x),
    clipped to the image and kept if at least half of their area remains."""
    w, h = wh
    out = []
    for d in truths:
        b = d.box_xyxy_px
        xs = M[0, 0] * np.array([b[0], b[2]]) + M[0, 2]
        ys = M[1, 1] * np.array([b[1], b[3]]) + M[1, 2]
        nb = np.array([xs.min(), ys.min(), xs.max(), ys.max()])
        area = (nb[2] - nb[0]) * (nb[3] - nb[1])
        cb = np.array(
            [max(nb[0], -0.5), max(nb[1], -0.5), min(nb[2], w - 0.5), min(nb[3], h - 0.5)]
        )
        if cb[2] <= cb[0] or cb[3] <= cb[1]:
            continue
        if (cb[2] - cb[0]) * (cb[3] - cb[1]) < 0.5 * area:
            continue
        out.append(Detection(d.class_name, cb, d.score))
    return out


def _window_affine(x0: float, y0: float, ww: float, wh_: float, wh: tuple[int, int]) -> np.ndarray:
    """Affine (2, 3) taking the window ``[x0, x0+ww] x [y0, y0+wh_]`` (pixel-edge
    coordinates) onto the whole image (pixel-centre coordinates, as cv2.warpAffine)."""
    w, h = wh
    sx, sy = w / ww, h / wh_
    return np.array([[sx, 0.0, sx * (0.5 - x0) - 0.5], [0.0, sy, sy * (0.5 - y0) - 0.5]])


def _window_around(
    rng: np.random.Generator,
    truths: Sequence[Detection],
    wh: tuple[int, int],
    frac_x: float,
    frac_y: float,
) -> tuple[float, float, float, float]:
    """A window of ``frac`` of each side holding every box if possible (pixel edges)."""
    w, h = wh
    ww, hh = frac_x * w, frac_y * h
    if truths:
        boxes = np.array([d.box_xyxy_px for d in truths]) + 0.5
        lo = boxes[:, :2].min(axis=0) - 2.0
        hi = boxes[:, 2:].max(axis=0) + 2.0
    else:
        lo, hi = np.array([w / 2, h / 2]), np.array([w / 2, h / 2])
    ww = max(ww, min(float(w), hi[0] - lo[0]))
    hh = max(hh, min(float(h), hi[1] - lo[1]))
    x_lo, x_hi = max(0.0, hi[0] - ww), min(lo[0], w - ww)
    y_lo, y_hi = max(0.0, hi[1] - hh), min(lo[1], h - hh)
    x0 = rng.uniform(x_lo, x_hi) if x_hi > x_lo else max(0.0, min(w - ww, x_lo))
    y0 = rng.uniform(y_lo, y_hi) if y_hi > y_lo else max(0.0, min(h - hh, y_lo))
    return float(x0), float(y0), float(ww), float(hh)


def augment(
    rgb: np.ndarray, truths: Sequence[Detection], kind: str, rng: np.random.Generator
) -> tuple[np.ndarray, list[Detection]]:
    """An augmented copy of ``rgb`` and its transformed boxes.

    ``kind``: ``"flip"`` (horizontal mirror), ``"crop"`` (a window of 70-95 % of each
    side, aspect free, holding every box when it can, resized back to the image size) or
    ``"zoom"`` (isotropic 1.15-1.6× about a point that keeps the boxes in view).
    """
    import cv2

    img = check_rgb(rgb)
    h, w = img.shape[:2]
    if kind == "flip":
        M = np.array([[-1.0, 0.0, w - 1.0], [0.0, 1.0, 0.0]])
        out = np.ascontiguousarray(img[:, ::-1])
    elif kind in ("crop", "zoom"):
        if kind == "crop":
            fx, fy = rng.uniform(0.70, 0.95, 2)
        else:
            fx = fy = 1.0 / rng.uniform(1.15, 1.6)
        x0, y0, ww, hh = _window_around(rng, truths, (w, h), float(fx), float(fy))
        if kind == "zoom":  # keep the aspect if the boxes forced a larger window
            s = max(ww / w, hh / h)
            ww, hh = s * w, s * h
            x0, y0 = min(x0, w - ww), min(y0, h - hh)
        M = _window_affine(x0, y0, ww, hh, (w, h))
        out = cv2.warpAffine(
            img, M, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
        )
    else:
        raise FsmHandoverError(f"unknown augmentation {kind!r}; known: {list(AUGMENTATIONS)}")
    if kind == "flip":
        boxes = []
        for d in truths:
            b = d.box_xyxy_px
            boxes.append(
                Detection(d.class_name, np.array([w - 1 - b[2], b[1], w - 1 - b[0], b[3]]), d.score)
            )
    else:
        boxes = _affine_boxes(truths, M, (w, h))
    return out, boxes


# ---------------------------------------------------------------------------------- writing


def progress_bar(
    total: int, desc: str = "", *, quiet: bool = False, stream: TextIO | None = None
) -> tqdm:
    """A tqdm progress bar of ``total`` steps labelled ``desc`` on ``stream`` (default: stderr).

    It is off when ``quiet`` is set or when the stream is not a terminal (a log file, a
    pipe, a captured test), so only an interactive user sees it; ``update()`` and
    ``close()`` are then no-ops. Wall-clock, for display only.
    """
    from tqdm import tqdm

    return tqdm(
        total=max(int(total), 0),
        desc=desc,
        file=stream if stream is not None else sys.stderr,
        disable=True if quiet else None,  # None: tqdm's own "off unless a TTY"
    )


@dataclass(frozen=True)
class DatasetSummary:
    """What :func:`generate_dataset` wrote: folder, image counts per split, classes."""

    root: Path
    n_rendered: int
    n_train: int
    n_test: int
    box_counts: dict[str, int]


def split_indices(n: int, rng: np.random.Generator, train_fraction: float = TRAIN_FRACTION):
    """(train, test) index lists: a random permutation cut at ``round(n * train_fraction)``."""
    order = rng.permutation(n)
    n_train = int(round(n * train_fraction))
    return sorted(order[:n_train].tolist()), sorted(order[n_train:].tolist())


def _write_image(path: Path, rgb: np.ndarray) -> None:
    import cv2

    if not cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)):
        raise FsmHandoverError(f"could not write {path}")


def generate_dataset(
    out_dir: str | Path,
    n_images: int,
    seed: int = 0,
    *,
    augment_train: bool = False,
    progress: bool = True,
    generator: SceneGenerator | None = None,
    train_fraction: float = TRAIN_FRACTION,
) -> DatasetSummary:
    """Render ``n_images`` samples into ``out_dir`` (layout in the module docstring).

    ``seed`` fixes scenes, split and augmentations; ``progress``: a progress bar on stderr
    (shown only when stderr is a terminal, see :func:`progress_bar`); ``generator``: reuse a
    :class:`SceneGenerator` (default: one is built and closed), or another generator with a
    ``sample(rng)`` and a ``classes`` tuple (e.g. :class:`~.h2r_dataset.H2RSceneGenerator`),
    whose classes ``classes.txt`` lists.
    """
    n = int(n_images)
    if n < 1:
        raise ConfigError(f"the number of images must be >= 1, got {n_images}", key="--images")
    root = Path(out_dir)
    for sub in ("images", "Annotations", "labels"):
        (root / sub).mkdir(parents=True, exist_ok=True)
    gen = generator if generator is not None else SceneGenerator()
    classes = tuple(getattr(gen, "classes", CLASSES))
    (root / "classes.txt").write_text("\n".join(classes) + "\n")
    rng = np.random.default_rng(seed)
    scene_rng, split_rng, aug_rng = (np.random.default_rng(s) for s in rng.integers(0, 2**63, 3))
    train, test = split_indices(n, split_rng, train_fraction)
    train_set = set(train)
    bar = progress_bar(n, "rendering", quiet=not progress)
    counts = {c: 0 for c in classes}
    train_lines: list[str] = []
    test_lines: list[str] = []
    try:
        with open(root / "meta.jsonl", "w", encoding="utf-8") as meta_f:
            for i in range(n):
                s = gen.sample(scene_rng)
                wh = (s.rgb.shape[1], s.rgb.shape[0])
                split = "train" if i in train_set else "test"
                items = [(f"{i:06d}", s.rgb, list(s.truths), list(s.truncated), None)]
                if augment_train and split == "train":
                    for kind in AUGMENTATIONS:
                        img, boxes = augment(s.rgb, s.truths, kind, aug_rng)
                        items.append((f"{i:06d}_{kind}", img, boxes, None, kind))
                for stem, img, boxes, trunc, kind in items:
                    _write_image(root / "images" / f"{stem}.png", img)
                    (root / "Annotations" / f"{stem}.xml").write_text(
                        voc_xml(f"{stem}.png", wh, boxes, trunc)
                    )
                    (root / "labels" / f"{stem}.txt").write_text(yolo_lines(wh, boxes, classes))
                    (train_lines if split == "train" else test_lines).append(f"images/{stem}.png")
                    meta = {"image": f"images/{stem}.png", "split": split, "augment": kind}
                    meta.update(s.meta)
                    meta_f.write(json.dumps(meta) + "\n")
                for d in s.truths:
                    counts[d.class_name] += 1
                bar.update()
    finally:
        bar.close()
        if generator is None:
            gen.close()
    (root / "train.txt").write_text("\n".join(train_lines) + "\n")
    (root / "test.txt").write_text("\n".join(test_lines) + "\n")
    return DatasetSummary(root, n, len(train_lines), len(test_lines), counts)


# ---------------------------------------------------------------------------------- reading


@dataclass(frozen=True, eq=False)
class LabeledImage:
    """An image file of a dataset and its ground-truth boxes."""

    image_path: Path
    truths: tuple[Detection, ...]

    def load_rgb(self) -> np.ndarray:
        """The image as uint8 RGB (H, W, 3)."""
        import cv2

        bgr = cv2.imread(str(self.image_path), cv2.IMREAD_COLOR)
        if bgr is None:
            raise ConfigError("cannot read the image", file=str(self.image_path))
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


SPLITS = ("train", "test", "all")


def dataset_classes(root: str | Path) -> tuple[str, ...]:
    """The class names of a dataset, in label order (its ``classes.txt``)."""
    path = Path(root) / "classes.txt"
    if not path.is_file():
        raise ConfigError("missing classes.txt; not a dataset written by 'fsm-handover "
                          "dataset'", file=str(Path(root)))
    names = tuple(line.strip() for line in path.read_text().splitlines() if line.strip())
    if not names or len(set(names)) != len(names):
        raise ConfigError(f"expected unique class names, one per line, got {list(names)}",
                          file=str(path))
    return names


def load_split(root: str | Path, split: str = "test") -> list[LabeledImage]:
    """The images of ``split`` ("train", "test" or "all") with their VOC labels."""
    r = Path(root)
    if split not in SPLITS:
        raise ConfigError(f"unknown split {split!r}; expected one of {list(SPLITS)}", key="--split")
    if not r.is_dir():
        raise ConfigError("dataset folder does not exist", file=str(r))
    names = ("train", "test") if split == "all" else (split,)
    out = []
    for name in names:
        lst = r / f"{name}.txt"
        if not lst.is_file():
            raise ConfigError(
                f"missing {name}.txt; not a dataset written by 'fsm-handover dataset'", file=str(r)
            )
        for line in lst.read_text().splitlines():
            rel = line.strip()
            if not rel:
                continue
            img = r / rel
            ann = r / "Annotations" / (Path(rel).stem + ".xml")
            if not ann.is_file():
                raise ConfigError("missing VOC annotation", file=str(ann))
            _, truths = read_voc(ann)
            out.append(LabeledImage(img, tuple(truths)))
    return out
