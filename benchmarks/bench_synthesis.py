"""Benchmark of the augmented system (eqs. 19-25) and the invariant set X^I (eqs. 26-33).

Run:  python benchmarks/bench_synthesis.py [--subdivisions N] [--growth-steps K] [--max-new M]

Prints, for the default parameter file (optionally with ``design.switch_subdivisions``
changed): the number of PWA and augmented dynamics, and for X^I the time, the LP count, the
number of polytopes, the number of H_i^0 pieces, whether invariance is certified, and the
sampled fractions of T^0 and of its resting equilibria that X^I covers.
"""

from __future__ import annotations

import argparse
import time

import results  # benchmarks/results.py: --results writes docs/results.md

from etcgen.config import load_params
from etcgen.geometry import lp_count, reset_lp_count
from etcgen.synthesis.augmented import AugmentedSystem
from etcgen.synthesis.invariant import GROWTH_MAX_NEW, GROWTH_STEPS, coverage, invariant_set


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--subdivisions", type=int, default=None, help="design.switch_subdivisions")
    ap.add_argument("--growth-steps", type=int, default=GROWTH_STEPS)
    ap.add_argument("--max-new", type=int, default=GROWTH_MAX_NEW)
    args = ap.parse_args()
    params = load_params()
    if args.subdivisions is not None:
        params = params.replace("design", switch_subdivisions=args.subdivisions)

    reset_lp_count()
    t0 = time.perf_counter()
    aug = AugmentedSystem(params)
    t_aug, lp_aug = time.perf_counter() - t0, lp_count()
    n = aug.summary()
    print(f"PWA dynamics            {n['pwa_dynamics']}")
    print(f"augmented dynamics      {n['augmented_dynamics']}")
    print(f"augmented build         {t_aug:.2f} s, {lp_aug} LPs")

    xi = invariant_set(aug, growth_steps=args.growth_steps, max_new=args.max_new)
    s = xi.stats
    print(f"X^I time                {s['seconds']:.2f} s")
    print(f"X^I LPs                 {int(s['lps'])}")
    print(f"X^I polytopes           {len(xi.pieces)} (seeds {int(s['seeds'])})")
    print(f"H_i^0 polytopes         {len(xi.H0)} over {int(s['candidates'])} candidate dynamics")
    print(f"H_i^0 in certificate    {len(xi.certificate)}")
    print(f"invariance certified    {xi.certified}")
    cov = coverage(aug, xi)
    print(f"coverage of T^0         {cov['T0']:.3f} (sampled)")
    print(f"coverage of rest in T^0 {cov['resting']:.4f} (sampled)")


if __name__ == "__main__":
    results.run(main)
