"""Benchmark of the independent MILP check: the two formulations on the same states.

Run:  python benchmarks/bench_milp.py [--controller FILE] [--per-level N] [--time-limit S]
                                      [--levels Z ...] [--seed K]

For N states per level z (sampled as ``etcgen verify`` samples them: inside level-z regions of
the DEFAULT controller, >= 1e-6 from the region's facets), the question that decides whether the
table level is minimal, "can X^I be reached in z - 1 steps?", is put to the convex-hull and to
the big-M formulation of etcgen.verification.milp, each with the same HiGHS time limit. Prints
per level and formulation the answers (feasible / infeasible / unknown at the time limit), the
median and worst seconds, and any state on which two decided answers disagree (none expected:
both are exact, a disagreement is a bug).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import results  # benchmarks/results.py: --results writes docs/results.md

from etcgen.config import load_params
from etcgen.synthesis.artifact import load
from etcgen.synthesis.controller import DEFAULT_CACHE, cache_path
from etcgen.verification.checks import Verifier
from etcgen.verification.milp import FORMULATIONS, UNKNOWN, Target, reachable_within

ROOT = Path(__file__).resolve().parent.parent
DEFAULT = cache_path(load_params(), ROOT / DEFAULT_CACHE)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--controller", type=Path, default=DEFAULT)
    ap.add_argument("--per-level", type=int, default=4)
    ap.add_argument("--time-limit", type=float, default=30.0)
    ap.add_argument("--levels", type=int, nargs="*", default=None, help="default: 2 .. N")
    ap.add_argument("--seed", type=int, default=3)
    args = ap.parse_args()
    v = Verifier(load(args.controller))
    target = Target(tuple((P.A, P.b) for P in v.xi))
    pm, model = v.aug.params, v.aug.model
    rng = np.random.default_rng(args.seed)
    levels = args.levels or list(range(2, v.art.n_levels + 1))
    print(
        f"{'level':>5} {'formulation':>11} {'feas':>4} {'infeas':>6} {'unknown':>7} "
        f"{'median s':>8} {'worst s':>7}"
    )
    disagree = 0
    for z in levels:
        states = v.interior_states(z, args.per_level, rng)
        answers: dict[str, list[str]] = {}
        for form in FORMULATIONS:
            sec, ans = [], []
            for xs in states:
                t0 = time.perf_counter()
                st, _ = reachable_within(
                    pm, model, xs[:4], float(xs[4]), target, z - 1, args.time_limit, form
                )
                sec.append(time.perf_counter() - t0)
                ans.append(st)
            answers[form] = ans
            n = {s: ans.count(s) for s in ("feasible", "infeasible", UNKNOWN)}
            print(
                f"{z:>5} {form:>11} {n['feasible']:>4} {n['infeasible']:>6} {n[UNKNOWN]:>7} "
                f"{np.median(sec):>8.2f} {max(sec):>7.2f}",
                flush=True,
            )
        for k, pair in enumerate(zip(*answers.values(), strict=True)):
            decided = {a for a in pair if a != UNKNOWN}
            if len(decided) > 1:
                disagree += 1
                print(f"  DISAGREE level {z} state {k}: {dict(zip(answers, pair, strict=True))}")
    print(f"disagreements between decided answers: {disagree}")


if __name__ == "__main__":
    results.run(main)
