"""Scene extras for perception work on the pybullet cell: lighting, table looks, plates.

Nothing here changes how :class:`~.pybullet_backend.PybulletBackend` builds or steps the
cell; everything goes through its public handles (``client_id``, ``robot(...)``,
``truth``, ``body(...)``):

- :func:`render_view` renders a robot's camera (or any optical-frame pose with that
  camera's intrinsics) with a chosen :class:`Lighting`, returning RGB, metric depth and a
  ground-truth :class:`~.pybullet_truth.SegmentationFrame` from a *single*
  ``getCameraImage`` call (so ``truth.gt_boxes(..., seg=view.seg)`` needs no second
  render);
- :func:`random_lighting` draws light direction, tint and ambient/diffuse/specular
  coefficients; :func:`set_table_look` recolours or retextures the table, with textures
  from a :class:`TextureBank` of procedural images (wood grain, noise, checker, stripes)
  generated once and loaded once;
- :func:`place_camera` moves a robot's arm (teleport, by damped least-squares IK) so
  that its wrist camera's optical frame reaches a goal pose;
- :func:`add_textured_plates` adds a static body made of thin textured OBJ plates (the
  same plate as the hand's ArUco marker) on an optional backing box, e.g. a 3D
  calibration target; :func:`remove_body` takes it out again.

For dataset generation, calibration and tests: the default pipeline never calls these.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pybullet as p

from fsm_handover.frames import R_to_rpy, inv_T, quat_from_R, rpy_to_R
from fsm_handover.sim_backends._kin import solve_ik
from fsm_handover.sim_backends.assets import (
    TABLE_RGBA,
    _write_atomic,
    default_asset_dir,
)
from fsm_handover.sim_backends.errors import BackendError
from fsm_handover.sim_backends.pybullet_camera import (
    _GL_FROM_OPT,
    TINY_RENDERER_SHIFT_PX,
    projection_matrix,
    zbuffer_to_depth,
)
from fsm_handover.sim_backends.pybullet_truth import SegmentationFrame

# -------------------------------------------------------------------------------- lighting


@dataclass(frozen=True)
class Lighting:
    """TinyRenderer lighting of one render.

    ``direction``: (3,) world direction *towards* the light (pybullet's
    ``lightDirection``); ``color``: (3,) light colour in [0, 1]; ``ambient``,
    ``diffuse``, ``specular``: the shading coefficients; ``shadow``: cast shadows.
    The default is the backend camera's own lighting.
    """

    direction: tuple[float, float, float] = (0.3, 0.2, 1.0)
    color: tuple[float, float, float] = (1.0, 1.0, 1.0)
    ambient: float = 0.6
    diffuse: float = 0.35
    specular: float = 0.05
    shadow: bool = False

    def kwargs(self) -> dict[str, object]:
        """Keyword arguments for ``p.getCameraImage``."""
        return {
            "lightDirection": [float(v) for v in self.direction],
            "lightColor": [float(v) for v in self.color],
            "lightAmbientCoeff": float(self.ambient),
            "lightDiffuseCoeff": float(self.diffuse),
            "lightSpecularCoeff": float(self.specular),
            "shadow": int(bool(self.shadow)),
        }

    def to_dict(self) -> dict[str, object]:
        """JSON-friendly form (for dataset metadata)."""
        return {
            "direction": [round(float(v), 4) for v in self.direction],
            "color": [round(float(v), 4) for v in self.color],
            "ambient": round(float(self.ambient), 4),
            "diffuse": round(float(self.diffuse), 4),
            "specular": round(float(self.specular), 4),
            "shadow": bool(self.shadow),
        }


def random_lighting(rng: np.random.Generator) -> Lighting:
    """A random lighting: light 25-90° above the horizon from any azimuth, a near-white
    tint (each channel 0.8-1.0), ambient 0.35-0.8, diffuse 0.2-0.6, specular 0-0.4,
    shadows in a third of the draws."""
    elev = math.radians(rng.uniform(25.0, 90.0))
    az = rng.uniform(0.0, 2 * math.pi)
    direction = (
        math.cos(elev) * math.cos(az),
        math.cos(elev) * math.sin(az),
        math.sin(elev),
    )
    color = tuple(float(c) for c in rng.uniform(0.8, 1.0, 3))
    return Lighting(
        direction=direction,  # type: ignore[arg-type]
        color=color,  # type: ignore[arg-type]
        ambient=float(rng.uniform(0.35, 0.8)),
        diffuse=float(rng.uniform(0.2, 0.6)),
        specular=float(rng.uniform(0.0, 0.4)),
        shadow=bool(rng.random() < 1.0 / 3.0),
    )


# -------------------------------------------------------------------------------- rendering


@dataclass(frozen=True, eq=False)
class RenderedView:
    """One render: ``rgb`` uint8 (H, W, 3); ``depth_m`` float32 (H, W) along the optical
    axis [m] (0 = nothing); ``seg`` the ground-truth segmentation (None if not asked);
    ``K`` (3, 3) [px]; ``T_world_cam`` / ``T_base_cam`` (4, 4) optical frame poses."""

    rgb: np.ndarray
    depth_m: np.ndarray
    seg: SegmentationFrame | None
    K: np.ndarray
    T_world_cam: np.ndarray
    T_base_cam: np.ndarray


def _segmentation_names(backend) -> dict[str, tuple[int, int | None]]:
    names: dict[str, tuple[int, int | None]] = {}
    for name in backend.truth.body_names:
        body = backend.body(name)
        names[name] = (body.uid, None)
        for link_name, idx in body.links.items():
            names[f"{name}/{link_name}"] = (body.uid, idx)
    return names


def render_view(
    backend,
    robot: str = "giver",
    camera: str = "wrist",
    *,
    T_world_cam: np.ndarray | None = None,
    lighting: Lighting | None = None,
    segmentation: bool = True,
) -> RenderedView:
    """Render ``robot``'s ``camera`` (intrinsics, size, clipping planes) now.

    ``T_world_cam``: optical-frame pose to render from (default: where the camera is);
    ``lighting``: default :class:`Lighting` ``()`` (the camera's own). The projection is
    the camera's, TinyRenderer's half-pixel shift included, so ``K`` holds exactly.
    """
    cams = backend.robot(robot).cameras
    if camera not in cams:
        raise BackendError(f"robot '{robot}' has no camera '{camera}'; cameras: {list(cams)}")
    cam = cams[camera]
    cfg = cam.config
    T_wc = cam.T_world_cam() if T_world_cam is None else np.asarray(T_world_cam, dtype=float)
    light = lighting if lighting is not None else Lighting()
    proj = projection_matrix(
        cam.K, cfg.width_px, cfg.height_px, cfg.near_m, cfg.far_m, TINY_RENDERER_SHIFT_PX
    )
    view = inv_T(T_wc @ _GL_FROM_OPT).T.flatten().tolist()
    flags = (
        p.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX if segmentation else p.ER_NO_SEGMENTATION_MASK
    )
    _, _, rgba, zbuf, seg = p.getCameraImage(
        cfg.width_px,
        cfg.height_px,
        viewMatrix=view,
        projectionMatrix=proj.T.flatten().tolist(),
        renderer=p.ER_TINY_RENDERER,
        flags=flags,
        physicsClientId=backend.client_id,
        **light.kwargs(),
    )
    h, w = cfg.height_px, cfg.width_px
    rgb = np.ascontiguousarray(np.asarray(rgba, dtype=np.uint8).reshape(h, w, 4)[:, :, :3])
    depth = zbuffer_to_depth(
        np.asarray(zbuf, dtype=np.float32).reshape(h, w), cfg.near_m, cfg.far_m
    )
    T_base_cam = inv_T(backend.robot(robot).T_world_base) @ T_wc
    seg_frame = None
    if segmentation:
        s = np.asarray(seg, dtype=np.int64).reshape(h, w)
        seg_frame = SegmentationFrame(
            body_id=np.where(s >= 0, s & ((1 << 24) - 1), -1).astype(np.int32),
            link_index=np.where(s >= 0, (s >> 24) - 1, -1).astype(np.int32),
            K=cam.K,
            T_base_cam=T_base_cam,
            T_world_cam=T_wc,
            t_s=backend.t_s,
            names=_segmentation_names(backend),
        )
    return RenderedView(rgb, depth, seg_frame, cam.K, T_wc, T_base_cam)


def place_camera(
    backend,
    robot: str,
    T_world_cam_goal: np.ndarray,
    q_inits: Sequence[np.ndarray] = (),
    camera: str = "wrist",
    *,
    iters: int = 200,
) -> np.ndarray:
    """Teleport ``robot``'s arm so that its ``camera`` optical frame sits at ``T_world_cam_goal``.

    Tries damped least-squares IK from each of ``q_inits`` (default: the current
    configuration) and returns the joint angles (7,) [rad]; raises :class:`BackendError`
    if none converges within the joint limits (the arm is then left where the last try
    ended: call ``reset_joints`` to restore it).
    """
    rob = backend.robot(robot)
    cam = rob.cameras[camera]
    T_world_hand = np.asarray(T_world_cam_goal, dtype=float) @ inv_T(cam.T_hand_cam)
    starts = list(q_inits) or [rob.read().q_rad]
    last: BackendError | None = None
    for q0 in starts:
        try:
            q = solve_ik(rob, "panda_hand", T_world_hand, np.asarray(q0, dtype=float), iters=iters)
        except BackendError as exc:
            last = exc
            continue
        rob.reset_joints(q)
        return q
    raise BackendError(
        f"no IK solution for {robot}'s camera goal pose from {len(starts)} start(s): {last}"
    )


# -------------------------------------------------------------------------------- table looks


def _wood(rng: np.random.Generator, size: int) -> np.ndarray:
    y, x = np.mgrid[0:size, 0:size].astype(np.float32) / size
    freq = rng.uniform(8.0, 30.0)
    warp = 0.05 * np.sin(2 * np.pi * (x * rng.uniform(1, 4) + rng.uniform(0, 1)))
    rings = 0.5 + 0.5 * np.sin(2 * np.pi * freq * (y + warp + 0.02 * rng.standard_normal()))
    return rings**2


def _noise(rng: np.random.Generator, size: int) -> np.ndarray:
    import cv2

    small = rng.random((size // 16, size // 16)).astype(np.float32)
    big = cv2.resize(small, (size, size), interpolation=cv2.INTER_CUBIC)
    fine = rng.random((size, size)).astype(np.float32)
    return np.clip(0.75 * big + 0.25 * fine, 0.0, 1.0)


def _checker(rng: np.random.Generator, size: int) -> np.ndarray:
    n = int(rng.integers(4, 16))
    y, x = np.mgrid[0:size, 0:size] * n // size
    return ((x + y) % 2).astype(np.float32)


def _stripes(rng: np.random.Generator, size: int) -> np.ndarray:
    y, x = np.mgrid[0:size, 0:size].astype(np.float32) / size
    a = rng.uniform(0, np.pi)
    t = x * math.cos(a) + y * math.sin(a)
    return (np.sin(2 * np.pi * rng.uniform(5, 25) * t) > 0).astype(np.float32)


def random_surface_rgb(rng: np.random.Generator, max_saturation: float = 0.45) -> np.ndarray:
    """A surface colour (3,) in [0, 1]: any hue, saturation <= ``max_saturation``, value
    0.25-0.95 (workshop tables, not the saturated gold/green of the shaft parts)."""
    import colorsys

    h = rng.uniform(0.0, 1.0)
    s = rng.uniform(0.0, max_saturation)
    v = rng.uniform(0.25, 0.95)
    return np.array(colorsys.hsv_to_rgb(h, s, v))


class TextureBank:
    """Procedural table textures (``n`` RGB PNGs), written to the asset cache and loaded once.

    ``seed`` fixes the images; ``size_px`` their side. :attr:`texture_ids` are pybullet
    texture ids of ``backend``'s client.
    """

    PATTERNS = ("wood", "noise", "checker", "stripes")

    def __init__(self, backend, n: int = 12, seed: int = 0, size_px: int = 256) -> None:
        import cv2

        if n < 1:
            raise BackendError(f"TextureBank needs n >= 1, got {n}")
        rng = np.random.default_rng(seed)
        root = Path(backend.cell.asset_dir) if backend.cell.asset_dir else default_asset_dir()
        makers = {"wood": _wood, "noise": _noise, "checker": _checker, "stripes": _stripes}
        self.texture_ids: list[int] = []
        self.patterns: list[str] = []
        for i in range(n):
            name = self.PATTERNS[i % len(self.PATTERNS)]
            t = makers[name](rng, size_px)[:, :, None]
            c0 = random_surface_rgb(rng)
            c1 = random_surface_rgb(rng)
            img = np.clip((c0 * (1 - t) + c1 * t) * 255.0, 0, 255).astype(np.uint8)
            ok, png = cv2.imencode(".png", cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
            if not ok:
                raise BackendError("could not encode a table texture")
            data = png.tobytes()
            path = root / f"table_tex_{hashlib.sha1(data).hexdigest()[:12]}.png"
            _write_atomic(path, data)
            tid = p.loadTexture(str(path), physicsClientId=backend.client_id)
            if tid < 0:
                raise BackendError(f"pybullet could not load the texture {path}")
            self.texture_ids.append(int(tid))
            self.patterns.append(name)


def set_table_look(
    backend,
    rgba: Sequence[float] | None = None,
    texture_id: int | None = None,
) -> None:
    """Recolour the table (``rgba``, default its asset colour) and set or clear its texture.

    ``texture_id``: a pybullet texture id (e.g. from :class:`TextureBank`), or None for a
    plain colour.
    """
    uid = backend.body("table").uid
    colour = [float(v) for v in (rgba if rgba is not None else TABLE_RGBA)]
    p.changeVisualShape(
        uid,
        -1,
        rgbaColor=colour,
        textureUniqueId=-1 if texture_id is None else int(texture_id),
        physicsClientId=backend.client_id,
    )


# -------------------------------------------------------------------------------- plates


def grid_plate_obj_text(side_m: float, thickness_m: float, mtl_name: str, n: int = 8) -> str:
    """OBJ text of a square plate whose textured front face (z = 0, u right, v up) is an
    ``n`` x ``n`` grid of quads, so that a renderer interpolating texture coordinates
    affinely within a triangle still places the texture within a fraction of a pixel
    under strong perspective; back and sides map to the texture's white corner."""
    a, t = side_m / 2, thickness_m
    lines = [f"mtllib {mtl_name}", "o plate", "usemtl marker"]
    ticks = [-a + 2 * a * i / n for i in range(n + 1)]
    for y in ticks:
        for x in ticks:
            lines.append(f"v {x:.9g} {y:.9g} 0")
    for i in range(n + 1):
        for j in range(n + 1):
            lines.append(f"vt {j / n:.9g} {i / n:.9g}")
    base = (n + 1) ** 2
    for x, y in ((-a, -a), (a, -a), (a, a), (-a, a)):
        lines.append(f"v {x:.9g} {y:.9g} {-t:.9g}")
    lines.append("vt 0.005 0.005")
    w = base + 1
    lines += ["vn 0 0 1", "vn 0 0 -1", "vn 1 0 0", "vn -1 0 0", "vn 0 1 0", "vn 0 -1 0"]

    def vid(i: int, j: int) -> int:
        return i * (n + 1) + j + 1

    for i in range(n):
        for j in range(n):
            v00, v01, v11, v10 = vid(i, j), vid(i, j + 1), vid(i + 1, j + 1), vid(i + 1, j)
            lines.append(f"f {v00}/{v00}/1 {v01}/{v01}/1 {v11}/{v11}/1")
            lines.append(f"f {v00}/{v00}/1 {v11}/{v11}/1 {v10}/{v10}/1")
    b0, b1, b2, b3 = base + 1, base + 2, base + 3, base + 4
    c0, c1, c2, c3 = vid(0, 0), vid(0, n), vid(n, n), vid(n, 0)
    lines += [f"f {b0}/{w}/2 {b2}/{w}/2 {b1}/{w}/2", f"f {b0}/{w}/2 {b3}/{w}/2 {b2}/{w}/2"]
    sides = [
        ((c1, b1, b2, c2), 3),
        ((c0, c3, b3, b0), 4),
        ((c3, c2, b2, b3), 5),
        ((c0, b0, b1, c1), 6),
    ]
    for (i0, i1, i2, i3), nrm in sides:
        lines.append(f"f {i0}/{w}/{nrm} {i1}/{w}/{nrm} {i2}/{w}/{nrm}")
        lines.append(f"f {i0}/{w}/{nrm} {i2}/{w}/{nrm} {i3}/{w}/{nrm}")
    return "\n".join(lines) + "\n"


def _origin_xml(T: np.ndarray) -> str:
    rpy = R_to_rpy(T[:3, :3])
    if not np.allclose(rpy_to_R(rpy), T[:3, :3], atol=1e-9):  # pragma: no cover - a bug
        raise BackendError(f"R_to_rpy failed for {T[:3, :3].tolist()}")
    xyz = " ".join(f"{float(v):.9g}" for v in T[:3, 3])
    return f'<origin xyz="{xyz}" rpy="{" ".join(f"{float(v):.12g}" for v in rpy)}"/>'


@dataclass(frozen=True, eq=False)
class TexturedPlate:
    """A square plate: ``T_body_plate`` (4, 4) pose of its front face centre (z out of the
    face, texture x right and y up) in the body frame; ``side_m`` [m]; ``texture`` uint8
    (S, S) grey or (S, S, 3) RGB image, row 0 at the top (+y)."""

    T_body_plate: np.ndarray
    side_m: float
    texture: np.ndarray


def add_textured_plates(
    backend,
    stem: str,
    T_world_body: np.ndarray,
    plates: Sequence[TexturedPlate],
    *,
    backing_box: tuple[np.ndarray, tuple[float, float, float]] | None = None,
    backing_rgba: tuple[float, float, float, float] = (0.85, 0.85, 0.85, 1.0),
    thickness_m: float = 0.002,
    grid: int = 8,
) -> int:
    """Add a static, massless body of textured plates (and an optional backing box).

    ``stem`` names the cached files; ``backing_box``: (``T_body_box`` (4, 4), box size
    (3,) [m]). Returns the pybullet body id (see :func:`remove_body`). The body has no
    collision shapes and is not in the backend's body index.
    """
    import cv2

    if not plates:
        raise BackendError("add_textured_plates needs at least one plate")
    root = Path(backend.cell.asset_dir) if backend.cell.asset_dir else default_asset_dir()
    root.mkdir(parents=True, exist_ok=True)
    links = []
    for i, plate in enumerate(plates):
        tex = np.asarray(plate.texture, dtype=np.uint8)
        bgr = cv2.cvtColor(tex, cv2.COLOR_GRAY2BGR if tex.ndim == 2 else cv2.COLOR_RGB2BGR)
        ok, png = cv2.imencode(".png", bgr)
        if not ok:
            raise BackendError("could not encode a plate texture")
        data = png.tobytes()
        digest = hashlib.sha1(data + repr((plate.side_m, grid)).encode()).hexdigest()[:12]
        png_path = root / f"{stem}_{i}_{digest}.png"
        _write_atomic(png_path, data)
        mtl_path = root / f"{stem}_{i}_{digest}.mtl"
        _write_atomic(
            mtl_path,
            (
                "newmtl marker\nKa 1 1 1\nKd 1 1 1\nKs 0 0 0\nNs 1\nd 1\nillum 1\n"
                f"map_Kd {png_path.name}\n"
            ).encode(),
        )
        obj_path = root / f"{stem}_{i}_{digest}.obj"
        obj_text = grid_plate_obj_text(plate.side_m, thickness_m, mtl_path.name, grid)
        _write_atomic(obj_path, obj_text.encode())
        links.append((obj_path, np.asarray(plate.T_body_plate, dtype=float)))
    inertial = (
        '<inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0"/>'
        '<inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>'
    )
    base_visual = ""
    if backing_box is not None:
        T_box, size = backing_box
        sx, sy, sz = (float(v) for v in size)
        rgba = " ".join(f"{float(v):.4g}" for v in backing_rgba)
        base_visual = (
            f"<visual>{_origin_xml(np.asarray(T_box, dtype=float))}"
            f'<geometry><box size="{sx:.9g} {sy:.9g} {sz:.9g}"/></geometry>'
            f'<material name="{stem}_backing"><color rgba="{rgba}"/></material></visual>'
        )
    head = f'<?xml version="1.0"?>\n<robot name="{stem}">'
    out = [f'{head}<link name="base">{inertial}{base_visual}</link>']
    for i, (obj_path, T) in enumerate(links):
        out.append(
            f'<link name="plate_{i}">{inertial}<visual><origin xyz="0 0 0" rpy="0 0 0"/>'
            f'<geometry><mesh filename="{obj_path}" scale="1 1 1"/></geometry></visual></link>'
            f'<joint name="plate_{i}_joint" type="fixed"><parent link="base"/>'
            f'<child link="plate_{i}"/>{_origin_xml(T)}</joint>'
        )
    out.append("</robot>\n")
    text = "\n".join(out).encode()
    urdf_path = root / f"{stem}_{hashlib.sha1(text).hexdigest()[:12]}.urdf"
    _write_atomic(urdf_path, text)
    T = np.asarray(T_world_body, dtype=float)
    uid = p.loadURDF(
        str(urdf_path),
        basePosition=T[:3, 3].tolist(),
        baseOrientation=quat_from_R(T[:3, :3]),
        useFixedBase=True,
        physicsClientId=backend.client_id,
    )
    if uid < 0:
        raise BackendError(f"pybullet could not load {urdf_path}")
    return int(uid)


def remove_body(backend, uid: int) -> None:
    """Remove a body added by :func:`add_textured_plates`."""
    p.removeBody(int(uid), physicsClientId=backend.client_id)
