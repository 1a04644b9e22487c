"""SIL benchmark on references the paper does not name (etcgen/model/scenarios.py,
``BEYOND_PAPER``): 50-degree steps, 25/50-degree steps, a stop-to-stop move, 0.1-0.2 degree
steps through limp-home and single-quantum steps, on the nominal plant, both controllers.

Run:  python benchmarks/bench_beyond.py [--config F] [--json FILE]

Prints the bench table (worst settling, overshoot, steady-state error and u peak-to-peak per
scenario, peak current and speed at every integration step, fallback and governed samples),
then every step: its size, settling time and overshoot for each controller. Large steps are
limited by the speed (150 rad/s at the motor is 430 deg/s at the plate: a 50-degree move needs
about 130 ms) and by how far the reference governor reaches (etcgen/control/governor.py).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import results  # benchmarks/results.py: --results writes docs/results.md

from etcgen.bench.sil import bench_table, run_bench
from etcgen.config import load_params
from etcgen.model.scenarios import BEYOND_PAPER
from etcgen.synthesis.controller import cached_synthesis


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", metavar="FILE", default=None, help="parameter file (default)")
    ap.add_argument("--json", metavar="FILE", default=None)
    args = ap.parse_args()
    p = load_params(args.config)
    art = cached_synthesis(p)[0]
    t0 = time.perf_counter()
    results = run_bench(list(BEYOND_PAPER.values()), ["optimal", "pid"], p, art)
    print(f"{len(BEYOND_PAPER)} scenarios x 2 controllers in {time.perf_counter() - t0:.0f} s")
    print(bench_table(results))
    print(f"\n{'scenario':<16} {'ctrl':<4} steps (size deg: settling ms / overshoot deg)")
    for r in results:
        steps = ", ".join(
            f"{s.step_deg:+.2f}: {1e3 * s.settling_s:.0f}/{s.overshoot_deg:.3f}" for s in r.steps
        )
        print(f"{r.scenario:<16} {r.controller:<4} {steps}")
    if args.json:
        Path(args.json).write_text(json.dumps([r.summary() for r in results], indent=1) + "\n")


if __name__ == "__main__":
    results.run(main)
