"""The Python control step (UKF + bit-exact model of the C law) in closed loop with the CT plant
and the quantised sensor: outliers, gating during large moves, the load-torque state."""

from __future__ import annotations

import numpy as np
import pytest

from etcgen.bench.metrics import step_metrics
from etcgen.bench.random_refs import random_reference
from etcgen.config import ThrottleParams, load_params
from etcgen.control.step import ControlStep, StepController, artifact_step
from etcgen.model.closed_loop import run
from etcgen.model.plant import ThrottlePlant
from etcgen.model.scenarios import SCENARIOS, Scenario
from etcgen.model.sensor import AngleSensor
from etcgen.synthesis.artifact import ControllerArtifact

#: The shipped parameters (the default artifact is synthesised from their synthesis sections).
P = load_params()
BAND_DEG = 0.155  # the accuracy band: 0.1 deg of the tracking origin + half a quantum


class Recorder:
    """A ControlStep as the harness's Controller, keeping every StepResult."""

    def __init__(self, step: ControlStep) -> None:
        self.s = step
        self.accepted: list[bool] = []
        self.status: list[int] = []

    def init(self, theta_meas_deg: float) -> None:
        self.s.init(theta_meas_deg)

    def step(self, theta_meas_deg: float, ref_deg: float) -> float:
        res = self.s.step(theta_meas_deg, ref_deg)
        self.accepted.append(res.accepted)
        self.status.append(res.status)
        return res.u_volt


def _hold(r: float, seconds: float = 0.6) -> Scenario:
    return Scenario(f"hold{r}", "-", r, (("hold", r, seconds),))


@pytest.mark.parametrize("r", [17.0, 40.0, 80.0])
def test_single_2deg_outlier_barely_moves_the_voltage(
    default_artifact: ControllerArtifact, r: float
) -> None:
    p = artifact_step(default_artifact, params=P).p
    k_out = 80  # after 400 ms at rest
    clean = run(Recorder(artifact_step(default_artifact, params=P)), _hold(r), p)
    sensor = AngleSensor.from_params(p, outliers={k_out: 2.0})
    rec = Recorder(artifact_step(default_artifact, params=P))
    hit = run(rec, _hold(r), p, sensor=sensor)
    assert not rec.accepted[k_out]  # gated out
    assert np.max(np.abs(hit.u - clean.u)) < 0.010


@pytest.mark.parametrize("quanta", [2, 3])
@pytest.mark.parametrize("r", [17.0, 40.0])
def test_outliers_of_a_few_quanta_keep_the_plate_in_band(
    default_artifact: ControllerArtifact, r: float, quanta: int
) -> None:
    p = artifact_step(default_artifact, params=P).p
    k_out = 80
    sensor = AngleSensor.from_params(p, outliers={k_out: quanta * p.sensor.quantum_deg})
    rec = run(Recorder(artifact_step(default_artifact, params=P)), _hold(r), p, sensor=sensor)
    assert np.max(np.abs(rec.theta[k_out - 20 :] - r)) <= BAND_DEG


@pytest.mark.parametrize("name", ["stairs15", "step1_through_lh", "ramp_through_lh"])
def test_no_sample_is_gated_out_during_moves(
    default_artifact: ControllerArtifact, name: str
) -> None:
    rec = Recorder(artifact_step(default_artifact, params=P))
    run(rec, SCENARIOS[name], rec.s.p)
    assert all(rec.accepted), [k for k, a in enumerate(rec.accepted) if not a]


def _with_load_state(art: ControllerArtifact) -> ThrottleParams:
    return P.replace("ukf", load_state=True)


@pytest.mark.parametrize(
    ("r0", "r1"), [(40.0, 40.0), (17.0, 17.0), (40.0, 42.0), (40.0, 38.0), (17.0, 19.0)]
)
def test_load_torque_step_is_rejected_within_100ms(
    default_artifact: ControllerArtifact, r0: float, r1: float
) -> None:
    """A load of 20 % M_C steps in at rest (r0 = r1) or together with a 2-degree reference
    step; with the m_L state on the angle is within the band from 100 ms after the step on."""
    p = _with_load_state(default_artifact)
    step = artifact_step(default_artifact, params=p)
    plant = ThrottlePlant(p)
    plant.reset_at_rest(r0)
    sensor = AngleSensor.from_params(p)
    m_L = 0.2 * p.friction.M_C_Nm
    k_load, n = 100, 220  # the load steps in after 500 ms
    step.init(sensor.read(plant.theta_deg))
    theta = []
    for k in range(n):
        meas = sensor.read(plant.theta_deg) if k > 0 else plant.theta_deg
        u = step.step(meas, r1 if k >= k_load else r0).u_volt
        plant.step(u, m_L=m_L if k >= k_load else 0.0)
        theta.append(plant.theta_deg)
    after = np.abs(np.array(theta[k_load + 20 :]) - r1)  # from 100 ms after the step on
    assert np.max(after) <= BAND_DEG
    assert np.all(np.isfinite(step.ukf.x_si))
    if r1 != r0:  # the load is observable on a moving plate (at rest friction absorbs it):
        assert 0.5 * m_L <= step.ukf.x_si[3] <= 2.0 * m_L  # its sign and size are identified


def test_friction_share_takes_up_a_slick_throttle(default_artifact: ControllerArtifact) -> None:
    """A throttle whose friction is a quarter below the file's, with the load terms m_L and d_f
    on: on three seeded random references no step overshoots by more than 0.2 deg (Sec. II-A
    demand 2 off the nominal plant), and d_f^ ends near the throttle's -0.25."""
    slick = P.replace("friction", M_C_Nm=0.75 * P.friction.M_C_Nm)
    p = P.replace("ukf", load_state=True, friction_state=True)
    p = p.replace("authority", rest_samples=0).replace("prefilter", rest_samples=4)
    for seed in (1, 2, 3):
        step = artifact_step(default_artifact, params=p)
        rec = run(StepController(step), random_reference(p, seed), p, slick)
        overshoots = [round(m.overshoot_deg, 3) for m in step_metrics(rec)]
        assert max(overshoots) <= 0.2, (seed, overshoots)
        assert step.ukf.i_fric is not None
        assert -0.32 <= step.ukf.x_si[step.ukf.i_fric] <= -0.18, seed
