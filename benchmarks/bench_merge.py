"""Can the law's tables shrink by merging regions, dropping covered ones or
keeping fewer switches?

Two regions H_a, H_b of one level can be replaced by one exactly when their union is convex: the
envelope of the pair (the rows of each that hold on the other) then equals the union
(Bemporad, Fukuda & Torrisi 2001; ``etcgen.geometry.convex_union``).
For every level of the default artifact, this counts the pairs whose bounding boxes meet and
those of them with a convex union, among the regions of the same augmented dynamics (a merged
region keeps its dynamics' cell test) or, with ``--any-dynamics``, among all regions of the
level (an upper bound: such a merge would also need one dynamics for both).

Run:  python benchmarks/bench_merge.py [--any-dynamics] [--config F]

Prints per level the regions, the box-meeting pairs, the pairs with a convex union and the
regions that are in at least one of them (what greedy pairwise merging could remove at most).
"""

from __future__ import annotations

import argparse
import time
from itertools import combinations

import numpy as np
import results  # benchmarks/results.py: --results writes docs/results.md

from etcgen.config import load_params
from etcgen.geometry import boxes_meet, convex_union
from etcgen.synthesis.artifact import ControllerArtifact
from etcgen.synthesis.controller import cached_synthesis

#: Slack of the bounding-box overlap test (internal units).
BOX_TOL = 1e-9


def level_counts(art: ControllerArtifact, z: int, any_dynamics: bool) -> tuple[int, int, int, int]:
    """(regions, box-meeting pairs, convex unions, regions in some convex union) of level z."""
    ks = art.regions_of_level(z)
    dyn = art.arrays["region_dynamics"][ks]
    groups = [ks] if any_dynamics else [ks[dyn == i] for i in np.unique(dyn)]
    regions = {int(k): art.region(int(k)) for k in ks}
    meeting = merges = 0
    in_one: set[int] = set()
    for g in groups:
        for a, b in combinations(g.tolist(), 2):
            if not boxes_meet(regions[a], regions[b], BOX_TOL):
                continue
            meeting += 1
            if convex_union(regions[a], regions[b]):
                merges += 1
                in_one |= {a, b}
    return len(ks), meeting, merges, len(in_one)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--any-dynamics", action="store_true", help="pairs across dynamics too")
    ap.add_argument("--config", metavar="FILE", default=None, help="parameter file (default)")
    args = ap.parse_args()
    art = cached_synthesis(load_params(args.config))[0]
    t0 = time.perf_counter()
    scope = "any dynamics" if args.any_dynamics else "same dynamics"
    print(f"{art.n_regions} regions, pairs within a level ({scope}):")
    for z in range(art.n_levels + 1):
        n, meeting, merges, in_one = level_counts(art, z, args.any_dynamics)
        print(
            f"  level {z}: {n} regions, {meeting} box-meeting pairs, {merges} with a convex "
            f"union, {in_one} regions in one"
        )
    print(f"in {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    results.run(main)
