"""Worst-case time of etc_step on the Cortex-M4F under QEMU (firmware-in-the-loop must-shows).

Run:  python benchmarks/bench_pil.py [--sources DIR] [--scenario NAME|all] [--out FILE]
                                     [--other N] [--steps N] [--deep-leaves N]

On the DEFAULT controller (its emitted sources, or --sources DIR emitted for the default
parameters): the PIL firmware (QEMU mps2-an386, -icount shift=0: SysTick counts one tick per 40
instructions) runs

* the scenarios (closed loop on the CT plant): etc_step instructions, median and worst;
* the adversarial states (near facets, level N, outside the covered set, the centres of the
  index's worst leaves, box corners, NaN / inf / out of range) through etc_law and through etc_step
  (context set to the state), and bad sensor / reference inputs through etc_step;
* per-operation costs fitted on those calls (``etcgen.law.cost``) and the static bound of a
  complete etc_law search priced with them (``law.cost.static_bound``);
* an exact trace cross-check (one instruction per block) of the heaviest etc_law calls;
* flash / RAM of the image and the controller objects, worst stack depth of etc_step;

and prints the worst instructions at every MCU profile against the 0.4 ms budget. The JSON goes
to --out (default build/pil/worst_case.json), readable by `etcgen check --instructions FILE`.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import results  # benchmarks/results.py: --results writes docs/results.md

from etcgen.bench.pil import AdversarialSizes, worst_case_report
from etcgen.bench.sil import sources_for
from etcgen.config import load_params
from etcgen.model.scenarios import select
from etcgen.synthesis.controller import cached_synthesis


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sources", type=Path, default=None)
    ap.add_argument("--scenario", default="all")
    ap.add_argument("--out", type=Path, default=Path("build/pil/worst_case.json"))
    ap.add_argument("--other", type=int, default=AdversarialSizes.other)
    ap.add_argument("--steps", type=int, default=AdversarialSizes.steps)
    ap.add_argument("--deep-leaves", type=int, default=AdversarialSizes.deep_leaves)
    args = ap.parse_args()
    p = load_params()
    art, _, _ = cached_synthesis(p)
    src = args.sources or sources_for(art, p)
    sizes = AdversarialSizes(other=args.other, steps=args.steps, deep_leaves=args.deep_leaves)
    t0 = time.perf_counter()
    rep = worst_case_report(p, art, src, Path("build/bench_pil"), select(args.scenario), sizes)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(rep, indent=1) + "\n")
    print(summary(rep))
    print(f"({time.perf_counter() - t0:.0f} s) wrote {args.out}")


def summary(rep: dict) -> str:  # type: ignore[type-arg]
    sc, adv, sb = rep["scenarios"]["etc_step"], rep["adversarial"], rep["static_bound"]
    law, step = adv["etc_law"]["all"], adv["etc_step"]
    lines = [
        f"scenarios  etc_step: median {sc['median']:.0f}, worst {sc['worst']} ({sc['n']} steps)",
        f"adversarial etc_law: median {law['median']:.0f}, worst {law['worst']} ({law['n']})",
        f"adversarial etc_step: median {step['median']:.0f}, worst {step['worst']}; bad input "
        f"worst {adv['etc_step_bad_input']['worst']}",
    ]
    for kind, f in adv["etc_law"]["per_kind"].items():
        lines.append(f"  {kind:<14} etc_law median {f['median']:.0f}, worst {f['worst']}")
    lines += [
        f"static bound etc_law (complete search) {sb['complete_search']['instructions']}, "
        f"with the work budget {sb['etc_law']}; etc_step {sb['etc_step']}",
        f"costs per operation: {rep['costs']}",
        f"cross-check (trace vs SysTick): {rep['cross_check']['exact']} vs "
        f"{rep['cross_check']['systick']}",
        f"image flash {rep['size']['image']['flash']} B, RAM {rep['size']['image']['ram']} B; "
        f"controller flash {rep['size']['controller']['flash']} B, "
        f"RAM {rep['size']['controller']['ram']} B",
        f"stack of etc_step {rep['stack']['bytes']} B via {' > '.join(rep['stack']['path'])}",
        f"worst instructions {rep['worst_instructions']} of {rep['worst_of']}",
    ]
    for mcu, v in rep["at_mcu"].items():
        ok = "ok" if v["fits"] else "OVER"
        lines.append(f"  {mcu}: {v['ms']:.3f} ms of 0.4 ms ({ok})")
    return "\n".join(lines)


if __name__ == "__main__":
    results.run(main)
