"""Session fixtures shared across the suite: the DEFAULT controller, synthesised once per run.

CI runs the full default synthesis once (cached under build/controllers, keyed by the parameter
hash and the synthesis revision, so a re-run of the suite on the same checkout reuses it).

Test tiers: every test that needs the default synthesis (the ``default_artifact`` fixture, directly
or through another fixture) is marked ``slow`` here, so ``pytest -m "not slow"`` is the fast tier
for contributors (small configurations only); tests that are slow for another reason (QEMU,
fuzzing, a MISRA run) carry ``@pytest.mark.slow`` themselves."""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor

import pytest

from etcgen.config import ThrottleParams, load_params
from etcgen.synthesis.artifact import ControllerArtifact
from etcgen.synthesis.controller import cached_synthesis, synthesize

#: Worker processes for the default synthesis (CI has 2 cores).
SYNTH_JOBS = 2
#: Fixtures that need the full default synthesis: their tests belong to the slow tier.
SLOW_FIXTURES = frozenset({"default_artifact"})


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        if SLOW_FIXTURES.intersection(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.slow)


@pytest.fixture(scope="session")
def small_artifact() -> ControllerArtifact:
    """A SMALL artifact for the code-generation and kit tests (2 levels, 25 regions per level,
    ~10 s), synthesised once per session."""
    return synthesize(small_params())[0]


def small_params() -> ThrottleParams:
    return load_params().replace("design", levels=2, level_cap=25, switch_subdivisions=1)


@pytest.fixture(scope="session")
def default_artifact() -> ControllerArtifact:
    with ProcessPoolExecutor(SYNTH_JOBS) as ex:
        art, _, _ = cached_synthesis(load_params(), executor=ex)
    return art
