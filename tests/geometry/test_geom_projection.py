"""Fourier-Motzkin projection and interval queries."""

from __future__ import annotations

import numpy as np
import pytest

from etcgen.geometry import LPStatus, Polytope, solve_lp

from .helpers import random_polytope, same_membership, uniform_box


def _has_lifting(P: Polytope, x: np.ndarray, k: int) -> bool:
    """Independent check: is there a value of coordinate k with the point in P?"""
    lo = np.insert(x, k, -np.inf)
    hi = np.insert(x, k, np.inf)
    res = solve_lp(np.zeros(P.dim), P.A, P.b, bounds=(lo, hi))
    return res.status is LPStatus.OPTIMAL


def _canonical(P: Polytope) -> set[tuple[float, ...]]:
    M = P.minimal()
    return {tuple(np.round(np.r_[a, b], 9) + 0.0) for a, b in zip(M.A, M.b, strict=True)}


def test_simplex_projection_by_hand() -> None:
    # {x, y, z >= 0, x + y + z <= 1} projected along z is the triangle {x, y >= 0, x + y <= 1}
    S = Polytope(np.vstack([-np.eye(3), np.ones((1, 3))]), np.r_[0.0, 0.0, 0.0, 1.0])
    T = Polytope(np.vstack([-np.eye(2), np.ones((1, 2))]), np.r_[0.0, 0.0, 1.0])
    assert _canonical(S.eliminate_last()) == _canonical(T)
    # along x instead: the triangle in (y, z)
    assert _canonical(S.project_out(0)) == _canonical(T)


def test_prism_and_slanted_projection_by_hand() -> None:
    tri = Polytope([[-1.0, 0.0], [0.0, -1.0], [1.0, 1.0]], [0.0, 0.0, 1.0])
    prism = tri.product(Polytope.from_box([0.0], [1.0]))
    assert _canonical(prism.eliminate_last()) == _canonical(tri)
    # {(x, u): |u| <= 1, |x - u| <= 1}  ->  |x| <= 2
    P = Polytope([[0, 1], [0, -1], [1, -1], [-1, 1]], [1, 1, 1, 1])
    assert _canonical(P.eliminate_last()) == _canonical(Polytope.from_box([-2.0], [2.0]))
    # {(x, y, u): 0 <= u <= 1, x <= u, y <= u, x >= -1, y >= -1} -> [-1, 1]^2
    Q = Polytope(
        [[0, 0, 1], [0, 0, -1], [1, 0, -1], [0, 1, -1], [-1, 0, 0], [0, -1, 0]],
        [1, 0, 0, 0, 1, 1],
    )
    assert _canonical(Q.eliminate_last()) == _canonical(Polytope.from_box([-1, -1], [1, 1]))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_projection_against_sampling_and_lifting(seed: int) -> None:
    rng = np.random.default_rng(seed)
    P = random_polytope(rng, 3, 14)
    Pr = P.eliminate_last()
    assert Pr.dim == 2
    # every sample's projection lies in the projection
    S = P.sample_hit_and_run(3000, rng)
    assert Pr.contains_points(S[:, :2], tol=1e-9).all()
    # points clearly inside the projection lift, points clearly outside do not
    lo, hi = Pr.bounding_box()
    X = uniform_box(rng, lo - 0.3, hi + 0.3, 300)
    inside = Pr.contains_points(X, tol=-1e-6)
    outside = ~Pr.contains_points(X, tol=1e-6)
    assert inside.sum() > 30 and outside.sum() > 30
    for x, is_in, is_out in zip(X, inside, outside, strict=True):
        if is_in:
            assert _has_lifting(P, x, 2)
        elif is_out:
            assert not _has_lifting(P, x, 2)


def test_projection_with_and_without_lp_removal_agree() -> None:
    rng = np.random.default_rng(4)
    P = random_polytope(rng, 4, 16)
    full = P.project_out(1)
    quick = P.project_out(1, remove_redundant=False)
    assert quick.n_rows >= full.n_rows
    X = uniform_box(rng, -2.5 * np.ones(3), 2.5 * np.ones(3), 20000)
    assert same_membership(full, quick, X)


def test_projection_edge_cases() -> None:
    # empty input -> empty output
    E = Polytope([[1.0, 0.0], [-1.0, 0.0]], [0.0, -1.0])
    assert E.eliminate_last().is_empty()
    # a variable bounded on one side only projects to the whole line
    H = Polytope([[0.0, 1.0], [1.0, 0.0]], [1.0, 2.0])  # y <= 1, x <= 2
    Hx = H.eliminate_last()
    assert Hx.contains_point([2.0]) and not Hx.contains_point([2.1])
    assert Polytope([[0.0, 1.0]], [1.0]).eliminate_last().n_rows == 0
    with pytest.raises(ValueError):
        H.project_out(2)


def test_interval_against_lp() -> None:
    rng = np.random.default_rng(6)
    P = random_polytope(rng, 4, 18)  # (x in R^3, u)
    proj = P.eliminate_last()
    box_lo, box_hi = proj.bounding_box()
    X = np.vstack(
        [proj.sample_hit_and_run(40, rng), uniform_box(rng, box_lo - 0.2, box_hi + 0.2, 40)]
    )
    lo, hi = P.interval(X)
    feasible = 0
    for x, lo_x, hi_x in zip(X, lo, hi, strict=True):
        bounds = (np.r_[x, -np.inf], np.r_[x, np.inf])
        r_min = solve_lp([0, 0, 0, 1.0], P.A, P.b, bounds=bounds)
        if r_min.status is LPStatus.INFEASIBLE:
            assert lo_x > hi_x - 1e-9
            continue
        feasible += 1
        r_max = solve_lp([0, 0, 0, -1.0], P.A, P.b, bounds=bounds)
        assert lo_x == pytest.approx(r_min.value, abs=1e-7)
        assert hi_x == pytest.approx(-r_max.value, abs=1e-7)
    assert 30 < feasible < 80
    # the interval of a projection point is non-empty exactly on the projection
    Y = uniform_box(rng, box_lo - 0.2, box_hi + 0.2, 2000)
    lo, hi = P.interval(Y)
    clear_in = proj.contains_points(Y, tol=-1e-6)
    clear_out = ~proj.contains_points(Y, tol=1e-6)
    assert np.all(lo[clear_in] <= hi[clear_in]) and np.all(lo[clear_out] > hi[clear_out])


def test_interval_with_rows_not_involving_u() -> None:
    P = Polytope([[1.0, 0.0], [0.0, 1.0], [0.0, -1.0], [-1.0, 1.0]], [1.0, 2.0, 0.0, 0.0])
    lo, hi = P.interval(np.array([[0.5], [1.5], [-1.0]]))
    # x = 0.5: u in [0, 0.5]; x = 1.5 violates x <= 1; x = -1: u <= -1 and u >= 0 -> empty
    assert (lo[0], hi[0]) == pytest.approx((0.0, 0.5))
    assert lo[1] > hi[1] and lo[2] > hi[2]
