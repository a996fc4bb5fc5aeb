"""Domain randomisation of the giver wrist-camera renders (``fsm-handover dataset --randomize``).

The standard renders (:class:`~.dataset.SceneGenerator` without ``randomize``) vary the
table, a near-white lighting and a little pixel noise. :class:`SceneRandomizer` adds, per
sample, drawn from the sample's own generator (so a seed fixes everything):

- **lighting**: light direction (10-90° above the horizon), intensity (ambient 0.15-0.9,
  diffuse 0.1-0.9, specular 0-0.8, shadows half the time) and a colour temperature of
  2700-8000 K (:func:`kelvin_rgb`);
- **box**: any colour (saturation up to 0.9) or a procedural texture;
- **table**: a plain colour of any saturation up to 0.7 or a texture of the bank;
- **shaft parts**: plausible finishes of each part: bearings from brass/gold to
  bronze and plain steel; cogwheel from green-lacquered to blued, black-oxide or bare steel;
  steel body brightness and tint; CSE collar dark to bright steel; CSI flange anodised
  in magenta, purple, red or blue; specular colour per part;
- **distractors**: 0-6 visual-only bodies (boxes, cylinders, spheres of random size and
  colour, some with the bearings' golden or the cogwheel's green hue) on the table around
  the box, never inside it (a tall one may still hide part of the box from a low camera:
  the labels come from the visible pixels, so they stay exact); their colours are free,
  the shafts' included;
- **camera** (:func:`camera_effects`): exposure gain and gamma, per-channel white-balance
  error, Gaussian or motion blur, shot and read noise, JPEG compression.

Distractors are created once, visual-only (no collision shape), parked far below the
table when unused; they are unnamed for the backend's truth, so the ground-truth boxes
never include them.
"""

from __future__ import annotations

import colorsys
import math
from dataclasses import dataclass

import numpy as np

from fsm_handover.sim_backends.scene_extras import Lighting

PARK_Z_M = -20.0
MAX_DISTRACTORS = 6


def kelvin_rgb(kelvin: float) -> tuple[float, float, float]:
    """RGB in [0, 1] (max channel 1) of a black body at ``kelvin`` (1000-40000 K).

    Tanner Helland's fit of the CIE 1964 black-body colours (error under ~2 % per channel,
    enough for a light tint).
    """
    t = float(np.clip(kelvin, 1000.0, 40000.0)) / 100.0
    if t <= 66:
        r = 255.0
        g = 99.4708025861 * math.log(t) - 161.1195681661
        b = 0.0 if t <= 19 else 138.5177312231 * math.log(t - 10) - 305.0447927307
    else:
        r = 329.698727446 * (t - 60) ** -0.1332047592
        g = 288.1221695283 * (t - 60) ** -0.0755148492
        b = 255.0
    rgb = np.clip(np.array([r, g, b]) / 255.0, 0.0, 1.0)
    return tuple(float(v) for v in rgb / rgb.max())  # type: ignore[return-value]


def random_lighting_wide(rng: np.random.Generator) -> tuple[Lighting, float]:
    """A lighting of wide range (see the module docstring) and its colour temperature [K]."""
    elev = math.radians(rng.uniform(10.0, 90.0))
    az = rng.uniform(0.0, 2 * math.pi)
    direction = (math.cos(elev) * math.cos(az), math.cos(elev) * math.sin(az), math.sin(elev))
    kelvin = float(rng.uniform(2700.0, 8000.0))
    light = Lighting(
        direction=direction,  # type: ignore[arg-type]
        color=kelvin_rgb(kelvin),
        ambient=float(rng.uniform(0.15, 0.9)),
        diffuse=float(rng.uniform(0.1, 0.9)),
        specular=float(rng.uniform(0.0, 0.8)),
        shadow=bool(rng.random() < 0.5),
    )
    return light, kelvin


def _hsv(rng: np.random.Generator, h: tuple[float, float], s: tuple[float, float],
         v: tuple[float, float]) -> list[float]:
    hue = rng.uniform(*h) % 1.0
    return [float(c) for c in colorsys.hsv_to_rgb(hue, rng.uniform(*s), rng.uniform(*v))]


def _steel(rng: np.random.Generator, v: tuple[float, float]) -> list[float]:
    return _hsv(rng, (0.55, 0.68), (0.0, 0.12), v)


def part_finish(rng: np.random.Generator, kind: str, part: str) -> tuple[list[float], str]:
    """RGB in [0, 1] and a finish name for a shaft part (``kind`` of :class:`ShaftPart`;
    ``part`` its name, to tell the CSI flange from the CSE collar by the caller)."""
    if kind == "bearing":
        u = rng.random()
        if u < 0.6:
            return _hsv(rng, (0.09, 0.15), (0.55, 0.95), (0.6, 0.95)), "brass"
        if u < 0.85:
            return _hsv(rng, (0.04, 0.09), (0.45, 0.8), (0.45, 0.8)), "bronze"
        return _steel(rng, (0.55, 0.85)), "steel"
    if kind == "cogwheel":
        u = rng.random()
        if u < 0.5:
            return _hsv(rng, (0.28, 0.45), (0.5, 0.9), (0.25, 0.6)), "green"
        if u < 0.7:
            return _hsv(rng, (0.58, 0.66), (0.4, 0.8), (0.25, 0.55)), "blued"
        if u < 0.85:
            return _steel(rng, (0.08, 0.22)), "black-oxide"
        return _steel(rng, (0.45, 0.75)), "steel"
    if kind == "body":
        return _steel(rng, (0.45, 0.85)), "steel"
    if part == "flange":
        u = rng.random()
        if u < 0.5:
            return _hsv(rng, (0.82, 0.92), (0.6, 0.95), (0.45, 0.8)), "magenta"
        if u < 0.7:
            return _hsv(rng, (0.72, 0.80), (0.5, 0.9), (0.35, 0.7)), "purple"
        if u < 0.85:
            return _hsv(rng, (-0.03, 0.02), (0.6, 0.95), (0.45, 0.8)), "red"
        return _hsv(rng, (0.58, 0.66), (0.6, 0.95), (0.4, 0.8)), "blue"
    return _steel(rng, (0.15, 0.55)), "steel"  # the CSE collar


@dataclass(frozen=True)
class _Distractor:
    uid: int
    shape: str
    half_height_m: float  # standing
    radius_m: float  # cylinder/sphere radius; box: half its largest side


class SceneRandomizer:
    """Applies the randomisation of the module docstring to a :class:`~.dataset.SceneGenerator`'s
    backend. ``seed`` fixes the distractors' shapes and sizes (built once)."""

    def __init__(self, backend, textures, seed: int = 0) -> None:
        import pybullet as p

        self.backend = backend
        self.textures = textures
        self._p = p
        cid = backend.client_id
        self._cid = cid
        rng = np.random.default_rng(seed)
        self.distractors: list[_Distractor] = []
        shapes = ("box", "cylinder", "sphere", "box", "cylinder", "box", "sphere", "cylinder")
        for shape in shapes:
            if shape == "box":
                half = rng.uniform(0.015, 0.08, 3)
                vs = p.createVisualShape(p.GEOM_BOX, halfExtents=half.tolist(), physicsClientId=cid)
                hh, rad = float(half[2]), float(half[:2].max())
            elif shape == "cylinder":
                r, h = rng.uniform(0.008, 0.05), rng.uniform(0.03, 0.25)
                vs = p.createVisualShape(p.GEOM_CYLINDER, radius=r, length=h, physicsClientId=cid)
                hh, rad = float(h / 2), float(r)
            else:
                r = rng.uniform(0.015, 0.05)
                vs = p.createVisualShape(p.GEOM_SPHERE, radius=r, physicsClientId=cid)
                hh = rad = float(r)
            uid = p.createMultiBody(
                baseMass=0.0,
                baseCollisionShapeIndex=-1,
                baseVisualShapeIndex=vs,
                basePosition=[0.0, 0.0, PARK_Z_M],
                physicsClientId=cid,
            )
            self.distractors.append(_Distractor(int(uid), shape, hh, rad))
        self._shaft_links = {}
        for name, spec in backend.shaft_specs.items():
            body = backend.body(name)
            self._shaft_links[name] = [(body.links[pt.name], pt) for pt in spec.parts]

    def _colour(self, uid: int, link: int, rgb, specular: float | None = None, tex=None) -> None:
        kw = {}
        if specular is not None:
            kw["specularColor"] = [specular] * 3
        if tex is not None:
            kw["textureUniqueId"] = int(tex)
        self._p.changeVisualShape(
            uid, link, rgbaColor=[*rgb, 1.0], physicsClientId=self._cid, **kw
        )

    def apply(self, rng: np.random.Generator, box_T_world, box_outer_xy) -> dict:
        """Recolour the box and the shafts, place distractors; returns JSON-friendly meta."""
        from fsm_handover.frames import quat_from_R, rpy_to_R

        meta: dict = {}
        box_uid = self.backend.body("box").uid
        if rng.random() < 0.4:
            tex = int(rng.integers(len(self.textures.texture_ids)))
            self._colour(box_uid, -1, [1.0, 1.0, 1.0], tex=self.textures.texture_ids[tex])
            meta["box"] = {"texture": tex}
        else:
            rgb = _hsv(rng, (0.0, 1.0), (0.0, 0.9), (0.15, 0.95))
            self._colour(box_uid, -1, rgb, tex=-1)
            meta["box"] = {"rgb": [round(v, 3) for v in rgb]}
        finishes = {}
        for name, links in self._shaft_links.items():
            uid = self.backend.body(name).uid
            spec = self.backend.shaft_specs[name]
            for link, part in links:
                pname = "flange" if (part.kind == "collar" and spec.name == "CSI") else part.name
                rgb, finish = part_finish(rng, part.kind, pname)
                self._colour(uid, link, rgb, specular=float(rng.uniform(0.1, 1.0)))
                finishes[f"{spec.name}/{part.name}"] = finish
        meta["finishes"] = finishes
        n = int(rng.integers(0, MAX_DISTRACTORS + 1))
        chosen = set(rng.choice(len(self.distractors), size=n, replace=False).tolist())
        placed = []
        hx, hy = box_outer_xy[0] / 2, box_outer_xy[1] / 2
        for k, d in enumerate(self.distractors):
            if k not in chosen:
                self._p.resetBasePositionAndOrientation(
                    d.uid, [0.0, 0.0, PARK_Z_M], [0, 0, 0, 1], physicsClientId=self._cid
                )
                continue
            # A point in a ring 0.03-0.30 m around the box's outer wall, on the table.
            while True:
                x = rng.uniform(-hx - 0.30, hx + 0.30)
                y = rng.uniform(-hy - 0.30, hy + 0.30)
                reach = 0.03 + max(d.half_height_m, d.radius_m)
                if abs(x) > hx + reach or abs(y) > hy + reach:
                    break
            lying = d.shape == "cylinder" and rng.random() < 0.5
            rpy = (math.pi / 2 if lying else 0.0, 0.0, rng.uniform(0, 2 * math.pi))
            R = box_T_world[:3, :3] @ rpy_to_R(np.array(rpy))
            z = d.radius_m if lying else d.half_height_m
            p_w = box_T_world[:3, :3] @ np.array([x, y, 0.0]) + box_T_world[:3, 3]
            p_w = p_w + np.array([0.0, 0.0, z])
            self._p.resetBasePositionAndOrientation(
                d.uid, p_w.tolist(), quat_from_R(R).tolist(), physicsClientId=self._cid
            )
            rgb = (
                _hsv(rng, (0.09, 0.15), (0.5, 0.95), (0.5, 0.95))
                if rng.random() < 0.25
                else _hsv(rng, (0.0, 1.0), (0.0, 1.0), (0.1, 0.95))
            )
            self._colour(d.uid, -1, rgb, specular=float(rng.uniform(0.0, 1.0)))
            placed.append(d.shape)
        meta["distractors"] = placed
        return meta


def camera_effects(rgb: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, dict]:
    """``rgb`` through a random camera (see the module docstring) and what was drawn."""
    import cv2

    img = rgb.astype(np.float32) / 255.0
    gain = float(np.exp(rng.uniform(math.log(0.55), math.log(1.6))))
    gamma = float(rng.uniform(0.75, 1.35))
    wb = rng.uniform(0.9, 1.1, 3).astype(np.float32)
    img = np.clip(img * gain * wb, 0.0, 1.0) ** gamma
    meta: dict = {"gain": round(gain, 3), "gamma": round(gamma, 3)}
    u = rng.random()
    if u < 0.35:
        sigma = float(rng.uniform(0.4, 1.6))
        img = cv2.GaussianBlur(img, (0, 0), sigma)
        meta["blur"] = {"gaussian_px": round(sigma, 2)}
    elif u < 0.55:
        n = int(rng.integers(3, 10))
        k = np.zeros((n, n), np.float32)
        k[n // 2, :] = 1.0 / n
        M = cv2.getRotationMatrix2D(((n - 1) / 2, (n - 1) / 2), rng.uniform(0, 180), 1.0)
        k = cv2.warpAffine(k, M, (n, n))
        k /= max(float(k.sum()), 1e-6)
        img = cv2.filter2D(img, -1, k)
        meta["blur"] = {"motion_px": n}
    shot = float(rng.uniform(0.0, 0.02))
    read = float(rng.uniform(0.0, 0.03))
    noise = rng.standard_normal(img.shape).astype(np.float32)
    img = img + noise * np.sqrt(shot * np.clip(img, 0, 1) + read * read)
    out = np.clip(np.rint(img * 255.0), 0, 255).astype(np.uint8)
    meta.update({"shot_noise": round(shot, 4), "read_noise": round(read, 4)})
    if rng.random() < 0.3:
        q = int(rng.integers(35, 90))
        ok, enc = cv2.imencode(".jpg", out[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, q])
        if ok:
            out = np.ascontiguousarray(cv2.imdecode(enc, cv2.IMREAD_COLOR)[:, :, ::-1])
            meta["jpeg_quality"] = q
    return out, meta
