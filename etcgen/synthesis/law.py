"""Pure-numpy reference of the online law (paper Sec. IV-C, eq. 39) that reads only the artifact.

For a state xbar (SI units + degrees, as the C API ``etc_law``):

1. Bad input: a non-finite component or one outside the artifact's input box gives
   ``BAD_INPUT`` (du = 0).
2. Level 0 (X^I): if xbar lies in X^I, the H_i^0 regions give intervals [a, b] of du;
   du = 0 where an interval holds 0 with ``zero_margin_fraction`` of its width on both sides
   (quiet steady state), else the midpoint of the widest interval.
3. Levels z = 1..N upward (eq. 39): the first level with a non-empty interval; within it the
   midpoint of the widest interval (the most robust against model error); ties go to the
   region first in the artifact's search order.
4. Active dynamics: a choice (region of dynamics i, du) counts only where dynamics i is the
   one the DT model applies at (xbar, du), i.e. no cell of a lower index holds it (closed
   cells share facets; the model gives a shared facet to the lower index). Otherwise the
   next best interval of the level is taken.
5. No interval at any level: ``OUTSIDE`` (du = 0; the fallback law lives in the step function).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from etcgen.geometry.tolerances import ELIM_ZERO_COEF
from etcgen.synthesis.artifact import ControllerArtifact

Array = NDArray[np.float64]
IntArray = NDArray[np.intp]

#: The status codes of the law and the step, here and in the C API (ETC_OUTSIDE, ETC_BAD_INPUT;
#: the generated header takes them from these): no level answers, or the input is not finite
#: or outside the box. A status >= 0 is the level used.
OUTSIDE = -1
BAD_INPUT = -2
#: Points tested per block when checking the cells (memory ~ block x cell rows).
CELL_BLOCK = 256


@dataclass(frozen=True)
class LawResult:
    """du (V), level (>= 0, or OUTSIDE / BAD_INPUT) and region index (-1 if none) per state."""

    du: Array
    level: IntArray
    region: IntArray


class ReferenceLaw:
    """The online law of one artifact, vectorised over states."""

    def __init__(self, art: ControllerArtifact) -> None:
        self.art = art
        a, m = art.arrays, art.meta
        self.scale = art.scale
        self.lo = np.asarray(m["input_box_si"]["lo"], dtype=float)
        self.hi = np.asarray(m["input_box_si"]["hi"], dtype=float)
        rules = m["law"]
        self.interval_tol = float(rules["interval_tol"])
        self.member_tol = float(rules["xi_member_tol"])
        self.cell_tol = float(rules["cell_tol"])
        self.zero_frac = float(rules["zero_margin_fraction"])
        self.zero_bonus = float(rules["zero_bonus"])
        self.levels = a["region_level"].astype(np.intp)
        self.dyn = a["region_dynamics"].astype(np.intp)
        self.n_z = int(self.levels.max(initial=-1)) + 1
        self._by_level = [self._stack(np.flatnonzero(self.levels == z)) for z in range(self.n_z)]
        self._xi = [(P.A, P.b) for P in art.xi_pieces()]
        self._cell_A, self._cell_b = a["cell_A"], a["cell_b"]
        self._cell_ptr = a["cell_ptr"].astype(np.intp)

    # ---- pieces -----------------------------------------------------------------------------
    def _stack(self, ks: IntArray) -> tuple[IntArray, Array, Array, Array, IntArray]:
        """Rows of regions ``ks`` stacked, split by the sign of their du coefficient:
        (ks, G (rows, 5), c = b / |a| or b, kind (+1 upper, -1 lower, 0 state row), starts)."""
        a = self.art.arrays
        ptr = a["region_ptr"]
        parts = [np.arange(ptr[k], ptr[k + 1]) for k in ks]
        idx = np.concatenate(parts).astype(np.intp) if parts else np.zeros(0, dtype=np.intp)
        A, b = a["region_A"][idx], a["region_b"][idx]
        au = A[:, -1]
        kind = np.where(np.abs(au) > ELIM_ZERO_COEF, np.sign(au), 0.0)
        div = np.where(kind != 0, np.abs(au), 1.0)
        starts = np.r_[0, np.cumsum(ptr[ks + 1] - ptr[ks])[:-1]].astype(np.intp)
        return ks, A[:, :-1] / div[:, None], b / div, kind, starts

    def intervals_level(self, z: int, X: Array) -> tuple[IntArray, Array, Array]:
        """(regions of level z, lo, hi) with lo/hi of shape (states, regions); lo > hi: empty.

        Row a du + g x <= b gives du <= (b - g x)/a for a > 0 and du >= (b - g x)/a for a < 0;
        a row without du must hold (else the interval is empty)."""
        ks, G, c, kind, starts = self._by_level[z]
        if ks.size == 0:
            return ks, np.zeros((X.shape[0], 0)), np.zeros((X.shape[0], 0))
        R = c[None, :] - X @ G.T  # (states, rows): (b - g x)/|a|
        hi = np.minimum.reduceat(np.where(kind > 0, R, np.inf), starts, axis=1)
        lo = np.maximum.reduceat(np.where(kind < 0, -R, -np.inf), starts, axis=1)
        viol = np.logical_or.reduceat((kind == 0) & (R < 0.0), starts, axis=1)
        lo[viol], hi[viol] = np.inf, -np.inf
        return ks, lo, hi

    def in_xi(self, X: Array) -> NDArray[np.bool_]:
        """Membership of internal states in X^I (tolerance ``xi_member_tol``)."""
        out = np.zeros(X.shape[0], dtype=bool)
        for A, b in self._xi:
            out |= np.all(X @ A.T <= b + self.member_tol, axis=1)
        return out

    def active_ok(self, X: Array, du: Array, dyn: IntArray) -> NDArray[np.bool_]:
        """True where no cell of index below ``dyn`` holds (X, du) (the model's tie rule)."""
        ok = np.ones(X.shape[0], dtype=bool)
        Y = np.column_stack([X, du])
        for s in range(0, X.shape[0], CELL_BLOCK):
            blk = slice(s, s + CELL_BLOCK)
            V = Y[blk] @ self._cell_A.T - self._cell_b  # violation of every cell row
            worst = np.maximum.reduceat(V, self._cell_ptr[:-1], axis=1)
            inside = worst <= self.cell_tol  # (points, cells)
            first = np.where(inside.any(axis=1), inside.argmax(axis=1), np.iinfo(np.intp).max)
            ok[blk] = first >= dyn[blk]
        return ok

    # ---- the law ----------------------------------------------------------------------------
    def __call__(self, X_si: Array) -> LawResult:
        Xs = np.atleast_2d(np.asarray(X_si, dtype=float))
        n = Xs.shape[0]
        du = np.zeros(n)
        level = np.full(n, OUTSIDE, dtype=np.intp)
        region = np.full(n, -1, dtype=np.intp)
        finite = np.all(np.isfinite(Xs), axis=1)
        good = finite.copy()
        good[finite] = np.all((Xs[finite] >= self.lo) & (Xs[finite] <= self.hi), axis=1)
        level[~good] = BAD_INPUT
        X = np.where(good[:, None], Xs, 0.0) * self.scale
        todo = np.flatnonzero(good & self.in_xi(X))
        self._level(X, 0, todo, du, level, region)
        for z in range(1, self.n_z):
            todo = np.flatnonzero(good & (level == OUTSIDE))
            if todo.size == 0:
                break
            self._level(X, z, todo, du, level, region)
        return LawResult(du, level, region)

    def _level(
        self, X: Array, z: int, todo: IntArray, du: Array, level: IntArray, region: IntArray
    ) -> None:
        """Best consistent interval of level z for the states ``todo`` (in place)."""
        if todo.size == 0:
            return
        Y = X[todo]
        ks, lo, hi = self.intervals_level(z, Y)
        if ks.size == 0:
            return
        ok = lo <= hi + self.interval_tol
        lo = np.where(ok, lo, 0.0)
        hi = np.where(ok, np.maximum(hi, lo), 0.0)
        score = np.where(ok, hi - lo, -np.inf)
        mid = 0.5 * (lo + hi)
        if z == 0:
            q = self.zero_frac * (hi - lo)
            zero = ok & (lo + q <= 0.0) & (0.0 <= hi - q)
            score = score + np.where(zero, self.zero_bonus, 0.0)
            mid = np.where(zero, 0.0, mid)
        rows = np.arange(todo.size)
        pending = rows.copy()
        while pending.size:
            # argmax takes the first maximum: ties go to the earlier region (search order)
            c = np.argmax(score[pending], axis=1)
            feasible = np.isfinite(score[pending, c])
            pending, c = pending[feasible], c[feasible]
            if pending.size == 0:
                break
            m = mid[pending, c]
            ok = self.active_ok(Y[pending], m, self.dyn[ks[c]])
            sel = todo[pending[ok]]
            du[sel], level[sel], region[sel] = m[ok], z, ks[c[ok]]
            score[pending[~ok], c[~ok]] = -np.inf
            pending = pending[~ok]
