"""The work bounds of the C law (etcgen/law/cost.py) on the SMALL artifact: the exact box
depth against brute force, leaf cells against the tree descent, and the static bounds against
the operation counts of every test state (the counts themselves are checked against QEMU in
tests/sil/test_pil_budget.py)."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest

from etcgen.law.cost import (
    DEFAULT_COSTS,
    OPS,
    count_ops,
    leaf_cells,
    leaf_depths,
    max_weight_point,
    refined_bound,
    static_bound,
)
from etcgen.synthesis.augmented import I_R, I_TH
from tests.codegen.conftest import Emitted


def test_max_weight_point_equals_brute_force() -> None:
    rng = np.random.default_rng(0)
    for _ in range(30):
        n, d = int(rng.integers(1, 9)), 3
        lo = rng.integers(0, 6, size=(n, d))
        hi = lo + rng.integers(0, 4, size=(n, d))
        w = rng.integers(1, 10, size=n).astype(float)
        brute = 0.0
        for pt in itertools.product(range(10), repeat=d):
            inside = np.all((lo <= pt) & (np.array(pt) <= hi), axis=1)
            brute = max(brute, float(w[inside].sum()))
        assert max_weight_point(lo, hi, w) == brute


def test_leaf_cells_hold_the_states_of_their_leaf(
    fixed_law: Emitted, states: dict[str, np.ndarray]
) -> None:
    t = fixed_law.tables
    X = np.vstack([states["uniform"], states["outside"]])
    good, _, Q = t.quant.quantize(X)
    P = np.column_stack([Q, Q[:, I_R] - Q[:, I_TH]])[good]
    for g in t.index.sets:
        cells = leaf_cells(g)[g.leaf_of(P)]
        assert np.all((cells[:, :, 0] <= P) & (P <= cells[:, :, 1]))


@pytest.mark.parametrize("law", ["fixed", "float"])
def test_static_bounds_cover_every_state(
    law: str, fixed_law: Emitted, float_law: Emitted, states: dict[str, np.ndarray]
) -> None:
    e = fixed_law if law == "fixed" else float_law
    t = e.tables
    X = np.vstack(list(states.values()))
    counts = count_ops(t, X)
    bound = static_bound(t.index, t.quant.qmax, DEFAULT_COSTS)
    for op in OPS:
        assert counts[op].max() <= bound["counts"][op], op
    priced = DEFAULT_COSTS.price(counts)
    assert priced.max() <= bound["instructions"]
    refined = refined_bound(t, DEFAULT_COSTS, nodes=5)
    assert priced.max() <= refined["instructions"] <= bound["instructions"]
    assert e.manifest["index"]["static_bound"]["instructions"] == bound["instructions"]
    assert e.manifest["index"]["worst_case_rows"] <= e.manifest["index"]["crude_rows"]


def test_bad_inputs_cost_no_search(fixed_law: Emitted, states: dict[str, np.ndarray]) -> None:
    counts = count_ops(fixed_law.tables, np.vstack([states["nonfinite"], states["out_of_range"]]))
    assert all(int(counts[op].max()) == 0 for op in OPS)


def test_bounds_of_empty_leaves(fixed_law: Emitted) -> None:
    """A leaf without candidates costs its descent only (no box test, no row)."""
    t = fixed_law.tables
    g = t.index.sets[-1]
    empty = dataclasses.replace(
        g, leaf_start=np.zeros_like(g.leaf_start), leaf_items=g.leaf_items[:0]
    )
    sets = (*t.index.sets[:-1], empty)
    t0 = dataclasses.replace(t, index=dataclasses.replace(t.index, sets=sets))
    full = refined_bound(t, DEFAULT_COSTS, nodes=0)
    less = refined_bound(t0, DEFAULT_COSTS, nodes=0)
    nodes = DEFAULT_COSTS.nodes * int(leaf_depths(empty).max(initial=0))
    assert less["per_set"][-1]["instructions"] == DEFAULT_COSTS.sets + nodes
    assert less["instructions"] < full["instructions"]
    assert static_bound(t0.index, t.quant.qmax, DEFAULT_COSTS)["per_set"][-1]["counts"]["rows"] == 0


def test_budget_bound_takes_the_smallest_admissible_cost_model(
    fixed_law: Emitted, states: dict[str, np.ndarray]
) -> None:
    """etcgen.bench.pil: the shipped costs enter the work-budget bound only where they bound every
    measured call; of the admissible models the smaller bound is taken. A fitted model that
    puts 30 % more on a node descent (as a least-squares fit of collinear operations can)
    must not decide the bound when the shipped costs explain the calls as well."""
    from etcgen.bench.pil import RESOLUTION, admissible_costs, budget_bound

    t = fixed_law.tables
    X = np.vstack([states["uniform"], states["outside"]])
    counts = count_ops(t, X, 5000)
    measured = DEFAULT_COSTS.price(counts)  # calls the shipped model prices exactly
    fitted = dataclasses.replace(DEFAULT_COSTS, nodes=round(1.3 * DEFAULT_COSTS.nodes))
    models = admissible_costs(fitted, counts, measured)
    assert models == [fitted, DEFAULT_COSTS]
    wb = budget_bound(t, models, 5000, 2)
    assert wb["costs"] == "shipped" and wb["largest_cost_ratio"] == 1.0
    assert wb["instructions"] == 2 * DEFAULT_COSTS.fixed + 5000
    assert budget_bound(t, [fitted], 5000, 2)["instructions"] > wb["instructions"]
    # calls the shipped model underprices by more than the resolution: only the fit remains
    heavier = measured + RESOLUTION + 1
    assert admissible_costs(fitted, counts, heavier) == [fitted]
