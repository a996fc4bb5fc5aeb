"""Generalized-momentum observer of the external joint torques and the ee contact wrench.

Discrete form of eqs. (1)-(6) of the robot-to-robot handover paper, with ``p = M(q) dq``::

    I_k   = I_{k-1} + dt * (tau_{k-1} + C^T(q, dq) dq - g(q) - F dq + r_{k-1})   (terms at k-1)
    r_k   = K_o * (p_k - p_0 - I_k)                                              (eq. 4)

``r`` converges to the external joint torque ``tau_e`` as a first-order low pass of time
constant ``1 / K_o`` (eq. 5). The integrand uses the dynamics terms of the previous sample
together with ``tau_{k-1}``, the torque applied over the interval that ends at sample
``k`` (this is what :attr:`JointState.tau_Nm` reports): that is the exact discrete
counterpart of eq. (3) for a semi-implicit Euler simulator, so the residual in free
motion is at the level of the integration error.

The wrench (eq. 6) is ``h = pinv(J^T) r = (J J^T + lambda^2 I)^-1 J r``; it is the wrench that
the environment exerts ON the robot at the ee origin, ``[f (N), m (Nm)]``, given in base
axes (from ``J_world``) and in ee axes. The dead zone is applied **per axis** (like the
paper's thresholds on single components f_x, f_z) in each frame separately:
``|h_i| <= thr -> 0`` otherwise ``sign(h_i) (|h_i| - thr)`` (continuous), with ``thr`` =
``deadzone_N`` on the forces and ``deadzone_Nm`` on the moments.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg.lapack import dposv as _dposv  # scipy: a dependency of qpsolvers

from fsm_handover.errors import ConfigError
from fsm_handover.plugins import register

from ._records import fast_constructor
from ._validate import positive
from .robot_model import ModelTerms


@dataclass(frozen=True, slots=True)
class ObserverOutput:
    """One observer sample.

    ``tau_ext_Nm``: estimated external joint torques, bias removed [Nm], shape (n,);
    ``wrench_base_raw`` / ``wrench_base``: wrench on the ee, base axes, at the ee origin,
    before / after the dead zone ``[N, N, N, Nm, Nm, Nm]``, shape (6,);
    ``wrench_ee_raw`` / ``wrench_ee``: the same in ee axes, shape (6,).
    """

    tau_ext_Nm: np.ndarray
    wrench_base_raw: np.ndarray
    wrench_base: np.ndarray
    wrench_ee_raw: np.ndarray
    wrench_ee: np.ndarray


_make_output = fast_constructor(ObserverOutput)


def deadzone(x: np.ndarray, threshold: np.ndarray | float) -> np.ndarray:
    """Continuous dead zone: 0 where ``|x| <= threshold``, else ``sign(x) (|x| - threshold)``."""
    return np.sign(x) * np.maximum(np.abs(x) - threshold, 0.0)


def _deadzone_pair(
    h_base: np.ndarray,
    h_ee: np.ndarray,
    thr: tuple[np.ndarray, np.ndarray],
    thr2: tuple[float, float],
) -> tuple[np.ndarray, np.ndarray]:
    """``(deadzone(h_base, thr), deadzone(h_ee, thr))`` in one pass over the 12 values.

    ``thr``: ``(-t, t)``, ``t`` the 6 thresholds twice (arrays (12,)); ``thr2``: (force,
    moment) thresholds squared. If ``|f| <= thr_f`` and ``|m| <= thr_m`` (2-norms) every
    component of both frames lies inside the dead zone (a rotation keeps the norm), so both
    outputs are exactly zero without a pass over the components. Otherwise
    ``x - clip(x, -t, t)``: ``x - t`` above, ``x + t`` below and exactly ``+0.0`` inside
    (the same bits as :func:`deadzone`).
    """
    f0, f1, f2, m0, m1, m2 = h_base.tolist()
    z = np.zeros(12)
    if f0 * f0 + f1 * f1 + f2 * f2 > thr2[0] or m0 * m0 + m1 * m1 + m2 * m2 > thr2[1]:
        z[:6] = h_base
        z[6:] = h_ee
        inside = np.maximum(z, thr[0])
        np.minimum(inside, thr[1], out=inside)
        z -= inside
    return z[:6], z[6:]


@register("observer", "momentum")
class MomentumObserver:
    """Momentum observer with per-axis dead zone and start-up bias removal.

    Args:
        K_o: observer gain [1/s], scalar or per joint (n,); ``K_o * dt_s`` must be < 1.
        dt_s: sample period [s].
        deadzone_N: dead-zone threshold on each force component [N].
        deadzone_Nm: dead-zone threshold on each moment component [Nm].
        friction_viscous_Nmsprad: viscous friction ``F`` of eq. (3) per joint [Nm s/rad]
            (scalar or (n,)); ``None`` for none.
        bias_ticks: if > 0, average the residual over this many ticks (after a settling
            delay of ``5 / K_o``) at start-up and subtract it afterwards; see
            :meth:`calibrate_bias`.
        pinv_damping: damping ``lambda`` of the Jacobian pseudo-inverse [m or 1]; 0 (the
            default) for the exact right pseudo-inverse (least squares at an exact
            singularity).
    """

    def __init__(
        self,
        K_o: float | np.ndarray = 100.0,
        dt_s: float = 0.001,
        deadzone_N: float = 3.0,
        deadzone_Nm: float = 1.0,
        *,
        friction_viscous_Nmsprad: float | np.ndarray | None = None,
        bias_ticks: int = 0,
        pinv_damping: float = 0.0,
    ) -> None:
        self._dt = positive(dt_s, "dt_s")
        K = np.array(K_o, dtype=float)
        if K.ndim > 1 or not np.all(np.isfinite(K)) or np.any(K <= 0.0):
            raise ConfigError(f"K_o must be positive (scalar or per joint), got {K_o!r}", key="K_o")
        if np.any(K * self._dt >= 1.0):
            raise ConfigError(
                f"K_o * dt_s must be < 1 for a stable, monotone discrete observer; got "
                f"K_o={K_o!r}, dt_s={dt_s}",
                key="K_o",
            )
        self._K = K
        F = None if friction_viscous_Nmsprad is None else np.array(friction_viscous_Nmsprad, float)
        if F is not None and (F.ndim > 1 or np.any(F < 0.0) or not np.all(np.isfinite(F))):
            raise ConfigError("friction must be >= 0 (scalar or per joint)", key="friction")
        self._F = F
        thr_f = positive(deadzone_N, "deadzone_N", allow_zero=True)
        thr_m = positive(deadzone_Nm, "deadzone_Nm", allow_zero=True)
        self._thr_list = [thr_f] * 3 + [thr_m] * 3
        thr12 = np.array(self._thr_list * 2)
        self._thr12 = (-thr12, thr12)
        # squared, and a hair below, so that the norm test never disagrees with the per-axis one
        self._thr_sq = (thr_f * thr_f * (1.0 - 1e-12), thr_m * thr_m * (1.0 - 1e-12))
        lam = positive(pinv_damping, "pinv_damping", allow_zero=True)
        self._lam2I = np.eye(6) * lam * lam if lam > 0.0 else None
        if int(bias_ticks) != bias_ticks or bias_ticks < 0:
            raise ConfigError(
                f"bias_ticks must be an integer >= 0, got {bias_ticks!r}", key="bias_ticks"
            )
        self._settle_ticks = int(math.ceil(5.0 / (float(K.min()) * self._dt)))
        self._n: int | None = None
        self._bias: np.ndarray | None = None
        self.reset()
        if bias_ticks:
            self.calibrate_bias(int(bias_ticks))

    # ------------------------------------------------------------------ state
    def reset(self, *, keep_bias: bool = True) -> None:
        """Restart the observer at the next :meth:`update` (momentum re-initialised)."""
        self._z: np.ndarray | None = None
        self._r: np.ndarray | None = None
        self._u_prev: np.ndarray | None = None
        self._calib_skip = 0
        self._calib_left = 0
        self._calib_sum: np.ndarray | None = None
        self._calib_count = 0
        if not keep_bias:
            self._bias = None

    def calibrate_bias(self, n_ticks: int) -> None:
        """Average the residual over the next ``n_ticks`` ticks and subtract it from then on.

        Averaging starts after a settling delay of ``ceil(5 / (K_o dt))`` ticks when the
        observer is (re)starting, so the start-up transient is not averaged. Call it only
        while no external load acts. Until it completes, the previous bias (if any) is used.
        """
        if int(n_ticks) != n_ticks or n_ticks <= 0:
            raise ConfigError(f"n_ticks must be a positive integer, got {n_ticks!r}", key="n_ticks")
        self._calib_skip = self._settle_ticks if self._r is None else 0
        self._calib_left = int(n_ticks)
        self._calib_sum = None
        self._calib_count = 0

    @property
    def calibrating(self) -> bool:
        """True while a bias calibration is in progress."""
        return self._calib_left > 0

    @property
    def bias_Nm(self) -> np.ndarray | None:
        """The joint-torque bias subtracted from the residual [Nm] (n,), or ``None``."""
        return None if self._bias is None else self._bias.copy()

    @property
    def dt_s(self) -> float:
        """Sample period [s]."""
        return self._dt

    # ------------------------------------------------------------------ update
    def update(
        self, q: np.ndarray, dq: np.ndarray, tau_Nm: np.ndarray, terms: ModelTerms
    ) -> ObserverOutput:
        """One observer step.

        Args:
            q: joint positions [rad] (n,) (the state at which ``terms`` was computed).
            dq: joint velocities [rad/s] (n,).
            tau_Nm: joint torques applied over the interval that ended at this sample [Nm]
                (n,) (``JointState.tau_Nm``).
            terms: :meth:`RobotModel.terms` at ``(q, dq)``.

        ``dq`` and ``tau_Nm`` must be float arrays of shape (n,): the joint state is checked
        once where it enters the stack (:meth:`AgentController.tick`), not again here; only
        the first update checks the per-joint settings against ``n``.
        """
        tau = tau_Nm
        if self._n is None:
            self._check_sizes(dq.shape[0])
        p = terms.M.dot(dq)
        beta = terms.C.T.dot(dq)
        beta -= terms.g
        if self._F is not None:
            beta -= self._F * dq
        if self._r is None:
            self._z = p  # p_0 + integral
            self._r = np.zeros(self._n)
        else:
            step = tau + self._u_prev
            step *= self._dt_vec
            self._z += step
            p -= self._z
            p *= self._K_vec
            self._r = p
        r = self._r
        self._u_prev = beta + r  # beta_k + r_k, integrated with tau_k at the next sample
        if self._calib_left:
            self._calibration_tick(r)
        if self._bias is not None:
            r = r - self._bias
        J = terms.J_world
        A = J.dot(J.T)
        if self._lam2I is not None:
            A += self._lam2I
        _, h_base, info = _dposv(A, J.dot(r))
        if info != 0:  # exactly singular J: least squares instead
            h_base = np.linalg.lstsq(J.T, r, rcond=1e-9)[0]
        # [R^T f, R^T m]: each row times R
        h_ee = h_base.reshape(2, 3).dot(terms.T_base_ee[:3, :3]).ravel()
        dz_base, dz_ee = _deadzone_pair(h_base, h_ee, self._thr12, self._thr_sq)
        return _make_output(r, h_base, dz_base, h_ee, dz_ee)

    def _check_sizes(self, n: int) -> None:
        for name, arr in (("K_o", self._K), ("friction", self._F)):
            if arr is not None and arr.ndim == 1 and arr.shape != (n,):
                raise ConfigError(
                    f"{name} has {arr.shape[0]} entries, the arm {n} joints", key=name
                )
        if self._bias is not None and self._bias.shape != (n,):
            self._bias = None
        self._n = n
        # per-joint copies: array x array is cheaper than float x array, and gives the same bits
        self._K_vec = np.broadcast_to(self._K, (n,)).astype(float)
        self._dt_vec = np.full(n, self._dt)

    def _calibration_tick(self, r: np.ndarray) -> None:
        if self._calib_skip:
            self._calib_skip -= 1
            return
        self._calib_sum = r.copy() if self._calib_sum is None else self._calib_sum + r
        self._calib_count += 1
        self._calib_left -= 1
        if not self._calib_left:
            self._bias = self._calib_sum / self._calib_count
