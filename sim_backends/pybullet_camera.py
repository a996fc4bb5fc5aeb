"""An eye-in-hand RGB-D camera rendered by pybullet on demand.

The optical frame (x right, y down, z forward) is the massless link
``wrist_camera_optical`` of the robot's URDF. The projection matrix is built from the
intrinsics ``K`` (square pixels, principal point at the image centre, pixel centres at
integer coordinates as in OpenCV), so the two agree by construction. Depth is the metric
distance along the optical axis computed from the z-buffer; pixels that see nothing
(background) read 0, like a RealSense's "no return".
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pybullet as p

from fsm_handover.frames import inv_T, make_T
from fsm_handover.sim_backends.base import RGBDFrame
from fsm_handover.sim_backends.cell_config import CameraConfig

_GL_FROM_OPT = np.diag([1.0, -1.0, -1.0, 1.0])


def intrinsics(cfg: CameraConfig) -> np.ndarray:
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
    rgb: np.ndarray, depth: np.ndarray, cfg: CameraConfig, rng: np.random.Generator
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


class PybulletCamera:
    """A wrist camera: :meth:`capture` returns an :class:`RGBDFrame` (robot base frame).

    ``clock`` returns the simulation time [s]; ``T_world_base`` is the robot's base pose.
    """

    def __init__(
        self,
        *,
        client: int,
        body: int,
        optical_link: int,
        T_world_base: np.ndarray,
        T_hand_cam: np.ndarray,
        cfg: CameraConfig,
        clock: Callable[[], float],
        renderer: int = p.ER_TINY_RENDERER,
    ) -> None:
        self._cid = client
        self._body = body
        self._link = optical_link
        self._T_base_world = inv_T(T_world_base)
        self._T_hand_cam = np.array(T_hand_cam, dtype=float)
        self.config = cfg
        self._clock = clock
        self._renderer = renderer
        self._K = intrinsics(cfg)
        self._K.flags.writeable = False
        shift = TINY_RENDERER_SHIFT_PX if renderer == p.ER_TINY_RENDERER else (0.0, 0.0)
        self._proj = (
            projection_matrix(self._K, cfg.width_px, cfg.height_px, cfg.near_m, cfg.far_m, shift)
            .T.flatten()
            .tolist()
        )
        self._rng = np.random.default_rng(cfg.seed)
        self._last: RGBDFrame | None = None
        self.n_rendered = 0

    @property
    def K(self) -> np.ndarray:
        """Intrinsics [px], 3x3 (read-only)."""
        return self._K

    @property
    def T_hand_cam(self) -> np.ndarray:
        """Pose of the optical frame in the ``panda_hand`` frame (the mount, fixed)."""
        return self._T_hand_cam.copy()

    @property
    def resolution(self) -> tuple[int, int]:
        """(width, height) [px]."""
        return (self.config.width_px, self.config.height_px)

    def T_world_cam(self) -> np.ndarray:
        """Current pose of the optical frame in the world."""
        st = p.getLinkState(
            self._body, self._link, computeForwardKinematics=True, physicsClientId=self._cid
        )
        R = np.array(p.getMatrixFromQuaternion(st[5])).reshape(3, 3)
        return make_T(R, st[4])

    def T_base_cam(self) -> np.ndarray:
        """Current pose of the optical frame in the robot base frame."""
        return self._T_base_world @ self.T_world_cam()

    def render(self, *, segmentation: bool = False):
        """Render now (no rate limit, no noise): (rgb uint8 HxWx3, zbuffer HxW, seg or None)."""
        cfg = self.config
        view = inv_T(self.T_world_cam() @ _GL_FROM_OPT).T.flatten().tolist()
        flags = (
            p.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX
            if segmentation
            else p.ER_NO_SEGMENTATION_MASK
        )
        _, _, rgba, zbuf, seg = p.getCameraImage(
            cfg.width_px,
            cfg.height_px,
            viewMatrix=view,
            projectionMatrix=self._proj,
            renderer=self._renderer,
            flags=flags,
            shadow=0,
            lightDirection=[0.3, 0.2, 1.0],
            physicsClientId=self._cid,
        )
        rgba = np.asarray(rgba, dtype=np.uint8).reshape(cfg.height_px, cfg.width_px, 4)
        zbuf = np.asarray(zbuf, dtype=np.float32).reshape(cfg.height_px, cfg.width_px)
        seg_arr = (
            np.asarray(seg, dtype=np.int64).reshape(cfg.height_px, cfg.width_px)
            if segmentation
            else None
        )
        return np.ascontiguousarray(rgba[:, :, :3]), zbuf, seg_arr

    def capture(self) -> RGBDFrame:
        """The latest frame: rendered now unless one was rendered less than 1/rate_hz ago."""
        t = float(self._clock())
        last = self._last
        if last is not None and t - last.t_s < 1.0 / self.config.rate_hz - 1e-9:
            return last
        rgb, zbuf, _ = self.render()
        cfg = self.config
        depth = zbuffer_to_depth(zbuf, cfg.near_m, cfg.far_m)
        rgb, depth = add_noise(rgb, depth, cfg, self._rng)
        T = self.T_base_cam()
        for arr in (rgb, depth, T):
            arr.flags.writeable = False
        frame = RGBDFrame(rgb=rgb, depth_m=depth, K=self._K, T_base_cam=T, t_s=t)
        self._last = frame
        self.n_rendered += 1
        return frame
