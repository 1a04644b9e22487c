"""Basic Polytope tests: construction, normalisation, Chebyshev ball, boxes, membership,
affine operations, Pontryagin difference and sampling."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from etcgen.geometry import Polytope, intersect_all
from etcgen.geometry.tolerances import EMPTY_RADIUS_TOL

from .helpers import highs_max, random_polytope, same_membership, uniform_box


def unit_box(n: int) -> Polytope:
    return Polytope.from_box(-np.ones(n), np.ones(n))


def simplex(n: int) -> Polytope:
    """{x >= 0, sum x <= 1}."""
    return Polytope(np.vstack([-np.eye(n), np.ones((1, n))]), np.r_[np.zeros(n), 1.0])


# ---------------------------------------------------------------- construction
def test_validation_and_immutability() -> None:
    with pytest.raises(ValueError):
        Polytope(np.ones((2, 2)), np.ones(3))
    with pytest.raises(ValueError):
        Polytope(np.array([[np.nan, 1.0]]), [1.0])
    A = np.eye(2)
    P = Polytope(A, [1.0, 1.0])
    A[0, 0] = 5.0  # the polytope holds its own copy
    assert P.A[0, 0] == 1.0
    with pytest.raises(ValueError):
        P.A[0, 0] = 2.0


@pytest.mark.parametrize("n", [1, 2, 3, 6])
def test_unit_box_chebyshev(n: int) -> None:
    c, r = unit_box(n).chebyshev()
    assert r == pytest.approx(1.0, abs=1e-8)
    np.testing.assert_allclose(c, 0.0, atol=1e-7)


@pytest.mark.parametrize("n", [2, 3, 5])
def test_simplex_chebyshev(n: int) -> None:
    # inradius of the standard simplex: r = 1 / (n + sqrt(n)), centre r * (1, ..., 1)
    r_exact = 1.0 / (n + np.sqrt(n))
    c, r = simplex(n).chebyshev()
    assert r == pytest.approx(r_exact, abs=1e-8)
    np.testing.assert_allclose(c, r_exact, atol=1e-7)


def test_rectangle_chebyshev_radius_and_ball_inside() -> None:
    P = Polytope.from_box([0.0, 0.0], [2.0, 6.0])
    c, r = P.chebyshev()
    assert r == pytest.approx(1.0, abs=1e-8)
    assert c[0] == pytest.approx(1.0, abs=1e-7)
    assert 1.0 - 1e-7 <= c[1] <= 5.0 + 1e-7


def test_random_chebyshev_matches_reference_lp() -> None:
    rng = np.random.default_rng(11)
    for _ in range(15):
        P = random_polytope(rng, 4, 12)
        c, r = P.chebyshev()
        N = P.normalized()
        assert np.all(N.b - N.A @ c >= r - 1e-12)  # the ball really is inside
        M = np.hstack([N.A, np.ones((N.n_rows, 1))])
        _, r_ref = highs_max(np.r_[np.zeros(4), 1.0], M, N.b)
        assert r == pytest.approx(r_ref, abs=1e-7)


def test_empty_polytope() -> None:
    P = Polytope([[1.0, 0.0], [-1.0, 0.0]], [0.0, -1.0])  # x <= 0 and x >= 1
    assert P.is_empty()
    assert not P.is_full_dimensional()
    assert P.chebyshev()[1] == pytest.approx(-0.5, abs=1e-8)
    assert P.minimal().is_canonical_empty
    lo, hi = P.bounding_box()
    assert np.all(lo > hi)
    assert not P.contains_points(np.zeros((3, 2))).any()
    E = Polytope.empty(3)
    assert E.is_empty() and E.is_canonical_empty and E.chebyshev()[1] == -np.inf
    assert not unit_box(2).is_empty()


def test_full_space() -> None:
    F = Polytope.full(3)
    assert not F.is_empty() and F.chebyshev()[1] == np.inf
    lo, hi = F.bounding_box()
    assert np.all(np.isneginf(lo)) and np.all(np.isposinf(hi))
    assert F.contains_points(np.ones((4, 3)) * 1e9).all()


# ---------------------------------------------------------------- normalisation
def test_normalized_merges_scaled_duplicates() -> None:
    # the same halfspace x + y <= 1 at three scales, plus a scaled tighter copy
    A = np.array([[1.0, 1.0], [1e3, 1e3], [1e-4, 1e-4], [-2.0, 0.0], [0.0, -3.0], [5.0, 5.0]])
    b = np.array([1.0, 1e3, 1e-4, 0.0, 0.0, 4.0])  # last row: x + y <= 0.8 (tightest)
    N = Polytope(A, b).normalized()
    assert N.n_rows == 3
    np.testing.assert_allclose(np.linalg.norm(N.A, axis=1), 1.0)
    i = np.flatnonzero(np.all(np.isclose(N.A, np.sqrt(0.5)), axis=1))
    assert i.size == 1
    assert N.b[i[0]] == pytest.approx(0.8 * np.sqrt(0.5))


def test_normalized_mixed_scales_same_set() -> None:
    rng = np.random.default_rng(5)
    A = rng.standard_normal((8, 3))
    scales = np.array([1e-4, 1e3, 1.0, 1e-4, 1e3, 1e2, 1e-3, 1.0])
    P = Polytope(A * scales[:, None], rng.uniform(0.5, 1.0, 8) * scales)
    N = P.normalized()
    assert N.n_rows == 8
    np.testing.assert_allclose(np.linalg.norm(N.A, axis=1), 1.0, rtol=1e-14)
    X = uniform_box(rng, -3 * np.ones(3), 3 * np.ones(3), 20000)
    np.testing.assert_array_equal(P.contains_points(X, tol=0.0), N.contains_points(X, tol=0.0))


def test_normalized_zero_rows() -> None:
    P = Polytope([[1.0, 0.0], [0.0, 0.0], [1e-14, 0.0]], [1.0, 0.5, 0.0])
    assert P.normalized().n_rows == 1  # 0 <= 0.5 and ~0 <= 0 are dropped
    Q = Polytope([[1.0, 0.0], [0.0, 0.0]], [1.0, -0.5])  # 0 <= -0.5: empty
    assert Q.normalized().is_canonical_empty
    assert Q.is_empty()


def test_near_duplicates_kept_when_distinct() -> None:
    theta = 1e-7  # distinct directions must not be merged
    P = Polytope([[1.0, 0.0], [np.cos(theta), np.sin(theta)]], [1.0, 1.0])
    assert P.normalized().n_rows == 2


# ---------------------------------------------------------------- boxes & membership
def test_bounding_box() -> None:
    diamond = Polytope([[1, 1], [1, -1], [-1, 1], [-1, -1]], [1, 1, 1, 1])
    lo, hi = diamond.bounding_box()
    np.testing.assert_allclose(lo, [-1, -1], atol=1e-8)
    np.testing.assert_allclose(hi, [1, 1], atol=1e-8)
    half = Polytope([[1.0, 1.0]], [1.0])
    lo, hi = half.bounding_box()
    assert np.all(np.isneginf(lo)) and np.all(np.isposinf(hi))
    wedge = Polytope([[-1.0, 0.0], [0.0, -1.0], [1.0, -1.0]], [0.0, 0.0, 0.0])
    lo, hi = wedge.bounding_box()  # {0 <= x <= y}
    np.testing.assert_allclose(lo, [0, 0], atol=1e-8)
    assert np.all(np.isposinf(hi))


def test_bounding_box_random_against_samples() -> None:
    rng = np.random.default_rng(2)
    P = random_polytope(rng, 3, 10)
    assert P.cached_bounding_box() is None
    lo, hi = P.bounding_box()
    assert P.cached_bounding_box() is not None
    S = P.sample_hit_and_run(4000, rng)
    assert np.all(lo - 1e-9 <= S) and np.all(hi + 1e-9 >= S)
    assert np.all(S.min(axis=0) - lo < 0.15) and np.all(hi - S.max(axis=0) < 0.15)


def test_contains_points_vectorised() -> None:
    rng = np.random.default_rng(4)
    P = random_polytope(rng, 3, 8)
    X = uniform_box(rng, -2.5 * np.ones(3), 2.5 * np.ones(3), 500)
    vec = P.contains_points(X)
    loop = np.array([np.all(P.A @ x <= P.b + 1e-9 * np.linalg.norm(P.A, axis=1)) for x in X])
    np.testing.assert_array_equal(vec, loop)
    assert P.contains_point(X[np.argmax(vec)]) == bool(vec.max())


# ---------------------------------------------------------------- affine operations
def test_translate_intersect_product() -> None:
    B = unit_box(2)
    T = B.translate([3.0, 0.0])
    assert T.contains_point([3.9, 0.5]) and not T.contains_point([0.0, 0.0])
    assert B.intersect(T).is_empty()
    inter = B.intersect(B.translate([1.0, 1.0]))
    np.testing.assert_allclose(inter.bounding_box()[0], [0, 0], atol=1e-8)
    quad = intersect_all([B, B.translate([1.0, 1.0]), B.translate([1.0, 0.0])])
    np.testing.assert_allclose(quad.bounding_box()[1], [1, 1], atol=1e-8)
    Pr = B.product(simplex(1))
    assert Pr.dim == 3 and Pr.contains_point([0.5, -0.5, 0.5]) and not Pr.contains_point([0, 0, 2])


def test_preimage_definition() -> None:
    rng = np.random.default_rng(9)
    P = random_polytope(rng, 3, 6)
    M = rng.standard_normal((3, 4))
    c = rng.standard_normal(3)
    Q = P.preimage(M, c)
    assert Q.dim == 4
    Y = rng.standard_normal((5000, 4))
    np.testing.assert_array_equal(Q.contains_points(Y, 0.0), P.contains_points(Y @ M.T + c, 0.0))
    with pytest.raises(ValueError):
        P.preimage(np.ones((2, 2)))


def test_shrink_by_box_axis_aligned() -> None:
    S = unit_box(2).shrink_by_box([0.25, 0.5])
    lo, hi = S.bounding_box()
    np.testing.assert_allclose(lo, [-0.75, -0.5], atol=1e-12)
    np.testing.assert_allclose(hi, [0.75, 0.5], atol=1e-12)


def test_shrink_by_box_definition() -> None:
    rng = np.random.default_rng(13)
    P = random_polytope(rng, 3, 10)
    w = np.array([0.05, 0.1, 0.02])
    S = P.shrink_by_box(w)
    corners = np.array(list(itertools.product([-1.0, 1.0], repeat=3))) * w
    X = S.sample_hit_and_run(2000, rng)
    # soundness: x + every corner of the box stays in P
    assert P.contains_points((X[:, None, :] + corners[None]).reshape(-1, 3)).all()
    # tightness: every point near (outside) a facet of S has a corner leaving P
    N = S.normalized()
    for i in range(N.n_rows):
        centre, _ = S.intersect(Polytope(-N.A[i : i + 1], -N.b[i : i + 1])).chebyshev()
        if not S.contains_point(centre, tol=1e-7):
            continue
        out = centre + 1e-6 * N.A[i]
        assert not P.contains_points(out + corners, tol=0.0).all()


# ---------------------------------------------------------------- sampling
def test_hit_and_run_uniform_in_rectangle() -> None:
    rng = np.random.default_rng(21)
    P = Polytope.from_box([0.0, 0.0], [1.0, 3.0])
    S = P.sample_hit_and_run(6000, rng)
    assert S.shape == (6000, 2)
    assert P.contains_points(S).all()
    np.testing.assert_allclose(S.mean(axis=0), [0.5, 1.5], atol=0.05)
    # coordinate quantiles of a uniform distribution
    np.testing.assert_allclose(
        np.quantile(S[:, 1], [0.25, 0.5, 0.75]), [0.75, 1.5, 2.25], atol=0.12
    )


def test_hit_and_run_rejects_bad_sets() -> None:
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError):
        Polytope([[1.0, 0.0]], [0.0]).sample_hit_and_run(10, rng)  # unbounded
    flat = Polytope.from_box([0.0, 0.0], [1.0, 0.0])
    with pytest.raises(ValueError):
        flat.sample_hit_and_run(10, rng)


# ---------------------------------------------------------------- degenerate sets
def test_flat_polytope_detection() -> None:
    # the square [0,1]^2 x {0} in R^3 given by x3 <= 0, -x3 <= 0
    flat = Polytope.from_box([0.0, 0.0, 0.0], [1.0, 1.0, 0.0])
    _, r = flat.chebyshev()
    assert abs(r) < 1e-9
    assert not flat.is_empty()
    assert not flat.is_full_dimensional()
    # a slab thinner than the tolerance is also not full-dimensional ...
    thin = Polytope.from_box([0.0, 0.0], [1.0, 0.5 * EMPTY_RADIUS_TOL])
    assert not thin.is_full_dimensional()
    # ... but one well above it is
    assert Polytope.from_box([0.0, 0.0], [1.0, 1e-5]).is_full_dimensional()
    # two boxes touching along a facet intersect in a flat set
    a = Polytope.from_box([0.0, 0.0], [1.0, 1.0])
    b = Polytope.from_box([1.0, 0.0], [2.0, 1.0])
    assert not a.intersects(b) and not a.intersect(b).is_empty()
    assert a.intersects(b.translate([-0.01, 0.0]))
    # a non axis-aligned flat set: {x + y + z = 1, x, y, z >= 0}
    tri = Polytope(np.vstack([simplex(3).A, -np.ones((1, 3))]), np.r_[simplex(3).b, -1.0])
    assert not tri.is_empty() and not tri.is_full_dimensional()


def test_same_membership_helper_detects_difference() -> None:
    rng = np.random.default_rng(1)
    X = uniform_box(rng, -2 * np.ones(2), 2 * np.ones(2), 2000)
    assert same_membership(unit_box(2), unit_box(2), X)
    assert not same_membership(unit_box(2), unit_box(2).translate([0.1, 0.0]), X)
