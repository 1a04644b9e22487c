"""Growth benchmark of the cost-to-go sets X^1..X^N (eqs. 35-38): how far beyond 6 levels?

Run:  python benchmarks/bench_levels.py [--levels 12] [--jobs 2] [--budget 1800] [--cap C]

One synthesis up to ``--levels`` (levels are built one on the other, so the law of N levels is
the first N levels of the run), stopped after the level that exceeds ``--budget`` seconds.
For N = 2, 4, 6, ...: cumulative seconds, regions per level, distinct hyperplanes, and the
largest step from rest covered at r = 30 and 60 deg (up / down), next to the paper's 6 levels,
9221 regions and 14 624 hyperplanes.
"""

from __future__ import annotations

import argparse
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import results  # benchmarks/results.py: --results writes docs/results.md

from etcgen.config import load_params
from etcgen.synthesis import tasks
from etcgen.synthesis.augmented import AugmentedSystem
from etcgen.synthesis.controller import build_artifact
from etcgen.synthesis.invariant import invariant_set
from etcgen.synthesis.levels import Levels, levels
from etcgen.synthesis.progress import Progress
from etcgen.verification.checks import Verifier


def truncated(L: Levels, n: int) -> Levels:
    return Levels(L.aug, L.xi, L.levels[:n], L.stats)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--levels", type=int, default=12)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--budget", type=float, default=1800.0, help="seconds; stop after a level")
    ap.add_argument("--cap", type=int, default=None, help="regions per level (default: file)")
    args = ap.parse_args()
    params = load_params()
    t0 = time.perf_counter()
    aug = AugmentedSystem(params)
    tasks.register_system(aug)
    xi = invariant_set(aug)
    t_xi = time.perf_counter() - t0
    print(f"X^I: {len(xi.pieces)} pieces, {len(xi.certificate)} H0 used, {t_xi:.1f} s")
    with ProcessPoolExecutor(args.jobs) as ex:
        L = levels(
            aug,
            xi,
            args.levels,
            cap=args.cap,
            executor=ex,
            progress=Progress(False),
            time_budget_s=args.budget,
        )
    cum = np.cumsum([lev.stats["seconds"] for lev in L.levels]) + t_xi
    print(
        "N  seconds  regions/level                         hyperplanes  step 30 up/down  60 up/down"
    )
    for n in range(2, L.n_levels + 1, 2):
        art = build_artifact(aug, xi, truncated(L, n))
        v = Verifier(art)
        steps = [v._largest(r, s) for r in (30.0, 60.0) for s in (1.0, -1.0)]
        print(
            f"{n:<2d} {cum[n - 1]:8.1f}  {art.meta['regions_per_level']!s:38s} "
            f"{art.meta['distinct_hyperplanes']:10d}   {steps[0]:.2f}/{steps[1]:.2f}       "
            f"{steps[2]:.2f}/{steps[3]:.2f}"
        )
    for lev in L.levels:
        s = lev.stats
        print(
            f"level {lev.z}: {int(s['kept'])} kept of {int(s['candidates'])} candidates, "
            f"{s['seconds']:.1f} s, sampled loss {s['capped_loss']:.4f} "
            f"(resting states {s['capped_loss_rest']:.4f})"
        )
    print("paper: 6 levels, 9221 regions, 14 624 hyperplanes, 72 h")


if __name__ == "__main__":
    results.run(main)
