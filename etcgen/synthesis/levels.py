"""Minimum-time cost-to-go sets X^1..X^N by one-step reachability (paper Sec. IV-B2, IV-C).

eqs. (36)-(37): X^z = ∪_i R_i^z with R_i^z the projection of
H_i^z = {(xbar, du) in Dbar_i : Abar_i xbar + Bbar_i du + fbar_i in X^{z-1}}, X^0 = X^I.

Exact cost-z sets need set differences, whose fragment count explodes. This module keeps,
per level z, a small union of EXACT pieces instead:

1. Pairs (dynamics i, target piece T of level z-1) are pruned without LPs: the interval-
   arithmetic image of the bounding box of Dbar_i under the map must meet T's box.
2. For the surviving pairs H = pre(i, T) (one Chebyshev LP each, exact polytope in R^6).
3. Ranking (samples only rank, never prove): hit-and-run samples of every candidate H,
   projected to xbar and outside the lower levels, form a pool; candidates are chosen
   greedily by how many pool states they newly control, up to ``cap`` per level.
4. Each chosen H is projected exactly (Fourier-Motzkin of du); its projection is kept. A
   projection is not covered by the lower levels and the kept ones: the pool state that
   selected it lies in it and outside them (a point witness, so no ``covers`` LPs).

The union of level z is thus a subset of the true ∪_{k<=z} X^k, and every kept piece of
level z is controlled by a kept H of level z into a kept piece of level z-1. Online
(Sec. IV-C, eq. 39) the first level whose H gives a non-empty du interval is used; the
state then reaches X^I in at most that many steps. The coverage the cap costs is reported
(``stats['capped_loss']``): the share of pool states that some candidate controls but no
kept set of the same or a lower level contains.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from etcgen.geometry import Polytope, PolytopeUnion, lp_count
from etcgen.synthesis.augmented import I_UP, NXB, AugmentedSystem
from etcgen.synthesis.invariant import MIN_PIECE_RADIUS, InvariantSet

Array = NDArray[np.float64]

#: New one-step sets kept per level (at most).
LEVEL_CAP = 40
#: Hit-and-run samples per candidate one-step set that form the ranking pool (not a proof).
POOL_PER_SET = 16
#: The ranking pool is subsampled to at most this many states (ranking cost ~ candidates x pool).
POOL_MAX = 12000
#: An interval [a, b] with a <= b + INTERVAL_TOL (volts) counts as non-empty online: the DT
#: successor of a kept H may land on the boundary of a piece of the level below, where the
#: exact interval degenerates to a point and rounding makes it empty by ~1e-12.
INTERVAL_TOL = 1e-9
#: Slack of the box test between the image of a cell's box and a target's box.
BOX_TOL = 1e-9
#: Membership slack for the lower-level unions when filtering pool states.
MEMBER_TOL = 1e-7
#: Resting states added to the ranking pool per level, their largest |r - theta| (deg) and the
#: weight of each in the greedy ranking (steps from rest are what the controller is judged by).
REST_SAMPLES = 4000
REST_OFFSET_DEG = 5.0
REST_WEIGHT = 4.0


@dataclass
class Level:
    """One cost-to-go level z: H sets (dynamics index, H over (xbar, du)) and projections."""

    z: int
    H: list[tuple[int, Polytope]]
    pieces: PolytopeUnion  # proj H, same order as H
    stats: dict[str, float] = field(default_factory=dict)


@dataclass
class Levels:
    """X^0 = X^I and the kept levels X^1..X^N with the online law of Sec. IV-C."""

    aug: AugmentedSystem
    xi: InvariantSet
    levels: list[Level]
    stats: dict[str, float] = field(default_factory=dict)

    @property
    def n_levels(self) -> int:
        return len(self.levels)

    def union(self, z: int) -> PolytopeUnion:
        """Pieces of levels 0..z (cumulative)."""
        members = list(self.xi.pieces)
        for lev in self.levels[:z]:
            members += list(lev.pieces)
        return PolytopeUnion(members, NXB)

    def level_of(self, X: Array, tol: float = MEMBER_TOL) -> NDArray[np.intp]:
        """Lowest level whose pieces contain each row of X (-1: none)."""
        X2 = np.atleast_2d(X)
        out = np.full(X2.shape[0], -1, dtype=np.intp)
        out[self.xi.contains(X2, tol)] = 0
        for lev in self.levels:
            if len(lev.pieces) == 0:
                continue
            sel = (out < 0) & lev.pieces.contains_points(X2, tol)
            out[sel] = lev.z
        return out

    def law(
        self, X: Array, consistent: bool = True
    ) -> tuple[Array, NDArray[np.intp], NDArray[np.intp]]:
        """Online law (Sec. IV-C): du, the level used and the index of the H set used
        (into ``xi.H0`` at level 0, else into ``levels[z-1].H``); nan, -1, -1 outside.

        Level 0 by ``InvariantSet.control``; above, the first level with a non-empty
        interval, and within it the widest interval's midpoint (robust to model error).

        ``consistent``: an H set of dynamics i is used only where the DT model itself
        (``PWAModel.locate``, ties to the lowest index) selects dynamics i at (xbar, du).
        Cells share boundaries (e.g. omega = 0 between presliding and sliding cells) on
        which the model's successor jumps; a plan along the other cell would not happen.
        """
        X2 = np.atleast_2d(np.asarray(X, dtype=float))
        du, which = self.xi.control(X2)
        level = np.where(which >= 0, 0, -1).astype(np.intp)
        if consistent:
            ok0 = np.flatnonzero(which >= 0)
            dyn = np.array([self.xi.H0[k][0] for k in which[ok0]], dtype=np.intp)
            bad = ok0[~self._agrees(X2[ok0], du[ok0], dyn)]
            du[bad], which[bad], level[bad] = np.nan, -1, -1
        for lev in self.levels:
            todo = np.flatnonzero(level < 0)
            if todo.size == 0:
                break
            Y = X2[todo]
            best = np.full(todo.size, -np.inf)
            pick = np.full(todo.size, -1, dtype=np.intp)
            mid = np.full(todo.size, np.nan)
            for k, (i, H) in enumerate(lev.H):
                lo, hi = H.interval(Y)
                w = np.where(lo <= hi + INTERVAL_TOL, hi - lo, -np.inf)
                better = np.flatnonzero(w > best)
                m = 0.5 * (lo[better] + hi[better])
                if consistent and better.size:
                    agree = self._agrees(Y[better], m, np.full(better.size, i))
                    better, m = better[agree], m[agree]
                best[better], pick[better], mid[better] = w[better], k, m
            ok = pick >= 0
            du[todo[ok]], which[todo[ok]], level[todo[ok]] = mid[ok], pick[ok], lev.z
        return du, level, which

    def _agrees(self, X: Array, du: Array, dyn: NDArray[np.intp]) -> NDArray[np.bool_]:
        """Whether the DT model selects augmented dynamics ``dyn`` at (X, du)."""
        if X.shape[0] == 0:
            return np.zeros(0, dtype=bool)
        aug = self.aug
        x_si = aug.to_si(X)
        idx = aug.model.locate(x_si[:, : NXB - 1], x_si[:, I_UP] + du)
        model_index = np.array([aug.dynamics[i].model_index for i in dyn], dtype=np.intp)
        return idx == model_index

    def summary(self) -> dict[str, float]:
        return {
            "levels": float(self.n_levels),
            "H_sets": float(sum(len(lev.H) for lev in self.levels)),
            "pieces": float(sum(len(lev.pieces) for lev in self.levels)),
        }


# ---- pruning ---------------------------------------------------------------------------------


def cell_boxes(aug: AugmentedSystem) -> list[tuple[Array, Array]]:
    """Bounding boxes of the cells Dbar_i in R^6 (2 * 6 LPs each, cached on the polytopes)."""
    return [d.D.bounding_box() for d in aug.dynamics]


def image_box(aug: AugmentedSystem, i: int, box: tuple[Array, Array]) -> tuple[Array, Array]:
    """Interval-arithmetic box of Abar_i xbar + Bbar_i du + fbar_i over a box of (xbar, du)."""
    d = aug.dynamics[i]
    lo, hi = box
    M = np.column_stack([d.A, d.B])
    c, w = 0.5 * (lo + hi), 0.5 * (hi - lo)
    m = M @ c + d.f
    r = np.abs(M) @ w
    return m - r, m + r


def reachable_pairs(
    aug: AugmentedSystem, boxes: list[tuple[Array, Array]], targets: PolytopeUnion
) -> list[tuple[int, int]]:
    """(dynamics i, target j) whose cell-box image meets the target's box (no LP for i)."""
    img = [image_box(aug, i, b) for i, b in enumerate(boxes)]
    lo_i = np.array([b[0] for b in img])
    hi_i = np.array([b[1] for b in img])
    out = []
    for j, T in enumerate(targets):
        tlo, thi = T.bounding_box()
        meet = np.all((lo_i <= thi + BOX_TOL) & (hi_i >= tlo - BOX_TOL), axis=1)
        out += [(int(i), j) for i in np.flatnonzero(meet)]
    return out


# ---- one level -------------------------------------------------------------------------------


def _pool(cands: list[tuple[int, Polytope]], per_set: int, rng: np.random.Generator) -> Array:
    """Hit-and-run samples of the candidate H sets, projected onto xbar."""
    rows = []
    for _, H in cands:
        c = H.chebyshev()[0]
        try:
            S = H.sample_hit_and_run(per_set, rng, burn_in=20, thin=2, n_chains=8)
        except ValueError:
            S = c[None, :]
        rows.append(np.vstack([c[None, :], S])[:, :NXB])
    return np.vstack(rows) if rows else np.zeros((0, NXB))


def sample_rest(
    aug: AugmentedSystem, n: int, max_offset_deg: float, rng: np.random.Generator
) -> Array:
    """n resting equilibria (internal xbar): omega = 0, |m_app| < M_C held by u_prev, theta
    uniform in the travel and r - theta uniform in +-max_offset_deg (r clipped to the travel)."""
    p = aug.params
    g = p.motor.K_t_Nm_per_A * p.motor.K_ch / p.motor.R_a_ohm  # N m per volt (eq. 8)
    lo, hi = p.travel.theta_min_deg, p.travel.theta_max_deg
    t = rng.uniform(lo, hi, n)
    load = np.array([p.spring_torque(x) for x in t]) + p.load.m_L_Nm
    m_app = rng.uniform(-1.0, 1.0, n) * p.friction.M_C_Nm
    r = np.clip(t + rng.uniform(-max_offset_deg, max_offset_deg, n), lo, hi)
    X = aug.to_internal(np.column_stack([np.zeros(n), t, m_app, (m_app + load) / g, r]))
    return X[aug.P.contains_points(X)]


def _hits(cands: list[tuple[int, Polytope]], X: Array) -> NDArray[np.bool_]:
    """hits[k, p]: candidate k gives a non-empty du interval at pool state p."""
    out = np.zeros((len(cands), X.shape[0]), dtype=bool)
    for k, (_, H) in enumerate(cands):
        lo, hi = H.interval(X)
        out[k] = lo <= hi
    return out


def next_level(
    aug: AugmentedSystem,
    boxes: list[tuple[Array, Array]],
    targets: PolytopeUnion,
    lower: PolytopeUnion,
    z: int,
    cap: int = LEVEL_CAP,
    per_set: int = POOL_PER_SET,
    seed: int = 0,
    rest_samples: int = REST_SAMPLES,
) -> Level:
    """Level z from the pieces of level z-1 (``targets``) and all lower pieces (``lower``)."""
    t0, lp0 = time.perf_counter(), lp_count()
    rng = np.random.default_rng(seed + 1000 * z)
    pairs = reachable_pairs(aug, boxes, targets)
    cands: list[tuple[int, Polytope]] = []
    for i, j in pairs:
        H = aug.pre(i, targets[j])
        if H is not None:
            cands.append((i, H))
    t_pre = time.perf_counter() - t0
    pool = _pool(cands, per_set, rng)
    if pool.shape[0] > POOL_MAX - rest_samples:
        pool = pool[rng.choice(pool.shape[0], max(0, POOL_MAX - rest_samples), replace=False)]
    rest = sample_rest(aug, rest_samples, REST_OFFSET_DEG, rng)
    weight = np.r_[np.ones(pool.shape[0]), np.full(rest.shape[0], REST_WEIGHT)]
    pool = np.vstack([pool, rest])
    if len(lower) and pool.shape[0]:
        out = ~lower.contains_points(pool, MEMBER_TOL)
        pool, weight = pool[out], weight[out]
    hits = _hits(cands, pool)
    reach = hits.any(axis=0) if hits.size else np.zeros(pool.shape[0], dtype=bool)
    left = np.ones(pool.shape[0], dtype=bool)
    kept_H: list[tuple[int, Polytope]] = []
    kept_R: list[Polytope] = []
    n_proj = 0
    while len(kept_H) < cap and hits.size:
        gain = (hits & left) @ weight
        k = int(np.argmax(gain))
        if gain[k] == 0:
            break
        i, H = cands[k]
        R = aug.proj(H)
        n_proj += 1
        hits[k] = False  # never chosen again
        if R.is_canonical_empty or R.chebyshev()[1] <= MIN_PIECE_RADIUS:
            continue
        # exact bookkeeping: pool states now covered are those in R (not only the hits)
        inside = R.contains_points(pool, MEMBER_TOL)
        witness = left & inside
        if not witness.any():  # R adds no sampled state: covered as far as samples see
            continue
        left &= ~inside
        kept_H.append((i, H))
        kept_R.append(R.minimal())
    lost = reach & left
    is_rest = weight == REST_WEIGHT
    stats = {
        "pairs": float(len(pairs)),
        "candidates": float(len(cands)),
        "pool": float(pool.shape[0]),
        "projections": float(n_proj),
        "kept": float(len(kept_H)),
        "capped_loss": float(lost.sum() / max(1, reach.sum())),
        "capped_loss_rest": float((lost & is_rest).sum() / max(1, (reach & is_rest).sum())),
        "seconds_pre": t_pre,
        "seconds": time.perf_counter() - t0,
        "lps": float(lp_count() - lp0),
    }
    return Level(z, kept_H, PolytopeUnion(kept_R, NXB), stats)


def levels(
    aug: AugmentedSystem,
    XI: InvariantSet,
    n_levels: int,
    cap: int = LEVEL_CAP,
    per_set: int = POOL_PER_SET,
    seed: int = 0,
    time_budget_s: float = np.inf,
    verbose: bool = False,
) -> Levels:
    """X^1..X^N (eqs. 36-38) as kept unions of exact one-step sets; see the module doc.

    Stops early if a level adds nothing (the kept union stopped growing) or when the
    elapsed time exceeds ``time_budget_s`` after a level.
    """
    t0, lp0 = time.perf_counter(), lp_count()
    boxes = cell_boxes(aug)
    out = Levels(aug, XI, [])
    targets = XI.pieces
    for z in range(1, n_levels + 1):
        lev = next_level(aug, boxes, targets, out.union(z - 1), z, cap, per_set, seed)
        if verbose:
            s = lev.stats
            print(
                f"level {z}: kept {len(lev.H)} of {int(s['candidates'])} candidates, "
                f"{s['seconds']:.1f} s, {int(s['lps'])} LPs, loss {s['capped_loss']:.3f}",
                flush=True,
            )
        if not lev.H:
            break
        out.levels.append(lev)
        targets = lev.pieces
        if time.perf_counter() - t0 > time_budget_s:
            break
    out.stats = {"seconds": time.perf_counter() - t0, "lps": float(lp_count() - lp0)}
    return out
