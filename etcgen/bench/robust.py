"""Seeded plant draws for robustness (SIL issue, item 6): the simulated plant differs from the
design the controller was made for."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from etcgen.config import ConfigError, ThrottleParams

REL_MOTOR = 0.2  # +-20 % on J, K_t = K_v (one factor), R_a and M_C
REL_SPRING = 0.1  # +-10 % on the spring torques
LH_SHIFT_DEG = 0.2  # +-0.2 deg on theta_LH
LOAD_SHARE = 0.2  # load-torque steps of +-20 % of M_C
#: The issue's robustness bound on every scenario run: settling (Sec. II-A demand 1), overshoot
ROBUST_SETTLE_MS, ROBUST_OVERSHOOT_DEG = 100.0, 0.2


def scaled_motor(p: ThrottleParams, f: Sequence[float] | NDArray[np.float64]) -> ThrottleParams:
    """p with J, K_t = K_v (one factor) and R_a scaled by f[0], f[1], f[2]."""
    m = p.motor
    return p.replace(
        "motor",
        J_kg_m2=m.J_kg_m2 * f[0],
        K_t_Nm_per_A=m.K_t_Nm_per_A * f[1],
        K_v_V_s_per_rad=m.K_v_V_s_per_rad * f[1],
        R_a_ohm=m.R_a_ohm * f[2],
    )


def draw_plant(p: ThrottleParams, seed: int, max_tries: int = 100) -> ThrottleParams:
    """One uniform draw; redrawn while the spring could not return the plate to limp-home
    (a preload at most M_C) or the file's cross-field checks fail."""
    rng = np.random.default_rng(seed)
    for _ in range(max_tries):
        f = rng.uniform(1 - REL_MOTOR, 1 + REL_MOTOR, size=4)
        s = rng.uniform(1 - REL_SPRING, 1 + REL_SPRING, size=4)
        sp = p.spring
        M_C = p.friction.M_C_Nm * f[3]
        if min(sp.above_preload_Nm * s[0], sp.below_preload_Nm * s[2]) <= M_C:
            continue
        try:
            q = scaled_motor(p, f[:3]).replace("friction", M_C_Nm=M_C)
            return q.replace(
                "spring",
                above_preload_Nm=sp.above_preload_Nm * s[0],
                above_slope_Nm_per_deg=sp.above_slope_Nm_per_deg * s[1],
                below_preload_Nm=sp.below_preload_Nm * s[2],
                below_slope_Nm_per_deg=sp.below_slope_Nm_per_deg * s[3],
                theta_LH_deg=sp.theta_LH_deg + float(rng.uniform(-LH_SHIFT_DEG, LH_SHIFT_DEG)),
            )
        except ConfigError:
            continue
    raise RuntimeError(f"no admissible plant in {max_tries} draws (seed {seed})")


#: The corners of the draw box on (J, K_t = K_v, R_a, M_C): 16 plants, bit b of the index set
#: for +REL_MOTOR on factor b. The uniform draws seldom come near them.
N_CORNERS = 16


def corner_plant(p: ThrottleParams, index: int) -> ThrottleParams:
    """Corner ``index`` (0 .. N_CORNERS - 1) of the motor box, the spring as designed, except
    that where M_C at its corner would reach the spring's preload (so that the spring could
    not return the plate to limp-home: such draws are redrawn) both preloads take their
    +REL_SPRING edge."""
    if not 0 <= index < N_CORNERS:
        raise ValueError(f"corner index {index}: allowed range [0, {N_CORNERS - 1}]")
    f = [1 + REL_MOTOR if (index >> b) & 1 else 1 - REL_MOTOR for b in range(4)]
    sp = p.spring
    M_C = p.friction.M_C_Nm * f[3]
    q = p
    if min(sp.above_preload_Nm, sp.below_preload_Nm) <= M_C:  # the spring first: each replace
        q = q.replace(  # is validated, and the preload must exceed M_C
            "spring",
            above_preload_Nm=sp.above_preload_Nm * (1 + REL_SPRING),
            below_preload_Nm=sp.below_preload_Nm * (1 + REL_SPRING),
        )
    return scaled_motor(q, f[:3]).replace("friction", M_C_Nm=M_C)


#: The deviations of a drawn plant that ``plant_deviation`` reports: factors on the motor,
#: friction and spring parameters, the shift of theta_LH in degrees.
DEVIATIONS = ("J", "K", "R_a", "M_C", "above_preload", "below_preload", "theta_LH_deg")


def plant_deviation(p: ThrottleParams, q: ThrottleParams) -> dict[str, float]:
    """How plant q deviates from the design p: q's value over p's for the motor (K: K_t = K_v),
    friction and spring preloads, and theta_LH of q minus p's (deg); keys ``DEVIATIONS``."""
    m, n = p.motor, q.motor
    return {
        "J": n.J_kg_m2 / m.J_kg_m2,
        "K": n.K_t_Nm_per_A / m.K_t_Nm_per_A,
        "R_a": n.R_a_ohm / m.R_a_ohm,
        "M_C": q.friction.M_C_Nm / p.friction.M_C_Nm,
        "above_preload": q.spring.above_preload_Nm / p.spring.above_preload_Nm,
        "below_preload": q.spring.below_preload_Nm / p.spring.below_preload_Nm,
        "theta_LH_deg": q.spring.theta_LH_deg - p.spring.theta_LH_deg,
    }


def misses_robust_bound(row: dict[str, Any]) -> bool:
    """Whether a scenario run (a ``etcgen.bench.sil.run_robust`` row) settles later than
    ROBUST_SETTLE_MS or overshoots more than ROBUST_OVERSHOOT_DEG."""
    return bool(
        row["worst_settling_ms"] > ROBUST_SETTLE_MS
        or row["worst_overshoot_deg"] > ROBUST_OVERSHOOT_DEG
    )


def deviation_thirds(
    rows: list[dict[str, Any]], controller: str
) -> dict[str, list[tuple[int, int]]]:
    """Per deviation of DEVIATIONS: (missed, runs) of the controller's scenario runs
    (``misses_robust_bound``) among the draws in the lowest, middle and highest third of that
    deviation (draws ranked by it, ties by draw index), so that a bound missed mostly in one
    third names the parameter the controller is sensitive to."""
    mine = [r for r in rows if r["controller"] == controller]
    value = {name: {r["draw"]: r["plant"][name] for r in mine} for name in DEVIATIONS}
    draws = sorted({r["draw"] for r in mine})
    out: dict[str, list[tuple[int, int]]] = {}
    for name in DEVIATIONS:
        ranked = sorted(draws, key=lambda d: (value[name][d], d))
        n = len(ranked)
        cells = []
        for k in range(3):
            part = set(ranked[k * n // 3 : (k + 1) * n // 3])
            runs = [r for r in mine if r["draw"] in part]
            cells.append((sum(misses_robust_bound(r) for r in runs), len(runs)))
        out[name] = cells
    return out


def describe_corner(index: int) -> str:
    """'J+ K- R+ M-' style label of a corner."""
    return " ".join(f"{n}{'+' if (index >> b) & 1 else '-'}" for b, n in enumerate("JKRM"))


def draw_load(p: ThrottleParams, seed: int) -> float:
    """A load torque of +-LOAD_SHARE M_C (sign drawn)."""
    rng = np.random.default_rng(seed + 10_000)
    return float((1 if rng.random() < 0.5 else -1) * LOAD_SHARE * p.friction.M_C_Nm)
