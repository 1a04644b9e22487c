"""Bit-exact Python model of the generated C law (templates/etc_law.c.j2), vectorised in numpy.

Fixed point: the same int32 quantisation and int64 sums (numpy int64 never overflows here: the
accumulation bound is checked at emit time), floor / ceil shifts (numpy's >> of a signed integer
is the floor), the same integer interval, zero and width rules. Float32: the same float32
operations in the same order (numpy float32 arithmetic rounds every operation to float32, as the
C code compiled with -ffp-contract=off and FLT_EVAL_METHOD 0 does).

The search is modelled operation by operation (``LawModel.search``): the one descent of the
shared tree (in the X^I search), per set its leaf's list, per listed candidate the box test up
to its first coordinate outside, then the rows up to the C code's early exit (a failed state
row, an interval that became empty). These counts are the law's work, in instructions of the
cost model ``law_index.DEFAULT_COSTS``; with a work budget
(``budget``, the C constant ETC_WORK_BUDGET) the search stops, exactly as the C code does, before
the descent, a set or a candidate whose worst case would exceed it: the level being searched
keeps the best region found so far, none found is ETC_OUTSIDE, and ``truncated`` says so.

``LawModel(tables)(X_si)`` returns a :class:`etcgen.synthesis.law.LawResult` like the reference
law: du (V, the float32 value), level (or ETC_OUTSIDE / ETC_BAD_INPUT) and region (-1 if none).
``full_scan=True`` ignores the trees (every polytope of a level is a candidate) and the budget,
for checking that the index does not change the law.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from etcgen.law.index import (
    DEFAULT_COSTS,
    KIND_LOWER,
    KIND_STATE,
    KIND_UPPER,
    NP,
    OPS,
    LawCosts,
    TreeSet,
    box_code,
    tree_depths,
)

if TYPE_CHECKING:
    from etcgen.law.tables import LawTables
from etcgen.synthesis.augmented import I_R, I_TH
from etcgen.synthesis.law import BAD_INPUT, OUTSIDE, LawResult

IntArray = NDArray[np.int64]
#: States x stacked rows evaluated at once (memory ~ 8 bytes each).
BLOCK = 2_000_000
#: No work budget (the C constant is then UINT32_MAX).
UNLIMITED = 2**32 - 1


def c_budget(work_budget: int) -> int:
    """The budget (C constant ETC_WORK_BUDGET) of a parameter file's
    ``firmware.law_work_budget`` (0: none, UNLIMITED)."""
    return UNLIMITED if work_budget <= 0 else int(work_budget)


@dataclass(frozen=True)
class WorkCosts:
    """Work units (instructions of the cost model) per operation, as the C law counts them,
    and the worst cases it reserves before a set descent and before a candidate's box test."""

    sets: int
    nodes: int
    candidates: int
    coords: int
    box_pass: int
    rows: int  # >= 1
    max_depth: int  # deepest leaf of any set

    @property
    def need_set(self) -> int:
        """The first set's search with the tree's descent at most (the others reuse its leaf)."""
        return self.sets + self.nodes * self.max_depth

    @property
    def need_candidate(self) -> int:
        """A candidate's box test (every coordinate) and its pass; its rows are checked one
        by one against the budget."""
        return self.candidates + NP * self.coords + self.box_pass


@dataclass(frozen=True)
class _Stack:
    """The rows of a set's polytopes, stacked: hyperplane, kind, start of each polytope."""

    hp: IntArray
    kind: IntArray
    starts: IntArray
    sizes: IntArray
    local: IntArray  # position of each stacked row in its polytope
    seg: IntArray  # polytope (position in the set) of each stacked row
    box: NDArray[np.int64]  # (items, 6, 2)
    member: NDArray[np.bool_]  # (leaves, items)


@dataclass
class _SetWalk:
    """Per (state, item) of one set: the C code's operations and results."""

    listed: NDArray[np.bool_]
    coords: IntArray
    box_ok: NDArray[np.bool_]
    rows: IntArray
    ok: NDArray[np.bool_]  # box holds, every row holds and the interval is non-empty
    lo: NDArray[Any]
    hi: NDArray[Any]
    nodes: IntArray  # per state


@dataclass
class LawSearch:
    """The law's result with the work of its search per state."""

    result: LawResult
    counts: dict[str, IntArray]  # per ``OPS``
    work: IntArray  # work units spent (the C code's etc_law_work())
    truncated: NDArray[np.bool_]  # the budget stopped the search (etc_law_truncated())
    set_end: IntArray  # (states, sets): work when the search of each set ended (-1: not searched)


class LawModel:
    """The C law of ``tables`` in numpy, with the work budget ``budget`` (None: unlimited)."""

    def __init__(
        self, tables: LawTables, full_scan: bool = False, budget: int | None = None
    ) -> None:
        self.t = tables
        self.full_scan = full_scan
        self.fixed = tables.fixed is not None
        self.budget = UNLIMITED if budget is None or full_scan else int(budget)
        self.costs = work_costs(tables)
        self._stacks = [self._stack(0, g) for g in tables.index.sets[:1]]
        self._stacks += [self._stack(1, g) for g in tables.index.sets[1:]]

    def _stack(self, what: int, g: TreeSet) -> _Stack:
        s, ix = self.t.store, self.t.index
        boxes = ix.xi_box if what == 0 else ix.region_box
        parts = [s.polytope_refs(what == 0, k) for k in g.items.tolist()]
        if any(p.size == 0 for p in parts):
            raise ValueError("a polytope without rows")  # pragma: no cover
        hp = np.concatenate(parts) if parts else np.zeros(0, dtype=np.int64)
        kind = self.t.forms.kind[hp]
        sizes = np.array([p.size for p in parts], dtype=np.int64)
        starts = np.r_[0, np.cumsum(sizes)[:-1]].astype(np.int64) if sizes.size else hp[:0]
        seg = np.repeat(np.arange(sizes.size), sizes).astype(np.int64)
        local = np.arange(hp.size, dtype=np.int64) - starts[seg] if hp.size else hp[:0]
        member = g.members() if g.items.size else np.zeros((g.n_leaves, 0), dtype=bool)
        box = boxes[g.items].astype(np.int64) if g.items.size else np.zeros((0, 6, 2), np.int64)
        return _Stack(
            hp.astype(np.int64), kind.astype(np.int64), starts, sizes, local, seg, box, member
        )

    # ---- rows -------------------------------------------------------------------------------
    def _values(self, hp: IntArray, Q: IntArray, X32: NDArray[np.float32]) -> NDArray[Any]:
        """Row values (states, rows): V (int64, fixed) or beta (float32)."""
        if self.fixed:
            f = self.t.fixed
            assert f is not None
            W, C, k = f.W[hp], f.C[hp], f.k[hp]
            V = (C * (np.int64(1) << k))[None, :] + np.zeros((Q.shape[0], 1), dtype=np.int64)
            for j in range(W.shape[1]):
                V = V + Q[:, j : j + 1] * W[None, :, j]
            return V
        fl = self.t.floats
        assert fl is not None
        h, c = fl.h[hp], fl.c[hp]
        B = np.broadcast_to(c[None, :], (X32.shape[0], c.size)).astype(np.float32)
        for j in range(h.shape[1]):
            B = (B + h[None, :, j] * X32[:, j : j + 1]).astype(np.float32)
        return B

    def _row_bounds(self, st: _Stack, V: NDArray[Any]) -> tuple[IntArray, IntArray]:
        """(upper, lower) du bound of every row as an ordered int64 key (state rows: the du
        box), clipped to one beyond the box: the running min / max and their comparison are
        the C code's."""
        kind = st.kind[None, :]
        if self.fixed:
            f = self.t.fixed
            assert f is not None
            top = np.int64(self.t.du_max_q)
            sh = f.sh[st.hp][None, :]
            up = np.where(kind == KIND_UPPER, np.clip(V >> sh, -top - 1, top), top)
            dn = np.where(kind == KIND_LOWER, np.clip(-((-V) >> sh), -top, top + 1), -top)
            return up.astype(np.int64), dn.astype(np.int64)
        top32 = np.float32(self.t.du_max_f)
        up32 = np.where(kind == KIND_UPPER, np.minimum(V, top32), top32).astype(np.float32)
        dn32 = np.where(kind == KIND_LOWER, np.maximum(V, -top32), -top32).astype(np.float32)
        return _f32_key(up32), _f32_key(dn32)

    def _rows(
        self, st: _Stack, V: NDArray[Any], xi: bool
    ) -> tuple[IntArray, NDArray[np.bool_], NDArray[Any], NDArray[Any]]:
        """Per (state, polytope): rows evaluated up to the early exit, all held (and the
        interval non-empty), and the interval [lo, hi] (du quanta or volts)."""
        n = V.shape[0]
        exit_ = (st.kind[None, :] == KIND_STATE) & (V < 0)
        lo: NDArray[Any] = np.zeros((n, st.sizes.size))
        hi: NDArray[Any] = np.zeros((n, st.sizes.size))
        if not xi:
            up, dn = self._row_bounds(st, V)
            off = st.seg[None, :] << 34  # each polytope's running bounds start afresh
            U = np.minimum.accumulate(up - off, axis=1) + off
            L = np.maximum.accumulate(dn + off, axis=1) - off
            exit_ |= L > U
            last = st.starts + st.sizes - 1
            lo, hi = self._from_key(L[:, last]), self._from_key(U[:, last])
        pos = np.where(exit_, st.local[None, :], np.int64(2**40))
        first = np.minimum.reduceat(pos, st.starts, axis=1)
        ok = first >= st.sizes[None, :]
        return np.where(ok, st.sizes[None, :], first + 1), ok, lo, hi

    def _from_key(self, K: IntArray) -> NDArray[Any]:
        if self.fixed:
            return K
        return _key_f32(K)

    def _walk(self, s: int, Q: IntArray, P: IntArray, X32: NDArray[np.float32]) -> _SetWalk:
        st, g = self._stacks[s], self.t.index.sets[s]
        n, m = Q.shape[0], g.items.size
        if self.full_scan:
            listed = np.ones((n, m), dtype=bool)
        else:
            listed = st.member[g.leaf_of(P)] if m else np.zeros((n, 0), dtype=bool)
        code = box_code(P)[:, self.t.index.box_perm][:, None, :]
        inside = (code >= st.box[None, :, :, 0]) & (code <= st.box[None, :, :, 1])
        box_ok: NDArray[np.bool_] = np.asarray(inside.all(axis=2))
        coords = np.where(box_ok, inside.shape[2], np.argmin(inside, axis=2) + 1)
        rows = np.zeros((n, m), dtype=np.int64)
        ok = np.zeros((n, m), dtype=bool)
        lo: NDArray[Any] = np.zeros((n, m), dtype=np.int64 if self.fixed else np.float32)
        hi = lo.copy()
        if st.hp.size:
            for sl in self._chunks(n, st.hp.size):
                r, o, a, b = self._rows(st, self._values(st.hp, Q[sl], X32[sl]), s == 0)
                rows[sl], ok[sl], lo[sl], hi[sl] = r, o, a, b
        # one shared tree: the call descends it once, in the X^I search that every good input
        # makes first; the other sets reuse its leaf
        nodes = _depth(g, P) if s == 0 else np.zeros(n, dtype=np.int64)
        return _SetWalk(listed, coords, box_ok, rows, ok & box_ok, lo, hi, nodes)

    def _chunks(self, n: int, rows: int) -> list[slice]:
        step = max(1, BLOCK // max(1, rows))
        return [slice(i, min(n, i + step)) for i in range(0, n, step)]

    def _score(
        self, lo: NDArray[Any], hi: NDArray[Any], valid: NDArray[np.bool_], zr: bool
    ) -> tuple[NDArray[Any], NDArray[Any]]:
        t = self.t
        if self.fixed:
            w = hi - lo
            zero = valid & zr
            zero &= (t.zero_den * lo + t.zero_num * w <= 0) & (
                t.zero_den * hi - t.zero_num * w >= 0
            )
            score = np.where(valid, w + np.where(zero, t.bonus_q, 0), -1)
            mid = np.where(zero, 0, (lo + hi) >> 1)
            return score, mid
        w32 = (hi - lo).astype(np.float32)
        q = (t.zero_frac_f * w32).astype(np.float32)
        zero = valid & zr & ((lo + q).astype(np.float32) <= 0) & ((hi - q).astype(np.float32) >= 0)
        sc = np.where(zero, (w32 + t.bonus_f).astype(np.float32), w32)
        score32 = np.where(valid, sc, np.float32(-np.inf)).astype(np.float32)
        mid32 = np.where(zero, np.float32(0), (np.float32(0.5) * (lo + hi)).astype(np.float32))
        return score32, mid32.astype(np.float32)

    # ---- the search -------------------------------------------------------------------------
    def _budget_walk(
        self, w: _SetWalk, work: IntArray, xi: bool
    ) -> tuple[NDArray[np.bool_], dict[str, IntArray], NDArray[np.bool_], NDArray[np.bool_]]:
        """One set for the states of the walk ``w`` whose work so far is ``work`` (updated in
        place), with the C code's budget checks: the descent's worst case before it, each
        candidate's box test and pass before it, each row before it. Returns (evaluated to the
        end, the operations per (state, item), descended, truncated). ``xi``: the X^I search,
        which stops at the first polytope that holds."""
        c, b = self.costs, self.budget
        m = w.listed.shape[1]
        cut_set = work + (c.need_set if xi else c.sets) > b
        go = ~cut_set
        work += np.where(go, c.sets + c.nodes * w.nodes, 0)
        listed = w.listed & go[:, None]
        box_cost = c.candidates + c.coords * w.coords
        cost = np.where(listed, box_cost + np.where(w.box_ok, c.box_pass + c.rows * w.rows, 0), 0)
        before = work[:, None] + np.cumsum(cost, axis=1) - cost
        no_box = listed & (before + c.need_candidate > b)
        no_rows = listed & w.box_ok & ~no_box & (before + cost > b)
        viol = no_box | no_rows
        idx = np.arange(m)[None, :]
        cut = viol.any(axis=1)
        stop = np.where(cut, np.argmax(viol, axis=1), m)
        if xi:
            hit = listed & w.ok & (idx < stop[:, None])
            has = hit.any(axis=1)
            stop = np.where(has, np.argmax(hit, axis=1) + 1, stop)
            cut &= ~has
        done = listed & (idx < stop[:, None])
        # the candidate the rows' budget stopped: its box, its pass, the rows it could afford
        part = no_rows & (idx == stop[:, None]) & cut[:, None]
        afford = (b - (before + box_cost + c.box_pass)) // c.rows
        ops = {
            "candidates": (done | part).astype(np.int64),
            "coords": np.where(done | part, w.coords, 0),
            "box_pass": ((done & w.box_ok) | part).astype(np.int64),
            "rows": np.where(done & w.box_ok, w.rows, np.where(part, afford, 0)),
        }
        work += np.where(done, cost, 0).sum(axis=1)
        work += np.where(part, box_cost + c.box_pass + c.rows * afford, 0).sum(axis=1)
        return done, ops, go, cut | cut_set

    def search(self, X_si: NDArray[Any]) -> LawSearch:
        """The law at SI states with the work of its search (see the module docstring)."""
        X = np.atleast_2d(np.asarray(X_si, dtype=np.float64))
        n = X.shape[0]
        good, X32, Q = self.t.quant.quantize(X)
        P = np.column_stack([Q, Q[:, I_R] - Q[:, I_TH]])
        X32g = np.where(good[:, None], X32, np.float32(0)).astype(np.float32)
        level = np.where(good, OUTSIDE, BAD_INPUT).astype(np.intp)
        region = np.full(n, -1, dtype=np.intp)
        du_raw: NDArray[Any] = np.zeros(n, dtype=np.int64 if self.fixed else np.float32)
        counts = {op: np.zeros(n, dtype=np.int64) for op in OPS}
        work = np.zeros(n, dtype=np.int64)
        cut = np.zeros(n, dtype=bool)
        in_xi = np.zeros(n, dtype=bool)
        set_end = np.full((n, len(self.t.index.sets)), -1, dtype=np.int64)
        for s, g in enumerate(self.t.index.sets):
            searched = good & (level == OUTSIDE) & ~cut
            if s == 1:
                searched &= in_xi  # level 0 only inside X^I
            idx = np.flatnonzero(searched)
            if idx.size == 0:
                continue
            w = self._walk(s, Q[idx], P[idx], X32g[idx])
            spent = work[idx]
            ev, ops, go, c = self._budget_walk(w, spent, xi=s == 0)
            work[idx] = spent
            set_end[idx, s] = spent
            counts["sets"][idx] += go
            counts["nodes"][idx] += np.where(go, w.nodes, 0)
            for op, v in ops.items():
                counts[op][idx] += v.sum(axis=1)
            cut[idx] |= c
            valid = ev & w.ok
            if s == 0:
                in_xi[idx] = valid.any(axis=1)
                continue
            score, mid = self._score(w.lo, w.hi, valid, zr=s == 1)
            k = np.argmax(score, axis=1)  # the first maximum: ties to the earlier region
            at = np.arange(idx.size)
            hit = valid[at, k]
            level[idx[hit]] = s - 1
            region[idx[hit]] = g.items[k[hit]]
            du_raw[idx[hit]] = mid[at, k][hit]
        if self.fixed:
            q = np.float32(np.ldexp(1.0, -self.t.du_exp))
            du = (du_raw.astype(np.float32) * q).astype(np.float32)
        else:
            du = du_raw.astype(np.float32)
        result = LawResult(du.astype(np.float64), level, region)
        return LawSearch(result, counts, work, cut, set_end)

    def __call__(self, X_si: NDArray[Any]) -> LawResult:
        return self.search(X_si).result


def work_costs(t: LawTables, costs: LawCosts | None = None) -> WorkCosts:
    """The work units the C law counts per operation (``costs``, default ``DEFAULT_COSTS``)
    and the deepest leaf of any set (the descent it reserves)."""
    c = DEFAULT_COSTS if costs is None else costs
    if c.rows < 1:
        raise ValueError("law costs: a row must cost at least one work unit")
    depth = max((int(tree_depths(g).max(initial=0)) for g in t.index.sets), default=0)
    return WorkCosts(c.sets, c.nodes, c.candidates, c.coords, c.box_pass, c.rows, depth)


def _depth(g: TreeSet, P: IntArray) -> IntArray:
    """Tree nodes the C code visits per state (its descent to the leaf)."""
    node = np.full(P.shape[0], g.root, dtype=np.int64)
    depth = np.zeros(P.shape[0], dtype=np.int64)
    while True:
        inner = np.flatnonzero(node >= 0)
        if inner.size == 0:
            return depth
        n = node[inner]
        right = P[inner, g.axis[n]] >= g.thr[n]
        node[inner] = g.child[n, right.astype(np.int64)]
        depth[inner] += 1


def _f32_key(v: NDArray[np.float32]) -> IntArray:
    """An int64 key of float32 values with the same order (-0 and +0 equal)."""
    bits = np.ascontiguousarray(v, dtype=np.float32).view(np.int32).astype(np.int64)
    return np.where(bits >= 0, bits, -(bits & 0x7FFFFFFF))


def _key_f32(k: IntArray) -> NDArray[np.float32]:
    """The float32 of a ``_f32_key`` key."""
    bits = np.where(k >= 0, k, (-k) | 0x80000000).astype(np.uint32)
    return np.ascontiguousarray(bits).view(np.float32)
