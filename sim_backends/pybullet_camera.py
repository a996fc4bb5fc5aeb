"""An RGB-D camera rendered by pybullet on demand, on a mount.

One camera class for both cells; only its mount differs: :class:`LinkMount` puts it on a
robot link (the Panda's eye-in-hand camera: the optical frame is the massless link
``wrist_camera_optical`` of the robot's URDF), :class:`WorldMount` fixes it in the world
(the H2R cell's camera beside the robot, aimed with :class:`FixedCameraConfig`). The
optical frame is x right, y down, z forward. The projection matrix is built from the
intrinsics ``K`` (square pixels, principal point at the image centre, pixel centres at
integer coordinates as in OpenCV), so the two agree by construction. Depth is the metric
distance along the optical axis computed from the z-buffer; pixels that see nothing
(background) read 0, like a RealSense's "no return".
"""

from __future__ import annotations

import time
import types
from collections.abc import Callable
from contextlib import nullcontext
from dataclasses import dataclass, replace
from typing import Protocol

import numpy as np
import pybullet as p

from fsm_handover.frames import T_from_pos_quat, inv_T, make_T, quat_from_R
from fsm_handover.reality import CameraError
from fsm_handover.sim_backends.base import RGBDFrame
from fsm_handover.sim_backends.cell_config import CameraConfig
from fsm_handover.sim_backends.errors import BackendError
from fsm_handover.sim_backends.render_cull import hidden_outside

_GL_FROM_OPT = np.diag([1.0, -1.0, -1.0, 1.0])


def intrinsics(cfg: CameraConfig | FixedCameraConfig) -> np.ndarray:
    """3x3 camera matrix ``K`` [px] of a camera configuration."""
    w, h = cfg.width_px, cfg.height_px
    f = (w / 2.0) / np.tan(np.deg2rad(cfg.hfov_deg) / 2.0)
    return np.array([[f, 0.0, (w - 1) / 2.0], [0.0, f, (h - 1) / 2.0], [0.0, 0.0, 1.0]])


# TinyRenderer's images sit half a pixel right of and above where a pixel-centre sampling
# OpenGL projection puts them (measured with small spheres: +0.5 px in u, -0.5 px in v);
# the projection matrix is shifted to cancel it so that ``K`` holds exactly.
TINY_RENDERER_SHIFT_PX = (0.5, -0.5)


def projection_matrix(
    K: np.ndarray,
    width_px: int,
    height_px: int,
    near_m: float,
    far_m: float,
    shift_px: tuple[float, float] = (0.0, 0.0),
) -> np.ndarray:
    """OpenGL projection (4x4, row-major math) matching ``K`` (pixel centres at integers).

    ``shift_px``: the renderer's own image shift (u, v) [px], compensated.
    """
    fx, fy = K[0, 0], K[1, 1]
    cx, cy = K[0, 2] - shift_px[0], K[1, 2] - shift_px[1]
    w, h, n, f = float(width_px), float(height_px), near_m, far_m
    P = np.zeros((4, 4))
    P[0, 0] = 2.0 * fx / w
    P[0, 2] = 1.0 - 2.0 * (cx + 0.5) / w
    P[1, 1] = 2.0 * fy / h
    P[1, 2] = 2.0 * (cy + 0.5) / h - 1.0
    P[2, 2] = -(f + n) / (f - n)
    P[2, 3] = -2.0 * f * n / (f - n)
    P[3, 2] = -1.0
    return P


def add_noise(
    rgb: np.ndarray,
    depth: np.ndarray,
    cfg: CameraConfig | FixedCameraConfig,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:
    """Gaussian pixel noise (``cfg.pixel_noise_std``, 8-bit levels) and depth noise
    (``cfg.depth_noise_std_m`` [m], on valid pixels only) from ``rng``; no-ops at zero."""
    if cfg.pixel_noise_std > 0.0:
        noisy = rgb.astype(np.float32) + rng.normal(0.0, cfg.pixel_noise_std, rgb.shape)
        rgb = np.clip(np.rint(noisy), 0, 255).astype(np.uint8)
    if cfg.depth_noise_std_m > 0.0:
        valid = depth > 0.0
        noise = rng.normal(0.0, cfg.depth_noise_std_m, depth.shape).astype(np.float32)
        depth = np.where(valid, np.maximum(depth + noise, 0.0), 0.0).astype(np.float32)
    return rgb, depth


def zbuffer_to_depth(zbuf: np.ndarray, near_m: float, far_m: float) -> np.ndarray:
    """Metric depth along the optical axis [m] (float32) from an OpenGL z-buffer in [0, 1].

    Pixels at the far plane (nothing rendered) become 0.
    """
    z = np.asarray(zbuf, dtype=np.float64)
    depth = far_m * near_m / (far_m - (far_m - near_m) * z)
    depth[z >= 1.0 - 1e-7] = 0.0
    return depth.astype(np.float32)


@dataclass(frozen=True)
class FixedCameraConfig:
    """An RGB-D camera fixed beside a robot, looking at ``target_base_m``.

    ``xyz_base_m``: optical centre in the robot base frame [m]; ``target_base_m``: the point
    it looks at [m]; image up is the base +z as far as possible. ``hfov_deg``: horizontal field
    of view; ``rate_hz``: most frames per second; noise in 8-bit levels / metres.
    """

    xyz_base_m: tuple[float, float, float] = (0.45, 0.05, 0.40)
    target_base_m: tuple[float, float, float] = (0.0, -0.34, 0.10)
    width_px: int = 192
    height_px: int = 144
    hfov_deg: float = 60.0
    near_m: float = 0.05
    far_m: float = 3.0
    rate_hz: float = 10.0
    pixel_noise_std: float = 0.0
    depth_noise_std_m: float = 0.0

    def T_base_cam(self) -> np.ndarray:
        """Pose of the optical frame in the robot base frame (z towards the target, x to the
        right of it with the base +z up)."""
        eye = np.asarray(self.xyz_base_m, dtype=float)
        fwd = np.asarray(self.target_base_m, dtype=float) - eye
        if np.linalg.norm(fwd) < 1e-6:
            raise BackendError("camera target must differ from its position")
        z = fwd / np.linalg.norm(fwd)
        up = np.array([0.0, 0.0, 1.0])
        x = np.cross(z, up) if abs(z @ up) < 0.99 else np.array([1.0, 0.0, 0.0])
        x /= np.linalg.norm(x)
        y = np.cross(z, x)
        return make_T(np.column_stack([x, y, z]), eye)


class CameraMount(Protocol):
    """Where a camera's optical frame is: in the world and in its robot's base frame."""

    def T_world_cam(self) -> np.ndarray: ...

    def T_base_cam(self) -> np.ndarray: ...


class WorldMount:
    """A camera fixed in the world at ``T_base_cam`` (4, 4) in the base frame of the robot
    at ``T_world_base``."""

    def __init__(self, T_world_base: np.ndarray, T_base_cam: np.ndarray) -> None:
        self._T_base_cam = np.array(T_base_cam, dtype=float)
        self._T_world_cam = np.asarray(T_world_base, dtype=float) @ self._T_base_cam

    def T_world_cam(self) -> np.ndarray:
        """Pose of the optical frame in the world (fixed)."""
        return self._T_world_cam.copy()

    def T_base_cam(self) -> np.ndarray:
        """Pose of the optical frame in the robot base frame (fixed)."""
        return self._T_base_cam.copy()


class LinkMount:
    """A camera whose optical frame is the link ``link`` of body ``body`` (it moves with it).

    ``T_world_base``: the robot's base pose; ``T_hand_cam``: the optical frame in the frame
    of the link the camera is bolted to (the hand), as built into the URDF.
    """

    def __init__(self, *, client: int, body: int, link: int, T_world_base: np.ndarray,
                 T_hand_cam: np.ndarray) -> None:
        self._cid = client
        self._body = body
        self._link = link
        self._T_base_world = inv_T(np.asarray(T_world_base, dtype=float))
        self.T_hand_cam = np.array(T_hand_cam, dtype=float)

    def T_world_cam(self) -> np.ndarray:
        """Current pose of the optical frame in the world."""
        st = p.getLinkState(
            self._body, self._link, computeForwardKinematics=True, physicsClientId=self._cid
        )
        return T_from_pos_quat(st[4], st[5])

    def T_base_cam(self) -> np.ndarray:
        """Current pose of the optical frame in the robot base frame."""
        return self._T_base_world @ self.T_world_cam()


class PybulletCamera:
    """A camera on a mount: :meth:`capture` returns an :class:`RGBDFrame` (robot base frame).

    Args:
        client: pybullet physics client id.
        mount: a :class:`WorldMount` or :class:`LinkMount`.
        cfg: image size, field of view, clipping planes, rate, noise.
        clock: returns the simulation time [s].
        renderer: pybullet renderer.
        seed: seed of the noise generator (default ``cfg.seed``).
        light_direction: the renderer's light direction (world frame).
        compensate_renderer_shift: shift the projection to cancel TinyRenderer's half-pixel
            image offset (:data:`TINY_RENDERER_SHIFT_PX`), so that ``K`` holds exactly.
        far_cut_fraction: depth beyond this fraction of ``far_m`` reads 0 (no return).
        error: how the true camera differs from its nominal model (the scenario's
            ``reality:``): the image is rendered with the true intrinsics, from the true
            mount, under the episode's light, with the extra noise; the frame reports the
            nominal ``K`` and the nominal pose, as an uncalibrated camera's driver does.
        dropout_rate: the fraction of frames in which something passes right in front of
            the lens (a plate that hides the whole view is put there for that render only).

    ``cull`` (default True): TinyRenderer draws only the links that can appear in the view
    (:mod:`~fsm_handover.sim_backends.render_cull`; the same image, cheaper: a
    quarter off the main job's render time).
    """

    cull: bool = True

    def __init__(
        self,
        *,
        client: int,
        mount: WorldMount | LinkMount,
        cfg: CameraConfig | FixedCameraConfig,
        clock: Callable[[], float],
        renderer: int = p.ER_TINY_RENDERER,
        seed: int | None = None,
        light_direction: tuple[float, float, float] = (0.3, 0.2, 1.0),
        compensate_renderer_shift: bool = True,
        far_cut_fraction: float | None = None,
        error: CameraError | None = None,
        dropout_rate: float = 0.0,
        dropout_seed: int = 0,
    ) -> None:
        self._cid = client
        self.mount = mount
        self.config = cfg
        self._clock = clock
        self._renderer = renderer
        self._light = list(light_direction)
        self._far_cut = far_cut_fraction
        self._K = intrinsics(cfg)
        self._K.flags.writeable = False
        shift = (
            TINY_RENDERER_SHIFT_PX
            if compensate_renderer_shift and renderer == p.ER_TINY_RENDERER
            else (0.0, 0.0)
        )
        error = None if error is None or error.is_ideal else error
        self._error = None  # the extra noise only: no reality object stays in the camera
        K_true = self._K
        self._T_nominal_true = None
        self._light_kw: dict = {}
        self._err_rng = None
        if error is not None:
            e = error
            self._error = types.SimpleNamespace(pixel_noise_std=e.pixel_noise_std,
                                                depth_noise_std_m=e.depth_noise_std_m)
            K_true = self._K.copy()
            K_true[0, 0] *= e.focal_scale
            K_true[1, 1] *= e.focal_scale
            K_true[0, 2] += e.center_offset_px[0]
            K_true[1, 2] += e.center_offset_px[1]
            T = np.array(e.T_nominal_true, dtype=float)
            self._T_nominal_true = None if np.array_equal(T, np.eye(4)) else T
            if e.light_direction is not None:
                self._light = list(e.light_direction)
                self._light_kw = {"lightAmbientCoeff": 0.6 * e.light_gain,
                                  "lightDiffuseCoeff": 0.35 * e.light_gain}
            self._err_rng = np.random.default_rng((seed if seed is not None else 0) + 7919)
        self._dropout = float(dropout_rate)
        self._drop_rng = np.random.default_rng(dropout_seed) if dropout_rate > 0 else None
        self._plate: int | None = None
        self.n_dropped = 0
        self.K_true = K_true  # what the renderer does (truth: for tests and tools, not agents)
        self._shift = shift
        self._views: dict[int, tuple[CameraConfig | FixedCameraConfig, np.ndarray, list]] = {}
        if seed is None:
            if not isinstance(cfg, CameraConfig):
                raise BackendError("a camera with a FixedCameraConfig needs a seed")
            seed = cfg.seed
        self._rng = np.random.default_rng(seed)
        self._last: RGBDFrame | None = None
        self._last_scale = 1
        self.n_rendered = 0
        self.render_s = 0.0  # wall time spent producing frames [s] (the episode's profile)

    def _view(self, downscale: int) -> tuple[CameraConfig | FixedCameraConfig, np.ndarray, list]:
        """(config, K, projection) of the image binned by ``downscale`` (cached)."""
        if downscale not in self._views:
            if not (isinstance(downscale, int) and downscale >= 1):
                raise BackendError(f"downscale must be an integer >= 1, got {downscale!r}")
            cfg = self.config
            if downscale > 1:
                cfg = replace(cfg, width_px=cfg.width_px // downscale,
                              height_px=cfg.height_px // downscale)
            K = self._K if downscale == 1 else intrinsics(cfg)
            K.flags.writeable = False
            K_true = self.K_true.copy()  # what the renderer does: the true camera, binned
            K_true[:2, :2] /= downscale
            K_true[:2, 2] = (K_true[:2, 2] + 0.5) / downscale - 0.5
            proj = projection_matrix(K_true, cfg.width_px, cfg.height_px, cfg.near_m,
                                     cfg.far_m, self._shift).T.flatten().tolist()
            self._views[downscale] = (cfg, K, proj)
        return self._views[downscale]

    @property
    def K(self) -> np.ndarray:
        """Intrinsics [px], 3x3 (read-only)."""
        return self._K

    @property
    def T_hand_cam(self) -> np.ndarray:
        """Pose of the optical frame in the hand frame (a camera on a link only)."""
        T = getattr(self.mount, "T_hand_cam", None)
        if T is None:
            raise BackendError("a camera fixed in the world has no T_hand_cam")
        return np.array(T)

    @property
    def T_hand_cam_true(self) -> np.ndarray:
        """Where the camera really is on the hand (truth: for tests and tools, not agents)."""
        T = self.T_hand_cam
        return T if self._T_nominal_true is None else T @ self._T_nominal_true

    @property
    def resolution(self) -> tuple[int, int]:
        """(width, height) [px]."""
        return (self.config.width_px, self.config.height_px)

    def T_world_cam(self) -> np.ndarray:
        """Current pose of the optical frame in the world."""
        return self.mount.T_world_cam()

    def T_base_cam(self) -> np.ndarray:
        """Current pose of the optical frame in the robot base frame."""
        return self.mount.T_base_cam()

    def render(self, *, segmentation: bool = False, downscale: int = 1, lighting=None):
        """Render now (no rate limit, no noise): (rgb uint8 HxWx3, zbuffer HxW, seg or None);
        ``downscale``: the image binned by this factor; ``lighting``: a
        :class:`~.scene_extras.Lighting` for this render instead of the camera's own (offline
        tools: the randomised datasets)."""
        cfg, _, proj = self._view(downscale)
        T_world_cam = self.mount.T_world_cam()
        if self._T_nominal_true is not None:  # the camera is not where its model says
            T_world_cam = T_world_cam @ self._T_nominal_true
        V = inv_T(T_world_cam @ _GL_FROM_OPT)
        view = V.T.flatten().tolist()
        flags = (
            p.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX
            if segmentation
            else p.ER_NO_SEGMENTATION_MASK
        )
        light = (lighting.kwargs() if lighting is not None
                 else {"shadow": 0, "lightDirection": self._light, **self._light_kw})
        cull = self.cull and self._renderer == p.ER_TINY_RENDERER and not light["shadow"]
        with (hidden_outside(self._cid, V, np.reshape(proj, (4, 4)).T) if cull
              else nullcontext()):
            _, _, rgba, zbuf, seg = p.getCameraImage(
                cfg.width_px,
                cfg.height_px,
                viewMatrix=view,
                projectionMatrix=proj,
                renderer=self._renderer,
                flags=flags,
                physicsClientId=self._cid,
                **light,
            )
        rgba = np.asarray(rgba, dtype=np.uint8).reshape(cfg.height_px, cfg.width_px, 4)
        zbuf = np.asarray(zbuf, dtype=np.float32).reshape(cfg.height_px, cfg.width_px)
        seg_arr = (
            np.asarray(seg, dtype=np.int64).reshape(cfg.height_px, cfg.width_px)
            if segmentation
            else None
        )
        return np.ascontiguousarray(rgba[:, :, :3]), zbuf, seg_arr

    def _render_occluded(self, downscale: int = 1) -> tuple[np.ndarray, np.ndarray]:
        """A frame with a plate just in front of the lens (then moved out of every view)."""
        from fsm_handover.sim_backends.occluder import add_visual_plate

        if self._plate is None:
            self._plate = add_visual_plate(self._cid, (0.0, 0.0, -50.0), (0.3, 0.3, 0.003))
        T = self.mount.T_world_cam()
        pos = (T[:3, :3] @ np.array([0.0, 0.0, max(0.03, 1.5 * self.config.near_m)])
               + T[:3, 3])
        p.resetBasePositionAndOrientation(self._plate, pos.tolist(), quat_from_R(T[:3, :3]),
                                          physicsClientId=self._cid)
        rgb, zbuf, _ = self.render(downscale=downscale)
        p.resetBasePositionAndOrientation(self._plate, [0.0, 0.0, -50.0], [0, 0, 0, 1],
                                          physicsClientId=self._cid)
        self.n_dropped += 1
        return rgb, zbuf

    def capture(self, downscale: int = 1) -> RGBDFrame:
        """The latest frame: rendered now unless one was rendered less than 1/rate_hz ago.

        ``downscale``: a frame binned by this factor (cheaper to render, its ``K`` scaled),
        for a state that only searches the image; asked at another factor at the same instant
        (e.g. full resolution once the search found something), the camera renders that
        instant again at the factor asked (the full frame of which the search had a binned
        copy).
        """
        t = float(self._clock())
        last = self._last
        if last is not None and t - last.t_s < 1.0 / self.config.rate_hz - 1e-9:
            if abs(t - last.t_s) > 1e-9 or self._last_scale == downscale:
                return last
        t0 = time.perf_counter()
        cfg, K, _ = self._view(downscale)
        if self._drop_rng is not None and self._drop_rng.uniform() < self._dropout:
            rgb, zbuf = self._render_occluded(downscale)
        else:
            rgb, zbuf, _ = self.render(downscale=downscale)
        depth = zbuffer_to_depth(zbuf, cfg.near_m, cfg.far_m)
        if self._far_cut is not None:
            depth[depth > self._far_cut * cfg.far_m] = 0.0
        rgb, depth = add_noise(rgb, depth, cfg, self._rng)
        if self._error is not None:
            rgb, depth = add_noise(rgb, depth, self._error, self._err_rng)
        T = self.T_base_cam()
        for arr in (rgb, depth, T):
            arr.flags.writeable = False
        frame = RGBDFrame(rgb=rgb, depth_m=depth, K=K, T_base_cam=T, t_s=t)
        self._last = frame
        self._last_scale = downscale
        self.n_rendered += 1
        self.render_s += time.perf_counter() - t0
        return frame
