"""Posture task: pull the joints towards a posture, in the null space of the other tasks.

Its cost is ``w ||dq - k (q_post - q)||^2`` (up to a constant), i.e. ``H = w I`` (constant)
and ``c = -w k (q_post - q)``.
"""

from __future__ import annotations

import numpy as np

from ._records import fast_constructor
from ._validate import as_vector, positive
from .qp_solver import Objective

_make_objective = fast_constructor(Objective)


class PostureTask:
    """Joint posture task.

    Args:
        n: number of joints.
        weight: ``w``, relative to the other tasks (unitless, >= 0).
        gain: ``k`` [1/s] (>= 0).
        q_posture: the posture [rad] (n,).
    """

    def __init__(self, n: int, weight: float, gain: float, q_posture: np.ndarray) -> None:
        self._n = int(n)
        self._w = positive(weight, "posture_weight", allow_zero=True)
        self._k = positive(gain, "posture_gain", allow_zero=True)
        self.q_posture = q_posture
        self._H = np.eye(self._n) * self._w
        self._H.flags.writeable = False
        self._wk_vec = np.full(self._n, self._w * self._k)  # array x array beats float x array

    @property
    def weight(self) -> float:
        """``w`` (unitless)."""
        return self._w

    @property
    def gain(self) -> float:
        """``k`` [1/s]."""
        return self._k

    @property
    def q_posture(self) -> np.ndarray:
        """The posture [rad] (n,) (a copy)."""
        return self._q_post.copy()

    @q_posture.setter
    def q_posture(self, value: np.ndarray) -> None:
        self._q_post = as_vector(value, self._n, "q_posture")

    @property
    def H(self) -> np.ndarray:
        """``w I`` (n, n), constant (read-only)."""
        return self._H

    def gradient(self, q: np.ndarray) -> np.ndarray | None:
        """``c = -w k (q_post - q)`` (n,) at joint positions ``q`` [rad]; ``None`` if ``w = 0``."""
        if not self._w:
            return None
        c = np.subtract(self._q_post, q)
        c *= self._wk_vec
        np.negative(c, out=c)
        return c

    def objective(self, q: np.ndarray) -> Objective:
        """The task's :class:`Objective` at ``q`` [rad] (n,)."""
        c = self.gradient(q)
        return _make_objective(self._H, np.zeros(self._n) if c is None else c)
