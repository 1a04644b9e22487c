"""Shared helpers for the geometry tests (independent reference computations)."""

from __future__ import annotations

import numpy as np
from scipy.optimize import linprog

from etcgen.geometry import Polytope


def random_polytope(
    rng: np.random.Generator, n: int, m: int, box: float = 2.0, centre: float = 0.0
) -> Polytope:
    """Random bounded polytope: m random halfspaces around ``centre`` cut by a box."""
    A = rng.standard_normal((m, n))
    A /= np.linalg.norm(A, axis=1, keepdims=True)
    b = rng.uniform(0.3, 1.5, m) + A @ np.full(n, centre)
    eye = np.eye(n)
    A = np.vstack([A, eye, -eye])
    b = np.concatenate([b, np.full(n, box + centre), np.full(n, box - centre)])
    return Polytope(A, b)


def uniform_box(rng: np.random.Generator, lo: np.ndarray, hi: np.ndarray, k: int) -> np.ndarray:
    """k uniform points in the box [lo, hi]."""
    lo = np.asarray(lo, dtype=float)
    hi = np.asarray(hi, dtype=float)
    return lo + (hi - lo) * rng.uniform(size=(k, lo.size))


def highs_max(c: np.ndarray, A: np.ndarray, b: np.ndarray, **kw: object) -> tuple[int, float]:
    """Reference: maximise c @ x s.t. A x <= b with HiGHS; returns (scipy status, max)."""
    res = linprog(-np.asarray(c), A_ub=A, b_ub=b, bounds=(None, None), method="highs", **kw)
    return res.status, (-res.fun if res.status == 0 else np.nan)


def same_membership(P: Polytope, Q: Polytope, X: np.ndarray, margin: float = 1e-6) -> bool:
    """P and Q agree on all points of X that are not within ``margin`` of P's boundary."""
    inner = P.contains_points(X, tol=-margin)
    outer = ~P.contains_points(X, tol=margin)
    q = Q.contains_points(X)
    return bool(np.all(q[inner]) and not np.any(q[outer]))
