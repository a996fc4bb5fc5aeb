"""Damping task: Levenberg-Marquardt regularisation ``lam ||dq||^2`` (``H = lam I``, ``c = 0``).

It keeps the QP strictly convex at singularities and on a redundant arm's null space.
"""

from __future__ import annotations

import numpy as np

from ._validate import positive
from .qp_solver import Objective


class DampingTask:
    """Joint velocity damping.

    Args:
        n: number of joints.
        weight: ``lam`` (unitless, >= 0).
    """

    def __init__(self, n: int, weight: float) -> None:
        self._lam = positive(weight, "damping", allow_zero=True)
        self._H = np.eye(int(n)) * self._lam
        self._H.flags.writeable = False
        self._c = np.zeros(int(n))
        self._c.flags.writeable = False

    @property
    def weight(self) -> float:
        """``lam`` (unitless)."""
        return self._lam

    @property
    def H(self) -> np.ndarray:
        """``lam I`` (n, n), constant (read-only)."""
        return self._H

    def objective(self) -> Objective:
        """The task's :class:`Objective` (constant)."""
        return Objective(self._H, self._c)
