"""Small validation helpers shared by the perception records (internal)."""

from __future__ import annotations

import numpy as np

from fsm_handover.errors import FsmHandoverError


def frozen_array(value: object, shape: tuple[int, ...], name: str) -> np.ndarray:
    """A read-only float64 copy of ``value`` with exactly ``shape``; raises on a bad shape or NaN.

    A ``-1`` in ``shape`` accepts any length along that axis.
    """
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise FsmHandoverError(f"{name}: expected a numeric array of shape {shape}: {exc}") from exc
    ok = arr.ndim == len(shape) and all(s in (-1, n) for s, n in zip(shape, arr.shape, strict=True))
    if not ok:
        raise FsmHandoverError(f"{name}: expected shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise FsmHandoverError(f"{name}: values must be finite, got {arr.tolist()}")
    arr.setflags(write=False)
    return arr


def check_positive(value: float, name: str, *, allow_zero: bool = False) -> float:
    """``value`` as float if it is finite and > 0 (or >= 0 with ``allow_zero``)."""
    v = float(value)
    if not np.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise FsmHandoverError(f"{name} must be finite and {bound}, got {value!r}")
    return v


def check_fraction(value: float, name: str) -> float:
    """``value`` as float if it lies in [0, 1]."""
    v = float(value)
    if not 0.0 <= v <= 1.0:
        raise FsmHandoverError(f"{name} must lie in [0, 1], got {value!r}")
    return v


def check_rgb(rgb: object, name: str = "rgb") -> np.ndarray:
    """``rgb`` as an (H, W, 3) uint8 array, refusing anything else with the shape it got."""
    arr = np.asarray(rgb)
    if arr.ndim != 3 or arr.shape[2] != 3 or arr.dtype != np.uint8:
        raise FsmHandoverError(
            f"{name}: expected a uint8 image of shape (H, W, 3), got {arr.dtype} {arr.shape}"
        )
    return arr


def check_K(K: object, name: str = "K") -> np.ndarray:
    """Camera intrinsics as a 3x3 float array with positive focal lengths and K[2, 2] == 1."""
    arr = frozen_array(K, (3, 3), name)
    if arr[0, 0] <= 0 or arr[1, 1] <= 0 or not np.allclose(arr[2], [0.0, 0.0, 1.0]):
        raise FsmHandoverError(
            f"{name}: expected [[fx, s, cx], [0, fy, cy], [0, 0, 1]] with fx, fy > 0, "
            f"got {arr.tolist()}"
        )
    return arr


def check_T(T: object, name: str) -> np.ndarray:
    """A 4x4 homogeneous transform with an orthonormal, right-handed rotation block."""
    arr = frozen_array(T, (4, 4), name)
    R = arr[:3, :3]
    if not np.allclose(arr[3], [0.0, 0.0, 0.0, 1.0], atol=1e-9) or not np.allclose(
        R.T @ R, np.eye(3), atol=1e-6
    ):
        raise FsmHandoverError(f"{name}: not a homogeneous transform: {arr.tolist()}")
    if np.linalg.det(R) < 0:
        raise FsmHandoverError(f"{name}: rotation block has det < 0 (a reflection)")
    return arr
