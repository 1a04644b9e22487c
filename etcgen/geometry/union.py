"""Finite unions of H-polytopes, exact covering tests and set differences.

Semantics of "covered". Sets are compared up to *slivers*: a region counts as
uncovered only if it contains a ball of radius ``> tol`` (default
:data:`~etcgen.geometry.tolerances.EMPTY_RADIUS_TOL`), and members thinner than that
are ignored. Lower-dimensional pieces, touching facets and exact tilings are therefore
handled consistently: a square tiled by four squares is covered, and a polytope minus a
polytope that only touches it is unchanged.

Algorithm of :func:`difference` / :func:`covers`: depth-first region splitting. A piece
``R`` (initially ``P``) carries the list of members that may still meet it. The member
``Q = {q_j x <= d_j}`` subtracted next is one containing ``R``'s Chebyshev centre by more
than ``tol`` (its intersection with ``R`` is then certainly fat, no LP needed), else the
member closest to the centre whose intersection with ``R`` is fat (LP); members found to
meet ``R`` in a thin set only are dropped for all of ``R``'s sub-pieces. ``R \\ Q`` is
split into the disjoint pieces ``R ∩ {q_1 x <= d_1, ..., q_{j-1} x <= d_{j-1}, q_j x >= d_j}``;
pieces with Chebyshev radius ``<= tol`` are discarded and their row is then left out of
the later pieces (exact up to that sliver). Pieces met by no remaining member are the
difference.

Cheap tests come first: members some row of which excludes ``P``'s bounding box (or whose
already known bounding box barely overlaps it) are pruned, member rows that hold on the
whole box are dropped (a member left without rows contains ``P``), and for
:func:`covers` a ``tol``-ball outside every member around ``P``'s Chebyshev centre, around
one of a few hit-and-run samples of ``P``, or around the centre of any piece, proves
non-coverage at once.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .lp import LPStatus, ReusableLP
from .polytope import (
    BoolArray,
    FloatArray,
    GeometryError,
    Polytope,
    _chebyshev_arrays,
    box_support,
)
from .tolerances import CHEBYSHEV_RADIUS_CAP, EMPTY_RADIUS_TOL, FEAS_TOL, REDUNDANCY_TOL

#: Number of hit-and-run samples :func:`covers` tries as cheap non-coverage witnesses.
COVERS_WITNESS_SAMPLES = 48
_WITNESS_SEED = 7
#: Work-array size (points x rows) per chunk in PolytopeUnion.contains_points.
_CONTAINS_CHUNK = 1 << 22

__all__ = [
    "PolytopeUnion",
    "boxes_meet",
    "convex_union",
    "covers",
    "difference",
    "envelope",
    "merge_convex_pairs",
    "remove_covered",
]


class PolytopeUnion:
    """An immutable finite union of polytopes of one dimension (possibly no members)."""

    __slots__ = ("_dim", "_has_full", "_members", "_stacked")

    def __init__(self, members: Iterable[Polytope], dim: int | None = None) -> None:
        """Members must share one dimension; ``dim`` is required when there are none."""
        ms = tuple(members)
        if dim is None:
            if not ms:
                raise ValueError("dim is required for an empty union")
            dim = ms[0].dim
        if any(p.dim != dim for p in ms):
            raise ValueError("all members must have the same dimension")
        self._members = ms
        self._dim = int(dim)
        self._stacked: tuple[FloatArray, FloatArray, NDArray[np.intp]] | None = None
        self._has_full = False

    @property
    def members(self) -> tuple[Polytope, ...]:
        """The member polytopes."""
        return self._members

    @property
    def dim(self) -> int:
        """Ambient dimension."""
        return self._dim

    def __len__(self) -> int:
        return len(self._members)

    def __iter__(self) -> Iterator[Polytope]:
        return iter(self._members)

    def __getitem__(self, i: int) -> Polytope:
        return self._members[i]

    def __repr__(self) -> str:
        return f"PolytopeUnion(dim={self._dim}, members={len(self._members)})"

    def stacked(self) -> tuple[FloatArray, FloatArray, NDArray[np.intp]]:
        """All normalised member rows stacked: ``(A, b, owner)`` with ``owner[i]`` the
        member index of row ``i`` (canonical empty members contribute no rows). Cached."""
        if self._stacked is None:
            As, bs, owners = [np.zeros((0, self._dim))], [np.zeros(0)], [np.zeros(0, np.intp)]
            for k, p in enumerate(self._members):
                q = p.normalized()
                if q.is_canonical_empty:
                    continue
                self._has_full |= q.n_rows == 0
                As.append(q.A)
                bs.append(q.b)
                owners.append(np.full(q.n_rows, k, dtype=np.intp))
            self._stacked = (np.vstack(As), np.concatenate(bs), np.concatenate(owners))
        return self._stacked

    def has_full_member(self) -> bool:
        """True if some member is the whole space (no rows)."""
        self.stacked()
        return self._has_full

    def contains_points(self, X: ArrayLike, tol: float = FEAS_TOL) -> BoolArray:
        """Vectorised membership in the union (``X`` of shape (k, n)); a point is inside
        when it is in some member with slack ``tol`` on every normalised row."""
        Xa = np.asarray(X, dtype=np.float64).reshape(-1, self._dim)
        A, b, owner = self.stacked()
        if self._has_full:
            return np.ones(Xa.shape[0], dtype=bool)
        if A.shape[0] == 0:
            return np.zeros(Xa.shape[0], dtype=bool)
        starts = np.flatnonzero(np.r_[True, owner[1:] != owner[:-1]])
        chunk = max(1, _CONTAINS_CHUNK // A.shape[0])
        out = np.empty(Xa.shape[0], dtype=bool)
        for s in range(0, Xa.shape[0], chunk):
            viol = Xa[s : s + chunk] @ A.T - b
            out[s : s + chunk] = np.any(np.maximum.reduceat(viol, starts, axis=1) <= tol, axis=1)
        return out

    def is_empty(self, tol: float = FEAS_TOL) -> bool:
        """True iff every member is empty (see :meth:`Polytope.is_empty`)."""
        return all(p.is_empty(tol) for p in self._members)

    def bounding_box(self) -> tuple[FloatArray, FloatArray]:
        """Smallest box containing every member (``+inf, -inf`` if all are empty)."""
        lo = np.full(self._dim, np.inf)
        hi = np.full(self._dim, -np.inf)
        for p in self._members:
            plo, phi = p.bounding_box()
            lo = np.minimum(lo, plo)
            hi = np.maximum(hi, phi)
        return lo, hi

    def precompute_boxes(self) -> None:
        """Compute (and cache on the members) every member's bounding box (2n LPs each).

        :func:`covers` / :func:`difference` never compute member boxes themselves but use
        them when available to prune without LPs; worth it for unions queried often.
        """
        for p in self._members:
            p.bounding_box()

    def covers(self, P: Polytope, tol: float = EMPTY_RADIUS_TOL) -> bool:
        """Whether ``P`` is contained in this union (see :func:`covers`)."""
        return covers(P, self, tol)


def _as_union(union: PolytopeUnion | Sequence[Polytope], dim: int) -> PolytopeUnion:
    return union if isinstance(union, PolytopeUnion) else PolytopeUnion(union, dim)


def _thin_overlap(
    lo1: FloatArray, hi1: FloatArray, lo2: FloatArray, hi2: FloatArray, tol: float
) -> bool:
    """True if the two boxes overlap in a box with some side ``< 2 tol`` (or not at all)."""
    return bool(np.any(np.maximum(lo1, lo2) > np.minimum(hi1, hi2) - 2.0 * tol))


class _Difference:
    """Region-splitting computation of ``P \\ union`` (see module docstring).

    After construction, ``known`` holds the answer if it was decided by cheap tests.
    With ``for_covers`` the cheap disproofs (centre, ``n_witness`` samples) are enabled;
    they return ``P`` itself as the "uncovered piece".
    Members are handled as stacked row arrays (``all_A``, ``all_b``, ``all_starts``) plus
    per-member views ``qs`` and, where already computed, bounding boxes ``boxes``.
    """

    def __init__(
        self,
        P: Polytope,
        union: PolytopeUnion,
        tol: float,
        for_covers: bool,
        n_witness: int = 0,
        member_mask: BoolArray | None = None,
    ) -> None:
        self.tol = tol
        self.P = P.normalized()
        self.members = union.members
        self.known: list[tuple[FloatArray, FloatArray]] | None = None
        self.qs: list[tuple[FloatArray, FloatArray]] = []
        self.boxes: list[tuple[FloatArray, FloatArray] | None] = []
        self.centre, self.radius = self.P.chebyshev()
        if not self.radius > tol:
            self.known = []  # nothing full-dimensional to cover
            return
        A_all, b_all, owner = union.stacked()
        if member_mask is not None:
            rows = member_mask[owner]
            A_all, b_all, owner = A_all[rows], b_all[rows], owner[rows]
            full = any(
                self.members[i].normalized().n_rows == 0 for i in np.flatnonzero(member_mask)
            )
        else:
            full = union.has_full_member()
        if full:
            self.known = []  # a member is the whole space
            return
        if A_all.shape[0] == 0:
            self.known = [(self.P.A, self.P.b)]
            return
        starts = np.flatnonzero(np.r_[True, owner[1:] != owner[:-1]])
        self._set_members(A_all, b_all, starts, owner[starts])
        if for_covers and np.all(self._violations(self.centre) > tol):
            self.known = [(self.P.A, self.P.b)]  # the centre's tol-ball misses every member
            return
        if for_covers and n_witness > 0 and self._sampled_witness(n_witness):
            self.known = [(self.P.A, self.P.b)]
            return
        self._prune()

    def _set_members(
        self, A: FloatArray, b: FloatArray, starts: NDArray[np.intp], ids: NDArray[np.intp]
    ) -> None:
        """Install stacked rows of the members ``ids`` (groups starting at ``starts``)."""
        self.all_A, self.all_b, self.all_starts, self.ids = A, b, starts, ids
        ends = np.r_[starts[1:], b.size]
        self.qs = [(A[s:e], b[s:e]) for s, e in zip(starts, ends, strict=True)]

    def _prune(self) -> None:
        """Drop members that miss P's bounding box and member rows that hold on all of it.

        A member some row of which excludes the box (within ``tol``), or whose known
        bounding box overlaps P's in a thin box, meets P in a thin set at most; a row that
        holds on the whole box (within ``tol``) cuts off a thin piece at most. A member
        left without rows contains P (up to a sliver). Member boxes are only used when
        already computed (see :meth:`PolytopeUnion.precompute_boxes`).
        """
        tol = self.tol
        A, b, starts = self.all_A, self.all_b, self.all_starts
        lo, hi = self.P.bounding_box()
        bmin, bmax = box_support(A, lo, hi)
        group = np.repeat(np.arange(starts.size), np.diff(np.r_[starts, b.size]))
        misses = np.maximum.reduceat((bmin >= b - tol).astype(np.int8), starts) > 0
        boxes: list[tuple[FloatArray, FloatArray] | None] = [None] * starts.size
        for g in np.flatnonzero(~misses):
            box = boxes[g] = self.members[self.ids[g]].cached_bounding_box()
            if box is not None and _thin_overlap(lo, hi, box[0], box[1], tol):
                misses[g] = True
        selected = (bmax > b + tol) & ~misses[group]
        counts = np.add.reduceat(selected.astype(np.intp), starts)
        if np.any(~misses & (counts == 0)):
            self.known = []  # P's box lies (within tol) inside one member
            return
        if not selected.any():
            self.known = [(self.P.A, self.P.b)]
            return
        alive = counts > 0
        self._set_members(
            A[selected], b[selected], np.r_[0, np.cumsum(counts[alive])[:-1]], self.ids[alive]
        )
        self.boxes = [box for box, a in zip(boxes, alive, strict=True) if a]

    def _sampled_witness(self, n_samples: int) -> bool:
        """Cheap non-coverage proof: a hit-and-run sample of P, deeper than ``tol`` inside
        P, whose ``tol``-ball misses every member (no LP; bounded P only)."""
        try:
            X = self.P.sample_hit_and_run(
                n_samples, np.random.default_rng(_WITNESS_SEED), burn_in=8, thin=2, n_chains=16
            )
        except ValueError:
            return False
        X = X[self.P.contains_points(X, tol=-self.tol)]
        if X.shape[0] == 0:
            return False
        viol = np.maximum.reduceat(X @ self.all_A.T - self.all_b, self.all_starts, axis=1)
        return bool(np.any(np.all(viol > self.tol, axis=1)))

    def _violations(self, c: FloatArray) -> FloatArray:
        """Largest normalised row violation of ``c`` for every member (``> 0``: outside)."""
        return np.maximum.reduceat(self.all_A @ c - self.all_b, self.all_starts)

    def run(self, first_only: bool) -> list[tuple[FloatArray, FloatArray]]:
        """Pieces of the difference (only the first found if ``first_only``).

        Each piece carries the indices of the members that may still meet it. The member
        subtracted next is one containing the piece's Chebyshev centre by more than
        ``tol`` (no LP needed to know that the intersection is fat), else the closest
        member whose intersection with the piece is fat (LP).
        """
        if self.known is not None:
            return self.known
        P, tol = self.P, self.tol
        stack = [(P.A, P.b, self.centre, self.radius, np.arange(len(self.qs)))]
        out: list[tuple[FloatArray, FloatArray]] = []
        while stack:
            A, b, c, r, remaining = stack.pop()
            viol = self._violations(c)[remaining]
            if first_only and np.all(viol > tol):
                return [(A, b)]  # the tol-ball around c lies in the piece, outside all members
            k, remaining = self._choose(A, b, r, viol, remaining)
            if k < 0:
                out.append((A, b))
                if first_only:
                    return out
                continue
            for pa, pb, pc, pr in self._split(A, b, *self.qs[k]):
                if first_only and np.all(self._violations(pc)[remaining] > tol):
                    return [(pa, pb)]
                stack.append((pa, pb, pc, pr, remaining))
        return out

    def _choose(
        self, A: FloatArray, b: FloatArray, r: float, viol: FloatArray, remaining: NDArray[np.intp]
    ) -> tuple[int, NDArray[np.intp]]:
        """Member to subtract from the piece next, and the members left for its pieces.

        Returns ``(-1, ...)`` when no remaining member meets the piece in a fat set.
        Members found not to meet the piece are dropped from ``remaining`` for good.
        """
        tol = self.tol
        if remaining.size == 0:
            return -1, remaining
        best = int(np.argmin(viol))
        if r > tol and -viol[best] > tol:
            return int(remaining[best]), np.delete(remaining, best)
        order = np.argsort(viol, kind="stable")
        for pos, idx in enumerate(order):
            q = int(remaining[idx])
            box = self.boxes[q]
            if box is not None and np.any(box_support(A, box[0], box[1])[0] >= b - tol):
                continue  # a row of the piece separates the member's box: thin at most
            Aq, bq = self.qs[q]
            _, rq = _chebyshev_arrays(np.vstack([A, Aq]), np.concatenate([b, bq]))
            if rq > tol:
                left = np.delete(remaining, order[: pos + 1])
                return int(remaining[idx]), left
        return -1, remaining[:0]

    def _split(
        self, A: FloatArray, b: FloatArray, Aq: FloatArray, bq: FloatArray
    ) -> Iterator[tuple[FloatArray, FloatArray, FloatArray, float]]:
        """Fat pieces of ``R \\ Q`` for ``R = {A x <= b}`` and ``Q = {Aq x <= bq}``,
        generated one at a time (so that callers may stop early).

        The Chebyshev LPs of the pieces share one solver of fixed size: rows of ``Q``
        that enter the later pieces fill pre-allocated slots (``0 <= 1`` while unused).
        """
        m_r, n = A.shape
        m_q = bq.size
        rev = m_r + m_q  # slot of the reversed row q_j x >= d_j
        M = np.zeros((m_r + m_q + 2, n + 1))
        rhs = np.ones(m_r + m_q + 2)
        M[:m_r, :n] = A
        M[:m_r, n] = 1.0
        rhs[:m_r] = b
        M[rev, n] = 1.0
        M[-1, n] = 1.0
        rhs[-1] = CHEBYSHEV_RADIUS_CAP
        cost = np.zeros(n + 1)
        cost[n] = -1.0
        solver: ReusableLP | None = None
        included: list[int] = []
        for j in range(m_q):
            M[rev, :n] = -Aq[j]
            rhs[rev] = -bq[j]
            if solver is None:
                solver = ReusableLP(M, rhs)
                res = solver.solve(cost)
            else:
                res = solver.solve(cost, b=rhs, A=M)
            if res.status is not LPStatus.OPTIMAL or res.x is None:
                raise GeometryError(f"Chebyshev LP of a difference piece failed: {res.status}")
            x = res.x[:n].copy()
            pa = np.vstack([A, Aq[included], -Aq[j : j + 1]])
            pb = np.concatenate([b, bq[included], -bq[j : j + 1]])
            pr = min(float(np.min(pb - pa @ x)), CHEBYSHEV_RADIUS_CAP)
            if pr > self.tol:
                yield pa, pb, x, pr
                included.append(j)
                M[m_r + j, :n] = Aq[j]
                M[m_r + j, n] = 1.0
                rhs[m_r + j] = bq[j]
            # else: the piece is thin/empty, so q_j x <= d_j (essentially) holds on the
            # rest and is left out of the later pieces.


def difference(
    P: Polytope, union: PolytopeUnion | Sequence[Polytope], tol: float = EMPTY_RADIUS_TOL
) -> list[Polytope]:
    """Pieces covering ``P \\ union`` up to slivers of radius ``<= tol``.

    The pieces have pairwise disjoint interiors, each has Chebyshev radius ``> tol``,
    and their rows are normalised (not minimal). An empty list means ``P`` is covered.
    """
    comp = _Difference(P, _as_union(union, P.dim), tol, False)
    return [_piece(A, b) for A, b in comp.run(first_only=False)]


def covers(
    P: Polytope,
    union: PolytopeUnion | Sequence[Polytope],
    tol: float = EMPTY_RADIUS_TOL,
    n_witness: int = COVERS_WITNESS_SAMPLES,
) -> bool:
    """Exact test ``P ⊆ union`` up to slivers: True iff ``difference(P, union)`` is empty.

    Cheap disproofs first: ``n_witness`` hit-and-run samples of ``P`` (deterministic seed)
    are checked for a ``tol``-ball outside every member; during the splitting, an
    uncovered ``tol``-ball around the Chebyshev centre of any piece ends the search.
    """
    comp = _Difference(P, _as_union(union, P.dim), tol, True, n_witness)
    return not comp.run(first_only=True)


def _piece(A: FloatArray, b: FloatArray) -> Polytope:
    p = Polytope._trusted(A, b)
    p._cache["normalized"] = p
    return p


def remove_covered(
    union: PolytopeUnion | Sequence[Polytope], tol: float = EMPTY_RADIUS_TOL
) -> PolytopeUnion:
    """Drop members contained in the union of the other remaining members.

    Members with Chebyshev radius ``<= tol`` are dropped first. The others are examined
    greedily in order of increasing Chebyshev radius (ties: original order); a member is
    dropped if the members kept so far *and* those not yet examined cover it. The
    surviving members keep their original relative order. The union is unchanged up to
    slivers.
    """
    members = list(union)
    dim = union.dim if isinstance(union, PolytopeUnion) else (members[0].dim if members else 0)
    if not members:
        return PolytopeUnion([], dim)
    radii = [p.chebyshev()[1] for p in members]
    alive = [r > tol for r in radii]
    order = sorted((i for i in range(len(members)) if alive[i]), key=lambda i: radii[i])
    full = PolytopeUnion(members, dim)
    mask = np.array(alive, dtype=bool)
    for i in order:
        mask[i] = False
        comp = _Difference(members[i], full, tol, True, COVERS_WITNESS_SAMPLES, mask)
        mask[i] = bool(comp.run(first_only=True))  # keep i unless the others cover it
    return PolytopeUnion([p for p, a in zip(members, mask, strict=True) if a], dim)


def _valid_rows(P: Polytope, Q: Polytope, tol: float) -> BoolArray:
    """Rows of normalised ``P`` that hold (within ``tol``) on all of ``Q``."""
    lo, hi = Q.bounding_box()
    _, bmax = box_support(P.A, lo, hi)
    valid = bmax <= P.b + tol
    c, _ = Q.chebyshev()
    undecided = ~valid & (P.A @ c <= P.b + tol)
    Qn = Q.normalized()
    if undecided.any() and Qn.n_rows > 0:
        solver = ReusableLP(Qn.A, Qn.b)
        for i in np.flatnonzero(undecided):
            res = solver.solve(-P.A[i])
            valid[i] = res.status is LPStatus.OPTIMAL and -res.value <= P.b[i] + tol
    return valid


def envelope(P: Polytope, Q: Polytope, tol: float = REDUNDANCY_TOL) -> Polytope:
    """Envelope of two polytopes: the rows of each that are valid for the other.

    It contains ``P ∪ Q`` and equals it exactly when the union is convex
    (Bemporad, Fukuda & Torrisi, 2001).
    """
    Pn, Qn = P.normalized(), Q.normalized()
    vp = _valid_rows(Pn, Qn, tol)
    vq = _valid_rows(Qn, Pn, tol)
    A = np.vstack([Pn.A[vp], Qn.A[vq]])
    b = np.concatenate([Pn.b[vp], Qn.b[vq]])
    return Polytope._trusted(A, b).normalized()


def boxes_meet(p: Polytope, q: Polytope, tol: float = EMPTY_RADIUS_TOL) -> bool:
    """Whether the bounding boxes of ``p`` and ``q`` overlap (within ``tol``)."""
    lo1, hi1 = p.bounding_box()
    lo2, hi2 = q.bounding_box()
    return bool(np.all(np.maximum(lo1, lo2) <= np.minimum(hi1, hi2) + tol))


def convex_union(p: Polytope, q: Polytope, tol: float = EMPTY_RADIUS_TOL) -> bool:
    """Whether ``p ∪ q`` is convex: its envelope is covered by the pair (exact, LP based)."""
    return covers(envelope(p, q), [p, q], tol)


def merge_convex_pairs(
    union: PolytopeUnion | Sequence[Polytope], tol: float = EMPTY_RADIUS_TOL
) -> PolytopeUnion:
    """Greedily replace pairs whose union is convex by their (minimal) envelope.

    Pairs are scanned in index order; after each merge the merged polytope takes the
    place of the first partner and the scan restarts. Members with Chebyshev radius
    ``<= tol`` are dropped. Quadratic in the number of members: intended for small unions.
    """
    members = [p.normalized() for p in union if p.chebyshev()[1] > tol]
    dim = union.dim if isinstance(union, PolytopeUnion) else (members[0].dim if members else 0)
    merged = True
    while merged:
        merged = False
        for i in range(len(members)):
            for j in range(i + 1, len(members)):
                p, q = members[i], members[j]
                if not boxes_meet(p, q, tol):
                    continue
                env = envelope(p, q)
                if covers(env, [p, q], tol):  # the union is convex (see convex_union)
                    members[i] = env.minimal()
                    del members[j]
                    merged = True
                    break
            if merged:
                break
    return PolytopeUnion(members, dim)
