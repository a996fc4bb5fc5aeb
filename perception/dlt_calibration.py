"""Camera calibration by the Direct Linear Transformation (DLT) with a 3D target.

``calibrate_dlt`` estimates the 3x4 projection ``P ~ K [R | t]`` (``x_cam = R X + t``)
from at least six 3D-2D correspondences that are *not* coplanar:

1. Hartley normalisation: the image points are shifted to their centroid and scaled to
   a mean distance of √2, the 3D points to their centroid and a mean distance of √3.
2. Each correspondence gives two rows of ``A p = 0``; ``p`` is the right singular vector
   of the smallest singular value; ``P = T⁻¹ P̃ U`` undoes the normalisation.
3. Optionally (default) a few Levenberg-Marquardt steps minimise the geometric
   reprojection error over the 12 entries of ``P``.
4. ``P`` is decomposed by an RQ decomposition of its left 3x3 block into ``K`` (upper
   triangular, positive diagonal, ``K[2, 2] = 1``) and ``R`` (``det R = +1``, made so by
   the sign of ``P``), and ``t = K⁻¹ P[:, 3] / λ``.

The reprojection RMS is ``sqrt(mean_i |x_i - π(P X_i)|²)`` [px] over the points.

The target and YAML file handling live in :mod:`.calibration_target` and
:mod:`.camera_calibration` and are re-exported here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fsm_handover.errors import FsmHandoverError

from ._validate import frozen_array
from .calibration_target import (
    CalibrationTarget,
    TargetPoints,
    detect_target_points,
)
from .camera_calibration import (
    CameraCalibration,
    load_calibration,
    save_calibration,
)

__all__ = [
    "CalibrationError",
    "CalibrationTarget",
    "CameraCalibration",
    "DltResult",
    "TargetPoints",
    "calibrate_dlt",
    "decompose_projection",
    "detect_target_points",
    "estimate_projection_dlt",
    "load_calibration",
    "project",
    "reprojection_errors",
    "rq3",
    "save_calibration",
]

MIN_POINTS = 6


class CalibrationError(FsmHandoverError):
    """The correspondences cannot determine a camera (too few, coplanar, degenerate)."""


@dataclass(frozen=True, eq=False)
class DltResult:
    """A calibrated camera.

    ``P``: (3, 4) projection, scaled so that ``|P[2, :3]| = 1`` with ``det P[:, :3] > 0``;
    ``K``: (3, 3) intrinsics [px]; ``R``: (3, 3) rotation and ``t_m``: (3,) translation [m]
    with ``x_cam = R X_target + t``; ``rms_px``: reprojection RMS [px];
    ``residuals_px``: (N,) per-point reprojection error [px].
    """

    P: np.ndarray
    K: np.ndarray
    R: np.ndarray
    t_m: np.ndarray
    rms_px: float
    residuals_px: np.ndarray

    @property
    def T_cam_target(self) -> np.ndarray:
        """(4, 4) pose of the target frame in the camera optical frame."""
        T = np.eye(4)
        T[:3, :3] = self.R
        T[:3, 3] = self.t_m
        return T

    @property
    def T_target_cam(self) -> np.ndarray:
        """(4, 4) pose of the camera optical frame in the target frame."""
        T = np.eye(4)
        T[:3, :3] = self.R.T
        T[:3, 3] = -self.R.T @ self.t_m
        return T


def _check_correspondences(
    points_3d_m: np.ndarray, points_px: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    X = np.asarray(points_3d_m, dtype=float)
    x = np.asarray(points_px, dtype=float)
    if X.ndim != 2 or X.shape[1] != 3 or x.ndim != 2 or x.shape[1] != 2:
        raise CalibrationError(
            f"expected points_3d_m (N, 3) and points_px (N, 2), got {X.shape} and {x.shape}"
        )
    if len(X) != len(x):
        raise CalibrationError(f"{len(X)} 3D points but {len(x)} image points")
    if len(X) < MIN_POINTS:
        raise CalibrationError(
            f"DLT needs at least {MIN_POINTS} non-coplanar correspondences, got {len(X)}"
        )
    if not (np.all(np.isfinite(X)) and np.all(np.isfinite(x))):
        raise CalibrationError("correspondences contain NaN or infinite values")
    return X, x


def _normaliser(points: np.ndarray) -> np.ndarray:
    """Similarity (d+1, d+1) moving ``points`` (N, d) to centroid 0, mean distance √d."""
    d = points.shape[1]
    c = points.mean(axis=0)
    mean_dist = float(np.mean(np.linalg.norm(points - c, axis=1)))
    if mean_dist <= 0:
        raise CalibrationError("all points coincide")
    s = np.sqrt(d) / mean_dist
    T = np.eye(d + 1)
    T[:d, :d] *= s
    T[:d, d] = -s * c
    return T


def project(P: np.ndarray, points_3d_m: np.ndarray) -> np.ndarray:
    """Pixels (N, 2) of ``points_3d_m`` (N, 3) under ``P`` (3, 4)."""
    X = np.asarray(points_3d_m, dtype=float)
    h = np.column_stack([X, np.ones(len(X))]) @ np.asarray(P, dtype=float).T
    return h[:, :2] / h[:, 2:3]


def reprojection_errors(
    P: np.ndarray, points_3d_m: np.ndarray, points_px: np.ndarray
) -> np.ndarray:
    """Per-point reprojection distance [px], shape (N,)."""
    return np.linalg.norm(project(P, points_3d_m) - np.asarray(points_px, dtype=float), axis=1)


def estimate_projection_dlt(
    points_3d_m: np.ndarray, points_px: np.ndarray, *, refine: bool = True
) -> np.ndarray:
    """The normalised-DLT projection matrix (3, 4) from N ≥ 6 non-coplanar correspondences.

    Raises :class:`CalibrationError` for too few points, coplanar or collinear 3D points,
    or a correspondence set that leaves ``P`` undetermined.
    """
    X, x = _check_correspondences(points_3d_m, points_px)
    centred = X - X.mean(axis=0)
    sv = np.linalg.svd(centred, compute_uv=False)
    if sv[0] <= 0 or sv[2] / sv[0] < 1e-6:
        kind = "collinear" if sv[1] / max(sv[0], 1e-300) < 1e-6 else "coplanar"
        raise CalibrationError(
            f"the {len(X)} 3D points are {kind} (singular values {sv.round(6).tolist()}); "
            "DLT needs a non-coplanar 3D target"
        )
    T2 = _normaliser(x)
    T3 = _normaliser(X)
    xn = (np.column_stack([x, np.ones(len(x))]) @ T2.T)[:, :2]
    Xn = np.column_stack([X, np.ones(len(X))]) @ T3.T
    n = len(X)
    A = np.zeros((2 * n, 12))
    A[0::2, 0:4] = Xn
    A[0::2, 8:12] = -xn[:, 0:1] * Xn
    A[1::2, 4:8] = Xn
    A[1::2, 8:12] = -xn[:, 1:2] * Xn
    _, s, Vt = np.linalg.svd(A)
    if s[-2] < 1e-9 * s[0]:
        raise CalibrationError(
            "the correspondences leave the projection undetermined (a degenerate "
            f"configuration: second-smallest singular value {s[-2]:.3g})"
        )
    Pn = Vt[-1].reshape(3, 4)
    P = np.linalg.inv(T2) @ Pn @ T3
    if refine:
        P = _refine_lm(P, X, x)
    return _normalise_P(P)


def _normalise_P(P: np.ndarray) -> np.ndarray:
    P = P / np.linalg.norm(P[2, :3])
    if np.linalg.det(P[:, :3]) < 0:
        P = -P
    return P


def _refine_lm(P: np.ndarray, X: np.ndarray, x: np.ndarray, iters: int = 20) -> np.ndarray:
    """Levenberg-Marquardt on the 12 entries of ``P`` minimising the reprojection error."""
    P = _normalise_P(P)
    Xh = np.column_stack([X, np.ones(len(X))])

    def residual(Pm: np.ndarray) -> np.ndarray:
        h = Xh @ Pm.T
        return (h[:, :2] / h[:, 2:3] - x).ravel()

    lam = 1e-3
    r = residual(P)
    cost = float(r @ r)
    for _ in range(iters):
        h = Xh @ P.T
        a, b, c = h[:, 0], h[:, 1], h[:, 2]
        J = np.zeros((2 * len(X), 12))
        J[0::2, 0:4] = Xh / c[:, None]
        J[0::2, 8:12] = -(a / c**2)[:, None] * Xh
        J[1::2, 4:8] = Xh / c[:, None]
        J[1::2, 8:12] = -(b / c**2)[:, None] * Xh
        JtJ = J.T @ J
        g = J.T @ r
        improved = False
        for _ in range(10):
            step = np.linalg.solve(JtJ + lam * np.diag(np.diag(JtJ) + 1e-12), -g)
            P_new = _normalise_P(P + step.reshape(3, 4))
            r_new = residual(P_new)
            c_new = float(r_new @ r_new)
            if c_new < cost:
                P, r, lam = P_new, r_new, lam * 0.3
                improved = cost - c_new > 1e-12 * max(cost, 1e-30)
                cost = c_new
                break
            lam *= 10.0
        if not improved:
            break
    return P


def rq3(M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """RQ decomposition ``M = U Q`` of a 3x3 matrix: ``U`` upper triangular with a
    positive diagonal, ``Q`` orthogonal (``det Q = sign det M``)."""
    M = np.asarray(M, dtype=float)
    flip = np.eye(3)[::-1]
    Q0, R0 = np.linalg.qr((flip @ M).T)
    U = flip @ R0.T @ flip
    Q = flip @ Q0.T
    signs = np.sign(np.diag(U))
    signs[signs == 0] = 1.0
    D = np.diag(signs)
    return U @ D, D @ Q


def decompose_projection(P: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``K`` (K[2, 2] = 1, positive diagonal), ``R`` (det +1), ``t`` with ``P ~ K [R | t]``."""
    P = _normalise_P(np.asarray(P, dtype=float))
    U, R = rq3(P[:, :3])
    lam = U[2, 2]
    K = U / lam
    t = np.linalg.solve(U, P[:, 3])
    if np.linalg.det(R) < 0:
        raise CalibrationError("decomposition gave a reflection (det R < 0)")
    return K, R, t


def calibrate_dlt(
    points_3d_m: np.ndarray, points_px: np.ndarray, *, refine: bool = True
) -> DltResult:
    """Projection, intrinsics, pose and reprojection RMS from 3D-2D correspondences."""
    X, x = _check_correspondences(points_3d_m, points_px)
    P = estimate_projection_dlt(X, x, refine=refine)
    K, R, t = decompose_projection(P)
    res = reprojection_errors(P, X, x)
    return DltResult(
        P=frozen_array(P, (3, 4), "P"),
        K=frozen_array(K, (3, 3), "K"),
        R=frozen_array(R, (3, 3), "R"),
        t_m=frozen_array(t, (3,), "t_m"),
        rms_px=float(np.sqrt(np.mean(res**2))),
        residuals_px=frozen_array(res, (-1,), "residuals_px"),
    )
