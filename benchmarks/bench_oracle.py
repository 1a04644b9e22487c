"""How much of the closed-loop gap is the estimator's: the Python ``etc_step`` (the bit-exact
fixed-point law) on the CT plant, once with its UKF and once with the plant's true state in its
place (an oracle estimator), on the named scenarios, with the paper's prefilter or without.

Run:  python benchmarks/bench_oracle.py [--scenario NAME ...] [--prefilter on|off] [--jobs N]
      python benchmarks/bench_oracle.py --robust FILE   # FILE: bench_robust.py --json output

Prints per scenario and estimator every step as size deg: settling ms / overshoot deg, and the
peak speed. The oracle passes the plant's m_f in the DT model's convention: a sliding plant has
m_f = M_C exactly, which lies on the tie of the presliding and sliding cells (the tie goes to
the breakaway cell), while the DT model's sliding state is s (1 + epsilon) M_C, the push-over
the UKF's mean carries too. On a drawn plant (``--robust``) M_C is the plant's: a sliding m_f
maps to the design's s (1 + epsilon) M_C, a presliding one scales by design M_C / plant M_C,
and the oracle also knows the load torque (the m_L state of the robust runs).

Measured on the default law (2026-12-22), named scenarios: without the prefilter the oracle's
2 deg steps settle in 15-20 ms with at most 0.049 deg of overshoot where the UKF's overshoot up
to 0.201 deg; with the paper's prefilter the oracle overshoots at most 0.014 deg, the UKF at
most 0.089 deg (stairs15).

``--robust FILE`` re-runs, with the oracle, every run of the time-optimal controller that
missed the robust bound (etcgen.bench.robust.misses_robust_bound) in a bench_robust.py --json file,
and prints it next to the UKF's figures from the file: what the law does on that plant when the
estimate is exact. Measured 2026-12-22 (default law, 50 draws): the oracle meets 100 ms /
0.2 deg on 30 of the 35 runs the UKF misses (every 2 deg one); the 5 it misses too are 15 deg
stairs on weak motors (K_t 0.81-0.88, R_a 1.07-1.13 of the design), where the law's nominal
braking is more than the plant has. 35 runs on 2 processes took about 10 minutes.
The Python step is slow (about half a minute per scenario).
"""

from __future__ import annotations

import argparse
import json
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
import results  # benchmarks/results.py: --results writes docs/results.md
from numpy.typing import NDArray

from etcgen.bench.metrics import step_metrics
from etcgen.bench.robust import draw_load, draw_plant, misses_robust_bound
from etcgen.bench.sil import ROBUST_LOAD_AT_S, robust_params
from etcgen.config import ThrottleParams, load_params
from etcgen.control.step import StepController, artifact_step
from etcgen.estimation.ukf import UpdateResult
from etcgen.model.closed_loop import run
from etcgen.model.plant import ThrottlePlant
from etcgen.model.scenarios import SCENARIOS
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
        self.k = 0

    def init(self, theta_meas_deg: float, u_prev: float = 0.0) -> None:
        self.k = 0

    def update(self, theta_meas_deg: float) -> UpdateResult:
        self.k += 1  # one update per sample
        return UpdateResult(True, 0.0)

    def predict(self, u: float) -> None:
        pass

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
            x.append(self.m_L if self.k * self.design.T >= self.load_from_s else 0.0)
        return np.array(x)


def one(job: tuple[str, str, bool]) -> str:
    name, estimator, prefilter = job
    p = load_params()
    art = cached_synthesis(p)[0]
    if not prefilter:
        p = p.replace("prefilter", enabled=False)
    step = artifact_step(art, "fixed", p)
    plant = ThrottlePlant(p)
    if estimator == "oracle":
        step.ukf = OracleEstimator(plant, p)  # type: ignore[assignment]
    rec = run(StepController(step), SCENARIOS[name], p, plant=plant)
    return f"{name:<18} {estimator:<6} |w| {rec.max_abs_omega.max():6.1f}  {step_cells(rec)}"


def step_cells(rec: Any) -> str:
    return " ".join(
        f"{s.step_deg:.1f}: {1e3 * s.settling_s:.0f}/{s.overshoot_deg:.3f}"
        for s in step_metrics(rec)
    )


def one_robust(job: tuple[int, str]) -> tuple[float, float, str]:
    """The oracle on draw ``job[0]`` (with its load step) in scenario ``job[1]``, as the robust
    runs: (worst settling ms, worst overshoot deg, the steps)."""
    draw, name = job
    p = load_params()
    art = cached_synthesis(p)[0]
    m_L = draw_load(p, draw)
    step = artifact_step(art, "fixed", robust_params(p))
    plant = ThrottlePlant(draw_plant(p, draw))
    step.ukf = OracleEstimator(plant, p, m_L, ROBUST_LOAD_AT_S)  # type: ignore[assignment]
    rec = run(
        StepController(step),
        SCENARIOS[name],
        p,
        plant=plant,
        m_L_Nm=m_L,
        load_from_s=ROBUST_LOAD_AT_S,
    )
    steps = step_metrics(rec)
    settle = max(1e3 * s.settling_s for s in steps)
    return settle, max(s.overshoot_deg for s in steps), step_cells(rec)


def robust_misses(path: Path, jobs: int) -> None:
    rows = json.loads(path.read_text())["rows"]
    missed = [r for r in rows if r["controller"] == "optimal" and misses_robust_bound(r)]
    print(
        f"{len(missed)} optimal runs miss the robust bound in {path}; settling ms / overshoot deg"
    )
    fixed = 0
    with ProcessPoolExecutor(jobs) as ex:
        work = [(r["draw"], r["scenario"]) for r in missed]
        for r, (settle, over, cells) in zip(missed, ex.map(one_robust, work), strict=True):
            ok = not misses_robust_bound({"worst_settling_ms": settle, "worst_overshoot_deg": over})
            fixed += ok
            print(
                f"draw {r['draw']:3d} {r['scenario']:<18} ukf {r['worst_settling_ms']:5.0f} / "
                f"{r['worst_overshoot_deg']:.3f}  oracle {settle:5.0f} / {over:.3f}"
                f"{'' if ok else '  (misses too)'}  {cells}",
                flush=True,
            )
    print(f"the oracle meets the bound on {fixed} of {len(missed)}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", nargs="*", default=list(SCENARIOS), choices=list(SCENARIOS))
    ap.add_argument("--prefilter", choices=("on", "off"), default="on")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--robust", type=Path, metavar="FILE", help="bench_robust.py --json output")
    args = ap.parse_args()
    if args.robust is not None:
        robust_misses(args.robust, args.jobs)
        return
    jobs = [(n, e, args.prefilter == "on") for n in args.scenario for e in ("ukf", "oracle")]
    print(f"prefilter {args.prefilter}; step size deg: settling ms / overshoot deg")
    with ProcessPoolExecutor(args.jobs) as ex:
        for line in ex.map(one, jobs):
            print(line, flush=True)


if __name__ == "__main__":
    results.run(main)
