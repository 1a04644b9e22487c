"""The oblique search trees of benchmarks/bench_tree.py on the SMALL artifact: every tree's
leaf lists keep the polytopes their states can hit, so the first hit per set, the level and the
region equal the full scan of the bit-exact model (LawModel(full_scan=True))."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from etcgen.law.tables import build_tables
from etcgen.synthesis.artifact import ControllerArtifact

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))

import bench_tree


def test_hyperplane_trees_equal_the_full_scan(small_artifact: ControllerArtifact) -> None:
    t = build_tables(small_artifact)
    trees, _, _ = bench_tree.build_trees(t, leaf_max=4)
    assert len(trees) == len(t.index.sets)
    for tree in trees:
        assert tree.a.size == 0 or np.abs(tree.a).max() < 2**15  # int16 coefficients
        assert np.diff(tree.leaf_start).max() <= 8  # split down to a few candidates
    X = bench_tree.check_states(small_artifact, 6000, np.random.default_rng(1))
    m = bench_tree.check(t, trees, X)
    assert m["states"] > 6000
    assert m["first_hit"] == 0 and m["level"] == 0 and m["region"] == 0
