"""Why the time-optimal controller falls back on the seeded random references (the aim:
no fallback with the prefilter on).

Runs the generated etc_step (C, over cffi) on the random references (etcgen.bench.random_refs) and,
for every sample that ends in the fallback (ETC_OUTSIDE), asks the bit-exact fixed-point law
once more WITHOUT the work budget, for the law input the step used (r_f) and for the governed
reference (etcgen/control/governor.py) at 0.5, 1 and 1.5 e_gov. Each fallback sample is then:

* ``budget``: a call the step makes (the law at r_f, or at the governed reference where
  |r_f - theta^| > e_gov) answers when nothing limits its search: the step ran out of
  ``firmware.law_work_budget`` (the first call's failed search leaves the governed call too
  little);
* ``nearer``: only a governed reference nearer than the step's answers (0.5 e_gov, or e_gov
  where r_f is within e_gov and the governor does not apply);
* ``outside``: none answers; the state is beyond the kept sets.

Run:  python benchmarks/bench_fallbacks.py [--seeds 40] [--first 1] [--config F]

Prints the counts per class, then one line per fallback sample: seed, sample, the law input
(omega^, theta^, r_f - theta^, u_prev), the work the step's last call spent, the levels that
the unbudgeted law gives at r_f and at the governed references (-1: outside).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import results  # benchmarks/results.py: --results writes docs/results.md

from etcgen.bench.random_refs import random_reference
from etcgen.bench.sil import OptimalController, run_one, sources_for
from etcgen.config import load_params
from etcgen.control.governor import governor_step_deg
from etcgen.control.step import ArtifactLaw
from etcgen.synthesis.controller import cached_synthesis
from etcgen.synthesis.law import OUTSIDE

#: Governed distances tried, as shares of e_gov.
GOVERNED_SHARES = (0.5, 1.0, 1.5)


class LoggingTom(OptimalController):
    """OptimalController that also keeps the law input and the last call's work of every sample."""

    def init(self, theta_meas_deg: float) -> None:
        super().init(theta_meas_deg)
        self.xbar: list[list[float]] = []
        self.work: list[int] = []

    def step(self, theta_meas_deg: float, ref_deg: float) -> float:
        u = super().step(theta_meas_deg, ref_deg)
        self.xbar.append([float(self.c.ctx.xbar[j]) for j in range(5)])
        self.work.append(int(self.c.lib.etc_law_work()))
        return u


def unbudgeted_levels(law: ArtifactLaw, x: np.ndarray, e_gov: float) -> list[int]:
    """Levels of the law without a budget at r_f, then at the governed references (r_f where
    it is nearer than the governed distance)."""
    out = [law(x)[1]]
    e = x[4] - x[1]
    for share in GOVERNED_SHARES:
        g = x.copy()
        g[4] = x[1] + np.sign(e) * min(abs(e), share * e_gov)
        out.append(law(g)[1])
    return out


def classify(levels: list[int], governed: bool) -> str:
    """``budget``, ``nearer`` or ``outside`` (module doc) from ``unbudgeted_levels``; ``governed``:
    the step asks the law at e_gov (|r_f - theta^| > e_gov)."""
    at_e_gov = levels[1 + GOVERNED_SHARES.index(1.0)]
    if levels[0] >= 0 or (governed and at_e_gov >= 0):
        return "budget"
    return "nearer" if max(levels) >= 0 else "outside"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=40, help="number of seeds (default 40)")
    ap.add_argument("--first", type=int, default=1, help="first seed (default 1)")
    ap.add_argument("--config", metavar="FILE", default=None, help="parameter file (default)")
    args = ap.parse_args()
    if args.seeds < 1:
        ap.error(f"--seeds must be at least 1, got {args.seeds}")
    p = load_params(args.config)
    art = cached_synthesis(p)[0]
    e_gov = governor_step_deg(art)
    optimal = LoggingTom(sources_for(art, p), p.design.m_f_scale)
    free = ArtifactLaw(art, "fixed", 0)  # the same fixed-point law, no work budget
    t0 = time.perf_counter()
    lines, classes = [], {"budget": 0, "nearer": 0, "outside": 0}
    for seed in range(args.first, args.first + args.seeds):
        run_one("optimal", optimal, random_reference(p, seed), p)
        for k in np.flatnonzero(np.array(optimal.status) == OUTSIDE):
            x = np.array(optimal.xbar[k])
            levels = unbudgeted_levels(free, x, e_gov)
            cls = classify(levels, abs(x[4] - x[1]) > e_gov)
            classes[cls] += 1
            lines.append(
                f"  seed {seed:3d} k {k:4d} {cls:7s}: omega^ {x[0]:7.1f} rad/s, theta^ "
                f"{x[1]:6.2f} deg, r_f - theta^ {x[4] - x[1]:+6.2f} deg, u_prev {x[3]:+5.2f} V; "
                f"work {optimal.work[k]}; levels at r_f / {GOVERNED_SHARES} e_gov: {levels}"
            )
    total = sum(classes.values())
    print(
        f"{args.seeds} seeds: {total} fallback samples; budget {classes['budget']}, nearer "
        f"{classes['nearer']}, outside {classes['outside']} (e_gov {e_gov:.2f} deg, work budget "
        f"{p.firmware.law_work_budget})"
    )
    print("\n".join(lines))
    print(f"{args.seeds} seeds in {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    results.run(main)
