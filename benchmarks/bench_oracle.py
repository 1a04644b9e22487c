"""How much of the closed-loop gap is the estimator's: the Python ``etc_step`` (the bit-exact
fixed-point law) on the CT plant, once with its UKF and once with the plant's true state in its
place (an oracle estimator), on the named scenarios, with the paper's prefilter or without.

Run:  python benchmarks/bench_oracle.py [--scenario NAME ...] [--prefilter on|off] [--jobs N]

Prints per scenario and estimator every step as size deg: settling ms / overshoot deg, and the
peak speed. The oracle passes the plant's m_f in the DT model's convention: a sliding plant has
m_f = M_C exactly, which lies on the tie of the presliding and sliding cells (the tie goes to
the breakaway cell), while the DT model's sliding state is s (1 + epsilon) M_C, the push-over
the UKF's mean carries too. Measured on the default law (2026-12-22), named scenarios: without
the prefilter the oracle's 2 deg steps settle in 15-20 ms with at most 0.049 deg of overshoot
where the UKF's overshoot up to 0.201 deg; with the paper's prefilter the oracle overshoots at
most 0.014 deg, the UKF at most 0.089 deg (stairs15).
The Python step is slow (about half a minute per scenario).
"""

from __future__ import annotations

import argparse
from concurrent.futures import ProcessPoolExecutor

import numpy as np
from numpy.typing import NDArray

from etcgen.config import load_params
from etcgen.control.step import StepController, artifact_step
from etcgen.estimation.ukf import UpdateResult
from etcgen.synthesis.controller import cached_synthesis
from sil.harness import run
from sil.metrics import step_metrics
from sil.plant import ThrottlePlant
from sil.scenarios import SCENARIOS


class OracleEstimator:
    """The UKF's interface to the control step, answering with the plant's true state."""

    n = 3  # no load state: the step adds no load offset

    def __init__(self, plant: ThrottlePlant) -> None:
        self.plant = plant

    def init(self, theta_meas_deg: float, u_prev: float = 0.0) -> None:
        pass

    def update(self, theta_meas_deg: float) -> UpdateResult:
        return UpdateResult(True, 0.0)

    def predict(self, u: float) -> None:
        pass

    @property
    def x_si(self) -> NDArray[np.float64]:
        pl, fr = self.plant, self.plant.p.friction
        w, m_f = pl.omega_rad_s, pl.m_f_Nm
        if abs(m_f) >= fr.M_C_Nm * (1.0 - 1e-9) and w * m_f > 0.0:  # sliding
            m_f = float(np.sign(m_f)) * (1.0 + fr.epsilon) * fr.M_C_Nm
        return np.array([w, pl.theta_deg, m_f])


def one(job: tuple[str, str, bool]) -> str:
    name, estimator, prefilter = job
    p = load_params()
    art = cached_synthesis(p)[0]
    if not prefilter:
        p = p.replace("prefilter", enabled=False)
    step = artifact_step(art, "fixed", p)
    plant = ThrottlePlant(p)
    if estimator == "oracle":
        step.ukf = OracleEstimator(plant)  # type: ignore[assignment]
    rec = run(StepController(step), SCENARIOS[name], p, plant=plant)
    steps = " ".join(
        f"{s.step_deg:.1f}: {1e3 * s.settling_s:.0f}/{s.overshoot_deg:.3f}"
        for s in step_metrics(rec)
    )
    return f"{name:<18} {estimator:<6} |w| {rec.max_abs_omega.max():6.1f}  {steps}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", nargs="*", default=list(SCENARIOS), choices=list(SCENARIOS))
    ap.add_argument("--prefilter", choices=("on", "off"), default="on")
    ap.add_argument("--jobs", type=int, default=2)
    args = ap.parse_args()
    jobs = [(n, e, args.prefilter == "on") for n in args.scenario for e in ("ukf", "oracle")]
    print(f"prefilter {args.prefilter}; step size deg: settling ms / overshoot deg")
    with ProcessPoolExecutor(args.jobs) as ex:
        for line in ex.map(one, jobs):
            print(line, flush=True)


if __name__ == "__main__":
    main()
