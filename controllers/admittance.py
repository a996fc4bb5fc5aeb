"""Admittance filter with a selection matrix (eqs. 7-9 of the robot-to-robot paper).

The compliant displacement ``dx = [dp (m), phi (rad)]`` of the reference pose relative to
the planned pose obeys::

    M_a ddx'' + D_a ddx' + K_a dx = S T_A(phi)^T h_e                              (eq. 7)

- ``dp`` is expressed in the planned ee frame: ``p_ref = p_plan + R_plan dp``;
- ``phi`` are the roll-pitch-yaw angles (``R = Rz(yaw) Ry(pitch) Rx(roll)``, the
  convention of :mod:`fsm_handover.frames`) of ``R_plan^T R_ref``:
  ``R_ref = R_plan R(phi)``. RPY is regular at ``phi = 0`` (ZYZ, the textbook default,
  is singular there), and ``T(phi)`` maps the RPY rates to the relative angular velocity
  in the planned frame, ``w = T(phi) phi'``, with ``T(0) = I``;
- ``T_A(phi) = blockdiag(I3, T(phi))``, so the right-hand side is the generalised force
  ``[f; T(phi)^T m]`` of the wrench ``h_e = [f, m]`` (rotated from the current ee frame,
  assumed to coincide with the reference frame, into the planned frame). The paper
  typesets the block as ``T_A^T = diag(I, T)``; ``T^T m`` is the power-consistent form;
- ``h_e`` is the wrench the environment exerts ON the robot (the observer's convention),
  and the reference yields **along** it: a steady force ``f`` gives ``dx = K_a^-1 S f``.
  The paper writes eq. (8) as ``x_d - x_r`` with Siciliano's convention (``h`` = wrench
  exerted by the ee on the environment); both give this physical behaviour;
- ``S`` is the diagonal selection (1 compliant, 0 rigid) in the ee frame, applied after
  ``T_A^T`` as in eq. (7).

Integration is semi-implicit Euler: ``ddx' += dt ddx''`` then ``dx += dt ddx'``. ``dx`` is
saturated per component at ``dx_max`` (the velocity into the bound is zeroed).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from operator import mul as _mul

import numpy as np

from fsm_handover.errors import ConfigError
from fsm_handover.plugins import register

from ._records import fast_constructor
from ._validate import as_matrix6, as_vector, positive

DEFAULT_M_A = np.diag([15.0] * 3 + [0.5] * 3)
DEFAULT_D_A = np.diag([30.0] * 3 + [1.0] * 3)
DEFAULT_K_A = np.diag([45.0] * 3 + [1.5] * 3)


@dataclass(frozen=True, slots=True)
class AdmittanceOutput:
    """One admittance step.

    ``T_ref``: reference pose of the ee in the base frame (4, 4) [m];
    ``dx``: compliant displacement ``[dp (m), rpy (rad)]`` relative to the plan (6,);
    ``dxd``: its rate ``[m/s, rad/s (RPY rates)]`` (6,);
    ``twist_rel_ref``: velocity of the reference relative to the plan, in reference-frame
    axes ``[v (m/s), w (rad/s)]`` (6,) (a feed-forward for the IK; excludes the plan's
    own motion).
    """

    T_ref: np.ndarray
    dx: np.ndarray
    dxd: np.ndarray
    twist_rel_ref: np.ndarray


_make_output = fast_constructor(AdmittanceOutput)


def giver_selection(f_x_N: float) -> np.ndarray:
    """Giver's selection diagonal (eq. 9): all zeros but ``S[0] = (1 - sgn(f_x)) / 2``.

    ``f_x_N``: estimated force on the giver's ee along ``x_e`` [N]. Compliant (1) for a
    pull along ``-x_e``, rigid (0) for a push along ``+x_e``; ``numpy.sign(0) = 0`` gives
    exactly the paper's value 0.5 at zero force (which, with a zero force, only lets an
    earlier displacement decay back).
    """
    S = np.zeros(6)
    S[0] = 0.5 * (1.0 - float(np.sign(f_x_N)))
    return S


def rpy_matrix(r: float, p: float, y: float) -> np.ndarray:
    """``Rz(y) Ry(p) Rx(r)`` (3, 3) from roll, pitch, yaw [rad] (fast scalar version)."""
    return np.array(_rpy_tuple(r, p, y)).reshape(3, 3)


def rpy_rate_matrix(p: float, y: float) -> np.ndarray:
    """``T(phi)`` (3, 3): angular velocity (fixed frame) = ``T @ [roll', pitch', yaw']``."""
    cp, sp = math.cos(p), math.sin(p)
    cy, sy = math.cos(y), math.sin(y)
    return np.array(((cy * cp, -sy, 0.0), (sy * cp, cy, 0.0), (-sp, 0.0, 1.0)))


@register("admittance", "ode")
class Admittance:
    """Second-order admittance of the reference pose around the planned pose.

    Args:
        M_a: virtual inertia, 6x6 symmetric positive definite (or its diagonal)
            [kg, kg m^2]; default ``diag(15 I3, 0.5 I3)``.
        D_a: virtual damping, 6x6 symmetric positive semi-definite [N s/m, Nm s/rad];
            default ``diag(30 I3, I3)``.
        K_a: virtual stiffness, 6x6 symmetric positive semi-definite [N/m, Nm/rad];
            default ``diag(45 I3, 1.5 I3)``.
        dt_s: integration step [s].
        dx_max: saturation of ``|dx|`` per component, ``(translation [m], rotation [rad])``
            or (6,); the rotation bound must stay below pi/2 (RPY pitch singularity).
    """

    def __init__(
        self,
        M_a: np.ndarray | None = None,
        D_a: np.ndarray | None = None,
        K_a: np.ndarray | None = None,
        dt_s: float = 0.001,
        *,
        dx_max: tuple[float, float] | np.ndarray = (0.25, 1.0),
    ) -> None:
        self._M = as_matrix6(DEFAULT_M_A if M_a is None else M_a, "M_a", require_pd=True)
        self._D = as_matrix6(DEFAULT_D_A if D_a is None else D_a, "D_a", require_pd=False)
        self._K = as_matrix6(DEFAULT_K_A if K_a is None else K_a, "K_a", require_pd=False)
        self._dt = positive(dt_s, "dt_s")
        lim = np.asarray(dx_max, dtype=float)
        if lim.shape == (2,):
            lim = np.repeat(lim, 3)
        lim = as_vector(lim, 6, "dx_max")
        if np.any(lim <= 0.0) or np.any(lim[3:] >= 0.5 * math.pi):
            raise ConfigError(
                f"dx_max must be > 0 with rotations < pi/2, got {lim.tolist()}", key="dx_max"
            )
        self._dx_max = lim
        self._diag = all(
            np.count_nonzero(A - np.diag(np.diagonal(A))) == 0 for A in (self._M, self._D, self._K)
        )
        self._mil = (1.0 / np.diagonal(self._M)).tolist()
        self._dl = np.diagonal(self._D).tolist()
        self._kl = np.diagonal(self._K).tolist()
        self._lim = lim.tolist()
        self._lim_min = min(self._lim)
        self._M_inv = np.linalg.inv(self._M)
        self._D = np.eye(4)  # work buffer of step(): the relative pose [[R(phi), dp], [0, 1]]
        self._D_top = self._D.reshape(16)[:12]
        self._check_stability()
        self.reset()

    def _check_stability(self) -> None:
        # semi-implicit Euler on x'' = -M^-1 (D x' + K x) is stable for dt * w_n < 2
        w2 = np.linalg.eigvals(self._M_inv @ self._K).real.max()
        if self._dt * math.sqrt(max(w2, 0.0)) >= 1.0:
            raise ConfigError(
                f"dt_s={self._dt} too large for K_a/M_a "
                f"(natural frequency {math.sqrt(w2):.1f} rad/s)",
                key="dt_s",
            )

    def reset(self) -> None:
        """Zero the compliant displacement and its rate."""
        self._x = [0.0] * 6  # plain floats: 6-element numpy operations cost more here
        self._v = [0.0] * 6
        self._rot_cache: tuple | None = None

    @property
    def dx(self) -> np.ndarray:
        """Current displacement ``[m, rad]`` (6,) (a copy)."""
        return np.array(self._x)

    @property
    def dxd(self) -> np.ndarray:
        """Current displacement rate ``[m/s, rad/s]`` (6,) (a copy)."""
        return np.array(self._v)

    @property
    def dt_s(self) -> float:
        """Integration step [s]."""
        return self._dt

    @property
    def stiffness(self) -> np.ndarray:
        """``K_a`` (6, 6) [N/m, Nm/rad] (a copy)."""
        return self._K.copy()

    def step(self, T_plan: np.ndarray, wrench_ee: np.ndarray, S: np.ndarray) -> AdmittanceOutput:
        """Advance by ``dt_s`` and return the reference pose.

        Args:
            T_plan: planned ee pose in the base frame (4, 4).
            wrench_ee: wrench on the ee in ee axes ``[N, N, N, Nm, Nm, Nm]``, a float array
                (6,) (the observer's dead-zoned ``wrench_ee``).
            S: selection diagonal, 6 floats in [0, 1] (a list, or an array (6,)).

        The inputs are not checked here: a goal's ``S`` is checked where it enters the stack
        (:class:`MotionGoal`, or :func:`as_selection` for a raw value), the wrench comes from
        the observer.
        """
        s = S if type(S) is list else np.asarray(S, dtype=float).tolist()
        hl = wrench_ee.tolist()
        x, v = self._x, self._v
        if not (any(hl) or any(x) or any(v)):  # at rest, no wrench: nothing to integrate
            return self._idle(T_plan)
        if x[3] or x[4] or x[5]:
            R, cp, sp, cy, sy = self._rotation(x[3], x[4], x[5])
            # wrench rotated from the reference (current ee) frame into the planned frame
            fd = _rot(R, hl[0], hl[1], hl[2])
            md = _rot(R, hl[3], hl[4], hl[5])
            # T(phi)^T m
            gen = (
                fd[0],
                fd[1],
                fd[2],
                cy * cp * md[0] + sy * cp * md[1] - sp * md[2],
                -sy * md[0] + cy * md[1],
                md[2],
            )
        else:  # phi = 0: R = T = I
            gen = hl
        gen = list(map(_mul, s, gen))  # S applied after T_A^T, component by component
        if not (any(gen) or any(x) or any(v)):  # at rest, no forcing: nothing to integrate
            return self._idle(T_plan)
        dt = self._dt
        if self._diag:
            dl, kl, mil = self._dl, self._kl, self._mil
            v[:] = [
                vi + dt * (gi - di * vi - ki * xi) * mi
                for vi, gi, di, ki, xi, mi in zip(v, gen, dl, kl, x, mil, strict=True)
            ]
            x[:] = [xi + dt * vi for xi, vi in zip(x, v, strict=True)]
        else:
            xa, va = np.array(x), np.array(v)
            acc = self._M_inv.dot(np.array(gen) - self._D.dot(va) - self._K.dot(xa))
            va += dt * acc
            xa += dt * va
            x[:] = xa.tolist()
            v[:] = va.tolist()
        if max(x) > self._lim_min or min(x) < -self._lim_min:
            for i, lim in enumerate(self._lim):
                if x[i] > lim or x[i] < -lim:
                    x[i] = lim if x[i] > 0.0 else -lim
                    if x[i] * v[i] > 0.0:
                        v[i] = 0.0
        r, p, y = x[3], x[4], x[5]
        if r or p or y:
            R, cp, sp, cy, sy = self._rotation(r, p, y)
            # relative twist in the reference frame: R^T dp' and R^T T(phi) phi'
            wd = (cy * cp * v[3] - sy * v[4], sy * cp * v[3] + cy * v[4], -sp * v[3] + v[5])
            twist = list(_rot_t(R, v[0], v[1], v[2]) + _rot_t(R, *wd))
        else:
            R = _IDENTITY3
            twist = v
        # T_ref = T_plan @ [[R(phi), dp], [0, 1]] (the buffer's last row stays [0, 0, 0, 1])
        self._D_top[:] = (R[0], R[1], R[2], x[0], R[3], R[4], R[5], x[1], R[6], R[7], R[8], x[2])
        T_ref = T_plan.dot(self._D)
        out = np.array(x + v + twist)
        return _make_output(T_ref, out[:6], out[6:12], out[12:])

    def _rotation(self, r: float, p: float, y: float) -> tuple:
        """``(R(phi) as 9 floats, cos p, sin p, cos y, sin y)``, cached for the last ``phi``.

        The end of a step and the start of the next one need it at the same ``phi``.
        """
        c = self._rot_cache
        if c is not None and c[0] == r and c[1] == p and c[2] == y:
            return c[3]
        val = (_rpy_tuple(r, p, y), math.cos(p), math.sin(p), math.cos(y), math.sin(y))
        self._rot_cache = (r, p, y, val)
        return val

    def _idle(self, T_plan: np.ndarray) -> AdmittanceOutput:
        z = np.zeros(18)
        return _make_output(np.array(T_plan, dtype=float), z[:6], z[6:12], z[12:])


_IDENTITY3 = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)


def _rpy_tuple(r: float, p: float, y: float) -> tuple[float, ...]:
    cr, sr = math.cos(r), math.sin(r)
    cp, sp = math.cos(p), math.sin(p)
    cy, sy = math.cos(y), math.sin(y)
    return (
        cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr,
        sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr,
        -sp, cp * sr, cp * cr,
    )  # fmt: skip


def _rot_t(R: tuple[float, ...], a: float, b: float, c: float) -> tuple[float, float, float]:
    return (
        R[0] * a + R[3] * b + R[6] * c,
        R[1] * a + R[4] * b + R[7] * c,
        R[2] * a + R[5] * b + R[8] * c,
    )


def _rot(R: tuple[float, ...], a: float, b: float, c: float) -> tuple[float, float, float]:
    return (
        R[0] * a + R[1] * b + R[2] * c,
        R[3] * a + R[4] * b + R[5] * c,
        R[6] * a + R[7] * b + R[8] * c,
    )
