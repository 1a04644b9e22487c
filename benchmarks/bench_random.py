"""SIL benchmark on the seeded random references (etcgen.bench.random_refs):
many more seeds than CI runs (seeds 1-4 in tests/sil/test_sil_bench.py), nominal plant, the
paper's prefilter, both controllers, judged by the step bounds (etcgen.bench.metrics.STEP_LIMITS:
settling 55 ms up to 2 deg and 75 ms above, overshoot 0.1 deg, steady-state error 0.155 deg,
u peak-to-peak 10 mV, and the true plant within 2 A and 150 rad/s at every integration step).

Run:  python benchmarks/bench_random.py [--seeds 40] [--first 1] [--controller optimal|pid|both]
                                        [--config F] [--json FILE]

Prints per controller and step class (<= 2 deg, above) the number of steps and how many miss
each bound, the worst settling and overshoot, the fallback samples and the peak current and
speed, then every step that misses a bound (seed, time, size and its figures), so that a change
is judged on a few hundred steps rather than on the four seeds of CI.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path
from typing import Any

import results  # benchmarks/results.py: --results writes docs/results.md

from etcgen.bench.metrics import STEP_LIMITS, StepMetrics
from etcgen.bench.random_refs import random_reference
from etcgen.bench.sil import CONTROLLERS, make_controllers, run_one
from etcgen.config import load_params
from etcgen.synthesis.controller import cached_synthesis
from etcgen.synthesis.law import OUTSIDE


def class_line(label: str, steps: list[StepMetrics]) -> str:
    """One step class: count, misses per bound, worst settling and overshoot."""
    if not steps:
        return f"  {label}: no steps"
    miss = {b: sum(b in STEP_LIMITS.violations(s) for s in steps) for b in STEP_LIMITS.NAMES}
    worst_ms = 1e3 * max(s.settling_s for s in steps)
    worst_over = max(s.overshoot_deg for s in steps)
    counts = ", ".join(f"{b} {n}" for b, n in miss.items())
    return (
        f"  {label}: {len(steps)} steps; missed: {counts}; "
        f"worst settling {worst_ms:.0f} ms, overshoot {worst_over:.3f} deg"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=40, help="number of seeds (default 40)")
    ap.add_argument("--first", type=int, default=1, help="first seed (default 1)")
    ap.add_argument("--controller", choices=[*CONTROLLERS, "both"], default="both")
    ap.add_argument("--config", metavar="FILE", default=None, help="parameter file (default)")
    ap.add_argument("--json", metavar="FILE", default=None)
    args = ap.parse_args()
    if args.seeds < 1:
        ap.error(f"--seeds must be at least 1, got {args.seeds}")
    p = load_params(args.config)
    names = list(CONTROLLERS) if args.controller == "both" else [args.controller]
    art = cached_synthesis(p)[0] if "optimal" in names else None
    ctrl = make_controllers(names, art, p)
    seeds = range(args.first, args.first + args.seeds)
    t0 = time.perf_counter()
    out: dict[str, Any] = {"seeds": list(seeds), "controllers": {}}
    for name in names:
        steps: list[tuple[int, StepMetrics]] = []
        fallback, i_max, w_max = 0, 0.0, 0.0
        for seed in seeds:
            res = run_one(name, ctrl[name], random_reference(p, seed), p)
            steps += [(seed, s) for s in res.steps]
            fallback += res.levels.get(OUTSIDE, 0)
            i_max, w_max = max(i_max, res.max_current_A), max(w_max, res.max_omega_rad_s)
        small = [s for _, s in steps if STEP_LIMITS.is_small(s)]
        large = [s for _, s in steps if not STEP_LIMITS.is_small(s)]
        missed = [(seed, s) for seed, s in steps if STEP_LIMITS.violations(s)]
        print(
            f"{name}: {len(steps)} steps, {len(missed)} miss a bound; fallback samples "
            f"{fallback}; peak |i_a| {i_max:.3f} A, |omega_m| {w_max:.1f} rad/s"
        )
        print(class_line(f"<= {STEP_LIMITS.small_step_deg:g} deg", small))
        print(class_line(f"> {STEP_LIMITS.small_step_deg:g} deg", large))
        for seed, s in missed:
            print(
                f"    seed {seed:3d} t {s.t_step_s:.3f} s step {s.step_deg:+6.2f} deg: "
                f"settling {1e3 * s.settling_s:3.0f} ms, overshoot {s.overshoot_deg:.3f}, "
                f"ss error {s.ss_error_deg:.3f}, u p2p {1e3 * s.u_p2p_ss_V:.1f} mV, "
                f"|w| {s.max_omega_rad_s:.1f} rad/s ({', '.join(STEP_LIMITS.violations(s))})"
            )
        out["controllers"][name] = {
            "steps": len(steps),
            "missed": [{"seed": seed, **dataclasses.asdict(s)} for seed, s in missed],
            "fallback_samples": fallback,
            "max_current_A": i_max,
            "max_omega_rad_s": w_max,
        }
    print(f"{len(seeds)} seeds x {len(names)} controllers in {time.perf_counter() - t0:.0f} s")
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    results.run(main)
