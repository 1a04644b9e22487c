"""Fault cases of the SIL bench: what the controller meets in a car besides a
nominal plant. Each case is a base scenario plus one fault; ``run_faults`` runs every case with
every controller and measures, next to the usual step metrics, what the fault is about:

* ``outliers``: sensor spikes of 3..10 quanta on one sample in 25; measured: the largest
  deviation of theta from the fault-free run;
* ``noise``: Gaussian sensor noise sigma = 0.05 deg before the quantiser; the same, and the
  step metrics and u ringing;
* ``stuck_sensor``: the reading frozen for 100 ms (the plate at rest after a step); the same,
  and the final error;
* ``supply_drop``: chopper gain K_ch -20 % (battery sag); step metrics and limits (the
  time-optimal controller with the m_L state on, as off the nominal plant);
* ``power_loss``: the motor gets 0 V from 0.4 s on; the time until the plate rests within
  LH +- 0.5 deg.

Seeded: the same parameters give the same runs.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from etcgen.config import ThrottleParams
from etcgen.model.closed_loop import Record, run
from etcgen.model.scenarios import SCENARIOS
from etcgen.model.sensor import AngleSensor

FAULT_SEED = 7
OUTLIER_EVERY = 25  # samples
OUTLIER_QUANTA = (3, 10)
NOISE_STD_DEG = 0.05
STUCK_S = (0.2, 0.3)  # the reading is frozen over this window (the first step at 0.1 s)
SUPPLY_GAIN = 0.8
POWER_LOSS_AT_S = 0.4
LH_BAND_DEG = 0.5


@dataclass(frozen=True)
class FaultCase:
    name: str
    scenario: str
    what: str
    noise_std_deg: float = 0.0
    outliers: bool = False
    stuck_s: tuple[float, float] | None = None
    supply_gain: float = 1.0
    power_loss_at_s: float | None = None
    load_state: bool = False  # the time-optimal controller with the UKF's m_L state


FAULTS: dict[str, FaultCase] = {
    f.name: f
    for f in (
        FaultCase("outliers", "stairs2_above_lh", "sensor spikes of 3-10 quanta", outliers=True),
        FaultCase("noise", "square2_below_lh", "sensor noise 0.05 deg", NOISE_STD_DEG),
        FaultCase("stuck_sensor", "step1_through_lh", "reading frozen 100 ms", stuck_s=STUCK_S),
        FaultCase(
            "supply_drop", "stairs15", "K_ch -20 %", supply_gain=SUPPLY_GAIN, load_state=True
        ),
        FaultCase("power_loss", "stairs2_above_lh", "0 V from 0.4 s", power_loss_at_s=0.4),
    )
}


def sensor_for(case: FaultCase, p: ThrottleParams, n_samples: int) -> AngleSensor:
    rng = np.random.default_rng(FAULT_SEED)
    outliers: dict[int, float] = {}
    if case.outliers:
        at = np.arange(OUTLIER_EVERY, n_samples, OUTLIER_EVERY)
        size = rng.integers(OUTLIER_QUANTA[0], OUTLIER_QUANTA[1] + 1, at.size)
        sign = rng.choice([-1.0, 1.0], at.size)
        outliers = {
            int(k): float(s * m * p.sensor.quantum_deg)
            for k, s, m in zip(at, sign, size, strict=True)
        }
    stuck = None
    if case.stuck_s is not None:
        stuck = (round(case.stuck_s[0] / p.T), round(case.stuck_s[1] / p.T))
    noise = case.noise_std_deg or p.sensor.noise_std_deg
    return AngleSensor(
        p.sensor.quantum_deg, p.sensor.offset_deg, noise, FAULT_SEED, outliers, stuck
    )


def plant_for(case: FaultCase, p: ThrottleParams) -> ThrottleParams | None:
    if case.supply_gain == 1.0:
        return None
    return p.replace("motor", K_ch=p.motor.K_ch * case.supply_gain)


def lh_return_s(rec: Record, p: ThrottleParams, from_s: float) -> float:
    """Time after ``from_s`` until the plate enters LH +- LH_BAND_DEG and stays (inf: never)."""
    k0 = round(from_s / rec.T)
    off = np.abs(rec.theta[k0:] - p.spring.theta_LH_deg) > LH_BAND_DEG
    if off[-1]:
        return float("inf")
    idx = np.flatnonzero(off)
    return float((idx[-1] + 1) * rec.T) if idx.size else 0.0


@dataclass
class FaultResult:
    case: str
    controller: str
    summary: dict[str, Any]
    extra: dict[str, float] = field(default_factory=dict)


def run_case(case: FaultCase, name: str, ctrl: Any, p: ThrottleParams) -> FaultResult:
    """One fault case with one controller (``ctrl`` a harness Controller)."""
    from etcgen.bench.sil import run_one

    sc = SCENARIOS[case.scenario]
    n = len(sc.reference(p.T))
    sensor = sensor_for(case, p, n)
    res = run_one(
        name, ctrl, sc, p, plant_for(case, p), sensor, power_loss_from_s=case.power_loss_at_s
    )
    s = res.summary()
    extra: dict[str, float] = {"max_abs_u_V": float(np.abs(res.record.u).max())}
    if case.outliers or case.noise_std_deg or case.stuck_s is not None:
        clean = run(ctrl, sc, p)  # the same controller and reference, a fault-free sensor
        extra["max_theta_dev_from_clean_deg"] = float(np.abs(res.record.theta - clean.theta).max())
    if case.power_loss_at_s is not None:
        extra["lh_return_ms"] = 1e3 * lh_return_s(res.record, p, case.power_loss_at_s)
        extra["final_theta_deg"] = float(res.record.theta[-1])
    extra["final_err_deg"] = float(abs(res.record.theta[-1] - res.record.r[-1]))
    return FaultResult(case.name, name, s, extra)


def run_faults(
    names: list[str], art: Any, p: ThrottleParams, cases: list[str] | None = None
) -> list[FaultResult]:
    """Every case (or ``cases``) with the controllers ``names`` (optimal, pid). The time-optimal
    controller runs as shipped for the sensor faults and the power loss; for the supply drop,
    a plant deviation, with the m_L state on as in the robustness runs."""
    from etcgen.bench.sil import make_controllers, robust_controllers

    todo = list(FAULTS) if cases is None else cases
    unknown = [c for c in todo if c not in FAULTS]
    if unknown:
        raise ValueError(f"unknown fault case(s) {unknown}; allowed: {', '.join(FAULTS)}")
    built: dict[bool, dict[str, Any]] = {}
    out = []
    for c in todo:
        case = FAULTS[c]
        if case.load_state not in built:
            make = robust_controllers if case.load_state else make_controllers
            built[case.load_state] = make(names, art, p)
        out += [run_case(case, n, ctrl, p) for n, ctrl in built[case.load_state].items()]
    return out


def fault_table(results: list[FaultResult]) -> str:
    from etcgen.bench.sil import METRIC_HEAD, metric_cells

    head = f"{'fault':<13} {'ctrl':<4} {METRIC_HEAD}  fault figures"
    lines = [head, "-" * len(head)]
    for r in results:
        extra = ", ".join(f"{k} {v:.3g}" for k, v in r.extra.items())
        lines.append(f"{r.case:<13} {r.controller:<4} {metric_cells(r.summary)}  {extra}")
    return "\n".join(lines)
