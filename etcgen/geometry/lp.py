"""Thin, low-overhead linear-programming wrapper around Clarabel.

All LPs of the geometry layer are of the form::

    minimise  c @ x   subject to   A x <= b,   A_eq x = b_eq,   lo <= x <= hi

and are solved with Clarabel (interior point). A small LP costs roughly 0.1-0.3 ms, most
of it Python/setup overhead, so this module

* builds the CSC constraint matrix directly from the dense array (no scipy conversion),
* reuses one settings object (``verbose=False``, presolve off so that data updates work),
* offers :class:`ReusableLP` which keeps a solver alive and only updates ``c``/``b``/``A``
  values between solves (about half the cost of a fresh solve),
* falls back to scipy's HiGHS simplex for the rare instances on which Clarabel reports a
  numerical failure or only an "almost" status, and
* counts every solve in a process-global counter (:func:`lp_count`, :func:`reset_lp_count`).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from functools import lru_cache
from typing import NamedTuple

import clarabel
import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray

from .tolerances import LP_SOLVER_TOL

__all__ = [
    "LPResult",
    "LPStats",
    "LPStatus",
    "ReusableLP",
    "lp_count",
    "lp_stats",
    "reset_lp_count",
    "solve_lp",
]

FloatArray = NDArray[np.float64]


class LPStatus(enum.Enum):
    """Outcome of an LP solve."""

    OPTIMAL = "optimal"
    INFEASIBLE = "infeasible"
    UNBOUNDED = "unbounded"
    FAILED = "failed"


class LPResult(NamedTuple):
    """Result of :func:`solve_lp`; unpacks as ``status, x, value``.

    ``x`` is the minimiser (``None`` unless ``status`` is OPTIMAL). ``value`` is the
    optimal value ``c @ x``; ``+inf`` if infeasible, ``-inf`` if unbounded, ``nan`` if failed.
    """

    status: LPStatus
    x: FloatArray | None
    value: float


@dataclass
class LPStats:
    """Process-global LP statistics (see :func:`lp_stats`)."""

    count: int = 0
    fallbacks: int = 0
    failures: int = 0

    def reset(self) -> None:
        """Set all counters to zero."""
        self.count = 0
        self.fallbacks = 0
        self.failures = 0


_STATS = LPStats()


def lp_count() -> int:
    """Number of LPs solved in this process since the last :func:`reset_lp_count`."""
    return _STATS.count


def lp_stats() -> LPStats:
    """The live statistics object (count, HiGHS fallbacks, unresolved failures)."""
    return _STATS


def reset_lp_count() -> None:
    """Reset the process-global LP counters to zero."""
    _STATS.reset()


def _make_settings() -> clarabel.DefaultSettings:
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    # Presolve only removes rows with infinite b (never produced here) and it forbids
    # in-place data updates, which ReusableLP relies on.
    settings.presolve_enable = False
    settings.tol_feas = LP_SOLVER_TOL
    settings.tol_gap_abs = LP_SOLVER_TOL
    settings.tol_gap_rel = LP_SOLVER_TOL
    settings.tol_ktratio = min(settings.tol_ktratio, 100.0 * LP_SOLVER_TOL)
    return settings


_SETTINGS = _make_settings()

_S = clarabel.SolverStatus
_EXACT = {
    _S.Solved: LPStatus.OPTIMAL,
    _S.PrimalInfeasible: LPStatus.INFEASIBLE,
    _S.DualInfeasible: LPStatus.UNBOUNDED,
}
# "Almost" statuses only meet Clarabel's reduced (~5e-5) accuracy, too loose for geometric
# decisions: they are re-solved with HiGHS and only used if HiGHS fails as well.
_ALMOST = {
    _S.AlmostSolved: LPStatus.OPTIMAL,
    _S.AlmostPrimalInfeasible: LPStatus.INFEASIBLE,
    _S.AlmostDualInfeasible: LPStatus.UNBOUNDED,
}


@lru_cache(maxsize=64)
def _zero_hessian(n: int) -> sp.csc_matrix:
    return sp.csc_matrix((n, n), dtype=np.float64)


@lru_cache(maxsize=256)
def _dense_pattern(m: int, n: int) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    indices = np.tile(np.arange(m, dtype=np.int64), n)
    indptr = np.arange(0, m * n + 1, m, dtype=np.int64) if m > 0 else np.zeros(n + 1, np.int64)
    indices.setflags(write=False)
    indptr.setflags(write=False)
    return indices, indptr


def _dense_to_csc(A: FloatArray) -> sp.csc_matrix:
    """CSC matrix with the *full dense pattern* of ``A`` (explicit zeros kept).

    Keeping the dense pattern lets :class:`ReusableLP` overwrite any entry later.
    """
    m, n = A.shape
    indices, indptr = _dense_pattern(m, n)
    return sp.csc_matrix((A.ravel(order="F"), indices, indptr), shape=(m, n))


def _stack_problem(
    n: int,
    A: FloatArray,
    b: FloatArray,
    bounds: tuple[ArrayLike, ArrayLike] | None,
    A_eq: FloatArray | None,
    b_eq: FloatArray | None,
) -> tuple[FloatArray, FloatArray, int]:
    """Stack ``[A_eq; A; bound rows]`` into one dense matrix; returns (M, rhs, n_eq)."""
    blocks = []
    rhs = []
    n_eq = 0
    if A_eq is not None and b_eq is not None and A_eq.shape[0] > 0:
        blocks.append(A_eq)
        rhs.append(b_eq)
        n_eq = A_eq.shape[0]
    blocks.append(A)
    rhs.append(b)
    if bounds is not None:
        lo = np.broadcast_to(np.asarray(bounds[0], dtype=np.float64), (n,))
        hi = np.broadcast_to(np.asarray(bounds[1], dtype=np.float64), (n,))
        eye = np.eye(n)
        fin_hi = np.isfinite(hi)
        fin_lo = np.isfinite(lo)
        blocks.extend([eye[fin_hi], -eye[fin_lo]])
        rhs.extend([hi[fin_hi], -lo[fin_lo]])
    return np.vstack(blocks), np.concatenate(rhs), n_eq


def _cones(n_eq: int, n_ineq: int) -> list[object]:
    cones: list[object] = []
    if n_eq:
        cones.append(clarabel.ZeroConeT(n_eq))
    if n_ineq:
        cones.append(clarabel.NonnegativeConeT(n_ineq))
    return cones


def _interpret(sol: object, c: FloatArray) -> tuple[LPResult, bool]:
    """Map a Clarabel solution to an LPResult; second item: whether to re-solve with HiGHS."""
    raw = sol.status  # type: ignore[attr-defined]
    status = _EXACT.get(raw)
    retry = status is None
    if status is None:
        status = _ALMOST.get(raw, LPStatus.FAILED)
    if status is LPStatus.OPTIMAL:
        x = np.asarray(sol.x, dtype=np.float64)  # type: ignore[attr-defined]
        return LPResult(status, x, float(c @ x)), retry
    if status is LPStatus.INFEASIBLE:
        return LPResult(status, None, np.inf), retry
    if status is LPStatus.UNBOUNDED:
        return LPResult(status, None, -np.inf), retry
    return LPResult(status, None, np.nan), retry


def _highs_fallback(
    c: FloatArray, M: FloatArray, rhs: FloatArray, n_eq: int, first: LPResult
) -> LPResult:
    """Re-solve with scipy's HiGHS; used only when Clarabel fails or is merely "almost" done.

    ``first`` (Clarabel's own answer) is returned if HiGHS fails too and it is usable.
    """
    from scipy.optimize import linprog

    _STATS.fallbacks += 1
    res = linprog(
        c,
        A_ub=M[n_eq:] if M.shape[0] > n_eq else None,
        b_ub=rhs[n_eq:] if M.shape[0] > n_eq else None,
        A_eq=M[:n_eq] if n_eq else None,
        b_eq=rhs[:n_eq] if n_eq else None,
        bounds=(None, None),
        method="highs",
    )
    if res.status == 0:
        x = np.asarray(res.x, dtype=np.float64)
        return LPResult(LPStatus.OPTIMAL, x, float(c @ x))
    if res.status == 2:
        return LPResult(LPStatus.INFEASIBLE, None, np.inf)
    if res.status == 3:
        return LPResult(LPStatus.UNBOUNDED, None, -np.inf)
    if first.status is LPStatus.FAILED:
        _STATS.failures += 1
    return first


def _trivial(c: FloatArray) -> LPResult:
    """LP without any constraint."""
    if np.any(c != 0.0):
        return LPResult(LPStatus.UNBOUNDED, None, -np.inf)
    return LPResult(LPStatus.OPTIMAL, np.zeros(c.shape[0]), 0.0)


def solve_lp(
    c: ArrayLike,
    A: ArrayLike,
    b: ArrayLike,
    bounds: tuple[ArrayLike, ArrayLike] | None = None,
    *,
    A_eq: ArrayLike | None = None,
    b_eq: ArrayLike | None = None,
) -> LPResult:
    """Minimise ``c @ x`` subject to ``A x <= b`` (and optional equalities / bounds).

    Args:
        c: objective, shape (n,).
        A, b: inequality constraints, shapes (m, n) and (m,); ``m`` may be 0.
        bounds: optional ``(lo, hi)`` per-variable bounds (scalars or arrays of shape (n,),
            entries may be +-inf).
        A_eq, b_eq: optional equality constraints ``A_eq x = b_eq``.

    Returns:
        :class:`LPResult` ``(status, x, value)``. Clarabel's ``AlmostSolved`` /
        ``AlmostPrimalInfeasible`` / ``AlmostDualInfeasible`` are mapped to OPTIMAL /
        INFEASIBLE / UNBOUNDED, but first re-solved with HiGHS because their accuracy is
        only Clarabel's reduced tolerance; numerical failures are re-solved with HiGHS too.
    """
    cv = np.ascontiguousarray(c, dtype=np.float64).ravel()
    n = cv.shape[0]
    Am = np.asarray(A, dtype=np.float64).reshape(-1, n)
    bv = np.asarray(b, dtype=np.float64).ravel()
    Aeq = None if A_eq is None else np.asarray(A_eq, dtype=np.float64).reshape(-1, n)
    beq = None if b_eq is None else np.asarray(b_eq, dtype=np.float64).ravel()
    M, rhs, n_eq = _stack_problem(n, Am, bv, bounds, Aeq, beq)
    _STATS.count += 1
    if M.shape[0] == 0:
        return _trivial(cv)
    solver = clarabel.DefaultSolver(
        _zero_hessian(n), cv, _dense_to_csc(M), rhs, _cones(n_eq, M.shape[0] - n_eq), _SETTINGS
    )
    result, retry = _interpret(solver.solve(), cv)
    return _highs_fallback(cv, M, rhs, n_eq, result) if retry else result


class ReusableLP:
    """A Clarabel solver kept alive for many LPs with the same shape.

    The constraint matrix keeps its dense sparsity pattern, so ``c``, ``b`` and *all*
    entries of ``A`` can be changed between solves (e.g. zeroing a row removes it).
    Typical use: the 2n LPs of a bounding box, or the per-row LPs of redundancy removal.
    """

    def __init__(self, A: ArrayLike, b: ArrayLike) -> None:
        """Set up ``min c@x s.t. A x <= b`` with ``A`` of shape (m, n), ``m >= 1``."""
        self._A = np.array(A, dtype=np.float64, ndmin=2)
        self._b = np.array(b, dtype=np.float64).ravel()
        m, n = self._A.shape
        if m == 0:
            raise ValueError("ReusableLP needs at least one constraint")
        self.n = n
        self.m = m
        self._solver = clarabel.DefaultSolver(
            _zero_hessian(n),
            np.zeros(n),
            _dense_to_csc(self._A),
            self._b.copy(),
            _cones(0, m),
            _SETTINGS,
        )

    def solve(
        self, c: ArrayLike, b: ArrayLike | None = None, A: ArrayLike | None = None
    ) -> LPResult:
        """Minimise ``c @ x``; optionally replace ``b`` and/or the values of ``A`` first.

        Replacements persist for later solves.
        """
        cv = np.asarray(c, dtype=np.float64).ravel()
        kwargs: dict[str, object] = {"q": cv}
        if b is not None:
            self._b = np.array(b, dtype=np.float64).ravel()
            kwargs["b"] = self._b
        if A is not None:
            self._A = np.array(A, dtype=np.float64).reshape(self.m, self.n)
            kwargs["A"] = self._A.ravel(order="F")
        self._solver.update(**kwargs)
        _STATS.count += 1
        result, retry = _interpret(self._solver.solve(), cv)
        return _highs_fallback(cv, self._A, self._b, 0, result) if retry else result
