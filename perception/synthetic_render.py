"""Render planar textures (ArUco markers) into synthetic camera images with a known pose.

Used to test marker tracking and target calibration without a simulator. A planar square
texture of side ``side_m`` lies in the plane ``z = 0`` of its frame, centred on the
origin, image-up along ``+y`` and image-right along ``+x`` (the ArUco marker frame, ``z``
towards a viewer who sees the texture unmirrored). It is warped into the image with the
homography ``K [r1 r2 t] A`` (``A`` maps texture pixels to plane coordinates), on a canvas
``supersample`` times finer and averaged down (``INTER_AREA``), which antialiases the
edges. Pixel centres sit at integer coordinates, as in ``K``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from fsm_handover.errors import FsmHandoverError

from ._aruco import get_dictionary


def marker_texture(
    marker_id: int,
    dictionary: str = "DICT_4X4_50",
    cell_px: int = 16,
    quiet_cells: int = 1,
) -> tuple[np.ndarray, float]:
    """A marker image (uint8, white quiet zone around it) and the ratio texture side / marker side.

    The marker (its black border included) spans ``(bits + 2) * cell_px`` pixels; the
    white quiet zone adds ``quiet_cells`` cells on every side.
    """
    import cv2

    d = get_dictionary(dictionary)
    n = int(d.markerSize) + 2
    if not 0 <= marker_id < d.bytesList.shape[0]:
        raise FsmHandoverError(
            f"marker id {marker_id} is not in {dictionary} (0..{d.bytesList.shape[0] - 1})"
        )
    marker = cv2.aruco.generateImageMarker(d, int(marker_id), n * cell_px, borderBits=1)
    q = quiet_cells * cell_px
    tex = cv2.copyMakeBorder(marker, q, q, q, q, cv2.BORDER_CONSTANT, value=255)
    return tex, (n + 2 * quiet_cells) / n


def _supersample_K(K: np.ndarray, s: int) -> np.ndarray:
    """Intrinsics of the same camera on a grid ``s`` times finer (pixel-centre convention)."""
    S = np.array([[s, 0.0, (s - 1) / 2.0], [0.0, s, (s - 1) / 2.0], [0.0, 0.0, 1.0]])
    return S @ np.asarray(K, dtype=float)


def plane_homography(
    K: np.ndarray, T_cam_plane: np.ndarray, side_m: float, texture_px: int
) -> np.ndarray:
    """Homography from texture pixel coordinates to image pixels for a square texture."""
    T = np.asarray(T_cam_plane, dtype=float)
    k = side_m / texture_px
    A = np.array(
        [[k, 0.0, -side_m / 2.0 + 0.5 * k], [0.0, -k, side_m / 2.0 - 0.5 * k], [0.0, 0.0, 1.0]]
    )
    M = np.column_stack([T[:3, 0], T[:3, 1], T[:3, 3]])
    return np.asarray(K, dtype=float) @ M @ A


def render_textures(
    image_size_wh: tuple[int, int],
    K: np.ndarray,
    items: Sequence[tuple[np.ndarray, np.ndarray, float]],
    *,
    background: int = 128,
    supersample: int = 4,
    noise_sigma: float = 0.0,
    rng: np.random.Generator | None = None,
) -> np.ndarray:
    """An RGB uint8 image of square textures ``(texture (S, S) uint8, T_cam_plane, side_m)``.

    Later items are painted over earlier ones (no depth test); a texture whose plane faces
    away from the camera or lies behind it is skipped. ``noise_sigma``: Gaussian pixel
    noise [grey levels] drawn from ``rng``.
    """
    import cv2

    W, H = int(image_size_wh[0]), int(image_size_wh[1])
    s = int(supersample)
    Ks = _supersample_K(K, s)
    canvas = np.full((H * s, W * s), float(background), dtype=np.float32)
    for tex, T_cam_plane, side_m in items:
        T = np.asarray(T_cam_plane, dtype=float)
        n_cam, p_cam = T[:3, 2], T[:3, 3]
        if p_cam[2] <= 0 or n_cam @ p_cam >= 0:
            continue
        Hm = plane_homography(Ks, T, side_m, tex.shape[1])
        warped = cv2.warpPerspective(
            tex.astype(np.float32),
            Hm,
            (W * s, H * s),
            flags=cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=0.0,
        )
        mask = cv2.warpPerspective(
            np.ones(tex.shape[:2], np.float32),
            Hm,
            (W * s, H * s),
            flags=cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=0.0,
        )
        canvas = canvas * (1.0 - mask) + warped
    img = cv2.resize(canvas, (W, H), interpolation=cv2.INTER_AREA) if s > 1 else canvas
    if noise_sigma > 0:
        gen = rng if rng is not None else np.random.default_rng(0)
        img = img + gen.normal(0.0, noise_sigma, img.shape)
    grey = np.clip(np.rint(img), 0, 255).astype(np.uint8)
    return np.repeat(grey[:, :, None], 3, axis=2)


def render_markers(
    image_size_wh: tuple[int, int],
    K: np.ndarray,
    markers: Sequence[tuple[int, np.ndarray]],
    marker_length_m: float,
    *,
    dictionary: str = "DICT_4X4_50",
    background: int = 128,
    supersample: int = 4,
    noise_sigma: float = 0.0,
    rng: np.random.Generator | None = None,
) -> np.ndarray:
    """An RGB image of ArUco markers ``(marker_id, T_cam_marker)`` of side ``marker_length_m``.

    ``marker_length_m`` is the side of the black square; each marker carries a one-cell
    white quiet zone.
    """
    items = []
    for marker_id, T_cam_marker in markers:
        tex, ratio = marker_texture(marker_id, dictionary)
        items.append((tex, T_cam_marker, marker_length_m * ratio))
    return render_textures(
        image_size_wh,
        K,
        items,
        background=background,
        supersample=supersample,
        noise_sigma=noise_sigma,
        rng=rng,
    )


def look_at(p_cam_m: np.ndarray, target_m: np.ndarray, up: np.ndarray | None = None) -> np.ndarray:
    """``T_world_cam`` of an optical frame (x right, y down, z forward) at ``p_cam_m``
    looking at ``target_m``; ``up`` is the world direction that appears up in the image
    (default +z, or +y when looking along z)."""
    p = np.asarray(p_cam_m, dtype=float)
    z = np.asarray(target_m, dtype=float) - p
    z = z / np.linalg.norm(z)
    if up is None:
        up = np.array([0.0, 0.0, 1.0]) if abs(z[2]) < 0.95 else np.array([0.0, 1.0, 0.0])
    x = np.cross(-np.asarray(up, dtype=float), z)
    if np.linalg.norm(x) < 1e-9:
        raise FsmHandoverError("look_at: 'up' is parallel to the viewing direction")
    x = x / np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, y, z])
    T[:3, 3] = p
    return T
