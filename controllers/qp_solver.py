"""The one QP solve of the inverse-kinematics controllers, and the records its pieces travel in.

Every IK in the project (:class:`ClikQP`, the admittance QP on top of it, :class:`ReachQP`,
the scene-setup IK of ``sim_backends._kin``) is a set of tasks (each gives an
:class:`Objective`) and limits (a box on the joint velocities, :class:`Inequalities`,
:class:`Equalities`) over :meth:`QPSolver.solve`::

    min_x  0.5 x^T H x + c^T x   s.t.  lb <= x <= ub,  A x = b,  G x <= h

The solver is picked by name: ``"daqp"`` (the default) is called directly through
``daqp.solve`` (the same problem as through qpsolvers, a third of the call overhead; see
SIM_NOTES), any other :data:`qpsolvers.available_solvers` name goes through
:func:`qpsolvers.solve_qp` (OSQP with tight tolerances and polishing unless overridden;
OSQP 1.x prints "Polishing not needed" on some solves even with ``verbose=False``). A
solver that fails, or returns no finite solution, raises :class:`SolverError` carrying
the :class:`qpsolvers.Problem`.
"""

from __future__ import annotations

import warnings
from ctypes import c_int
from dataclasses import dataclass
from typing import Any

import numpy as np
import qpsolvers

from fsm_handover.errors import ConfigError, SolverError

try:
    from qpsolvers.warnings import SparseConversionWarning as _SparseConversionWarning
except ImportError:  # older qpsolvers
    _SparseConversionWarning = UserWarning

_DAQP_EQUALITY = 5  # daqp's sense flag of a row held as an equality
_DAQP_NO_LOWER = -1e30  # the lower bound of a one-sided row G x <= h


@dataclass(frozen=True, slots=True)
class Objective:
    """A task's part of the cost ``0.5 x^T H x + c^T x``: ``H`` (n, n), ``c`` (n,)."""

    H: np.ndarray
    c: np.ndarray


@dataclass(frozen=True, slots=True)
class Inequalities:
    """Rows ``G x <= h`` of a limit: ``G`` (m, n), ``h`` (m,)."""

    G: np.ndarray
    h: np.ndarray


@dataclass(frozen=True, slots=True)
class Equalities:
    """Rows ``A x = b`` (a task held exactly): ``A`` (m, n), ``b`` (m,)."""

    A: np.ndarray
    b: np.ndarray


def osqp_defaults() -> dict[str, Any]:
    """Tight OSQP settings: with eps 1e-7 it stops 1e-2 rad/s away on these ill-conditioned QPs."""
    try:
        import osqp

        major = int(str(osqp.__version__).split(".")[0])
    except (ImportError, ValueError, AttributeError):
        major = 0
    polish = "polishing" if major >= 1 else "polish"  # renamed in OSQP 1.0
    return {"eps_abs": 1e-9, "eps_rel": 1e-9, polish: True, "max_iter": 100000, "verbose": False}


def check_solver(name: str, key: str = "solver") -> str:
    """``name`` if qpsolvers can use it; :class:`ConfigError` listing the available ones."""
    if name not in qpsolvers.available_solvers:
        raise ConfigError(
            f"unknown or unavailable QP solver '{name}'; available: "
            f"{', '.join(qpsolvers.available_solvers)}",
            key=key,
        )
    return name


class QPSolver:
    """Solves the dense QPs of one IK (``n`` variables) with one named solver.

    Args:
        n: number of variables (joints).
        solver: a :data:`qpsolvers.available_solvers` name.
        options: extra keyword arguments for the solver (through qpsolvers).
        direct_daqp: with ``solver="daqp"``, call ``daqp.solve`` directly (same problem).
    """

    def __init__(
        self,
        n: int,
        solver: str = "daqp",
        *,
        options: dict[str, Any] | None = None,
        direct_daqp: bool = True,
    ) -> None:
        if int(n) != n or n < 1:
            raise ConfigError(f"expected a number of variables >= 1, got {n!r}", key="n")
        self._n = int(n)
        self._name = check_solver(solver)
        opts = osqp_defaults() if solver == "osqp" else {}
        opts.update(options or {})
        self._options = opts
        self._direct = bool(direct_daqp) and solver == "daqp"
        self._const_lb: np.ndarray | None = None
        self._const_ub: np.ndarray | None = None
        if self._direct:
            import daqp

            self._daqp_solve = daqp.solve
            self._A_none = np.zeros((0, self._n))
            self._sense_box = np.zeros(self._n, dtype=c_int)
            # per (equality rows, inequality rows): daqp's sense, its upper and lower bounds
            # (daqp keeps no reference), and the box last copied into them
            self._rows: dict[tuple[int, int], tuple[np.ndarray, np.ndarray, np.ndarray, list]] = {}

    def constant_box(self, lb: np.ndarray, ub: np.ndarray) -> None:
        """Declare ``(lb, ub)`` (n,) a box whose arrays never change (a :class:`JointLimits`'
        velocity limits): passed again, they are not copied into the solver's buffers again."""
        self._const_lb, self._const_ub = lb, ub

    @property
    def name(self) -> str:
        """The solver's name."""
        return self._name

    @property
    def n(self) -> int:
        """Number of variables."""
        return self._n

    def solve(
        self,
        H: np.ndarray,
        c: np.ndarray,
        lb: np.ndarray,
        ub: np.ndarray,
        A: np.ndarray | None = None,
        b: np.ndarray | None = None,
        G: np.ndarray | None = None,
        h: np.ndarray | None = None,
    ) -> np.ndarray:
        """Solve ``min 0.5 x^T H x + c^T x`` s.t. ``lb <= x <= ub``, ``A x = b``, ``G x <= h``.

        Dense arrays: ``H`` (n, n) symmetric positive definite, ``c``, ``lb``, ``ub`` (n,),
        ``A`` (m_e, n) with ``b`` (m_e,), ``G`` (m_i, n) with ``h`` (m_i,); an empty or
        ``None`` ``A`` / ``G`` means no such rows. The arrays are read, never written.

        Raises :class:`SolverError` carrying the :class:`qpsolvers.Problem` if no solution.
        """
        if A is not None and A.shape[0] == 0:
            A = b = None
        if G is not None and G.shape[0] == 0:
            G = h = None
        cause: BaseException | None = None
        if self._direct:
            x, flag = self._solve_daqp(H, c, lb, ub, A, b, G, h)
            if flag > 0:  # solved (daqp's solution is then finite)
                return x
            x, detail = None, f"daqp exit flag {flag}"
        else:
            with warnings.catch_warnings(record=True) as caught:
                # dense H handed to a sparse solver is converted by qpsolvers (fine here), and
                # qpsolvers' OSQP call triggers OSQP's raise_error pending-deprecation notice
                warnings.simplefilter("always", UserWarning)
                warnings.simplefilter("ignore", _SparseConversionWarning)
                warnings.simplefilter("ignore", PendingDeprecationWarning)
                try:
                    x = qpsolvers.solve_qp(
                        H, c, G=G, h=h, A=A, b=b, lb=lb, ub=ub, solver=self._name,
                        **self._options,
                    )  # fmt: skip
                    detail = "no solution returned"
                except Exception as exc:  # a backend's own error types vary: re-raised below
                    x, cause = None, exc
                    detail = f"{type(exc).__name__}: {exc}"
            if caught and x is None:
                detail += "; " + "; ".join(str(w.message) for w in caught)
            elif caught:
                for w in caught:
                    warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
        if x is None or not np.all(np.isfinite(x)):
            problem = qpsolvers.Problem(
                H.copy(), c.copy(), G=G, h=h, A=A, b=b, lb=lb.copy(), ub=ub.copy()
            )
            raise SolverError(
                f"QP infeasible or not solved by '{self._name}' ({detail}); "
                f"lb={np.round(lb, 4).tolist()}, ub={np.round(ub, 4).tolist()}",
                problem=problem,
            ) from cause
        return x

    def _solve_daqp(self, H, c, lb, ub, A, b, G, h) -> tuple[np.ndarray, int]:
        # daqp.solve on the problem (box rows first, then equalities, then inequalities)
        if A is None and G is None:
            M, bu, bl, sense = self._A_none, ub, lb, self._sense_box
        else:
            n = self._n
            m_e = 0 if A is None else A.shape[0]
            m_i = 0 if G is None else G.shape[0]
            rows = self._rows.get((m_e, m_i))
            if rows is None:
                sense = np.zeros(n + m_e + m_i, dtype=c_int)
                sense[n : n + m_e] = _DAQP_EQUALITY
                bl = np.empty(n + m_e + m_i)
                bl[n + m_e :] = _DAQP_NO_LOWER
                rows = self._rows[(m_e, m_i)] = (sense, np.empty(n + m_e + m_i), bl, [None, None])
            sense, bu, bl, last = rows
            if not (ub is last[0] and lb is last[1]):
                bu[:n] = ub
                bl[:n] = lb
                # the constant box (a limit's own arrays) is not copied again next time
                keep = ub is self._const_ub and lb is self._const_lb
                last[0], last[1] = (ub, lb) if keep else (None, None)
            if m_e:
                bu[n : n + m_e] = b
                bl[n : n + m_e] = b
            if m_i:
                bu[n + m_e :] = h
            M = np.ascontiguousarray(A if G is None else (G if A is None else np.vstack((A, G))))
        try:
            x, _, flag, _ = self._daqp_solve(H, c, M, bu, bl, sense)
        except ValueError:  # daqp takes C-contiguous, writeable float arrays only
            x, _, flag, _ = self._daqp_solve(
                *(np.array(a, dtype=float, order="C") for a in (H, c, M, bu, bl)), sense
            )
        return x, flag
