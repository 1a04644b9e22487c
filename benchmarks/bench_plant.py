"""Wall time of the CT plant simulator: 100 s of simulated throttle (20 000 samples).

The input is a seeded sequence of holds and current-limited bursts around the holding voltage,
so the run contains sliding, presliding, stops and LH crossings. Prints seconds of wall time per
simulated second and the switching events located.
"""

from __future__ import annotations

import time

import numpy as np
import results  # benchmarks/results.py: --results writes docs/results.md

from etcgen.config import load_params
from etcgen.model.plant import ThrottlePlant
from etcgen.model.validation import current_limited, hold_voltage


def main(sim_seconds: float = 100.0, seed: int = 0) -> None:
    p = load_params()
    plant = ThrottlePlant(p)
    plant.reset_at_rest(30.0, u=hold_voltage(p, 30.0))
    rng = np.random.default_rng(seed)
    n = round(sim_seconds / p.T)
    events = 0
    target = 30.0
    t0 = time.perf_counter()
    for k in range(n):
        if k % 60 == 0:
            target = float(rng.uniform(14.0, 100.0))
        err = target - plant.theta_deg
        u = hold_voltage(p, plant.theta_deg) + 0.4 * err - 0.02 * plant.omega_rad_s
        events += len(plant.step(current_limited(p, u, plant.omega_rad_s)).events)
    wall = time.perf_counter() - t0
    print(
        f"simulated {sim_seconds:.0f} s ({n} samples) in {wall:.2f} s wall "
        f"({wall / sim_seconds:.4f} s per simulated s), {events} switching events located"
    )


if __name__ == "__main__":
    results.run(main)
