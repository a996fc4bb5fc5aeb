"""The ee frame task of the CLIK: track a reference pose, in the ee frame (LOCAL Jacobian).

Its cost is ``||J_ee dq - v||^2`` with the desired ee twist::

    v = gain * log6(T_base_ee(q)^-1 T_ref) + v_ff_ee + R^T v_ff_base

``log6`` is the SE(3) logarithm of the reference seen from the current ee frame,
``[v (m), w (rad)]``. Rows of the task can be held rigid instead (:class:`RigidAxes`):
then they leave the cost and become equalities ``J_i dq = v_i`` (or stay in the cost with
a large weight).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from fsm_handover.errors import ConfigError

from ._records import fast_constructor
from ._validate import positive
from .qp_solver import Equalities, Objective

_make_objective = fast_constructor(Objective)
_make_equalities = fast_constructor(Equalities)


class RigidAxes:
    """Which ee axes a CLIK step holds rigid, and how (built once per pattern, then reused).

    Args:
        rigid: six flags, ``True`` for an axis held rigid (ee frame ``[x, y, z, rx, ry, rz]``).
        weight: ``None`` to hold the rigid axes with equalities; a weight (> 0, unitless)
            to put their rows in the cost with it instead (soft, never infeasible).

    Attributes: ``mask`` (6,) bool (read-only); ``rigid_rows`` / ``compliant_rows``: row
    selectors of the task (a slice where the rows are contiguous, else indices;
    ``rigid_rows`` is ``None`` when no axis is rigid); ``row_weights`` (6,): ``sqrt(weight)``
    on the rigid rows, 1 elsewhere (``None`` without a weight).
    """

    __slots__ = ("mask", "weight", "rigid_rows", "compliant_rows", "row_weights")

    def __init__(self, rigid: tuple[bool, ...], weight: float | None = None) -> None:
        mask = np.array(rigid, dtype=bool)
        if mask.shape != (6,):
            raise ConfigError(f"expected 6 flags, got shape {mask.shape}", key="rigid")
        mask.flags.writeable = False
        self.mask = mask
        self.weight = None if weight is None else positive(weight, "rigid_weight")
        self.rigid_rows = _rows(np.flatnonzero(mask)) if mask.any() else None
        self.compliant_rows = _rows(np.flatnonzero(~mask))
        self.row_weights = (
            None if self.weight is None else np.where(mask, np.sqrt(self.weight), 1.0)
        )


def _rows(idx: np.ndarray) -> slice | np.ndarray:
    """``slice(a, b)`` if ``idx`` is ``a, a+1, ..., b-1`` (selects the same rows), else ``idx``."""
    if idx.size and np.array_equal(idx, np.arange(idx[0], idx[0] + idx.size)):
        return slice(int(idx[0]), int(idx[0]) + int(idx.size))
    return idx


class FrameTask:
    """Pose task of the ee frame (see the module docstring).

    Args:
        gain: task gain on the pose error [1/s].
    """

    def __init__(self, gain: float) -> None:
        self.gain = gain

    @property
    def gain(self) -> float:
        """Task gain [1/s]."""
        return self._gain

    @gain.setter
    def gain(self, value: float) -> None:
        self._gain = positive(value, "gain", allow_zero=True)
        self._gain_vec = np.full(6, self._gain)  # array x array beats float x array

    def velocity(
        self,
        M_base_ee: pin.SE3,
        T_ref: np.ndarray,
        twist_ff_base: np.ndarray | None = None,
        twist_ff_ee: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(err, v)``: the pose error ``log6`` (6,) [m, rad] and the desired ee twist (6,)
        [m/s, rad/s] at the current pose ``M_base_ee`` towards ``T_ref`` (4, 4), with the
        feed-forward twists in base axes (rotated into the ee frame) and in ee axes."""
        err = pin.log6(M_base_ee.inverse().homogeneous.dot(T_ref)).vector
        v = self._gain_vec * err
        if twist_ff_ee is not None:
            v += twist_ff_ee
        if twist_ff_base is not None:
            v += ee_twist_R(M_base_ee.rotation, twist_ff_base)
        return err, v

    @staticmethod
    def objective(J: np.ndarray, v: np.ndarray) -> Objective:
        """``||J dq - v||^2`` as ``H = J^T J``, ``c = -J^T v`` (rows of the ee Jacobian ``J``
        (m, n) and their desired velocities ``v`` (m,))."""
        JT = J.T
        c = JT.dot(v)
        np.negative(c, out=c)
        return _make_objective(JT.dot(J), c)

    def split(
        self, J: np.ndarray, v: np.ndarray, rigid: RigidAxes | None
    ) -> tuple[Objective, Equalities | None]:
        """The task's objective and, for the rigid axes held by equalities, their rows.

        ``rigid=None`` (or no rigid axis): every row in the cost. Weighted rigid axes stay in
        the cost, scaled by ``row_weights``.
        """
        if rigid is None or rigid.rigid_rows is None:
            return self.objective(J, v), None
        if rigid.weight is None:
            rows_c, rows_r = rigid.compliant_rows, rigid.rigid_rows
            return self.objective(J[rows_c], v[rows_c]), _make_equalities(J[rows_r], v[rows_r])
        w = rigid.row_weights
        return self.objective(J * w[:, None], v * w), None


def pose_error_ee(T_cur: np.ndarray, T_ref: np.ndarray) -> np.ndarray:
    """``log6(T_cur^-1 T_ref)``: the reference pose seen from the current ee frame (6,) [m, rad]."""
    Rt = T_cur[:3, :3].T
    E = np.empty((4, 4))
    E[:3, :3] = Rt.dot(T_ref[:3, :3])
    E[:3, 3] = Rt.dot(T_ref[:3, 3] - T_cur[:3, 3])
    E[3] = (0.0, 0.0, 0.0, 1.0)
    return pin.log6(E).vector


def ee_twist(T_base_ee: np.ndarray, twist_base: np.ndarray) -> np.ndarray:
    """A twist in base axes ``[v, w]`` (6,) re-expressed in the axes of ``T_base_ee``."""
    return ee_twist_R(T_base_ee[:3, :3], twist_base)


def ee_twist_R(R_base_ee: np.ndarray, twist_base: np.ndarray) -> np.ndarray:
    """A twist in base axes ``[v, w]`` (6,) re-expressed in the axes of ``R_base_ee`` (3, 3)."""
    # each 3-vector (a row) times R is R^T v
    if type(twist_base) is not np.ndarray or twist_base.dtype != np.float64:
        twist_base = np.asarray(twist_base, dtype=float)
    return twist_base.reshape(2, 3).dot(R_base_ee).ravel()
