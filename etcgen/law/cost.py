"""Work of the C law per call: operation counts, per-operation instruction costs, static bound.

``count_ops(tables, X)`` walks the search of templates/etc_law.c.j2 state by state exactly as the
C code does (bad-input exit, X^I membership with its first-hit exit, level 0 only inside X^I,
then levels 1 .. N up to the first hit; per set the tree descent, then per candidate of the leaf
the box test with its early exit at the first coordinate outside, then the rows with the early
exits of the C code: a failed state row, an interval that became empty) and returns, per state,
how many of each operation ran (``OPS``).

The instruction count of one ``etc_law`` call is, up to branch-dependent paths inside one
operation, linear in these counts: ``LawCosts`` holds instructions per operation MEASURED under
QEMU (``fit_costs``: least squares of the measured counts of the PIL firmware on a state set, then
every coefficient rounded up and the fixed part raised until the model bounds every
measurement). ``static_bound`` is the largest count any state can cause, from the tables alone
(``law_index.static_work``), priced with these costs.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from etcgen.law.index import NP, LawIndex, TreeSet, box_code, leaf_cells
from etcgen.law.model import OPS, LawModel, WorkCosts
from etcgen.law.tables import KIND_LOWER, KIND_STATE, KIND_UPPER, LawTables
from etcgen.synthesis.augmented import I_R, I_TH

IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class LawCosts:
    """Instructions per operation of the C law (Cortex-M4, the firmware's -Os build)."""

    fixed: int  # entry, input checks, quantisation, return
    sets: int  # per set searched (leaf lookup call, list bounds, loop exit)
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
        return asdict(self)


#: Per-operation costs measured with ``benchmarks/bench_pil.py`` (``fit_costs`` on the
#: adversarial etc_law calls of the PIL firmware: Debian arm-none-eabi-gcc 12.2 -Os, QEMU 7.2
#: mps2-an386 -icount shift=0, the default controller, with the work budget's checks); they
#: price the static bound of the manifest and are the work units of the budget
#: (``firmware.law_work_budget``) that the emitted C counts. The worst-case file of
#: `etcgen pil` fits them again on its own firmware and prices the budget at the largest
#: ratio of a fitted cost to its unit. The fixed part (not a work unit: the C code charges
#: none for it) is raised from the fit's 309 to 427 so that the costs bound every one of the
#: 2 244 etc_law calls of bench_pil's full state set (a facet_in call measured 27 720
#: instructions against 27 602 at 309); below that, the worst-case report falls back to the
#: fit (fixed 639) and prices the budget bound over 0.4 ms.
DEFAULT_COSTS = LawCosts(
    fixed=427, sets=0, nodes=20, candidates=32, coords=10, box_pass=61, rows=79
)


def fit_costs(counts: dict[str, IntArray], measured: IntArray) -> LawCosts:
    """Per-operation costs from measured instruction counts: non-negative least squares per
    operation, rounded up, then the fixed part raised so that every measurement is bounded."""
    from scipy.optimize import nnls

    A = np.column_stack([np.ones(measured.size)] + [counts[op] for op in OPS]).astype(float)
    coef, _ = nnls(A, measured.astype(float))
    per = [int(np.ceil(c - 1e-9)) for c in coef[1:]]
    model = A[:, 1:] @ np.array(per, dtype=float)
    fixed = int(np.max(measured - model)) if measured.size else 0
    return LawCosts(max(fixed, 0), *per)


# ---- the walk ----------------------------------------------------------------------------------


def count_ops(t: LawTables, X_si: NDArray[Any], budget: int | None = None) -> dict[str, IntArray]:
    """Operation counts (``OPS``) of the C law per state, as the C code runs (with the work
    budget ``budget``, None: unlimited): the search walk of ``LawModel.search``."""
    return LawModel(t, budget=budget).search(X_si).counts


def work_costs(t: LawTables, costs: LawCosts | None = None) -> WorkCosts:
    """The work units the C law counts per operation (``costs``, default ``DEFAULT_COSTS``)
    and the deepest leaf of any set (the descent it reserves)."""
    c = DEFAULT_COSTS if costs is None else costs
    if c.rows < 1:
        raise ValueError("law costs: a row must cost at least one work unit")
    depth = max((int(leaf_depths(g).max(initial=0)) for g in t.index.sets), default=0)
    return WorkCosts(c.sets, c.nodes, c.candidates, c.coords, c.box_pass, c.rows, depth)


# ---- the static bound --------------------------------------------------------------------------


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


@dataclass(frozen=True)
class LeafWork:
    """The most work one call can spend in one leaf of one set (counts of ``OPS``, and the
    instructions at ``costs``): every listed box tested (up to the first coordinate where the
    box misses the cell, else all), and the boxes of the heaviest point of the cell passed
    with all their rows evaluated."""

    counts: dict[str, int]
    instructions: int


def _cell_codes(cell: IntArray, qmax: IntArray, perm: IntArray) -> IntArray:
    """(NP, 2) box-code range of the good inputs of a cell, in box test order."""
    pmax = np.append(qmax, qmax[1] + qmax[4]).astype(np.int64)
    lo = np.maximum(cell[:, 0], -pmax)
    hi = np.minimum(cell[:, 1], pmax)
    return np.stack([box_code(lo), box_code(hi)], axis=1)[perm]


def leaf_work(
    g: TreeSet, box: IntArray, codes: IntArray, leaf: int, depth: int, costs: LawCosts
) -> LeafWork:
    """Work bound of one leaf: ``box`` (items of g, NP, 2) box codes, ``codes`` the cell's."""
    pos = {int(k): i for i, k in enumerate(g.items.tolist())}
    listed = np.array(
        [pos[int(k)] for k in g.leaf_items[g.leaf_start[leaf] : g.leaf_start[leaf + 1]]],
        dtype=np.int64,
    )
    b = box[listed]
    lo = np.maximum(b[:, :, 0], codes[None, :, 0])
    hi = np.minimum(b[:, :, 1], codes[None, :, 1])
    miss = lo > hi  # (listed, NP): the box misses the cell along this coordinate
    meets = ~miss.any(axis=1)
    coords = np.where(meets, NP, np.argmax(miss, axis=1) + 1)
    rows = g.rows[listed]
    w = costs.box_pass + costs.rows * rows[meets]
    heavy = max_weight_point(lo[meets], hi[meets], w.astype(float))
    # the heaviest point's rows and passes (recomputed from its weight for the counts)
    cnt = {"sets": 1, "nodes": depth, "candidates": int(listed.size), "coords": int(coords.sum())}
    cnt["box_pass"] = int(meets.sum())
    cnt["rows"] = int(max_weight_point(lo[meets], hi[meets], rows[meets].astype(float)))
    ins = costs.sets + costs.nodes * depth + costs.candidates * listed.size
    ins += costs.coords * int(coords.sum()) + int(np.ceil(heavy))
    return LeafWork(cnt, int(ins))


def leaf_depths(g: TreeSet) -> IntArray:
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


def static_bound(index: LawIndex, qmax: IntArray, costs: LawCosts) -> dict[str, Any]:
    """The most instructions (and, separately, the most of each count) one etc_law call can
    take: per set the worst leaf, summed over all sets (a call searches at most all of them)."""
    per_set: list[dict[str, Any]] = []
    for s, g in enumerate(index.sets):
        box = (index.xi_box if s == 0 else index.region_box)[g.items].astype(np.int64)
        cells, depth = leaf_cells(g), leaf_depths(g)
        works = [
            leaf_work(g, box, _cell_codes(cells[i], qmax, index.box_perm), i, int(depth[i]), costs)
            for i in range(g.n_leaves)
        ]
        worst = max(works, key=lambda lw: lw.instructions)
        per_set.append(
            {
                "set": g.name,
                "instructions": worst.instructions,
                "counts": worst.counts,
                "max_counts": {op: max(lw.counts[op] for lw in works) for op in OPS},
            }
        )
    total = costs.fixed + sum(x["instructions"] for x in per_set)
    counts = {op: int(sum(x["max_counts"][op] for x in per_set)) for op in OPS}
    return {
        "instructions": int(total),
        "counts": counts,
        "costs": costs.as_dict(),
        "per_set": per_set,
    }


# ---- the refined bound: early exits certified over sub-cells ------------------------------------

#: Sub-cells examined per leaf by ``refined_bound`` before it stops (the bound stays sound).
REFINE_NODES = 400


@dataclass(frozen=True)
class _LeafRows:
    """The listed candidates of one leaf and their rows, stacked (fixed-point law)."""

    box: IntArray  # (c, NP, 2) box codes
    qbox: IntArray  # (c, NXB, 2) the q range a box code range admits
    seg: IntArray  # (c + 1,) candidate c's rows are stacked rows seg[c] .. seg[c+1]-1
    W: IntArray  # (rows, NXB)
    C2k: IntArray  # (rows,)
    kind: IntArray
    sh: IntArray
    owner: IntArray  # candidate of each stacked row
    pad: IntArray  # (c, longest): stacked row of candidate c's j-th row, -1 past its end


def _leaf_rows(t: LawTables, s: int, leaf: int) -> _LeafRows:
    from etcgen.law.index import BOX_OFFSET, BOX_SHIFT

    g, f = t.index.sets[s], t.fixed
    assert f is not None
    ks = g.leaf_items[g.leaf_start[leaf] : g.leaf_start[leaf + 1]]
    box = (t.index.xi_box if s == 0 else t.index.region_box)[ks].astype(np.int64)
    inv = np.argsort(t.index.box_perm)
    pbox = box[:, inv, :]  # p order
    qmax = t.quant.qmax.astype(np.int64)
    lo = np.maximum((pbox[:, :5, 0] << BOX_SHIFT) - BOX_OFFSET, -qmax)
    hi = np.minimum(((pbox[:, :5, 1] + 1) << BOX_SHIFT) - 1 - BOX_OFFSET, qmax)
    hps = [t.store.polytope_refs(s == 0, int(k)) for k in ks]
    hp = np.concatenate(hps) if hps else np.zeros(0, dtype=np.int64)
    seg = np.r_[0, np.cumsum([h.size for h in hps])].astype(np.int64)
    C2k = f.C[hp].astype(np.int64) << f.k[hp].astype(np.int64)
    n = np.diff(seg)
    j = np.arange(int(n.max(initial=0)))[None, :]
    pad = np.where(j < n[:, None], seg[:-1, None] + j, -1)
    return _LeafRows(
        box,
        np.stack([lo, hi], axis=2),
        seg,
        f.W[hp].astype(np.int64),
        C2k,
        t.forms.kind[hp],
        f.sh[hp].astype(np.int64),
        np.repeat(np.arange(ks.size), np.diff(seg)),
        pad,
    )


def _sub_cell_work(
    t: LawTables, lr: _LeafRows, q: IntArray, costs: LawCosts
) -> tuple[int, int, int]:
    """(instructions, rows, coords) bound of the listed candidates over the q box ``q``
    (NXB, 2): boxes that miss it cost their test up to the missing coordinate; the others
    their test, the pass and the rows up to the first early exit certified over it."""
    from etcgen.synthesis.augmented import NXB

    p_lo = np.append(q[:, 0], q[I_R, 0] - q[I_TH, 1])
    p_hi = np.append(q[:, 1], q[I_R, 1] - q[I_TH, 0])
    code = np.stack([box_code(p_lo), box_code(p_hi)], axis=1)[t.index.box_perm]
    miss = (lr.box[:, :, 1] < code[None, :, 0]) | (lr.box[:, :, 0] > code[None, :, 1])
    meets = ~miss.any(axis=1)
    coords = np.where(meets, NP, np.argmax(miss, axis=1) + 1)
    lo = np.maximum(lr.qbox[:, :, 0], q[None, :NXB, 0])[lr.owner]
    hi = np.minimum(lr.qbox[:, :, 1], q[None, :NXB, 1])[lr.owner]
    Wp, Wn = np.maximum(lr.W, 0), np.minimum(lr.W, 0)
    vmax = lr.C2k + (Wp * hi + Wn * lo).sum(axis=1)
    vmin = lr.C2k + (Wp * lo + Wn * hi).sum(axis=1)
    top = np.int64(t.du_max_q)
    up = np.where(lr.kind == KIND_UPPER, vmax >> lr.sh, top)  # U(x) <= floor(vmax / 2^sh)
    dn = np.where(lr.kind == KIND_LOWER, -((-vmin) >> lr.sh), -top)  # L(x) >= ceil(...)
    fail = (lr.kind == KIND_STATE) & (vmax < 0)
    real = lr.pad >= 0
    U = np.minimum.accumulate(np.where(real, np.minimum(up, top)[lr.pad], top), axis=1)
    L = np.maximum.accumulate(np.where(real, np.maximum(dn, -top)[lr.pad], -top), axis=1)
    exit_ = real & (fail[lr.pad] | (L > U))
    n = real.sum(axis=1)
    first = np.argmax(exit_, axis=1) if exit_.shape[1] else np.zeros(meets.size, dtype=np.int64)
    rows = np.where(meets, np.where(exit_.any(axis=1), first + 1, n), 0)
    # only the boxes that hold at one point pass: the heaviest point of the clipped boxes
    blo = np.maximum(lr.box[meets, :, 0], code[None, :, 0])
    bhi = np.minimum(lr.box[meets, :, 1], code[None, :, 1])
    w = (costs.box_pass + costs.rows * rows[meets]).astype(float)
    ins = costs.candidates * meets.size + costs.coords * int(coords.sum())
    ins += int(np.ceil(max_weight_point(blo, bhi, w)))
    return int(ins), int(rows.sum()), int(coords.sum())


def refined_leaf(
    t: LawTables, s: int, leaf: int, cell: IntArray, costs: LawCosts, nodes: int = REFINE_NODES
) -> tuple[int, IntArray]:
    """(instructions bound, the q box of its heaviest open sub-cell) of the candidates of one
    leaf: best-first bisection of the leaf's cell; the bound is the largest work of the sub-cells
    still open when ``nodes`` are spent (or when the heaviest one is a single point)."""
    import heapq

    from etcgen.synthesis.augmented import NXB

    lr = _leaf_rows(t, s, leaf)
    qmax = t.quant.qmax.astype(np.int64)
    q0 = np.stack([np.maximum(cell[:NXB, 0], -qmax), np.minimum(cell[:NXB, 1], qmax)], axis=1)
    span = np.maximum(2 * qmax, 1).astype(float)
    heap = [(-_sub_cell_work(t, lr, q0, costs)[0], 0, q0)]
    serial = 1
    for _ in range(nodes):
        w, _, q = heapq.heappop(heap)
        width = (q[:, 1] - q[:, 0]).astype(float)
        if not (width > 0).any():
            heapq.heappush(heap, (w, serial, q))
            break
        a = int(np.argmax(width / span))
        mid = (q[a, 0] + q[a, 1]) // 2
        for part in ((q[a, 0], mid), (mid + 1, q[a, 1])):
            sub = q.copy()
            sub[a] = part
            heapq.heappush(heap, (-_sub_cell_work(t, lr, sub, costs)[0], serial, sub))
            serial += 1
    w, _, q = heap[0]
    return -w, q


def refined_bound(t: LawTables, costs: LawCosts, nodes: int = REFINE_NODES) -> dict[str, Any]:
    """The static bound with early exits certified over sub-cells (fixed-point law; the float
    law keeps ``static_bound``): per set the worst leaf, summed over all sets. Also the centre
    of every leaf's heaviest sub-cell (SI states: the deepest points, for adversarial tests)."""
    if t.fixed is None:
        return {**static_bound(t.index, t.quant.qmax, costs), "refined": False, "deep_states": []}
    per_set: list[dict[str, Any]] = []
    deep: list[NDArray[np.float64]] = []
    for s, g in enumerate(t.index.sets):
        cells, depth = leaf_cells(g), leaf_depths(g)
        best = 0
        for leaf in range(g.n_leaves):
            w, q = refined_leaf(t, s, leaf, cells[leaf], costs, nodes)
            best = max(best, w + costs.nodes * int(depth[leaf]))
            deep.append(q_to_si(t, (q[:, 0] + q[:, 1]) // 2))
        per_set.append({"set": g.name, "instructions": costs.sets + best})
    total = costs.fixed + sum(x["instructions"] for x in per_set)
    return {
        "instructions": int(total),
        "costs": costs.as_dict(),
        "per_set": per_set,
        "refined": True,
        "nodes_per_leaf": nodes,
        "deep_states": np.array(deep).tolist(),
    }


def q_to_si(t: LawTables, q: IntArray) -> NDArray[np.float64]:
    """An SI state whose quantisation is (about) q: x_j = (q_j + Z_j) 2^-e_j."""
    return np.ldexp((q + t.quant.zero).astype(float), -t.quant.exp.astype(int))
