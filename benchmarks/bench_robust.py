"""Robustness benchmark of the SIL bench: N seeded plant draws (etcgen.bench.robust: +-20 %
on J, K_t = K_v, R_a, M_C; +-10 % on the spring torques; +-0.2 deg on theta_LH) with a
+-20 % M_C load step each, on the 2-degree squares and stairs and the 15-degree stairs, both
controllers (the time-optimal one with the m_L state on). CI runs N = 3 in
tests/sil/test_sil_bench.py; the issue's figure is N = 50.

Run:  python benchmarks/bench_robust.py [--draws 50] [--seed 0] [--json FILE] [--config F]
      python benchmarks/bench_robust.py --corners   # the 16 corners of the motor box instead
      python benchmarks/bench_robust.py --as-configured   # the file's estimator (default: no m_L)

Prints per controller the worst settling, overshoot, current and speed excess over the limits
(2 A, 150 rad/s) and the fallback samples, then the draws behind the worst settling and
overshoot, and the share of scenario runs that meet 100 ms / 0.2 deg; then per step size
(|step| <= 2 deg, above) how many of the steps settle later than 100 ms or overshoot 0.2 deg;
then which deviations the misses follow: per plant deviation (robust.DEVIATIONS) the runs
that miss 100 ms / 0.2 deg among the draws in its lowest, middle and highest third.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import results  # benchmarks/results.py: --results writes docs/results.md

from etcgen.bench.robust import (
    DEVIATIONS,
    N_CORNERS,
    ROBUST_OVERSHOOT_DEG,
    ROBUST_SETTLE_MS,
    describe_corner,
    deviation_thirds,
    misses_robust_bound,
)
from etcgen.bench.sil import run_robust
from etcgen.config import load_params
from etcgen.synthesis.controller import cached_synthesis

SETTLE_MS, OVERSHOOT_DEG = ROBUST_SETTLE_MS, ROBUST_OVERSHOOT_DEG
SMALL_STEP_DEG = 2.0  # the small-step class of the per-step breakdown


def step_breakdown(rows: list[dict[str, Any]], controller: str) -> str:
    """Steps of one controller by size class: total, slow (> SETTLE_MS), overshooting."""
    steps = [s for r in rows if r["controller"] == controller for s in r["steps"]]
    out = []
    for small in (True, False):
        label = f"{'<=' if small else '>'} {SMALL_STEP_DEG:g} deg"
        cls = [s for s in steps if (abs(s["step_deg"]) <= SMALL_STEP_DEG + 1e-9) == small]
        slow = sum(1e3 * s["settling_s"] > SETTLE_MS for s in cls)
        over = sum(s["overshoot_deg"] > OVERSHOOT_DEG for s in cls)
        out.append(f"{label}: {len(cls)} steps, {slow} slow, {over} overshoot")
    return "; ".join(out)


def deviation_table(rows: list[dict[str, Any]], controllers: list[str]) -> str:
    """``deviation_thirds`` of each controller as a table, one line per deviation."""
    head = f"{'deviation':<14}" + "".join(f" {c + ' low / mid / high':>26}" for c in controllers)
    thirds = {c: deviation_thirds(rows, c) for c in controllers}
    lines = [head]
    for name in DEVIATIONS:
        cells = [" / ".join(f"{m}/{n}" for m, n in thirds[c][name]) for c in controllers]
        lines.append(f"{name:<14}" + "".join(f" {cell:>26}" for cell in cells))
    return "\n".join(lines)


def corner_table(rows: list[dict[str, Any]]) -> str:
    """Per corner and controller, over the scenarios: the worst settling (ms) / overshoot (deg)
    / peak |i_a| (A) / peak |omega_m| (rad/s)."""
    lines = [f"{'corner':<12} {'optimal ms / deg / A / rad/s':>29} {'pid':>29}"]
    for i in range(N_CORNERS):
        cells = []
        for name in ("optimal", "pid"):
            mine = [r for r in rows if r["draw"] == i and r["controller"] == name]
            if not mine:
                break
            w_s = max(r["worst_settling_ms"] for r in mine)
            w_o = max(r["worst_overshoot_deg"] for r in mine)
            w_i = max(r["max_current_A"] for r in mine)
            w_w = max(r["max_omega_rad_s"] for r in mine)
            cells.append(f"{w_s:>4.0f} / {w_o:.3f} / {w_i:.2f} / {w_w:5.1f}")
        if cells:
            lines.append(f"{describe_corner(i):<12} " + " ".join(f"{c:>29}" for c in cells))
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--draws", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", metavar="FILE", default=None)
    ap.add_argument("--config", metavar="FILE", default=None, help="parameter file (default)")
    ap.add_argument(
        "--corners",
        action="store_true",
        help=f"the {N_CORNERS} corners of the J, K, R_a, M_C box (+-20 %%) instead of draws",
    )
    ap.add_argument(
        "--as-configured",
        action="store_true",
        help="the time-optimal controller with the parameter file's estimator as it is "
        "(the shipped default has no m_L state) instead of the m_L state on",
    )
    args = ap.parse_args()
    p = load_params(args.config)
    art = cached_synthesis(p)[0]
    t0 = time.perf_counter()
    n = N_CORNERS if args.corners else args.draws
    rob = run_robust(n, ["optimal", "pid"], p, art, args.seed, args.corners, args.as_configured)
    secs = time.perf_counter() - t0
    kind = "corner plants" if args.corners else "draws"
    print(f"{n} {kind} x 3 scenarios x 2 controllers in {secs:.0f} s")
    for name, w in rob["worst"].items():
        rows = [r for r in rob["rows"] if r["controller"] == name]
        ok = sum(not misses_robust_bound(r) for r in rows)
        slow = max(rows, key=lambda r: r["worst_settling_ms"])
        over = max(rows, key=lambda r: r["worst_overshoot_deg"])
        print(
            f"{name}: worst settling {w['worst_settling_ms']:.0f} ms (draw {slow['draw']}, "
            f"{slow['scenario']}), overshoot {w['worst_overshoot_deg']:.3f} deg (draw "
            f"{over['draw']}, {over['scenario']}), current excess "
            f"{100 * w['current_excess']:+.1f} %, speed excess {100 * w['speed_excess']:+.1f} %, "
            f"fallback samples {w['fallback_samples']}; {ok}/{len(rows)} runs within "
            f"{SETTLE_MS:.0f} ms and {OVERSHOOT_DEG} deg"
        )
    for name in rob["worst"]:
        print(f"{name} per step: {step_breakdown(rob['rows'], name)}")
    if args.corners:
        print(corner_table(rob["rows"]))
    else:
        print("runs missing 100 ms / 0.2 deg by the third of each plant deviation:")
        print(deviation_table(rob["rows"], list(rob["worst"])))
    if args.json:
        Path(args.json).write_text(json.dumps(rob, indent=1) + "\n")


if __name__ == "__main__":
    results.run(main)
