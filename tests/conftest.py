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
#: Fixtures whose tests belong to the slow tier: the full default synthesis, and the ~10 000
#: back-to-back states of the small law (a minute and a half to classify).
SLOW_FIXTURES = frozenset({"default_artifact", "states"})
#: Tests (node-id prefixes) that take more than about ten seconds of CPU on their own: a
#: synthesis on a process pool or a dask cluster, the CLI's full runs, the DT-vs-CT validation
#: classes, MISRA and fuzzing campaigns, a second model or kit build for a determinism check,
#: the identification of a log, the hyperplane trees of the small law, syntheses under a flash
#: budget.
SLOW_TESTS = (
    "tests/synthesis/test_artifact.py::test_same_artifact_on_a_dask_cluster",
    "tests/synthesis/test_artifact.py::test_same_artifact_on_a_process_pool",
    "tests/test_cli.py::test_synth_verify_json",
    "tests/test_cli.py::test_model_validate_and_plot",
    "tests/test_cli.py::test_emit_and_check",
    "tests/model/test_pwa.py::test_dt_against_ct_per_input_class",
    "tests/kit/test_misra.py::",
    "tests/kit/test_fuzz.py::",
    "tests/codegen/test_model_c.py::test_generation_is_deterministic",
    "tests/kit/test_backtoback_kit.py::test_emit_with_tests_is_deterministic_and_traceable",
    "tests/identify/test_fit.py::test_identify_fits_a_small_log_and_writes_a_file_every_command_accepts",
    "tests/codegen/test_law_tree.py::",
    "tests/codegen/test_flash_budget.py::test_a_binding_budget_keeps_fewer_regions_and_the_tables_fit",
    "tests/test_cli.py::test_synth_flash_budget_too_small",
)


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        slow_fixture = SLOW_FIXTURES.intersection(getattr(item, "fixturenames", ()))
        if slow_fixture or item.nodeid.startswith(SLOW_TESTS):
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
