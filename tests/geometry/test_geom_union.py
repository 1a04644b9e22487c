"""Unions of polytopes: exact covering, set difference, pruning and merging."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from etcgen.geometry import (
    Polytope,
    PolytopeUnion,
    covers,
    difference,
    envelope,
    merge_convex_pairs,
    remove_covered,
)
from etcgen.geometry.tolerances import EMPTY_RADIUS_TOL

from .helpers import random_polytope, uniform_box


def box(lo: list[float], hi: list[float]) -> Polytope:
    return Polytope.from_box(lo, hi)


def tiles_2x2() -> list[Polytope]:
    return [box([i, j], [i + 1, j + 1]) for i in (0, 1) for j in (0, 1)]


def in_pieces(pieces: list[Polytope], X: np.ndarray, tol: float = 0.0) -> np.ndarray:
    return PolytopeUnion(pieces, X.shape[1]).contains_points(X, tol)


def kuhn_simplices(n: int) -> list[Polytope]:
    """The n! simplices {x_p(1) >= ... >= x_p(n)} of the unit cube (an exact tiling)."""
    out = []
    for perm in itertools.permutations(range(n)):
        rows, rhs = [], []
        e = np.eye(n)
        rows.append(-e[perm[-1]])  # x_p(n) >= 0
        rhs.append(0.0)
        rows.append(e[perm[0]])  # x_p(1) <= 1
        rhs.append(1.0)
        for a, b in itertools.pairwise(perm):
            rows.append(e[b] - e[a])  # x_b <= x_a
            rhs.append(0.0)
        out.append(Polytope(np.array(rows), np.array(rhs)))
    return out


# ---------------------------------------------------------------- basic union API
def test_union_basics() -> None:
    U = PolytopeUnion(tiles_2x2())
    assert len(U) == 4 and U.dim == 2 and not U.is_empty()
    lo, hi = U.bounding_box()
    np.testing.assert_allclose(lo, [0, 0], atol=1e-9)
    np.testing.assert_allclose(hi, [2, 2], atol=1e-9)
    pts = np.array([[0.5, 0.5], [1.5, 1.9], [2.5, 0.5], [-0.1, 1.0]])
    np.testing.assert_array_equal(U.contains_points(pts), [True, True, False, False])
    assert PolytopeUnion([Polytope.full(2), box([0, 0], [1, 1])]).contains_points(pts).all()
    mixed = PolytopeUnion([Polytope.empty(2), box([2, 0], [3, 1])])
    np.testing.assert_array_equal(mixed.contains_points(pts), [False, False, True, False])
    assert not PolytopeUnion([], dim=2).contains_points(pts).any()
    assert PolytopeUnion([], dim=3).is_empty()
    assert PolytopeUnion([Polytope.empty(2)]).is_empty()
    with pytest.raises(ValueError):
        PolytopeUnion([box([0], [1]), box([0, 0], [1, 1])])
    with pytest.raises(ValueError):
        PolytopeUnion([])


# ---------------------------------------------------------------- exact tilings
def test_square_tiled_by_four_squares() -> None:
    S = box([0, 0], [2, 2])
    assert covers(S, tiles_2x2())
    assert difference(S, tiles_2x2()) == []
    assert PolytopeUnion(tiles_2x2()).covers(S)


@pytest.mark.parametrize("missing", range(4))
def test_one_tile_missing(missing: int) -> None:
    S = box([0, 0], [2, 2])
    tiles = tiles_2x2()
    gone = tiles.pop(missing)
    assert not covers(S, tiles)
    pieces = difference(S, tiles)
    assert pieces
    rng = np.random.default_rng(missing)
    X = uniform_box(rng, [0, 0], [2, 2], 40000)
    frac = in_pieces(pieces, X).mean()
    assert frac == pytest.approx(0.25, abs=0.01)  # area 1 of 4
    # the pieces are exactly the missing tile (up to the boundary)
    inner = gone.contains_points(X, tol=-1e-9)
    outer = ~gone.contains_points(X, tol=1e-9)
    assert in_pieces(pieces, X)[inner].all() and not in_pieces(pieces, X)[outer].any()


def test_kuhn_triangulation_3d() -> None:
    cube = box([0, 0, 0], [1, 1, 1])
    simplices = kuhn_simplices(3)
    assert covers(cube, simplices)
    rng = np.random.default_rng(0)
    X = uniform_box(rng, [0, 0, 0], [1, 1, 1], 30000)
    for k in (0, 4):
        rest = simplices[:k] + simplices[k + 1 :]
        assert not covers(cube, rest)
        pieces = difference(cube, rest)
        assert in_pieces(pieces, X).mean() == pytest.approx(1.0 / 6.0, abs=0.01)


def test_kuhn_triangulation_4d_covers() -> None:
    cube = box([0] * 4, [1] * 4)
    simplices = kuhn_simplices(4)  # 24 simplices meeting in many lower-dimensional faces
    assert covers(cube, simplices)
    assert not covers(cube, simplices[1:])


# ---------------------------------------------------------------- touching / slivers
def test_touching_facets() -> None:
    P = box([0, 0], [1, 1])
    right = box([1, 0], [2, 1])
    assert not covers(P, [right])
    pieces = difference(P, [right])
    assert len(pieces) == 1
    lo, hi = pieces[0].bounding_box()
    np.testing.assert_allclose(lo, [0, 0], atol=1e-8)
    np.testing.assert_allclose(hi, [1, 1], atol=1e-8)
    assert covers(P, [P])
    assert covers(P, [box([0, 0], [0.5, 1]), box([0.5, 0], [1, 1])])
    # touching in a single corner only
    assert not covers(P, [box([1, 1], [2, 2])])
    # P touches the union from outside only
    assert not covers(P, [box([1, 0], [2, 1]), box([-1, 0], [0, 1])])


def test_slivers() -> None:
    P = box([0, 0], [1, 1])
    # an uncovered strip far thinner than the tolerance counts as covered
    assert covers(P, [box([0, 0], [1, 1 - 0.1 * EMPTY_RADIUS_TOL])])
    # a strip of height 1e-3 is not covered and is returned as the difference
    assert not covers(P, [box([0, 0], [1, 1 - 1e-3])])
    pieces = difference(P, [box([0, 0], [1, 1 - 1e-3])])
    assert len(pieces) == 1
    lo, hi = pieces[0].bounding_box()
    np.testing.assert_allclose(np.r_[lo, hi], [0, 1 - 1e-3, 1, 1], atol=1e-8)
    # a strip of height 1e-6 (above the tolerance) is still detected
    assert not covers(P, [box([0, 0], [1, 1 - 1e-6])])
    # two halves with a tiny gap / a tiny overlap
    assert not covers(P, [box([0, 0], [0.5 - 1e-5, 1]), box([0.5, 0], [1, 1])])
    assert covers(P, [box([0, 0], [0.5 + 1e-12, 1]), box([0.5, 0], [1, 1])])


@pytest.mark.parametrize("theta", [1e-7, 1e-4])
def test_nearly_parallel_cuts(theta: float) -> None:
    # cut the square by a line through its centre tilted by theta from horizontal
    a = np.array([-np.sin(theta), np.cos(theta)])
    c = a @ [0.5, 0.5]
    P = box([0, 0], [1, 1])
    lower = P.intersect(Polytope([a], [c]))
    upper = P.intersect(Polytope([-a], [-c]))
    assert covers(P, [lower, upper])
    # the same two halves shifted apart by 1e-4 leave a gap
    assert not covers(P, [lower.translate(-1e-4 * a), upper.translate(1e-4 * a)])
    # an axis-aligned lower half plus the tilted upper half leave a thin wedge of height
    # theta / 2 at one side: a sliver for theta = 1e-7, a real gap for theta = 1e-4
    axis_lower = box([0, 0], [1, 0.5])
    assert covers(P, [axis_lower, upper]) == (theta / 2 < EMPTY_RADIUS_TOL)


# ---------------------------------------------------------------- random vs sampling
def _arrangement_cells(rng: np.random.Generator, n: int, n_planes: int) -> list[Polytope]:
    """Cells of a random hyperplane arrangement inside [-1, 1]^n (an exact tiling)."""
    H = rng.standard_normal((n_planes, n))
    g = rng.uniform(-0.5, 0.5, n_planes)
    cube = box([-1.0] * n, [1.0] * n)
    cells = []
    for signs in itertools.product([1.0, -1.0], repeat=n_planes):
        s = np.array(signs)
        cell = cube.intersect(Polytope(s[:, None] * H, s * g))
        if cell.is_full_dimensional(1e-6):
            cells.append(cell)
    return cells


@pytest.mark.parametrize(("n", "n_planes", "seed"), [(2, 4, 0), (3, 4, 1), (3, 5, 2)])
def test_arrangement_tiling(n: int, n_planes: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    cells = _arrangement_cells(rng, n, n_planes)
    P = random_polytope(rng, n, 8, box=0.9)
    assert covers(P, cells)
    assert covers(box([-1.0] * n, [1.0] * n), cells)
    # remove the cell that contains P's centre: now P is not covered
    c, _ = P.chebyshev()
    k = next(i for i, q in enumerate(cells) if q.contains_point(c, tol=-1e-9))
    rest = cells[:k] + cells[k + 1 :]
    assert not covers(P, rest)
    assert not covers(P, rest, n_witness=0)
    X = P.sample_hit_and_run(4000, rng)
    pieces = difference(P, rest)
    expected = cells[k].contains_points(X, tol=-1e-7)
    not_expected = ~cells[k].contains_points(X, tol=1e-7)
    got = in_pieces(pieces, X)
    assert got[expected].all() and not got[not_expected].any()


@pytest.mark.parametrize("seed", range(6))
def test_random_unions_against_sampling(seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    n = 2 + seed % 2
    P = random_polytope(rng, n, 6, box=1.0)
    members = [
        random_polytope(rng, n, 5, box=1.0, centre=0.0).translate(rng.uniform(-0.6, 0.6, n))
        for _ in range(4)
    ]
    U = PolytopeUnion(members)
    X = P.sample_hit_and_run(6000, rng)
    in_union_strict = U.contains_points(X, tol=-1e-6)
    out_union_strict = ~U.contains_points(X, tol=1e-6)
    covered = covers(P, U)
    pieces = difference(P, U)
    assert covered == (not pieces)
    assert covers(P, U, n_witness=0) == covered  # the exact path alone agrees
    U.precompute_boxes()  # box-based pruning must not change anything
    assert covers(P, U, n_witness=0) == covered
    assert len(difference(P, U)) == len(pieces)
    if out_union_strict.any():
        assert not covered
    got = in_pieces(pieces, X)
    assert got[out_union_strict].all()  # every uncovered point is in a piece
    assert not in_pieces(pieces, X, tol=-1e-6)[in_union_strict].any()  # pieces avoid U
    # pieces lie in P and have disjoint interiors
    for i, p in enumerate(pieces):
        assert p.is_subset_of(P, tol=1e-7)
        for q in pieces[i + 1 :]:
            assert not p.intersects(q, min_radius=1e-7)


def test_arrangement_tiling_6d() -> None:
    rng = np.random.default_rng(60)
    cells = _arrangement_cells(rng, 6, 5)
    P = random_polytope(rng, 6, 10, box=0.9)
    assert covers(P, cells)
    c, _ = P.chebyshev()
    rest = [q for q in cells if not q.contains_point(c)]
    assert not covers(P, rest, n_witness=0)
    # cut every cell by the hyperplane x_0 = 0.1: the two halves still tile P exactly,
    # while moving the right halves by 1e-4 opens a slab-shaped gap
    e0 = np.eye(6)[0]
    left = [q.intersect(Polytope([e0], [0.1])) for q in cells]
    right = [q.intersect(Polytope([-e0], [-0.1])) for q in cells]
    halves = [q for q in left + right if q.is_full_dimensional()]
    assert covers(P, halves)
    gap = [q for q in left if q.is_full_dimensional()] + [
        q.intersect(Polytope([-e0], [-0.1 - 1e-4])) for q in right
    ]
    assert not covers(P, gap, n_witness=0)
    pieces = difference(P, gap)
    assert pieces
    for piece in pieces:  # every uncovered piece lies inside the gap slab
        lo, hi = piece.bounding_box()
        assert lo[0] >= 0.1 - 1e-7 and hi[0] <= 0.1 + 1e-4 + 1e-7


def test_covers_degenerate_inputs() -> None:
    flat = box([0, 0], [1, 0])
    assert covers(flat, [box([5, 5], [6, 6])])  # nothing full-dimensional to cover
    assert covers(Polytope.empty(2), [])
    assert not covers(box([0, 0], [1, 1]), PolytopeUnion([], dim=2))
    assert covers(box([0, 0], [1, 1]), [Polytope.full(2)])
    assert covers(box([0, 0], [1, 1]), [Polytope([[1.0, 1.0]], [5.0])])  # a halfspace
    assert not covers(Polytope([[1.0, 1.0]], [5.0]), [box([0, 0], [1, 1])])  # unbounded P
    # flat and empty members are ignored
    assert not covers(box([0, 0], [1, 1]), [box([0, 0.5], [1, 0.5]), Polytope.empty(2)])


# ---------------------------------------------------------------- pruning / merging
def test_remove_covered() -> None:
    tiles = tiles_2x2()
    big = box([0, 0], [2, 1])  # covers tiles 0 and 2
    dup = box([0, 0], [1, 1])
    flat = box([0, 0], [2, 0])
    U = PolytopeUnion([*tiles, big, dup, flat])
    R = remove_covered(U)
    assert len(R) < len(U)
    X = uniform_box(np.random.default_rng(0), [-0.5, -0.5], [2.5, 2.5], 20000)
    np.testing.assert_array_equal(
        R.contains_points(X, tol=-1e-9) | ~U.contains_points(X, tol=-1e-9),
        np.ones(len(X), dtype=bool),
    )
    assert U.contains_points(X)[R.contains_points(X)].all()
    assert covers(box([0, 0], [2, 2]), R)
    for i, p in enumerate(R):
        others = [q for j, q in enumerate(R) if j != i]
        assert not covers(p, others)
    # documented order: smaller members go first, so the two unit tiles under `big`
    # (and the duplicate) are dropped while `big` survives
    assert len(R) == 3 and any(p is big for p in R)


def test_envelope_and_merge() -> None:
    left, right = box([0, 0], [1, 1]), box([1, 0], [2, 1])
    env = envelope(left, right)
    lo, hi = env.bounding_box()
    np.testing.assert_allclose(np.r_[lo, hi], [0, 0, 2, 1], atol=1e-8)
    merged = merge_convex_pairs([left, right])
    assert len(merged) == 1
    lo, hi = merged[0].bounding_box()
    np.testing.assert_allclose(np.r_[lo, hi], [0, 0, 2, 1], atol=1e-8)
    # an L-shape: two of the three tiles merge, the result is still the L
    L = [box([0, 0], [1, 1]), box([1, 0], [2, 1]), box([0, 1], [1, 2])]
    M = merge_convex_pairs(L)
    assert len(M) == 2
    X = uniform_box(np.random.default_rng(1), [-0.5, -0.5], [2.5, 2.5], 20000)
    U = PolytopeUnion(L)
    np.testing.assert_array_equal(M.contains_points(X, tol=0.0), U.contains_points(X, tol=0.0))
    # two triangles forming a square merge; two squares touching at a corner do not
    t1 = Polytope([[-1, 0], [0, -1], [1, 1]], [0, 0, 1])
    t2 = Polytope([[1, 0], [0, 1], [-1, -1]], [1, 1, -1])
    assert len(merge_convex_pairs([t1, t2])) == 1
    assert len(merge_convex_pairs([box([0, 0], [1, 1]), box([1, 1], [2, 2])])) == 2
