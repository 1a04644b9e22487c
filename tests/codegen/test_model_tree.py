"""The locate tree of the C model's tables (etcgen/codegen/model_tables.py) against the cells."""

from __future__ import annotations

import numpy as np
import pytest

from etcgen.codegen.model_tables import _TreeBuilder, _vertices, model_tables
from etcgen.config import load_params
from etcgen.estimation.ukf import ukf_model_params
from etcgen.model.pwa import NX, PWAModel

MODEL = PWAModel(ukf_model_params(load_params()))
TABLES = model_tables(MODEL)


def _leaf_cells(code: int) -> set[int]:
    if code < 0:
        return {-1 - code}
    return set().union(*(_leaf_cells(int(c)) for c in TABLES.tree.next[code]))


def test_every_cell_is_a_leaf_of_its_bucket_only() -> None:
    seen: list[int] = []
    for root in TABLES.tree.root:
        seen += sorted(_leaf_cells(root))
    assert sorted(set(seen)) == list(range(len(MODEL.dynamics)))
    assert len(seen) == len(MODEL.dynamics)  # no cell in two buckets


def test_tree_finds_the_cell_of_the_python_model() -> None:
    rng = np.random.default_rng(7)
    lo, hi = MODEL.box_lo_si, MODEL.box_hi_si
    Z = rng.uniform(lo - 0.1 * (hi - lo), hi + 0.1 * (hi - lo), size=(20000, NX + 1))
    want = MODEL.locate(Z[:, :NX], Z[:, NX])
    Zc = np.clip(Z, lo, hi)  # the violation of a cell at the clipped point
    X = MODEL.to_internal(Z[:, :NX])
    differ = 0
    for k in range(Z.shape[0]):
        got = TABLES.locate(X[k], float(Z[k, NX]))
        if got != want[k]:  # only on a facet: the tree's cell must contain the point
            differ += 1
            viol = MODEL.violations(Zc[k : k + 1, :NX], Zc[k : k + 1, NX])[0, got]
            assert viol <= 1e-6, (k, got, int(want[k]), viol)
    assert differ <= 2e-4 * Z.shape[0]


def test_a_lookup_is_shorter_than_the_scan_it_replaces() -> None:
    sizes = [len(_leaf_cells(r)) for r in TABLES.tree.root]
    assert TABLES.tree.depth() < max(sizes)


def test_cells_that_do_not_partition_are_refused() -> None:
    d = MODEL.dynamics[0]
    V = [_vertices(d.H, d.h)] * 2  # the same cell twice: no facet separates them
    norm = np.linalg.norm(d.H, axis=1)
    with pytest.raises(ValueError, match=r"no facet separates the cells \[0, 1\]"):
        _TreeBuilder().grow([0, 1], d.H / norm[:, None], d.h / norm, V)
