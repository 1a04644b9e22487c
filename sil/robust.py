"""Seeded plant draws for robustness (SIL issue, item 6): the simulated plant differs from the
design the controller was made for."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from etcgen.config import ConfigError, ThrottleParams

REL_MOTOR = 0.2  # +-20 % on J, K_t = K_v (one factor), R_a and M_C
REL_SPRING = 0.1  # +-10 % on the spring torques
LH_SHIFT_DEG = 0.2  # +-0.2 deg on theta_LH
LOAD_SHARE = 0.2  # load-torque steps of +-20 % of M_C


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


def describe_corner(index: int) -> str:
    """'J+ K- R+ M-' style label of a corner."""
    return " ".join(f"{n}{'+' if (index >> b) & 1 else '-'}" for b, n in enumerate("JKRM"))


def draw_load(p: ThrottleParams, seed: int) -> float:
    """A load torque of +-LOAD_SHARE M_C (sign drawn)."""
    rng = np.random.default_rng(seed + 10_000)
    return float((1 if rng.random() < 0.5 else -1) * LOAD_SHARE * p.friction.M_C_Nm)
