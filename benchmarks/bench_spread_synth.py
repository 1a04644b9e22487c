"""The invariant-set stage of the synthesis (X^I, eqs. 26-33) with the parameter file moved
inside the production and temperature spread (etcgen.bench.robust.Spread).

Run:  python benchmarks/bench_spread_synth.py [--grid 5] [--draws 10] [--seed 0] [--jobs 2]
                                              [--factor NAME ...] [--config F]

For each factor alone on a grid of ``--grid`` values across its range (the rest as the file
says; M_C's values above 1 with both preloads at the spread's upper edge, as the edges do, the
preloads' values below 1 with M_C at its lower edge) and for ``--draws`` drawn throttles (their
constant load written into the file's ``load.m_L_Nm``), it builds the augmented system and X^I
and prints whether invariance is certified, the pieces, the H_i^0 of the certificate, the
growth target margin that certified (etcgen.synthesis.invariant.GROWTH_TARGET_MARGINS) and the
seconds. The levels start from a certified X^I: this stage is where a throttle got no law.
"""

from __future__ import annotations

import argparse
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import results  # benchmarks/results.py: --results writes docs/results.md

from etcgen.bench.robust import (
    DEFAULT_SPREAD,
    EDGE_FACTORS,
    Throttle,
    apply_deviation,
    draw_plant,
)
from etcgen.config import ConfigError, ThrottleParams, load_params
from etcgen.synthesis.augmented import AugmentedSystem
from etcgen.synthesis.controller import check_feasible
from etcgen.synthesis.invariant import invariant_set


def as_file(t: Throttle) -> ThrottleParams:
    """The parameter file of throttle t: its parameters with its constant load."""
    return t.params.replace("load", m_L_Nm=t.params.load.m_L_Nm + t.m_L_Nm)


def grid_deviation(name: str, value: float) -> dict[str, float]:
    """Factor ``name`` (of EDGE_FACTORS) at ``value``, admissible as ``edge_deviation``."""
    d = {dev: value for dev in dict(EDGE_FACTORS)[name]}
    s = DEFAULT_SPREAD
    if name == "M_C" and value > 1.0:
        d.update(above_preload=s.preload[1], below_preload=s.preload[1])
    if name == "preload" and value < 1.0:
        d["M_C"] = s.M_C[0]
    return d


def certify(p: ThrottleParams) -> tuple[str, float, str]:
    """(verdict, seconds, detail) of the X^I stage for parameter file p."""
    t0 = time.perf_counter()
    try:
        aug = AugmentedSystem(p)
        check_feasible(aug)
        xi = invariant_set(aug)
    except ConfigError as e:
        return "error", time.perf_counter() - t0, str(e)
    secs = time.perf_counter() - t0
    detail = (
        f"{len(xi.pieces)} pieces, {len(xi.certificate)} H0 in certificate, growth target "
        f"margin {xi.stats['growth_target_margin']:g}"
    )
    return ("certified" if xi.certified else "NOT certified"), secs, detail


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grid", type=int, default=5, help="values per factor (default 5)")
    ap.add_argument("--draws", type=int, default=10, help="drawn throttles (default 10)")
    ap.add_argument("--seed", type=int, default=0, help="first draw (default 0)")
    ap.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    ap.add_argument("--factor", action="append", default=None, help="only these factors")
    ap.add_argument("--config", metavar="FILE", default=None, help="parameter file (default)")
    args = ap.parse_args()
    if args.grid < 2 or args.draws < 0 or args.jobs < 1:
        ap.error("--grid must be at least 2, --draws at least 0, --jobs at least 1")
    p = load_params(args.config)
    names = args.factor or [n for n, _ in EDGE_FACTORS]
    unknown = set(names) - set(dict(EDGE_FACTORS))
    if unknown:
        ap.error(f"unknown factors {sorted(unknown)}; allowed: {', '.join(dict(EDGE_FACTORS))}")
    ranges = DEFAULT_SPREAD.ranges()
    cases: list[tuple[str, ThrottleParams | str]] = []
    for name in names:
        for v in np.linspace(*ranges[name], args.grid):
            label = f"{name} = {v:.4g}"
            try:
                cases.append((label, as_file(apply_deviation(p, grid_deviation(name, float(v))))))
            except ConfigError as e:
                cases.append((label, str(e)))
    for k in range(args.seed, args.seed + args.draws):
        cases.append((f"draw {k}", as_file(draw_plant(p, k))))
    n_ok, t_all = 0, time.perf_counter()
    print(f"{'case':<24} {'verdict':<14} {'s':>6}  detail")
    files = [q for _, q in cases if not isinstance(q, str)]
    with ProcessPoolExecutor(args.jobs) as pool:
        verdicts = iter(pool.map(certify, files))
        for label, q in cases:
            if isinstance(q, str):
                verdict, secs, detail = "invalid file", 0.0, q
            else:
                verdict, secs, detail = next(verdicts)
            n_ok += verdict == "certified"
            print(f"{label:<24} {verdict:<14} {secs:6.1f}  {detail}", flush=True)
    print(f"{n_ok} of {len(cases)} certified in {time.perf_counter() - t_all:.0f} s")


if __name__ == "__main__":
    results.run(main)
