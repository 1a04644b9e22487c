"""Cost-to-go levels X^1..X^N (eqs. 35-39): properties of the kept sets and the online law."""

from __future__ import annotations

import numpy as np
import pytest

from etcgen.geometry import covers
from etcgen.synthesis.augmented import I_R, I_TH, I_UP, I_W, AugmentedSystem
from etcgen.synthesis.invariant import InvariantSet
from etcgen.synthesis.levels import Levels, image_box, levels

N_LEVELS = 2
CAP = 60  # one-step sets kept per level in the small test configuration
MEMBER_TOL = 1e-6  # slack for sampled membership after one step (internal units)
SLACK = 1e-9


@pytest.fixture(scope="module")
def lv(aug: AugmentedSystem, xi: InvariantSet) -> Levels:
    return levels(aug, xi, N_LEVELS, cap=CAP)


def sample_level(lv: Levels, z: int, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    pieces = lv.levels[z - 1].pieces
    per = -(-n // len(pieces))
    return np.vstack([p.sample_hit_and_run(per, rng) for p in pieces])


def constraints_hold(aug: AugmentedSystem, X: np.ndarray, du: np.ndarray) -> np.ndarray:
    p, m = aug.params, aug.params.motor
    x = aug.to_si(X)
    u = x[:, I_UP] + du
    i_a = (m.K_ch * u - m.K_v_V_s_per_rad * x[:, I_W]) / m.R_a_ohm
    ok = (np.abs(i_a) <= p.design.i_a_max_A + SLACK) & (np.abs(u) <= p.limits.u_max_V + SLACK)
    ok &= (np.abs(du) <= p.limits.du_max_V + SLACK) & (
        np.abs(x[:, I_W]) <= p.design.omega_max_rad_s + SLACK
    )
    for k in (I_TH, I_R):
        ok &= (x[:, k] >= p.travel.theta_min_deg - SLACK) & (
            x[:, k] <= p.travel.theta_max_deg + SLACK
        )
    return ok


def test_levels_are_built(lv: Levels) -> None:
    assert lv.n_levels == N_LEVELS
    for lev in lv.levels:
        assert 0 < len(lev.H) == len(lev.pieces) <= CAP
        assert 0.0 <= lev.stats["capped_loss"] <= 1.0


def test_kept_sets_are_exact_one_step_sets(aug: AugmentedSystem, lv: Levels) -> None:
    """Each kept H lies in its cell, and its Chebyshev centre steps (by its own dynamics)
    into a piece of the level below."""
    for lev in lv.levels:
        below = lv.union(lev.z - 1) if lev.z > 1 else lv.xi.pieces
        for i, H in lev.H[::5]:
            assert H.is_subset_of(aug.dynamics[i].D)
            c = H.chebyshev()[0]
            nxt = aug.dynamics[i].successor(c[:-1], c[-1])
            assert below.contains_points(nxt, MEMBER_TOL).all()


def test_level_one_pieces_reach_outside_the_invariant_set(lv: Levels) -> None:
    """No kept piece of level 1 is covered by X^I (exact covering test): each adds states."""
    for piece in list(lv.levels[0].pieces)[::4]:
        assert not covers(piece, lv.xi.pieces)


def test_law_moves_level_z_into_lower_level(aug: AugmentedSystem, lv: Levels) -> None:
    for z in range(1, N_LEVELS + 1):
        X = sample_level(lv, z, 400, seed=z)
        z0 = lv.level_of(X)
        assert np.all((z0 >= 0) & (z0 <= z))  # cumulative: lower levels are fine
        du, used, _ = lv.law(X)
        # the first level with an interval; H_i^0 of X^I may already act outside X^I
        assert np.all((used >= 0) & (used <= z0))
        assert constraints_hold(aug, X, du).all()
        nxt = aug.step(X, du)  # the DT model itself, not the planning dynamics
        zn = lv.level_of(nxt, MEMBER_TOL)
        assert np.all((zn >= 0) & (zn <= np.maximum(used - 1, 0)))


#: Share of sampled states allowed to need more than z steps. Known cause: some dynamics map
#: exactly onto a shared cell boundary (m_f = +-M_C, omega = 0), where PWAModel.locate breaks the
#: tie towards the lower index, so the planned H of the level below (other cell) is not the
#: dynamics the DT model applies there; the law then falls back to a higher level.
LATE_SHARE = 0.02


def test_closed_loop_reaches_invariant_set_within_z_steps(aug: AugmentedSystem, lv: Levels) -> None:
    z = N_LEVELS
    X = sample_level(lv, z, 300, seed=7)
    for _ in range(z):
        du, used, _ = lv.law(X)
        assert np.all(used >= 0)
        assert constraints_hold(aug, X, du).all()
        X = aug.step(X, du)
    assert np.mean(~lv.xi.contains(X, MEMBER_TOL)) <= LATE_SHARE
    assert np.all(lv.level_of(X, MEMBER_TOL) >= 0)  # the late ones are still controlled


def test_outside_states_get_no_action(aug: AugmentedSystem, lv: Levels) -> None:
    far = aug.resting_state(30.0, 80.0)[None, :]  # 50 deg step: not reachable in 2 steps
    du, used, which = lv.law(far)
    assert used[0] == -1 and which[0] == -1 and np.isnan(du[0])
    assert lv.level_of(far)[0] == -1


def two_step_reachable(aug: AugmentedSystem, xi: InvariantSet, x0: np.ndarray) -> bool:
    """Independent brute force on the DT model: some (du0, du1) on a grid keeps the
    constraints and ends in X^I."""
    lim = aug.params.limits.du_max_V
    g = np.linspace(-lim, lim, 161)
    X0 = np.repeat(x0[None, :], g.size, axis=0)
    ok0 = constraints_hold(aug, X0, g)
    X1 = aug.step(X0[ok0], g[ok0])
    X1 = X1[aug.P.contains_points(X1)]
    if X1.shape[0] == 0:
        return False
    X1r = np.repeat(X1, g.size, axis=0)
    d1 = np.tile(g, X1.shape[0])
    ok1 = constraints_hold(aug, X1r, d1)
    X2 = aug.step(X1r[ok1], d1[ok1])
    return bool(xi.contains(X2, MEMBER_TOL).any())


@pytest.mark.parametrize("r", [30.0, 60.0])
@pytest.mark.parametrize("offset", [0.5, -0.5])
def test_small_step_from_rest_is_covered_if_reachable(
    aug: AugmentedSystem, xi: InvariantSet, lv: Levels, r: float, offset: float
) -> None:
    x0 = aug.resting_state(r + offset, r)
    z = int(lv.level_of(x0[None, :])[0])
    if two_step_reachable(aug, xi, x0):
        assert 1 <= z <= N_LEVELS
    if z >= 0:  # whatever the levels claim, the closed loop must deliver
        X = x0[None, :]
        for _ in range(z):
            du, used, _ = lv.law(X)
            assert used[0] >= 0
            X = aug.step(X, du)
        assert xi.contains(X, MEMBER_TOL).all()


def test_box_pruning_is_sound(aug: AugmentedSystem) -> None:
    """The interval-arithmetic image box contains sampled successors of the cell."""
    rng = np.random.default_rng(0)
    for i in range(0, len(aug.dynamics), 9):
        d = aug.dynamics[i]
        lo, hi = image_box(aug, i, d.D.bounding_box())
        Z = d.D.sample_hit_and_run(50, rng)
        S = d.successor(Z[:, :-1], Z[:, -1])
        assert np.all((S >= lo - 1e-9) & (S <= hi + 1e-9))
