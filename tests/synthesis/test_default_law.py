"""The DEFAULT controller (full synthesis, shared per run): the checks of `etcgen verify` at the
sizes CI affords. The full sizes (300 MILP states) are `etcgen verify`."""

from __future__ import annotations

import numpy as np
import pytest

from etcgen.config import load_params, stored_params
from etcgen.synthesis.artifact import ControllerArtifact
from etcgen.verification.checks import Verifier

#: Resting steps are checked on this r grid (over the references the step passes to the law).
R_GRID = 25
#: A plate resting this close to a stop is pinned there: its du interval is one-sided.
STOP_ZONE_DEG = 0.2


@pytest.fixture(scope="module")
def v(default_artifact: ControllerArtifact) -> Verifier:
    return Verifier(default_artifact)


def test_default_law_is_the_configured_one(default_artifact: ControllerArtifact) -> None:
    p = load_params()
    m = default_artifact.meta
    # the cache is keyed by the synthesis sections only (estimator tuning does not synthesise)
    assert stored_params(m["params"]).synthesis_dict() == p.synthesis_dict()
    assert m["levels_reached"] == p.design.levels  # not a shrunken problem
    per = m["regions_per_level"]
    assert all(0 < n <= p.design.level_cap for n in per[1:])
    assert m["regions"] <= 8000  # about 512 kB of plain int16 rows


def test_invariance_exact_on_10000_states(v: Verifier) -> None:
    res = v.invariance(10000)
    assert res["states"] >= 9000
    assert res["passed"], res


def test_closed_loop_reaches_xi_in_table_steps(v: Verifier) -> None:
    res = v.closed_loop(60)
    assert res["passed"], res["per_level"]


def test_resting_equilibria_across_the_range_are_in_xi(v: Verifier) -> None:
    res = v.resting_in_xi(60)
    assert res["passed"], res["outside"]
    assert res["below_lh_in"] > 0 and res["above_lh_in"] > 0


def test_steps_up_to_2_deg_from_rest_are_covered(v: Verifier) -> None:
    """On an r grid over the references the step passes on (the travel less the stop inset,
    whose end points are on the grid), every rest step <= 2 deg toward r is covered."""
    p = v.aug.params
    res = v.rest_coverage(R_GRID)
    inset = p.prefilter.stop_inset_deg
    lo, hi = p.travel.theta_min_deg + inset, p.travel.theta_max_deg - inset
    assert res["r_range_deg"] == pytest.approx([lo, hi])
    assert not res["uncovered"], res["uncovered"]
    mid = [row for row in res["largest_step"] if 25.0 <= row["r_deg"] <= 95.0]
    assert min(min(row["up"], row["down"]) for row in mid) >= 2.0


def test_law_is_quiet_at_rest_over_the_range(v: Verifier) -> None:
    t = v.aug.params.travel
    rs = np.linspace(t.theta_min_deg, t.theta_max_deg, 40)
    du, lev = v.apply(v.resting(rs, rs))
    assert np.all(lev == 0)
    # du = 0 keeps the rest; pinned at a stop the interval is one-sided and du is a small push
    inner = (rs > t.theta_min_deg + STOP_ZONE_DEG) & (rs < t.theta_max_deg - STOP_ZONE_DEG)
    assert np.all(du[inner] == 0.0)
    assert np.all(np.abs(du) < 0.05)


def test_table_levels_against_the_milp(v: Verifier) -> None:
    """Levels 1-3: the table never promises fewer steps than the model allows, and the hull
    MILP decides every state inside its time limit (its "not in z - 1 steps" proofs take
    well under a second at these levels: benchmarks/bench_milp.py)."""
    res = v.optimality(n=12, seed=7, time_limit_s=20.0, max_level=3)
    assert res["states"] >= 9
    assert res["table_lower"] == 0, res["mismatches"]
    assert res["unknown"] == 0, res["mismatches"]


def test_prefilter_steps_settle_with_the_governor(v: Verifier) -> None:
    """DT closed loop from rest through the paper's prefilter, steps of 0.2-15 deg over the
    travel: with the reference governor in the loop (as etc_step runs it) every run is in X^I
    after 400 ms, and the governor answers where the law alone leaves the covered set."""
    res = v.prefilter()
    g = res["with_governor"]
    assert res["steps"] >= 100
    assert g["not_in_xi_after_400_ms"] == 0, g
    assert g["left_covered_set"] <= res["left_covered_set"]
    assert g["left_covered_set"] < res["left_covered_set"] or res["left_covered_set"] == 0
    assert (g["governed_samples"] > 0) == (res["left_covered_set"] > 0)
