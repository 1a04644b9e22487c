"""The control-invariant set X^I (eqs. 26-33): exact certificate and independent sampled checks."""

from __future__ import annotations

import numpy as np

from etcgen.geometry import PolytopeUnion
from etcgen.synthesis.augmented import I_R, I_TH, I_UP, I_W, NXB, AugmentedSystem
from etcgen.synthesis.invariant import (
    InvariantSet,
    candidate_indices,
    certify,
    one_step_sets,
)

N_SAMPLES = 2000
MEMBER_TOL = 1e-6  # slack for sampled membership after one step (internal units)


def sample_xi(xi: InvariantSet, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    per = -(-n // len(xi.pieces))
    X = np.vstack([p.sample_hit_and_run(per, rng) for p in xi.pieces])
    return X[rng.permutation(len(X))[:n]]


def test_invariance_is_certified_exactly(aug: AugmentedSystem, xi: InvariantSet) -> None:
    assert xi.certified
    assert all(p.is_subset_of(aug.T0) for p in xi.pieces)  # X^I ⊆ T^0 ⊆ P
    for i, H in xi.H0[::7]:
        assert H.is_subset_of(aug.dynamics[i].D)


def test_certificate_rejects_a_non_invariant_set(aug: AugmentedSystem) -> None:
    T0 = PolytopeUnion([aug.T0], NXB)
    assert not certify(aug, T0, one_step_sets(aug, candidate_indices(aug), T0))


def test_sampled_successors_stay_in_xi(aug: AugmentedSystem, xi: InvariantSet) -> None:
    """Independent of the certificate: interval lookup, PWAModel.step in SI, constraints."""
    X = sample_xi(xi, N_SAMPLES, seed=3)
    du, used = xi.control(X)
    assert np.all(used >= 0)
    x_si = aug.to_si(X)
    u = x_si[:, I_UP] + du
    nxt_si, _ = aug.model.step_batch(x_si[:, :I_R], u)
    nxt = aug.to_internal(np.column_stack([nxt_si, x_si[:, I_R]]))
    assert xi.contains(nxt, tol=MEMBER_TOL).all()
    p, m = aug.params, aug.params.motor
    i_a = (m.K_ch * u - m.K_v_V_s_per_rad * x_si[:, I_W]) / m.R_a_ohm
    slack = 1e-9
    assert np.all(np.abs(i_a) <= p.design.i_a_max_A + slack)
    assert np.all(np.abs(u) <= p.limits.u_max_V + slack)
    assert np.all(np.abs(du) <= p.limits.du_max_V + slack)
    for Z in (x_si, nxt):
        assert np.all(np.abs(Z[:, I_W]) <= p.design.omega_max_rad_s)
        for k in (I_TH, I_R):
            assert np.all(Z[:, k] >= p.travel.theta_min_deg - slack)
            assert np.all(Z[:, k] <= p.travel.theta_max_deg + slack)
    assert aug.T0.contains_points(nxt, tol=MEMBER_TOL).all()


def test_resting_equilibria_across_the_range(aug: AugmentedSystem, xi: InvariantSet) -> None:
    t = aug.params.travel
    lh = aug.params.spring.theta_LH_deg
    grid = np.r_[np.linspace(t.theta_min_deg, t.theta_max_deg, 46), lh - 0.1, lh, lh + 0.1]
    edge = 0.01  # rest exactly on a mechanical stop is excluded by the equilibrium margin
    X = np.array(
        [
            aug.resting_state(float(np.clip(r, t.theta_min_deg + edge, t.theta_max_deg - edge)), r)
            for r in grid
        ]
    )
    assert xi.contains(X).all()
    lo, hi = xi.pieces.bounding_box()
    np.testing.assert_allclose([lo[I_R], hi[I_R]], [t.theta_min_deg, t.theta_max_deg])


def test_resting_states_off_the_holding_voltage(aug: AugmentedSystem, xi: InvariantSet) -> None:
    """Rest with |m_f| up to 0.9 M_C (voltage off the holding voltage) on both sides of LH."""
    p, m = aug.params, aug.params.motor
    g = m.K_t_Nm_per_A * m.K_ch / m.R_a_ohm
    for theta in (15.0, 19.8, 20.2, 60.0, 100.0):
        hold = (p.spring_torque(theta) + p.load.m_L_Nm) / g
        for frac in (-0.9, 0.9):
            x = aug.resting_state(theta, u_V=hold + frac * p.friction.M_C_Nm / g)
            assert xi.contains(x).all()


def test_certificate_subset_alone_is_enough(aug: AugmentedSystem, xi: InvariantSet) -> None:
    """The H_i^0 listed in the certificate cover X^I by themselves (a smaller online table)."""
    assert 0 < len(xi.certificate) <= len(xi.H0)
    small = [xi.H0[k] for k in xi.certificate]
    assert certify(aug, xi.pieces, small)
    law = InvariantSet(xi.pieces, small, True)
    X = sample_xi(xi, 500, seed=4)
    du, used = law.control(X)
    assert np.all(used >= 0)
    assert xi.contains(aug.step(X, du), tol=MEMBER_TOL).all()


def test_law_keeps_rest_with_zero_du(aug: AugmentedSystem, xi: InvariantSet) -> None:
    """Quiet steady-state voltage: at resting equilibria the online law applies du = 0."""
    X = np.array([aug.resting_state(theta) for theta in (15.0, 19.8, 20.2, 50.0, 100.0)])
    du, used = xi.control(X)
    assert np.all(used >= 0)
    np.testing.assert_array_equal(du, 0.0)
    np.testing.assert_allclose(aug.step(X, du), X, atol=1e-9)
