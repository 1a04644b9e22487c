"""The law against its flash budget: what a part's flash buys (regions, coverage, search).

Run:  python benchmarks/bench_flash.py [--kib 128 256 512 1024 2048] [--level-cap N] [--jobs 2]
                                       [--milp N] [--config F] [--cache DIR]

For each law budget (``design.law_flash_kib``) it synthesises the law of the parameter file
(cached like ``etcgen synth``), emits its fixed-point tables and prints the regions per level,
the levels the budget ended, the synthesis' estimate and the emitted tables' bytes, the sampled
capped loss per level (the share of the ranking pool some candidate controls but no kept set of
the same or a lower level contains) and the static worst case of a complete search of the law
(Cortex-M4 instructions of the cost model). ``--level-cap`` lifts the file's regions per level,
so that the budget alone sizes the levels. ``--milp N``: also the MILP optimality check of
``etcgen verify`` on N states stratified over the levels (the share of decided states whose
table level is the minimum time, and the share decided).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import results  # benchmarks/results.py: --results writes docs/results.md

from etcgen.config import load_params
from etcgen.kit.emit import emit
from etcgen.synthesis.controller import DEFAULT_CACHE, cached_synthesis
from etcgen.synthesis.summary import synthesis_summary
from etcgen.verification.checks import Verifier


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kib", type=int, nargs="+", default=[128, 256, 512, 1024, 2048])
    ap.add_argument("--level-cap", type=int, default=None, help="design.level_cap (file's)")
    ap.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    ap.add_argument("--milp", type=int, default=0, help="MILP check states (default 0: none)")
    ap.add_argument("--config", metavar="FILE", default=None, help="parameter file (default)")
    ap.add_argument("--cache", metavar="DIR", default=str(DEFAULT_CACHE), help="artifact cache")
    args = ap.parse_args()
    base = load_params(args.config)
    if args.level_cap is not None:
        base = base.replace("design", level_cap=args.level_cap)
    print(f"level_cap {base.design.level_cap}, levels {base.design.levels}")
    print(
        "budget KiB | regions per level (0 = X^I) | ended by flash | estimate B | tables B | "
        "worst capped loss | static worst case | synthesis s | MILP equal / decided"
    )
    with ProcessPoolExecutor(args.jobs) as ex:
        for kib in args.kib:
            p = base.replace("design", law_flash_kib=kib)
            t0 = time.perf_counter()
            art, path, reused = cached_synthesis(p, args.cache, ex)
            secs = time.perf_counter() - t0
            s = synthesis_summary(art, path, reused)
            with tempfile.TemporaryDirectory() as d:
                m = emit(art, Path(d))
            f = s.get("flash", {})
            loss = max(s.get("sampled_loss_per_level", [0.0]), default=0.0)
            took = s["seconds"]["total"] if reused and "seconds" in s else secs
            milp = "-"
            if args.milp:
                o = Verifier(art).optimality(args.milp)
                decided = o["states"] - o["unknown"]
                milp = f"{o['equal_share']:.3f} / {decided / max(1, o['states']):.3f}"
            print(
                f"{kib:>10} | {s['regions_per_level']} | {f.get('flash_bound_levels', '-')} | "
                f"{f.get('estimate_bytes', '-')} | {m['table_bytes']} | {loss:.3f} | "
                f"{m['index']['static_bound']['instructions']} | {took:.0f} | {milp}"
                + (" (cached)" if reused else "")
            )


if __name__ == "__main__":
    results.run(main)
