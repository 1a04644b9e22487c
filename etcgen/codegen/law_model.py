"""Bit-exact Python model of the generated C law (templates/etc_law.c.j2), vectorised in numpy.

Fixed point: the same int32 quantisation and int64 sums (numpy int64 never overflows here: the
accumulation bound is checked at emit time), floor / ceil shifts (numpy's >> of a signed integer
is the floor), the same integer interval, zero and width rules. Float32: the same float32
operations in the same order (numpy float32 arithmetic rounds every operation to float32, as the
C code compiled with -ffp-contract=off and FLT_EVAL_METHOD 0 does). The C code's early exits
(a failed state row, an interval that became empty) do not change any result and are not modelled.

``LawModel(tables)(X_si)`` returns a :class:`etcgen.synthesis.law.LawResult` like the reference
law: du (V, the float32 value), level (or ETC_OUTSIDE / ETC_BAD_INPUT) and region (-1 if none).
``full_scan=True`` ignores the trees (every polytope of a level is a candidate), for checking
that the index does not change the law.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from etcgen.codegen.law_index import TreeSet, box_code
from etcgen.codegen.law_tables import (
    ETC_BAD_INPUT,
    ETC_OUTSIDE,
    KIND_LOWER,
    KIND_STATE,
    KIND_UPPER,
    LawTables,
)
from etcgen.synthesis.augmented import I_R, I_TH
from etcgen.synthesis.law import LawResult

IntArray = NDArray[np.int64]
#: States x stacked rows evaluated at once (memory ~ 8 bytes each).
BLOCK = 2_000_000


@dataclass(frozen=True)
class _Stack:
    """The rows of a set's polytopes, stacked: hyperplane, kind, start of each polytope."""

    hp: IntArray
    kind: IntArray
    starts: IntArray
    box: NDArray[np.int64]  # (items, 6, 2)
    member: NDArray[np.bool_]  # (leaves, items)


class LawModel:
    """The C law of ``tables`` in numpy."""

    def __init__(self, tables: LawTables, full_scan: bool = False) -> None:
        self.t = tables
        self.full_scan = full_scan
        self.fixed = tables.fixed is not None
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
        sizes = [p.size for p in parts]
        starts = np.r_[0, np.cumsum(sizes)[:-1]].astype(np.int64) if sizes else hp[:0]
        member = g.members() if g.items.size else np.zeros((g.n_leaves, 0), dtype=bool)
        box = boxes[g.items].astype(np.int64) if g.items.size else np.zeros((0, 6, 2), np.int64)
        return _Stack(hp.astype(np.int64), kind.astype(np.int64), starts, box, member)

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

    def _bounds(self, st: _Stack, V: NDArray[Any]) -> tuple[NDArray[np.bool_], ...]:
        """(state rows hold, lo, hi) per (state, polytope)."""
        kind = st.kind[None, :]
        bad = np.logical_or.reduceat((kind == KIND_STATE) & (V < 0), st.starts, axis=1)
        if self.fixed:
            f = self.t.fixed
            assert f is not None
            sh = f.sh[st.hp][None, :]
            top = np.int64(self.t.du_max_q)
            up = np.where(kind == KIND_UPPER, V >> sh, top)
            dn = np.where(kind == KIND_LOWER, -((-V) >> sh), -top)
            hi = np.minimum(np.minimum.reduceat(up, st.starts, axis=1), top)
            lo = np.maximum(np.maximum.reduceat(dn, st.starts, axis=1), -top)
        else:
            top32 = np.float32(self.t.du_max_f)
            up = np.where(kind == KIND_UPPER, V, top32).astype(np.float32)
            dn = np.where(kind == KIND_LOWER, V, -top32).astype(np.float32)
            hi = np.minimum(np.minimum.reduceat(up, st.starts, axis=1), top32)
            lo = np.maximum(np.maximum.reduceat(dn, st.starts, axis=1), -top32)
        return ~bad, lo, hi

    def _candidates(self, s: int, st: _Stack, P: IntArray) -> NDArray[np.bool_]:
        """(states, items): in the state's leaf (all if full_scan) and inside the item's box."""
        g = self.t.index.sets[s]
        if self.full_scan:
            cand = np.ones((P.shape[0], g.items.size), dtype=bool)
        else:
            cand = st.member[g.leaf_of(P)]
        code = box_code(P)[:, self.t.index.box_perm][:, None, :]
        inside = np.all((code >= st.box[None, :, :, 0]) & (code <= st.box[None, :, :, 1]), axis=2)
        return cand & inside

    # ---- sets -------------------------------------------------------------------------------
    def _chunks(self, n: int, rows: int) -> list[slice]:
        step = max(1, BLOCK // max(1, rows))
        return [slice(i, min(n, i + step)) for i in range(0, n, step)]

    def _in_xi(self, Q: IntArray, P: IntArray, X32: NDArray[np.float32]) -> NDArray[np.bool_]:
        st = self._stacks[0]
        out = np.zeros(Q.shape[0], dtype=bool)
        if st.hp.size == 0:
            return out
        for sl in self._chunks(Q.shape[0], st.hp.size):
            ok, _, _ = self._bounds(st, self._values(st.hp, Q[sl], X32[sl]))
            out[sl] = np.any(ok & self._candidates(0, st, P[sl]), axis=1)
        return out

    def _best(
        self, s: int, Q: IntArray, P: IntArray, X32: NDArray[np.float32], zero_rule: bool
    ) -> tuple[IntArray, NDArray[Any]]:
        """(region or -1, du in quanta (fixed) or volts (float32)) of set s per state."""
        st = self._stacks[s]
        g = self.t.index.sets[s]
        region = np.full(Q.shape[0], -1, dtype=np.int64)
        du: NDArray[Any] = np.zeros(Q.shape[0], dtype=np.int64 if self.fixed else np.float32)
        if st.hp.size == 0:
            return region, du
        for sl in self._chunks(Q.shape[0], st.hp.size):
            ok, lo, hi = self._bounds(st, self._values(st.hp, Q[sl], X32[sl]))
            valid = ok & (lo <= hi) & self._candidates(s, st, P[sl])
            score, mid = self._score(lo, hi, valid, zero_rule)
            c = np.argmax(score, axis=1)  # the first maximum: ties to the earlier region
            rows = np.arange(c.size)
            found = valid[rows, c]
            region[sl] = np.where(found, g.items[c], -1)
            du[sl] = np.where(found, mid[rows, c], 0)
        return region, du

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

    # ---- the law ----------------------------------------------------------------------------
    def __call__(self, X_si: NDArray[Any]) -> LawResult:
        X = np.atleast_2d(np.asarray(X_si, dtype=np.float64))
        n = X.shape[0]
        good, X32, Q = self.t.quant.quantize(X)
        P = np.column_stack([Q, Q[:, I_R] - Q[:, I_TH]])
        level = np.where(good, ETC_OUTSIDE, ETC_BAD_INPUT).astype(np.intp)
        region = np.full(n, -1, dtype=np.intp)
        du_raw: NDArray[Any] = np.zeros(n, dtype=np.int64 if self.fixed else np.float32)
        X32g = np.where(good[:, None], X32, np.float32(0)).astype(np.float32)
        todo = np.flatnonzero(good)
        todo = todo[self._in_xi(Q[todo], P[todo], X32g[todo])]
        for z in range(0, self.t.levels + 1):
            if z > 0:
                todo = np.flatnonzero(good & (level == ETC_OUTSIDE))
            if todo.size == 0:
                continue
            r, d = self._best(z + 1, Q[todo], P[todo], X32g[todo], zero_rule=z == 0)
            hit = r >= 0
            level[todo[hit]], region[todo[hit]], du_raw[todo[hit]] = z, r[hit], d[hit]
        if self.fixed:
            q = np.float32(np.ldexp(1.0, -self.t.du_exp))
            du = (du_raw.astype(np.float32) * q).astype(np.float32)
        else:
            du = du_raw.astype(np.float32)
        return LawResult(du.astype(np.float64), level, region)
