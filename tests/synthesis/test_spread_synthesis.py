"""X^I with the parameter file moved inside the spread: certified where the plain growth was
not, and a clear error where no design exists."""

from __future__ import annotations

import numpy as np
import pytest

from etcgen.bench.robust import apply_deviation
from etcgen.config import ConfigError, load_params
from etcgen.synthesis.augmented import I_R, NXB, AugmentedSystem
from etcgen.synthesis.invariant import invariant_set, shrunk


def test_shrunk_keeps_a_ball_of_the_margin_inside_and_leaves_r_alone(
    aug: AugmentedSystem,
) -> None:
    margin = 1e-3
    T0 = aug.T0
    inner = shrunk(T0, margin)
    rng = np.random.default_rng(3)
    pts = inner.sample_hit_and_run(300, rng)
    assert inner.is_subset_of(T0)
    for k in range(NXB):
        if k == I_R:
            continue
        for s in (-1.0, 1.0):
            moved = pts.copy()
            moved[:, k] += s * 0.999 * margin
            assert T0.contains_points(moved, 0.0).all()
    # the travel bounds on r are kept: the shrunk set still reaches r = theta_max
    lo, hi = T0.bounding_box()
    ilo, ihi = inner.bounding_box()
    assert ihi[I_R] == pytest.approx(hi[I_R], abs=1e-9)
    assert ilo[I_R] == pytest.approx(lo[I_R], abs=1e-9)
    assert ihi[0] == pytest.approx(hi[0] - margin, abs=1e-6)  # omega bound moved in


def test_a_throttle_the_design_current_cannot_move_is_named() -> None:
    """K_t = K_v at 64 % of the file (far outside the spread): holding the plate at a stop
    needs 1.24 A / 0.64 = 1.94 A, within the hardware limit of 2 A but above the design's
    1.9 A; the parameter file is rejected before any synthesis, naming the setting and the
    current it would need."""
    with pytest.raises(ConfigError, match=r"design\.i_a_max_A = 1\.9 A: must be at least 1\.94 A"):
        apply_deviation(load_params(), {"K": 0.64})


@pytest.mark.slow
@pytest.mark.parametrize(("factor", "value"), [("R_a", 1.225), ("K", 0.88)])
def test_previously_uncertified_throttles_of_the_spread_certify(factor: str, value: float) -> None:
    """R_a x1.225 (2.45 ohm) and K_t = K_v x0.88: the plain growth left slivers of ~1e-6
    uncovered at du = -du_max, and synthesis stopped without a law."""
    q = apply_deviation(load_params(), {factor: value}).params
    xi = invariant_set(AugmentedSystem(q))
    assert xi.certified
    assert len(xi.pieces) >= 20 and xi.certificate
