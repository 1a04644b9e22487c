"""Seeded random reference sequences (SIL issue, item 8): steps of 0.1-15 deg from random starts
across the travel, both sides of the LH band, near the stops, and steps taken while the plate
still moves (a short dwell before the next step; such a dwell is not judged as a step)."""

from __future__ import annotations

import numpy as np

from etcgen.config import ThrottleParams
from etcgen.model.scenarios import Scenario

STEP_MIN_DEG, STEP_MAX_DEG = 0.1, 15.0
DWELL_S = (0.2, 0.3)  # judged steps: enough for settling and the 100 ms steady-state window
MOVING_DWELL_S = (0.015, 0.04)  # the next step comes while the plate still moves
MOVING_SHARE = 0.2
NEAR_STOP_SHARE = 0.15
STOP_CLEARANCE_DEG = 0.3  # references stay this far inside the travel


def random_reference(p: ThrottleParams, seed: int, steps: int = 8) -> Scenario:
    """A scenario of ``steps`` random steps (log-uniform sizes, random signs)."""
    rng = np.random.default_rng(seed)
    lo = p.travel.theta_min_deg + STOP_CLEARANCE_DEG
    hi = p.travel.theta_max_deg - STOP_CLEARANCE_DEG
    start = float(rng.uniform(lo, hi))
    cur, segs = start, []
    for _ in range(steps):
        if rng.random() < NEAR_STOP_SHARE:  # toward a stop
            target = float(
                rng.uniform(lo, lo + 1.0) if rng.random() < 0.5 else rng.uniform(hi - 1.0, hi)
            )
            size = float(np.clip(target - cur, -STEP_MAX_DEG, STEP_MAX_DEG))
        else:
            size = float(np.exp(rng.uniform(np.log(STEP_MIN_DEG), np.log(STEP_MAX_DEG))))
            size *= 1.0 if rng.random() < 0.5 else -1.0
        if not lo <= cur + size <= hi:
            size = -size
        if abs(size) < STEP_MIN_DEG or not lo <= cur + size <= hi:
            continue
        moving = rng.random() < MOVING_SHARE
        dwell = float(rng.uniform(*(MOVING_DWELL_S if moving else DWELL_S)))
        cur = round(cur + size, 3)
        segs.append(("hold", cur, dwell))
    segs.append(("hold", cur, DWELL_S[1]))
    return Scenario(f"random{seed}", "random", round(start, 3), tuple(segs))
