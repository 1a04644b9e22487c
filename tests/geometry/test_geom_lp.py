"""Tests of the Clarabel LP wrapper."""

from __future__ import annotations

import numpy as np
import pytest

from etcgen.geometry import LPStatus, ReusableLP, lp_count, lp_stats, reset_lp_count, solve_lp
from etcgen.geometry import lp as lp_module

from .helpers import highs_max


def test_optimal_value_and_point() -> None:
    # min -x - y  s.t. x + 2y <= 4, 3x + y <= 6, x, y >= 0  -> optimum at (1.6, 1.2)
    A = np.array([[1.0, 2.0], [3.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])
    b = np.array([4.0, 6.0, 0.0, 0.0])
    status, x, value = solve_lp([-1.0, -1.0], A, b)
    assert status is LPStatus.OPTIMAL
    assert x is not None
    np.testing.assert_allclose(x, [1.6, 1.2], atol=1e-8)
    assert value == pytest.approx(-2.8, abs=1e-9)


def test_infeasible_and_unbounded() -> None:
    res = solve_lp([1.0], [[1.0], [-1.0]], [0.0, -1.0])  # x <= 0 and x >= 1
    assert res.status is LPStatus.INFEASIBLE
    assert res.x is None and res.value == np.inf
    res = solve_lp([-1.0, 0.0], [[0.0, 1.0]], [1.0])  # maximise x with only y <= 1
    assert res.status is LPStatus.UNBOUNDED
    assert res.value == -np.inf


def test_bounds_and_equalities() -> None:
    res = solve_lp([1.0, 1.0], np.zeros((0, 2)), np.zeros(0), bounds=([-1.0, 2.0], [3.0, np.inf]))
    assert res.status is LPStatus.OPTIMAL
    assert res.value == pytest.approx(1.0, abs=1e-8)
    # min x s.t. x + y = 1, y <= 0.25  -> x = 0.75
    res = solve_lp([1.0, 0.0], [[0.0, 1.0]], [0.25], A_eq=[[1.0, 1.0]], b_eq=[1.0])
    assert res.status is LPStatus.OPTIMAL
    assert res.value == pytest.approx(0.75, abs=1e-8)


def test_no_constraints() -> None:
    assert solve_lp([0.0, 0.0], np.zeros((0, 2)), []).status is LPStatus.OPTIMAL
    assert solve_lp([1.0, 0.0], np.zeros((0, 2)), []).status is LPStatus.UNBOUNDED


def test_random_lps_match_highs() -> None:
    rng = np.random.default_rng(7)
    for _ in range(40):
        n, m = 5, 25
        A = rng.standard_normal((m, n))
        b = rng.uniform(0.1, 2.0, m) * 10.0 ** rng.uniform(-2, 3)
        c = rng.standard_normal(n)
        status, ref = highs_max(-c, A, b)
        res = solve_lp(c, A, b)
        if status == 3:
            assert res.status is LPStatus.UNBOUNDED
        else:
            assert res.status is LPStatus.OPTIMAL
            assert -res.value == pytest.approx(ref, rel=1e-7, abs=1e-7)


def test_counter_counts_and_resets() -> None:
    reset_lp_count()
    assert lp_count() == 0
    for _ in range(3):
        solve_lp([1.0], [[-1.0]], [0.0])
    assert lp_count() == 3
    reset_lp_count()
    assert lp_count() == 0


def test_reusable_matches_fresh_and_updates() -> None:
    rng = np.random.default_rng(3)
    A = rng.standard_normal((20, 4))
    b = rng.uniform(0.5, 1.5, 20)
    lp = ReusableLP(A, b)
    for _ in range(10):
        c = rng.standard_normal(4)
        assert lp.solve(c).value == pytest.approx(solve_lp(c, A, b).value, abs=1e-8)
    # zeroing a row through an A update removes it
    A2 = A.copy()
    A2[0] = 0.0
    b2 = b.copy()
    b2[0] = 1.0
    c = -A[0]
    assert lp.solve(c, b=b2, A=A2).value == pytest.approx(solve_lp(c, A[1:], b[1:]).value, abs=1e-8)
    # infeasible after a b update, feasible again after another
    lp1 = ReusableLP([[1.0], [-1.0]], [1.0, 1.0])
    assert lp1.solve([1.0]).value == pytest.approx(-1.0, abs=1e-8)
    assert lp1.solve([1.0], b=[0.0, -1.0]).status is LPStatus.INFEASIBLE
    assert lp1.solve([1.0], b=[2.0, -1.0]).value == pytest.approx(1.0, abs=1e-8)


def test_clarabel_failure_falls_back_to_highs(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(lp_module._SETTINGS, "max_iter", 1)  # Clarabel stops unsolved
    reset_lp_count()
    res = solve_lp([-1.0, -1.0], [[1.0, 2.0], [3.0, 1.0], [-1.0, 0.0], [0.0, -1.0]], [4, 6, 0, 0])
    assert res.status is LPStatus.OPTIMAL
    assert res.value == pytest.approx(-2.8, abs=1e-9)
    assert lp_stats().fallbacks == 1 and lp_stats().failures == 0
    assert solve_lp([1.0], [[1.0], [-1.0]], [0.0, -1.0]).status is LPStatus.INFEASIBLE
    reset_lp_count()
