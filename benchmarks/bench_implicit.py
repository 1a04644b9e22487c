"""Would an implicit law beat the explicit tables? (the size / optimality trade-off)

The shipped law stores, per level z, the kept one-step sets H (over (xbar, du)) and searches
them online. An implicit law would store only the kept TARGETS of each level, the projections
R = proj H of eq. (30) (levels 0 .. N-1; level 0: X^I's pieces), and evaluate the one-step
pre-images online: xbar is at level z if, for some dynamics i whose cell D_i admits (xbar, du),
the successor A_i xbar + B_i du + f_i lies in a kept target of level z-1 (shrunk by the
synthesis target margin) for some du; each (dynamics, target) pair gives a du interval, so the
test is exact and needs no LP. Every candidate set of the synthesis (not only the kept ones)
then serves online, which removes the level cap's coverage loss at each level.

This benchmark measures both sides on an artifact:

* size: the distinct rows of the explicit tables against the rows of the kept projections
  (minimal, exact Fourier-Motzkin), with one byte estimate for both (5 int16 coefficients and
  a 32-bit constant per row, a 2-byte reference per polytope row);
* levels: on interior states sampled per table level as ``etcgen verify`` samples them, the
  implicit law's level next to the table's (a lower implicit level is a state the explicit
  table reports as slower than a kept target allows);
* with ``--mismatches FILE`` (the JSON of ``etcgen verify --json`` or any dict with a
  ``mismatches`` list of {level, kind, xbar_si}): the implicit level of every state the MILP
  check found the table to overstate.

Run:  python benchmarks/bench_implicit.py [--controller FILE] [--per-level 20] [--seed 5]
                                          [--jobs N] [--mismatches FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
import results  # benchmarks/results.py: --results writes docs/results.md
from numpy.typing import NDArray

from etcgen.config import load_params
from etcgen.geometry import Polytope
from etcgen.geometry.tolerances import ELIM_ZERO_COEF
from etcgen.law.tables import row_store
from etcgen.synthesis.artifact import load
from etcgen.synthesis.controller import DEFAULT_CACHE, cache_path
from etcgen.synthesis.levels import INTERVAL_TOL
from etcgen.verification.checks import Verifier

Array = NDArray[np.float64]
ROOT = Path(__file__).resolve().parent.parent
DEFAULT = cache_path(load_params(), ROOT / DEFAULT_CACHE)
#: Byte estimate per stored row (5 int16 coefficients + a 32-bit constant) and per reference.
ROW_BYTES, REF_BYTES = 5 * 2 + 4, 2


def project(rows: tuple[Array, Array]) -> tuple[Array, Array]:
    """Minimal exact projection proj H (eq. 30) of one region's rows."""
    R = Polytope(*rows).eliminate_last().minimal()
    return R.A, R.b


class Targets:
    """The kept targets of one level, stacked: rows (A, b - margin), owner per row."""

    def __init__(self, polys: list[tuple[Array, Array]], margin: float) -> None:
        self.n = len(polys)
        self.rows = sum(a.shape[0] for a, _ in polys)
        self.A = np.vstack([a for a, _ in polys])
        b = np.concatenate([bb for _, bb in polys])
        self.b = b - margin * np.linalg.norm(self.A, axis=1)  # T ⊖ margin (eq. 37)
        self.owner = np.concatenate([np.full(a.shape[0], j) for j, (a, _) in enumerate(polys)])

    def any_interval(self, a: Array, B: Array, lo: float, hi: float) -> bool:
        """Some target holds a + B du for some du in [lo, hi]."""
        rhs, c = self.b - self.A @ a, self.A @ B
        up, dn = c > ELIM_ZERO_COEF, c < -ELIM_ZERO_COEF
        LO, HI = np.full(self.n, lo), np.full(self.n, hi)
        np.minimum.at(HI, self.owner[up], rhs[up] / c[up])
        np.maximum.at(LO, self.owner[dn], rhs[dn] / c[dn])
        bad = np.zeros(self.n, dtype=bool)
        bad[self.owner[~(up | dn) & (rhs < -INTERVAL_TOL)]] = True
        return bool(np.any((LO <= HI + INTERVAL_TOL) & ~bad))


class ImplicitLaw:
    """The implicit law's level of a state (internal units), from the kept targets."""

    def __init__(self, v: Verifier, jobs: int) -> None:
        art, aug = v.art, v.aug
        margin = float(aug.params.design.target_margin)
        self.levels = art.n_levels
        self.dyn = aug.dynamics
        self.targets = [Targets([(P.A, P.b) for P in v.xi], margin)]
        with ProcessPoolExecutor(jobs) as ex:
            for z in range(1, self.levels):
                regs = [(art.region(k).A, art.region(k).b) for k in art.regions_of_level(z)]
                self.targets.append(Targets(list(ex.map(project, regs, chunksize=8)), margin))

    def level(self, x: Array) -> int:
        """Smallest z with a (dynamics, kept target of level z - 1) pair, -1 if none."""
        cells = [(d, d.D.interval(x[None, :])) for d in self.dyn]
        act = [(d, (lo[0], hi[0])) for d, (lo, hi) in cells if lo[0] <= hi[0] + INTERVAL_TOL]
        for z in range(1, self.levels + 1):
            T = self.targets[z - 1]
            if any(T.any_interval(d.A @ x + d.f, d.B, lo, hi) for d, (lo, hi) in act):
                return z
        return -1


def size_lines(v: Verifier, law: ImplicitLaw) -> list[str]:
    store = row_store(v.art)
    explicit = store.rows.shape[0] * ROW_BYTES + store.refs.size * REF_BYTES
    rows = [T.rows for T in law.targets]
    implicit = sum(rows) * (ROW_BYTES + REF_BYTES)  # projections share no rows
    per = ", ".join(
        f"{z}: {T.rows} ({T.rows / max(1, T.n):.0f}/target)" for z, T in enumerate(law.targets)
    )
    return [
        f"explicit tables: {v.art.n_regions} regions, {store.rows.shape[0]} distinct rows, "
        f"{store.refs.size} references: ~{explicit} B",
        f"implicit targets: {sum(T.n for T in law.targets)} polytopes, rows per level {per}: "
        f"~{implicit} B ({implicit / explicit:.2f}x the explicit estimate)",
    ]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--controller", type=Path, default=DEFAULT)
    ap.add_argument("--per-level", type=int, default=20)
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--mismatches", type=Path, default=None)
    args = ap.parse_args()
    if args.per_level < 1:
        ap.error(f"--per-level must be at least 1, got {args.per_level}")
    v = Verifier(load(args.controller))
    t0 = time.perf_counter()
    law = ImplicitLaw(v, args.jobs)
    print(f"projections of the kept regions in {time.perf_counter() - t0:.0f} s")
    for line in size_lines(v, law):
        print(line)
    rng = np.random.default_rng(args.seed)
    pairs: Counter[tuple[int, int]] = Counter()
    for z in range(1, law.levels + 1):
        for xs in v.interior_states(z, args.per_level, rng):
            pairs[(z, law.level(v.aug.to_internal(xs)[0]))] += 1
    print("table level: implicit levels of its sampled interior states")
    for z in range(1, law.levels + 1):
        row = {m: n for (t, m), n in sorted(pairs.items()) if t == z}
        lower = sum(n for m, n in row.items() if 0 < m < z)
        print(f"  {z}: {row}  (lower: {lower} of {sum(row.values())})")
    if args.mismatches is not None:
        data: dict[str, Any] = json.loads(args.mismatches.read_text())
        found = data.get("mismatches") or data.get("optimality", {}).get("mismatches", [])
        print(f"MILP mismatches ({len(found)}): table level, kind, implicit level")
        for m in found:
            x = v.aug.to_internal(np.asarray(m["xbar_si"], dtype=float))[0]
            print(f"  {m['level']} {m['kind']}: {law.level(x)}")


if __name__ == "__main__":
    results.run(main)
