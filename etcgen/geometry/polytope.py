"""Immutable H-polytopes ``{x : A x <= b}`` and the operations the synthesis needs.

Design notes
------------
* :class:`Polytope` is a frozen dataclass over read-only float64 arrays. Derived data
  (normal form, Chebyshev ball, bounding box, minimal form) is computed lazily and cached
  on the instance, so repeated queries are free.
* Most operations work on the *normalised* representation (unit-norm rows, no duplicates),
  where ``b_i - a_i x`` is a Euclidean distance; all tolerances are then distances
  (see :mod:`etcgen.geometry.tolerances`).
* The empty set has one canonical representation, ``Polytope.empty(n)``: the single row
  ``0 x <= -1``. :meth:`normalized` returns it whenever a constant row is infeasible and
  :meth:`minimal` whenever the LP shows emptiness.
* LPs are expensive (~0.1-0.3 ms); every LP-based routine first applies cheap sufficient
  tests (axis-aligned rows, bounding boxes, ray shooting from the Chebyshev centre).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .lp import LPStatus, ReusableLP, solve_lp
from .tolerances import (
    CHEBYSHEV_RADIUS_CAP,
    CONST_ROW_TOL,
    DUPLICATE_TOL,
    ELIM_ZERO_COEF,
    EMPTY_RADIUS_TOL,
    FEAS_TOL,
    RAY_CERTIFICATE_FACTOR,
    REDUNDANCY_TOL,
    ZERO_ROW_NORM,
)

__all__ = ["GeometryError", "Polytope", "box_support", "intersect_all"]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: Relaxation (distance units) of the tested row in the redundancy LP; keeps the LP bounded.
_REDUNDANCY_RELAX = 1.0
#: Number of random ray directions (per row) used by the ray-shooting certificate.
_RANDOM_RAYS_PER_ROW = 1
_RAY_SEED = 20240531


class GeometryError(RuntimeError):
    """An LP needed for a geometric decision could not be solved."""


def _readonly(a: FloatArray) -> FloatArray:
    a.setflags(write=False)
    return a


def box_support(A: FloatArray, lo: FloatArray, hi: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Row-wise ``(min, max)`` of ``A x`` over the box ``lo <= x <= hi`` (bounds may be inf).

    Zero coefficients never produce ``nan`` (``0 * inf`` is taken as 0).
    """
    with np.errstate(invalid="ignore"):
        at_hi = np.where(A == 0.0, 0.0, A * hi)
        at_lo = np.where(A == 0.0, 0.0, A * lo)
    return np.minimum(at_lo, at_hi).sum(axis=1), np.maximum(at_lo, at_hi).sum(axis=1)


def propagate_box(
    A: FloatArray, b: FloatArray, lo: FloatArray, hi: FloatArray, sweeps: int = 3
) -> tuple[FloatArray, FloatArray]:
    """An outer box of ``{x : A x <= b} ∩ [lo, hi]`` by bound propagation (no LP).

    Each sweep tightens every variable j by every row i with ``a_ij != 0``:
    ``a_ij x_j <= b_i - sum_{k != j} min(a_ik x_k)``. The result contains the polytope
    (it is exact on boxes, looser on slanted polytopes); ``lo > hi`` somewhere means empty.
    """
    lo, hi = np.array(lo, dtype=np.float64), np.array(hi, dtype=np.float64)
    for _ in range(sweeps):
        with np.errstate(invalid="ignore"):
            at_lo = np.where(A == 0.0, 0.0, A * lo)
            at_hi = np.where(A == 0.0, 0.0, A * hi)
        mins = np.minimum(at_lo, at_hi)
        rest = b[:, None] - (mins.sum(axis=1, keepdims=True) - mins)  # without term j
        with np.errstate(divide="ignore", invalid="ignore"):
            bound = rest / A
        up = np.where(A > 0, bound, np.inf).min(axis=0)
        dn = np.where(A < 0, bound, -np.inf).max(axis=0)
        hi, lo = np.minimum(hi, up), np.maximum(lo, dn)
    return lo, hi


def _chebyshev_arrays(A: FloatArray, b: FloatArray) -> tuple[FloatArray, float]:
    """Chebyshev ball of ``{x : A x <= b}`` for unit-norm rows ``A`` (m >= 1).

    Solves ``max r s.t. A x + r <= b, r <= CAP`` (always feasible as r is free) and
    returns the centre together with the *verified* radius ``min_i(b_i - a_i x)`` at the
    returned centre, which is a rigorous lower bound of the true radius (capped at CAP).
    A negative radius means the polytope is empty; ``-radius`` is then the smallest
    achievable maximal row violation.
    """
    m, n = A.shape
    M = np.empty((m + 1, n + 1))
    M[:m, :n] = A
    M[:m, n] = 1.0
    M[m, :n] = 0.0
    M[m, n] = 1.0
    rhs = np.empty(m + 1)
    rhs[:m] = b
    rhs[m] = CHEBYSHEV_RADIUS_CAP
    c = np.zeros(n + 1)
    c[n] = -1.0
    res = solve_lp(c, M, rhs)
    if res.status is not LPStatus.OPTIMAL or res.x is None:
        raise GeometryError(f"Chebyshev LP failed with status {res.status}")
    x = res.x[:n].copy()
    r = float(np.min(b - A @ x))
    return x, min(r, CHEBYSHEV_RADIUS_CAP)


def _dedupe(A: FloatArray, b: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Merge rows whose normalised coefficients agree on the DUPLICATE_TOL grid (min b kept)."""
    m = A.shape[0]
    if m <= 1:
        return A, b
    keys = np.round(A / DUPLICATE_TOL).astype(np.int64)
    _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    if first.shape[0] == m:
        return A, b
    inverse = inverse.ravel()
    bmin = np.full(first.shape[0], np.inf)
    np.minimum.at(bmin, inverse, b)
    order = np.argsort(first)
    return A[first[order]], bmin[order]


def _axis_aligned_box(A: FloatArray, b: FloatArray) -> tuple[FloatArray, FloatArray] | None:
    """Exact bounding box when every (unit-norm) row is ``+-e_j``; otherwise ``None``."""
    n = A.shape[1]
    nnz = np.count_nonzero(A, axis=1)
    if A.shape[0] == 0 or np.any(nnz != 1):
        return None
    j = np.argmax(np.abs(A), axis=1)
    sign = A[np.arange(A.shape[0]), j]
    lo = np.full(n, -np.inf)
    hi = np.full(n, np.inf)
    up = sign > 0
    np.minimum.at(hi, j[up], b[up] / sign[up])
    np.maximum.at(lo, j[~up], b[~up] / sign[~up])
    return lo, hi


def _ray_certificate(
    A: FloatArray, b: FloatArray, centre: FloatArray, tol: float, active: BoolArray
) -> BoolArray:
    """Rows certified non-redundant by ray shooting from an interior point.

    For a ray ``centre + t d`` the first row hit (at ``t1``) is non-redundant if moving
    on to the second hit (``t2``) violates it by more than ``tol`` while all other rows
    stay satisfied. Directions: every row normal plus a few fixed random directions.
    Only rows flagged in ``active`` take part.
    """
    idx = np.flatnonzero(active)
    certified = np.zeros(A.shape[0], dtype=bool)
    if idx.size < 2:
        certified[idx] = True
        return certified
    As = A[idx]
    slack = b[idx] - As @ centre
    rng = np.random.default_rng(_RAY_SEED)
    D = np.vstack([As, rng.standard_normal((int(_RANDOM_RAYS_PER_ROW * idx.size), A.shape[1]))])
    AD = D @ As.T
    with np.errstate(divide="ignore", invalid="ignore"):
        T = slack[None, :] / AD
    T[AD <= 0.0] = np.inf
    rows = np.arange(D.shape[0])
    first = np.argmin(T, axis=1)
    t1 = T[rows, first]
    rate = AD[rows, first]
    T[rows, first] = np.inf
    t2 = np.min(T, axis=1)
    with np.errstate(invalid="ignore"):
        gain = rate * (t2 - t1)
    ok = np.isfinite(t1) & (gain > RAY_CERTIFICATE_FACTOR * tol)
    certified[idx[first[ok]]] = True
    return certified


def _redundancy_lp(
    a: FloatArray, b_i: float, A: FloatArray, b: FloatArray
) -> tuple[bool, FloatArray | None]:
    """Is row ``(a, b_i)`` implied (within ``tol`` later) by ``A x <= b``?

    Solves ``max a x`` s.t. ``A x <= b`` and the relaxed row ``a x <= b_i + 1`` (which
    keeps the LP bounded); returns ``(solved, maximiser)``.
    """
    M = np.vstack([A, a[None, :]])
    rhs = np.concatenate([b, [b_i + _REDUNDANCY_RELAX]])
    res = solve_lp(-a, M, rhs)
    if res.status is not LPStatus.OPTIMAL or res.x is None:
        return False, None
    return True, res.x


def _first_hit(A: FloatArray, b: FloatArray, z: FloatArray, d: FloatArray) -> tuple[int, float]:
    """First row hit by the ray ``z + t d`` (``z`` interior) and the violation of that
    row reached before any other row is hit (``inf`` if no second hit)."""
    AD = A @ d
    slack = b - A @ z
    with np.errstate(divide="ignore"):
        T = np.where(AD > 0.0, slack / np.where(AD > 0.0, AD, 1.0), np.inf)
    j = int(np.argmin(T))
    if T.size < 2:
        return j, np.inf
    t1, t2 = np.partition(T, 1)[:2]
    return j, float(AD[j] * (t2 - t1)) if np.isfinite(t2) else np.inf


def _clarkson_redundancy(
    A: FloatArray,
    b: FloatArray,
    centre: FloatArray,
    keep: BoolArray,
    certified: BoolArray,
    tol: float,
) -> None:
    """Clarkson-style redundancy removal; clears ``keep`` for redundant rows.

    Each uncertified row ``i`` is tested against a growing subset ``C`` of known facets
    only (small LPs). If the maximiser of ``a_i x`` over ``C`` satisfies every other kept
    row, ``i`` is a facet; otherwise the first row hit on the segment from the interior
    point ``centre`` to the maximiser is added to ``C`` and the LP repeated. Correct for any
    subset ``C`` (implied by a subset => implied by all).
    """
    C = certified.copy()
    margin = RAY_CERTIFICATE_FACTOR * tol
    for i in map(int, np.flatnonzero(keep & ~certified)):
        while True:
            sub = C & keep
            sub[i] = False
            solved, x = _redundancy_lp(A[i], b[i], A[sub], b[sub])
            if not solved or x is None:
                _lp_redundancy(A, b, keep, keep & ~_one_hot(keep.size, i), tol)
                break
            if A[i] @ x <= b[i] + tol:
                keep[i] = False
                break
            others = keep.copy()
            others[i] = False
            if np.all(A[others] @ x <= b[others] + FEAS_TOL):
                C[i] = True  # x satisfies all other rows and violates row i: a facet
                break
            rows = np.flatnonzero(keep)
            j_local, gain = _first_hit(A[rows], b[rows], centre, x - centre)
            j = int(rows[j_local])
            if j == i:
                if gain > margin:
                    C[i] = True
                else:
                    _lp_redundancy(A, b, keep, keep & ~_one_hot(keep.size, i), tol)
                break
            if C[j]:  # no progress possible (numerical corner case): decide with a full LP
                _lp_redundancy(A, b, keep, keep & ~_one_hot(keep.size, i), tol)
                break
            C[j] = True


def _one_hot(m: int, i: int) -> BoolArray:
    out = np.zeros(m, dtype=bool)
    out[i] = True
    return out


def _lp_redundancy(
    A_all: FloatArray, b_all: FloatArray, keep: BoolArray, certified: BoolArray, tol: float
) -> None:
    """Test every kept, uncertified row against all other kept rows (one LP each, a
    shared solver); clears ``keep`` for redundant rows, one at a time."""
    rows = np.flatnonzero(keep)
    todo = [k for k, i in enumerate(rows) if not certified[i]]
    if not todo or rows.size < 2:
        return
    A = A_all[rows].copy()
    b = b_all[rows].copy()
    solver = ReusableLP(A, b)
    A_dirty = False
    for k in todo:
        a_k, b_k = A[k].copy(), b[k]
        b[k] = b_k + _REDUNDANCY_RELAX
        res = solver.solve(-a_k, b=b, A=A if A_dirty else None)
        A_dirty = False
        if res.status is LPStatus.OPTIMAL and -res.value <= b_k + tol:
            A[k] = 0.0
            b[k] = 1.0
            A_dirty = True
            keep[rows[k]] = False
        else:
            b[k] = b_k


@dataclass(frozen=True, eq=False, repr=False)
class Polytope:
    """The H-polytope ``{x in R^n : A x <= b}`` (possibly unbounded or empty).

    ``A`` has shape (m, n) and ``b`` shape (m,); ``m = 0`` is the whole space. Both are
    stored as read-only float64 copies. Instances are immutable; cached derived data is
    an implementation detail.
    """

    A: FloatArray
    b: FloatArray
    _cache: dict[str, Any] = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        A = np.array(self.A, dtype=np.float64)
        b = np.array(self.b, dtype=np.float64).reshape(-1)
        if A.ndim != 2:
            raise ValueError(f"A must be 2-D, got shape {A.shape}")
        if A.shape[0] != b.shape[0]:
            raise ValueError(f"A has {A.shape[0]} rows but b has {b.shape[0]} entries")
        if not (np.all(np.isfinite(A)) and np.all(np.isfinite(b))):
            raise ValueError("A and b must be finite")
        object.__setattr__(self, "A", _readonly(A))
        object.__setattr__(self, "b", _readonly(b))

    # ------------------------------------------------------------------ constructors
    @classmethod
    def _trusted(cls, A: FloatArray, b: FloatArray) -> Polytope:
        """Wrap arrays owned by the caller without copying or validation."""
        obj = cls.__new__(cls)
        object.__setattr__(obj, "A", _readonly(np.ascontiguousarray(A, dtype=np.float64)))
        object.__setattr__(obj, "b", _readonly(np.ascontiguousarray(b, dtype=np.float64)))
        object.__setattr__(obj, "_cache", {})
        return obj

    @classmethod
    def empty(cls, n: int) -> Polytope:
        """Canonical empty polytope in R^n: the single row ``0 x <= -1``."""
        P = cls._trusted(np.zeros((1, n)), np.array([-1.0]))
        P._cache.update(normalized=P, minimal=P, empty=True)
        return P

    @classmethod
    def full(cls, n: int) -> Polytope:
        """The whole space R^n (no rows)."""
        return cls._trusted(np.zeros((0, n)), np.zeros(0))

    @classmethod
    def from_box(cls, lo: ArrayLike, hi: ArrayLike) -> Polytope:
        """The box ``lo <= x <= hi``; infinite bounds are omitted."""
        lo_v = np.asarray(lo, dtype=np.float64).ravel()
        hi_v = np.asarray(hi, dtype=np.float64).ravel()
        if lo_v.shape != hi_v.shape:
            raise ValueError("lo and hi must have the same shape")
        eye = np.eye(lo_v.shape[0])
        fh, fl = np.isfinite(hi_v), np.isfinite(lo_v)
        return cls(np.vstack([eye[fh], -eye[fl]]), np.concatenate([hi_v[fh], -lo_v[fl]]))

    # ------------------------------------------------------------------ basic properties
    @property
    def dim(self) -> int:
        """Ambient dimension n."""
        return int(self.A.shape[1])

    @property
    def n_rows(self) -> int:
        """Number of inequalities m."""
        return int(self.A.shape[0])

    @property
    def is_canonical_empty(self) -> bool:
        """True for the canonical empty representation ``0 x <= -1``."""
        return bool(self._cache.get("empty", False))

    def __repr__(self) -> str:
        tag = ", empty" if self.is_canonical_empty else ""
        return f"Polytope(dim={self.dim}, rows={self.n_rows}{tag})"

    # ------------------------------------------------------------------ normal form
    def normalized(self) -> Polytope:
        """Equivalent polytope with unit-norm rows and without (near-)duplicate rows.

        Rows with ``||a_i|| <= ZERO_ROW_NORM`` are constant constraints: dropped if
        ``b_i >= -CONST_ROW_TOL``, otherwise the result is ``Polytope.empty(n)``.
        Duplicates (equal on the ``DUPLICATE_TOL`` grid) keep the smallest ``b``.
        """
        cached = self._cache.get("normalized")
        if cached is not None:
            return cached
        norms = np.linalg.norm(self.A, axis=1)
        zero = norms <= ZERO_ROW_NORM
        if np.any(self.b[zero] < -CONST_ROW_TOL):
            result = Polytope.empty(self.dim)
        else:
            keep = ~zero
            A = self.A[keep] / norms[keep, None]
            b = self.b[keep] / norms[keep]
            A, b = _dedupe(A, b)
            result = Polytope._trusted(A, b)
            result._cache["normalized"] = result
        self._cache["normalized"] = result
        return result

    # ------------------------------------------------------------------ LP queries
    def chebyshev(self) -> tuple[FloatArray, float]:
        """Centre and radius of a largest inscribed ball (of the normalised polytope).

        The radius is verified at the returned centre (a rigorous lower bound of the LP
        optimum) and capped at ``CHEBYSHEV_RADIUS_CAP`` (reached for unbounded sets).
        A negative radius means empty; ``-inf`` for the canonical empty polytope and
        ``+inf`` for the whole space. One LP, cached.
        """
        cached = self._cache.get("chebyshev")
        if cached is not None:
            return cached
        P = self.normalized()
        if P.is_canonical_empty:
            result: tuple[FloatArray, float] = (np.zeros(self.dim), -np.inf)
        elif P.n_rows == 0:
            result = (np.zeros(self.dim), np.inf)
        else:
            result = P._cache.get("chebyshev") or _chebyshev_arrays(P.A, P.b)
        result[0].setflags(write=False)
        P._cache["chebyshev"] = result
        self._cache["chebyshev"] = result
        return result

    def is_empty(self, tol: float = FEAS_TOL) -> bool:
        """True iff every point violates some normalised row by more than ``tol``."""
        if self.normalized().is_canonical_empty:
            return True
        return self.chebyshev()[1] < -tol

    def is_full_dimensional(self, min_radius: float = EMPTY_RADIUS_TOL) -> bool:
        """True iff the polytope contains a ball of radius ``> min_radius``."""
        return self.chebyshev()[1] > min_radius

    def bounding_box(self) -> tuple[FloatArray, FloatArray]:
        """Tight axis-aligned bounding box ``(lo, hi)``; entries may be infinite.

        Exact for axis-aligned polytopes, otherwise 2n LPs sharing one solver (cached).
        For an empty polytope returns ``lo = +inf, hi = -inf``.
        """
        cached = self._cache.get("bbox")
        if cached is not None:
            return cached
        P = self.normalized()
        result = P._cache.get("bbox") or P._compute_bbox()
        result[0].setflags(write=False)
        result[1].setflags(write=False)
        P._cache["bbox"] = result
        self._cache["bbox"] = result
        return result

    def cached_bounding_box(self) -> tuple[FloatArray, FloatArray] | None:
        """The bounding box if it has already been computed (or is free), else ``None``.

        Never solves an LP; lets callers use boxes opportunistically.
        """
        cached = self._cache.get("bbox")
        if cached is None:
            P = self._cache.get("normalized")
            cached = None if P is None else P._cache.get("bbox")
        return cached

    def _compute_bbox(self) -> tuple[FloatArray, FloatArray]:
        n = self.dim
        if self.is_canonical_empty:
            return np.full(n, np.inf), np.full(n, -np.inf)
        if self.n_rows == 0:
            return np.full(n, -np.inf), np.full(n, np.inf)
        box = _axis_aligned_box(self.A, self.b)
        if box is not None:
            if np.any(box[0] > box[1]):
                return np.full(n, np.inf), np.full(n, -np.inf)
            return box
        lo = np.full(n, -np.inf)
        hi = np.full(n, np.inf)
        solver = ReusableLP(self.A, self.b)
        for j in range(n):
            for sign in (1.0, -1.0):
                c = np.zeros(n)
                c[j] = sign
                res = solver.solve(c)
                if res.status is LPStatus.INFEASIBLE:
                    return np.full(n, np.inf), np.full(n, -np.inf)
                if res.status is LPStatus.FAILED:
                    raise GeometryError("bounding-box LP failed")
                if res.status is LPStatus.OPTIMAL:
                    if sign > 0:
                        lo[j] = res.value
                    else:
                        hi[j] = -res.value
        return lo, hi

    # ------------------------------------------------------------------ membership
    def contains_points(self, X: ArrayLike, tol: float = FEAS_TOL) -> BoolArray:
        """Vectorised membership: ``X`` of shape (k, n) -> bool array (k,).

        A point is inside when every normalised row satisfies ``a_i x <= b_i + tol``.
        """
        P = self.normalized()
        Xa = np.asarray(X, dtype=np.float64).reshape(-1, self.dim)
        if P.n_rows == 0:
            return np.ones(Xa.shape[0], dtype=bool)
        return np.all(Xa @ P.A.T <= P.b + tol, axis=1)

    def contains_point(self, x: ArrayLike, tol: float = FEAS_TOL) -> bool:
        """Membership of a single point (see :meth:`contains_points`)."""
        return bool(self.contains_points(np.asarray(x).reshape(1, -1), tol)[0])

    # ------------------------------------------------------------------ redundancy
    def minimal(self, tol: float = REDUNDANCY_TOL) -> Polytope:
        """Equivalent polytope without redundant rows (cached for the default ``tol``).

        Row ``i`` is dropped when ``max a_i x`` over the remaining rows is ``<= b_i + tol``
        (so the set grows by at most ``tol`` in direction ``a_i``). Pipeline:

        1. normalise; one Chebyshev LP (an empty set gives ``Polytope.empty``);
        2. ray shooting from the centre certifies most facets without any LP;
        3. if many rows are undecided, rows strictly below their bound on the bounding
           box are dropped (2n LPs; all such rows at once, which is exact);
        4. each remaining row is tested by small LPs against the growing set of known
           facets (Clarkson's method); a flat polytope falls back to one LP per row
           against all other rows. Rows are dropped one at a time, so that of a group of
           near-duplicates exactly one survives.
        """
        if tol != REDUNDANCY_TOL:
            return self.normalized()._compute_minimal(tol)
        cached = self._cache.get("minimal")
        if cached is not None:
            return cached
        P = self.normalized()
        result = P._cache.get("minimal") or P._compute_minimal(tol)
        result._cache["minimal"] = result
        P._cache["minimal"] = result
        self._cache["minimal"] = result
        return result

    def _compute_minimal(self, tol: float) -> Polytope:
        n, m = self.dim, self.n_rows
        if self.is_canonical_empty or m == 0:
            return self
        centre, radius = self.chebyshev()
        if radius < -FEAS_TOL:
            return Polytope.empty(n)
        if m == 1:
            return self
        A, b = self.A, self.b
        keep = np.ones(m, dtype=bool)
        certified = np.zeros(m, dtype=bool)
        if radius > EMPTY_RADIUS_TOL:
            certified = _ray_certificate(A, b, centre, tol, keep)
        if np.count_nonzero(~certified) > 4 * n or "bbox" in self._cache:
            lo, hi = self.bounding_box()
            _, bmax = box_support(A, lo, hi)
            keep &= ~(bmax < b - tol)
        if radius > EMPTY_RADIUS_TOL and np.any(certified):
            _clarkson_redundancy(A, b, centre, keep, certified & keep, tol)
        else:
            _lp_redundancy(A, b, keep, certified & keep, tol)
        if np.all(keep):
            return self
        result = Polytope._trusted(A[keep], b[keep])
        result._cache["normalized"] = result
        for key in ("chebyshev", "bbox"):
            if key in self._cache:
                result._cache[key] = self._cache[key]
        return result

    # ------------------------------------------------------------------ set operations
    def _check_dim(self, other: Polytope) -> None:
        if other.dim != self.dim:
            raise ValueError(f"dimension mismatch: {self.dim} vs {other.dim}")

    def intersect(self, other: Polytope) -> Polytope:
        """Intersection (rows stacked; not normalised)."""
        self._check_dim(other)
        return Polytope._trusted(np.vstack([self.A, other.A]), np.concatenate([self.b, other.b]))

    def translate(self, t: ArrayLike) -> Polytope:
        """The translated set ``P + t = {x : A (x - t) <= b}``."""
        tv = np.asarray(t, dtype=np.float64).ravel()
        return Polytope._trusted(self.A, self.b + self.A @ tv)

    def preimage(self, M: ArrayLike, c: ArrayLike | None = None) -> Polytope:
        """Affine preimage ``{y : A (M y + c) <= b}`` for ``M`` of shape (n, k).

        One-step reachability: with ``M = [A_i, B_i]`` and ``c = f_i`` this is the set of
        ``(x, u)`` mapped into the polytope by ``x+ = A_i x + B_i u + f_i``.
        """
        Mm = np.asarray(M, dtype=np.float64)
        if Mm.ndim != 2 or Mm.shape[0] != self.dim:
            raise ValueError(f"M must have shape ({self.dim}, k), got {Mm.shape}")
        b = self.b.copy() if c is None else self.b - self.A @ np.asarray(c, dtype=np.float64)
        return Polytope._trusted(self.A @ Mm, b)

    def shrink_by_box(self, half_widths: ArrayLike) -> Polytope:
        """Pontryagin difference ``P ⊖ {d : |d_j| <= w_j}`` = ``{x : x + B ⊆ P}``.

        Exact for any H-representation: ``b_i - sum_j |a_ij| w_j``.
        """
        w = np.asarray(half_widths, dtype=np.float64).ravel()
        if w.shape != (self.dim,) or np.any(w < 0):
            raise ValueError("half_widths must be non-negative with shape (n,)")
        return Polytope._trusted(self.A, self.b - np.abs(self.A) @ w)

    def product(self, other: Polytope) -> Polytope:
        """Cartesian product ``self x other`` (dimension ``n1 + n2``)."""
        m1, n1 = self.A.shape
        m2, n2 = other.A.shape
        A = np.zeros((m1 + m2, n1 + n2))
        A[:m1, :n1] = self.A
        A[m1:, n1:] = other.A
        return Polytope._trusted(A, np.concatenate([self.b, other.b]))

    def is_subset_of(self, other: Polytope, tol: float = REDUNDANCY_TOL) -> bool:
        """True iff ``self ⊆ other`` up to ``tol`` (every row of ``other`` holds on ``self``
        within ``tol`` distance). Cheap tests first, then one LP per undecided row."""
        self._check_dim(other)
        P, Q = self.normalized(), other.normalized()
        if P.is_canonical_empty or Q.n_rows == 0:
            return True
        centre, radius = P.chebyshev()
        if radius < -FEAS_TOL:
            return True
        if Q.is_canonical_empty or np.any(Q.A @ centre > Q.b + tol):
            return False
        undecided = np.ones(Q.n_rows, dtype=bool)
        if "bbox" in P._cache:
            bmin, bmax = box_support(Q.A, *P.bounding_box())
            if np.any(bmin > Q.b + tol):
                return False
            undecided &= bmax > Q.b
        if P.n_rows == 0:
            return not np.any(undecided)
        solver = ReusableLP(P.A, P.b)
        for i in np.flatnonzero(undecided):
            res = solver.solve(-Q.A[i])
            if res.status is LPStatus.UNBOUNDED:
                return False
            if res.status is not LPStatus.OPTIMAL:
                raise GeometryError(f"containment LP failed with status {res.status}")
            if -res.value > Q.b[i] + tol:
                return False
        return True

    def intersects(self, other: Polytope, min_radius: float = EMPTY_RADIUS_TOL) -> bool:
        """True iff the intersection contains a ball of radius ``> min_radius``."""
        self._check_dim(other)
        if "bbox" in self._cache and "bbox" in other._cache:
            lo1, hi1 = self.bounding_box()
            lo2, hi2 = other.bounding_box()
            if np.any(np.maximum(lo1, lo2) > np.minimum(hi1, hi2) - 2 * min_radius):
                return False
        return self.intersect(other).is_full_dimensional(min_radius)

    # ------------------------------------------------------------------ elimination
    def project_out(self, k: int, remove_redundant: bool = True) -> Polytope:
        """Exact projection eliminating coordinate ``k`` (Fourier-Motzkin, one variable).

        Every row with positive coefficient of ``x_k`` is combined with every row with a
        negative one; rows not involving ``x_k`` (``|a_ik| <= ELIM_ZERO_COEF`` after
        normalisation) are kept. The result is normalised and, if ``remove_redundant``,
        made minimal with LPs (the input is then made minimal first, too).
        """
        n = self.dim
        if not 0 <= k < n:
            raise ValueError(f"coordinate {k} out of range for dimension {n}")
        P = self.minimal() if remove_redundant else self.normalized()
        if P.is_canonical_empty:
            return Polytope.empty(n - 1)
        col = P.A[:, k]
        rest = np.delete(P.A, k, axis=1)
        pos = col > ELIM_ZERO_COEF
        neg = col < -ELIM_ZERO_COEF
        zero = ~(pos | neg)
        ap, an = col[pos], -col[neg]
        # |a_jk| * row_i + a_ik * row_j for i in pos, j in neg, scaled by the input size
        scale = an[None, :] + ap[:, None]
        A_comb = an[None, :, None] * rest[pos][:, None, :] + ap[:, None, None] * rest[neg][None]
        b_comb = an[None, :] * P.b[pos][:, None] + ap[:, None] * P.b[neg][None, :]
        A_comb /= scale[:, :, None]
        b_comb /= scale
        A_new = np.vstack([rest[zero], A_comb.reshape(-1, n - 1)])
        b_new = np.concatenate([P.b[zero], b_comb.ravel()])
        result = Polytope._trusted(A_new, b_new).normalized()
        if not remove_redundant:
            return result
        if not result.is_canonical_empty:
            # the bounding box of a projection is the projected box: 2n LPs on the small
            # input instead of 2(n-1) LPs on the large FM system (used to prefilter rows)
            lo, hi = P.bounding_box()
            result._cache["bbox"] = (np.delete(lo, k), np.delete(hi, k))
        return result.minimal()

    def eliminate_last(self, remove_redundant: bool = True) -> Polytope:
        """Projection onto the first n-1 coordinates (see :meth:`project_out`)."""
        return self.project_out(self.dim - 1, remove_redundant)

    def interval(self, X: ArrayLike, tol: float = FEAS_TOL) -> tuple[FloatArray, FloatArray]:
        """Feasible range of the last coordinate ``u`` for given ``x`` (vectorised).

        For a polytope in ``(x, u)`` with scalar ``u`` and ``X`` of shape (k, n-1),
        returns ``(lo, hi)`` of shape (k,) with ``{u : (x, u) in P} = [lo, hi]``;
        ``lo > hi`` means empty. Rows not involving ``u`` (see ``ELIM_ZERO_COEF``) are
        checked with slack ``tol``; a violation gives ``lo = +inf, hi = -inf``.
        """
        P = self.normalized()
        Xa = np.asarray(X, dtype=np.float64).reshape(-1, self.dim - 1)
        k = Xa.shape[0]
        lo = np.full(k, -np.inf)
        hi = np.full(k, np.inf)
        if P.n_rows == 0:
            return lo, hi
        au = P.A[:, -1]
        R = P.b[None, :] - Xa @ P.A[:, :-1].T
        pos = au > ELIM_ZERO_COEF
        neg = au < -ELIM_ZERO_COEF
        zero = ~(pos | neg)
        if np.any(pos):
            hi = np.min(R[:, pos] / au[pos], axis=1)
        if np.any(neg):
            lo = np.max(R[:, neg] / au[neg], axis=1)
        if np.any(zero):
            bad = np.any(R[:, zero] < -tol, axis=1)
            lo[bad] = np.inf
            hi[bad] = -np.inf
        return lo, hi

    # ------------------------------------------------------------------ sampling
    def sample_hit_and_run(
        self,
        n_samples: int,
        rng: np.random.Generator,
        *,
        burn_in: int = 100,
        thin: int = 3,
        n_chains: int = 32,
    ) -> FloatArray:
        """Approximately uniform samples by hit-and-run (random directions).

        ``n_chains`` chains start at the Chebyshev centre and advance in lock-step
        (vectorised); after ``burn_in`` steps every ``thin``-th state is recorded.
        Requires a bounded, full-dimensional polytope (``ValueError`` otherwise).
        """
        P = self.normalized()
        centre, radius = self.chebyshev()
        if not radius > EMPTY_RADIUS_TOL:
            raise ValueError("hit-and-run needs a full-dimensional polytope")
        n = self.dim
        chains = max(1, min(n_chains, n_samples))
        per_chain = -(-n_samples // chains)
        X = np.tile(centre, (chains, 1))
        slack = np.tile(P.b - P.A @ centre, (chains, 1))
        out = np.empty((per_chain, chains, n))
        for step in range(burn_in + per_chain * thin):
            D = rng.standard_normal((chains, n))
            D /= np.linalg.norm(D, axis=1, keepdims=True)
            AD = D @ P.A.T
            with np.errstate(divide="ignore", invalid="ignore"):
                ratio = np.maximum(slack, 0.0) / AD
            t_hi = np.min(np.where(AD > 0, ratio, np.inf), axis=1)
            t_lo = np.max(np.where(AD < 0, ratio, -np.inf), axis=1)
            if not (np.all(np.isfinite(t_hi)) and np.all(np.isfinite(t_lo))):
                raise ValueError("hit-and-run needs a bounded polytope")
            t = rng.uniform(t_lo, t_hi)
            X += t[:, None] * D
            slack -= t[:, None] * AD
            done = step - burn_in + 1
            if done > 0 and done % thin == 0:
                out[done // thin - 1] = X
        return out.reshape(-1, n)[:n_samples]


def intersect_all(polys: Sequence[Polytope]) -> Polytope:
    """Intersection of several polytopes of equal dimension."""
    if not polys:
        raise ValueError("need at least one polytope")
    n = polys[0].dim
    if any(p.dim != n for p in polys):
        raise ValueError("dimension mismatch")
    return Polytope._trusted(np.vstack([p.A for p in polys]), np.concatenate([p.b for p in polys]))
