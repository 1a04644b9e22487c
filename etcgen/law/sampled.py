"""The law's point location held to a work target: a shared axis tree grown on sampled states,
each leaf's lists chosen so that a complete search of the leaf costs at most the target.

The online law (paper Sec. IV-C) searches, from X^0 upward, the polytopes a state's leaf lists
(``etcgen.law.index``: one tree for every set, a list per set and leaf). Here the lists are not
every polytope meeting the cell but a choice among them: the complete search of a leaf (the
descent, every set's overhead, each listed entry's box test, the rows of the boxes sharing the
cell's heaviest point up to their certified exit: ``index.set_work``) is priced at
``DEFAULT_COSTS`` and held to ``target`` instructions, so the static worst case of a call is at
most the target by construction and no work budget cuts the search. The C code, its bit-exact
model and the table layout are those of the complete lists. A polytope left out of a cell's
lists is not offered there: a state the full law controls at level z gets a higher level or
none (the governor and the fallback act). That loss is measured on held-out states against the
full law (``held_out_loss``), per level; ``etcgen.law.tables.point_location`` ships the
complete lists, and ``benchmarks/bench_index.py --targets`` measures this structure beside them.

Training states (a proof of nothing; they only choose) are hit-and-run samples of every region
and of the X^I pieces, each level weighted equally, and resting and moving states of the closed
loop (``loop_states``) holding ``LOOP_WEIGHT_SHARE`` of the weight. A state's full-law level and
the polytopes that control it come from the artifact's polytopes (``acceptance``). The lists of
a cell are a greedy weighted cover of its states within the cell's work, entries priced additively
(``cell_prices``): the polytope serving the most still-unserved weight per instruction first,
where a polytope serves a state of level z when it controls it and is of level z (an X^I piece
and a level-0 region serve a level-0 state together). The tree is grown best-first: the leaf
whose split (an axis, at a quartile of its states' coordinate) serves the most additional
weight is split, until ``max_leaves``, the flash allowance, or no split serves more. A final
fill adds to each leaf the polytopes controlling most of its weight while the certified bound
(below the additive price where boxes cannot share a point) stays within the target.
"""

from __future__ import annotations

import dataclasses
import heapq
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from etcgen.law.index import (
    DEFAULT_COSTS,
    ENTRY_BYTES,
    NP,
    LawCosts,
    LawIndex,
    PolyRows,
    TreeSet,
    cell_work,
    p_box,
    set_work,
    tree_bytes,
    tree_depths,
)
from etcgen.synthesis.augmented import I_R, I_TH, NXB

if TYPE_CHECKING:
    from etcgen.law.tables import LawTables
    from etcgen.synthesis.artifact import ControllerArtifact

IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

#: Hit-and-run samples per region, and per X^I piece, that train the lists (seeded: the same
#: artifact gives the same index).
TRAIN_PER_REGION = 60
TRAIN_PER_XI_PIECE = 400
TRAIN_SEED = 11
#: Resting states (steps about to start) and states along time-optimal-like moves from rest
#: (``synthesis.levels``): the states the closed loop passes through, which uniform samples of
#: the regions miss; together they hold this share of the training weight.
TRAIN_LOOP_STATES = 20000
LOOP_WEIGHT_SHARE = 0.5
#: Held-out states that measure the chosen lists' loss: per region, per X^I piece, of the closed
#: loop, and the seed.
HOLDOUT_PER_REGION = 8
HOLDOUT_PER_XI_PIECE = 100
HOLDOUT_LOOP_STATES = 4000
HOLDOUT_SEED = 12345
#: A state is controlled by a polytope within this (internal units) of its rows, so that the
#: training sees the tightened fixed-point polytopes' neighbours too.
ACCEPT_TOL = 1e-9
#: Split thresholds tried per axis: these quantiles of the leaf's training states.
SPLIT_QUANTILES = (0.25, 0.5, 0.75)
#: Leaves with fewer training states are not split; the tree is at most this deep.
MIN_SPLIT_STATES = 5
MAX_DEPTH = 30
#: Polytopes left out of a leaf that its final fill tries to add.
FILL_TRIES = 24


@dataclass(frozen=True)
class Training:
    """Sampled states: derived coordinates P (quantised), full-law level, weight, and per
    (state, entry) whether the entry's polytope controls the state. Entries are every polytope
    of every set: set (0 X^I, 1 + z level z), position in the set's items, polytope (C
    numbering: regions, then X^I pieces)."""

    P: IntArray
    level: IntArray
    weight: NDArray[np.float32]
    controls: BoolArray
    entry_set: IntArray
    entry_pos: IntArray
    entry_code: IntArray

    @property
    def entry_level(self) -> IntArray:
        return np.where(self.entry_set == 0, 0, self.entry_set - 1)


def _derived(t: LawTables, X_si: NDArray[Any]) -> tuple[BoolArray, IntArray]:
    good, _, Q = t.quant.quantize(X_si)
    return good, np.column_stack([Q, Q[:, I_R] - Q[:, I_TH]]).astype(np.int64)


def acceptance(
    t: LawTables, art: ControllerArtifact, X_si: NDArray[Any]
) -> tuple[BoolArray, IntArray, IntArray]:
    """(controls, entry set, entry position): whether each polytope of every set (in the index's
    set order) controls each state: its p range holds the state, its state rows hold and its du
    interval is non-empty (the artifact's polytopes, internal units)."""
    _, P = _derived(t, X_si)
    Xi = X_si * art.scale
    ranges = t.index.ranges
    assert ranges is not None
    cols, sets, pos = [], [], []
    for s, g in enumerate(t.index.sets):
        for j, it in enumerate(g.items.tolist()):
            k = it if s else t.regions + it
            r = ranges[k]
            inside = np.all((P >= r[None, :, 0]) & (P <= r[None, :, 1]), axis=1)
            col = np.zeros(P.shape[0], dtype=bool)
            idx = np.flatnonzero(inside)
            if idx.size:
                poly = art.xi_pieces()[it] if s == 0 else art.region(it)
                col[idx] = _controls(poly.A, poly.b, Xi[idx])
            cols.append(col)
            sets.append(s)
            pos.append(j)
    return np.column_stack(cols), np.array(sets, np.int64), np.array(pos, np.int64)


def _controls(A: NDArray[Any], b: NDArray[Any], X: NDArray[Any]) -> BoolArray:
    """States X (internal xbar) in the projection of {A [x; du] <= b} (or of {A x <= b})."""
    if A.shape[1] == NXB:
        return np.all(X @ A.T <= b + ACCEPT_TOL, axis=1)
    a_du = A[:, NXB]
    slack = b[None, :] - X @ A[:, :NXB].T  # a_du du <= slack
    state = np.abs(a_du) < 1e-12
    ok = np.all(slack[:, state] >= -ACCEPT_TOL, axis=1)
    up, dn = a_du > 1e-12, a_du < -1e-12
    hi = np.min(slack[:, up] / a_du[up], axis=1, initial=np.inf)
    lo = np.max(slack[:, dn] / a_du[dn], axis=1, initial=-np.inf)
    return np.asarray(ok & (lo <= hi + ACCEPT_TOL))


def sample_states(
    art: ControllerArtifact, per_region: int, per_xi_piece: int, seed: int
) -> NDArray[np.float64]:
    """Hit-and-run states (SI, float32 values) of every region and of every X^I piece."""
    from etcgen.law.vectors import uniform_states

    rng = np.random.default_rng(seed)
    parts = list(uniform_states(art, per_region, rng).values())
    for piece in art.xi_pieces():
        S = piece.sample_hit_and_run(per_xi_piece, rng, burn_in=20, thin=2, n_chains=4)
        parts.append(S[:, :NXB] / art.scale)
    return np.vstack(parts).astype(np.float32).astype(np.float64)


def loop_states(art: ControllerArtifact, n: int, seed: int) -> NDArray[np.float64]:
    """``n`` resting and moving states (SI, float32 values) of the closed loop, half each."""
    from etcgen.config import stored_params
    from etcgen.synthesis.augmented import AugmentedSystem
    from etcgen.synthesis.levels import REST_OFFSET_DEG, sample_maneuvers, sample_rest

    aug = AugmentedSystem(stored_params(art.meta["params"]))
    rng = np.random.default_rng(seed)
    X = np.vstack(
        [sample_rest(aug, n // 2, REST_OFFSET_DEG, rng), sample_maneuvers(aug, n // 2, rng)]
    )
    return np.asarray(aug.to_si(X), dtype=np.float32).astype(np.float64)


def training(t: LawTables, art: ControllerArtifact) -> Training:
    """The training states of ``t`` (see the module docstring)."""
    U = sample_states(art, TRAIN_PER_REGION, TRAIN_PER_XI_PIECE, TRAIN_SEED)
    L = loop_states(art, TRAIN_LOOP_STATES, TRAIN_SEED)
    X = np.vstack([U, L])
    loop = np.r_[np.zeros(U.shape[0], dtype=bool), np.ones(L.shape[0], dtype=bool)]
    good, P = _derived(t, X)
    X, P, loop = X[good], P[good], loop[good]
    A, es, ep = acceptance(t, art, X)
    level = _full_level(A, es)
    keep = level >= 0
    lv, loop = level[keep], loop[keep]
    weight = np.zeros(lv.size, dtype=np.float64)
    for z in np.unique(lv[~loop]):  # the regions' samples: each level weighted equally
        m = (lv == z) & ~loop
        weight[m] = 1.0 / float(m.sum())
    weight[~loop] *= (1.0 - LOOP_WEIGHT_SHARE) / max(weight[~loop].sum(), 1e-300)
    weight[loop] = LOOP_WEIGHT_SHARE / max(int(loop.sum()), 1)
    weight /= max(weight.sum(), 1e-300)
    return Training(P[keep], lv, weight.astype(np.float32), A[keep], es, ep, _codes(t, es, ep))


def _full_level(A: BoolArray, es: IntArray) -> IntArray:
    """The full law's level per state (-1: none): 0 where an X^I piece and a level-0 region
    control it, else the lowest level of a region that does."""
    in_xi = A[:, es == 0].any(axis=1)
    level = np.where(in_xi & A[:, es == 1].any(axis=1), 0, -1)
    for s in range(2, int(es.max(initial=1)) + 1):
        hit = (level < 0) & A[:, es == s].any(axis=1)
        level[hit] = s - 1
    return level.astype(np.int64)


def _codes(t: LawTables, es: IntArray, ep: IntArray) -> IntArray:
    """The C numbering of each entry's polytope (regions, then X^I pieces)."""
    items = np.array([int(t.index.sets[int(a)].items[int(b)]) for a, b in zip(es, ep, strict=True)])
    return np.where(es == 0, t.regions + items, items).astype(np.int64)


def cell_prices(
    pr: PolyRows, tr: Training, entries: IntArray, cell: IntArray, costs: LawCosts
) -> IntArray:
    """Instructions of each entry's complete test in the cell: list entry, the box coordinates
    up to the first outside the cell, and if the box meets it the pass and the rows up to the
    first exit certified over the cell (``index.cell_work``)."""
    cw = cell_work(pr, tr.entry_code[entries], cell)
    passed = np.where(cw.meets, costs.box_pass + costs.rows * cw.rows, 0)
    return (costs.candidates + costs.coords * cw.coords + passed).astype(np.int64)


def choose(
    tr: Training, pr: PolyRows, idx: IntArray, cell: IntArray, budget: int, costs: LawCosts
) -> tuple[list[int], float]:
    """(entries, served weight): the greedy cover of the states ``idx`` of ``cell`` within
    ``budget`` (entries priced additively at ``cell_prices``)."""
    if idx.size == 0 or budget <= 0:
        return [], 0.0
    C = tr.controls[idx]
    cand = np.flatnonzero(C.any(axis=0))
    C = C[:, cand]
    z, w = tr.level[idx], tr.weight[idx]
    es, price = tr.entry_set[cand], cell_prices(pr, tr, cand, cell, costs)
    serves = C & (z[:, None] == tr.entry_level[cand][None, :])
    Sf = serves.astype(np.float32)
    zero = z == 0
    xi, l0, done = (np.zeros(idx.size, dtype=bool) for _ in range(3))
    free = np.ones(cand.size, dtype=bool)
    chosen, spent = [], 0
    while True:
        fit = free & (spent + price <= budget)
        if not fit.any():
            break
        gain = (w * ~done) @ Sf
        if zero.any():
            # an X^I piece or a level-0 region alone: half the weight; with its partner: all
            w0 = w * (zero & ~done)
            g_xi = 0.5 * ((w0 * ~xi) @ Sf) + 0.5 * ((w0 * (~xi & l0)) @ Sf)
            g_l0 = 0.5 * ((w0 * ~l0) @ Sf) + 0.5 * ((w0 * (~l0 & xi)) @ Sf)
            gain = np.where(es == 0, g_xi, np.where(es == 1, g_l0, gain))
        score = np.where(fit, gain / price, -1.0)
        k = int(np.argmax(score))
        if score[k] <= 0.0:
            # every state served: the work left holds the polytopes serving the most weight,
            # for the states between the training ones
            score = np.where(fit, (w @ Sf) / price, -1.0)
            k = int(np.argmax(score))
            if score[k] <= 0.0:
                break
        free[k] = False
        chosen.append(int(cand[k]))
        spent += int(price[k])
        if es[k] == 0:
            xi |= C[:, k]
        elif es[k] == 1:
            l0 |= C[:, k]
        else:
            done |= serves[:, k]
        done |= xi & l0 & zero
    return chosen, float(w[done].sum())


@dataclass
class _Leaf:
    idx: IntArray  # training states in the cell
    cell: IntArray  # (NP, 2) p range
    depth: int
    chosen: list[int]
    served: float


@dataclass(frozen=True)
class _Split:
    gain: float
    axis: int
    thr: int
    sides: tuple[_Leaf, _Leaf]


@dataclass(frozen=True)
class _Grower:
    """What growing a tree needs besides its leaves: the training, the polytopes' rows, the
    work target of a call, the sets and the costs."""

    tr: Training
    pr: PolyRows
    target: int
    n_sets: int
    costs: LawCosts

    def budget(self, depth: int) -> int:
        """Instructions left for a leaf's lists at this depth."""
        c = self.costs
        return self.target - c.fixed - c.sets * self.n_sets - c.nodes * depth

    def leaf(self, idx: IntArray, cell: IntArray, depth: int) -> _Leaf:
        ch, sv = choose(self.tr, self.pr, idx, cell, self.budget(depth), self.costs)
        return _Leaf(idx, cell, depth, ch, sv)

    def split(self, leaf: _Leaf) -> _Split | None:
        """The split of the leaf that serves the most additional weight (None: none serves
        more)."""
        if leaf.idx.size < MIN_SPLIT_STATES or leaf.depth >= MAX_DEPTH:
            return None
        P = self.tr.P[leaf.idx]
        best: _Split | None = None
        for a in range(NP):
            v = np.sort(P[:, a])
            thrs = {int(v[int(f * (v.size - 1))]) + 1 for f in SPLIT_QUANTILES}
            for thr in sorted(x for x in thrs if v[0] < x <= v[-1]):
                go = P[:, a] >= thr
                lo_cell, hi_cell = leaf.cell.copy(), leaf.cell.copy()
                lo_cell[a, 1], hi_cell[a, 0] = thr - 1, thr
                sides = (
                    self.leaf(leaf.idx[~go], lo_cell, leaf.depth + 1),
                    self.leaf(leaf.idx[go], hi_cell, leaf.depth + 1),
                )
                gain = sides[0].served + sides[1].served - leaf.served
                if gain > 1e-9 and (best is None or gain > best.gain):
                    best = _Split(gain, a, thr, sides)
        return best


def grow(
    g: _Grower, root_cell: IntArray, max_leaves: int, max_bytes: int
) -> tuple[list[_Leaf], IntArray, IntArray, IntArray]:
    """Leaves (in leaf order) and the tree's axis, thr and child arrays (see ``TreeSet``)."""
    leaves = {0: g.leaf(np.arange(g.tr.level.size, dtype=np.int64), root_cell, 0)}
    parent: dict[int, tuple[int, int]] = {}
    axis: list[int] = []
    thr: list[int] = []
    child: list[list[int]] = []
    heap: list[tuple[float, int, _Split]] = []
    first = g.split(leaves[0])
    if first is not None:
        heap.append((-first.gain, 0, first))
    serial, entries = 1, len(leaves[0].chosen)
    while heap and len(leaves) < max_leaves:
        _, code, sp = heapq.heappop(heap)
        more = sum(len(s.chosen) for s in sp.sides) - len(leaves[code].chosen)
        if tree_bytes(len(axis) + 1, len(leaves) + 1, entries + more, g.n_sets) > max_bytes:
            break
        del leaves[code]
        node = len(axis)
        axis.append(sp.axis)
        thr.append(sp.thr)
        child.append([0, 0])
        if code in parent:
            pn, side = parent[code]
            child[pn][side] = node
        entries += more
        for side, leaf in enumerate(sp.sides):
            leaves[serial] = leaf
            parent[serial] = (node, side)
            nxt = g.split(leaf)
            if nxt is not None:
                heapq.heappush(heap, (-nxt.gain, serial, nxt))
            serial += 1
    order = sorted(leaves)
    for num, code in enumerate(order):
        if code in parent:
            pn, side = parent[code]
            child[pn][side] = -(num + 1)
    return (
        [leaves[c] for c in order],
        np.array(axis, dtype=np.int64),
        np.array(thr, dtype=np.int64),
        np.array(child, dtype=np.int64).reshape(-1, 2),
    )


def lists_bound(g: _Grower, entries: list[int], cell: IntArray) -> int:
    """The certified work of a leaf's lists (``index.set_work`` per set): boxes that cannot
    share a point are not all passed, so this is below the entries' additive price."""
    tr, total = g.tr, 0
    for s in range(g.n_sets):
        items = np.array(sorted(tr.entry_code[e] for e in entries if tr.entry_set[e] == s))
        if items.size:
            total += set_work(g.pr, cell_work(g.pr, items.astype(np.int64), cell), cell, g.costs)
    return total


def fill(g: _Grower, leaf: _Leaf, tries: int = FILL_TRIES) -> list[int]:
    """The leaf's lists with the polytopes left out added while the certified bound allows:
    those controlling the most of the leaf's training weight first (the states between the
    training ones)."""
    budget = g.budget(leaf.depth)
    chosen = list(leaf.chosen)
    if leaf.idx.size == 0:
        return chosen
    C = g.tr.controls[leaf.idx]
    served = g.tr.weight[leaf.idx] @ C.astype(np.float32)
    order = [int(e) for e in np.argsort(-served, kind="stable") if served[e] > 0]
    taken = set(chosen)
    for e in [e for e in order if e not in taken][:tries]:
        if lists_bound(g, [*chosen, e], leaf.cell) <= budget:
            chosen.append(e)
    return chosen


def targeted_index(
    t: LawTables,
    art: ControllerArtifact,
    target: int,
    max_bytes: int,
    max_leaves: int,
    costs: LawCosts = DEFAULT_COSTS,
) -> LawIndex:
    """The index of ``t`` whose complete search costs at most ``target`` instructions at
    ``costs`` (see the module docstring), within ``max_bytes`` of flash."""
    from etcgen.law.tables import poly_rows

    ix = t.index
    g = _Grower(training(t, art), poly_rows(t), target, len(ix.sets), costs)
    root_cell = p_box(t.quant.qmax)
    leaves, axis, thr, child = grow(g, root_cell, max_leaves, max_bytes)
    n_entries = sum(len(leaf.chosen) for leaf in leaves)
    for leaf in leaves:
        room = max_bytes - tree_bytes(axis.size, len(leaves), n_entries, g.n_sets)
        if room >= FILL_TRIES * ENTRY_BYTES:
            more = fill(g, leaf)
            n_entries += len(more) - len(leaf.chosen)
            leaf.chosen = more
    root = 0 if axis.size else -1
    sets = []
    tr = g.tr
    for s, gs in enumerate(ix.sets):
        per = []
        for leaf in leaves:
            pos = sorted(int(tr.entry_pos[e]) for e in leaf.chosen if tr.entry_set[e] == s)
            per.append(gs.items[pos] if pos else gs.items[:0])
        start = np.r_[0, np.cumsum([x.size for x in per])].astype(np.int64)
        flat = np.concatenate(per).astype(np.int64) if per else gs.items[:0]
        sets.append(TreeSet(gs.name, gs.items, gs.rows, root, axis, thr, child, start, flat))
    depth = tree_depths(sets[0])
    bound = np.array([lists_bound(g, leaf.chosen, leaf.cell) for leaf in leaves], dtype=np.int64)
    assert (bound + costs.nodes * depth <= g.budget(0)).all()
    return dataclasses.replace(ix, sets=tuple(sets), leaf_bound=bound)


def held_out_loss(t: LawTables, art: ControllerArtifact) -> dict[str, Any]:
    """The chosen lists' law against the full law on held-out states (other seeds than the
    training's): the share of states at the full law's level and the share left outside (the
    fallback acts), on the regions' samples overall and per level, and on the closed loop's
    states (``loop``)."""
    from etcgen.law.model import LawModel

    U = sample_states(art, HOLDOUT_PER_REGION, HOLDOUT_PER_XI_PIECE, HOLDOUT_SEED)
    L = loop_states(art, HOLDOUT_LOOP_STATES, HOLDOUT_SEED)
    X = np.vstack([U, L])
    loop = np.r_[np.zeros(U.shape[0], dtype=bool), np.ones(L.shape[0], dtype=bool)]
    A, es, _ = acceptance(t, art, X)
    full = _full_level(A, es)
    X, full, loop = X[full >= 0], full[full >= 0], loop[full >= 0]
    got = LawModel(t)(X).level

    def figures(m: BoolArray) -> dict[str, Any]:
        n = int(m.sum())
        return {
            "states": n,
            "level_equal": float(np.mean(got[m] == full[m])) if n else 1.0,
            "outside": float(np.mean(got[m] < 0)) if n else 0.0,
        }

    every = figures(~loop)
    return {
        **every,
        "per_level": {int(z): figures((full == z) & ~loop) for z in np.unique(full[~loop])},
        "loop": figures(loop),
    }
