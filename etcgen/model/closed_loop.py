"""Closed loop of a controller and the CT plant: only the quantised angle reaches the controller,
its voltage is held over the sample, every signal is recorded."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from etcgen.config import ThrottleParams
from etcgen.model.plant import ThrottlePlant
from etcgen.model.scenarios import Scenario
from etcgen.model.sensor import AngleSensor

Array = NDArray[np.float64]


class Controller(Protocol):
    def init(self, theta_meas_deg: float) -> None: ...
    def step(self, theta_meas_deg: float, ref_deg: float) -> float: ...


@dataclass(frozen=True)
class Record:
    """One closed-loop run; arrays per sample k (theta at the sample instant, before u_k)."""

    T: float
    r: Array
    theta: Array
    theta_meas: Array
    u: Array
    omega: Array
    max_abs_current: Array  # over the held interval after sample k, every integration step
    max_abs_omega: Array

    @property
    def t(self) -> Array:
        return np.asarray(self.T * np.arange(len(self.r)), dtype=float)


def run(
    controller: Controller,
    scenario: Scenario,
    params: ThrottleParams,
    plant_params: ThrottleParams | None = None,
    sensor: AngleSensor | None = None,
    m_L_Nm: float = 0.0,
    load_from_s: float = 0.0,
    power_loss_from_s: float | None = None,
    plant: ThrottlePlant | None = None,
) -> Record:
    """Run ``scenario``; the plant may have other parameters than the design (robustness). The
    load torque ``m_L_Nm`` acts from ``load_from_s`` on (a load step; 0: from the start). From
    ``power_loss_from_s`` on the motor gets 0 V whatever the controller asks (a power loss).
    ``plant``: the plant to drive (reset at rest at the scenario's start; default: a new one
    of ``plant_params``), e.g. one a diagnostic estimator reads the true state of."""
    pp = params if plant_params is None else plant_params
    r = scenario.reference(params.T)
    plant = ThrottlePlant(pp) if plant is None else plant
    plant.reset_at_rest(scenario.start_deg)
    sensor = AngleSensor.from_params(pp) if sensor is None else sensor
    rec: dict[str, list[float]] = {k: [] for k in ("th", "meas", "u", "w", "imax", "wmax")}
    meas = sensor.read(plant.theta_deg)
    controller.init(meas)
    for k, ref in enumerate(r):
        if k > 0:
            meas = sensor.read(plant.theta_deg)
        u = controller.step(meas, float(ref))
        if power_loss_from_s is not None and k * params.T >= power_loss_from_s:
            u = 0.0
        rec["th"].append(plant.theta_deg)
        rec["meas"].append(meas)
        rec["w"].append(plant.omega_rad_s)
        tr = plant.step(u, m_L=m_L_Nm if k * params.T >= load_from_s else 0.0)
        rec["u"].append(u)
        rec["imax"].append(tr.max_abs_current_A)
        rec["wmax"].append(tr.max_abs_omega_rad_s)
    a = {k: np.array(v) for k, v in rec.items()}
    return Record(params.T, r, a["th"], a["meas"], a["u"], a["w"], a["imax"], a["wmax"])
