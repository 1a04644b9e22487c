"""Back-to-back checks of the generated C law: C against the bit-exact model, the
index against a full scan, C against the float reference law (levels, feasibility of every du),
a closed loop on the DT model, a corrupted table, and a sanitizer build."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from etcgen.bench.cbuild import build_shared, load
from etcgen.codegen.law_c import law_sources
from etcgen.codegen.law_runner import SANITIZE, build_runner, run_states
from etcgen.codegen.render import write_files
from etcgen.law.model import LawModel
from etcgen.law.tables import KIND_UPPER
from etcgen.law.vectors import CATEGORIES
from etcgen.synthesis.artifact import ControllerArtifact
from etcgen.synthesis.law import BAD_INPUT, OUTSIDE, LawResult
from etcgen.verification.checks import Verifier

from .conftest import Emitted, assert_refines_reference, emitted_law, stacked_states

#: Uniform in-set states whose C level may differ from the reference's (share). The law is
#: tightened by up to TIGHTENING_BUDGET_FRACTION of the target margin; a state that close to
#: the boundary of its level set goes one level up. Measured on the small artifact: ~0.1 %.
LEVEL_DIFF_SHARE = 0.005


def _same(a: LawResult, b: LawResult) -> np.ndarray:
    return (a.level == b.level) & (a.region == b.region) & (a.du == b.du)


@pytest.fixture(scope="module", params=["fixed", "float"])
def law(request: pytest.FixtureRequest) -> Emitted:
    return request.getfixturevalue(f"{request.param}_law")


def test_states_cover_every_category(states: dict[str, np.ndarray], fixed_law: Emitted) -> None:
    X, cat = stacked_states(states)
    assert X.shape[0] >= 10000
    res = fixed_law.c_law(X)
    for i, c in enumerate(CATEGORIES):
        assert (cat == i).sum() > 0, c
    assert set(np.unique(res.level)) >= {BAD_INPUT, OUTSIDE, 0, 1, 2}
    assert np.all(res.level[cat == CATEGORIES.index("nonfinite")] == BAD_INPUT)
    assert np.all(res.level[cat == CATEGORIES.index("out_of_range")] == BAD_INPUT)
    assert np.all(res.du[res.level < 0] == 0.0) and np.all(res.region[res.level < 0] == -1)


def test_c_equals_bit_exact_model(law: Emitted, states: dict[str, np.ndarray]) -> None:
    X, cat = stacked_states(states)
    c, m = law.c_law(X), law.model(X)
    same = _same(c, m)
    counts = {
        name: f"{int(same[cat == i].sum())}/{int((cat == i).sum())}"
        for i, name in enumerate(CATEGORIES)
    }
    assert same.all(), f"{law.numeric}: C == model per category {counts}"


@pytest.mark.parametrize(
    ("widths", "c_width"), [((32, 32, 32, 32, 32), 32), ((24, 24, 16, 32, 24), 24)]
)
def test_every_row_layout_equals_the_model(
    small_artifact: ControllerArtifact,
    states: dict[str, np.ndarray],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    widths: tuple[int, ...],
    c_width: int,
) -> None:
    """The record fields of the layouts the small law does not choose (int32 and int24
    constants, every coefficient width) are read as the model reads its integers."""
    from etcgen.law import tables as law_tables

    encode = law_tables.encode_fixed

    def only(forms, quant, du_exp, budget, q_range=None):  # type: ignore[no-untyped-def]
        enc = encode(forms, quant, du_exp, widths, c_width, q_range)
        assert enc is not None
        yield enc

    monkeypatch.setattr(law_tables, "fixed_candidates", only)
    monkeypatch.setattr(law_tables, "_BUILT", {})
    em = emitted_law(small_artifact, tmp_path, "fixed")
    assert em.tables.fixed is not None and em.tables.fixed.c_width == c_width
    X, _ = stacked_states(states)
    assert _same(em.c_law(X), em.model(X)).all()


def _c_budgeted(
    law: Emitted, X: np.ndarray, budget: int
) -> tuple[LawResult, np.ndarray, np.ndarray]:
    """etc_law_budgeted through cffi: (result, etc_law_work(), etc_law_truncated())."""
    x, du = law.ffi.new("float[5]"), law.ffi.new("float *")
    n = X.shape[0]
    lev, reg, out = np.empty(n, np.intp), np.empty(n, np.intp), np.empty(n)
    work, cut = np.empty(n, np.int64), np.empty(n, bool)
    for i in range(n):
        x[0:5] = [float(v) for v in X[i]]
        lev[i] = law.lib.etc_law_budgeted(x, du, budget)
        reg[i], out[i] = law.lib.etc_law_region(), du[0]
        work[i], cut[i] = law.lib.etc_law_work(), law.lib.etc_law_truncated() != 0
    return LawResult(out, lev, reg), work, cut


@pytest.mark.parametrize("share", [0.5, 0.15])
def test_work_budget_stops_the_search_as_the_model_does(
    law: Emitted, states: dict[str, np.ndarray], share: float
) -> None:
    """A budget that stops part of the searches: C equals the model in level, region, du, work
    and truncation; no call spends more than its budget; an unstopped search finds what the
    unlimited law finds, and a stopped one either the same level (the lower ones were searched
    to the end) or nothing (ETC_OUTSIDE)."""
    X, _ = stacked_states(states)
    X = X[:: max(1, X.shape[0] // 3000)].astype(np.float32).astype(np.float64)
    full = LawModel(law.tables).search(X)
    budget = int(share * full.work.max())
    m = LawModel(law.tables, budget=budget).search(X)
    c, work, cut = _c_budgeted(law, X, budget)
    assert _same(c, m.result).all() and np.array_equal(work, m.work)
    assert np.array_equal(cut, m.truncated)
    assert work.max() <= budget and cut.any() and (~cut).any()
    assert np.array_equal(full.work[~cut], work[~cut])
    assert _same(m.result, full.result)[~cut].all()
    kept = cut & (m.result.level >= 0)
    assert np.array_equal(m.result.level[kept], full.result.level[kept])
    assert np.all(m.result.level[cut & ~kept] == OUTSIDE)


def test_cffi_constants(fixed_law: Emitted) -> None:
    lib = fixed_law.lib
    assert (lib.ETC_NXBAR, lib.ETC_OUTSIDE, lib.ETC_BAD_INPUT) == (5, OUTSIDE, BAD_INPUT)
    du = fixed_law.ffi.new("float *", 1.0)
    x = fixed_law.ffi.new("float[5]", [float("nan")] * 5)
    assert lib.etc_law(x, du) == BAD_INPUT and du[0] == 0.0 and lib.etc_law_region() == -1
    assert lib.etc_law(fixed_law.ffi.NULL, du) == BAD_INPUT


def test_index_does_not_change_the_law(law: Emitted, states: dict[str, np.ndarray]) -> None:
    X, _ = stacked_states(states)
    assert _same(law.model(X), LawModel(law.tables, full_scan=True)(X)).all()


def test_against_the_reference_law(
    law: Emitted, small_artifact: ControllerArtifact, states: dict[str, np.ndarray]
) -> None:
    X, cat = stacked_states(states)
    X = X.astype(np.float32).astype(np.float64)  # the states etc_law receives
    assert_refines_reference(small_artifact, X, cat, law.c_law(X), LEVEL_DIFF_SHARE, law.numeric)


def test_closed_loop_reaches_xi(law: Emitted, small_artifact: ControllerArtifact) -> None:
    """From uniform states of each level the C law on the DT model reaches X^I within the table
    level + 1 steps, never leaves the covered set on the way and stays in X^I."""
    v = Verifier(small_artifact)
    rng = np.random.default_rng(5)
    for z in range(1, small_artifact.n_levels + 1):
        ks = small_artifact.regions_of_level(z)
        X = np.vstack([v.sample_region(int(k), 6, rng) for k in ks])
        lev = law.c_law(v.to_si(X)).level
        X = X[lev == z]
        assert X.shape[0] > 20
        reached = np.full(X.shape[0], -1)
        for step in range(z + 1 + 20):
            res = law.c_law(v.to_si(X))
            assert np.all(res.level >= 0), f"level {z}, step {step}: left the covered set"
            inside = v.in_xi(X)
            reached = np.where((reached < 0) & inside, step, reached)
            assert not np.any((reached >= 0) & ~inside), f"level {z}: left X^I again"
            X = v.aug.step(X, res.du)
        assert np.all((reached >= 0) & (reached <= z + 1)), f"level {z}: {reached.max()} steps"


def test_a_corrupted_table_entry_is_detected(
    fixed_law: Emitted,
    small_artifact: ControllerArtifact,
    states: dict[str, np.ndarray],
    tmp_path: Path,
) -> None:
    t = fixed_law.tables
    assert t.fixed is not None
    X = states["uniform"]
    m = fixed_law.model(X)
    i = int(np.flatnonzero(m.level == 1)[0])  # a state of level 1 and its region's rows
    k = int(m.region[i])
    refs = t.store.polytope_refs(False, k)
    upper = refs[t.forms.kind[refs] == KIND_UPPER]
    _, X32, Q = t.quant.quantize(X[i : i + 1])
    V = fixed_law.model._values(upper, Q, X32)[0]
    h = int(upper[np.argmin(V >> t.fixed.sh[upper])])  # the row that bounds du from above
    C = t.fixed.C.copy()
    C[h] -= max(1, abs(int(C[h])) // 4)
    bad = dataclasses.replace(t, fixed=dataclasses.replace(t.fixed, C=C))
    files, _ = law_sources(small_artifact, bad)
    d = tmp_path / "corrupt"
    write_files(d, files)
    ffi, lib = load(d / "etc_controller.h", build_shared([d / "etc_law.c"], [d], "etc_law_bad"))
    corrupted = Emitted("fixed", d, {}, bad, fixed_law.model, ffi, lib)
    diff = ~_same(corrupted.c_law(X), m)
    assert diff[i] and diff.sum() >= 1


def test_sanitizer_build_runs_clean(
    law: Emitted, states: dict[str, np.ndarray], tmp_path: Path
) -> None:
    exe = build_runner(law.dir, tmp_path / f"runner_{law.numeric}", SANITIZE)
    X, _ = stacked_states(states)
    res, err = run_states(exe, X)
    assert err == "", err[-2000:]
    assert _same(res, law.model(X)).all()
