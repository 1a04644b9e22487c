"""The time budget of etc_step on the Cortex-M4F (firmware-in-the-loop must-show): the DEFAULT
controller's firmware under QEMU on one scenario and on adversarial states, its static bound,
stack and size. Instruction counts only (deterministic: QEMU -icount), no wall time."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from etcgen.bench.pil import (
    RESOLUTION,
    STACK_BUDGET,
    AdversarialSizes,
    PilSession,
    tools_available,
    worst_case_report,
)
from etcgen.bench.sil import sources_for
from etcgen.codegen.mcu import BUDGET_S, default_profile, profile
from etcgen.config import load_params
from etcgen.law.cost import DEFAULT_COSTS, count_ops
from etcgen.law.model import c_budget
from etcgen.law.tables import build_tables
from etcgen.model.scenarios import SCENARIOS
from etcgen.synthesis.artifact import ControllerArtifact

if not tools_available():
    if os.environ.get("CI") == "true":
        pytest.fail("arm-none-eabi-gcc / qemu-system-arm missing in CI", pytrace=False)
    pytest.skip("arm-none-eabi-gcc or qemu-system-arm not installed", allow_module_level=True)

#: Small enough for CI (the default `etcgen pil` run uses 400 per kind and 60 sub-cells).
SIZES = AdversarialSizes(per_region=1, other=120, steps=120, deep_leaves=20)


@pytest.fixture(scope="module")
def report(
    default_artifact: ControllerArtifact, tmp_path_factory: pytest.TempPathFactory
) -> dict[str, Any]:
    p = load_params()
    src = sources_for(default_artifact, p)
    sc = [SCENARIOS["step1_through_lh"]]
    return worst_case_report(p, default_artifact, src, tmp_path_factory.mktemp("wc"), sc, SIZES)


def test_traced_instructions_equal_the_systick_counts(report: dict[str, Any]) -> None:
    """An exact execution trace (one instruction per block) against the icount clock."""
    cc = report["cross_check"]
    assert cc["states"] == len(cc["exact"]) >= 1
    assert cc["agrees"] and cc["max_abs_difference"] <= RESOLUTION
    assert min(cc["exact"]) > 1000  # the heaviest calls: real searches, not an early exit


def test_static_bound_covers_every_measured_call(report: dict[str, Any]) -> None:
    adv, sb = report["adversarial"], report["static_bound"]
    assert adv["etc_law"]["all"]["worst"] <= sb["etc_law"]
    assert adv["etc_step"]["worst"] <= sb["etc_step"]
    assert sb["etc_law"] <= sb["complete_search"]["instructions"]
    wb = sb["work_budget"]  # the budget's bound: the search never exceeds its work units
    assert wb["budget"] == c_budget(load_params().firmware.law_work_budget)
    assert sb["etc_law"] <= wb["etc_law"] and wb["largest_cost_ratio"] > 0.5
    w = report["worst_of"]
    assert report["worst_instructions"] == max(w.values()) + RESOLUTION
    assert w["scenario_worst"] > 0 and w["adversarial_worst"] >= adv["etc_step"]["worst"]
    assert adv["etc_step_bad_input"]["worst"] < adv["etc_step"]["median"]  # rejected early


def test_operation_counts_explain_the_measured_instructions(
    report: dict[str, Any], default_artifact: ControllerArtifact
) -> None:
    """The walk of the C search (law_cost.count_ops) priced at the shipped per-operation costs
    bounds, and closely tracks, what the firmware measured on fresh states."""
    t = build_tables(default_artifact, "fixed")
    rng = np.random.default_rng(11)
    lo, hi = (np.asarray(default_artifact.meta["input_box_si"][k]) for k in ("lo", "hi"))
    X = rng.uniform(lo, hi, size=(150, 5))
    elf = Path(report["elf"])
    with PilSession(elf) as s:
        measured = np.array([s.law(x)[2] for x in X])
    budget = c_budget(load_params().firmware.law_work_budget)
    priced = DEFAULT_COSTS.price(count_ops(t, X, budget))
    assert np.all(priced + RESOLUTION >= measured), "re-measure law_cost.DEFAULT_COSTS"
    assert np.all(priced - measured <= 0.05 * measured + 2500)


def test_stack_and_size(report: dict[str, Any]) -> None:
    st, size = report["stack"], report["size"]
    assert st["bounded"] and st["flags"] == []
    assert st["path"][0] == "etc_step" and 0 < st["bytes"] <= STACK_BUDGET
    ctl = size["controller"]
    assert set(ctl["per_object"]) == {"etc_law.o", "etc_model.o", "etc_step.o", "etc_ukf.o"}
    assert 0 < ctl["flash"] <= size["image"]["flash"] + 64 * 1024  # objects before gc-sections
    assert size["image"]["ram"] < 64 * 1024


@pytest.mark.parametrize("part", ["default", "nxp_s32k144"])
def test_worst_case_fits_the_budget(report: dict[str, Any], part: str) -> None:
    """The larger of the measured worst and the static bound of etc_step, at the part's clock
    and CPI, within the 0.4 ms cycle: on the default profile (S32K148 class) and the S32K144."""
    prof = default_profile() if part == "default" else profile(part)
    assert prof.seconds(report["worst_instructions"]) <= BUDGET_S
    assert prof.seconds(report["static_bound"]["etc_step"]) <= BUDGET_S
    assert report["at_mcu"][prof.name]["fits"]
