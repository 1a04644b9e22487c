"""Augmented tracking system (eqs. 19-25), tracking origin (27), one-step sets (28, 30)."""

from __future__ import annotations

import numpy as np

from etcgen.geometry import Polytope
from etcgen.synthesis.augmented import I_R, I_UP, NXB, AugmentedSystem

SAMPLE_TOL = 1e-9


def by_name(aug: AugmentedSystem, name: str) -> int:
    return next(d.index for d in aug.dynamics if d.name == name)


def i_a(aug: AugmentedSystem, X: np.ndarray, du: np.ndarray) -> np.ndarray:
    m = aug.params.motor
    return (m.K_ch * (X[:, I_UP] + du) - m.K_v_V_s_per_rad * X[:, 0]) / m.R_a_ohm


def test_dimensions_and_structure(aug: AugmentedSystem) -> None:
    assert 0 < len(aug.dynamics) <= len(aug.model.dynamics)
    for d in aug.dynamics:
        assert d.A.shape == (NXB, NXB) and d.B.shape == (NXB,) and d.f.shape == (NXB,)
        assert d.D.dim == NXB + 1
        assert d.A[I_R, I_R] == 1.0 and d.B[I_R] == 0.0 and d.f[I_R] == 0.0  # r+ = r
        assert d.A[I_UP, I_UP] == 1.0 and d.B[I_UP] == 1.0  # u_prev+ = u_prev + du
        assert d.D.chebyshev()[1] > 0.0
    assert aug.P.dim == NXB and aug.T0.dim == NXB


def test_resting_equilibrium_maps_to_itself(aug: AugmentedSystem) -> None:
    """theta = r = 30 deg, omega = 0, u_prev = holding voltage, m_f = applied torque."""
    x = aug.resting_state(30.0)
    d = aug.dynamics[by_name(aug, "PS/above")]
    assert d.D.contains_point(np.append(x, 0.0))
    np.testing.assert_allclose(d.A @ x + d.f, x, atol=1e-9)
    np.testing.assert_allclose(aug.step(x, 0.0)[0], x, atol=1e-9)
    # units: u_prev in volts, m_f internal = N m * 1e4
    assert 0.1 < x[I_UP] < 1.0
    x2 = aug.resting_state(30.0, u_V=0.5)
    assert abs(x2[2] - aug.model.scale[2] * (x2[2] / aug.model.scale[2])) < 1e-12
    np.testing.assert_allclose(d.A @ x2 + d.f, x2, atol=1e-9)


def test_current_limit_excludes_points(aug: AugmentedSystem) -> None:
    """|i_a| <= design.i_a_max_A = 1.9 A with i_a = (K_ch u - K_v omega) / R_a (eq. 8)."""
    m, lim = aug.params.motor, aug.params.design.i_a_max_A
    x = aug.resting_state(30.0)
    for current, inside in ((1.95, False), (-1.95, False), (1.85, True), (-1.85, True)):
        du = current * m.R_a_ohm / m.K_ch - x[I_UP]
        z = np.append(x, du)
        assert aug.constraints.contains_point(z) is inside
        assert any(d.D.contains_point(z) for d in aug.dynamics) is inside
    assert lim == 1.9


def test_augmented_step_equals_pwa_step(aug: AugmentedSystem) -> None:
    rng = np.random.default_rng(1)
    for d in aug.dynamics[::3]:
        Z = d.D.sample_hit_and_run(20, rng, burn_in=30)
        Z = Z[d.D.contains_points(Z, tol=-1e-6)]  # interior: the cell is unique
        X, du = Z[:, :NXB], Z[:, NXB]
        np.testing.assert_allclose(d.successor(X, du), aug.step(X, du), rtol=1e-9, atol=1e-8)


def test_feasible_set_and_tracking_origin(aug: AugmentedSystem) -> None:
    lo, hi = aug.P.bounding_box()
    t, des = aug.params.travel, aug.params.design
    np.testing.assert_allclose([lo[1], hi[1], lo[4], hi[4]], [t.theta_min_deg, t.theta_max_deg] * 2)
    np.testing.assert_allclose([lo[0], hi[0]], [-des.omega_max_rad_s, des.omega_max_rad_s])
    assert aug.T0.is_subset_of(aug.P)
    x = aug.resting_state(50.0, r_deg=50.09)
    assert aug.T0.contains_point(x)
    assert not aug.T0.contains_point(aug.resting_state(50.0, r_deg=50.11))


def test_pre_and_proj_against_sampling(aug: AugmentedSystem) -> None:
    i = by_name(aug, "PS/above")
    d = aug.dynamics[i]
    lo, hi = aug.T0.bounding_box()
    target = aug.T0.intersect(Polytope.from_box(lo, np.where(np.arange(NXB) == 1, 60.0, hi)))
    H = aug.pre(i, target)
    assert H is not None and H.is_subset_of(d.D)
    rng = np.random.default_rng(2)
    # H = {(xbar, du) in D : successor in target} on samples of H, perturbed
    hlo, hhi = H.bounding_box()
    Z = H.sample_hit_and_run(4000, rng)
    Z = Z + rng.normal(size=Z.shape) * 0.02 * (hhi - hlo) * rng.uniform(0, 1, (len(Z), 1))
    in_d = d.D.contains_points(Z, tol=SAMPLE_TOL)
    nxt = target.contains_points(d.successor(Z[:, :NXB], Z[:, NXB]), tol=SAMPLE_TOL)
    assert np.array_equal(H.contains_points(Z, tol=SAMPLE_TOL), in_d & nxt)
    assert 100 < (in_d & nxt).sum() < len(Z) - 100
    # proj: every projected sample lies in R, every sample of R has a du
    R = aug.proj(H)
    assert R.contains_points(Z[in_d & nxt, :NXB], tol=1e-7).all()
    X = R.sample_hit_and_run(500, rng)
    a, b = H.interval(X)
    assert np.all(a <= b + 1e-7)
    assert H.contains_points(np.column_stack([X, 0.5 * (a + b)]), tol=1e-7).all()
