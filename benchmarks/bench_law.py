"""Benchmark of the generated C law on the DEFAULT controller: size, speed, bit-exactness.

Run:  python benchmarks/bench_law.py [--controller FILE] [--numeric fixed|float] [--states N]
                                     [--no-reference]

Emits the controller into build/bench_law/<numeric>, then on N (default 100 000) states in the
categories of etcgen.law.vectors:

* back-to-back: the C law (standalone driver, -O2) against the bit-exact model, per category,
  and against the float reference law (level never lower, level differences on uniform in-set
  states, feasibility of every C du: Sec. IV-A constraints and successor in the level z-1 set);
* host speed: median and worst per-call time of etc_law (the fastest of 3 calls per state), and
  the x86 instruction count of the slowest paths with valgrind --tool=callgrind (the paper's
  online law took <= 0.4 ms on a 2.4 GHz PC);
* Cortex-M4F footprint: arm-none-eabi-size of etc_law.o at -Os and -O2 (flash = text + data,
  RAM = data + bss) next to the paper's ~970 kB, and the MCU budget check of every profile;
* table bytes per table and index statistics.
"""

from __future__ import annotations

import argparse
import math
import re
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np
import results  # benchmarks/results.py: --results writes docs/results.md

from etcgen.codegen.law_runner import build_runner, run_states, time_states
from etcgen.codegen.mcu import check, check_text, load_profiles
from etcgen.config import load_params
from etcgen.kit.emit import emit, footprint_text
from etcgen.law.model import LawModel
from etcgen.law.tables import build_tables
from etcgen.law.vectors import CATEGORIES, law_states
from etcgen.synthesis.artifact import ControllerArtifact, load
from etcgen.synthesis.controller import DEFAULT_CACHE, cache_path
from etcgen.synthesis.law import OUTSIDE, LawResult, ReferenceLaw
from etcgen.verification.checks import Verifier

ROOT = Path(__file__).resolve().parent.parent
DEFAULT = cache_path(load_params(), ROOT / DEFAULT_CACHE)  # etcgen synth / emit put it there
ARM = ["-mcpu=cortex-m4", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard", "-mthumb"]
STRICT = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-ffp-contract=off"]
PAPER_KB, PAPER_MS = 970, 0.4
CALLGRIND_STATES = 24


def states_of(art: ControllerArtifact, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """At least n states (float32 values) in categories; ~85 % uniform in the regions."""
    per = max(1, math.ceil(0.85 * n / art.n_regions))
    rest = n - per * art.n_regions - (art.n_regions + art.meta["xi_pieces"])
    other = max(10, math.ceil(rest / (3 + 1 / 5 + 1 / 3)) + 2)  # facets in/out, outside, ...
    S = law_states(art, np.random.default_rng(seed), per_region=per, n_other=other)
    X = np.vstack([S[c] for c in CATEGORIES]).astype(np.float32).astype(np.float64)
    cat = np.concatenate([np.full(S[c].shape[0], i) for i, c in enumerate(CATEGORIES)])
    return X, cat


def same(a: LawResult, b: LawResult) -> np.ndarray:
    return (a.level == b.level) & (a.region == b.region) & (a.du == b.du)


def back_to_back(t_model: LawModel, c: LawResult, X: np.ndarray, cat: np.ndarray) -> None:
    t0 = time.perf_counter()
    m = t_model(X)
    eq = same(c, m)
    print(f"\nC == bit-exact model ({time.perf_counter() - t0:.0f} s for the model):")
    for i, name in enumerate(CATEGORIES):
        sel = cat == i
        bad, out = int((c.level[sel] == -2).sum()), int((c.level[sel] == OUTSIDE).sum())
        inset = int(sel.sum()) - bad - out
        print(
            f"  {name:<13} {int(eq[sel].sum()):>7} / {int(sel.sum()):<7} equal   "
            f"(bad input {bad}, outside {out}, in a level {inset})"
        )
    print(f"  all           {int(eq.sum())} / {eq.size} equal")


def against_reference(
    art: ControllerArtifact, c: LawResult, X: np.ndarray, cat: np.ndarray
) -> None:
    t0 = time.perf_counter()
    ref = ReferenceLaw(art)(X)
    big = np.iinfo(np.intp).max
    cl = np.where(c.level == OUTSIDE, big, c.level)
    rl = np.where(ref.level == OUTSIDE, big, ref.level)
    uni = (cat == CATEGORIES.index("uniform")) & (ref.level >= 0)
    diff = c.level[uni] != ref.level[uni]
    higher = int((c.level[uni] == ref.level[uni] + 1).sum())
    print(f"\nC against the float reference law ({time.perf_counter() - t0:.0f} s):")
    print(f"  C level below the reference's: {int((cl < rl).sum())} of {X.shape[0]}")
    print(
        f"  uniform in-set states: level differs on {int(diff.sum())} of {int(uni.sum())} "
        f"({diff.mean():.3%}); C one level higher {higher}, "
        f"C outside {int((c.level[uni] == OUTSIDE).sum())}"
    )
    v = Verifier(art)
    got = c.level >= 0
    Xi = v.aug.to_internal(X[got])
    du, lev = c.du[got], c.level[got]
    ok = v.constraints_ok(Xi, du)
    target = v.successor_in_target(Xi, du, lev)
    print(
        f"  feasibility of {int(got.sum())} C du: constraints violated {int((~ok).sum())}, "
        f"successor not in the level z-1 set {int((~target).sum())}"
    )


def host_speed(exe: Path, X: np.ndarray, c: LawResult) -> None:
    ns = time_states(exe, X, repeats=3)
    print(f"\nhost speed of etc_law over {X.shape[0]} states (fastest of 3 calls each):")
    print(
        f"  median {np.median(ns) / 1e3:.2f} us, worst {ns.max() / 1e3:.2f} us "
        f"(paper: <= {PAPER_MS} ms on a 2.4 GHz PC)"
    )
    for z in sorted(set(c.level.tolist())):
        sel = c.level == z
        med, top = np.median(ns[sel]) / 1e3, ns[sel].max() / 1e3
        print(
            f"    level {z:>2}: {int(sel.sum()):>6} states, median {med:.2f} us, worst {top:.2f} us"
        )
    if shutil.which("valgrind") is None:
        print("  callgrind: valgrind not installed")
        return
    worst = np.argsort(ns)[::-1][:CALLGRIND_STATES]
    counts = [(callgrind(exe, X[i : i + 1]), int(i)) for i in worst]
    ir, i = max(counts)
    print(
        f"  x86 instructions of etc_law (callgrind) on the {CALLGRIND_STATES} slowest states: "
        f"max {ir} (level {c.level[i]}), median {int(np.median([n for n, _ in counts]))}"
    )


def callgrind(exe: Path, x: np.ndarray) -> int:
    with tempfile.TemporaryDirectory() as d:
        inp, out, cg = Path(d) / "x.bin", Path(d) / "y.bin", Path(d) / "cg.out"
        np.ascontiguousarray(x, dtype="<f4").tofile(inp)
        subprocess.run(
            [
                "valgrind",
                "--tool=callgrind",
                f"--callgrind-out-file={cg}",
                "--toggle-collect=etc_law",
                str(exe),
                "run",
                str(inp),
                str(out),
            ],
            check=True,
            capture_output=True,
        )
        m = re.search(r"^(?:summary|totals):\s+(\d+)", cg.read_text(), re.M)
        assert m, "no callgrind summary"
        return int(m.group(1))


def arm_sizes(src: Path, build: Path) -> dict[str, tuple[int, int, int]]:
    out = {}
    for opt in ("-Os", "-O2"):
        obj = build / f"etc_law{opt}.o"
        subprocess.run(
            ["arm-none-eabi-gcc", *STRICT, *ARM, opt, "-c", str(src / "etc_law.c"), "-o", str(obj)],
            check=True,
            capture_output=True,
        )
        line = subprocess.run(
            ["arm-none-eabi-size", str(obj)], check=True, capture_output=True, text=True
        ).stdout.splitlines()[1]
        text, data, bss = map(int, line.split()[:3])
        out[opt] = (text, data, bss)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--controller", type=Path, default=DEFAULT)
    ap.add_argument("--numeric", choices=("fixed", "float"), default="fixed")
    ap.add_argument("--states", type=int, default=100_000)
    ap.add_argument("--seed", type=int, default=11)
    ap.add_argument("--no-reference", action="store_true", help="skip the reference comparison")
    args = ap.parse_args()
    art = load(args.controller)
    out = ROOT / "build" / "bench_law" / args.numeric
    t0 = time.perf_counter()
    manifest = emit(art, out, args.numeric)
    print(f"emitted {out} in {time.perf_counter() - t0:.1f} s")
    print(footprint_text(manifest))
    for s in manifest["index"]["per_set"]:
        print(
            f"  {s['set']:<8} {s['items']:>4} polytopes, tree of {s['nodes']} nodes / "
            f"{s['leaves']} leaves, largest list {s['max_candidates']}, mean "
            f"{s['mean_candidates']}, worst rows {s['max_rows']}"
        )
    t0 = time.perf_counter()
    X, cat = states_of(art, args.states, args.seed)
    print(
        f"\n{X.shape[0]} states in {time.perf_counter() - t0:.0f} s: "
        + ", ".join(f"{name} {int((cat == i).sum())}" for i, name in enumerate(CATEGORIES))
    )
    exe = build_runner(
        out,
        ROOT / "build" / "bench_law" / f"runner_{args.numeric}",
        ["-O2", "-g"],
        art.meta["param_hash"],
    )
    c, _ = run_states(exe, X)
    model = LawModel(build_tables(art, args.numeric), budget=manifest["work_budget"])
    back_to_back(model, c, X, cat)
    if not args.no_reference:
        against_reference(art, c, X, cat)
    host_speed(exe, X, c)
    if shutil.which("arm-none-eabi-gcc") is None:
        print("\nCortex-M4: arm-none-eabi-gcc not installed")
        return
    sizes = arm_sizes(out, out.parent)
    print("\nCortex-M4F build of etc_law.c (arm-none-eabi-size):")
    for opt, (text, data, bss) in sizes.items():
        print(
            f"  {opt}: text {text}, data {data}, bss {bss}: flash {text + data} B "
            f"({(text + data) / 1024:.1f} KiB), RAM {data + bss} B (paper: ~{PAPER_KB} kB)"
        )
    text, data, bss = sizes["-Os"]
    for name in load_profiles():
        print(check_text(check(name, text + data, data + bss, None)))


if __name__ == "__main__":
    results.run(main)
