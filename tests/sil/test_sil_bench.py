"""The SIL bench with the generated etc_step (host build over cffi) on the CT plant: the
paper's experiments, random references, robustness draws, and the `etcgen sil` command."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from importlib import resources
from pathlib import Path

import pytest

from etcgen.bench.metrics import STEP_LIMITS, StepMetrics
from etcgen.bench.random_refs import random_reference
from etcgen.bench.robust import EDGES
from etcgen.bench.sil import RunResult, make_controllers, run_bench, run_one, run_robust
from etcgen.config import ThrottleParams, load_params
from etcgen.model.scenarios import BEYOND_PAPER, SCENARIOS, Scenario, select
from etcgen.synthesis.artifact import ControllerArtifact

I_MAX_A, W_MAX = 2.0, 150.0  # the true plant's limits (paper Sec. II)


@pytest.fixture(scope="module")
def params(default_artifact: ControllerArtifact) -> ThrottleParams:
    return load_params()  # the default artifact is synthesised from these


@pytest.fixture(scope="module")
def nominal(default_artifact: ControllerArtifact, params: ThrottleParams) -> list[RunResult]:
    return run_bench(list(SCENARIOS.values()), ["optimal"], params, default_artifact)


def _check_limits(res: RunResult) -> None:
    """Overshoot <= 0.1 deg, and the true plant within 2 A and 150 rad/s."""
    for s in res.steps:
        assert "overshoot" not in STEP_LIMITS.violations(s), (res.scenario, res.controller, s)
    assert res.max_current_A <= I_MAX_A and res.max_omega_rad_s <= W_MAX, res.scenario


def _check_settling(res: RunResult) -> None:
    """<= 55 ms for steps up to 2 deg, <= 75 ms above; u peak-to-peak <= 10 mV in the
    steady-state window (a late correction falls into it); no fallback."""
    for s in res.steps:
        missed = STEP_LIMITS.violations(s)
        assert "settling" not in missed, (res.scenario, round(s.t_step_s, 3), s)
        assert "u_p2p" not in missed, (res.scenario, s)
    assert res.levels.get(-1, 0) == 0, (res.scenario, "fallback used")


def test_step_limits_are_the_papers_bounds() -> None:
    """The shared criteria (metrics.STEP_LIMITS, also used by benchmarks/bench_random.py)
    against the paper's numbers (Sec. II-A), on both sides of each bound."""
    ok = StepMetrics(0.0, 2.0, 0.055, 0.1, 0.155, 0.010)
    assert STEP_LIMITS.violations(ok) == []
    assert STEP_LIMITS.violations(dataclasses.replace(ok, step_deg=2.01, settling_s=0.075)) == []
    late = dataclasses.replace(ok, settling_s=0.060)
    assert STEP_LIMITS.violations(late) == ["settling"]
    bad = StepMetrics(0.0, -15.0, 0.080, 0.101, 0.156, 0.011)
    assert STEP_LIMITS.violations(bad) == ["settling", "overshoot", "ss_error", "u_p2p"]
    at_limits = dataclasses.replace(ok, max_current_A=2.0, max_omega_rad_s=150.0)
    assert STEP_LIMITS.violations(at_limits) == []
    past = dataclasses.replace(ok, max_current_A=2.001, max_omega_rad_s=150.1)
    assert STEP_LIMITS.violations(past) == ["current", "speed"]


def test_paper_scenarios_limits_and_accuracy(
    nominal: list[RunResult], params: ThrottleParams
) -> None:
    for res in nominal:
        _check_limits(res)
        for s in res.steps:
            assert "ss_error" not in STEP_LIMITS.violations(s), (res.scenario, s)
    ramp = next(r for r in nominal if r.scenario == "ramp_through_lh").ramp
    slope_max = 40.0  # deg/s, the steeper part of the ramp
    assert ramp["max_rf_err_outside_lh_deg"] <= 0.1 + slope_max * params.T + 0.055


def test_15_degree_steps_are_governed_not_the_fallback(nominal: list[RunResult]) -> None:
    """The prefiltered 15 deg steps leave the covered set for a few samples: the reference
    governor answers there (etcgen/control/governor.py), never the fallback law."""
    res = next(r for r in nominal if r.scenario == "stairs15")
    assert res.levels.get(-1, 0) == 0 and res.governed > 0, res.levels
    _check_limits(res)


def test_paper_scenarios_settling(nominal: list[RunResult]) -> None:
    for res in nominal:
        _check_settling(res)


def test_references_at_the_travel_ends_are_held_by_the_law(
    default_artifact: ControllerArtifact, params: ThrottleParams
) -> None:
    """A reference at a stop itself (a closed throttle) is clamped by the stop inset into the
    covered range: the law, not the fallback, brings the plate there and holds it quietly, and
    the plate rests within the accuracy bound of the commanded stop."""
    t = params.travel
    optimal = make_controllers(["optimal"], default_artifact, params)["optimal"]
    low = (("hold", t.theta_min_deg, 0.3), ("hold", t.theta_min_deg + 1.2, 0.3))
    high = (("hold", t.theta_max_deg, 0.3), ("hold", t.theta_max_deg - 1.5, 0.3))
    for start, segs in ((15.0, low), (100.0, high)):
        res = run_one("optimal", optimal, Scenario("travel_end", "", start, segs), params)
        assert res.levels.get(-1, 0) == 0, (start, res.levels)
        for s in res.steps:
            assert not {"ss_error", "u_p2p"} & set(STEP_LIMITS.violations(s)), s
        _check_limits(res)


@pytest.mark.parametrize(
    ("start", "first", "then"), [(38.0, 46.2, 43.5), (38.0, 30.0, 32.0), (38.0, 60.0, 50.0)]
)
def test_a_reversal_while_the_plate_moves_does_not_carry_it_past_the_new_reference(
    default_artifact: ControllerArtifact,
    params: ThrottleParams,
    start: float,
    first: float,
    then: float,
) -> None:
    """A reference that steps back 25 ms after a step, while the plate is still on its way:
    the prefilter's far-side snap lets the law brake for the new reference at once instead of
    following r_f past it."""
    optimal = make_controllers(["optimal"], default_artifact, params)["optimal"]
    sc = Scenario("reversal", "", start, (("hold", first, 0.025), ("hold", then, 0.3)))
    res = run_one("optimal", optimal, sc, params)
    last = res.steps[-1]
    assert last.overshoot_deg <= 0.2 and last.ss_error_deg <= STEP_LIMITS.ss_error_deg, last
    assert res.max_current_A <= I_MAX_A and res.max_omega_rad_s <= W_MAX


@pytest.fixture(scope="module")
def beyond(default_artifact: ControllerArtifact, params: ThrottleParams) -> list[RunResult]:
    return run_bench(select("beyond"), ["optimal"], params, default_artifact)


def test_beyond_paper_references_settle_within_the_bounds(beyond: list[RunResult]) -> None:
    """References beyond the paper's (model.scenarios, BEYOND_PAPER: 50 deg steps, stop to stop,
    0.1-0.2 deg steps through LH, single quanta): every step settles before its dwell ends,
    within the accuracy bound and 0.2 deg of overshoot, and the current stays within 2 A."""
    assert [r.scenario for r in beyond] == list(BEYOND_PAPER)
    for res in beyond:
        dwells = [seg[2] for seg in BEYOND_PAPER[res.scenario].segments]  # all holds
        assert len(res.steps) == len(dwells), res.scenario
        for s, dwell in zip(res.steps, dwells, strict=True):
            # settled before the steady-state window (the last 100 ms of the dwell)
            assert s.settling_s <= dwell - 0.1, (res.scenario, s)
            assert s.ss_error_deg <= STEP_LIMITS.ss_error_deg, (res.scenario, s)
            assert s.overshoot_deg <= 0.2, (res.scenario, s)
        assert res.max_current_A <= I_MAX_A, res.scenario


def test_beyond_paper_references_keep_the_speed_limit(beyond: list[RunResult]) -> None:
    """The true plate within 150 rad/s between the samples too, on 50 deg and stop-to-stop
    steps (the law's speed limit holds at the sampling instants of its model)."""
    for res in beyond:
        assert res.max_omega_rad_s <= W_MAX, (res.scenario, res.max_omega_rad_s)


@pytest.fixture(scope="module")
def random_runs(
    default_artifact: ControllerArtifact, params: ThrottleParams
) -> list[tuple[RunResult, RunResult]]:
    ctrl = make_controllers(["optimal", "pid"], default_artifact, params)
    out = []
    for seed in (1, 2, 3, 4):
        sc = random_reference(params, seed)
        out.append(
            (
                run_one("optimal", ctrl["optimal"], sc, params),
                run_one("pid", ctrl["pid"], sc, params),
            )
        )
    return out


def test_random_references_limits(random_runs: list[tuple[RunResult, RunResult]]) -> None:
    for optimal, pid in random_runs:
        _check_limits(optimal)
        assert pid.max_current_A <= I_MAX_A and pid.max_omega_rad_s <= W_MAX, pid.scenario


#: Ratchet on the seeded random references 1-4 (27 steps): steps missing the settling or the
#: u peak-to-peak bound with the shipped configuration (a step that stops short and creeps into
#: the settling band late), so that a regression fails; the target is none.
RANDOM_SETTLING_MISSES_MAX = 1


def test_random_references_settling(random_runs: list[tuple[RunResult, RunResult]]) -> None:
    """No fallback, and no more steps late or ringing at rest than the ratchet allows."""
    missed = []
    for optimal, _ in random_runs:
        assert optimal.levels.get(-1, 0) == 0, (optimal.scenario, "fallback used")
        for s in optimal.steps:
            if {"settling", "u_p2p"} & set(STEP_LIMITS.violations(s)):
                missed.append((optimal.scenario, round(s.t_step_s, 3)))
    assert sum(len(o.steps) for o, _ in random_runs) == 27  # the ratchet's steps
    assert len(missed) <= RANDOM_SETTLING_MISSES_MAX, missed


@pytest.fixture(scope="module")
def robust(default_artifact: ControllerArtifact, params: ThrottleParams) -> dict:
    return run_robust(3, ["optimal", "pid"], params, default_artifact)


def test_robustness_three_plants_limits(robust: dict) -> None:
    """Both controllers within a 40 % bound on current and speed excess."""
    for name in ("optimal", "pid"):
        w = robust["worst"][name]
        assert w["current_excess"] <= 0.4 and w["speed_excess"] <= 0.4, (name, w)
    assert len(robust["rows"]) == 3 * 3 * 2  # draws x scenarios x controllers


#: The CI throttles at the spread's edges: a hot motor, weak magnets, little friction.
CI_EDGES = ("R_a+", "K-", "M_C-")
#: Seeded random reference steps per CI throttle (the benchmark runs 120 on 50 draws).
CI_RANDOM_STEPS = 20
#: Ratchets on the CI edges (steps meeting every demand of metrics.DEMANDS, of the 111 steps
#: of 3 x (the random steps + the named scenarios), and limit cycles at rest): the figures
#: measured with the shipped configuration are the bounds, so that a regression fails; the
#: target is every step and no limit cycle.
CI_EDGE_OK_MIN = {"optimal": 60, "pid": 50}
CI_EDGE_LIMIT_CYCLES_MAX = {"optimal": 29, "pid": 37}


@pytest.fixture(scope="module")
def robust_edges(default_artifact: ControllerArtifact, params: ThrottleParams) -> dict:
    idx = [EDGES.index(e) for e in CI_EDGES]
    return run_robust(
        0,
        ["optimal", "pid"],
        params,
        default_artifact,
        kind="edges",
        random_steps=CI_RANDOM_STEPS,
        indices=idx,
    )


def test_robustness_edges_every_demand_per_step(robust_edges: dict) -> None:
    """Every step on three throttles at the spread's edges, judged by every demand: the steps
    meeting all of them and the limit cycles at rest hold today's figures (the ratchet), and
    the row totals add up to the judged steps."""
    assert [r["label"] for r in robust_edges["rows"][::8]] == list(CI_EDGES)
    for name in ("optimal", "pid"):
        w = robust_edges["worst"][name]
        rows = [r for r in robust_edges["rows"] if r["controller"] == name]
        assert w["steps"] == sum(len(r["steps"]) for r in rows)
        assert w["steps"] >= 3 * CI_RANDOM_STEPS
        judged = sum(not s["violations"] for r in rows for s in r["steps"])
        assert judged == w["steps_ok"]
        assert w["steps_ok"] >= CI_EDGE_OK_MIN[name], (name, w)
        assert w["limit_cycles"] <= CI_EDGE_LIMIT_CYCLES_MAX[name], (name, w)


def test_sil_command_json(default_artifact: ControllerArtifact) -> None:
    out = subprocess.run(
        [sys.executable, "-m", "etcgen", "sil", "--scenario", "step02_below_lh", "--json"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    res = json.loads(out)["results"]
    assert {r["controller"] for r in res} == {"optimal", "pid"}
    assert all(r["scenario"] == "step02_below_lh" and len(r["steps"]) == 2 for r in res)
    bad = subprocess.run(
        [sys.executable, "-m", "etcgen", "sil", "--scenario", "nope"],
        capture_output=True,
        text=True,
    )
    assert bad.returncode != 0 and "allowed" in bad.stderr


def test_sil_notes_a_plant_off_the_design_without_the_load_state(
    default_artifact: ControllerArtifact, tmp_path: Path
) -> None:
    """--plant-config off the design with the nominal estimator tuning: a note on stderr that
    names the differing section and the setting; none with the m_L state on, none for a plant
    file whose plant sections equal the design's."""
    shipped = (resources.files("etcgen.data") / "throttle_default.toml").read_text()
    assert "J_kg_m2 = 1.372e-6" in shipped and "load_state = false" in shipped
    heavy = tmp_path / "heavy.toml"
    heavy.write_text(shipped.replace("J_kg_m2 = 1.372e-6", "J_kg_m2 = 1.5e-6"))
    with_m_l = tmp_path / "with_m_l.toml"
    with_m_l.write_text(shipped.replace("load_state = false", "load_state = true"))
    cmd = [sys.executable, "-m", "etcgen", "sil", "--scenario", "step02_below_lh"]
    cmd += ["--controller", "optimal", "--json"]

    def stderr(*extra: str) -> str:
        out = subprocess.run([*cmd, *extra], capture_output=True, text=True, check=True)
        assert json.loads(out.stdout)["results"][0]["controller"] == "optimal"
        return out.stderr

    noted = stderr("--plant-config", str(heavy))
    assert "[motor]" in noted and "ukf.load_state = true" in noted
    assert "ukf.load_state" not in stderr("--config", str(with_m_l), "--plant-config", str(heavy))
    assert "ukf.load_state" not in stderr("--plant-config", str(with_m_l))  # same plant
