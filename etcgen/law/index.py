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
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from etcgen.geometry import LPStatus, Polytope, ReusableLP
from etcgen.synthesis.augmented import I_R, I_TH, NXB

if TYPE_CHECKING:
    from etcgen.law.tables import Quantizer

IntArray = NDArray[np.int64]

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

    def leaf_of(self, P: IntArray) -> IntArray:
        """Leaf of derived coordinates P (states, 6), as the C code descends."""
        node = np.full(P.shape[0], self.root, dtype=np.int64)
        for _ in range(MAX_DEPTH + 1):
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
            for g in self.leaf_items[self.leaf_start[leaf] : self.leaf_start[leaf + 1]]:
                M[leaf, pos[int(g)]] = True
        return M

    def stats(self) -> dict[str, Any]:
        counts = np.diff(self.leaf_start)
        rows_of = dict(zip(self.items.tolist(), self.rows.tolist(), strict=True))
        ls = self.leaf_start
        per_leaf = [
            sum(rows_of[int(g)] for g in self.leaf_items[ls[i] : ls[i + 1]])
            for i in range(self.n_leaves)
        ]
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

    def stats(self) -> dict[str, Any]:
        """Tree figures and the static worst case of one call (``law_cost.static_bound``):
        every listed box of the visited leaves tested, the rows of the boxes that share the
        heaviest point of the leaf's cell evaluated in full; instructions at the measured
        ``law_cost.DEFAULT_COSTS``. ``crude_rows``: all rows of all listed candidates."""
        from etcgen.law.cost import DEFAULT_COSTS, static_bound

        per = [g.stats() for g in self.sets]
        bound = static_bound(self, self.qmax, DEFAULT_COSTS)
        for s, b in zip(per, bound["per_set"], strict=True):
            s["heaviest_point_rows"] = b["max_counts"]["rows"]
        return {
            "per_set": per,
            "box_order": [P_NAMES[a] for a in self.box_perm],
            "largest_candidate_list": max(s["max_candidates"] for s in per),
            "worst_case_candidates": bound["counts"]["candidates"],
            "worst_case_rows": bound["counts"]["rows"],
            "crude_rows": int(sum(s["max_rows"] for s in per)),
            "static_bound": {k: bound[k] for k in ("instructions", "counts", "costs")},
            "nodes": int(sum(s["nodes"] for s in per)),
            "leaves": int(sum(s["leaves"] for s in per)),
            "entries": int(sum(s["entries"] for s in per)),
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
    pm = float(qmax[I_TH] + qmax[I_R])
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
        for k in g.leaf_items[g.leaf_start[leaf] : g.leaf_start[leaf + 1]].tolist():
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
    return LawIndex(tuple(sets), perm, _box16(Rr, perm), _box16(Rx, perm), quant.qmax.copy())
