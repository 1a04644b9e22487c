"""Fixtures of the generated-law tests: the SMALL artifact's (tests/conftest.py) emitted sources
(fixed and float32), the cffi bindings and the test states in categories."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from etcgen.bench.cbuild import build_shared, load
from etcgen.kit.emit import emit
from etcgen.law.model import LawModel
from etcgen.law.tables import LawTables, build_tables
from etcgen.law.vectors import law_states
from etcgen.synthesis.artifact import ControllerArtifact
from etcgen.synthesis.law import LawResult


@dataclass
class Emitted:
    """One emitted directory with its tables, model and C binding."""

    numeric: str
    dir: Path
    manifest: dict[str, Any]
    tables: LawTables
    model: LawModel
    ffi: Any
    lib: Any

    def c_law(self, X: np.ndarray) -> LawResult:
        """etc_law through cffi, state by state."""
        x = self.ffi.new("float[5]")
        du = self.ffi.new("float *")
        n = X.shape[0]
        lev, reg, out = np.empty(n, np.intp), np.empty(n, np.intp), np.empty(n)
        for i in range(n):
            x[0:5] = [float(v) for v in X[i]]
            lev[i] = self.lib.etc_law(x, du)
            reg[i] = self.lib.etc_law_region()
            out[i] = du[0]
        return LawResult(out, lev, reg)


def emitted_law(art: ControllerArtifact, d: Path, numeric: str) -> Emitted:
    """The law of ``art`` emitted into ``d`` (``numeric`` rows), its tables, its bit-exact model
    at the emitted work budget and its C built and bound with cffi."""
    manifest = emit(art, d, numeric)
    t = build_tables(art, numeric)
    so = build_shared([d / "etc_law.c"], [d], f"etc_law_{numeric}")
    ffi, lib = load(d / "etc_controller.h", so)
    return Emitted(numeric, d, manifest, t, LawModel(t, budget=manifest["work_budget"]), ffi, lib)


@pytest.fixture(scope="session")
def fixed_law(
    small_artifact: ControllerArtifact, tmp_path_factory: pytest.TempPathFactory
) -> Emitted:
    return emitted_law(small_artifact, tmp_path_factory.mktemp("law_fixed"), "fixed")


@pytest.fixture(scope="session")
def float_law(
    small_artifact: ControllerArtifact, tmp_path_factory: pytest.TempPathFactory
) -> Emitted:
    return emitted_law(small_artifact, tmp_path_factory.mktemp("law_float"), "float")


@pytest.fixture(scope="session")
def states(small_artifact: ControllerArtifact) -> dict[str, np.ndarray]:
    """~10 000 states in the categories of etcgen.law.vectors."""
    return law_states(small_artifact, np.random.default_rng(4), per_region=60, n_other=1500)


def stacked_states(states: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """The test states of every category stacked, and the category index of each."""
    from etcgen.law.vectors import CATEGORIES

    X = np.vstack([states[c] for c in CATEGORIES])
    cat = np.concatenate([np.full(states[c].shape[0], i) for i, c in enumerate(CATEGORIES)])
    return X, cat


def assert_refines_reference(
    art: ControllerArtifact,
    X: np.ndarray,
    cat: np.ndarray,
    c: LawResult,
    limit: float,
    label: str,
    truncated: np.ndarray | None = None,
) -> float:
    """The C results ``c`` on float32-valued states X (categories ``cat``) against the float
    reference law: the same bad inputs, the C level never below the reference's, the level
    differing on at most ``limit`` of the uniform in-set states whose search the work budget
    did not stop (``truncated``), every C du feasible (Sec. IV-A constraints, successor in the
    level z-1 set, X^I for z <= 1). Returns the share of uniform in-set states whose level the
    budget changed (stopped before the search found the reference's level)."""
    from etcgen.law.vectors import CATEGORIES
    from etcgen.synthesis.law import BAD_INPUT, OUTSIDE, ReferenceLaw
    from etcgen.verification.checks import Verifier

    ref = ReferenceLaw(art)(X)
    assert np.array_equal(c.level == BAD_INPUT, ref.level == BAD_INPUT)
    inf = np.iinfo(np.intp).max
    c_lev = np.where(c.level == OUTSIDE, inf, c.level)
    r_lev = np.where(ref.level == OUTSIDE, inf, ref.level)
    assert not np.any(c_lev < r_lev), "the C level is never below the reference's"
    cut = np.zeros(X.shape[0], dtype=bool) if truncated is None else truncated
    uni = (cat == CATEGORIES.index("uniform")) & (ref.level >= 0)
    share = float(np.mean(c.level[uni & ~cut] != ref.level[uni & ~cut]))
    assert share <= limit, f"{label}: level differs on {share:.3%} of uniform states"
    v = Verifier(art)
    got = c.level >= 0
    Xi = v.aug.to_internal(X[got])
    du, lev = c.du[got], c.level[got]
    ok = v.constraints_ok(Xi, du)
    in_target = v.successor_in_target(Xi, du, lev)
    assert (ok & in_target).all(), f"{label}: {int((~(ok & in_target)).sum())} infeasible C du"
    lost = cut & (c.level != ref.level)
    return float(np.mean(lost[uni])) if uni.any() else 0.0
