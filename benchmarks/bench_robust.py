"""Robustness benchmark of the SIL bench: both controllers, as the parameter file configures
them, on throttles of the production and temperature spread (etcgen.bench.robust.Spread: R_a
x0.85-1.35, K_t = K_v x0.88-1.05, J x0.9-1.15, M_C x0.75-1.2, spring preloads x0.9-1.1 and
slopes x0.85-1.15, theta_LH +-0.25 deg, sigma_1 x0.5-1.5, a constant load of +-0.8 mN m), each
judged on every step by every demand of Sec. II-A (etcgen.bench.metrics.DEMANDS: settling
100 ms, overshoot 0.2 deg, |r - theta_ss| 0.155 deg, u peak-to-peak 10 mV over the dwell's last
100 ms, true |i_a| 2 A, |omega_m| 150 rad/s). On each throttle: seeded random references
(0.2-12 deg steps held 0.4 s; --random-steps per throttle) and the named scenarios
(2-degree squares and stairs, 15-degree stairs, with a +-20 % M_C load step). CI runs three
throttles at the spread's edges in tests/sil/test_sil_bench.py; the figure of record is N = 50.

Run:  python benchmarks/bench_robust.py [--draws 50] [--seed 0] [--random-steps 120] [--jobs 2]
                                        [--json FILE] [--config F]
      python benchmarks/bench_robust.py --kind edges     # each factor alone at each edge
      python benchmarks/bench_robust.py --kind corners   # the 16 corners of the motor box

Prints per controller the steps that meet every demand, the misses per demand and the limit
cycles at rest (the voltage turning back at least 4 times over more than 10 mV in the last
100 ms of a dwell), the worst figures; then per deviation third (draws) or per throttle (edges,
corners) the steps that miss a demand.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import results  # benchmarks/results.py: --results writes docs/results.md

from etcgen.bench.random_refs import ROBUST_STEPS
from etcgen.bench.sil import ROBUST_PLANTS, robust_table, run_robust
from etcgen.config import load_params
from etcgen.synthesis.controller import cached_synthesis


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--draws", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--kind", choices=ROBUST_PLANTS, default="draws")
    ap.add_argument(
        "--random-steps",
        type=int,
        default=ROBUST_STEPS,
        help=f"random reference steps per throttle (default {ROBUST_STEPS}; 0: none)",
    )
    ap.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    ap.add_argument("--json", metavar="FILE", default=None)
    ap.add_argument("--config", metavar="FILE", default=None, help="parameter file (default)")
    args = ap.parse_args()
    if args.draws < 1 or args.random_steps < 0 or args.jobs < 1:
        ap.error("--draws and --jobs must be at least 1, --random-steps at least 0")
    p = load_params(args.config)
    art = cached_synthesis(p)[0]
    t0 = time.perf_counter()
    rob = run_robust(
        args.draws,
        ["optimal", "pid"],
        p,
        art,
        args.seed,
        args.kind,
        args.random_steps,
        jobs=args.jobs,
    )
    secs = time.perf_counter() - t0
    print(
        f"{rob['draws']} throttles ({args.kind}) x ({args.random_steps} random steps + 3 "
        f"scenarios) x 2 controllers in {secs:.0f} s"
    )
    print(robust_table(rob))
    if args.json:
        Path(args.json).write_text(json.dumps(rob, indent=1) + "\n")


if __name__ == "__main__":
    results.run(main)
