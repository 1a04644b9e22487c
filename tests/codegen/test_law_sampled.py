"""The point location with lists chosen within a work target (``etcgen.law.sampled``) on the
SMALL artifact: its complete search within the target by the static bound recomputed from the
leaf cells and by the priced searches of the bit-exact model, the generated C bit-exact on it,
every accepted du feasible, and the loss it reports true to an independent recount."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from etcgen.law import tables as law_tables
from etcgen.law.cost import static_bound
from etcgen.law.index import DEFAULT_COSTS, index_bytes
from etcgen.law.model import LawModel
from etcgen.law.sampled import held_out_loss, targeted_index
from etcgen.law.tables import LawTables
from etcgen.synthesis.artifact import ControllerArtifact

from .conftest import Emitted, assert_refines_reference, emitted_law, stacked_states

#: Allowances of the chosen index here: list entries and leaves.
MAX_BYTES, MAX_LEAVES = 64 * 1024, 400


@pytest.fixture(scope="module")
def target() -> int:
    """Instructions of one call: about what a governed step at 0.2 ms leaves each call."""
    return 6000


@pytest.fixture(scope="module")
def chosen(fixed_law: Emitted, small_artifact: ControllerArtifact, target: int) -> LawTables:
    ix = targeted_index(fixed_law.tables, small_artifact, target, MAX_BYTES, MAX_LEAVES)
    return dataclasses.replace(fixed_law.tables, index=ix)


def test_the_complete_search_costs_at_most_the_target(
    fixed_law: Emitted, chosen: LawTables, target: int, states: dict[str, np.ndarray]
) -> None:
    assert static_bound(chosen)["instructions"] <= target
    assert index_bytes(chosen.index) <= MAX_BYTES
    assert chosen.index.sets[0].n_leaves <= MAX_LEAVES
    X, _ = stacked_states(states)
    assert DEFAULT_COSTS.price(LawModel(chosen).search(X).counts).max() <= target
    # the complete lists' searches of the same states go beyond it: the target binds
    assert static_bound(fixed_law.tables)["instructions"] > target
    assert DEFAULT_COSTS.price(LawModel(fixed_law.tables).search(X).counts).max() > target


def test_c_law_is_bit_exact_and_every_du_feasible(
    chosen: LawTables,
    small_artifact: ControllerArtifact,
    states: dict[str, np.ndarray],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The C code emitted from the chosen lists equals their model; where it accepts a state
    its level is never below the reference law's and its du is feasible."""
    monkeypatch.setitem(law_tables._BUILT, (small_artifact.digest(), "fixed"), chosen)
    law = emitted_law(small_artifact, tmp_path, "fixed")
    assert law.tables is chosen
    X, cat = stacked_states(states)
    X = X.astype(np.float32).astype(np.float64)
    c, m = law.c_law(X), LawModel(chosen)(X)
    assert np.array_equal(c.level, m.level) and np.array_equal(c.region, m.region)
    assert np.array_equal(c.du, m.du)
    assert (c.level >= 0).mean() > 0.5
    assert_refines_reference(small_artifact, X, cat, c, 1.0, "chosen lists")


def test_the_reported_loss_agrees_with_the_full_scan(
    chosen: LawTables, small_artifact: ControllerArtifact, states: dict[str, np.ndarray]
) -> None:
    """The loss ``held_out_loss`` reports (full law from the float polytopes) against a recount
    with the bit-exact full scan on other states (the fixture's uniform ones): per level within
    sampling error."""
    loss = held_out_loss(chosen, small_artifact)
    X = states["uniform"].astype(np.float32).astype(np.float64)
    full, got = LawModel(chosen, full_scan=True)(X).level, LawModel(chosen)(X).level
    assert loss["states"] > 1000 and loss["level_equal"] > 0.5
    compared = 0
    for z, f in loss["per_level"].items():
        m = full == z
        if m.sum() < 200:  # fewer states: their sampling error alone exceeds the tolerance
            continue
        share = float(np.mean(got[m] == z))
        assert abs(share - f["level_equal"]) <= 0.05, (z, share, f)
        compared += 1
    assert compared >= 2
