"""Bound propagation: an outer box without LPs."""

from __future__ import annotations

import numpy as np

from etcgen.geometry import Polytope, propagate_box


def test_propagate_box_is_an_outer_box() -> None:

    rng = np.random.default_rng(3)
    A = rng.standard_normal((12, 4))
    b = np.abs(rng.standard_normal(12)) + 0.5
    P = Polytope(A, b)
    lo, hi = propagate_box(P.A, P.b, np.full(4, -10.0), np.full(4, 10.0))
    S = P.sample_hit_and_run(500, rng)
    assert np.all(S >= lo - 1e-12) and np.all(S <= hi + 1e-12)
    blo, bhi = P.bounding_box()
    assert np.all(lo <= blo + 1e-9) and np.all(hi >= bhi - 1e-9)
    box = Polytope.from_box([-1.0, 0.0], [2.0, 3.0])
    lo, hi = propagate_box(box.A, box.b, np.full(2, -9.0), np.full(2, 9.0))
    assert np.allclose(lo, [-1.0, 0.0]) and np.allclose(hi, [2.0, 3.0])
