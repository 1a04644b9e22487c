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

from typing import Any

import numpy as np
from numpy.typing import NDArray

from etcgen.law.index import DEFAULT_COSTS, LawCosts, TreeSet, leaf_cells, tree_depths
from etcgen.law.model import OPS, LawModel, work_costs
from etcgen.law.tables import LawTables

IntArray = NDArray[np.int64]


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


# ---- the static bound --------------------------------------------------------------------------


def leaf_depths(g: TreeSet) -> IntArray:
    """Nodes descended to reach every leaf."""
    return tree_depths(g)


def static_bound(t: LawTables, costs: LawCosts = DEFAULT_COSTS, deep: int = 0) -> dict[str, Any]:
    """The most instructions one complete etc_law search can take, from the tables alone: the
    fixed part, every set's overhead, and over the leaves of the shared tree the descent plus
    every list's work (``index.set_work``: each entry's box test, the boxes sharing the
    heaviest point of the cell passed with their rows up to the exit certified over the cell),
    priced at ``costs``. ``deep``: also the centres of the ``deep`` worst leaves' cells (SI
    states, for adversarial measurements)."""
    from etcgen.law.index import cell_work, leaf_lists_c, set_work
    from etcgen.law.tables import poly_rows

    ix = t.index
    pr = poly_rows(t)
    g0 = ix.sets[0]
    cells, depth = leaf_cells(g0), leaf_depths(g0)
    per_leaf = np.zeros(g0.n_leaves, dtype=np.int64)
    for leaf in range(g0.n_leaves):
        total = 0
        for items in leaf_lists_c(ix.sets, leaf, t.regions):
            if items.size:
                total += set_work(pr, cell_work(pr, items, cells[leaf]), cells[leaf], costs)
        per_leaf[leaf] = total + costs.nodes * int(depth[leaf])
    worst = int(np.argmax(per_leaf)) if per_leaf.size else 0
    out: dict[str, Any] = {
        "instructions": int(costs.fixed + costs.sets * len(ix.sets) + per_leaf.max(initial=0)),
        "worst_leaf": worst,
        "worst_leaf_depth": int(depth[worst]) if depth.size else 0,
        "max_depth": int(depth.max(initial=0)),
        "costs": costs.as_dict(),
    }
    if deep:
        top = np.argsort(-per_leaf, kind="stable")[:deep]
        qmax = t.quant.qmax.astype(np.int64)
        q = [
            (np.maximum(cells[i, :5, 0], -qmax) + np.minimum(cells[i, :5, 1], qmax)) // 2
            for i in top
        ]
        out["deep_states"] = [q_to_si(t, x).tolist() for x in q]
    return out


def q_to_si(t: LawTables, q: IntArray) -> NDArray[np.float64]:
    """An SI state whose quantisation is (about) q: x_j = (q_j + Z_j) 2^-e_j."""
    return np.ldexp((q + t.quant.zero).astype(float), -t.quant.exp.astype(int))


__all__ = [
    "DEFAULT_COSTS",
    "OPS",
    "LawCosts",
    "count_ops",
    "fit_costs",
    "leaf_cells",
    "static_bound",
    "work_costs",
]
