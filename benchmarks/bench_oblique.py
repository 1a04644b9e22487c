"""One region per cell of an oblique tree, against the widest-interval rule: a candidate point
location for the law, measured, not shipped.

Run:  python benchmarks/bench_oblique.py [--per-region N] [--train-seeds K] [--seeds K]
      [--edge-steps K] [--certify] [--results]

The shipped search tests every listed polytope of the levels it reaches and takes, at the lowest
level that holds, the widest du interval, so a complete search evaluates many polytopes' rows
(``benchmarks/bench_index.py``). The candidate decides offline instead: a binary tree whose
nodes test hyperplanes of the regions themselves (their state rows and the facets of their
projections onto xbar, lower_a(x) = upper_b(x), i.e. one Fourier-Motzkin step of du) and whose
leaves each name ONE region, the one that holds at the lowest level on all of the leaf's
training states and whose interval is widest where it is narrowest among them. Online a call
is the descent (one row per node) and the chosen region's rows; its du is that region's
midpoint.

The tree here is grown on sampled states (hit-and-run in every region, jittered copies of them,
uniform states of the input box, and the states the nominal closed loop passes through on
training references of other seeds), so it is not certified: a state whose chosen region does
not hold (or whose leaf names none) takes the widest rule, and that share is printed. Printed:

* the tree: training states, leaves, nodes, depth (median, 99th percentile, max), leaves that
  name no region (outside the law on all their states), its flash (a node: five int16
  coefficients, an int32 constant and two int16 children; a leaf: an int16 region) and the
  instructions of one call at ``DEFAULT_COSTS`` at its worst leaf (the fixed part, the descent
  at one row per node, every row of the leaf's region);
* with ``--certify``, the tree with complete lists instead: per leaf every region whose polytope
  meets its cell (an LP per region that no box argument or training state decides), the
  entries and rows per leaf and one call's instructions at ``DEFAULT_COSTS`` with every row of
  every entry (median, 99th percentile, max), which a certified build would have to bound;
* the nominal plant through the Python step with the float reference law (no work budget) on
  random references of seeds 0..K-1, judged by bench_random's bounds, and the paper's
  scenarios (worst settling / overshoot), with the widest rule and with the tree's choice; for
  the tree, the law calls at levels >= 1 and the share that took the widest rule;
* with ``--edge-steps K`` (default 30), bench_robust's edges (each factor of the spread alone at
  each end of its range) through the same Python step with the time-optimal controller's
  robust parameters, K random steps each, judged by every demand, under both rules.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import results  # benchmarks/results.py: --results writes docs/results.md
from numpy.typing import NDArray

from etcgen.bench.metrics import STEP_LIMITS, step_metrics
from etcgen.bench.random_refs import random_reference, robust_reference
from etcgen.bench.sil import LoadedPlant, judge_steps, robust_count, robust_params, robust_throttle
from etcgen.config import ThrottleParams, load_params
from etcgen.control.governor import governor_step_deg
from etcgen.control.step import ControlStep, StepController
from etcgen.geometry.lp import LPStatus, solve_lp
from etcgen.geometry.polytope import Polytope, box_support
from etcgen.geometry.tolerances import EMPTY_RADIUS_TOL
from etcgen.law.cost import DEFAULT_COSTS
from etcgen.law.vectors import uniform_states
from etcgen.model.closed_loop import run
from etcgen.model.plant import ThrottlePlant
from etcgen.model.scenarios import SCENARIOS, Scenario
from etcgen.synthesis.artifact import ControllerArtifact, load
from etcgen.synthesis.augmented import NXB
from etcgen.synthesis.controller import cache_path, cached_synthesis
from etcgen.synthesis.law import ReferenceLaw

Array = NDArray[np.float64]
IntArray = NDArray[np.intp]

#: Deepest leaf of the tree, and the regions whose hyperplanes a node chooses from (those whose
#: acceptance is most mixed among the node's states).
MAX_DEPTH, NODE_REGIONS = 64, 24
#: States of a node that score its candidate splits at most (a random subset beyond).
SCORE_STATES = 4000
#: Random references the training states come from start at this seed (the judged ones at 0).
TRAIN_SEED0 = 1000
#: Bytes of a node (five int16 coefficients, an int32 constant, two int16 children) and a leaf.
NODE_BYTES, LEAF_BYTES = 16, 2
#: Coefficients below this are the row's du or a state coordinate it does not use.
ZERO = 1e-12


class ChoiceLaw(ReferenceLaw):
    """The float reference law as a step's ``Law``, recording its inputs (internal xbar); with
    a tree, levels >= 1 take the leaf's region where it holds (else the widest rule)."""

    def __init__(self, art: ControllerArtifact, tree: Tree | None = None) -> None:
        super().__init__(art)
        self.tree = tree
        self.seen: list[Array] = []
        self.calls = 0
        self.widest = 0

    def __call__(self, xbar: Array) -> tuple[float, int]:  # type: ignore[override]
        X = np.atleast_2d(np.asarray(xbar, dtype=float))
        self.seen.append(X[0] * self.scale)
        r = super().__call__(X)
        return float(r.du[0]), int(r.level[0])

    def _level(
        self, X: Array, z: int, todo: IntArray, du: Array, level: IntArray, region: IntArray
    ) -> None:
        if self.tree is None or z == 0 or todo.size == 0:
            super()._level(X, z, todo, du, level, region)
            return
        ks, lo, hi = self.intervals_level(z, X[todo])
        for row, i in enumerate(todo):
            ok = lo[row] <= hi[row] + self.interval_tol
            if not ok.any():
                continue
            self.calls += 1
            at = np.flatnonzero(ks == self.tree.region_at(X[i]))
            if at.size and ok[at[0]]:
                j = int(at[0])
                du[i] = 0.5 * (lo[row, j] + max(hi[row, j], lo[row, j]))
                level[i], region[i] = z, ks[j]
            else:
                self.widest += 1
                super()._level(X, z, np.array([i]), du, level, region)


@dataclass
class Tree:
    """Nodes (a x <= c: left child) and leaves (the region each names, -1: none); a child
    code < 0 is leaf -code - 1."""

    a: Array
    c: Array
    left: IntArray
    right: IntArray
    leaf_region: IntArray
    leaf_depth: IntArray

    def region_at(self, x: Array) -> int:
        return int(self.leaf_region[leaf_of(self, np.atleast_2d(x))[0]])


def region_hyperplanes(art: ControllerArtifact) -> list[Array]:
    """Per region, unit-norm rows [a, c] (a x <= c, internal xbar) of its state rows and of its
    projection's facets lower_a(x) <= upper_b(x) for every lower / upper pair of du rows."""
    out = []
    for k in range(art.n_regions):
        H = art.region(k).normalized()
        Ax, au, b = H.A[:, :NXB], H.A[:, NXB], H.b
        rows = [np.column_stack([Ax[np.abs(au) <= ZERO], b[np.abs(au) <= ZERO]])]
        up, dn = np.flatnonzero(au > ZERO), np.flatnonzero(au < -ZERO)
        if up.size and dn.size:
            # du <= (b_u - A_u x) / a_u and du >= (b_l - A_l x) / a_l (a_l < 0)
            P = np.column_stack([Ax, b])
            lower, upper = P[dn] / au[dn, None], P[up] / au[up, None]
            diff = (lower[:, None, :] - upper[None, :, :]).reshape(-1, NXB + 1)
            rows.append(np.column_stack([-diff[:, :NXB], -diff[:, NXB]]))
        h = np.vstack(rows)
        norm = np.linalg.norm(h[:, :NXB], axis=1)
        out.append(h[norm > ZERO] / norm[norm > ZERO, None])
    return out


def labels(
    law: ReferenceLaw, X: Array, n_regions: int
) -> tuple[NDArray[np.bool_], NDArray[np.float32]]:
    """acc[s, k]: region k holds at state s at the lowest level that holds there (level 0 inside
    X^I only); acc[s, n_regions]: no level holds. Also every region's interval width (-1 where
    it does not hold)."""
    acc = np.zeros((X.shape[0], n_regions + 1), dtype=bool)
    width = np.full((X.shape[0], n_regions), -1.0, dtype=np.float32)
    free = np.ones(X.shape[0], dtype=bool)
    in_xi = law.in_xi(X)
    for z in range(law.n_z):
        ks, lo, hi = law.intervals_level(z, X)
        ok = lo <= hi + law.interval_tol
        if z == 0:
            ok &= in_xi[:, None]
        width[:, ks] = np.where(ok, hi - lo, -1.0)
        hit = free & ok.any(axis=1)
        acc[np.ix_(np.flatnonzero(hit), ks)] = ok[hit]
        free &= ~hit
    acc[free, n_regions] = True
    return acc, width


def training_states(
    art: ControllerArtifact, p: ThrottleParams, per_region: int, seeds: int, rng: Any
) -> Array:
    """Internal xbar: region samples, jittered copies, uniform box states, closed-loop states."""
    S = np.vstack(list(uniform_states(art, per_region, rng).values())) * art.scale
    box = art.meta["input_box_si"]
    lo, hi = np.asarray(box["lo"]) * art.scale, np.asarray(box["hi"]) * art.scale
    span = S.max(axis=0) - S.min(axis=0)
    jitter = S + rng.standard_normal(S.shape) * span * 10 ** rng.uniform(-4, -1.5, (len(S), 1))
    U = rng.uniform(lo, hi, (len(S) // 4, NXB))
    law = ChoiceLaw(art)
    for seed in range(TRAIN_SEED0, TRAIN_SEED0 + seeds):
        closed_loop(law, art, p, random_reference(p, seed))
    V = np.array(law.seen)
    near = V + rng.standard_normal(V.shape) * span * 1e-3
    return np.vstack([S, jitter, U, V, near])


def grow(
    X: Array, acc: NDArray[np.bool_], width: NDArray[np.float32], rows: list[Array], rng: Any
) -> Tree:
    """The tree, split by split: a node whose states share a region is a leaf; else the
    hyperplane (of the regions most mixed in it) whose halves' states are best served by one
    region each."""
    R = len(rows)
    a: list[Array] = []
    c: list[float] = []
    kids: list[list[int]] = []
    leaf_region: list[int] = []
    leaf_depth: list[int] = []
    stack: list[tuple[IntArray, int, tuple[int, int] | None]] = [(np.arange(len(X)), 0, None)]

    def attach(parent: tuple[int, int] | None, code: int) -> None:
        if parent is not None:
            kids[parent[0]][parent[1]] = code

    def leaf(I: IntArray, d: int, parent: tuple[int, int] | None) -> None:
        full = np.flatnonzero(acc[I, :R].all(axis=0))
        k = int(full[np.argmax(width[np.ix_(I, full)].min(axis=0))]) if full.size else -1
        leaf_region.append(k)
        leaf_depth.append(d)
        attach(parent, -len(leaf_region))

    while stack:
        I, d, parent = stack.pop()
        held = acc[I].sum(axis=0)
        if (held == I.size).any() or I.size <= 1 or d >= MAX_DEPTH:
            leaf(I, d, parent)
            continue
        live = np.flatnonzero(held > 0)
        mixed = live[np.argsort(-np.minimum(held[live], I.size - held[live]))][:NODE_REGIONS]
        H = np.vstack([rows[k] for k in mixed if k < R] or [np.zeros((0, NXB + 1))])
        Is = I if I.size <= SCORE_STATES else rng.choice(I, SCORE_STATES, replace=False)
        side = ((X[Is] @ H[:, :NXB].T) <= H[None, :, NXB]).astype(np.float32)
        A = acc[Is][:, live].astype(np.float32)
        n_left = side.sum(axis=0)
        best_left = side.T @ A
        best_right = A.sum(axis=0)[None, :] - best_left
        score = (n_left - best_left.max(axis=1)) + (Is.size - n_left - best_right.max(axis=1))
        score[(n_left == 0) | (n_left == Is.size)] = np.inf
        j = int(np.argmin(score)) if score.size else -1
        go_left = (X[I] @ H[j, :NXB]) <= H[j, NXB] if j >= 0 else np.ones(I.size, bool)
        if j < 0 or not np.isfinite(score[j]) or go_left.all() or not go_left.any():
            leaf(I, d, parent)
            continue
        node = len(a)
        a.append(H[j, :NXB])
        c.append(float(H[j, NXB]))
        kids.append([0, 0])
        attach(parent, node)
        stack += [(I[go_left], d + 1, (node, 0)), (I[~go_left], d + 1, (node, 1))]
    k = np.array(kids, dtype=np.intp).reshape(-1, 2)
    return Tree(
        np.array(a).reshape(-1, NXB),
        np.array(c),
        k[:, 0],
        k[:, 1],
        np.array(leaf_region, dtype=np.intp),
        np.array(leaf_depth, dtype=np.intp),
    )


def leaf_cells(tree: Tree, lo: Array, hi: Array) -> list[tuple[Array, Array]]:
    """Per leaf, its cell as rows A x <= b: the input box and the tests on its path (a x <= c
    going left, a x >= c going right)."""
    box_A = np.vstack([np.eye(NXB), -np.eye(NXB)])
    box_b = np.concatenate([hi, -lo])
    cells: list[tuple[Array, Array]] = [(box_A, box_b)] * tree.leaf_region.size
    if tree.a.shape[0] == 0:
        return cells
    stack: list[tuple[int, list[Array], list[float]]] = [(0, [], [])]
    while stack:
        n, A, b = stack.pop()
        for child, sign in ((int(tree.left[n]), 1.0), (int(tree.right[n]), -1.0)):
            A2, b2 = [*A, sign * tree.a[n]], [*b, sign * float(tree.c[n])]
            if child < 0:
                cells[-child - 1] = (np.vstack([box_A, *A2]), np.concatenate([box_b, b2]))
            else:
                stack.append((child, A2, b2))
    return cells


def leaf_of(tree: Tree, X: Array) -> IntArray:
    """The leaf each state falls in: the descent, vectorised over the states."""
    code = np.zeros(X.shape[0], dtype=np.intp) if tree.a.shape[0] else -np.ones(len(X), np.intp)
    live = code >= 0
    while live.any():
        i = np.flatnonzero(live)
        n = code[i]
        left = np.einsum("ij,ij->i", X[i], tree.a[n]) <= tree.c[n]
        code[i] = np.where(left, tree.left[n], tree.right[n])
        live = code >= 0
    return -code - 1


@dataclass
class Certified:
    """Per leaf, the regions whose polytope meets its cell (an LP each, where no training
    state of the leaf already shows it), and the rows a complete search there evaluates."""

    entries: IntArray
    rows: IntArray
    lps: int


def certify(art: ControllerArtifact, tree: Tree, X: Array) -> Certified:
    """The complete list of every leaf: each region whose 6-D polytope (state and du) meets the
    leaf's cell by more than a ball of EMPTY_RADIUS_TOL. Candidates are those not separated
    from the cell by a box argument (the region's box against the cell's rows, the cell's box
    against the region's rows) and not already shown to meet it by a training state; the rest
    take one LP each."""
    box = art.meta["input_box_si"]
    lo, hi = np.asarray(box["lo"]) * art.scale, np.asarray(box["hi"]) * art.scale
    regions = [art.region(k).normalized() for k in range(art.n_regions)]
    rbox = np.array([P.bounding_box() for P in regions])
    n_rows = np.diff(art.arrays["region_ptr"])
    at = leaf_of(tree, X)
    cells = leaf_cells(tree, lo, hi)
    n = len(cells)
    entries = np.zeros(n, dtype=np.intp)
    rows = np.zeros(n, dtype=np.intp)
    lps = 0
    zero_du = np.zeros(NXB + 1)
    for leaf in range(n):
        A, b = cells[leaf]
        clo, chi = Polytope(A, b).bounding_box()
        lps += 2 * NXB
        near = np.flatnonzero(
            (rbox[:, 0, :NXB] <= chi[None, :] + ZERO).all(axis=1)
            & (rbox[:, 1, :NXB] >= clo[None, :] - ZERO).all(axis=1)
        )
        # a cell row whose least value over the region's box exceeds its bound separates them
        least = np.where(A[None] > 0, A[None] * rbox[near, 0, None, :NXB], 0) + np.where(
            A[None] < 0, A[None] * rbox[near, 1, None, :NXB], 0
        )
        near = near[(least.sum(axis=2) <= b[None, :] + ZERO).all(axis=1)]
        S = X[at == leaf]
        lifted = np.column_stack([A, np.zeros(len(b))])
        for k in near:
            P = regions[k]
            blo = np.concatenate([clo, rbox[k, 0, NXB:]])
            bhi = np.concatenate([chi, rbox[k, 1, NXB:]])
            if (box_support(P.A, blo, bhi)[0] > P.b + ZERO).any():
                continue
            rlo, rhi = P.interval(S) if len(S) else (np.ones(1), np.zeros(1))
            if not (rlo <= rhi).any():
                lps += 1
                # feasible with every row pulled in by EMPTY_RADIUS_TOL (all rows unit norm)
                res = solve_lp(
                    zero_du, np.vstack([lifted, P.A]), np.concatenate([b, P.b]) - EMPTY_RADIUS_TOL
                )
                if res.status is not LPStatus.OPTIMAL:
                    continue
            entries[leaf] += 1
            rows[leaf] += int(n_rows[k])
    return Certified(entries, rows, lps)


def complete_lists(art: ControllerArtifact, tree: Tree, X: Array) -> str:
    """The tree with complete lists: entries and rows per leaf, and one call's instructions at
    DEFAULT_COSTS (the descent at a row per node, each entry's candidate and interval call)."""
    t0 = time.perf_counter()
    cert = certify(art, tree, X)
    depth = tree.leaf_depth
    c = DEFAULT_COSTS
    call = c.fixed + c.rows * (depth + cert.rows) + (c.candidates + c.box_pass) * cert.entries
    q = [50, 99, 100]
    e, r, w = (np.percentile(v, q).astype(int) for v in (cert.entries, cert.rows, call))
    return (
        f"complete lists ({cert.lps} LPs, {time.perf_counter() - t0:.0f} s): entries per leaf "
        f"median/p99/max {e[0]}/{e[1]}/{e[2]}, rows {r[0]}/{r[1]}/{r[2]}; one call "
        f"{w[0]}/{w[1]}/{w[2]} instructions; {int((call <= 12000).sum())} of {call.size} "
        f"leaves within 12 000"
    )


def closed_loop(
    law: ChoiceLaw,
    art: ControllerArtifact,
    p: ThrottleParams,
    sc: Scenario,
    plant: ThrottlePlant | None = None,
) -> Any:
    box = art.meta["input_box_si"]
    step = ControlStep(
        p, law, np.array(box["lo"]), np.array(box["hi"]), governor_deg=governor_step_deg(art)
    )
    return run(StepController(step), sc, p, plant=ThrottlePlant(p) if plant is None else plant)


def edges(art: ControllerArtifact, p: ThrottleParams, tree: Tree | None, steps: int) -> str:
    """Every factor of the spread alone at each edge (bench_robust's edges, its time-optimal
    controller's parameters), ``steps`` random steps each, judged by every demand."""
    judged = []
    for i in range(robust_count("edges", 0)):
        t = robust_throttle(p, "edges", i)
        plant = LoadedPlant(t.params, t.m_L_Nm)
        sc = robust_reference(p, i, steps)
        judged += step_metrics(closed_loop(ChoiceLaw(art, tree), art, robust_params(p), sc, plant))
    j = judge_steps(judged)
    misses = ", ".join(f"{k} {v}" for k, v in j["miss"].items() if v)
    return (
        f"edges {j['ok']} of {j['n']} steps meet every demand, {j['limit_cycles']} limit "
        f"cycles ({misses})"
    )


def nominal(law: ChoiceLaw, art: ControllerArtifact, p: ThrottleParams, seeds: int) -> str:
    """bench_random's misses on seeds 0..seeds-1 and the scenarios' worst settling/overshoot."""
    steps, missed = 0, 0
    for seed in range(seeds):
        for s in step_metrics(closed_loop(law, art, p, random_reference(p, seed))):
            steps += 1
            missed += bool(STEP_LIMITS.violations(s))
    cells = []
    for sc in SCENARIOS.values():
        ms = step_metrics(closed_loop(law, art, p, sc))
        cells.append(
            f"{1e3 * max(m.settling_s for m in ms):.0f}/{max(m.overshoot_deg for m in ms):.3f}"
        )
    return f"{missed} of {steps} steps miss a bound; scenarios (ms/deg) {' '.join(cells)}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--per-region", type=int, default=16, help="hit-and-run states per region")
    ap.add_argument("--train-seeds", type=int, default=40, help="training random references")
    ap.add_argument("--seeds", type=int, default=40, help="judged random references")
    ap.add_argument("--edge-steps", type=int, default=30, help="random steps per edge (0: none)")
    ap.add_argument(
        "--certify", action="store_true", help="each leaf's complete list, by an LP per region"
    )
    args = ap.parse_args()
    p = load_params()
    path = cache_path(p)
    art = load(path) if path.exists() else cached_synthesis(p)[0]
    rng = np.random.default_rng(3)
    t0 = time.perf_counter()
    X = training_states(art, p, args.per_region, args.train_seeds, rng)
    law = ReferenceLaw(art)
    acc, width = labels(law, X, art.n_regions)
    rows = region_hyperplanes(art)
    tree = grow(X, acc, width, rows, rng)
    seconds = time.perf_counter() - t0
    d = tree.leaf_depth
    n_rows = np.diff(art.arrays["region_ptr"])
    work = d + np.where(tree.leaf_region >= 0, n_rows[tree.leaf_region], 0)
    worst = int(np.argmax(work))
    n_nodes, n_leaves = tree.a.shape[0], tree.leaf_region.size
    call = DEFAULT_COSTS.fixed + DEFAULT_COSTS.rows * int(work[worst])
    print(f"training states {X.shape[0]} (per region {args.per_region}, {args.train_seeds} refs)")
    print(
        f"tree: {n_leaves} leaves, {n_nodes} nodes, depth median {np.median(d):.0f} / p99 "
        f"{np.percentile(d, 99):.0f} / max {d.max()}, {int((tree.leaf_region < 0).sum())} leaves "
        f"name no region; {NODE_BYTES * n_nodes + LEAF_BYTES * n_leaves} bytes; grown in "
        f"{seconds:.0f} s"
    )
    print(
        f"one call at DEFAULT_COSTS, worst leaf: {call} instructions ({DEFAULT_COSTS.fixed} "
        f"fixed, {d[worst]} nodes and {work[worst] - d[worst]} rows of its region at "
        f"{DEFAULT_COSTS.rows} each)"
    )
    if args.certify:
        print(complete_lists(art, tree, X))
    print(f"widest rule:   {nominal(ChoiceLaw(art), art, p, args.seeds)}")
    choice = ChoiceLaw(art, tree)
    line = nominal(choice, art, p, args.seeds)
    print(f"tree's choice: {line}")
    print(
        f"  {choice.calls} law calls at levels >= 1, {choice.widest} "
        f"({choice.widest / max(1, choice.calls):.1%}) took the widest rule"
    )
    if args.edge_steps:
        print(f"widest rule:   {edges(art, p, None, args.edge_steps)}")
        print(f"tree's choice: {edges(art, p, tree, args.edge_steps)}")


if __name__ == "__main__":
    results.run(main)
