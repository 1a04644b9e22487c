"""Seeded random reference sequences: steps of 0.1-15 deg from random starts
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


def random_reference(
    p: ThrottleParams,
    seed: int,
    steps: int = 8,
    sizes_deg: tuple[float, float] = (STEP_MIN_DEG, STEP_MAX_DEG),
    dwell_s: tuple[float, float] = DWELL_S,
    moving_share: float = MOVING_SHARE,
) -> Scenario:
    """A scenario of ``steps`` random steps (log-uniform sizes in ``sizes_deg``, random signs),
    each held for a time uniform in ``dwell_s``; a share ``moving_share`` of them is held only
    MOVING_DWELL_S, so that the next step comes while the plate still moves."""
    rng = np.random.default_rng(seed)
    step_min, step_max = sizes_deg
    lo = p.travel.theta_min_deg + STOP_CLEARANCE_DEG
    hi = p.travel.theta_max_deg - STOP_CLEARANCE_DEG
    start = float(rng.uniform(lo, hi))
    cur, segs = start, []
    for _ in range(steps):
        if rng.random() < NEAR_STOP_SHARE:  # toward a stop
            target = float(
                rng.uniform(lo, lo + 1.0) if rng.random() < 0.5 else rng.uniform(hi - 1.0, hi)
            )
            size = float(np.clip(target - cur, -step_max, step_max))
        else:
            size = float(np.exp(rng.uniform(np.log(step_min), np.log(step_max))))
            size *= 1.0 if rng.random() < 0.5 else -1.0
        if not lo <= cur + size <= hi:
            size = -size
        if abs(size) < step_min or not lo <= cur + size <= hi:
            continue
        moving = rng.random() < moving_share
        dwell = float(rng.uniform(*(MOVING_DWELL_S if moving else dwell_s)))
        cur = round(cur + size, 3)
        segs.append(("hold", cur, dwell))
    segs.append(("hold", cur, dwell_s[1]))
    return Scenario(f"random{seed}", "random", round(start, 3), tuple(segs))


#: The robustness bench's references: steps of 0.2-12 deg, each held 0.4 s (settling and a
#: 100 ms steady-state window for every step), none taken while the plate moves.
ROBUST_SIZES_DEG, ROBUST_DWELL_S, ROBUST_STEPS = (0.2, 12.0), 0.4, 120


def robust_reference(p: ThrottleParams, seed: int, steps: int = ROBUST_STEPS) -> Scenario:
    """``steps`` seeded random steps of ROBUST_SIZES_DEG held ROBUST_DWELL_S each."""
    return random_reference(
        p, seed, steps, ROBUST_SIZES_DEG, (ROBUST_DWELL_S, ROBUST_DWELL_S), moving_share=0.0
    )
