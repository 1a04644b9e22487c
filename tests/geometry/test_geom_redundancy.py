"""Redundancy removal (Polytope.minimal) and containment tests."""

from __future__ import annotations

import numpy as np
import pytest

from etcgen.geometry import Polytope, lp_count, reset_lp_count

from .helpers import highs_max, random_polytope, same_membership, uniform_box


def _row_set(P: Polytope) -> set[tuple[float, ...]]:
    return {tuple(np.round(np.r_[a, b], 9)) for a, b in zip(P.A, P.b, strict=True)}


@pytest.mark.parametrize("n", [2, 3, 6])
def test_cube_with_redundant_rows(n: int) -> None:
    rng = np.random.default_rng(n)
    cube = Polytope.from_box(-np.ones(n), np.ones(n))
    R = rng.standard_normal((40, n))
    R /= np.linalg.norm(R, axis=1, keepdims=True)
    support = np.abs(R).sum(axis=1)  # max of r x over the cube
    b_R = support + rng.uniform(0.0, 1.0, 40) * (rng.uniform(size=40) < 0.5)  # half touch
    touching = np.array([np.r_[1.0, 1.0, np.zeros(n - 2)]]) / np.sqrt(2.0)  # edge/vertex
    P = Polytope(
        np.vstack([cube.A, R, 5.0 * cube.A, touching]),
        np.concatenate([cube.b, b_R, 5.0 * cube.b + 1.0, [np.sqrt(2.0)]]),
    )
    M = P.minimal()
    assert M.n_rows == 2 * n
    assert _row_set(M) == _row_set(cube.normalized())


def test_minimal_is_cached_and_idempotent() -> None:
    P = random_polytope(np.random.default_rng(0), 3, 20)
    M = P.minimal()
    assert P.minimal() is M
    reset_lp_count()
    assert M.minimal() is M
    assert lp_count() == 0


def test_random_minimal_is_exact() -> None:
    rng = np.random.default_rng(17)
    for _ in range(6):
        P = random_polytope(rng, 3, 25).normalized()
        M = P.minimal()
        X = uniform_box(rng, -2.5 * np.ones(3), 2.5 * np.ones(3), 20000)
        assert same_membership(P, M, X)
        # every kept row is really needed (independent LP: maximise it over the others)
        for i in range(M.n_rows):
            others = np.delete(np.arange(M.n_rows), i)
            status, val = highs_max(M.A[i], M.A[others], M.b[others])
            assert status == 3 or val > M.b[i] + 1e-9
        # every dropped row is implied by the kept ones
        for a, b in zip(P.A, P.b, strict=True):
            _, val = highs_max(a, M.A, M.b)
            assert val <= b + 1e-6


@pytest.mark.parametrize("theta", [1e-7, 1e-5, 1e-3])
def test_nearly_parallel_facets(theta: float) -> None:
    # square plus a facet rotated by theta about the midpoint of the edge x = 1: both
    # the original edge and the rotated one are active on half of it.
    rot = np.array([np.cos(theta), np.sin(theta)])
    P = Polytope(
        np.vstack([Polytope.from_box([-1, -1], [1, 1]).A, rot]),
        np.r_[1.0, 1.0, 1.0, 1.0, np.cos(theta)],  # passes through (1, 0)
    )
    M = P.minimal()
    X = uniform_box(np.random.default_rng(3), [-1.5, -1.5], [1.5, 1.5], 40000)
    assert same_membership(P, M, X, margin=1e-6)
    assert M.is_subset_of(P, tol=1e-6)
    # a rotated facet that sticks out by > tolerance at the corners must be kept
    if theta >= 1e-5:
        assert M.n_rows == 5
    # and the rotation must never make a genuine edge of the square disappear
    lo, hi = M.bounding_box()
    np.testing.assert_allclose(lo, [-1, -1], atol=1e-6)
    np.testing.assert_allclose(hi, [1, 1], atol=1e-6)


def test_nearly_parallel_redundant_facet_dropped() -> None:
    # x <= 1 and a facet that is just outside the square everywhere (tilted by 1e-7)
    theta = 1e-7
    rot = np.array([np.cos(theta), np.sin(theta)])
    sq = Polytope.from_box([-1, -1], [1, 1])
    P = Polytope(np.vstack([sq.A, rot]), np.r_[sq.b, rot @ [1.0, 1.0] + 1e-6])
    M = P.minimal()
    assert M.n_rows == 4
    assert _row_set(M) == _row_set(sq.normalized())


def test_minimal_unbounded_and_flat() -> None:
    # cone {x >= 0, y >= 0} with a redundant row x + y >= -1
    cone = Polytope([[-1.0, 0.0], [0.0, -1.0], [-1.0, -1.0]], [0.0, 0.0, 1.0])
    assert cone.minimal().n_rows == 2
    # segment {0 <= x <= 1, y = 0} in R^2 with a redundant row x <= 2
    seg = Polytope([[1, 0], [-1, 0], [0, 1], [0, -1], [1, 0]], [1, 0, 0, 0, 2])
    Ms = seg.minimal()
    assert Ms.n_rows == 4
    assert Ms.contains_point([0.5, 0.0]) and not Ms.contains_point([0.5, 1e-6], tol=0.0)


def test_minimal_of_empty_is_canonical() -> None:
    P = Polytope([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0]], [0.0, -1.0, 1.0])
    assert P.minimal().is_canonical_empty


def test_is_subset_of() -> None:
    rng = np.random.default_rng(8)
    P = random_polytope(rng, 3, 10)
    assert P.shrink_by_box([0.1, 0.1, 0.1]).is_subset_of(P)
    assert not P.is_subset_of(P.shrink_by_box([0.1, 0.1, 0.1]))
    assert P.is_subset_of(Polytope.full(3))
    assert Polytope.empty(3).is_subset_of(P)
    assert not P.is_subset_of(P.translate([1e-3, 0.0, 0.0]))
