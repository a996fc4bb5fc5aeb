"""Argument checks shared by the controllers (raise :class:`ConfigError`, never ``assert``)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from fsm_handover.errors import ConfigError


def positive(x: float, name: str, *, allow_zero: bool = False) -> float:
    """``x`` as a finite float > 0 (or >= 0 with ``allow_zero``); :class:`ConfigError` otherwise."""
    try:
        v = float(x)
    except (TypeError, ValueError):
        raise ConfigError(f"expected a number, got {x!r}", key=name) from None
    if not math.isfinite(v) or v < 0.0 or (v == 0.0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise ConfigError(f"expected a finite number {bound}, got {x!r}", key=name)
    return v


def as_vector(x: object, n: int, name: str, *, broadcast: bool = False) -> np.ndarray:
    """``x`` as a finite float array of shape ``(n,)`` (a scalar is broadcast if allowed)."""
    try:
        a = np.array(x, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"expected {n} numbers, got {x!r}", key=name) from None
    if broadcast and a.ndim == 0:
        a = np.full(n, float(a))
    if a.shape != (n,):
        raise ConfigError(f"expected shape ({n},), got shape {a.shape}", key=name)
    if not np.all(np.isfinite(a)):
        raise ConfigError(f"expected finite values, got {a.tolist()}", key=name)
    return a


def as_matrix6(x: object, name: str, *, require_pd: bool, symmetric: bool = True) -> np.ndarray:
    """A 6x6 matrix from a scalar, a diagonal ``(6,)`` or a ``(6, 6)`` array.

    The matrix must be symmetric and positive definite (``require_pd``) or positive
    semi-definite.
    """
    try:
        a = np.array(x, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"expected a 6x6 matrix, got {x!r}", key=name) from None
    if a.ndim == 0:
        a = np.eye(6) * float(a)
    elif a.shape == (6,):
        a = np.diag(a)
    if a.shape != (6, 6) or not np.all(np.isfinite(a)):
        raise ConfigError(
            f"expected a finite 6x6 matrix or 6 diagonal values, got {a.shape}", key=name
        )
    if symmetric and not np.allclose(a, a.T, atol=1e-12):
        raise ConfigError("expected a symmetric matrix", key=name)
    eig = np.linalg.eigvalsh(0.5 * (a + a.T))
    if (require_pd and eig.min() <= 0.0) or eig.min() < -1e-12:
        what = "positive definite" if require_pd else "positive semi-definite"
        raise ConfigError(f"expected a {what} matrix, eigenvalues {eig.tolist()}", key=name)
    return a


def as_transform(T: object, name: str, *, tol: float = 1e-6) -> np.ndarray:
    """``T`` as a 4x4 homogeneous transform with an orthonormal, right-handed rotation."""
    try:
        a = np.array(T, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"expected a 4x4 transform, got {T!r}", key=name) from None
    if a.shape != (4, 4) or not np.all(np.isfinite(a)):
        raise ConfigError(f"expected a finite 4x4 transform, got shape {a.shape}", key=name)
    R = a[:3, :3]
    if (
        not np.allclose(a[3], (0.0, 0.0, 0.0, 1.0), atol=tol)
        or not np.allclose(R.T @ R, np.eye(3), atol=tol)
        or np.linalg.det(R) <= 0.0
    ):
        raise ConfigError(
            "expected a rigid transform (orthonormal R, last row [0 0 0 1])", key=name
        )
    return a


def as_selection(S: object, name: str = "S") -> np.ndarray:
    """A selection ``S`` as its diagonal ``(6,)`` with entries in [0, 1].

    Accepts the diagonal ``(6,)`` or a diagonal ``(6, 6)`` matrix.
    """
    a = np.asarray(S, dtype=float)
    if a.shape == (6, 6):
        d = np.diagonal(a)
        if np.count_nonzero(a - np.diag(d)):
            raise ConfigError("a selection matrix must be diagonal", key=name)
        a = d.copy()
    if a.shape != (6,):
        raise ConfigError(f"expected shape (6,) or (6, 6), got {a.shape}", key=name)
    if not (a.min() >= 0.0 and a.max() <= 1.0):
        raise ConfigError(f"selection entries must lie in [0, 1], got {a.tolist()}", key=name)
    return a


def one_of(value: str, allowed: Sequence[str], name: str) -> str:
    """``value`` if it is one of ``allowed``; :class:`ConfigError` listing them otherwise."""
    if value not in allowed:
        raise ConfigError(f"unknown value {value!r}; expected one of {list(allowed)}", key=name)
    return value
