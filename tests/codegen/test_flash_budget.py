"""The law's flash budget: the synthesis' estimate against the emitted tables, a budget that
binds, and the budget of an MCU profile (one too small for X^I: tests/test_cli.py)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from etcgen.cli import main
from etcgen.codegen.mcu import CONTROLLER_REST_KIB, default_profile, load_profiles
from etcgen.config import load_params
from etcgen.kit.emit import emit
from etcgen.law.index import index_bytes
from etcgen.law.model import UNLIMITED, LawModel
from etcgen.law.tables import point_location
from etcgen.law.vectors import centre_states, facet_states
from etcgen.synthesis import footprint
from etcgen.synthesis.artifact import ControllerArtifact
from etcgen.synthesis.controller import synthesize
from etcgen.synthesis.footprint import INDEX_BYTES, LawFootprint
from tests.codegen.conftest import Emitted
from tests.conftest import small_params


def estimate(art: ControllerArtifact, top_level: int | None = None) -> LawFootprint:
    """The footprint of the polytopes the artifact keeps (up to level ``top_level``), as the
    synthesis counts it."""
    fp = LawFootprint(budget=2**40)
    for piece in art.xi_pieces():
        fp.add(piece, xi=True)
    level = art.arrays["region_level"]
    for k in range(art.n_regions):
        if top_level is None or level[k] <= top_level:
            fp.add(art.region(k))
    return fp


def test_the_estimate_bounds_the_emitted_tables(
    small_artifact: ControllerArtifact, fixed_law: Emitted
) -> None:
    """The synthesis prices a law's tables from above; all it adds is its allowance for the
    index and a byte per row for the wider layout (rows, references and boxes are counted as
    emit writes them)."""
    real = fixed_law.manifest["table_bytes"]
    fp = estimate(small_artifact)
    assert real <= fp.bytes <= real + INDEX_BYTES * fp.polytopes + len(fp.rows)
    assert len(fp.rows) >= fixed_law.manifest["hyperplanes"]
    tables = fixed_law.manifest["tables"]
    real_index = sum(b for name, b in tables.items() if name.startswith(("etc_node", "etc_leaf")))
    assert real_index <= index_bytes(fixed_law.tables.index) <= INDEX_BYTES * fp.polytopes


def test_an_index_over_its_allowance_grows_fewer_leaves(
    small_artifact: ControllerArtifact, fixed_law: Emitted, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Held to half its size, the index has fewer leaves, fits, and the law stays the same."""
    t = fixed_law.tables
    n_poly = t.regions + t.index.xi_box.shape[0]
    per = index_bytes(t.index) // n_poly // 2
    monkeypatch.setattr(footprint, "INDEX_BYTES", per)
    ix = point_location(t, small_artifact)
    assert index_bytes(ix) <= per * n_poly
    assert ix.sets[0].n_leaves < t.index.sets[0].n_leaves
    small = dataclasses.replace(t, index=ix)
    rng = np.random.default_rng(5)
    X = np.vstack([centre_states(small_artifact), facet_states(small_artifact, 400, rng, -1.0)])
    a, b = LawModel(small, budget=UNLIMITED)(X), LawModel(small, full_scan=True)(X)
    assert (a.level >= 0).mean() > 0.5
    assert np.array_equal(a.level, b.level) and np.array_equal(a.region, b.region)
    assert np.array_equal(a.du, b.du)
    assert fixed_law.manifest["flash_budget_bytes"] == 992 * 1024


def test_rows_another_polytope_stored_cost_a_reference() -> None:
    """A polytope whose rows are all stored already adds references, not row records."""
    from etcgen.geometry import Polytope

    A = np.vstack([np.eye(6), -np.eye(6)])
    P = Polytope(A, np.ones(12))
    fp = LawFootprint(budget=10_000)
    first = fp.add(P)
    assert fp.cost(P) == fp.add(P) < first
    assert len(fp.rows) == 12 and fp.shared == 12 and fp.refs == 24


def test_a_polytope_beyond_the_room_is_not_kept() -> None:
    """``try_add`` keeps a polytope only within the room it is given, and says its bytes."""
    from etcgen.geometry import Polytope

    P = Polytope(np.vstack([np.eye(6), -np.eye(6)]), np.ones(12))
    fp = LawFootprint(budget=10_000)
    need = fp.cost(P)
    assert fp.try_add(P, need - 1) == (False, need) and fp.bytes == 0 and fp.polytopes == 0
    assert fp.try_add(P, need) == (True, need) and fp.bytes == need and fp.polytopes == 1


def test_a_binding_budget_keeps_fewer_regions_and_the_tables_fit(
    small_artifact: ControllerArtifact, tmp_path: Path
) -> None:
    full, xi = estimate(small_artifact).bytes, estimate(small_artifact, 0).bytes
    kib = (xi + (full - xi) // 2) // 1024
    p = small_params().replace("design", law_flash_kib=kib)
    art, log = synthesize(p)
    assert art.n_regions < small_artifact.n_regions
    assert any(s["flash_full"] for s in log["levels"])
    assert log["flash"]["estimate_bytes"] <= kib * 1024
    m = emit(art, tmp_path / "src")
    assert m["table_bytes"] <= m["flash_budget_bytes"] == kib * 1024
    # the synthesis' running count is the count of the artifact it wrote
    assert estimate(art).bytes == log["flash"]["estimate_bytes"]


def test_the_default_file_fits_the_default_profile() -> None:
    """The shipped law budget is the default part's flash less its reserve and the rest of the
    controller; --mcu sets another part's."""
    d = default_profile()
    assert d.law_flash_kib == (2048 - 1024 - CONTROLLER_REST_KIB)
    assert load_params().design.law_flash_kib == d.law_flash_kib
    assert load_profiles()["nxp_s32k144"].law_flash_kib == 512 - 64 - CONTROLLER_REST_KIB


def test_mcu_option_errors(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["synth", "--mcu", "nope", "--json"]) != 0
    err = capsys.readouterr().err
    assert "--mcu: unknown MCU profile 'nope'; allowed: nxp_s32k144" in err
    assert main(["emit", "--mcu", "nxp_s32k144", "--controller", "x.npz"]) != 0
    assert "--mcu sizes the synthesis: give it without --controller" in capsys.readouterr().err
