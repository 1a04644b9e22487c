"""Search index of the online law: per level set a k-d tree over the polytopes' boxes.

The law works on the quantised state q (``law_tables.Quantizer``) and its derived coordinates
p = [q_0 .. q_4, q_4 - q_1] (the last one is r - theta). Every polytope (region or X^I piece)
has a box in p (14 LPs at emit time, padded outward). Per level set (X^I pieces, then the
regions of each level z) a tree splits p-space at node thresholds (p[axis] < thr: left child);
a box that straddles a threshold goes to both children. The state descends to one leaf, whose
list holds, in the artifact's search order, the polytopes whose box meets the leaf's cell; each
candidate is tested against its box (uint16 compares of p >> BOX_SHIFT, the most selective
coordinate first) before its rows.

The index never changes the law's result: a point the law accepts in a polytope lies
STRICT_DELTA inside it (``law_tables``), hence inside its exact box, which the stored box
contains (LP box padded by BOX_PAD relative and 2 quanta, rounded outward); and a list keeps the
search order, so ties are never reordered. ``LawModel(full_scan=True)`` checks this.

Tree construction is greedy and best-first: the largest leaf (more than LEAF_MAX polytopes) takes
the split (axis, threshold at a box edge) with the smallest max(left, right) + DUP_WEIGHT (left +
right - n), as long as it makes progress, the depth stays within MAX_DEPTH and the set's list
entries within ENTRY_FACTOR per polytope (the flash cost of the duplicates). Then every list
keeps only the polytopes that meet the leaf's cell (``prune_leaves``: one LP per entry, on the
cell widened by 2 quanta and BOX_PAD): a state of the cell is never accepted by the others.

``LawIndex.stats()`` reports the static worst case of one call (``law_cost.static_bound``): per
set the leaf whose listed boxes (all tested) plus the rows of the boxes sharing its heaviest
point (an exact maximum-weight depth of the boxes clipped to the cell) cost the most, summed
over every set a call can search, in instructions at the measured ``law_cost.DEFAULT_COSTS``.
"""

from __future__ import annotations

import dataclasses
import heapq
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from etcgen.geometry import LPStatus, Polytope, ReusableLP
from etcgen.synthesis.augmented import I_R, I_TH, NXB

#: The quantiser of ``law_tables`` (scale, exp, zero, qmax per input; typed loosely so that the
#: index imports nothing above it).
Quantizer = Any

IntArray = NDArray[np.int64]

#: Row kinds: a state row (V >= 0), an upper and a lower bound on du.
KIND_STATE, KIND_UPPER, KIND_LOWER = 0, 1, -1
#: Derived coordinates: the 5 quantised inputs and r - theta.
NP = NXB + 1
P_NAMES = ("omega", "theta", "m_f", "u_prev", "r", "r-theta")
#: LP boxes are widened by this (relative to 1 + |x|, SI) against the LP's accuracy.
BOX_PAD = 1e-6
#: Box filter: p + BOX_OFFSET >= 0 for every state of the input box, compared >> BOX_SHIFT.
BOX_OFFSET = 2**29
BOX_SHIFT = 14
#: Tree: leaves of at most LEAF_MAX polytopes (unless no split helps), depth <= MAX_DEPTH, at
#: most ENTRY_FACTOR list entries per polytope of the set (at least ENTRY_MIN).
LEAF_MAX = 4
MAX_DEPTH = 24
DUP_WEIGHT = 0.25
ENTRY_FACTOR = 8
ENTRY_MIN = 64


@dataclass(frozen=True)
class TreeSet:
    """One level set's tree. child[n] = (left, right): >= 0 a node, < 0 the leaf -(c + 1)."""

    name: str
    items: IntArray  # global ids (region or X^I piece index) in search order
    rows: IntArray  # rows per item
    root: int
    axis: IntArray  # per node
    thr: IntArray
    child: IntArray  # (nodes, 2)
    leaf_start: IntArray  # (leaves + 1,)
    leaf_items: IntArray  # global ids

    @property
    def n_leaves(self) -> int:
        return int(self.leaf_start.size - 1)

    def leaf_list(self, leaf: int) -> IntArray:
        """The global ids listed at ``leaf``."""
        return self.leaf_items[self.leaf_start[leaf] : self.leaf_start[leaf + 1]]

    def leaf_of(self, P: IntArray) -> IntArray:
        """Leaf of derived coordinates P (states, 6), as the C code descends."""
        node = np.full(P.shape[0], self.root, dtype=np.int64)
        while True:
            inner = node >= 0
            if not inner.any():
                break
            n = node[inner]
            right = P[np.flatnonzero(inner), self.axis[n]] >= self.thr[n]
            node[inner] = self.child[n, right.astype(np.int64)]
        return -node - 1

    def members(self) -> NDArray[np.bool_]:
        """(leaves, items) membership matrix (items by position in ``items``)."""
        pos = {int(g): p for p, g in enumerate(self.items)}
        M = np.zeros((self.n_leaves, self.items.size), dtype=bool)
        for leaf in range(self.n_leaves):
            for g in self.leaf_list(leaf):
                M[leaf, pos[int(g)]] = True
        return M

    def stats(self) -> dict[str, Any]:
        counts = np.diff(self.leaf_start)
        rows_of = dict(zip(self.items.tolist(), self.rows.tolist(), strict=True))
        per_leaf = [sum(rows_of[int(g)] for g in self.leaf_list(i)) for i in range(self.n_leaves)]
        return {
            "set": self.name,
            "items": int(self.items.size),
            "nodes": int(self.axis.size),
            "leaves": self.n_leaves,
            "entries": int(self.leaf_items.size),
            "max_candidates": int(counts.max(initial=0)),
            "mean_candidates": round(float(counts.mean()), 2) if counts.size else 0.0,
            "max_rows": int(max(per_leaf, default=0)),
        }


@dataclass(frozen=True)
class LawIndex:
    """Set 0: the X^I pieces; set 1 + z: the regions of level z; boxes per polytope."""

    sets: tuple[TreeSet, ...]
    box_perm: IntArray  # coordinates of p in the order the box test compares them
    region_box: NDArray[np.uint16]  # (R, NP, 2): lo, hi of (p + BOX_OFFSET) >> BOX_SHIFT
    xi_box: NDArray[np.uint16]  # (P, NP, 2), both in box_perm order
    qmax: IntArray  # |q_j| <= qmax_j for every good input
    ranges: IntArray | None = None  # (R + P, NP, 2) p ranges, regions then X^I pieces
    leaf_bound: IntArray | None = None  # per leaf of the shared tree: its lists' work at most
    #: None: every list holds every polytope meeting its cell (the law is the full law); else
    #: the lists were chosen within a work target, and this holds the target and the loss
    #: against the full law measured on held-out states (``etcgen.law.sampled``)
    chosen: dict[str, Any] | None = None

    def stats(self) -> dict[str, Any]:
        """Tree figures and the static worst case of one complete search (``shared_bound``):
        instructions at ``DEFAULT_COSTS``."""
        per = [g.stats() for g in self.sets]
        g = self.sets[0]
        bound = shared_bound(self)
        return {
            "per_set": per,
            "box_order": [P_NAMES[a] for a in self.box_perm],
            "largest_candidate_list": max(s["max_candidates"] for s in per),
            "static_bound": bound,
            "nodes": int(g.axis.size),
            "leaves": g.n_leaves,
            "max_depth": bound["max_depth"],
            "entries": int(sum(s["entries"] for s in per)),
            "lists": "complete" if self.chosen is None else "chosen",
            **({} if self.chosen is None else {"chosen": self.chosen}),
        }


def box_code(P: IntArray) -> IntArray:
    """The box filter's view of derived coordinates: (p + BOX_OFFSET) >> BOX_SHIFT."""
    return (P + BOX_OFFSET) >> BOX_SHIFT


# ---- boxes -----------------------------------------------------------------------------------


def _objectives(dim: int) -> list[NDArray[np.float64]]:
    """min and max of x_0 .. x_4 and of r - theta."""
    out = []
    for a in range(NP):
        c = np.zeros(dim)
        if a < NXB:
            c[a] = 1.0
        else:
            c[I_R], c[I_TH] = 1.0, -1.0
        out += [c, -c]
    return out


def projection_boxes(polys: list[Polytope]) -> NDArray[np.float64]:
    """(n, NP, 2) box of each polytope over x_0 .. x_4 (internal) and r - theta (14 LPs)."""
    out = np.empty((len(polys), NP, 2))
    for p, P in enumerate(polys):
        lp = ReusableLP(P.A, P.b)
        for o, c in enumerate(_objectives(P.dim)):
            res = lp.solve(c)
            if res.status is not LPStatus.OPTIMAL:
                raise ValueError(f"box LP of polytope {p}: {res.status.name}")
            out[p, o // 2, o % 2] = res.value if o % 2 == 0 else -res.value
    return out


def quantised_ranges(box: NDArray[np.float64], quant: Quantizer) -> IntArray:
    """(n, NP, 2) integer ranges of p containing every quantised point of the boxes."""
    if quant.scale[I_TH] != quant.scale[I_R] or quant.exp[I_TH] != quant.exp[I_R]:
        raise ValueError("theta and r must share their scale and quantisation")
    scale = np.append(quant.scale, quant.scale[I_TH])
    exp = np.append(quant.exp, quant.exp[I_TH])
    zero = np.append(quant.zero, 0)
    x = box / scale[None, :, None]  # SI
    pad = BOX_PAD * (1.0 + np.abs(x))
    lo = np.floor(np.ldexp(x[:, :, 0] - pad[:, :, 0], exp[None, :])) - zero - 2
    hi = np.ceil(np.ldexp(x[:, :, 1] + pad[:, :, 1], exp[None, :])) - zero + 2
    return np.stack([lo, hi], axis=2).astype(np.int64)


def _box16(R: IntArray, perm: IntArray) -> NDArray[np.uint16]:
    """Outward-rounded uint16 boxes of the ranges, coordinates in ``perm`` order."""
    lo = np.clip(box_code(R[:, perm, 0]), 0, 2**16 - 1)
    hi = np.clip(box_code(R[:, perm, 1]), 0, 2**16 - 1)
    return np.stack([lo, hi], axis=2).astype(np.uint16)


def box_order(R: IntArray) -> IntArray:
    """Coordinates by selectivity: the smallest mean box width relative to the spread first."""
    span = (R[:, :, 1].max(axis=0) - R[:, :, 0].min(axis=0)).astype(float) + 1.0
    rel = ((R[:, :, 1] - R[:, :, 0]).astype(float) / span[None, :]).mean(axis=0)
    return np.argsort(rel, kind="stable").astype(np.int64)


# ---- trees -----------------------------------------------------------------------------------


def _split(R: IntArray, pos: IntArray) -> tuple[int, int] | None:
    """Best (axis, threshold) for the items ``pos``, None if no split makes progress."""
    n = pos.size
    best: tuple[float, int, int] | None = None
    for a in range(NP):
        lo, hi = np.sort(R[pos, a, 0]), np.sort(R[pos, a, 1])
        t = np.unique(np.concatenate([lo, hi + 1]))
        nl = np.searchsorted(lo, t, side="left")  # lo < t
        nr = n - np.searchsorted(hi, t, side="left")  # hi >= t
        cost = np.maximum(nl, nr) + DUP_WEIGHT * (nl + nr - n)
        cost = np.where(np.maximum(nl, nr) < n, cost, np.inf)
        i = int(np.argmin(cost))
        if np.isfinite(cost[i]) and (best is None or cost[i] < best[0]):
            best = (float(cost[i]), a, int(t[i]))
    return None if best is None else (best[1], best[2])


@dataclass
class _Tree:
    """A tree under construction: nodes (axis, thr, child) and leaves by creation code."""

    axis: list[int]
    thr: list[int]
    child: list[list[int]]
    leaves: dict[int, IntArray]  # leaf code -> item positions
    parent: dict[int, tuple[int, int]]  # code -> (node, side)
    root: int = -1

    def link(self, code: int, target: int) -> None:
        """Point the parent slot of ``code`` (or the root) at a node or leaf code."""
        if code in self.parent:
            node, side = self.parent[code]
            self.child[node][side] = target
        else:
            self.root = target


def _grow(R: IntArray, n_items: int) -> _Tree:
    """Best-first growth: the largest leaf is split next while the entries fit the budget."""
    budget = max(ENTRY_MIN, ENTRY_FACTOR * n_items)
    tree = _Tree([], [], [], {}, {})
    heap = [(-n_items, 0, np.arange(n_items, dtype=np.int64))]
    depth, entries, serial = {0: 0}, n_items, 1
    while heap:
        _, code, pos = heapq.heappop(heap)
        cut = _split(R, pos) if pos.size > LEAF_MAX and depth[code] < MAX_DEPTH else None
        parts: tuple[IntArray, ...] = ()
        if cut is not None:
            parts = (pos[R[pos, cut[0], 0] < cut[1]], pos[R[pos, cut[0], 1] >= cut[1]])
        grow = sum(p.size for p in parts) - pos.size
        if cut is None or entries + grow > budget:
            tree.leaves[code] = pos
            continue
        entries += grow
        node = len(tree.axis)
        tree.axis.append(cut[0])
        tree.thr.append(cut[1])
        tree.child.append([0, 0])
        tree.link(code, node)
        for side, part in enumerate(parts):
            tree.parent[serial] = (node, side)
            depth[serial] = depth[code] + 1
            heapq.heappush(heap, (-part.size, serial, part))
            serial += 1
    return tree


def tree_set(name: str, items: IntArray, rows: IntArray, R: IntArray) -> TreeSet:
    """The tree of one set (items in search order, R their ranges of p)."""
    tree = _grow(R, items.size)
    order = sorted(tree.leaves)  # leaves numbered in creation order
    for num, code in enumerate(order):
        tree.link(code, -(num + 1))
    start = np.zeros(len(order) + 1, dtype=np.int64)
    start[1:] = np.cumsum([tree.leaves[c].size for c in order])
    flat = np.concatenate([items[np.sort(tree.leaves[c])] for c in order])  # search order
    return TreeSet(
        name,
        items,
        rows,
        tree.root,
        np.array(tree.axis, dtype=np.int64),
        np.array(tree.thr, dtype=np.int64),
        np.array(tree.child, dtype=np.int64).reshape(-1, 2),
        start,
        flat.astype(np.int64),
    )


#: p-ranges of a cell before any threshold: wider than any p (|q| < 2^31).
_P_INF = 2**40


def leaf_cells(g: TreeSet) -> IntArray:
    """(leaves, NP, 2) inclusive p-ranges of the cell of every leaf of the tree."""
    out = np.zeros((g.n_leaves, NP, 2), dtype=np.int64)
    stack = [(int(g.root), np.tile(np.array([-_P_INF, _P_INF], dtype=np.int64), (NP, 1)))]
    while stack:
        node, rng = stack.pop()
        if node < 0:
            out[-node - 1] = rng
            continue
        a, thr = int(g.axis[node]), int(g.thr[node])
        left, right = rng.copy(), rng.copy()
        left[a, 1] = min(left[a, 1], thr - 1)  # p[a] < thr
        right[a, 0] = max(right[a, 0], thr)
        stack += [(int(g.child[node, 0]), left), (int(g.child[node, 1]), right)]
    return out


def _cell_rows(cell: IntArray, quant: Quantizer, dim: int) -> tuple[NDArray[np.float64], ...]:
    """(E, e): E z <= e holds for every internal point z (dim >= NXB) whose quantisation lies
    in the cell, widened by 2 quanta and BOX_PAD (q = trunc(x 2^e) - Z errs by < 1 quantum)."""
    qmax = quant.qmax.astype(np.int64)
    lo = np.maximum(cell[:NXB, 0], -qmax).astype(float)
    hi = np.minimum(cell[:NXB, 1], qmax).astype(float)
    pm = float(p_max(qmax)[NXB])
    plo, phi = max(float(cell[NXB, 0]), -pm), min(float(cell[NXB, 1]), pm)
    ulp = np.ldexp(1.0, -quant.exp.astype(int))
    xlo = (lo + quant.zero - 2) * ulp * quant.scale
    xhi = (hi + quant.zero + 2) * ulp * quant.scale
    elo, ehi = (plo - 2) * ulp[I_TH] * quant.scale[I_TH], (phi + 2) * ulp[I_TH] * quant.scale[I_TH]
    E = np.zeros((2 * NXB + 2, dim))
    e = np.zeros(2 * NXB + 2)
    for j in range(NXB):
        E[2 * j, j], e[2 * j] = 1.0, xhi[j] + BOX_PAD * (1 + abs(xhi[j]))
        E[2 * j + 1, j], e[2 * j + 1] = -1.0, -xlo[j] + BOX_PAD * (1 + abs(xlo[j]))
    E[-2, I_R], E[-2, I_TH], e[-2] = 1.0, -1.0, ehi + BOX_PAD * (1 + abs(ehi))
    E[-1, I_R], E[-1, I_TH], e[-1] = -1.0, 1.0, -elo + BOX_PAD * (1 + abs(elo))
    return E, e


def prune_leaves(g: TreeSet, polys: list[Polytope], quant: Quantizer) -> TreeSet:
    """The tree with every leaf list reduced to the polytopes that meet its (widened) cell;
    ``polys`` by global id. Only a certified infeasible LP removes an entry."""
    cells = leaf_cells(g)
    start, keep = [0], []
    for leaf in range(g.n_leaves):
        for k in g.leaf_list(leaf).tolist():
            P = polys[int(k)]
            E, e = _cell_rows(cells[leaf], quant, P.dim)
            res = ReusableLP(np.vstack([P.A, E]), np.concatenate([P.b, e])).solve(np.zeros(P.dim))
            if res.status is not LPStatus.INFEASIBLE:
                keep.append(int(k))
        start.append(len(keep))
    return dataclasses.replace(
        g, leaf_start=np.array(start, dtype=np.int64), leaf_items=np.array(keep, dtype=np.int64)
    )


def build_index(
    quant: Quantizer,
    region_boxes: NDArray[np.float64],
    xi_boxes: NDArray[np.float64],
    region_rows: IntArray,
    xi_rows: IntArray,
    region_level: NDArray[Any],
    polys: tuple[list[Polytope], list[Polytope]] | None = None,
) -> LawIndex:
    """Set 0: X^I pieces; set 1 + z: regions of level z (artifact order = search order).
    With ``polys`` (the regions, the X^I pieces) the leaf lists are pruned (``prune_leaves``)."""
    Rr = quantised_ranges(region_boxes, quant)
    Rx = quantised_ranges(xi_boxes, quant)
    sets = [tree_set("X^I", np.arange(Rx.shape[0], dtype=np.int64), xi_rows, Rx)]
    for z in range(int(region_level.max(initial=0)) + 1):
        ks = np.flatnonzero(region_level == z).astype(np.int64)
        sets.append(tree_set(f"level {z}", ks, region_rows[ks], Rr[ks]))
    if polys is not None:
        sets = [prune_leaves(g, polys[0 if i else 1], quant) for i, g in enumerate(sets)]
    perm = box_order(np.concatenate([Rr, Rx]))
    return LawIndex(
        tuple(sets),
        perm,
        _box16(Rr, perm),
        _box16(Rx, perm),
        quant.qmax.copy(),
        np.concatenate([Rr, Rx]),
    )


def max_weight_point(lo: IntArray, hi: IntArray, w: NDArray[Any]) -> float:
    """Largest total weight of boxes [lo, hi] (n, d, inclusive integer ranges) that share a
    point: exact, by a sweep over the coordinates with branch and bound (the maximum is
    attained at a corner made of lower ends)."""
    best = [0.0]

    def rec(idx: IntArray, dim: int) -> None:
        if dim == lo.shape[1]:
            best[0] = max(best[0], float(w[idx].sum()))
            return
        vals = np.unique(lo[idx, dim])
        act = (lo[idx, dim][None, :] <= vals[:, None]) & (hi[idx, dim][None, :] >= vals[:, None])
        tot = act @ w[idx]
        for i in np.argsort(-tot, kind="stable"):
            if tot[i] <= best[0]:
                break
            rec(idx[act[i]], dim + 1)

    if lo.shape[0]:
        rec(np.arange(lo.shape[0]), 0)
    return best[0]


# ---- the shared point-location tree ------------------------------------------------------------
#
# One tree for every set: a call descends it once, and each leaf holds one list per set (X^I
# pieces, then the regions of level 0, 1, ..). A list holds the polytopes whose box meets the
# leaf's cell, in search order, less those that REJECT it (a fixed-point row fails, or the du
# interval is empty, on every state of the cell: an exit certified like the covers); it ends the
# search where a polytope COVERS the cell (every state
# of the cell passes its box and all its fixed-point rows, with a non-empty du interval, certified
# by interval arithmetic over the cell's q box): the level holding it is the highest a state of the
# cell can reach, so the lists of the later sets are empty, and an X^I piece that covers the cell
# is its whole X^I list (membership is all that X^I search decides). The within-level rule (the
# widest interval of the level) is untouched: a list keeps every polytope of its level that meets
# the cell. The tree grows best-first on the worst leaf's bound (``leaf_bound``), so the static
# worst case of a complete search is the largest leaf bound plus the descent.

#: Growth stops when the worst leaf's bound (instructions, descent included) is at most this...
LEAF_TARGET = 3000
#: ... or the tree has this many leaves (flash: about 2 bytes per set and leaf, plus the lists).
MAX_LEAVES = 12000
#: Deepest leaf of the shared tree (the descent the C code reserves).
SHARED_MAX_DEPTH = 24
#: Splits in a row that do not lower a leaf's bound before the leaf is final.
MAX_STALL = 16
#: Lists longer than this price their heaviest point as the sum of the weights (the exact
#: branch and bound is exponential in the overlap).
EXACT_POINT_MAX = 48


#: Operation counts of a search: sets searched, tree nodes, candidates listed, box coordinates
#: compared, boxes passed, rows evaluated.
OPS = ("sets", "nodes", "candidates", "coords", "box_pass", "rows")


@dataclass(frozen=True)
class LawCosts:
    """Instructions per operation of the C law (Cortex-M4, the firmware's -Os build)."""

    fixed: int  # entry, input checks, quantisation, return
    sets: int  # per set searched (list bounds, loop exit)
    nodes: int  # per tree node descended
    candidates: int  # per list entry (load, box test call)
    coords: int  # per box coordinate compared
    box_pass: int  # per candidate whose box holds (interval call, score, best update)
    rows: int  # per row evaluated (hyperplane lookup, V, kind, bound, exit tests)

    def price(self, counts: dict[str, Any]) -> Any:
        """Instructions of counts (scalars or arrays of ``OPS``)."""
        total = self.fixed + 0 * np.asarray(counts["rows"])
        for op in OPS:
            total = total + getattr(self, op) * np.asarray(counts[op])
        return total

    def as_dict(self) -> dict[str, int]:
        return dataclasses.asdict(self)


#: Per-operation costs measured with ``benchmarks/bench_pil.py`` (``law_cost.fit_costs`` on the
#: adversarial etc_law calls of the PIL firmware: Debian arm-none-eabi-gcc 12.2 -Os, QEMU 7.2
#: mps2-an386 -icount shift=0); the tree is grown against them, they price the static bound of
#: the manifest and are the work units of the budget (``firmware.law_work_budget``) that the
#: emitted C counts. A node is priced at 20 (its loads, compare and branch), the rest fitted by
#: non-negative least squares; the fixed part (not a work unit) is raised above the fit so that
#: the costs bound every measured call.
DEFAULT_COSTS = LawCosts(
    fixed=369, sets=61, nodes=20, candidates=23, coords=8, box_pass=53, rows=58
)


def p_max(qmax: IntArray) -> IntArray:
    """|p_j| bound of every good input: the q bounds, and their sum for r - theta."""
    q = np.asarray(qmax, dtype=np.int64)
    return np.append(q, q[I_R] + q[I_TH])


def p_box(qmax: IntArray) -> IntArray:
    """The p cell of every good input, (NP, 2): the root cell of a tree."""
    pmax = p_max(qmax)
    return np.stack([-pmax, pmax], axis=1)


def c_numbered(s: int, items: IntArray, regions: int) -> IntArray:
    """Set ``s``'s global ids in the C numbering: X^I's pieces (set 0) follow the regions."""
    return items + (regions if s == 0 else 0)


def leaf_lists_c(sets: tuple[TreeSet, ...], leaf: int, regions: int) -> list[IntArray]:
    """Every set's list at ``leaf`` of the shared tree, in the C numbering."""
    return [c_numbered(s, g.leaf_list(leaf), regions).astype(np.int64) for s, g in enumerate(sets)]


@dataclass(frozen=True)
class PolyRows:
    """Every polytope in the C numbering (regions, then X^I pieces): its p ranges (``R``), box
    codes (box test order), the q box those codes admit, and its fixed-point rows in early-exit
    order (V = W q + C 2^k; kind 0 state, 1 upper, -1 lower; shift sh)."""

    R: IntArray  # (n, NP, 2) p ranges
    box: IntArray  # (n, NP, 2) box codes, box_perm order
    qbox: IntArray  # (n, NXB, 2)
    seg: IntArray  # (n + 1,) rows of polytope k: seg[k] .. seg[k+1]-1
    W: IntArray  # (rows, NXB)
    C2k: IntArray
    kind: IntArray
    sh: IntArray
    du_max_q: int
    qmax: IntArray
    perm: IntArray  # box_perm
    certified: bool = True  # False: no rows to certify exits and covers (float tables)


@dataclass(frozen=True)
class CellWork:
    """The listed polytopes of one set in one cell: the box meets the cell, box coordinates
    tested, rows evaluated at most (the first exit certified over the cell), covers the cell,
    rejects every state of the cell (an exit certified: no state of the cell can pass it)."""

    items: IntArray
    meets: NDArray[np.bool_]
    coords: IntArray
    rows: IntArray
    covers: NDArray[np.bool_]
    rejects: NDArray[np.bool_]


def cell_qbox(cell: IntArray, qmax: IntArray) -> IntArray:
    """(NXB, 2) q box of the good inputs of a p cell."""
    return np.stack([np.maximum(cell[:NXB, 0], -qmax), np.minimum(cell[:NXB, 1], qmax)], axis=1)


def cell_codes(cell: IntArray, qmax: IntArray, perm: IntArray) -> IntArray:
    """(NP, 2) box-code range of the good inputs of a p cell, in box test order (r - theta
    also limited by the cell's r and theta ranges)."""
    q = cell_qbox(cell, qmax)
    p5 = (
        max(int(cell[NXB, 0]), int(q[I_R, 0] - q[I_TH, 1])),
        min(int(cell[NXB, 1]), int(q[I_R, 1] - q[I_TH, 0])),
    )
    lo = np.append(q[:, 0], p5[0])
    hi = np.append(q[:, 1], p5[1])
    return np.stack([box_code(lo), box_code(hi)], axis=1)[perm]


def stacked_rows(pr: PolyRows, items: IntArray) -> tuple[IntArray, IntArray, IntArray]:
    """(stacked row index, owner position, start of each item's rows) of the items' rows."""
    a, b = pr.seg[items], pr.seg[items + 1]
    n = b - a
    starts = np.r_[0, np.cumsum(n)[:-1]].astype(np.int64)
    owner = np.repeat(np.arange(items.size), n)
    idx = np.arange(int(n.sum()), dtype=np.int64) - starts[owner] + a[owner]
    return idx, owner, starts


@dataclass(frozen=True)
class RowSpans:
    """Per stacked row, over a q box (interval arithmetic on the exact integer rows): the
    least and largest V, and the least and largest du bound the C code takes from it (clipped
    one beyond the du box; a row of another kind gives the box's edge)."""

    vmin: IntArray
    vmax: IntArray
    up_lo: IntArray
    up_hi: IntArray
    dn_lo: IntArray
    dn_hi: IntArray


def row_spans(pr: PolyRows, idx: IntArray, lo: IntArray, hi: IntArray) -> RowSpans:
    """``RowSpans`` of the rows ``idx`` over the q boxes [lo, hi] (one per row, or one)."""
    W = pr.W[idx]
    Wp, Wn = np.maximum(W, 0), np.minimum(W, 0)
    vmax = pr.C2k[idx] + (Wp * hi + Wn * lo).sum(axis=1)
    vmin = pr.C2k[idx] + (Wp * lo + Wn * hi).sum(axis=1)
    kind, sh = pr.kind[idx], pr.sh[idx]
    top = np.int64(pr.du_max_q)
    up, dn = kind == KIND_UPPER, kind == KIND_LOWER
    return RowSpans(
        vmin,
        vmax,
        np.where(up, np.clip(vmin >> sh, -top - 1, top), top),
        np.where(up, np.clip(vmax >> sh, -top - 1, top), top),
        np.where(dn, np.clip(-((-vmin) >> sh), -top, top + 1), -top),
        np.where(dn, np.clip(-((-vmax) >> sh), -top, top + 1), -top),
    )


def cell_work(pr: PolyRows, items: IntArray, cell: IntArray) -> CellWork:
    """``CellWork`` of the polytopes ``items`` (C numbering) over the p cell ``cell``."""
    codes = cell_codes(cell, pr.qmax, pr.perm)
    b = pr.box[items]
    miss = (b[:, :, 1] < codes[None, :, 0]) | (b[:, :, 0] > codes[None, :, 1])
    meets: NDArray[np.bool_] = np.asarray(~miss.any(axis=1))
    coords = np.where(meets, NP, np.argmax(miss, axis=1) + 1).astype(np.int64)
    rows = np.zeros(items.size, dtype=np.int64)
    covers = np.zeros(items.size, dtype=bool)
    rejects = np.zeros(items.size, dtype=bool)
    m = np.flatnonzero(meets)
    if m.size and not pr.certified:
        rows[m] = pr.seg[items[m] + 1] - pr.seg[items[m]]
    elif m.size:
        inside = ((b[m, :, 0] <= codes[None, :, 0]) & (b[m, :, 1] >= codes[None, :, 1])).all(1)
        cq = cell_qbox(cell, pr.qmax)
        idx, owner, starts = stacked_rows(pr, items[m])
        qb = pr.qbox[items[m]]
        lo = np.maximum(qb[:, :, 0], cq[None, :, 0])[owner]
        hi = np.minimum(qb[:, :, 1], cq[None, :, 1])[owner]
        sp = row_spans(pr, idx, lo, hi)
        vmin, vmax, kind = sp.vmin, sp.vmax, pr.kind[idx]
        # running bounds the C code can reach at best (exit certified) and at worst (cover)
        up_best, dn_best, up_worst, dn_worst = sp.up_hi, sp.dn_lo, sp.up_lo, sp.dn_hi
        off = owner.astype(np.int64) << 34
        U = np.minimum.accumulate(up_best - off) + off
        L = np.maximum.accumulate(dn_best + off) - off
        exit_ = ((kind == KIND_STATE) & (vmax < 0)) | (L > U)
        n = np.diff(np.r_[starts, idx.size])
        local = np.arange(idx.size) - starts[owner]
        pos = np.where(exit_, local, np.int64(2**40))
        first = np.minimum.reduceat(pos, starts) if idx.size else pos
        rows[m] = np.where(first < n, first + 1, n)
        rejects[m] = first < n
        bad = ((kind == KIND_STATE) & (vmin < 0)).astype(np.int64)
        Uw = np.minimum.reduceat(up_worst, starts)
        Lw = np.maximum.reduceat(dn_worst, starts)
        covers[m] = inside & (np.add.reduceat(bad, starts) == 0) & (Lw <= Uw)
    return CellWork(items, meets, coords, rows, covers, rejects)


def set_work(pr: PolyRows, cw: CellWork, cell: IntArray, costs: LawCosts) -> int:
    """Instructions one set's list can take in the cell at most: every entry's box test (to
    its first coordinate outside the cell), and the boxes sharing the heaviest point of the
    cell passed with their rows up to the certified exit."""
    if cw.items.size == 0:
        return 0
    ins = costs.candidates * cw.items.size + costs.coords * int(cw.coords.sum())
    m = cw.meets
    if m.any():
        w = (costs.box_pass + costs.rows * cw.rows[m]).astype(float)
        if m.sum() > EXACT_POINT_MAX:
            heavy = float(w.sum())
        else:
            codes = cell_codes(cell, pr.qmax, pr.perm)
            b = pr.box[cw.items[m]]
            blo = np.maximum(b[:, :, 0], codes[None, :, 0])
            bhi = np.minimum(b[:, :, 1], codes[None, :, 1])
            heavy = max_weight_point(blo, bhi, w)
        ins += int(np.ceil(heavy))
    return int(ins)


@dataclass
class _Leaf:
    cell: IntArray
    lists: list[IntArray]  # per set, C numbering, search order
    bound: int
    depth: int
    stall: int
    code: int


def leaf_lists(
    pr: PolyRows, lists: list[IntArray], cell: IntArray, costs: LawCosts
) -> tuple[list[IntArray], int]:
    """The lists of a cell (from its parent's lists) and their bound: entries whose box
    meets the cell and whose rows do not reject every state of it, ended where a polytope
    covers it (see above)."""
    out: list[IntArray] = []
    total, xi_covered, stop = 0, False, False
    for s, items in enumerate(lists):
        if stop or items.size == 0 or (s == 1 and out[0].size == 0):
            out.append(items[:0])
            continue
        cw = cell_work(pr, items, cell)
        keep = cw.meets & ~cw.rejects  # a polytope no state of the cell passes is never a hit
        cw = CellWork(*(a[keep] for a in dataclasses.astuple(cw)))
        if s == 0 and cw.covers.any():
            j = int(np.argmax(cw.covers))
            cw = CellWork(*(a[j : j + 1] for a in dataclasses.astuple(cw)))
            xi_covered = True
        elif s >= 1 and cw.covers.any() and (s >= 2 or xi_covered):
            stop = True
        out.append(cw.items)
        total += set_work(pr, cw, cell, costs)
    return out, total


def _split_shared(pr: PolyRows, leaf: _Leaf) -> tuple[int, int] | None:
    """(axis, threshold) for a leaf: the box edge inside the cell that best halves the rows of
    its listed polytopes (the larger side's rows the smallest); where every box spans the cell,
    the middle of the cell's widest coordinate (relative to the input box), so that the rows'
    exits and the covers certified over the smaller cells decide. None: a single point."""
    items = np.unique(np.concatenate(leaf.lists)) if leaf.lists else np.zeros(0, np.int64)
    pmax = p_max(pr.qmax)
    clo = np.maximum(leaf.cell[:, 0], -pmax)
    chi = np.minimum(leaf.cell[:, 1], pmax)
    best: tuple[float, int, int] | None = None
    if items.size:
        w = (pr.seg[items + 1] - pr.seg[items]).astype(float)
        tot = float(w.sum())
        for a in range(NP):
            lo, hi = pr.R[items, a, 0], pr.R[items, a, 1]
            t = np.unique(np.concatenate([lo, hi + 1]))
            t = t[(t > clo[a]) & (t <= chi[a])]
            if t.size == 0:
                continue
            ol, oh = np.argsort(lo), np.argsort(hi)
            cl = np.r_[0.0, np.cumsum(w[ol])]
            ch = np.r_[0.0, np.cumsum(w[oh])]
            wl = cl[np.searchsorted(lo[ol], t, side="left")]  # lo < t: on the left
            wr = tot - ch[np.searchsorted(hi[oh], t, side="left")]  # hi >= t: on the right
            cost = np.maximum(wl, wr) + 0.1 * (wl + wr)
            i = int(np.argmin(cost))
            if max(wl[i], wr[i]) < tot and (best is None or cost[i] < best[0]):
                best = (float(cost[i]), a, int(t[i]))
    if best is not None:
        return best[1], best[2]
    return midpoint_split(leaf.cell, pmax)


def midpoint_split(cell: IntArray, pmax: IntArray) -> tuple[int, int] | None:
    """(axis, threshold) at the middle of the p cell's widest coordinate relative to the input
    box (``pmax``): the right half is p_axis >= threshold. None: the cell is a single point."""
    clo = np.maximum(cell[:, 0], -pmax)
    chi = np.minimum(cell[:, 1], pmax)
    width = (chi - clo).astype(float) / np.maximum(2 * pmax, 1).astype(float)
    a = int(np.argmax(width))
    if chi[a] <= clo[a]:
        return None
    return a, int((clo[a] + chi[a] + 1) // 2)


def shared_tree(
    pr: PolyRows,
    set_items: list[IntArray],
    names: list[str],
    costs: LawCosts,
    xi_first: int,
    target: int = LEAF_TARGET,
    max_leaves: int = MAX_LEAVES,
    max_bytes: int | None = None,
) -> tuple[tuple[TreeSet, ...], IntArray]:
    """The sets' TreeSets over one shared tree (same nodes and leaves, a list per set and
    leaf), grown best-first on the leaves' bounds (``leaf_lists``) until the worst is at most
    ``target``, the tree has ``max_leaves`` leaves, or its tables (``tree_bytes``) would exceed
    ``max_bytes``. A leaf that ``MAX_STALL`` splits in a row have not lowered stays a leaf (its
    bound is then final) and the growth goes on with the next: the static bound is the worst
    such leaf, and the others shorten the searches of their states. ``set_items`` in the
    C numbering; the X^I set's items (set 0) are returned as piece numbers (less ``xi_first``).
    Also every leaf's bound (instructions of its lists, without the descent)."""
    root_cell = p_box(pr.qmax)
    lists, bound = leaf_lists(pr, set_items, root_cell, costs)
    tree = _Tree([], [], [], {}, {})
    leaves: dict[int, _Leaf] = {}
    heap = [(-bound, 0)]  # by the bound with the descent
    leaves[0] = _Leaf(root_cell, lists, bound, 0, 0, 0)
    serial = 1
    entries = sum(x.size for x in lists)
    while heap and len(leaves) < max_leaves:
        _, code = heapq.heappop(heap)
        leaf = leaves[code]
        if leaf.bound + costs.nodes * leaf.depth <= target:
            break
        cut = _split_shared(pr, leaf) if leaf.depth < SHARED_MAX_DEPTH else None
        if cut is None or leaf.stall >= MAX_STALL:
            continue  # this leaf cannot be lowered: its bound is final
        halves = _halves(pr, leaf, cut, costs)
        grown = (
            entries + sum(x.size for h in halves for x in h.lists) - sum(x.size for x in leaf.lists)
        )
        if max_bytes is not None and (
            tree_bytes(len(tree.axis) + 1, len(leaves) + 1, grown, len(set_items)) > max_bytes
        ):
            break  # the flash allowance is spent
        entries = grown
        a, thr = cut
        node = len(tree.axis)
        tree.axis.append(a)
        tree.thr.append(thr)
        tree.child.append([0, 0])
        tree.link(code, node)
        del leaves[code]
        for side, half in enumerate(halves):
            tree.parent[serial] = (node, side)
            leaves[serial] = dataclasses.replace(half, code=serial)
            heapq.heappush(heap, (-(half.bound + costs.nodes * half.depth), serial))
            serial += 1
    order = sorted(leaves)
    for num, code in enumerate(order):
        tree.link(code, -(num + 1))
    axis = np.array(tree.axis, dtype=np.int64)
    thrs = np.array(tree.thr, dtype=np.int64)
    child = np.array(tree.child, dtype=np.int64).reshape(-1, 2)
    out = []
    for s, items in enumerate(set_items):
        per = [leaves[c].lists[s] for c in order]
        start = np.r_[0, np.cumsum([x.size for x in per])].astype(np.int64)
        flat = np.concatenate(per).astype(np.int64) if per else np.zeros(0, np.int64)
        shift = xi_first if s == 0 else 0
        n_rows = _rows_of(pr, items)
        g = TreeSet(
            names[s], items - shift, n_rows, tree.root, axis, thrs, child, start, flat - shift
        )
        out.append(g)
    return tuple(out), np.array([leaves[c].bound for c in order], dtype=np.int64)


def _halves(pr: PolyRows, leaf: _Leaf, cut: tuple[int, int], costs: LawCosts) -> list[_Leaf]:
    """The two leaves of a split (p[axis] < threshold: the left one), with their lists and
    bounds; a half whose bound is not below its parent's counts one more stalled split."""
    a, thr = cut
    out = []
    for side in (0, 1):
        cell = leaf.cell.copy()
        if side == 0:
            cell[a, 1] = thr - 1
        else:
            cell[a, 0] = thr
        sub, b = leaf_lists(pr, leaf.lists, cell, costs)
        stall = leaf.stall + 1 if b >= leaf.bound else 0
        out.append(_Leaf(cell, sub, b, leaf.depth + 1, stall, -1))
    return out


def pruned_shared(
    index: LawIndex,
    pr: PolyRows,
    polys: tuple[list[Polytope], list[Polytope]],
    quant: Quantizer,
    costs: LawCosts = DEFAULT_COSTS,
) -> LawIndex:
    """The shared tree's lists without the polytopes that miss their leaf cell (one LP per
    entry, ``prune_leaves``; ``polys``: the regions, the X^I pieces) and the leaf bounds
    recomputed on them."""
    sets = tuple(prune_leaves(g, polys[0 if s else 1], quant) for s, g in enumerate(index.sets))
    g0 = sets[0]
    cells = leaf_cells(g0)
    R = index.region_box.shape[0]
    bound = np.zeros(g0.n_leaves, dtype=np.int64)
    for leaf in range(g0.n_leaves):
        for items in leaf_lists_c(sets, leaf, R):
            if items.size:
                cw = cell_work(pr, items, cells[leaf])
                bound[leaf] += set_work(pr, cw, cells[leaf], costs)
    return dataclasses.replace(index, sets=sets, leaf_bound=bound)


def shared_bound(index: LawIndex, costs: LawCosts = DEFAULT_COSTS) -> dict[str, Any]:
    """The static worst case of one complete search over the shared tree: the fixed part,
    every set's cost, and the most of (descent + lists) over the leaves (``leaf_bound``, priced
    at ``DEFAULT_COSTS`` when the tree was grown)."""
    if index.leaf_bound is None:
        raise ValueError("the index has no shared tree (etcgen.law.tables.point_location)")
    g = index.sets[0]
    depth = tree_depths(g)
    per_leaf = index.leaf_bound + costs.nodes * depth
    worst = int(np.argmax(per_leaf))
    n_sets = len(index.sets)
    listed = [int(x.leaf_start[worst + 1] - x.leaf_start[worst]) for x in index.sets]
    return {
        "instructions": int(costs.fixed + costs.sets * n_sets + per_leaf[worst]),
        "worst_leaf": worst,
        "worst_leaf_depth": int(depth[worst]),
        "worst_leaf_candidates": listed,
        "max_depth": int(depth.max(initial=0)),
        "costs": costs.as_dict(),
    }


#: Bytes of the index per list entry (uint16 polytope number), per list start (uint16, one per
#: set and leaf) and per node (threshold int32, children 2 x int16, axis uint8).
ENTRY_BYTES, START_BYTES, NODE_BYTES = 2, 2, 9


def index_bytes(index: LawIndex) -> int:
    """Flash of the index's tables (nodes, list starts and list entries), from above."""
    g = index.sets[0]
    entries = sum(int(x.leaf_items.size) for x in index.sets)
    return tree_bytes(int(g.axis.size), g.n_leaves, entries, len(index.sets))


def tree_bytes(nodes: int, leaves: int, entries: int, n_sets: int) -> int:
    """Flash of a shared tree of this size: its nodes, a list start per set and leaf (and the
    end), and its list entries."""
    return ENTRY_BYTES * entries + START_BYTES * n_sets * (leaves + 1) + NODE_BYTES * nodes


def tree_depths(g: TreeSet) -> IntArray:
    """Nodes descended to reach every leaf."""
    out = np.zeros(g.n_leaves, dtype=np.int64)
    stack = [(int(g.root), 0)]
    while stack:
        node, d = stack.pop()
        if node < 0:
            out[-node - 1] = d
            continue
        stack += [(int(g.child[node, 0]), d + 1), (int(g.child[node, 1]), d + 1)]
    return out


def _rows_of(pr: PolyRows, items: IntArray) -> IntArray:
    return (pr.seg[items + 1] - pr.seg[items]).astype(np.int64)
