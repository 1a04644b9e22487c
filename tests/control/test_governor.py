"""The reference governor of the control step (etcgen/control/governor.py) on the default law:
its distance is covered from rest by the fixed-point law, and a step beyond the covered set is
answered by the law at the governed reference instead of the fallback."""

from __future__ import annotations

import numpy as np
import pytest

from etcgen.config import load_params
from etcgen.control.governor import governed_reference, governor_step_deg
from etcgen.control.step import artifact_step
from etcgen.law.model import LawModel, c_budget
from etcgen.law.tables import build_tables
from etcgen.synthesis.artifact import ControllerArtifact
from etcgen.synthesis.augmented import AugmentedSystem

P = load_params()


def test_governed_reference_moves_a_far_reference_to_the_distance() -> None:
    assert governed_reference(30.0, 33.0, 4.0) is None  # within the distance: the law's own
    assert governed_reference(30.0, 45.0, 4.0) == 34.0
    assert governed_reference(30.0, 15.0, 4.0) == 26.0
    assert governed_reference(30.0, 45.0, 0.0) is None  # off


@pytest.fixture(scope="module")
def e_gov(default_artifact: ControllerArtifact) -> float:
    return governor_step_deg(default_artifact)


def test_governor_distance_is_covered_from_rest_by_the_fixed_point_law(
    default_artifact: ControllerArtifact, e_gov: float
) -> None:
    """Resting states up to e_gov from r (0.1 deg grid, an r grid other than the one e_gov was
    computed on, both directions) are in the covered set of the generated law's model."""
    assert e_gov >= 2.0  # every step <= 2 deg from rest lies within level N
    aug = AugmentedSystem(P)
    law = LawModel(build_tables(default_artifact), budget=c_budget(P.firmware.law_work_budget))
    t = P.travel
    edges = np.array([P.lh_low_deg, P.lh_high_deg])
    ds = np.append(np.arange(0.1, e_gov, 0.1), e_gov)
    starts, refs = [], []
    for r in np.linspace(t.theta_min_deg + 1.0, t.theta_max_deg - 1.0, 31):
        for side in (1.0, -1.0):
            th0 = r - side * ds
            # strictly inside the travel: the law's float32 input box is rounded inward
            keep = (th0 > t.theta_min_deg + 0.01) & (th0 < t.theta_max_deg - 0.01)
            keep &= np.all(np.abs(th0[:, None] - edges[None, :]) > 1e-3, axis=1)
            starts += th0[keep].tolist()
            refs += [r] * int(keep.sum())
    X = np.array([aug.resting_state(a, r) for a, r in zip(starts, refs, strict=True)])
    level = law(aug.to_si(X)).level
    assert len(starts) > 1000
    assert np.all(level >= 0), np.array([starts, refs]).T[level < 0][:5]


def test_a_step_beyond_the_covered_set_is_governed_not_the_fallback(
    default_artifact: ControllerArtifact, e_gov: float
) -> None:
    """15 deg from rest without the prefilter: the law alone answers OUTSIDE; the step asks it
    at theta^ + e_gov and drives the plate up with the law's voltage."""
    p = P.replace("prefilter", enabled=False)
    step = artifact_step(default_artifact, params=p)
    step.init(30.0)
    hold = step.step(30.0, 30.0)  # one sample at rest first: u_prev = the law's hold voltage
    assert hold.status >= 0 and not hold.governed
    xbar = hold.xbar.copy()
    xbar[4] = 45.0
    assert step.law(xbar)[1] < 0  # the law alone: outside the covered set
    res = step.step(30.0, 45.0)
    assert res.governed and res.status >= 0, res
    assert res.u_volt > hold.u_volt + 0.5  # accelerating towards r
