"""Wall time of the test tiers: the contributors' fast tier and, with ``--full``, the whole suite
(the README's test command runs it after the linters; CI runs it on a clean clone).

Run:  python benchmarks/bench_tests.py [--full] [--clone]

Each tier runs in a subprocess (``python -m pytest -q -p no:cacheprovider`` with its marker
expression) from the checkout, or with ``--clone`` from a fresh ``git clone`` of HEAD in a temporary
directory (nothing cached: the default synthesis runs in the suite). Prints per tier the
command, the passed / failed / skipped / xfailed counts from pytest's summary, the wall seconds
and the CPU cores the machine has; a failed test fails the benchmark.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import results  # benchmarks/results.py: --results writes docs/results.md

ROOT = Path(__file__).resolve().parents[1]
#: pytest's marker expression per tier ("" : every test).
TIERS = {"fast": "not slow", "full": ""}
#: The outcome words of pytest's final summary line.
OUTCOMES = ("passed", "failed", "errors", "error", "skipped", "xfailed", "xpassed", "deselected")


def summary_counts(text: str) -> dict[str, int]:
    """The counts of pytest's last summary line (``3 passed, 1 skipped in 2.0s``)."""
    lines = [ln for ln in text.splitlines() if " in " in ln and re.search(r"\d+ \w+", ln)]
    found = dict.fromkeys(OUTCOMES, 0)
    for n, word in re.findall(r"(\d+) (\w+)", lines[-1] if lines else ""):
        if word in found:
            found[word] += int(n)
    return found


def run_tier(name: str, where: Path) -> tuple[str, dict[str, int], float]:
    """(command, counts, wall seconds) of one tier run from ``where``."""
    cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider"]
    if TIERS[name]:
        cmd += ["-m", TIERS[name]]
    env = {**os.environ, "PYTHONPATH": str(where)}
    t0 = time.perf_counter()
    r = subprocess.run(cmd, cwd=where, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    counts = summary_counts(r.stdout)
    if r.returncode != 0:
        sys.stderr.write(r.stdout[-4000:] + r.stderr[-2000:])
        raise SystemExit(f"{name} tier failed (exit {r.returncode}): {counts}")
    shown = " ".join(c if " " not in c else repr(c) for c in cmd[1:])
    return f"python {shown}", counts, wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--full", action="store_true", help="also time the whole suite")
    ap.add_argument("--clone", action="store_true", help="run from a fresh clone of HEAD")
    args = ap.parse_args()
    tiers = ["fast", "full"] if args.full else ["fast"]
    with tempfile.TemporaryDirectory(prefix="etc_tiers_") as tmp:
        where = ROOT
        if args.clone:
            where = Path(tmp) / "etcgen"
            subprocess.run(["git", "clone", "-q", str(ROOT), str(where)], check=True)
        print(f"{os.cpu_count()} cores, from {'a fresh clone' if args.clone else 'the checkout'}")
        for name in tiers:
            cmd, counts, wall = run_tier(name, where)
            shown = ", ".join(f"{n} {k}" for k, n in counts.items() if n)
            print(f"{name:<5} {wall:7.1f} s  {shown}  ({cmd})")


if __name__ == "__main__":
    results.run(main)
