"""How much of the closed-loop gap is the estimator's: the Python ``etc_step`` (the bit-exact
fixed-point law) on the CT plant, once with its UKF and once with the plant's true state in its
place (an oracle estimator), on the named scenarios, with the paper's prefilter or without.

Run:  python benchmarks/bench_oracle.py [--scenario NAME ...] [--prefilter on|off] [--jobs N]
      python benchmarks/bench_oracle.py --robust FILE [--config F]  # FILE: bench_robust.py --json
      python benchmarks/bench_oracle.py --random 40 [--config F]  # bench_random's references

Prints per scenario and estimator every step as size deg: settling ms / overshoot deg, and the
peak speed. The oracle passes the plant's m_f in the DT model's convention: a sliding plant has
m_f = M_C exactly, which lies on the tie of the presliding and sliding cells (the tie goes to
the breakaway cell), while the DT model's sliding state is s (1 + epsilon) M_C, the push-over
the UKF's mean carries too. On a drawn plant (``--robust``) M_C is the plant's: a sliding m_f
maps to the design's s (1 + epsilon) M_C, a presliding one scales by design M_C / plant M_C,
and the oracle also knows the load torque (the m_L state of the robust runs).

``--robust FILE`` (a bench_robust.py --json file) re-runs with the oracle every case of the
time-optimal controller that has a step missing a demand (etcgen.bench.metrics.DEMANDS; of a
random reference, its first --random-steps steps, the same steps as the file's), on the same
throttle with its constant load and load step, and splits the UKF's misses into those the law
meets with the true state (the estimator's) and those it misses too (the law's).
The Python step is slow: use a few random steps.

``--random N`` (alone or after ``--robust``) runs bench_random's first N references (seeds 1 to
N) on the nominal plant with both estimators, judged by bench_random's step bounds
(etcgen.bench.metrics.STEP_LIMITS), and splits the UKF's misses the same way.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
import results  # benchmarks/results.py: --results writes docs/results.md
from numpy.typing import NDArray

from etcgen.bench.metrics import DEMANDS, STEP_LIMITS, StepMetrics, step_metrics
from etcgen.bench.random_refs import random_reference, robust_reference
from etcgen.bench.robust import draw_load
from etcgen.bench.sil import ROBUST_LOAD_AT_S, LoadedPlant, robust_params, robust_throttle
from etcgen.config import ThrottleParams, load_params
from etcgen.control.step import StepController, artifact_step
from etcgen.estimation.ukf import UpdateResult
from etcgen.model.closed_loop import Record, run
from etcgen.model.plant import ThrottlePlant
from etcgen.model.scenarios import SCENARIOS, Scenario
from etcgen.synthesis.artifact import ControllerArtifact
from etcgen.synthesis.controller import cached_synthesis


class OracleEstimator:
    """The UKF's interface to the control step, answering with the plant's true state in the
    design's convention (``design``); with a load ``m_L_Nm`` from ``load_from_s`` on, also the
    load, as the m_L state (n = 4)."""

    def __init__(
        self,
        plant: ThrottlePlant,
        design: ThrottleParams,
        m_L_Nm: float | None = None,
        load_from_s: float = 0.0,
    ) -> None:
        self.plant, self.design = plant, design
        self.n = 3 if m_L_Nm is None else 4  # 3: the step adds no load offset
        self.m_L, self.load_from_s = m_L_Nm or 0.0, load_from_s
        self.volt_per_Nm = design.volt_per_Nm
        self.m_const = 0.0  # a constant load of the plant (N m), known to the oracle too
        self.k = 0

    def init(self, theta_meas_deg: float, u_prev: float = 0.0) -> None:
        self.k = 0

    @property
    def has_load_terms(self) -> bool:
        return self.n == 4

    def load_offset_V(self) -> float:
        return float(self.x_si[3]) * self.volt_per_Nm if self.n == 4 else 0.0

    def update(self, theta_meas_deg: float) -> UpdateResult:
        self.k += 1  # one update per sample
        return UpdateResult(True, 0.0)

    def predict(self, u: float) -> None:
        pass

    def anchor_at_rest(self, theta_meas_deg: float, half_width_deg: float) -> None:
        pass  # the true state needs no anchor (the step's rest detector)

    @property
    def x_si(self) -> NDArray[np.float64]:
        pl, fr = self.plant, self.design.friction
        M_plant = pl.p.friction.M_C_Nm
        w, m_f = pl.omega_rad_s, pl.m_f_Nm
        if abs(m_f) >= M_plant * (1.0 - 1e-9) and w * m_f > 0.0:  # sliding
            m_f = float(np.sign(m_f)) * (1.0 + fr.epsilon) * fr.M_C_Nm
        else:  # presliding: the same share of the breakaway torque
            m_f = float(np.clip(m_f * fr.M_C_Nm / M_plant, -fr.M_C_Nm, fr.M_C_Nm))
        x = [w, pl.theta_deg, m_f]
        if self.n == 4:
            step = self.m_L if self.k * self.design.T >= self.load_from_s else 0.0
            x.append(step + self.m_const)
        return np.array(x)


def nominal_run(p: ThrottleParams, art: ControllerArtifact, sc: Scenario, estimator: str) -> Record:
    """The Python step of the law ``art`` on the nominal plant of ``p`` over scenario ``sc``,
    with its UKF or (``estimator`` "oracle") the true state."""
    step = artifact_step(art, "fixed", p)
    plant = ThrottlePlant(p)
    if estimator == "oracle":
        step.ukf = OracleEstimator(plant, p)  # type: ignore[assignment]
    return run(StepController(step), sc, p, plant=plant)


def one(job: tuple[str, str, bool]) -> str:
    name, estimator, prefilter = job
    p = load_params()
    art = cached_synthesis(p)[0]
    if not prefilter:
        p = p.replace("prefilter", enabled=False)
    rec = nominal_run(p, art, SCENARIOS[name], estimator)
    return f"{name:<18} {estimator:<6} |w| {rec.max_abs_omega.max():6.1f}  {step_cells(rec)}"


def step_cells(rec: Any) -> str:
    return " ".join(
        f"{s.step_deg:.1f}: {1e3 * s.settling_s:.0f}/{s.overshoot_deg:.3f}"
        for s in step_metrics(rec)
    )


def one_robust(job: tuple[str, int, int, str, int, str | None]) -> list[dict[str, Any]]:
    """The oracle on throttle ``job[1]`` of kind ``job[0]`` (seed0 ``job[2]``) in case
    ``job[3]`` (a named scenario with the throttle's load step, or "random": the first
    ``job[4]`` steps of its random reference), with the throttle's constant load, as the
    robust runs, with the parameter file ``job[5]`` (None: the shipped one): the steps'
    metrics and the demands each misses."""
    kind, i, seed0, case, k, config = job
    p = load_params(config)
    art = cached_synthesis(p)[0]
    t = robust_throttle(p, kind, i, seed0)
    if case == "random":
        sc, m_L = robust_reference(p, seed0 + i, k), 0.0
    else:
        sc, m_L = SCENARIOS[case], draw_load(p, seed0 + i)
    step = artifact_step(art, "fixed", robust_params(p))
    plant = LoadedPlant(t.params, t.m_L_Nm)
    oracle = OracleEstimator(plant, p, m_L, ROBUST_LOAD_AT_S)
    oracle.m_const = t.m_L_Nm
    step.ukf = oracle  # type: ignore[assignment]
    rec = run(
        StepController(step),
        sc,
        p,
        plant=plant,
        m_L_Nm=m_L,
        load_from_s=ROBUST_LOAD_AT_S,
    )
    return [
        {**dataclasses.asdict(s), "violations": DEMANDS.violations(s)} for s in step_metrics(rec)
    ]


def robust_misses(path: Path, jobs: int, random_steps: int, config: str | None = None) -> None:
    """The oracle split of a bench_robust.py --json file: of the time-optimal controller's steps
    that miss a demand (within the first ``random_steps`` of each random reference), those the
    same law meets with the true state (the estimator's) and those it misses too (the law's)."""
    rob = json.loads(path.read_text())
    kind = rob.get("kind", "draws")
    rows = [r for r in rob["rows"] if r["controller"] == "optimal"]
    work, picked = [], []
    for r in rows:
        steps = r["steps"][:random_steps] if r["case"] == "random" else r["steps"]
        if any(s["violations"] for s in steps):
            work.append((kind, r["draw"], rob.get("seed0", 0), r["case"], random_steps, config))
            picked.append((r, steps))
    print(
        f"{len(work)} optimal runs with a step missing a demand in {path} (random references: "
        f"their first {random_steps} steps); the oracle re-runs them"
    )
    est = law = 0
    with ProcessPoolExecutor(jobs) as ex:
        for (r, steps), ora in zip(picked, ex.map(one_robust, work), strict=True):
            for s, o in zip(steps, ora, strict=False):
                if not s["violations"]:
                    continue
                if o["violations"]:
                    law += 1
                else:
                    est += 1
            print(
                f"{r['label']:<14} {r['case']:<18} ukf misses "
                f"{sum(bool(s['violations']) for s in steps)}/{len(steps)}, oracle "
                f"{sum(bool(o['violations']) for o in ora[: len(steps)])}/{len(steps)}",
                flush=True,
            )
    print(
        f"of {est + law} steps the UKF misses, the oracle meets {est} (the estimator's) and "
        f"misses {law} too (the law's)"
    )


def one_nominal(job: tuple[int, str, str | None]) -> list[StepMetrics]:
    """The steps of bench_random's reference ``job[0]`` on the nominal plant, with the UKF or
    the oracle (``job[1]``), with the parameter file ``job[2]`` (None: the shipped one)."""
    seed, estimator, config = job
    p = load_params(config)
    art = cached_synthesis(p)[0]
    return step_metrics(nominal_run(p, art, random_reference(p, seed), estimator))


def _figures(s: StepMetrics) -> str:
    bad = STEP_LIMITS.violations(s)
    return f"{1e3 * s.settling_s:3.0f} ms / {s.overshoot_deg:.3f} deg {','.join(bad) or 'ok'}"


def nominal_misses(seeds: int, jobs: int, config: str | None = None) -> None:
    """The oracle split of bench_random's first ``seeds`` references on the nominal plant: every
    step that either estimator misses, then the split of the UKF's misses."""
    work = [(seed, e, config) for seed in range(1, seeds + 1) for e in ("ukf", "oracle")]
    with ProcessPoolExecutor(jobs) as ex:
        res = dict(zip(work, ex.map(one_nominal, work), strict=True))
    print(f"bench_random's references 1-{seeds}, nominal plant: steps either estimator misses")
    steps = est = law = oracle_only = 0
    for seed in range(1, seeds + 1):
        for u, o in zip(res[(seed, "ukf", config)], res[(seed, "oracle", config)], strict=True):
            steps += 1
            bad_u, bad_o = STEP_LIMITS.violations(u), STEP_LIMITS.violations(o)
            est += bool(bad_u) and not bad_o
            law += bool(bad_u) and bool(bad_o)
            oracle_only += bool(bad_o) and not bad_u
            if bad_u or bad_o:
                print(
                    f"  seed {seed:>2} t {u.t_step_s:.3f} s {u.step_deg:+6.2f} deg: "
                    f"ukf {_figures(u)}; oracle {_figures(o)}"
                )
    print(
        f"of {steps} steps the UKF misses {est + law}: the oracle meets {est} (the estimator's) "
        f"and misses {law} too (the law's); the oracle alone misses {oracle_only} more"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", nargs="*", default=list(SCENARIOS), choices=list(SCENARIOS))
    ap.add_argument("--prefilter", choices=("on", "off"), default="on")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--robust", type=Path, metavar="FILE", help="bench_robust.py --json output")
    ap.add_argument(
        "--random-steps", type=int, default=20, help="with --robust: random steps re-run"
    )
    ap.add_argument(
        "--config", metavar="FILE", default=None, help="with --robust or --random: the file"
    )
    ap.add_argument(
        "--random",
        type=int,
        default=0,
        metavar="N",
        help="bench_random's first N references on the nominal plant (with --config)",
    )
    args = ap.parse_args()
    if args.random < 0:
        ap.error(f"--random must be at least 0, got {args.random}")
    if args.robust is not None:
        robust_misses(args.robust, args.jobs, args.random_steps, args.config)
    if args.random:
        nominal_misses(args.random, args.jobs, args.config)
    if args.robust is not None or args.random:
        return
    jobs = [(n, e, args.prefilter == "on") for n in args.scenario for e in ("ukf", "oracle")]
    print(f"prefilter {args.prefilter}; step size deg: settling ms / overshoot deg")
    with ProcessPoolExecutor(args.jobs) as ex:
        for line in ex.map(one, jobs):
            print(line, flush=True)


if __name__ == "__main__":
    results.run(main)
