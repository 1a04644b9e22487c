"""Oblique (hyperplane) search trees per level set against the law's k-d indexes.

Run:  python benchmarks/bench_tree.py [--artifact small|default] [--controller FILE] [--leaf N]
      [--states N] [--set-seconds S] [--results]

A measurement only: the C law (templates/etc_law.c.j2) and its model are unchanged. Per level
set (the X^I pieces, then the regions of each level) a binary tree is grown whose node tests are
hyperplanes of the candidate polytopes themselves (Tøndel, Johansen and Bemporad): at a node the
candidates' facets (of each polytope's projection onto q, from its quantised integer rows) are
rounded to nodes ``s = a.q + c`` (a int16, c a 27-bit mantissa times 2^k, int64 sum; s >= 0:
right) and the one that best balances the candidates (max(left, right), duplicates counted at a
quarter) is taken; a polytope goes to a side when it meets it, both if the node cuts it, decided
by LPs (clarabel, ``etcgen.geometry``) on its relaxed integer rows restricted to the cell. The
LPs are lazy: sampled points of each candidate in the cell (hit-and-run and LP optima) bound
every facet's score from below, and only the facet with the lowest bound is decided, until the
lowest is exact. Overlapping regions of a level leave cells where no facet makes both sides
smaller; there the separating hyperplanes of pairs of candidates that do not meet in the cell
(their Farkas multipliers, HiGHS) are tried, then at most ``WEAK_MAX`` splits in a row that
only make one side smaller. Leaves hold at most ``--leaf`` candidates, in search order (more
where none of this helps: a point shared by more candidates).

The polytopes are the quantised integer rows the C code evaluates (``etcgen.law.tables``), not
the float polytopes: region k accepts q when its box test passes, every state row has
V = W q + C 2^k >= 0 and the du interval [max lower, min upper] (V >> sh, clipped to the du box)
is non-empty. Its real relaxation in (q, du) (the shifts exact, the clip a bound on du) contains
every q the C code accepts, so an LP that certifies the relaxation infeasible in a cell (rows
loosened by ``LP_SLACK``) proves that no state of the cell is accepted: a leaf's list is a
superset of the polytopes its states can hit and the law's result is unchanged. The benchmark
checks that on states (uniform in the input box, in the regions, near their facets): per state
and level the first polytope in search order that holds, the level and the region the law picks
(the widest interval) from the tree's lists against ``LawModel(full_scan=True)``.

Side by side with the shipped index (one shared k-d tree, lists ended by covers,
``etcgen.law.cost.static_bound``) and per-set k-d trees over the boxes
(``etcgen.law.index.build_index``), at the measured per-operation costs
(``etcgen.law.index.DEFAULT_COSTS``):

* worst-case instructions of one complete search (no work budget): the fixed part and, per
  set, its overhead and its worst leaf (descent plus list), summed over the sets a call can
  search. A hyperplane node is priced as one row (``DEFAULT_COSTS.rows``: the measured cost of
  a 5-coefficient dot product with its constant, kind and exit tests; an axis node costs
  ``nodes``). A leaf's list is priced three ways: "all rows" (every candidate's box test, pass
  and every row); "cert" (``index.set_work`` over the bounding box of the leaf's cell, 12 LPs:
  the box tests to their first coordinate outside, the heaviest point of the passed boxes,
  rows up to the exit certified over the box; the k-d bounds use the same function); "row
  masks" (every candidate's box test and pass, and only its rows the cell leaves undecided, one
  LP per row over the cell and the candidate's box: a state row that holds there, a du row the
  clip to the du box makes inert, are skipped; the C code would store a mask per entry);
* depth, nodes, leaves and list entries, flash bytes of the index (a hyperplane node: 5 int16
  coefficients, a 32-bit constant word, two int16 children; a leaf: its uint16 list start, an
  entry: a uint16 polytope number; the shipped index as emitted, ``codegen.law_c``), and the
  law's total table bytes with the index replaced;
* build seconds (the shipped index: ``tables.point_location``; per-set k-d trees with their
  pruning LPs; the hyperplane trees with their projections, samples and LPs).
"""

from __future__ import annotations

import argparse
import heapq
import sys
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import results  # benchmarks/results.py: --results writes docs/results.md
from numpy.typing import NDArray

from etcgen.codegen.law_c import index_tables, law_layout
from etcgen.config import ThrottleParams, load_params
from etcgen.geometry import LPStatus, Polytope, ReusableLP
from etcgen.law.cost import static_bound
from etcgen.law.index import (
    BOX_OFFSET,
    BOX_SHIFT,
    DEFAULT_COSTS,
    KIND_LOWER,
    KIND_STATE,
    KIND_UPPER,
    NP,
    PolyRows,
    build_index,
    cell_work,
    projection_boxes,
    set_work,
    tree_depths,
)
from etcgen.law.model import LawModel
from etcgen.law.tables import LawTables, build_tables, point_location, poly_rows, quantizer
from etcgen.law.vectors import facet_states, uniform_states
from etcgen.synthesis.artifact import ControllerArtifact, load
from etcgen.synthesis.augmented import I_R, I_TH, NXB
from etcgen.synthesis.controller import cached_synthesis, synthesize

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Relaxed rows (unit norm in the scaled variables y = q / qmax, v = du / du_max) are loosened by
#: this, so that an LP's infeasibility certificate is never a rounding artefact (1e-7 of the
#: input range is about 20 quanta of q).
LP_SLACK = 1e-7
#: A side holds a polytope when the LP optimum of the node's normalised s reaches -SIDE_SLACK.
SIDE_SLACK = 1e-7
#: Node coefficients (int16) and the constant's mantissa (the constant word: 27 bits and a
#: 5-bit exponent k, c = C 2^k).
COEF_MAX = 2**15 - 1
CONST_BITS = 27
#: Depth limit of a tree (the LPs keep one slot per node of the path).
MAX_DEPTH = 40
#: Sampled points per polytope and cell, used only to rank the candidate nodes (the LPs decide):
#: at the root, and at least this many before a node is ranked (hit-and-run in the cell).
SAMPLES = 24
MIN_SAMPLES = 6
#: Random directions of the LP optima among a polytope's root samples; samples kept per side.
EXTREME_RANDOM = 8
SAMPLE_MAX = 64
#: Candidate nodes ranked per tree node at most (a random subset of the candidates' facets) ...
RANKED_MAX = 600
#: ... of which at most EXACT_MAX are decided with LPs (lazily, see ``_best_split``).
EXACT_MAX = 24
#: A node whose one side keeps every candidate (a weak split: it only narrows the cell) is
#: taken at most WEAK_MAX times in a row on a path, where no split makes both sides smaller.
WEAK_MAX = 4
#: Where no facet makes both sides smaller, separators of pairs of members are tried (cells of
#: at most SEP_MEMBERS members, SEP_PAIRS random pairs).
SEP_MEMBERS = 64
SEP_PAIRS = 48
#: Ranking: max(left, right) + DUP_WEIGHT * (left + right - n), as the k-d trees.
DUP_WEIGHT = 0.25
#: Bytes of a hyperplane node (5 int16, 32-bit constant word, 2 int16 children), a leaf's list
#: start and a list entry (uint16).
NODE_BYTES = 5 * 2 + 4 + 2 * 2
LEAF_BYTES = 2
ENTRY_BYTES = 2


# ---- the polytopes of the integer rows ----------------------------------------------------------


@dataclass
class RelaxedPoly:
    """A polytope's real relaxation in z = (y, v) (y = q / qmax, v = du quanta / du_max_q):
    A z <= b (unit rows, loosened), its node candidates (a.q + c >= 0 inside) and an LP."""

    A: Array
    b: Array
    node_a: IntArray  # (f, 5) int16 coefficients on q
    node_c: IntArray  # (f,) constants c = C 2^k
    lp: ReusableLP = field(repr=False)


def relaxed_rows(pr: PolyRows, k: int) -> tuple[Array, Array]:
    """A z <= b of polytope k (C numbering): box codes, state rows, du rows, |v| <= 1."""
    qmax = pr.qmax.astype(float)
    top = float(pr.du_max_q)
    rows: list[Array] = []
    rhs: list[float] = []
    a, b = int(pr.seg[k]), int(pr.seg[k + 1])
    for i in range(a, b):
        wy = pr.W[i].astype(float) * qmax
        c2k = float(pr.C2k[i])
        kind = int(pr.kind[i])
        if kind == KIND_STATE:  # W q + C 2^k >= 0
            rows.append(np.r_[-wy, 0.0])
            rhs.append(c2k)
        elif kind == KIND_UPPER:  # du 2^sh <= V
            rows.append(np.r_[-wy, 2.0 ** int(pr.sh[i]) * top])
            rhs.append(c2k)
        else:  # du 2^sh >= V
            assert kind == KIND_LOWER
            rows.append(np.r_[wy, -(2.0 ** int(pr.sh[i])) * top])
            rhs.append(-c2k)
    # the box test: q in the box the codes admit, r - theta in its code range
    qb = pr.qbox[k].astype(float)
    for j in range(NXB):
        e = np.zeros(NXB + 1)
        e[j] = 1.0
        rows += [e, -e]
        rhs += [qb[j, 1] / qmax[j], -qb[j, 0] / qmax[j]]
    pos = int(np.flatnonzero(pr.perm == NXB)[0])
    lo5 = float((int(pr.box[k, pos, 0]) << BOX_SHIFT) - BOX_OFFSET)
    hi5 = float(((int(pr.box[k, pos, 1]) + 1) << BOX_SHIFT) - 1 - BOX_OFFSET)
    e = np.zeros(NXB + 1)
    e[I_R], e[I_TH] = qmax[I_R], -qmax[I_TH]
    rows += [e, -e]
    rhs += [hi5, -lo5]
    for s in (1.0, -1.0):
        e = np.zeros(NXB + 1)
        e[NXB] = s
        rows.append(e)
        rhs.append(1.0)
    A, bb = np.array(rows), np.array(rhs)
    n = np.linalg.norm(A, axis=1)
    return A / n[:, None], bb / n + LP_SLACK


def node_form(g: Array, d: float, qmax: Array) -> tuple[IntArray, int] | None:
    """The node s = a.q + c (a int16, c = C 2^k) of the facet g.y <= d (y = q / qmax), s >= 0
    on the inside; None if the facet does not involve q."""
    w = -g / qmax  # s ~ w.q + d
    top = float(np.abs(w).max())
    if top == 0.0:
        return None
    lam = COEF_MAX / top
    a = np.round(w * lam).astype(np.int64)
    c = d * lam
    k = max(0, int(np.ceil(np.log2(abs(c) + 1.0))) - (CONST_BITS - 1)) if c else 0
    return a, round(c / 2.0**k) * 2**k


def relaxed_polys(pr: PolyRows, ids: IntArray) -> list[RelaxedPoly]:
    """The relaxations of polytopes ``ids`` (C numbering) and their node candidates: the
    facets of their projection onto y (Fourier-Motzkin on v, redundant rows removed)."""
    qmax = pr.qmax.astype(float)
    out = []
    for k in ids.tolist():
        A, b = relaxed_rows(pr, int(k))
        proj = Polytope(A, b).eliminate_last()
        forms = [node_form(g, d, qmax) for g, d in zip(proj.A, proj.b, strict=True)]
        ok = [f for f in forms if f is not None]
        na = np.array([f[0] for f in ok], dtype=np.int64).reshape(-1, NXB)
        nc = np.array([f[1] for f in ok], dtype=np.int64)
        slots = np.zeros((MAX_DEPTH, NXB + 1))
        lp = ReusableLP(np.vstack([A, slots]), np.r_[b, np.ones(MAX_DEPTH)])
        out.append(RelaxedPoly(A, b, na, nc, lp))
    return out


# ---- the tree -------------------------------------------------------------------------------


@dataclass
class HyperTree:
    """One set's tree. child[n] = (left, right): >= 0 a node, < 0 the leaf -(l + 1); the
    lists hold positions in the set's search order."""

    a: IntArray  # (nodes, 5)
    c: IntArray  # (nodes,)
    child: IntArray  # (nodes, 2)
    leaf_start: IntArray
    leaf_items: IntArray
    leaf_depth: IntArray
    leaf_cells: list[tuple[Array, Array]]  # per leaf: G y <= h of its path (unit rows)
    seconds: float
    capped: bool = False  # the time cap left cells of more than the leaf size unsplit

    @property
    def n_leaves(self) -> int:
        return int(self.leaf_start.size - 1)

    def leaf_of(self, Q: IntArray) -> IntArray:
        """Leaf of quantised states Q (n, 5): s = a.q + c in int64, s >= 0 right."""
        node = np.zeros(Q.shape[0], dtype=np.int64) if self.a.size else -np.ones(Q.shape[0], int)
        while True:
            inner = np.flatnonzero(node >= 0)
            if inner.size == 0:
                return -node - 1
            n = node[inner]
            s = (Q[inner] * self.a[n]).sum(axis=1) + self.c[n]
            node[inner] = self.child[n, (s >= 0).astype(np.int64)]


def _scaled(a: IntArray, c: int, qmax: Array) -> tuple[Array, float, float]:
    """The node in y: s = (a qmax).y + c, and its norm."""
    g = a.astype(float) * qmax
    return g, float(c), float(np.linalg.norm(g))


def _side_rows(a: IntArray, c: int, qmax: Array, right: bool) -> tuple[Array, float]:
    """The relaxed cell row of one side: s >= 0 (right) or s <= 0 (left; the C side is
    s <= -1), unit norm in y, loosened by LP_SLACK."""
    g, cc, n = _scaled(a, c, qmax)
    if right:
        return -g / n, cc / n + LP_SLACK
    return g / n, -cc / n + LP_SLACK


def _lp(poly: RelaxedPoly, cell: list[tuple[Array, float]], obj: Array) -> tuple[str, Any]:
    """min obj.y over the polytope in the cell: ("inf", None), ("opt", (value, y)) or
    ("fail", None)."""
    m = poly.A.shape[0]
    A = np.vstack([poly.A, np.zeros((MAX_DEPTH, NXB + 1))])
    b = np.r_[poly.b, np.ones(MAX_DEPTH)]
    for i, (g, h) in enumerate(cell):
        A[m + i, :NXB] = g
        b[m + i] = h
    res = poly.lp.solve(np.r_[obj, 0.0], b=b, A=A)
    if res.status is LPStatus.INFEASIBLE:
        return "inf", None
    if res.status is LPStatus.OPTIMAL and res.x is not None:
        return "opt", (float(res.value), np.asarray(res.x)[:NXB])
    return "fail", None


def _sample(
    poly: RelaxedPoly,
    cell: list[tuple[Array, float]],
    rng: np.random.Generator,
    extremes: bool = False,
) -> Array:
    """Points of the polytope in the cell (y only), for ranking: SAMPLES by hit-and-run
    (none if it is too thin) and, with ``extremes``, the LP optima in the directions +-q_j,
    +-(r - theta) and EXTREME_RANDOM random ones (thin polytopes: hit-and-run misses their
    far ends)."""
    A = np.vstack([poly.A] + [np.r_[g, 0.0][None, :] for g, _ in cell])
    b = np.r_[poly.b, [h for _, h in cell]]
    pts = [np.zeros((0, NXB))]
    try:
        S = Polytope(A, b).sample_hit_and_run(SAMPLES, rng, burn_in=15, thin=2, n_chains=8)
        pts.append(S[:, :NXB])
    except ValueError:
        pass
    if extremes:
        dirs = [np.eye(NXB)[j] * sg for j in range(NXB) for sg in (1.0, -1.0)]
        e = np.zeros(NXB)
        e[I_R], e[I_TH] = 1.0, -1.0
        dirs += [e, -e, *rng.standard_normal((EXTREME_RANDOM, NXB))]
        for d in dirs:
            st, val = _lp(poly, cell, d / np.linalg.norm(d))
            if st == "opt":
                pts.append(val[1][None, :])
    return np.vstack(pts)


def grow_tree(
    polys: list[RelaxedPoly],
    qmax: Array,
    leaf_max: int,
    rng: np.random.Generator,
    seconds: float = 0.0,
) -> HyperTree:
    """The hyperplane tree of one set (polys in search order), grown best-first (the cell
    with the most candidates is split next); with ``seconds`` > 0 the cells still open when
    that time is spent stay leaves (``capped``)."""
    t0 = time.perf_counter()
    a_l: list[IntArray] = []
    c_l: list[int] = []
    child: list[list[int]] = []
    leaves: list[tuple[IntArray, int, list[tuple[Array, float]]]] = []
    members0 = [(p, _sample(polys[p], [], rng, extremes=True)) for p in range(len(polys))]
    # per open cell: members [(position, samples y)], cell rows, depth, parent slot, weak
    # splits in a row; the heap orders the cells by their number of members
    Cell = list[tuple[Array, float]]
    cells: dict[int, tuple[list[tuple[int, Array]], Cell, int, tuple[int, int], int]]
    cells = {0: (members0, [], 0, (-1, 0), 0)}
    heap = [(-len(members0), 0)]
    serial = 1
    capped = False

    def attach(slot: tuple[int, int], target: int) -> None:
        if slot[0] >= 0:
            child[slot[0]][slot[1]] = target

    while heap:
        _, code = heapq.heappop(heap)
        members, cell, depth, slot, weak = cells.pop(code)
        n = len(members)
        split = None
        late = seconds > 0 and time.perf_counter() - t0 > seconds
        capped |= late and n > leaf_max
        if n > leaf_max and depth < MAX_DEPTH and not late:
            split = _best_split(polys, members, cell, qmax, rng, weak < WEAK_MAX)
        if split is None:
            pos = np.array(sorted(p for p, _ in members), dtype=np.int64)
            leaves.append((pos, depth, cell))
            attach(slot, -len(leaves))
            continue
        a, c, sides = split
        n_side = [sum(1 for *_, sd in sides if sd[j]) for j in (0, 1)]
        node = len(a_l)
        a_l.append(a)
        c_l.append(c)
        child.append([0, 0])
        attach(slot, node)
        for right in (False, True):
            sub = [(p, S) for p, S, side in sides if side[int(right)]]
            sub_cell = [*cell, _side_rows(a, c, qmax, right)]
            w = weak + 1 if max(n_side) == n else 0
            cells[serial] = (sub, sub_cell, depth + 1, (node, int(right)), w)
            heapq.heappush(heap, (-len(sub), serial))
            serial += 1
    if not a_l:  # a single leaf: the root
        child = []
    start = np.r_[0, np.cumsum([p.size for p, _, _ in leaves])].astype(np.int64)
    return HyperTree(
        np.array(a_l, dtype=np.int64).reshape(-1, NXB),
        np.array(c_l, dtype=np.int64),
        np.array(child, dtype=np.int64).reshape(-1, 2),
        start,
        np.concatenate([p for p, _, _ in leaves]).astype(np.int64),
        np.array([d for _, d, _ in leaves], dtype=np.int64),
        [
            (np.array([g for g, _ in cl]).reshape(-1, NXB), np.array([h for _, h in cl]))
            for _, _, cl in leaves
        ],
        time.perf_counter() - t0,
        capped,
    )


Sides = list[tuple[int, Array, tuple[bool, bool]]]


def _best_split(
    polys: list[RelaxedPoly],
    members: list[tuple[int, Array]],
    cell: list[tuple[Array, float]],
    qmax: Array,
    rng: np.random.Generator,
    weak: bool,
) -> tuple[IntArray, int, Sides] | None:
    """The node of a cell: the members' facets that make both sides smaller, else separators
    of pairs of members (``_separators``), else (``weak``) a facet that makes one side
    smaller. Returns the node and the members' sides with their samples, None if none."""
    samples = [
        S if S.shape[0] >= MIN_SAMPLES else np.vstack([S, _sample(polys[p], cell, rng)])
        for p, S in members
    ]
    pos = [p for p, _ in members]
    A = np.vstack([polys[p].node_a for p in pos])
    C = np.concatenate([polys[p].node_c for p in pos])
    A = np.unique(np.column_stack([A, C]), axis=0)
    if A.shape[0] > RANKED_MAX:
        A = A[rng.choice(A.shape[0], RANKED_MAX, replace=False)]
    got = _choose(polys, pos, samples, cell, A, qmax, False)
    if got is None and len(pos) <= SEP_MEMBERS:
        S = _separators(polys, pos, cell, qmax, rng)
        if S.shape[0]:
            got = _choose(polys, pos, samples, cell, S, qmax, False)
    if got is None and weak:
        got = _choose(polys, pos, samples, cell, A, qmax, True)
    return got


def _choose(
    polys: list[RelaxedPoly],
    pos: list[int],
    samples: list[Array],
    cell: list[tuple[Array, float]],
    AC: IntArray,
    qmax: Array,
    weak: bool,
) -> tuple[IntArray, int, Sides] | None:
    """The best of the candidate nodes AC (rows a, c), lazily exact: a member's sampled
    points in the cell show sides it certainly reaches, so the sampled score is a lower
    bound of the exact one; the candidate with the lowest bound is decided by LPs (their
    optima join the samples, raising the others' bounds) until the lowest bound is an exact
    score or EXACT_MAX candidates were decided (then the best decided one). Progress:
    max(left, right) < n (``weak``: min < n)."""
    n = len(pos)
    A, C = AC[:, :NXB], AC[:, NXB]
    G = A.astype(float) * qmax
    Cf = C.astype(float)
    exact: dict[int, tuple[float, Sides]] = {}
    while True:
        counts = np.array([S.shape[0] for S in samples])
        has = counts > 0
        left = np.zeros((A.shape[0], n), dtype=bool)
        right = np.zeros((A.shape[0], n), dtype=bool)
        if has.any():
            Y = np.vstack([S for S in samples if S.shape[0]])
            sv = G @ Y.T + Cf[:, None]
            starts = np.r_[0, np.cumsum(counts[has])[:-1]]
            left[:, has] = np.logical_or.reduceat(sv < 0, starts, axis=1)
            right[:, has] = np.logical_or.reduceat(sv >= 0, starts, axis=1)
        nl, nr = left.sum(axis=1), right.sum(axis=1)
        lb = np.maximum(nl, nr) + DUP_WEIGHT * (nl + nr - n)
        lb = np.where((np.minimum(nl, nr) if weak else np.maximum(nl, nr)) < n, lb, np.inf)
        for i, (sc, _) in exact.items():
            lb[i] = sc
        i = int(np.argmin(lb))
        if not np.isfinite(lb[i]) or i in exact or len(exact) >= EXACT_MAX:
            break
        sides, samples = _decide(polys, pos, samples, cell, A[i], int(C[i]), qmax)
        nL = sum(1 for _, _, sd in sides if sd[0])
        nR = sum(1 for _, _, sd in sides if sd[1])
        score = max(nL, nR) + DUP_WEIGHT * (nL + nR - n)
        exact[i] = (score if (min(nL, nR) if weak else max(nL, nR)) < n else np.inf, sides)
    done = [(sc, i) for i, (sc, _) in exact.items() if np.isfinite(sc)]
    if not done:
        return None
    _, i = min(done)
    return A[i], int(C[i]), exact[i][1]


def _separators(
    polys: list[RelaxedPoly],
    pos: list[int],
    cell: list[tuple[Array, float]],
    qmax: Array,
    rng: np.random.Generator,
) -> IntArray:
    """Nodes (rows a, c) separating pairs of members that do not meet in the cell (at most
    SEP_PAIRS random pairs): the Farkas multipliers of their empty intersection (an LP, HiGHS)
    give h with h.y <= beta_a on the first in the cell and h.y >= beta_b > beta_a on the
    second; the node is the middle hyperplane."""
    from scipy.optimize import linprog

    pairs = [(i, j) for i in range(len(pos)) for j in range(i + 1, len(pos))]
    if len(pairs) > SEP_PAIRS:
        pairs = [pairs[k] for k in rng.choice(len(pairs), SEP_PAIRS, replace=False)]
    Gc = np.array([np.r_[g, 0.0] for g, _ in cell]).reshape(-1, NXB + 1)
    hc = np.array([h for _, h in cell])
    out = []
    for i, j in pairs:
        Aa = np.vstack([polys[pos[i]].A, Gc])
        ba = np.r_[polys[pos[i]].b, hc]
        Ab, bb = polys[pos[j]].A, polys[pos[j]].b
        ma, mb = Aa.shape[0], Ab.shape[0]
        Aeq = np.zeros((NXB + 2, ma + mb))
        Aeq[:NXB, :ma], Aeq[:NXB, ma:] = Aa[:, :NXB].T, Ab[:, :NXB].T
        Aeq[NXB, :ma], Aeq[NXB + 1, ma:] = Aa[:, NXB], Ab[:, NXB]
        res = linprog(
            np.ones(ma + mb),
            A_ub=np.r_[ba, bb][None, :],
            b_ub=[-1.0],
            A_eq=Aeq,
            b_eq=np.zeros(NXB + 2),
            method="highs",
        )
        if res.status != 0:
            continue  # they meet (or the LP failed): no separator
        lam = res.x
        h = lam[:ma] @ Aa[:, :NXB]
        beta_a, beta_b = float(lam[:ma] @ ba), -float(lam[ma:] @ bb)
        f = node_form(h, 0.5 * (beta_a + beta_b), qmax)
        if f is not None:
            out.append(np.r_[f[0], f[1]])
    return np.array(out, dtype=np.int64).reshape(-1, NXB + 1)


def _decide(
    polys: list[RelaxedPoly],
    pos: list[int],
    samples: list[Array],
    cell: list[tuple[Array, float]],
    a: IntArray,
    c: int,
    qmax: Array,
) -> tuple[Sides, list[Array]]:
    """Per member that meets the cell, (position, its samples of the side, (left, right))
    once per side it reaches: a side its samples show, else the LP of the side (its optimum
    a new sample). Also the members' samples with the LP optima added."""
    g, cc, norm = _scaled(a, c, qmax)
    out: Sides = []
    grown: list[Array] = []
    for p, S in zip(pos, samples, strict=True):
        s = S @ g + cc if S.shape[0] else np.zeros(0)
        SL, SR = S[s < 0], S[s >= 0]
        L, R = SL.shape[0] > 0, SR.shape[0] > 0
        if not L:  # min s over the polytope in the cell
            L, y = _reach(polys[p], cell, g / norm, cc / norm)
            if y is not None:
                SL = np.vstack([SL, y[None, :]])
        if not R:  # max s
            R, y = _reach(polys[p], cell, -g / norm, -cc / norm)
            if y is not None:
                SR = np.vstack([SR, y[None, :]])
        if L:
            out.append((p, SL[-SAMPLE_MAX:], (True, False)))
        if R:
            out.append((p, SR[-SAMPLE_MAX:], (False, True)))
        grown.append(np.vstack([SL, SR])[-2 * SAMPLE_MAX :])
    return out, grown


def _reach(
    poly: RelaxedPoly, cell: list[tuple[Array, float]], g: Array, cc: float
) -> tuple[bool, Array | None]:
    """Whether the polytope in the cell reaches g.y + cc <= SIDE_SLACK (unit g), and the
    minimiser (a point of that side)."""
    st, val = _lp(poly, cell, g)
    if st == "inf":
        return False, None
    if st == "fail":
        return True, None
    v, y = val
    return v + cc <= SIDE_SLACK, y if v + cc <= SIDE_SLACK else None


def _log(msg: str) -> None:
    """Progress on stderr (not part of the results)."""
    print(f"[{time.strftime('%H:%M:%S')}] {msg}", file=sys.stderr, flush=True)


def build_trees(
    t: LawTables, leaf_max: int, seed: int = 3, seconds: float = 0.0
) -> tuple[list[HyperTree], list[list[RelaxedPoly]], float]:
    """Per set of the law (X^I, levels 0 .. N) its hyperplane tree over the integer rows; the
    relaxations; the seconds of the projections (the candidates' facets)."""
    pr = poly_rows(t)
    qmax = pr.qmax.astype(float)
    rng = np.random.default_rng(seed)
    trees, allpolys = [], []
    t0 = time.perf_counter()
    polys_of = [relaxed_polys(pr, set_ids(t, s)) for s in range(len(t.index.sets))]
    proj = time.perf_counter() - t0
    _log(f"projections {proj:.1f} s")
    for s, polys in enumerate(polys_of):
        trees.append(grow_tree(polys, qmax, leaf_max, rng, seconds))
        allpolys.append(polys)
        _log(f"set {s}: {trees[-1].a.shape[0]} nodes, {trees[-1].seconds:.1f} s")
    return trees, allpolys, proj


def set_ids(t: LawTables, s: int) -> IntArray:
    """The C numbers (regions, then X^I pieces) of set s in search order."""
    g = t.index.sets[s]
    return (g.items + (t.regions if s == 0 else 0)).astype(np.int64)


# ---- pricing ----------------------------------------------------------------------------------


def cell_box(G: Array, h: Array, qmax: Array) -> IntArray | None:
    """(NP, 2) integer p ranges containing the good states of the cell G y <= h (12 LPs on the
    relaxed cell in the input box), None if the cell is empty."""
    A = np.vstack([np.eye(NXB), -np.eye(NXB), G])
    b = np.r_[np.ones(2 * NXB), h]
    lp = ReusableLP(A, b)
    out = np.zeros((NP, 2), dtype=np.int64)
    for j in range(NP):
        c = np.zeros(NXB)
        if j < NXB:
            c[j] = qmax[j]
        else:
            c[I_R], c[I_TH] = qmax[I_R], -qmax[I_TH]
        lo, hi = lp.solve(c), lp.solve(-c)
        if LPStatus.INFEASIBLE in (lo.status, hi.status):
            return None
        if lo.status is not LPStatus.OPTIMAL or hi.status is not LPStatus.OPTIMAL:
            lo_v, hi_v = -float(np.abs(c).sum()), float(np.abs(c).sum())
        else:
            lo_v, hi_v = float(lo.value), -float(hi.value)
        out[j] = (int(np.floor(lo_v)) - 2, int(np.ceil(hi_v)) + 2)
    return out


def undecided_rows(pr: PolyRows, k: int, G: Array, h: Array) -> int:
    """Rows of polytope k (C numbering) that a state of the cell G y <= h passing k's box can
    need: a state row is decided where V >= 0 over the cell and the box (it holds), an upper
    (lower) row where V >= top 2^sh (V <= -top 2^sh): the clip to the du box makes it inert.
    One LP per row (the relaxation contains every integer state)."""
    qmax = pr.qmax.astype(float)
    A0, b0 = relaxed_rows(pr, k)
    keep = np.abs(A0[:, NXB]) == 0.0  # the box rows (no du)
    nrows = int(pr.seg[k + 1] - pr.seg[k])
    boxA = A0[nrows:][keep[nrows:], :NXB]
    boxb = b0[nrows:][keep[nrows:]]
    A = np.vstack([boxA, np.eye(NXB), -np.eye(NXB), G.reshape(-1, NXB)])
    b = np.r_[boxb, np.ones(2 * NXB) + LP_SLACK, h]
    lp = ReusableLP(A, b)
    top = float(pr.du_max_q)
    need = 0
    for i in range(int(pr.seg[k]), int(pr.seg[k + 1])):
        w = pr.W[i].astype(float) * qmax
        n = float(np.linalg.norm(w))
        kind = int(pr.kind[i])
        c2k = float(pr.C2k[i])
        if n == 0.0:  # a pure du bound: decided by its constant alone
            v = c2k
            if kind == KIND_STATE:
                need += int(v < 0)
            elif kind == KIND_UPPER:
                need += int(v < top * 2.0 ** int(pr.sh[i]))
            else:
                need += int(v > -top * 2.0 ** int(pr.sh[i]))
            continue
        sgn = -1.0 if kind == KIND_LOWER else 1.0  # minimise V (state, upper), maximise (lower)
        res = lp.solve(sgn * w / n)
        if res.status is LPStatus.INFEASIBLE:
            return 0  # no state of the cell passes the box: no row is evaluated
        if res.status is not LPStatus.OPTIMAL:
            need += 1
            continue
        ext = sgn * float(res.value) + c2k / n  # min V / n (state, upper), max V / n (lower)
        thr = 0.0 if kind == KIND_STATE else sgn * top * 2.0 ** int(pr.sh[i]) / n
        decided = ext >= thr + SIDE_SLACK if sgn > 0 else ext <= thr - SIDE_SLACK
        need += int(not decided)
    return need


@dataclass
class Priced:
    """A set's worst leaf (descent plus list, instructions) with lists priced three ways, and
    the descent's part of each."""

    all_rows: int
    cert: int
    mask: int
    descent: tuple[int, int, int]


def price_tree(pr: PolyRows, tree: HyperTree, ids: IntArray, node_cost: int) -> Priced:
    """Worst leaf of one hyperplane tree at DEFAULT_COSTS (see the module docstring). Both
    certified prices are at most the "all rows" one, so leaves are priced in decreasing order
    of it until it cannot beat the worst found (the maxima are exact)."""
    c = DEFAULT_COSTS
    qmax = pr.qmax.astype(float)
    n_rows = pr.seg[ids + 1] - pr.seg[ids]
    each = c.candidates + NP * c.coords + c.box_pass
    d = node_cost * tree.leaf_depth
    work = np.r_[0, np.cumsum(each + c.rows * n_rows[tree.leaf_items])]
    full = d + work[tree.leaf_start[1:]] - work[tree.leaf_start[:-1]]  # every list's all rows
    order = np.argsort(-full, kind="stable")
    worst = int(order[0])
    best_cert, d_cert, best_mask, d_mask = 0, 0, 0, 0
    for leaf in order.tolist():
        if full[leaf] <= min(best_cert, best_mask):
            break
        items = tree.leaf_items[tree.leaf_start[leaf] : tree.leaf_start[leaf + 1]]
        G, h = tree.leaf_cells[leaf]
        dl = int(d[leaf])
        if full[leaf] > best_cert:
            box = cell_box(G, h, qmax) if items.size else None
            w = set_work(pr, cell_work(pr, ids[items], box), box, c) if box is not None else 0
            if dl + w > best_cert:
                best_cert, d_cert = dl + w, dl
        if full[leaf] > best_mask:
            m = sum(each + c.rows * undecided_rows(pr, int(ids[i]), G, h) for i in items)
            if dl + m > best_mask:
                best_mask, d_mask = dl + m, dl
    return Priced(int(full[worst]), best_cert, best_mask, (int(d[worst]), d_cert, d_mask))


# ---- the check ----------------------------------------------------------------------------------


def check(t: LawTables, trees: list[HyperTree], X: Array) -> dict[str, int]:
    """Mismatches of the trees' lists against the full scan of the bit-exact model: per state
    and set the first polytope in search order that holds, and per state the law's level and
    region (the full search rule on the lists, ``LawModel`` internals)."""
    from etcgen.synthesis.law import BAD_INPUT, OUTSIDE

    full = LawModel(t, full_scan=True)
    ref = full(X)
    good, X32, Q = t.quant.quantize(X)
    P = np.column_stack([Q, Q[:, I_R] - Q[:, I_TH]])
    X32g = np.where(good[:, None], X32, np.float32(0)).astype(np.float32)
    n = X.shape[0]
    level = np.where(good, OUTSIDE, BAD_INPUT).astype(np.intp)
    region = np.full(n, -1, dtype=np.intp)
    in_xi = np.zeros(n, dtype=bool)
    first_bad = 0
    for s, g in enumerate(t.index.sets):
        w = full._walk(s, Q, P, X32g)
        tree = trees[s]
        member = np.zeros((tree.n_leaves, g.items.size), dtype=bool)
        for leaf in range(tree.n_leaves):
            member[leaf, tree.leaf_items[tree.leaf_start[leaf] : tree.leaf_start[leaf + 1]]] = True
        listed = member[tree.leaf_of(Q)]
        valid = w.ok & listed
        f_full = np.where(w.ok.any(axis=1), np.argmax(w.ok, axis=1), -1)
        f_tree = np.where(valid.any(axis=1), np.argmax(valid, axis=1), -1)
        first_bad += int(np.sum(good & (f_full != f_tree)))
        searched = good & (level == OUTSIDE)
        if s == 0:
            in_xi = good & valid.any(axis=1)
            continue
        if s == 1:
            searched &= in_xi
        score, _ = full._score(w.lo, w.hi, valid, zr=s == 1)
        k = np.argmax(score, axis=1)
        hit = searched & valid[np.arange(n), k]
        level[hit] = s - 1
        region[hit] = g.items[k[hit]]
    return {
        "states": n,
        "first_hit": first_bad,
        "level": int(np.sum(level != ref.level)),
        "region": int(np.sum(region != ref.region)),
    }


def check_states(art: ControllerArtifact, n_box: int, rng: np.random.Generator) -> Array:
    """n_box states uniform in the input box, 10 per region inside it and 1000 each just
    inside and just outside random facets."""
    box = art.meta["input_box_si"]
    lo, hi = np.asarray(box["lo"], dtype=float), np.asarray(box["hi"], dtype=float)
    U = rng.uniform(lo, hi, size=(n_box, NXB))
    R = np.vstack(list(uniform_states(art, 10, rng).values()))
    F = [facet_states(art, 1000, rng, sgn) for sgn in (-1.0, 1.0)]
    return np.vstack([U, R, *F])


# ---- the k-d trees ------------------------------------------------------------------------------


def kd_per_set(t: LawTables, art: ControllerArtifact) -> dict[str, Any]:
    """Per-set k-d trees over the boxes (pruned lists), priced as benchmarks/bench_index.py."""
    from bench_index import per_set_bound

    t0 = time.perf_counter()
    polys = ([art.region(k) for k in range(art.n_regions)], art.xi_pieces())
    boxes = (projection_boxes(polys[0]), projection_boxes(polys[1]))
    rows = (np.diff(t.store.reg_first), np.diff(t.store.xi_first))
    coarse = build_index(quantizer(art), *boxes, *rows, art.arrays["region_level"], polys)
    sec = time.perf_counter() - t0
    ins, entries = per_set_bound(t, coarse)
    nodes = sum(int(g.axis.size) for g in coarse.sets)
    leaves = sum(g.n_leaves for g in coarse.sets)
    depth = max(int(tree_depths(g).max(initial=0)) for g in coarse.sets)
    descent = sum(DEFAULT_COSTS.nodes * int(tree_depths(g).max(initial=0)) for g in coarse.sets)
    return {
        "ins": ins,
        "descent": descent,
        "depth": depth,
        "nodes": nodes,
        "leaves": leaves,
        "entries": entries,
        "bytes": nodes * (1 + 4 + 2 * 2) + leaves * 2 + entries * 2,
        "seconds": sec,
    }


# ---- main -------------------------------------------------------------------------------------


def small_params() -> ThrottleParams:
    """The SMALL configuration of tests/conftest.py (2 levels, 25 regions per level)."""
    return load_params().replace("design", levels=2, level_cap=25, switch_subdivisions=1)


def load_artifact(which: str) -> ControllerArtifact:
    if which == "small":
        return synthesize(small_params())[0]
    from etcgen.synthesis.controller import cache_path

    p = load_params()
    if not cache_path(p).exists():
        raise SystemExit(f"no cached default controller at {cache_path(p)}: run `etcgen emit`")
    return cached_synthesis(p)[0]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--artifact", choices=("small", "default"), default="default")
    ap.add_argument("--leaf", type=int, default=4, help="candidates per leaf at most")
    ap.add_argument("--states", type=int, default=10000, help="uniform states of the input box")
    ap.add_argument("--controller", default=None, help="an artifact file instead")
    ap.add_argument(
        "--set-seconds", type=float, default=0.0, help="time cap of one set's tree (0: none)"
    )
    args = ap.parse_args()
    art = load(args.controller) if args.controller else load_artifact(args.artifact)
    _log("tables")
    t = build_tables(art)
    pr = poly_rows(t)
    _log("shipped index")
    c = DEFAULT_COSTS
    n_sets = len(t.index.sets)
    t0 = time.perf_counter()
    point_location(t, art)
    ship_sec = time.perf_counter() - t0
    sb = static_bound(t)
    ix = t.index.stats()
    ib = sum(x.bytes for x in index_tables(t))
    law_b = sum(x.bytes for x in law_layout(t))
    _log("per-set k-d trees")
    kd = kd_per_set(t, art)
    _log("hyperplane trees")

    trees, _, proj = build_trees(t, args.leaf, seconds=args.set_seconds)
    _log("pricing")
    priced = [price_tree(pr, tr, set_ids(t, s), c.rows) for s, tr in enumerate(trees)]
    _log("check")
    h_nodes = sum(int(tr.a.shape[0]) for tr in trees)
    h_leaves = sum(tr.n_leaves for tr in trees)
    h_entries = sum(int(tr.leaf_items.size) for tr in trees)
    h_bytes = h_nodes * NODE_BYTES + h_leaves * LEAF_BYTES + h_entries * ENTRY_BYTES
    h_depth = max(int(tr.leaf_depth.max(initial=0)) for tr in trees)
    h_sec = proj + sum(tr.seconds for tr in trees)
    base = c.fixed + c.sets * n_sets
    h_all = base + sum(p.all_rows for p in priced)
    h_cert = base + sum(p.cert for p in priced)
    h_mask = base + sum(p.mask for p in priced)
    h_desc = [sum(p.descent[j] for p in priced) for j in range(3)]

    print(
        f"artifact {args.controller or args.artifact}: {t.regions} regions, "
        f"{t.index.xi_box.shape[0]} X^I pieces, "
        f"{n_sets} sets; leaves of at most {args.leaf} candidates; hyperplane node priced "
        f"{c.rows} (one row), axis node {c.nodes}"
    )
    hdr = (
        f"{'structure':<34}{'worst ins':>10}{'descent':>9}{'depth':>6}{'nodes':>7}"
        f"{'leaves':>7}{'entries':>8}{'index B':>9}{'law B':>9}{'build s':>9}"
    )
    print(hdr)
    ship_desc = c.nodes * sb["worst_leaf_depth"]
    print(
        f"{'shipped shared k-d, covers':<34}{sb['instructions']:>10}{ship_desc:>9}"
        f"{ix['max_depth']:>6}{ix['nodes']:>7}{ix['leaves']:>7}{ix['entries']:>8}{ib:>9}"
        f"{law_b:>9}{ship_sec:>9.1f}"
    )
    print(
        f"{'per-set k-d trees (boxes)':<34}{kd['ins']:>10}{kd['descent']:>9}{kd['depth']:>6}"
        f"{kd['nodes']:>7}{kd['leaves']:>7}{kd['entries']:>8}{kd['bytes']:>9}"
        f"{law_b - ib + kd['bytes']:>9}{kd['seconds']:>9.1f}"
    )
    for name, ins, desc in (
        ("hyperplane trees, all rows", h_all, h_desc[0]),
        ("hyperplane trees, cert", h_cert, h_desc[1]),
        ("hyperplane trees, row masks", h_mask, h_desc[2]),
    ):
        print(
            f"{name:<34}{ins:>10}{desc:>9}{h_depth:>6}{h_nodes:>7}{h_leaves:>7}"
            f"{h_entries:>8}{h_bytes:>9}{law_b - ib + h_bytes:>9}{h_sec:>9.1f}"
        )
    print("hyperplane trees per set (worst leaf: descent + list, instructions):")
    for s, (tr, p) in enumerate(zip(trees, priced, strict=True)):
        counts = np.diff(tr.leaf_start)
        print(
            f"  {t.index.sets[s].name:<9} items {t.index.sets[s].items.size:>4}  nodes "
            f"{tr.a.shape[0]:>5}  leaves {tr.n_leaves:>5}  depth {int(tr.leaf_depth.max()):>3}"
            f"  max list {int(counts.max()):>3}  all rows {p.all_rows:>7}  cert {p.cert:>7}"
            f"  masks {p.mask:>7}"
            f"  ({tr.seconds:.1f} s{', time cap' if tr.capped else ''})"
        )
    X = check_states(art, args.states, np.random.default_rng(7))
    m = check(t, trees, X)
    print(
        f"check on {m['states']} states ({args.states} uniform in the input box, the rest in "
        f"regions and at facets) against LawModel(full_scan=True): mismatches first hit per "
        f"set {m['first_hit']}, level {m['level']}, region {m['region']}"
    )


if __name__ == "__main__":
    results.run(main)
