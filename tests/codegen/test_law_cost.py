"""The work bounds of the C law (etcgen/law/cost.py, etcgen/law/index.py) on the SMALL
artifact: the exact box depth against brute force, leaf cells against the tree descent, the
cover certificate against the model, and the static bound of a complete search against the
operation counts of every test state (the counts themselves are checked against QEMU in
tests/sil/test_pil_budget.py)."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest

from etcgen.law.cost import DEFAULT_COSTS, OPS, count_ops, leaf_cells, static_bound
from etcgen.law.index import cell_work, max_weight_point
from etcgen.law.model import LawModel
from etcgen.law.tables import poly_rows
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


def _p(t, X):  # type: ignore[no-untyped-def]
    good, _, Q = t.quant.quantize(X)
    return np.column_stack([Q, Q[:, I_R] - Q[:, I_TH]])[good], good


def test_sets_share_one_tree_whose_cells_hold_their_states(
    fixed_law: Emitted, states: dict[str, np.ndarray]
) -> None:
    t = fixed_law.tables
    P, _ = _p(t, np.vstack([states["uniform"], states["outside"]]))
    g0 = t.index.sets[0]
    for g in t.index.sets[1:]:
        assert g.root == g0.root and np.array_equal(g.child, g0.child)
        assert np.array_equal(g.thr, g0.thr) and np.array_equal(g.axis, g0.axis)
    cells = leaf_cells(g0)[g0.leaf_of(P)]
    assert np.all((cells[:, :, 0] <= P) & (P <= cells[:, :, 1]))


def test_a_cover_holds_at_every_state_of_its_cell(
    fixed_law: Emitted, states: dict[str, np.ndarray]
) -> None:
    """Where the certificate says a polytope covers a cell (small cells around in-set test
    states), the bit-exact model accepts every sampled state of that cell in it (box, rows and
    a non-empty interval); a polytope it certifies to reject the cell (the lists drop those)
    rejects them all."""
    from etcgen.law.cost import q_to_si

    t = fixed_law.tables
    pr = poly_rows(t)
    rng = np.random.default_rng(3)
    P, _ = _p(t, states["uniform"][:60])
    full = LawModel(t, full_scan=True)
    covered = rejected = 0
    for p in P:
        half = np.full(6, 2**12, dtype=np.int64)
        cell = np.stack([p - half, p + half], axis=1)
        q = p[None, :5] + rng.integers(-(2**12), 2**12 + 1, size=(40, 5))
        X = np.array([q_to_si(t, x) for x in q])
        Pq, ok = _p(t, X)
        inside = np.all((cell[None, :, 0] <= Pq) & (Pq <= cell[None, :, 1]), axis=1)
        Xin = X[ok][inside]
        if Xin.shape[0] == 0:
            continue
        for s, g in enumerate(t.index.sets[1:], start=1):
            cw = cell_work(pr, g.items, cell)
            w = full._walk(s, *_qpx(t, Xin))
            assert np.all(w.ok[:, cw.covers]), s
            covered += int(cw.covers.sum())
            early = cw.meets & (cw.rows < pr.seg[g.items + 1] - pr.seg[g.items])
            assert np.all(cw.rejects[early]) and not np.any(cw.rejects & ~cw.meets), s
            assert not np.any(w.ok[:, cw.rejects]), s
            rejected += int(cw.rejects.sum())
    assert covered > 0 and rejected > 0


def test_lists_hold_no_polytope_their_cell_rejects(fixed_law: Emitted) -> None:
    """No list entry is certified to reject every state of its leaf cell (a polytope that
    never holds there is never a hit, and its box test and rows would only cost work)."""
    from etcgen.law.index import leaf_lists_c

    t = fixed_law.tables
    pr = poly_rows(t)
    g0 = t.index.sets[0]
    cells = leaf_cells(g0)
    listed = 0
    for leaf in range(g0.n_leaves):
        for items in leaf_lists_c(t.index.sets, leaf, t.regions):
            if items.size:
                assert not cell_work(pr, items, cells[leaf]).rejects.any(), leaf
                listed += items.size
    assert listed > 0


def _qpx(t, X):  # type: ignore[no-untyped-def]
    _, X32, Q = t.quant.quantize(X)
    return Q, np.column_stack([Q, Q[:, I_R] - Q[:, I_TH]]), X32


@pytest.mark.parametrize("law", ["fixed", "float"])
def test_static_bound_covers_every_state(
    law: str, fixed_law: Emitted, float_law: Emitted, states: dict[str, np.ndarray]
) -> None:
    """The bound of a complete search (no work budget) prices at least every state's counts;
    the one stored in the manifest at emit time is the one recomputed from the tables."""
    e = fixed_law if law == "fixed" else float_law
    t = e.tables
    X = np.vstack(list(states.values()))
    priced = DEFAULT_COSTS.price(count_ops(t, X))
    bound = static_bound(t)
    assert priced.max() <= bound["instructions"]
    assert e.manifest["index"]["static_bound"]["instructions"] == bound["instructions"]
    # a leaf costs its descent at least: the deepest leaf's descent is within the bound
    assert bound["instructions"] >= DEFAULT_COSTS.nodes * bound["max_depth"]


def test_bad_inputs_cost_no_search(fixed_law: Emitted, states: dict[str, np.ndarray]) -> None:
    counts = count_ops(fixed_law.tables, np.vstack([states["nonfinite"], states["out_of_range"]]))
    assert all(int(counts[op].max()) == 0 for op in OPS)


def test_bound_of_empty_lists(fixed_law: Emitted) -> None:
    """Lists without candidates cost nothing beyond the descent: emptying every list leaves
    the fixed part and the deepest descent."""
    t = fixed_law.tables
    sets = tuple(
        dataclasses.replace(g, leaf_start=np.zeros_like(g.leaf_start), leaf_items=g.leaf_items[:0])
        for g in t.index.sets
    )
    t0 = dataclasses.replace(t, index=dataclasses.replace(t.index, sets=sets))
    less = static_bound(t0)
    want = DEFAULT_COSTS.fixed + DEFAULT_COSTS.sets * len(sets)
    assert less["instructions"] == want + DEFAULT_COSTS.nodes * less["max_depth"]
    assert less["instructions"] < static_bound(t)["instructions"]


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
