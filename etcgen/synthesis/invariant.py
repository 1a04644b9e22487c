"""Control-invariant set X^I inside the tracking origin T^0 (paper Sec. IV-B1, eqs. 26-33).

Iterating eq. (29) literally, T^{q+1} = T^q ∩ (∪_i R_i^{0,q}), multiplies the number of
polytopes about tenfold per step at constant volume. This module builds X^I from the inside
instead and certifies it exactly:

1. Seeds (rest held by a fixed law). For each presliding dynamics that keeps its spring
   segment (``PS/below``, ``PS/band``, ``PS/above``) and each seed law (du = 0, and the
   torque-balance law du = gain (u* - u_prev) that drives the applied torque onto the
   friction torque) the closed loop is affine with a continuum of equilibria (eigenvalue 1
   along r, the conserved presliding strain m_f - K_f theta and, for du = 0, u_prev). Its
   maximal positively invariant set inside T^0 ∩ cell is computed by the Gilbert-Tan
   recursion (the constraint rows pulled back k times, until the next pull-back is
   redundant), made finitely determined by requiring the limit equilibrium to lie in the
   constraint set shrunk by ``EQUILIBRIUM_MARGIN``. Each seed is one polytope.
2. Growth (``growth_steps``): X_{k+1} = X_k ∪ (T^0 ∩ proj H_i(X_k^j)) for a few one-step
   sets (eq. 28). The union of a control-invariant set and states of T^0 that one step
   takes into it is again control invariant, so growth keeps invariance. Only the
   ``max_new`` one-step sets that control the most sampled states of T^0 \\ X_k are
   projected (sampling only ranks; every piece is exact), and pieces covered by the others
   are removed, which keeps the union small (default model: tens of pieces, not thousands).
   If the certificate (3.) fails, growth is redone into targets shrunk by a small margin
   (``GROWTH_TARGET_MARGINS``), which the representation tolerances cannot undo.
3. H_i^0 (eq. 31) = {(i, H_i(X^j))} for the candidate dynamics (cells meeting T^0) and the
   pieces X^j, and the certificate X^I ⊆ ∪ proj H_i^0 (eqs. 30, 33) by exact LP-based
   covering (:func:`etcgen.geometry.covers`), never by sampling. Successors are required in
   X^I ⊆ T^0 ⊆ P, so the state constraints hold along closed-loop trajectories (eq. 35).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from etcgen.geometry import (
    Polytope,
    PolytopeUnion,
    covers,
    lp_count,
    merge_convex_pairs,
    remove_covered,
)
from etcgen.geometry.tolerances import REDUNDANCY_TOL
from etcgen.model.ct import spring_line
from etcgen.synthesis.augmented import I_R, NXB, AugmentedSystem

Array = NDArray[np.float64]
Feedback = tuple[Array, float]  # du = K . xbar + k

#: Friction cell and spring variants whose du = 0 map can hold the plate at rest (seeds).
SEED_CELL = "PS"
SEED_VARIANT = ""
#: The limit equilibrium of a seed must satisfy every (normalised) constraint row with this
#: slack (internal distance units: deg, rad/s, V, scaled N m). It makes the Gilbert-Tan
#: recursion finitely determined; it costs equilibria within this distance of a boundary.
EQUILIBRIUM_MARGIN = 1e-4
#: A constraint row whose coefficients the du = 0 map changes by at most this is invariant.
INVARIANT_ROW_TOL = 1e-12
#: Steps of the du = 0 map used to compute its limit (the presliding poles are ~0.5 per step,
#: so 0.5^400 is far below double precision).
EQUILIBRIUM_STEPS = 400
#: Upper bound on Gilbert-Tan pull-backs before a seed is given up.
MAX_PULLBACKS = 200
#: Gains of the torque-balance seed laws du = gain (u* - u_prev) (see ``torque_balance``).
SEED_GAINS: tuple[float, ...] = (1.0,)
#: Samples per piece that choose the H_i^0 tried first in the certificate (not a proof).
CERTIFY_SAMPLES = 64
CERTIFY_SEED = 11
#: Projections tried one by one for plain containment before ``covers`` on the union.
CERTIFY_SINGLE = 3
#: Sampled states of T^0 that rank the one-step sets of a growth step (not a proof).
GROWTH_SAMPLES = 4000
#: Growth steps of ``invariant_set`` by default.
GROWTH_STEPS = 3
#: At most this many pieces are added per growth step.
GROWTH_MAX_NEW = 12
#: The online law applies du = 0 only where 0 lies this fraction of the interval's width
#: inside it; ZERO_BONUS ranks such intervals before all others (volts, larger than any width).
CONTROL_MARGIN_FRACTION = 0.25
ZERO_BONUS = 1e3
#: Pieces with a Chebyshev radius at or below this are dropped from unions (internal units).
MIN_PIECE_RADIUS = 1e-5
#: Growth margins tried in turn until the certificate holds (internal distance units): growth
#: steers into the pieces of X shrunk by the margin (every normalised row that involves more
#: than r), so that a grown state keeps a successor that deep inside its target. With 0 a
#: grown piece can reach states that need du at its limit and land on the target's boundary,
#: where the redundancy and projection tolerances (1e-7 per row) and ``remove_covered`` (up to
#: slivers) leave uncovered slivers of ~1e-6 and the exact certificate fails; 0 comes first
#: because it gives the largest X^I.
GROWTH_TARGET_MARGINS: tuple[float, ...] = (0.0, 1e-4)


@dataclass
class InvariantSet:
    """X^I as a union of polytopes in R^5 and the one-step sets H_i^0 for online use."""

    pieces: PolytopeUnion  # X^I (eq. 33), internal xbar
    H0: list[tuple[int, Polytope]]  # (augmented dynamics index, H_i^0 piece over (xbar, du))
    certified: bool  # X^I ⊆ ∪ proj H_i^0, by exact covering
    stats: dict[str, float] = field(default_factory=dict)
    certificate: list[int] = field(default_factory=list)  # H0 indices that cover X^I alone

    def contains(self, X: Array, tol: float = 1e-7) -> NDArray[np.bool_]:
        """Membership of rows of X (internal xbar) in X^I."""
        return self.pieces.contains_points(X, tol)

    def control(self, X: Array) -> tuple[Array, NDArray[np.intp]]:
        """Online law of Remark 1 for rows of X: du from the H_i^0 intervals [a, b] containing
        them, and the index into ``H0`` used (-1 and nan where no interval is non-empty).

        du = 0 (quiet voltage at rest) where some interval holds 0 with the margin
        CONTROL_MARGIN_FRACTION of its width on both sides; elsewhere the midpoint of the
        widest interval (the most robust choice against model error).
        """
        X2 = np.atleast_2d(X)
        du = np.full(X2.shape[0], np.nan)
        used = np.full(X2.shape[0], -1, dtype=np.intp)
        score = np.full(X2.shape[0], -np.inf)
        for k, (_, H) in enumerate(self.H0):
            lo, hi = H.interval(X2)
            ok = lo <= hi  # the bounds are finite here: H is bounded
            lo, hi = np.where(ok, lo, 0.0), np.where(ok, hi, 0.0)
            q = CONTROL_MARGIN_FRACTION * (hi - lo)
            zero_ok = ok & (lo + q <= 0.0) & (0.0 <= hi - q)
            s = np.where(ok, hi - lo, -np.inf) + np.where(zero_ok, ZERO_BONUS, 0.0)
            better = ok & (s > score)
            du[better] = np.where(zero_ok, 0.0, 0.5 * (lo + hi))[better]
            score[better] = s[better]
            used[better] = k
        return du, used


# ---- seeds: rest held with du = 0 ------------------------------------------------------------


def _limit_map(A: Array, f: Array) -> tuple[Array, Array]:
    """(Pi, g) with A^N x + sum_{j<N} A^j f = Pi x + g for N = EQUILIBRIUM_STEPS: the limit
    equilibrium of x+ = A x + f (the spectral projector on the eigenvalue 1)."""
    Pi, g = np.eye(A.shape[0]), np.zeros(A.shape[0])
    for _ in range(EQUILIBRIUM_STEPS):
        Pi, g = A @ Pi, A @ g + f
    return Pi, g


def _kept_rows(X: Polytope, A: Array, f: Array) -> NDArray[np.bool_]:
    """Rows a x <= b that the map x+ = A x + f leaves unchanged (a A = a, a f = 0), such as the
    bounds on r and u_prev: they hold along every trajectory and need no margin."""
    drift = np.abs(X.A @ A - X.A).max(axis=1) + np.abs(X.A @ f)
    return drift <= INVARIANT_ROW_TOL


def _redundant_rows(O: Polytope, A: Array, b: Array) -> bool:
    """Whether every row A x <= b holds on O (one LP per row not decided by O's box)."""
    return O.is_subset_of(Polytope(A, b), tol=REDUNDANCY_TOL)


def seed_for(aug: AugmentedSystem, i: int, law: Feedback | None = None) -> Polytope | None:
    """Maximal invariant set of dynamics i under du = K xbar + k (default du = 0) in
    T^0 ∩ cell whose limit equilibrium lies in that set shrunk by EQUILIBRIUM_MARGIN
    (Gilbert-Tan recursion; eq. 26 with a fixed law)."""
    d = aug.dynamics[i]
    K, k = law if law is not None else (np.zeros(NXB), 0.0)
    A, f = d.A + np.outer(d.B, K), d.f + d.B * k  # closed loop
    cell = Polytope(d.D.A[:, :NXB] + np.outer(d.D.A[:, NXB], K), d.D.b - d.D.A[:, NXB] * k)
    X = aug.T0.intersect(cell).minimal()
    if X.is_canonical_empty or X.chebyshev()[1] <= MIN_PIECE_RADIUS:
        return None
    Pi, g = _limit_map(A, f)
    Xn = X.normalized()
    margin = np.where(_kept_rows(Xn, A, f), 0.0, EQUILIBRIUM_MARGIN)
    eq = Polytope(Xn.A, Xn.b - margin).preimage(Pi, g)  # limit equilibrium in X shrunk
    O = X.intersect(eq).minimal()
    if O.is_canonical_empty or O.chebyshev()[1] <= MIN_PIECE_RADIUS:
        return None
    Ak, sk = np.eye(NXB), np.zeros(NXB)
    for _ in range(MAX_PULLBACKS):
        Ak, sk = A @ Ak, A @ sk + f  # x_k = A^k x + s_k
        rows = X.preimage(Ak, sk)
        if _redundant_rows(O, rows.A, rows.b):
            return O
        O = O.intersect(rows).minimal()
        if O.is_canonical_empty or O.chebyshev()[1] <= MIN_PIECE_RADIUS:
            return None
    return None


def torque_balance(aug: AugmentedSystem, i: int, gain: float) -> Feedback:
    """du = gain (u* - u_prev), u* the voltage whose steady current makes the applied torque
    equal to the friction torque m_f (eqs. 3, 8) with the spring line of dynamics i."""
    p, m = aug.params, aug.params.motor
    seg = aug.model.dynamics[aug.dynamics[i].model_index].segment
    k_s, m0 = spring_line(p, seg)
    g = m.K_t_Nm_per_A / m.R_a_ohm
    K = np.array([g * m.K_v_V_s_per_rad, k_s, 1.0 / aug.model.scale[2], 0.0, 0.0]) / (g * m.K_ch)
    K[3] = -1.0
    return gain * K, gain * (m0 + p.load.m_L_Nm) / (g * m.K_ch)


def seeds(aug: AugmentedSystem, gains: tuple[float, ...] = SEED_GAINS) -> list[Polytope]:
    """Seed pieces: du = 0 and torque-balance laws on every resting dynamics."""
    out = []
    for i in seed_indices(aug):
        laws = [None] + [torque_balance(aug, i, gn) for gn in gains]
        out += [s for law in laws if (s := seed_for(aug, i, law)) is not None]
    return out


def seed_indices(aug: AugmentedSystem) -> list[int]:
    """Augmented dynamics that can hold the plate at rest in their own spring segment."""
    model = aug.model
    return [
        d.index
        for d in aug.dynamics
        if model.dynamics[d.model_index].friction_cell == SEED_CELL
        and model.dynamics[d.model_index].variant == SEED_VARIANT
    ]


# ---- growth and certificate ------------------------------------------------------------------


def candidate_indices(aug: AugmentedSystem) -> list[int]:
    """Augmented dynamics whose cell meets T^0 × R in a ball (one Chebyshev LP each)."""
    T0x = Polytope(np.column_stack([aug.T0.A, np.zeros(aug.T0.n_rows)]), aug.T0.b)
    return [d.index for d in aug.dynamics if d.D.intersect(T0x).chebyshev()[1] > MIN_PIECE_RADIUS]


def one_step_sets(
    aug: AugmentedSystem, indices: list[int], target: PolytopeUnion
) -> list[tuple[int, Polytope]]:
    """H_i(X^j) (eq. 28) for every candidate i and target piece j that is not empty."""
    out = []
    for i in indices:
        for piece in target:
            H = aug.pre(i, piece)
            if H is not None:
                out.append((i, H))
    return out


def shrunk(piece: Polytope, margin: float) -> Polytope:
    """``piece`` with every normalised row that involves more than r moved inward by
    ``margin`` (r+ = r for every dynamics, so its bounds need no margin)."""
    P = piece.normalized()
    only_r = np.abs(np.delete(P.A, I_R, axis=1)).max(axis=1) == 0.0
    return Polytope(P.A, P.b - np.where(only_r, 0.0, margin))


def grow(
    aug: AugmentedSystem,
    indices: list[int],
    X: PolytopeUnion,
    max_new: int,
    seed: int = 0,
    margin: float = 0.0,
) -> PolytopeUnion:
    """X ∪ (T^0 ∩ proj H_i(X^j ⊖ margin)) for at most ``max_new`` one-step sets (eq. 28),
    the targets X^j shrunk by ``margin`` (see GROWTH_TARGET_MARGINS).

    Any such union is again control invariant. The H_i are chosen greedily by how many
    sampled states of T^0 \\ X they control into X (samples only rank; the pieces are exact),
    which keeps the union small; pieces covered by the others are then removed.
    """
    rng = np.random.default_rng(seed)
    pts = sample_tracking_origin(aug, GROWTH_SAMPLES, rng)
    pts = pts[~X.contains_points(pts)]
    if margin > 0.0:
        X_in = PolytopeUnion([q for q in (shrunk(x, margin) for x in X) if not q.is_empty()], NXB)
    else:
        X_in = X
    H = one_step_sets(aug, indices, X_in)
    hits = np.array([np.less_equal(*h.interval(pts)) for _, h in H]).reshape(len(H), -1)
    new: list[Polytope] = []
    left = np.ones(pts.shape[0], dtype=bool)
    while len(new) < max_new and hits.size:
        k = int(np.argmax((hits & left).sum(axis=1)))
        if not (hits[k] & left).any():
            break
        piece = aug.T0.intersect(aug.proj(H[k][1])).minimal()
        left &= ~hits[k]
        if not piece.is_canonical_empty and piece.chebyshev()[1] > MIN_PIECE_RADIUS:
            new.append(piece)
    return remove_covered(list(X) + new, MIN_PIECE_RADIUS)


def certify(aug: AugmentedSystem, X: PolytopeUnion, H0: list[tuple[int, Polytope]]) -> bool:
    """Exact control invariance: every piece of X^I ⊆ ∪ proj H_i^0 (eqs. 30, 33), LP-based."""
    return certificate(aug, X, H0) is not None


def certificate(
    aug: AugmentedSystem, X: PolytopeUnion, H0: list[tuple[int, Polytope]]
) -> list[int] | None:
    """Indices of H_i^0 whose projections cover X^I (exactly, by LPs), or None if they do not.

    Projections are expensive (Fourier-Motzkin plus redundancy LPs), so each piece is first
    tested for containment in one projection (LP per row, the cheapest exact case), then
    covered by the projections of the H_i^0 that samples of the piece use (samples only
    choose the members; the proof is always LP-based), then by all of them.
    """
    projected: dict[int, Polytope] = {}

    def members(ks: list[int]) -> list[Polytope]:
        for k in ks:
            if k not in projected:
                projected[k] = aug.proj(H0[k][1])
        return [projected[k] for k in ks]

    rng = np.random.default_rng(CERTIFY_SEED)
    needed: set[int] = set()
    for piece in X:
        pts = np.vstack([piece.chebyshev()[0], piece.sample_hit_and_run(CERTIFY_SAMPLES, rng)])
        hits = [int(np.sum(np.less_equal(*H.interval(pts)))) for _, H in H0]
        used = sorted((k for k in range(len(H0)) if hits[k] > 0), key=lambda k: -hits[k])
        single = [k for k in used[:CERTIFY_SINGLE] if piece.is_subset_of(members([k])[0])]
        if single:  # one projection contains the piece (the LP containment of covers)
            needed.add(single[0])
        elif covers(piece, members(used)):
            needed.update(used)
        elif covers(piece, members(list(range(len(H0))))):
            needed.update(range(len(H0)))
        else:
            return None
    return sorted(needed)


def invariant_set(
    aug: AugmentedSystem,
    growth_steps: int = GROWTH_STEPS,
    gains: tuple[float, ...] = SEED_GAINS,
    max_new: int = GROWTH_MAX_NEW,
    merge: bool = True,
    margins: tuple[float, ...] = GROWTH_TARGET_MARGINS,
) -> InvariantSet:
    """X^I ⊆ T^0 with its H_i^0 and an exact invariance certificate (eqs. 26-33): grown with
    each of ``margins`` in turn until the certificate holds (the last attempt is returned
    uncertified if none does)."""
    t0, lp0 = time.perf_counter(), lp_count()
    seed_pieces = seeds(aug, gains)
    cand = candidate_indices(aug)
    attempts = 0
    for margin in margins:
        attempts += 1
        X = remove_covered(seed_pieces, MIN_PIECE_RADIUS)
        sizes = {}
        for step in range(growth_steps):
            X = grow(aug, cand, X, max_new, seed=step, margin=margin)
            sizes[f"pieces_after_growth_{step + 1}"] = float(len(X))
        if merge:
            X = merge_convex_pairs(X, MIN_PIECE_RADIUS)  # envelopes of pairs with convex union
        H0 = one_step_sets(aug, cand, X)
        used = certificate(aug, X, H0)
        if used is not None:
            break
    stats = {
        "seconds": time.perf_counter() - t0,
        "lps": float(lp_count() - lp0),
        "pieces": float(len(X)),
        "H0": float(len(H0)),
        "seeds": float(len(seed_pieces)),
        "candidates": float(len(cand)),
        "growth_attempts": float(attempts),
        "growth_target_margin": margin,
        **sizes,
    }
    stats["H0_certificate"] = float(len(used or []))
    return InvariantSet(X, H0, used is not None, stats, used or [])


# ---- sampled figures for reports (never used as a proof) ----------------------------------------


def sample_tracking_origin(aug: AugmentedSystem, n: int, rng: np.random.Generator) -> Array:
    """n uniform samples of T^0 (eq. 27): (theta, r - theta) uniform, r outside rejected."""
    lo, hi = aug.T0.bounding_box()
    err = aug.params.design.tracking_error_deg
    out: list[Array] = []
    while sum(len(o) for o in out) < n:
        X = rng.uniform(lo, hi, size=(2 * n, NXB))
        X[:, 4] = X[:, 1] + rng.uniform(-err, err, size=2 * n)
        out.append(X[aug.T0.contains_points(X)])
    return np.vstack(out)[:n]


def sample_resting(aug: AugmentedSystem, n: int, rng: np.random.Generator) -> Array:
    """n resting equilibria in T^0: omega = 0, |m_f| = |m_app| < M_C, u_prev = u."""
    p = aug.params
    g = p.motor.K_t_Nm_per_A * p.motor.K_ch / p.motor.R_a_ohm  # N m per volt (eq. 8)
    M = p.friction.M_C_Nm
    t = rng.uniform(p.travel.theta_min_deg, p.travel.theta_max_deg, n)
    load = np.array([p.spring_torque(x) for x in t]) + p.load.m_L_Nm
    m_app = rng.uniform(-M, M, n)
    e = rng.uniform(-1.0, 1.0, n) * p.design.tracking_error_deg
    r = np.clip(t + e, p.travel.theta_min_deg, p.travel.theta_max_deg)
    X_si = np.column_stack([np.zeros(n), t, m_app, (m_app + load) / g, r])
    return aug.to_internal(X_si)


def coverage(
    aug: AugmentedSystem, X: InvariantSet, n: int = 20000, seed: int = 0
) -> dict[str, float]:
    """Sampled fractions of T^0 and of its resting equilibria that lie in X^I."""
    rng = np.random.default_rng(seed)
    return {
        "T0": float(X.contains(sample_tracking_origin(aug, n, rng)).mean()),
        "resting": float(X.contains(sample_resting(aug, n, rng)).mean()),
    }
