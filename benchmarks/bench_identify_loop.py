"""The loop closed on identified throttles: identify -> synth -> emit -> SIL on the throttle itself.

For the first ``--draws`` throttles of the robustness spread (``etcgen.bench.robust``: draw
number seed + i) the shipped excitation plan is run on the CT plant with the sensor's
quantisation and a 1 mA current column (``bench_identify.record_plan``), identified with the
default file as BASE, and the identified file is synthesised, emitted and run in SIL on that
throttle (its constant load included) over every named scenario, next to the default file's
law on the same throttle. Every step is judged by the nominal demands
(``etcgen.bench.metrics.STEP_LIMITS``: settling 55 ms for small and 75 ms for 15-degree steps,
overshoot 0.1 deg, u peak-to-peak 10 mV at rest, the true plant within 2 A and 150 rad/s).
A synthesis takes minutes per draw; the identified files and logs stay in ``build/identify``.

    python benchmarks/bench_identify_loop.py [--draws 3] [--seed 0] [--results]
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")  # small matrices: BLAS threads only contend
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import time
from pathlib import Path

import numpy as np
import results  # benchmarks/results.py: --results writes docs/results.md
from bench_identify import CURRENT_RESOLUTION_A, record_plan

from etcgen.bench.metrics import STEP_LIMITS
from etcgen.bench.robust import draw_plant
from etcgen.bench.sil import make_controllers, run_one
from etcgen.config import ThrottleParams, default_config_path, load_params
from etcgen.identify.fit import fit
from etcgen.identify.logs import read_log, write_log
from etcgen.identify.plan import build_plan
from etcgen.identify.report import parameter_file, write_parameter_file
from etcgen.model.scenarios import SCENARIOS
from etcgen.synthesis.controller import cached_synthesis


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--draws", type=int, default=3, help="throttles (a synthesis each)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    if args.draws < 1:
        ap.error("--draws must be at least 1")
    print(closed_loop(load_params(), args.draws, args.seed, Path("build/identify")))
    return 0


def closed_loop(base: ThrottleParams, n: int, seed: int, out_dir: Path) -> str:
    """identify -> synth -> emit -> SIL on the throttle itself, for the first n draws, next to
    the law of the default file on the same throttle; every step of the paper's scenarios
    judged by the nominal demands (etcgen.bench.metrics.STEP_LIMITS)."""
    plan = build_plan(base)
    dt = float(plan.t_s[1] - plan.t_s[0])
    default_art, _, _ = cached_synthesis(base)
    out_dir.mkdir(parents=True, exist_ok=True)
    lines = [
        f"{'draw':>4} {'law':<10} {'steps':>5} {'meet':>5} {'settle small ms':>15} "
        f"{'settle 15deg ms':>15} {'over deg':>8} {'u p2p mV':>8}  misses"
    ]
    for d in range(n):
        thr = draw_plant(base, seed + d)
        th, cur = record_plan(thr, plan.u_volt, dt)
        cur_q = CURRENT_RESOLUTION_A * np.round(cur / CURRENT_RESOLUTION_A)
        log_path = out_dir / f"draw{seed + d}.csv"
        write_log(log_path, plan.t_s, plan.u_volt, th, cur_q)
        res = fit([read_log(log_path, base)], base, jobs=2)
        toml = out_dir / f"draw{seed + d}.toml"
        ident = write_parameter_file(
            toml, parameter_file(default_config_path().read_text(), res, [str(log_path)])
        )
        t0 = time.perf_counter()
        art, _, reused = cached_synthesis(ident)
        print(
            f"draw {seed + d}: synthesis {'reused' if reused else 'done'} in "
            f"{time.perf_counter() - t0:.0f} s",
            flush=True,
        )
        for label, a, p in (("identified", art, ident), ("default", default_art, base)):
            ctrl = make_controllers(["optimal"], a, p)["optimal"]
            steps = []
            for sc in SCENARIOS.values():
                r = run_one("optimal", ctrl, sc, p, thr.params, const_load_Nm=thr.m_L_Nm)
                steps += r.steps
            miss: dict[str, int] = {}
            for s in steps:
                for v in STEP_LIMITS.violations(s):
                    miss[v] = miss.get(v, 0) + 1
            meet = sum(not STEP_LIMITS.violations(s) for s in steps)
            small = [s.settling_s for s in steps if STEP_LIMITS.is_small(s)]
            large = [s.settling_s for s in steps if abs(s.step_deg) > 10.0]
            lines.append(
                f"{seed + d:>4} {label:<10} {len(steps):>5} {meet:>5} "
                f"{1e3 * max(small, default=float('nan')):>15.1f} "
                f"{1e3 * max(large, default=float('nan')):>15.1f} "
                f"{max(s.overshoot_deg for s in steps):>8.3f} "
                f"{1e3 * max(s.u_p2p_ss_V for s in steps):>8.1f}  "
                + (", ".join(f"{k} {v}" for k, v in sorted(miss.items())) or "-")
            )
            print(lines[-1], flush=True)
    return "\n".join(lines)


if __name__ == "__main__":
    results.run(main)
