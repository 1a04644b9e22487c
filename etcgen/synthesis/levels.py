"""Minimum-time cost-to-go sets X^1..X^N by one-step reachability (paper Sec. IV-B2, IV-C).

eqs. (36)-(37): X^z = ∪_i R_i^z with R_i^z the projection of
H_i^z = {(xbar, du) in Dbar_i : Abar_i xbar + Bbar_i du + fbar_i in X^{z-1}}, X^0 = X^I.

Exact cost-z sets need set differences, whose fragment count explodes. This module keeps,
per level z, a small union of EXACT pieces instead:

1. Pairs (dynamics i, target piece T of level z-1) are pruned without LPs: the interval-
   arithmetic image of the bounding box of Dbar_i under the map must meet T's box.
2. For the surviving pairs H = pre(i, T ⊖ design.target_margin) (one Chebyshev LP each,
   exact polytope in R^6; the margin keeps successors inside T despite rounding in the
   generated code), computed as tasks on an executor (``etcgen.synthesis.tasks``).
3. Ranking (samples only rank, never prove): a pool of states outside the lower levels,
   namely hit-and-run samples of every candidate, resting states with offsets up to
   REST_OFFSET_DEG and states of current-limited accelerate-brake moves from rest (both
   weighted REST_WEIGHT). hits[k, p] is exact inside an outer box of candidate k (bound
   propagation, no LP). Candidates are chosen by a lazy greedy cover of the pool, gain
   divided by (1 + SWITCH_PENALTY x switches) to prefer plans with fewer dynamics switches,
   up to ``cap`` per level, PROJ_BATCH at a time, and while the level's tables fit its share
   of the law's flash budget ``design.law_flash_kib`` (``footprint.LawFootprint``: X^I first,
   then the bytes left in equal shares over the levels still to come).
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

import heapq
import time
from concurrent.futures import Executor
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from etcgen.geometry import Polytope, PolytopeUnion, lp_count, propagate_box
from etcgen.synthesis.augmented import I_UP, NXB, AugmentedSystem
from etcgen.synthesis.footprint import FlashBudgetError, LawFootprint
from etcgen.synthesis.invariant import MIN_PIECE_RADIUS, InvariantSet
from etcgen.synthesis.progress import Progress
from etcgen.synthesis.tasks import chunks, hits_task, pre_task, project_task, run_tasks

Array = NDArray[np.float64]

#: Hit-and-run samples per candidate one-step set that form the ranking pool (not a proof).
POOL_PER_SET = 16
#: The ranking pool is subsampled to at most this many states (ranking cost ~ candidates x pool).
POOL_MAX = 20000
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
REST_SAMPLES = 3000
REST_OFFSET_DEG = 5.0
REST_WEIGHT = 8.0
REST_NEAR_SHARE = 0.3
REST_NEAR_DEG = 3.0
#: Maneuver states added to the ranking pool per level (see ``sample_maneuvers``): states of
#: current-limited accelerate-brake moves from rest, with r where the plate stops.
MANEUVER_SAMPLES = 3000
#: Longest acceleration phase of a sampled maneuver (samples) and the current used (share of
#: the design limit, so that the sampled states are feasible with some room).
MANEUVER_MAX_ACCEL = 5
MANEUVER_CURRENT_SHARE = 0.97


@dataclass
class Level:
    """One cost-to-go level z: H sets (dynamics index, H over (xbar, du)) and projections."""

    z: int
    H: list[tuple[int, Polytope]]
    pieces: PolytopeUnion  # proj H, same order as H
    stats: dict[str, float] = field(default_factory=dict)
    switches: list[int] = field(default_factory=list)  # dynamics switches along each plan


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

#: Pairs per pre() task and candidates per hits task (work-unit sizes for the executor).
PRE_CHUNK = 48
HITS_CHUNK = 256
#: Projections per greedy batch (computed in parallel, then accepted one by one, exactly).
PROJ_BATCH = 16
#: The greedy selection stops when a candidate would add less than this share of the
#: reachable pool weight (its piece would be too small to matter).
MIN_GAIN_SHARE = 2e-4
#: Ranking preference for fewer dynamics switches along the plan (Sec. IV-B, "fewer
#: switches"): a candidate's gain is divided by (1 + SWITCH_PENALTY * switches).
SWITCH_PENALTY = 0.05


@dataclass
class Candidate:
    """A one-step set H of dynamics i into target piece j, with ranking samples."""

    i: int
    j: int
    H: Polytope
    samples: Array
    switches: int


def _candidates(
    aug: AugmentedSystem,
    pairs: list[tuple[int, int]],
    targets: PolytopeUnion,
    target_switches: list[int],
    target_dyn: list[int],
    z: int,
    seed: int,
    executor: Executor | None,
    progress: Progress | None,
) -> list[Candidate]:
    """pre(i, T_j ⊖ margin) for every pair, in parallel chunks, in pair order."""
    tarr = [(T.A, T.b) for T in targets]
    margin = aug.params.design.target_margin
    work = chunks(pairs, PRE_CHUNK)
    args = [
        (aug.params, list(c), tarr, margin, POOL_PER_SET, (seed, z, k)) for k, c in enumerate(work)
    ]
    tick = None if progress is None else progress.stage("one-step sets", len(args), z)
    res = run_tasks(executor, pre_task, args, tick)
    out = []
    for c, r in zip(work, res, strict=True):
        for k, A, b, S in r:
            i, j = c[k]
            sw = target_switches[j] + int(target_dyn[j] >= 0 and target_dyn[j] != i)
            out.append(Candidate(i, j, Polytope(A, b), S, sw))
    return out


def _rank_boxes(cands: list[Candidate], cell_boxes: list[tuple[Array, Array]]) -> Array:
    """Outer boxes (over xbar) of the candidates: their cell's box tightened by bound
    propagation through H's rows (valid: every state of proj H lies in its box)."""
    boxes = np.empty((len(cands), 2, NXB))
    for k, c in enumerate(cands):
        lo, hi = propagate_box(c.H.A, c.H.b, *cell_boxes[c.i])
        boxes[k] = lo[:NXB] - BOX_TOL, hi[:NXB] + BOX_TOL
    return boxes


def _hits(
    cands: list[Candidate],
    cell_boxes: list[tuple[Array, Array]],
    pool: Array,
    executor: Executor | None,
    progress: Progress | None,
    z: int,
) -> NDArray[np.bool_]:
    """hits[k, p]: candidate k controls pool state p (see ``hits_task``)."""
    if not cands or pool.shape[0] == 0:
        return np.zeros((len(cands), pool.shape[0]), dtype=bool)
    boxes = _rank_boxes(cands, cell_boxes)
    idx = chunks(list(range(len(cands))), HITS_CHUNK)
    args = [([(cands[k].H.A, cands[k].H.b) for k in c], boxes[list(c)], pool) for c in idx]
    tick = None if progress is None else progress.stage("ranking", len(args), z)
    return np.vstack(run_tasks(executor, hits_task, args, tick))


def sample_rest(
    aug: AugmentedSystem, n: int, max_offset_deg: float, rng: np.random.Generator
) -> Array:
    """n resting equilibria (internal xbar): omega = 0, |m_app| < M_C held by u_prev, and
    r - theta uniform in +-max_offset_deg (r clipped to the travel). theta is uniform in the
    travel for most states; a share REST_NEAR_SHARE lies within REST_NEAR_DEG of the LH band
    or of a stop, where the spring or the stop changes the dynamics within a small angle."""
    p = aug.params
    g = p.motor.K_t_Nm_per_A * p.motor.K_ch / p.motor.R_a_ohm  # N m per volt (eq. 8)
    lo, hi = p.travel.theta_min_deg, p.travel.theta_max_deg
    t = rng.uniform(lo, hi, n)
    near = rng.random(n) < REST_NEAR_SHARE
    centre = rng.choice([p.spring.theta_LH_deg, lo, hi], n)
    t[near] = np.clip(centre[near] + rng.uniform(-1, 1, near.sum()) * REST_NEAR_DEG, lo, hi)
    load = np.array([p.spring_torque(x) for x in t]) + p.load.m_L_Nm
    m_app = rng.uniform(-1.0, 1.0, n) * p.friction.M_C_Nm
    r = np.clip(t + rng.uniform(-max_offset_deg, max_offset_deg, n), lo, hi)
    X = aug.to_internal(np.column_stack([np.zeros(n), t, m_app, (m_app + load) / g, r]))
    return X[aug.P.contains_points(X)]


def sample_maneuvers(aug: AugmentedSystem, n: int, rng: np.random.Generator) -> Array:
    """States (internal xbar) along time-optimal-like moves from rest: from a resting state the
    voltage drives the current to +-i (eq. 8, u = (R_a i + K_v omega) / K_ch within the voltage
    and du limits) for k1 samples, then to -+i until the plate stops; r is the angle where it
    stops. These are the states a step from rest passes through (ranking only)."""
    p, m = aug.params, aug.params.motor
    i_max = MANEUVER_CURRENT_SHARE * p.design.i_a_max_A
    lo, hi = p.travel.theta_min_deg, p.travel.theta_max_deg
    n_traj = max(1, n // 4)
    th0 = rng.uniform(lo, hi, n_traj)
    X = np.array([aug.resting_state(t) for t in th0])
    x = aug.to_si(X)[:, : NXB - 1]
    s = rng.choice([-1.0, 1.0], n_traj)
    k1 = rng.integers(1, MANEUVER_MAX_ACCEL + 1, n_traj)
    states = []
    moving = np.ones(n_traj, dtype=bool)
    r = x[:, 1].copy()
    k_stop = np.zeros(n_traj, dtype=np.intp)
    for k in range(4 * MANEUVER_MAX_ACCEL):
        i_cmd = np.where(k < k1, s, -s) * i_max
        u = (m.R_a_ohm * i_cmd + m.K_v_V_s_per_rad * x[:, 0]) / m.K_ch
        u = np.clip(u, x[:, 3] - p.limits.du_max_V, x[:, 3] + p.limits.du_max_V)
        u = np.clip(u, -p.limits.u_max_V, p.limits.u_max_V)
        states.append((x.copy(), moving.copy()))
        x, _ = aug.model.step_batch(x, u)
        x[:, 1] = np.clip(x[:, 1], lo, hi)
        stop = moving & (k >= k1) & (s * x[:, 0] <= 0.0)  # stopped after braking
        r[stop], k_stop[stop] = x[stop, 1], k + 1
        moving &= ~stop
        if not moving.any():
            break
    keep = ~moving  # maneuvers that stopped within the horizon
    near = [keep & (k_stop - k <= p.design.levels) for k in range(len(states))]
    rows = [
        np.column_stack([xs[mv & nk], r[mv & nk]])
        for (xs, mv), nk in zip(states, near, strict=True)
    ]
    out = aug.to_internal(np.vstack(rows))
    out = out[aug.P.contains_points(out)]
    if out.shape[0] > n:
        out = out[np.sort(rng.choice(out.shape[0], n, replace=False))]
    return out


def _pool(
    aug: AugmentedSystem, cands: list[Candidate], lower: PolytopeUnion, rng: np.random.Generator
) -> tuple[Array, Array]:
    """Ranking pool (states, weights): candidate samples and resting states, outside lower."""
    S = np.vstack([c.samples for c in cands]) if cands else np.zeros((0, NXB))
    n_free = POOL_MAX - REST_SAMPLES - MANEUVER_SAMPLES
    if S.shape[0] > n_free:
        S = S[np.sort(rng.choice(S.shape[0], n_free, replace=False))]
    rest = np.vstack(
        [
            sample_rest(aug, REST_SAMPLES, REST_OFFSET_DEG, rng),
            sample_maneuvers(aug, MANEUVER_SAMPLES, rng),
        ]
    )
    weight = np.r_[np.ones(S.shape[0]), np.full(rest.shape[0], REST_WEIGHT)]
    pool = np.vstack([S, rest])
    if len(lower) and pool.shape[0]:
        out = ~lower.contains_points(pool, MEMBER_TOL)
        pool, weight = pool[out], weight[out]
    return pool, weight


def _greedy_batch(
    hits: NDArray[np.bool_],
    weight: Array,
    left: NDArray[np.bool_],
    heap: list[tuple[float, int]],
    penalty: Array,
    min_gain: float,
    size: int,
) -> list[int]:
    """Next ``size`` candidates of the lazy greedy cover (gains only shrink, so a refreshed
    top that still beats the next stale bound is the true best). Within a batch the states
    of chosen candidates count as covered by their hits; ties go to the lower index."""
    batch: list[int] = []
    tmp = left.copy()
    while heap and len(batch) < size:
        _, k = heapq.heappop(heap)
        g = float((hits[k] & tmp) @ weight) / penalty[k]
        if heap and g < -heap[0][0] - 1e-12:
            heapq.heappush(heap, (-g, k))
            continue
        if g < min_gain:
            heap.clear()
            break
        batch.append(k)
        tmp &= ~hits[k]
    return batch


def next_level(
    aug: AugmentedSystem,
    boxes: list[tuple[Array, Array]],
    targets: PolytopeUnion,
    target_switches: list[int],
    target_dyn: list[int],
    lower: PolytopeUnion,
    z: int,
    cap: int,
    seed: int = 0,
    executor: Executor | None = None,
    progress: Progress | None = None,
    flash: LawFootprint | None = None,
    flash_share: int | None = None,
) -> Level:
    """Level z from the pieces of level z-1 (``targets``) and all lower pieces (``lower``).
    ``flash``: the law's tables so far, to which the kept H sets are added while the level's
    bytes stay within ``flash_share`` (the greedy order stops at the first that does not fit)."""
    t0, lp0 = time.perf_counter(), lp_count()
    rng = np.random.default_rng((seed, z))
    pairs = reachable_pairs(aug, boxes, targets)
    cands = _candidates(
        aug, pairs, targets, target_switches, target_dyn, z, seed, executor, progress
    )
    t_pre = time.perf_counter() - t0
    pool, weight = _pool(aug, cands, lower, rng)
    hits = _hits(cands, boxes, pool, executor, progress, z)
    reach = hits.any(axis=0) if hits.size else np.zeros(pool.shape[0], dtype=bool)
    penalty = 1.0 + SWITCH_PENALTY * np.array([c.switches for c in cands], dtype=float)
    gain0 = (hits @ weight) / penalty if hits.size else np.zeros(0)
    heap = [(-float(g), k) for k, g in enumerate(gain0) if g > 0]
    heapq.heapify(heap)
    min_gain = MIN_GAIN_SHARE * float(weight[reach].sum())
    left = np.ones(pool.shape[0], dtype=bool)
    kept: list[Candidate] = []
    kept_R: list[Polytope] = []
    n_proj, level_bytes, flash_full, refused = 0, 0, False, 0
    tick = None if progress is None else progress.stage("projections", cap, z)
    while len(kept) < cap and not flash_full:
        batch = _greedy_batch(hits, weight, left, heap, penalty, min_gain, PROJ_BATCH)
        if not batch:
            break
        Rs = run_tasks(executor, project_task, [([(cands[k].H.A, cands[k].H.b)],) for k in batch])
        n_proj += len(batch)
        for k, (((HA, Hb), (A, b)),) in zip(batch, Rs, strict=True):
            R = Polytope(A, b)
            if len(kept) >= cap or R.is_canonical_empty or R.chebyshev()[1] <= MIN_PIECE_RADIUS:
                continue
            # exact bookkeeping: the states now covered are those in R (not only the hits)
            inside = R.contains_points(pool, MEMBER_TOL)
            if not (left & inside).any():  # R adds no sampled state: covered as samples see
                continue
            Hk = Polytope(HA, Hb)
            if flash is not None and flash_share is not None:
                kept_it, need = flash.try_add(Hk, flash_share - level_bytes)
                if not kept_it:
                    flash_full, refused = True, need
                    break
                level_bytes += need
            left &= ~inside
            cands[k].H = Hk
            kept.append(cands[k])
            kept_R.append(R)
            if tick is not None:
                tick(1)
    lost = reach & left
    is_rest = weight == REST_WEIGHT
    stats = {
        "pairs": float(len(pairs)),
        "candidates": float(len(cands)),
        "pool": float(pool.shape[0]),
        "projections": float(n_proj),
        "kept": float(len(kept)),
        "flash_bytes": float(level_bytes),
        "flash_share": float(flash_share if flash_share is not None else 0),
        "flash_full": float(flash_full),
        "flash_need": float(refused),
        "capped_loss": float(lost.sum() / max(1, reach.sum())),
        "capped_loss_rest": float((lost & is_rest).sum() / max(1, (reach & is_rest).sum())),
        "seconds_pre": t_pre,
        "seconds": time.perf_counter() - t0,
        "lps": float(lp_count() - lp0),
    }
    H = [(c.i, c.H) for c in kept]
    return Level(z, H, PolytopeUnion(kept_R, NXB), stats, [c.switches for c in kept])


def levels(
    aug: AugmentedSystem,
    XI: InvariantSet,
    n_levels: int,
    cap: int | None = None,
    seed: int = 0,
    executor: Executor | None = None,
    progress: Progress | None = None,
    time_budget_s: float = np.inf,
) -> Levels:
    """X^1..X^N (eqs. 36-38) as kept unions of exact one-step sets; see the module doc.

    ``cap``: regions kept per level (default ``design.level_cap``). Stops early if a level
    adds nothing or when the elapsed time exceeds ``time_budget_s`` after a level. The
    result does not depend on ``executor`` (tasks are deterministic and kept in order).
    """
    cap = aug.params.design.level_cap if cap is None else cap
    t0, lp0 = time.perf_counter(), lp_count()
    boxes = cell_boxes(aug)
    out = Levels(aug, XI, [])
    targets = XI.pieces
    sw, dyn = [0] * len(targets), [-1] * len(targets)
    flash = invariant_footprint(aug, XI)
    xi_bytes = flash.bytes
    for z in range(1, n_levels + 1):
        lower = out.union(z - 1)
        share = flash.left // (n_levels - z + 1)  # equal shares, the unused carried upward
        lev = next_level(
            aug, boxes, targets, sw, dyn, lower, z, cap, seed, executor, progress, flash, share
        )
        if progress is not None:
            progress.level_done(z, lev.stats)
        if z == 1 and not lev.H and lev.stats["flash_full"]:
            raise FlashBudgetError(
                f"design.law_flash_kib = {aug.params.design.law_flash_kib} KiB "
                f"({flash.budget} bytes) holds X^I ({xi_bytes} bytes) but no region of level 1: "
                f"its first region needs {xi_bytes + lev.stats['flash_need']:.0f} bytes in all"
            )
        if not lev.H:
            break
        out.levels.append(lev)
        targets, sw, dyn = lev.pieces, lev.switches, [i for i, _ in lev.H]
        if time.perf_counter() - t0 > time_budget_s:
            break
    out.stats = {
        "seconds": time.perf_counter() - t0,
        "lps": float(lp_count() - lp0),
        "flash_budget_bytes": float(flash.budget),
        "flash_xi_bytes": float(xi_bytes),
        "flash_bytes": float(flash.bytes),
    }
    return out


def invariant_footprint(aug: AugmentedSystem, XI: InvariantSet) -> LawFootprint:
    """The law's tables of X^I alone (its pieces and the level-0 H sets the artifact keeps),
    against the budget ``design.law_flash_kib``; a budget they exceed is an error."""
    kib = aug.params.design.law_flash_kib
    flash = LawFootprint(kib * 1024)
    for piece in XI.pieces:
        flash.add(piece, xi=True)
    for k in XI.certificate:
        flash.add(XI.H0[k][1].minimal())
    if flash.left < 0:
        raise FlashBudgetError(
            f"design.law_flash_kib = {kib} KiB ({flash.budget} bytes) cannot hold X^I: its "
            f"pieces and level-0 sets alone need {flash.bytes} bytes; allowed: at least "
            f"{-(-flash.bytes // 1024)} KiB and room for level 1"
        )
    return flash
