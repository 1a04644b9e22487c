"""Micro-benchmark of the polyhedral geometry layer on random 6-D polytopes.

Run:  python benchmarks/bench_geometry.py [--quick]

Prints the time per LP (fresh solve and reusable solver), per Chebyshev ball, bounding
box, redundancy removal, Fourier-Motzkin projection, and per ``covers`` call, together
with the number of LPs each operation needed.
"""

from __future__ import annotations

import argparse
import itertools
import time
from collections.abc import Callable

import numpy as np
import results  # benchmarks/results.py: --results writes docs/results.md

from etcgen.geometry import (
    Polytope,
    PolytopeUnion,
    ReusableLP,
    covers,
    lp_count,
    lp_stats,
    reset_lp_count,
    solve_lp,
)


def random_polytope(rng: np.random.Generator, n: int, m: int, offset: np.ndarray) -> Polytope:
    """m random unit-normal halfspaces around ``offset`` intersected with a box."""
    A = rng.standard_normal((m, n))
    A /= np.linalg.norm(A, axis=1, keepdims=True)
    b = rng.uniform(0.3, 1.0, m) + A @ offset
    P = Polytope(A, b).intersect(Polytope.from_box(offset - 1.0, offset + 1.0))
    return P


def arrangement(rng: np.random.Generator, n: int, n_planes: int, half: float) -> list[Polytope]:
    """Full-dimensional cells of a random hyperplane arrangement of [-half, half]^n."""
    H = rng.standard_normal((n_planes, n))
    g = rng.uniform(-0.3, 0.3, n_planes)
    cube = Polytope.from_box(-half * np.ones(n), half * np.ones(n))
    cells = []
    for signs in itertools.product([1.0, -1.0], repeat=n_planes):
        s = np.array(signs)
        cell = cube.intersect(Polytope(s[:, None] * H, s * g)).normalized()
        if cell.is_full_dimensional(1e-6):
            cells.append(cell)
    return cells


def timed(label: str, fn: Callable[[int], object], repeat: int) -> None:
    """Call ``fn(i)`` for ``i < repeat`` and print mean wall time and LPs per call."""
    reset_lp_count()
    t0 = time.perf_counter()
    for i in range(repeat):
        fn(i)
    dt = (time.perf_counter() - t0) / repeat
    lps = lp_count() / repeat
    per_lp = f"{dt / lps * 1e3:7.3f} ms/LP" if lps else ""
    print(f"{label:<48s} {dt * 1e3:9.3f} ms/call  {lps:8.1f} LPs/call  {per_lp}")


def main() -> None:
    """Entry point."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true", help="fewer repetitions")
    args = parser.parse_args()
    reps = 20 if args.quick else 100
    rng = np.random.default_rng(0)
    n = 6

    def fresh(k: int, m: int = 30) -> list[Polytope]:
        return [random_polytope(rng, n, m, np.zeros(n)) for _ in range(k)]

    P0 = fresh(1)[0].normalized()
    objectives = rng.standard_normal((reps, n))
    timed("solve_lp (6 vars, 42 rows)", lambda i: solve_lp(objectives[i], P0.A, P0.b), reps)
    lp = ReusableLP(P0.A, P0.b)
    timed("ReusableLP.solve (6 vars, 42 rows)", lambda i: lp.solve(objectives[i]), reps)

    polys = fresh(reps)
    timed("Polytope.normalized (42 rows)", lambda i: polys[i].normalized(), reps)
    timed("Polytope.chebyshev", lambda i: polys[i].chebyshev(), reps)
    timed("Polytope.bounding_box", lambda i: polys[i].bounding_box(), reps)
    timed("Polytope.minimal (42 rows, box known)", lambda i: polys[i].minimal(), reps)
    polys = fresh(reps)
    timed("Polytope.minimal (42 rows, from scratch)", lambda i: polys[i].minimal(), reps)
    polys = fresh(reps)
    timed(
        "eliminate_last (no LP removal)",
        lambda i: polys[i].eliminate_last(remove_redundant=False),
        reps,
    )
    k = max(5, reps // 5)
    timed("eliminate_last (6-D -> 5-D, minimal)", lambda i: polys[i].eliminate_last(), k)

    cells = [c.minimal() for c in arrangement(rng, n, 7, 1.5)]
    union = PolytopeUnion(cells)
    print(f"arrangement union: {len(cells)} minimal cells in 6-D")
    k = max(4, reps // 10)
    targets = [random_polytope(rng, n, 12, rng.uniform(-0.15, 0.15, n)) for _ in range(k)]
    for P in targets:
        P.chebyshev()
        P.bounding_box()
    timed("covers(P, exact tiling) -> True", lambda i: covers(targets[i], union), k)
    # P scaled down by 20 about its Chebyshev centre: meets only a few cells
    small = [P.preimage(20.0 * np.eye(n), -19.0 * P.chebyshev()[0]) for P in targets]
    timed("covers(small P, exact tiling) -> True", lambda i: covers(small[i], union), k)
    rests = []
    for P in targets:
        # remove the cell holding the point of P farthest from its Chebyshev centre, so
        # that the centre itself stays covered and the hole must really be searched for
        c, _ = P.chebyshev()
        S = P.sample_hit_and_run(200, rng)
        far = S[np.argmax(np.linalg.norm(S - c, axis=1))]
        rests.append(PolytopeUnion([q for q in cells if not q.contains_point(far)]))
    timed("covers(P, tiling minus a cell) -> False", lambda i: covers(targets[i], rests[i]), k)
    timed(
        "  same, without sampled witnesses",
        lambda i: covers(targets[i], rests[i], n_witness=0),
        k,
    )
    union.precompute_boxes()
    timed("covers(P, exact tiling), member boxes known", lambda i: covers(targets[i], union), k)

    overlapping = PolytopeUnion(
        [random_polytope(rng, n, 20, rng.uniform(-0.8, 0.8, n)) for _ in range(40)]
    )
    timed(
        "covers(P, 40 random overlapping polytopes)",
        lambda i: covers(targets[i], overlapping),
        k,
    )
    stats = lp_stats()
    print(f"HiGHS fallbacks: {stats.fallbacks}, unresolved LP failures: {stats.failures}")


if __name__ == "__main__":
    results.run(main)
