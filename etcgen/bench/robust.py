"""The production and temperature spread of a throttle, as data: seeded draws of a plant that
differs from the design the controller was made for (Sec. II-A demand 5: robust to production
deviations, external conditions and ageing), each factor alone at each edge of its range, and
the corners of the motor box.

A drawn throttle is a ``ThrottleParams`` of the plant plus a constant load torque (airflow on
the plate, motor side). ``draw_throttle`` is public: an identification bench draws its unknown
plants with it too.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from etcgen.config import ConfigError, ThrottleParams, params_from_dict

#: Load-torque steps of the named scenarios: +-LOAD_SHARE M_C (sign drawn) from a fixed instant.
LOAD_SHARE = 0.2
#: The robustness bound on every scenario run: settling (Sec. II-A demand 1), overshoot (demand 2).
ROBUST_SETTLE_MS, ROBUST_OVERSHOOT_DEG = 100.0, 0.2


@dataclass(frozen=True)
class Spread:
    """Ranges of the plant's deviations from its parameter file; every factor is drawn
    uniformly and independently. Factors multiply the file's value; ``theta_LH_deg`` is a
    shift in degrees and ``load_Nm`` the constant load torque (motor side) in N m.

    - R_a: copper from -40 to +130 degC; K = K_t = K_v (one factor): magnets warm or cold;
    - J: production; M_C: grease temperature and wear; sigma_1: presliding damping;
    - the two spring preloads and the two slopes: production, each drawn on its own;
    - theta_LH: the limp-home stop's production tolerance; load: airflow on the plate.
    """

    R_a: tuple[float, float] = (0.85, 1.35)
    K: tuple[float, float] = (0.88, 1.05)
    J: tuple[float, float] = (0.9, 1.15)
    M_C: tuple[float, float] = (0.75, 1.2)
    preload: tuple[float, float] = (0.9, 1.1)
    slope: tuple[float, float] = (0.85, 1.15)
    sigma1: tuple[float, float] = (0.5, 1.5)
    theta_LH_deg: tuple[float, float] = (-0.25, 0.25)
    load_Nm: tuple[float, float] = (-0.0008, 0.0008)

    #: the fields that are factors (a positive range), the others are additive
    FACTORS = ("R_a", "K", "J", "M_C", "preload", "slope", "sigma1")

    def ranges(self) -> dict[str, tuple[float, float]]:
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    def check(self, p: ThrottleParams) -> None:
        """Raise ConfigError naming the field and the allowed range if a range is empty, a
        factor not positive, or an edge of the spread a throttle that the spring could not
        return to limp-home (a preload at or below M_C): M_C's upper edge against both
        preloads at their upper edge, the preloads' lower edge against M_C's lower edge."""
        for name, (lo, hi) in self.ranges().items():
            if not (np.isfinite(lo) and np.isfinite(hi)) or lo > hi:
                raise ConfigError(
                    f"spread.{name} = [{lo}, {hi}]: an empty range; allowed: lo <= hi"
                )
            if name in self.FACTORS and lo <= 0.0:
                raise ConfigError(f"spread.{name} = [{lo}, {hi}]: factors must be > 0")
        preload = min(p.spring.above_preload_Nm, p.spring.below_preload_Nm)
        M_C = p.friction.M_C_Nm
        top = self.preload[1] * preload / M_C
        if self.M_C[1] >= top:
            raise ConfigError(
                f"spread.M_C upper edge {self.M_C[1]}: M_C would reach the spring preload at "
                f"its upper edge ({self.preload[1]} x {preload:g} N m); allowed: < {top:.4g}"
            )
        bottom = M_C * self.M_C[0] / preload
        if self.preload[0] <= bottom:
            raise ConfigError(
                f"spread.preload lower edge {self.preload[0]}: the preload would not exceed M_C "
                f"at its lower edge ({self.M_C[0]} x {M_C:g} N m); allowed: > {bottom:.4g}"
            )


DEFAULT_SPREAD = Spread()


@dataclass(frozen=True)
class Throttle:
    """A throttle of the spread: its parameters and its constant load torque (motor side, N m,
    acting all the time, at rest too)."""

    params: ThrottleParams
    m_L_Nm: float = 0.0


#: The factors one draw sets, in draw order: name, the Spread range it comes from.
_DRAWN = (
    ("R_a", "R_a"),
    ("K", "K"),
    ("J", "J"),
    ("M_C", "M_C"),
    ("above_preload", "preload"),
    ("below_preload", "preload"),
    ("above_slope", "slope"),
    ("below_slope", "slope"),
    ("sigma1", "sigma1"),
    ("theta_LH_deg", "theta_LH_deg"),
    ("load_Nm", "load_Nm"),
)
#: The deviations of a drawn plant that ``plant_deviation`` reports (the drawn names).
DEVIATIONS = tuple(name for name, _ in _DRAWN)
_NOMINAL = {name: (0.0 if name in ("theta_LH_deg", "load_Nm") else 1.0) for name in DEVIATIONS}


def apply_deviation(p: ThrottleParams, d: dict[str, float]) -> Throttle:
    """The throttle whose deviations from p are ``d`` (keys of DEVIATIONS; missing: nominal).
    Raises ConfigError if the result is not a valid parameter set."""
    v = {**_NOMINAL, **d}
    unknown = set(d) - set(DEVIATIONS)
    if unknown:
        raise ValueError(f"unknown deviations {sorted(unknown)}; allowed: {', '.join(DEVIATIONS)}")
    data = p.to_dict()
    m, f, s = data["motor"], data["friction"], data["spring"]
    s["above_preload_Nm"] *= v["above_preload"]
    s["below_preload_Nm"] *= v["below_preload"]
    s["above_slope_Nm_per_deg"] *= v["above_slope"]
    s["below_slope_Nm_per_deg"] *= v["below_slope"]
    s["theta_LH_deg"] += v["theta_LH_deg"]
    m["J_kg_m2"] *= v["J"]
    m["K_t_Nm_per_A"] *= v["K"]
    m["K_v_V_s_per_rad"] *= v["K"]
    m["R_a_ohm"] *= v["R_a"]
    f["M_C_Nm"] *= v["M_C"]
    f["sigma1_Nm_s_per_rad"] *= v["sigma1"]
    q = params_from_dict(data)  # one validation of the whole set
    return Throttle(q, float(v["load_Nm"]))


def admissible(p: ThrottleParams) -> bool:
    """Whether the spring returns the plate to limp-home: both preloads above M_C."""
    return min(p.spring.above_preload_Nm, p.spring.below_preload_Nm) > p.friction.M_C_Nm


def draw_throttle(
    p: ThrottleParams,
    rng: np.random.Generator,
    spread: Spread = DEFAULT_SPREAD,
    max_tries: int = 100,
) -> Throttle:
    """One throttle of the spread around the design p: every factor uniform and independent,
    redrawn (all of it) while a preload is at or below the drawn M_C or the parameter file's
    own checks fail."""
    spread.check(p)
    r = spread.ranges()
    for _ in range(max_tries):
        d = {name: float(rng.uniform(*r[key])) for name, key in _DRAWN}
        try:
            t = apply_deviation(p, d)
        except ConfigError:
            continue
        if admissible(t.params):
            return t
    raise RuntimeError(f"no admissible throttle in {max_tries} draws of the spread")


def draw_plant(p: ThrottleParams, seed: int, spread: Spread = DEFAULT_SPREAD) -> Throttle:
    """Draw number ``seed`` of the spread (its own seeded generator)."""
    return draw_throttle(p, np.random.default_rng(seed), spread)


#: The factors of the edge cases: name, the drawn deviations it sets together.
EDGE_FACTORS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("R_a", ("R_a",)),
    ("K", ("K",)),
    ("J", ("J",)),
    ("M_C", ("M_C",)),
    ("preload", ("above_preload", "below_preload")),
    ("slope", ("above_slope", "below_slope")),
    ("sigma1", ("sigma1",)),
    ("theta_LH_deg", ("theta_LH_deg",)),
    ("load_Nm", ("load_Nm",)),
)
#: The edge cases: each factor alone at its lower ("-") and upper ("+") edge.
EDGES = tuple(f"{name}{side}" for name, _ in EDGE_FACTORS for side in "-+")


def edge_deviation(label: str, spread: Spread = DEFAULT_SPREAD) -> dict[str, float]:
    """The deviations of edge ``label`` (one of EDGES, e.g. "R_a+"): the factor at that edge,
    the rest nominal, except where the edge alone would leave a preload at or below M_C: M_C's
    upper edge takes both preloads at their upper edge, the preloads' lower edge M_C's lower
    edge (the admissible throttles nearest to the edge)."""
    if label not in EDGES:
        raise ValueError(f"unknown edge {label!r}; allowed: {', '.join(EDGES)}")
    name, side = label[:-1], label[-1]
    r = spread.ranges()
    k = 0 if side == "-" else 1
    d = {dev: r[name][k] for dev in dict(EDGE_FACTORS)[name]}
    if label == "M_C+":
        d.update(above_preload=spread.preload[1], below_preload=spread.preload[1])
    if label == "preload-":
        d["M_C"] = spread.M_C[0]
    return d


def edge_plant(p: ThrottleParams, label: str, spread: Spread = DEFAULT_SPREAD) -> Throttle:
    """The throttle of edge ``label`` (``edge_deviation``); ConfigError if not admissible."""
    spread.check(p)
    t = apply_deviation(p, edge_deviation(label, spread))
    if not admissible(t.params):
        raise ConfigError(f"edge {label}: a preload at or below M_C (spread and file disagree)")
    return t


#: The corners of the motor box (J, K_t = K_v, R_a, M_C) at the spread's edges: 16 plants, bit
#: b of the index set for the upper edge of factor b. The uniform draws seldom come near them.
N_CORNERS = 16
_CORNER_FACTORS = ("J", "K", "R_a", "M_C")


def corner_plant(p: ThrottleParams, index: int, spread: Spread = DEFAULT_SPREAD) -> Throttle:
    """Corner ``index`` (0 .. N_CORNERS - 1) of the motor box, the rest as designed, except that
    at M_C's upper edge both preloads take their upper edge (as ``edge_deviation``)."""
    if not 0 <= index < N_CORNERS:
        raise ValueError(f"corner index {index}: allowed range [0, {N_CORNERS - 1}]")
    r = spread.ranges()
    d = {n: r[n][(index >> b) & 1] for b, n in enumerate(_CORNER_FACTORS)}
    if (index >> 3) & 1:
        d.update(above_preload=spread.preload[1], below_preload=spread.preload[1])
    return apply_deviation(p, d)


def describe_corner(index: int) -> str:
    """'J+ K- R+ M-' style label of a corner."""
    return " ".join(f"{n}{'+' if (index >> b) & 1 else '-'}" for b, n in enumerate("JKRM"))


def plant_deviation(p: ThrottleParams, t: Throttle | ThrottleParams) -> dict[str, float]:
    """How throttle t deviates from the design p: the factors (t's value over p's; K for
    K_t = K_v), the shift of theta_LH (deg) and the constant load (N m); keys ``DEVIATIONS``."""
    q, m_L = (t.params, t.m_L_Nm) if isinstance(t, Throttle) else (t, 0.0)
    m, n, s, z = p.motor, q.motor, p.spring, q.spring
    return {
        "R_a": n.R_a_ohm / m.R_a_ohm,
        "K": n.K_t_Nm_per_A / m.K_t_Nm_per_A,
        "J": n.J_kg_m2 / m.J_kg_m2,
        "M_C": q.friction.M_C_Nm / p.friction.M_C_Nm,
        "above_preload": z.above_preload_Nm / s.above_preload_Nm,
        "below_preload": z.below_preload_Nm / s.below_preload_Nm,
        "above_slope": z.above_slope_Nm_per_deg / s.above_slope_Nm_per_deg,
        "below_slope": z.below_slope_Nm_per_deg / s.below_slope_Nm_per_deg,
        "sigma1": q.friction.sigma1_Nm_s_per_rad / p.friction.sigma1_Nm_s_per_rad,
        "theta_LH_deg": z.theta_LH_deg - s.theta_LH_deg,
        "load_Nm": m_L,
    }


def draw_load(p: ThrottleParams, seed: int) -> float:
    """The load-torque step of draw ``seed``: +-LOAD_SHARE M_C (sign drawn)."""
    rng = np.random.default_rng(seed + 10_000)
    return float((1 if rng.random() < 0.5 else -1) * LOAD_SHARE * p.friction.M_C_Nm)


def misses_robust_bound(row: dict[str, Any]) -> bool:
    """Whether a scenario run (a ``etcgen.bench.sil.run_robust`` row) settles later than
    ROBUST_SETTLE_MS or overshoots more than ROBUST_OVERSHOOT_DEG."""
    return bool(
        row["worst_settling_ms"] > ROBUST_SETTLE_MS
        or row["worst_overshoot_deg"] > ROBUST_OVERSHOOT_DEG
    )


def deviation_thirds(
    rows: Sequence[dict[str, Any]],
    controller: str,
    miss: Any = None,
    names: Sequence[str] = DEVIATIONS,
) -> dict[str, list[tuple[int, int]]]:
    """Per deviation: (missed, counted) of the controller's rows among the draws in the lowest,
    middle and highest third of that deviation (draws ranked by it, ties by draw index), so
    that misses mostly in one third name the parameter the controller is sensitive to. A row
    counts ``miss(row)`` misses of ``row["n"]`` (default: one run, ``misses_robust_bound``)."""
    if miss is None:

        def miss(r: dict[str, Any]) -> int:
            return int(misses_robust_bound(r))

    mine = [r for r in rows if r["controller"] == controller]
    draws = sorted({r["draw"] for r in mine})
    out: dict[str, list[tuple[int, int]]] = {}
    for name in names:
        value = {r["draw"]: r["plant"][name] for r in mine}
        ranked = sorted(draws, key=lambda d: (value[d], d))
        n = len(ranked)
        cells = []
        for k in range(3):
            part = set(ranked[k * n // 3 : (k + 1) * n // 3])
            runs = [r for r in mine if r["draw"] in part]
            cells.append((sum(miss(r) for r in runs), sum(int(r.get("n", 1)) for r in runs)))
        out[name] = cells
    return out
