"""Velocity dampers that keep points off capsules: one inequality row of the QP each.

For a point ``p`` (a sphere of radius ``r`` moving with Jacobian ``J_p`` (3, n), base
axes) at distance ``d`` (surface to surface) from a capsule, with ``u`` the unit vector
from the capsule's nearest point to ``p``::

    -u^T J_p dq <= max(k_d (d - d_margin), 0)

the distance may shrink at most at rate ``k_d (d - d_margin)``, and never below the margin
(Faverjon and Tournassoud's damper). ``dq = 0`` always satisfies it, so the QP stays
feasible. Only points within ``activation_m`` of the capsule get a row.
"""

from __future__ import annotations

import numpy as np

from ._validate import positive
from .qp_solver import Inequalities


def segment_offset(
    p: np.ndarray, a0: np.ndarray, ab: np.ndarray, L2: float
) -> tuple[np.ndarray, float]:
    """The vector from the nearest point of the segment ``a0 + s ab`` (``s`` in [0, 1],
    ``L2 = |ab|^2``) to ``p``, and its length [m]."""
    s_ = 0.0 if L2 < 1e-12 else min(max(float((p - a0) @ ab) / L2, 0.0), 1.0)
    diff = p - (a0 + s_ * ab)
    return diff, float(np.sqrt(diff @ diff))


class DistanceDamper:
    """Collects damper rows for one QP (see the module docstring).

    Args:
        gain_per_s: ``k_d`` [1/s].
        activation_m: a point gets a row only while ``d`` is below this [m].
    """

    def __init__(self, gain_per_s: float, activation_m: float) -> None:
        self.gain_per_s = positive(gain_per_s, "damper_gain_per_s", allow_zero=True)
        self.activation_m = positive(activation_m, "activation_m", allow_zero=True)

    def active(self, d_m: float, dist_m: float) -> bool:
        """True if a point at surface distance ``d_m`` [m] (centre distance ``dist_m`` [m],
        which must be > 0 for a direction to exist) gets a row."""
        return d_m < self.activation_m and dist_m > 1e-9

    def row(
        self, u: np.ndarray, J_p: np.ndarray, d_m: float, margin_m: float
    ) -> tuple[np.ndarray, float]:
        """``(G_i, h_i)``: the row (n,) and its bound for direction ``u`` (3,) (unit, from the
        capsule to the point), point Jacobian ``J_p`` (3, n), distance ``d_m`` and margin
        ``margin_m`` [m]."""
        return -(u @ J_p), max(self.gain_per_s * (d_m - margin_m), 0.0)

    @staticmethod
    def inequalities(rows: list[tuple[np.ndarray, float]]) -> Inequalities | None:
        """The collected rows as :class:`Inequalities` (``None`` without rows)."""
        if not rows:
            return None
        return Inequalities(np.array([g for g, _ in rows]), np.array([h for _, h in rows]))
