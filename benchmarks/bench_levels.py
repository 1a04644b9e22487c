"""Benchmark of the cost-to-go sets X^1..X^N (eqs. 35-39) and the online law.

Run:  python benchmarks/bench_levels.py [--levels N] [--cap C] [--subdivisions S] [--budget SEC]

Prints, per level: kept H sets, projection pieces, candidates, seconds, LPs and the sampled
coverage the cap costs; then, for r = 30 and 60 deg, the largest step from rest covered by
the levels (grid of resting states ``aug.resting_state(theta0, r)``) and a closed-loop check
on the DT model: from sampled states of level z the law reaches X^I within z steps without
violating the constraints.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from etcgen.config import load_params
from etcgen.geometry import lp_count, reset_lp_count
from etcgen.synthesis.augmented import I_R, I_TH, I_UP, I_W, AugmentedSystem
from etcgen.synthesis.invariant import invariant_set
from etcgen.synthesis.levels import LEVEL_CAP, Levels, levels

GRID_STEP_DEG = 0.05
SLACK = 1e-9


def largest_step(aug: AugmentedSystem, L: Levels, r: float, side: float) -> tuple[float, int]:
    """Largest d on the grid with every resting state r + side * d' (d' <= d) covered."""
    t = aug.params.travel
    best, lev = 0.0, 0
    d = 0.0
    while True:
        d += GRID_STEP_DEG
        th = r + side * d
        if not t.theta_min_deg <= th <= t.theta_max_deg:
            break
        z = int(L.level_of(aug.resting_state(th, r)[None, :])[0])
        if z < 0:
            break
        best, lev = d, z
    return best, lev


def constraints_ok(aug: AugmentedSystem, X: np.ndarray, du: np.ndarray) -> np.ndarray:
    p, m = aug.params, aug.params.motor
    x = aug.to_si(X)
    u = x[:, I_UP] + du
    i_a = (m.K_ch * u - m.K_v_V_s_per_rad * x[:, I_W]) / m.R_a_ohm
    ok = np.abs(i_a) <= p.design.i_a_max_A + SLACK
    ok &= np.abs(u) <= p.limits.u_max_V + SLACK
    ok &= np.abs(du) <= p.limits.du_max_V + SLACK
    ok &= np.abs(x[:, I_W]) <= p.design.omega_max_rad_s + SLACK
    for k in (I_TH, I_R):
        ok &= (x[:, k] >= p.travel.theta_min_deg - SLACK) & (
            x[:, k] <= p.travel.theta_max_deg + SLACK
        )
    return ok


def closed_loop(aug: AugmentedSystem, L: Levels, n_per_level: int, seed: int = 5) -> None:
    """From samples of each level z: apply the law at most z times; count states not in X^I
    afterwards (among those where the law stayed defined), states where the law became
    undefined, steps where the level used did not decrease, and constraint violations."""
    rng = np.random.default_rng(seed)
    for lev in L.levels:
        per = max(1, n_per_level // max(1, len(lev.pieces)))
        X = np.vstack([p.sample_hit_and_run(per, rng) for p in lev.pieces])
        z0 = L.level_of(X)
        active = np.ones(X.shape[0], dtype=bool)  # law defined so far
        fail = viol = stuck = 0
        prev = np.full(X.shape[0], lev.z + 1)
        for _ in range(lev.z):
            idx = np.flatnonzero(active & ~L.xi.contains(X))
            if idx.size == 0:
                break
            du, used, _ = L.law(X[idx])
            bad = used < 0
            fail += int(bad.sum())
            active[idx[bad]] = False
            good, dg = idx[~bad], du[~bad]
            stuck += int((used[~bad] >= prev[good]).sum())  # level did not decrease
            prev[good] = used[~bad]
            viol += int((~constraints_ok(aug, X[good], dg)).sum())
            X[good] = aug.step(X[good], dg)
        late = int((active & ~L.xi.contains(X)).sum())
        hist = np.bincount(z0[z0 >= 0], minlength=lev.z + 1).tolist()
        print(
            f"  level {lev.z}: {X.shape[0]} states (by lowest level {hist}), "
            f"not in X^I after {lev.z} steps {late}, law undefined {fail}, "
            f"level not decreasing {stuck}, constraint violations {viol}"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--levels", type=int, default=6)
    ap.add_argument("--cap", type=int, default=LEVEL_CAP)
    ap.add_argument("--subdivisions", type=int, default=None)
    ap.add_argument("--budget", type=float, default=np.inf, help="seconds; stop after a level")
    ap.add_argument("--samples", type=int, default=2000, help="closed-loop states per level")
    args = ap.parse_args()
    params = load_params()
    if args.subdivisions is not None:
        params = params.replace("design", switch_subdivisions=args.subdivisions)
    reset_lp_count()
    t0 = time.perf_counter()
    aug = AugmentedSystem(params)
    xi = invariant_set(aug)
    print(f"X^I: {len(xi.pieces)} pieces, {len(xi.H0)} H0, {time.perf_counter() - t0:.1f} s")
    L = levels(aug, xi, args.levels, cap=args.cap, time_budget_s=args.budget, verbose=True)
    print(f"levels: {L.n_levels} in {L.stats['seconds']:.1f} s, {int(L.stats['lps'])} LPs")
    print("z  H_sets  pieces  candidates  seconds  LPs  loss(pool)  loss(rest)")
    for lev in L.levels:
        s = lev.stats
        print(
            f"{lev.z}  {len(lev.H):6d}  {len(lev.pieces):6d}  {int(s['candidates']):10d}  "
            f"{s['seconds']:7.1f}  {int(s['lps']):6d}  {s['capped_loss']:.3f}  "
            f"{s['capped_loss_rest']:.3f}"
        )
    for r in (30.0, 60.0):
        for side, name in ((1.0, "up"), (-1.0, "down")):
            d, z = largest_step(aug, L, r, side)
            print(f"largest step from rest, r = {r:.0f} deg, {name}: {d:.2f} deg (level {z})")
    print("closed loop on the DT model:")
    closed_loop(aug, L, args.samples)
    print(f"total {time.perf_counter() - t0:.1f} s, {lp_count()} LPs")


if __name__ == "__main__":
    main()
