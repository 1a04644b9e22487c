"""Back-to-back of the DEFAULT law (the full synthesis CI runs once): the generated C, its
bit-exact model and the float reference law on ~10 000 states in the categories of
etcgen.law.vectors (the 100 000-state run is benchmarks/bench_law.py)."""

from __future__ import annotations

import numpy as np
import pytest

from etcgen.law.vectors import CATEGORIES, law_states
from etcgen.synthesis.artifact import ControllerArtifact

from .conftest import Emitted, assert_refines_reference, emitted_law

LEVEL_DIFF_SHARE = 0.001  # on uniform in-set states
#: Uniform in-set states whose search the default work budget (firmware.law_work_budget) stops
#: before it finds their level: they go to the governor or the fallback. Measured: 0.18 %.
BUDGET_LOSS_SHARE = 0.005


@pytest.fixture(scope="module")
def default_law(
    default_artifact: ControllerArtifact, tmp_path_factory: pytest.TempPathFactory
) -> Emitted:
    return emitted_law(default_artifact, tmp_path_factory.mktemp("default_law"), "fixed")


@pytest.fixture(scope="module")
def default_states(default_artifact: ControllerArtifact) -> tuple[np.ndarray, np.ndarray]:
    S = law_states(default_artifact, np.random.default_rng(11), per_region=5, n_other=400)
    X = np.vstack([S[c] for c in CATEGORIES]).astype(np.float32).astype(np.float64)
    cat = np.concatenate([np.full(S[c].shape[0], i) for i, c in enumerate(CATEGORIES)])
    return X, cat


def test_default_c_law_equals_model_and_refines_the_reference(
    default_law: Emitted,
    default_artifact: ControllerArtifact,
    default_states: tuple[np.ndarray, np.ndarray],
) -> None:
    X, cat = default_states
    assert X.shape[0] >= 10000
    c, found = default_law.c_law(X), default_law.model.search(X)
    m = found.result
    same = (c.level == m.level) & (c.region == m.region) & (c.du == m.du)
    assert same.all(), f"C != bit-exact model on {int((~same).sum())} states"
    assert default_law.model.budget == default_law.manifest["work_budget"] < 2**32 - 1
    lost = assert_refines_reference(
        default_artifact, X, cat, c, LEVEL_DIFF_SHARE, "default", found.truncated
    )
    assert lost <= BUDGET_LOSS_SHARE, f"the work budget costs {lost:.2%} of the levels"
