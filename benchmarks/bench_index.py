"""The law's point-location structures side by side on the DEFAULT controller.

Run:  python benchmarks/bench_index.py [--controller FILE] [--states N] [--results]

For the shipped structure (one tree shared by every set, lists ended by covers,
``etcgen.law.index.shared_tree``) and for per-set k-d trees over the polytopes' boxes (one
tree per set, a descent per set searched, ``etcgen.law.index.build_index``), both priced at
the measured per-operation costs (``etcgen.law.index.DEFAULT_COSTS``) with the rows' exits
certified over each leaf cell:

* the static bound of one complete etc_law search (no work budget) and its worst leaf;
* index flash (list entries, leaf starts, nodes) and the law's table bytes;
* for the shipped structure, complete searches of N states (uniform in every level, near
  facets inside and outside, outside the covered set) priced by the bit-exact model: median,
  99th percentile and maximum, and the share the work budget of the parameter file truncates;
* with ``--refine D``, the shipped tree's worst leaf bisected D times more (each cell at the
  middle of its widest coordinate relative to the input box; the worst cells kept beyond
  ``REFINE_KEEP``): the worst bound per depth, and where the worst cell lies (SI), which tells
  whether a finer axis tree could lower the static bound there;
* with ``--masks N``, N states the law accepts inside the shipped tree's worst leaf; around
  each, box cells of 4^-j of the leaf's width per coordinate: per size the regions meeting the
  cell (``index.leaf_lists``) and the rows a complete search of the cell evaluates, all of them
  against only those the cell leaves undecided (``undecided_rows``), which is what a row mask
  per list entry would save, and at what cell size;
* with ``--targets``, per work target the tree whose lists are chosen within it
  (``etcgen.law.sampled.targeted_index``): its static bound, flash and build time, and on
  held-out states the share at the full law's level and the share left outside, overall and
  at the worst level.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np
import results  # benchmarks/results.py: --results writes docs/results.md

from etcgen.codegen.law_c import index_tables, law_layout
from etcgen.config import load_params
from etcgen.law.cost import DEFAULT_COSTS, leaf_cells, q_to_si, static_bound
from etcgen.law.index import (
    KIND_LOWER,
    KIND_STATE,
    KIND_UPPER,
    LawIndex,
    PolyRows,
    build_index,
    c_numbered,
    cell_qbox,
    cell_work,
    leaf_lists,
    leaf_lists_c,
    midpoint_split,
    p_max,
    projection_boxes,
    row_spans,
    set_work,
    stacked_rows,
    tree_depths,
)
from etcgen.law.model import LawModel, c_budget
from etcgen.law.sampled import held_out_loss, targeted_index
from etcgen.law.tables import LawTables, build_tables, poly_rows, quantizer
from etcgen.law.vectors import facet_states, outside_states, uniform_states
from etcgen.synthesis.artifact import ControllerArtifact, load
from etcgen.synthesis.augmented import I_R, I_TH, NXB
from etcgen.synthesis.controller import cache_path, cached_synthesis

#: Cells of the refined worst leaf carried to the next depth (the worst ones).
REFINE_KEEP = 2048

#: Flash and leaves the chosen lists may take (the index's allowance of the default profile).
CHOSEN_MAX_BYTES, CHOSEN_MAX_LEAVES = 256 * 1024, 12000


def per_set_bound(t: LawTables, coarse: LawIndex) -> tuple[int, int]:
    """(instructions, list entries) of per-set trees: per set the worst leaf (descent + list),
    summed over the sets (a call can search all of them)."""
    pr = poly_rows(t)
    total = DEFAULT_COSTS.fixed
    entries = 0
    for s, g in enumerate(coarse.sets):
        cells, depth = leaf_cells(g), tree_depths(g)
        worst = 0
        for leaf in range(g.n_leaves):
            items = c_numbered(s, g.leaf_list(leaf), t.regions)
            w = DEFAULT_COSTS.sets + DEFAULT_COSTS.nodes * int(depth[leaf])
            if items.size:
                w += set_work(pr, cell_work(pr, items, cells[leaf]), cells[leaf], DEFAULT_COSTS)
            worst = max(worst, w)
        total += worst
        entries += int(g.leaf_items.size)
    return total, entries


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--controller", default=None)
    ap.add_argument("--states", type=int, default=2000, help="states per kind (0: none)")
    ap.add_argument(
        "--refine", type=int, default=0, help="bisect the worst leaf this many times more"
    )
    ap.add_argument(
        "--masks", type=int, default=0, help="states of the worst leaf for the row-mask sizes"
    )
    ap.add_argument(
        "--targets", default="", help="comma-separated work targets (instructions per call)"
    )
    args = ap.parse_args()
    p = load_params()
    art = load(args.controller) if args.controller else None
    if art is None:
        path = cache_path(p)
        art = load(path) if path.exists() else cached_synthesis(p)[0]
    t = build_tables(art)
    rng = np.random.default_rng(5)
    polys = ([art.region(k) for k in range(art.n_regions)], art.xi_pieces())
    rows = (np.diff(t.store.reg_first), np.diff(t.store.xi_first))
    boxes = (projection_boxes(polys[0]), projection_boxes(polys[1]))
    coarse = build_index(quantizer(art), *boxes, *rows, art.arrays["region_level"], polys)
    sb = static_bound(t)
    ix = t.index.stats()
    ib = sum(x.bytes for x in index_tables(t))
    total = sum(x.bytes for x in law_layout(t))
    cb, ce = per_set_bound(t, coarse)
    print("structure                          static bound  entries  index bytes  law bytes")
    print(
        f"shared tree, lists ended by covers {sb['instructions']:>12}  {ix['entries']:>7}"
        f"  {ib:>11}  {total:>9}"
    )
    print(f"per-set k-d trees (box splits)     {cb:>12}  {ce:>7}  {'-':>11}  {'-':>9}")
    print(
        f"shipped tree: {ix['leaves']} leaves, depth {ix['max_depth']}; worst leaf's lists "
        f"per set {ix['static_bound']['worst_leaf_candidates']}"
    )
    if args.states > 0:
        priced_searches(art, t, c_budget(p.firmware.law_work_budget), args.states, rng)
    if args.refine:
        refine_worst(t, args.refine)
    if args.masks:
        mask_sizes(t, args.masks, rng)
    for target in [int(x) for x in args.targets.split(",") if x]:
        chosen_lists(t, art, target)


def priced_searches(
    art: ControllerArtifact, t: LawTables, budget: int, n: int, rng: np.random.Generator
) -> None:
    """Complete searches of n states per kind priced by the bit-exact model, and the share the
    work budget truncates."""
    U = uniform_states(art, max(1, n // max(1, art.n_regions)) + 1, rng)
    kinds = {
        "uniform": np.vstack(list(U.values())),
        "facet_in": facet_states(art, n, rng, -1.0),
        "facet_out": facet_states(art, n, rng, 1.0),
        "outside": outside_states(art, n, rng),
    }
    full = LawModel(t)
    cut = LawModel(t, budget=budget)
    print(f"complete searches priced (instructions); work budget {budget} units:")
    for name, X in kinds.items():
        ins = DEFAULT_COSTS.price(full.search(X).counts)
        tr = cut.search(X).truncated
        print(
            f"  {name:<10} n {X.shape[0]:>6}  median {np.median(ins):>8.0f}  p99 "
            f"{np.percentile(ins, 99):>8.0f}  max {ins.max():>7}  truncated {tr.mean():.2%}"
        )


def _bisect(cell: np.ndarray, pmax: np.ndarray) -> list[np.ndarray]:
    """The two halves of a p cell at ``index.midpoint_split``, none if it is a single point."""
    split = midpoint_split(cell, pmax)
    if split is None:
        return []
    a, mid = split
    left, right = cell.copy(), cell.copy()
    left[a, 1] = mid - 1
    right[a, 0] = mid
    return [left, right]


def refine_worst(t: LawTables, depth: int) -> None:
    """The shipped tree's worst leaf bisected ``depth`` times more: per depth the worst leaf
    bound (lists as ``index.leaf_lists`` certifies them, without the descent), and the SI
    ranges of the worst cell at the end."""
    pr = poly_rows(t)
    g0 = t.index.sets[0]
    worst = int(static_bound(t)["worst_leaf"])
    cell = leaf_cells(g0)[worst]
    lists = leaf_lists_c(t.index.sets, worst, t.regions)
    pmax = p_max(pr.qmax)
    cells = [(cell, lists, leaf_lists(pr, lists, cell, DEFAULT_COSTS)[1])]
    print(f"refining leaf {worst} (lists bound {cells[0][2]}):")
    for d in range(1, depth + 1):
        nxt = []
        for c, ls, _ in cells:
            for half in _bisect(c, pmax):
                sub, b = leaf_lists(pr, ls, half, DEFAULT_COSTS)
                nxt.append((half, sub, b))
        if not nxt:
            break
        nxt.sort(key=lambda x: -x[2])
        bounds = np.array([x[2] for x in nxt])
        print(
            f"  depth +{d:>2}: {len(nxt):>5} cells, worst {bounds.max():>7}, "
            f"median {np.median(bounds):>8.0f}"
        )
        cells = nxt[:REFINE_KEEP]
    c = cells[0][0]
    lo, hi = np.maximum(c[:NXB, 0], -pr.qmax), np.minimum(c[:NXB, 1], pr.qmax)
    print(f"  worst cell, SI: from {np.round(q_to_si(t, lo), 6).tolist()}")
    print(f"                    to {np.round(q_to_si(t, hi), 6).tolist()}")
    print(f"  its lists per set: {[x.size for x in cells[0][1]]}")


#: Cell sizes of ``--masks``: the worst leaf's width per coordinate times 4^-j.
MASK_SIZES = tuple(4.0**-j for j in range(7))


@dataclasses.dataclass(frozen=True)
class CellRows:
    """Per polytope of a list over a p cell (interval arithmetic on the exact integer rows):
    its rows, those the cell leaves undecided (a state row is decided where it holds on the
    whole cell; an upper du bound where its least value is above the largest value of another
    upper bound or it never drops below the du box, a lower one alike), the undecided state
    rows, and the least and largest width its du interval can have on the cell."""

    rows: np.ndarray
    undecided: np.ndarray
    state: np.ndarray
    width_lo: np.ndarray
    width_hi: np.ndarray


def cell_rows(pr: PolyRows, items: np.ndarray, cell: np.ndarray) -> CellRows:
    """``CellRows`` of the polytopes ``items`` (C numbering) over the p cell."""
    idx, owner, starts = stacked_rows(pr, items)
    if idx.size == 0:
        z = np.zeros(0, dtype=np.int64)
        return CellRows(z, z, z, z, z)
    cq = cell_qbox(cell, pr.qmax)
    sp = row_spans(pr, idx, cq[:, 0], cq[:, 1])
    vmin, up_lo, up_hi, dn_lo, dn_hi = sp.vmin, sp.up_lo, sp.up_hi, sp.dn_lo, sp.dn_hi
    kind, top = pr.kind[idx], np.int64(pr.du_max_q)
    up = kind == KIND_UPPER
    dn = kind == KIND_LOWER
    ceiling = np.minimum.reduceat(up_hi, starts)
    floor = np.maximum.reduceat(dn_lo, starts)
    state = (kind == KIND_STATE) & (vmin < 0)
    need = state | (up & (up_lo <= ceiling[owner]) & (up_lo < top))
    need |= dn & (dn_hi >= floor[owner]) & (dn_hi > -top)
    return CellRows(
        np.add.reduceat(np.ones(idx.size, dtype=np.int64), starts),
        np.add.reduceat(need.astype(np.int64), starts),
        np.add.reduceat(state.astype(np.int64), starts),
        np.minimum.reduceat(up_lo, starts) - np.maximum.reduceat(dn_hi, starts),
        ceiling - floor,
    )


def widest_candidates(
    pr: PolyRows, items: np.ndarray, cell: np.ndarray, cr: CellRows
) -> np.ndarray:
    """The polytopes of a level's list whose interval can be the widest somewhere on the
    cell: all of them, unless some polytope covers the cell, whose least width then bounds
    out every polytope that can never be as wide."""
    covers = cell_work(pr, items, cell).covers
    if not covers.any():
        return np.ones(items.size, dtype=bool)
    return np.asarray(cr.width_hi >= cr.width_lo[covers].max())


def accepted_in(t: LawTables, cell: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """Up to n quantised states of the p cell that the law accepts (uniform draws)."""
    lo, hi = cell_qbox(cell, t.quant.qmax.astype(np.int64)).T
    Q = rng.integers(lo, hi + 1, size=(200 * n, NXB))
    e = Q[:, I_R] - Q[:, I_TH]
    Q = Q[(e >= cell[NXB, 0]) & (e <= cell[NXB, 1])]
    level = LawModel(t)(np.array([q_to_si(t, q) for q in Q])).level
    return Q[level >= 0][:n]


def mask_sizes(t: LawTables, n: int, rng: np.random.Generator) -> None:
    """Per cell size around n accepted states of the worst leaf: the regions meeting the cell
    and those of them whose interval can be the widest, and the rows of a complete search
    (all, undecided, undecided of those regions), with the instructions of each."""
    pr = poly_rows(t)
    g0 = t.index.sets[0]
    worst = int(static_bound(t)["worst_leaf"])
    cell = leaf_cells(g0)[worst]
    lists = leaf_lists_c(t.index.sets, worst, t.regions)
    lo, hi = cell_qbox(cell, pr.qmax).T
    c = DEFAULT_COSTS
    print(
        f"row masks around {n} accepted states of the worst leaf {worst}: regions meeting the "
        "cell / that can be the widest; rows all / undecided / undecided of those regions"
    )
    for k, q in enumerate(accepted_in(t, cell, n, rng)):
        parts = []
        for size in MASK_SIZES:
            hw = ((hi - lo) * size / 2).astype(np.int64)
            sub = cell.copy()
            sub[:NXB, 0], sub[:NXB, 1] = np.maximum(q - hw, lo), np.minimum(q + hw, hi)
            sub[NXB, 0] = max(int(cell[NXB, 0]), int(sub[I_R, 0] - sub[I_TH, 1]))
            sub[NXB, 1] = min(int(cell[NXB, 1]), int(sub[I_R, 1] - sub[I_TH, 0]))
            sets, _ = leaf_lists(pr, lists, sub, c)
            every = need = kept = n_kept = state = 0
            for s, items in enumerate(sets):
                cr = cell_rows(pr, items, sub)
                # sets 2.. (levels 1 .. N) take the widest interval; X^I and level 0 (its zero
                # rule) keep every entry
                keep = widest_candidates(pr, items, sub, cr) if s >= 2 else cr.rows >= 0
                every += int(cr.rows.sum())
                need += int(cr.undecided.sum())
                state += int(cr.state.sum())
                kept += int(cr.undecided[keep].sum())
                n_kept += int(keep.sum())
            meets = sum(x.size for x in sets)
            base = c.sets * sum(1 for x in sets if x.size)
            each = c.candidates + c.box_pass
            parts.append(
                f"4^-{MASK_SIZES.index(size)}: {meets}/{n_kept} regions, "
                f"{every}/{need}/{kept} rows, {base + each * meets + c.rows * every}/"
                f"{base + each * meets + c.rows * need}/{base + each * n_kept + c.rows * kept} ins"
            )
        print(f"  state {k}: " + "; ".join(parts))
        print(f"    undecided state rows at 4^-{len(MASK_SIZES) - 1}: {state}")


def chosen_lists(t: LawTables, art: ControllerArtifact, target: int) -> None:
    """One line per work target: the chosen lists' tree, its bound and its measured loss."""
    from etcgen.law.index import index_bytes

    t0 = time.perf_counter()
    ix = targeted_index(t, art, target, CHOSEN_MAX_BYTES, CHOSEN_MAX_LEAVES)
    built = time.perf_counter() - t0
    tc = dataclasses.replace(t, index=ix)
    loss = held_out_loss(tc, art)
    worst = min(loss["per_level"].items(), key=lambda kv: kv[1]["level_equal"])
    print(
        f"chosen lists, target {target}: static bound {static_bound(tc)['instructions']}, "
        f"{ix.sets[0].n_leaves} leaves, {ix.stats()['entries']} entries, {index_bytes(ix)} B, "
        f"built in {built:.0f} s; held-out {loss['states']} states: level equal "
        f"{loss['level_equal']:.2%}, outside {loss['outside']:.2%}; worst level {worst[0]}: "
        f"equal {worst[1]['level_equal']:.2%}, outside {worst[1]['outside']:.2%}; "
        f"{loss['loop']['states']} closed-loop states: level equal "
        f"{loss['loop']['level_equal']:.2%}, outside {loss['loop']['outside']:.2%}"
    )


if __name__ == "__main__":
    results.run(main)
