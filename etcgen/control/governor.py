"""Reference governor of the control step: references beyond the covered set.

The cost-to-go sets reach N samples ahead, so a reference farther than the largest step the
sets cover (about 6 deg from rest for the default throttle) leaves the law without an answer
(ETC_OUTSIDE). Instead of the fallback law, the step then asks the law once more with the
reference moved to ``e_gov`` degrees from the estimated angle, towards r_f:

    r_gov = theta^ + sign(r_f - theta^) e_gov          (only when the law answers OUTSIDE
                                                        and |r_f - theta^| > e_gov)

A time-optimal move towards a far target starts like the move to the largest covered one
(full current towards the target), and as the plate approaches, r_f itself comes inside the
sets and the law takes over with the true reference. Only if the governed state is outside,
too (a wild estimate, a speed the sets do not cover), the fallback law acts.

``e_gov`` comes from the artifact alone: GOVERNOR_SHARE of the smallest largest-covered step
from rest over an r grid inside the travel, both directions (the float reference law on the
resting equilibria of the DT model, as ``etcgen verify`` reports them).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from etcgen.config import ThrottleParams, stored_params
from etcgen.synthesis.artifact import ControllerArtifact
from etcgen.synthesis.augmented import AugmentedSystem
from etcgen.synthesis.law import ReferenceLaw

#: Share of the smallest covered rest step that the governor asks for (margin for a moving
#: plate, the estimate and the fixed-point law's slightly smaller regions).
GOVERNOR_SHARE = 0.8
#: Reference grid (points over the travel; the two end points have no room on one side).
GRID_R = 13
#: Step grid of the covered-step search (deg) and its limit.
STEP_GRID_DEG = 0.05
STEP_LIMIT_DEG = 30.0
#: Start angles this close to an LH band edge are skipped (two holding voltages there).
EDGE_DEG = 1e-6

_CACHE: dict[str, float] = {}


def off_lh_edges(p: ThrottleParams, theta: NDArray[np.float64]) -> NDArray[np.bool_]:
    """False for angles within EDGE_DEG of an LH band edge: a plate resting exactly there has
    two holding voltages (the spring jumps), so rest-step grids skip it."""
    edges = np.array([p.lh_low_deg, p.lh_high_deg])
    return np.all(np.abs(theta[:, None] - edges[None, :]) > EDGE_DEG, axis=1)


def largest_rest_step_deg(
    aug: AugmentedSystem, law: ReferenceLaw, r: float, side: float, limit: float = STEP_LIMIT_DEG
) -> float:
    """Largest d on the STEP_GRID_DEG grid with every step d' <= d from rest towards r (side
    +1: from below) in the covered set; starts beyond the travel are not judged, nor starts
    exactly on an LH band edge (a plate resting there has two holding voltages)."""
    t = aug.params.travel
    ds = np.arange(STEP_GRID_DEG, limit + 1e-9, STEP_GRID_DEG)
    th0 = r - side * ds
    keep = (th0 >= t.theta_min_deg) & (th0 <= t.theta_max_deg) & off_lh_edges(aug.params, th0)
    ds, th0 = ds[keep], th0[keep]
    if ds.size == 0:
        return 0.0
    X = np.array([aug.resting_state(float(a), float(r)) for a in th0])
    ok = np.cumprod(law(aug.to_si(X)).level >= 0).astype(bool)  # covered up to the first gap
    return float(ds[ok][-1]) if ok.any() else 0.0


def covered_rest_step_deg(art: ControllerArtifact) -> float:
    """The smallest ``largest_rest_step_deg`` over an interior r grid, both directions."""
    aug = AugmentedSystem(stored_params(art.meta["params"]))
    law = ReferenceLaw(art)
    t = aug.params.travel
    rs = np.linspace(t.theta_min_deg, t.theta_max_deg, GRID_R)[1:-1]
    return min(largest_rest_step_deg(aug, law, float(r), s) for r in rs for s in (1.0, -1.0))


def governor_step_deg(art: ControllerArtifact) -> float:
    """e_gov of the artifact (deg): GOVERNOR_SHARE x ``covered_rest_step_deg`` (cached)."""
    key = art.digest()
    if key not in _CACHE:
        _CACHE[key] = GOVERNOR_SHARE * covered_rest_step_deg(art)
    return _CACHE[key]


def governed_reference(theta_deg: float, r_f_deg: float, e_gov_deg: float) -> float | None:
    """The governed reference, or None where the governor does not apply (off, or r_f within
    e_gov of theta^)."""
    e = r_f_deg - theta_deg
    if not (e_gov_deg > 0.0 and abs(e) > e_gov_deg):
        return None
    return theta_deg + math.copysign(e_gov_deg, e)
