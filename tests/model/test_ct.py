"""CT throttle model and plant simulator against analytic values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from etcgen.config import load_params
from etcgen.model.ct import CTModel, FrictionMode, Segment
from etcgen.model.plant import ThrottlePlant, simulate_fixed_step
from etcgen.model.sensor import AngleSensor, quantize
from etcgen.model.validation import hold_voltage

P = load_params()


def test_presliding_mode_frequency_and_damping() -> None:
    """Eigenvalues of the presliding mode (eq. 8 substituted) against sqrt(K_f/J) and zeta."""
    m = CTModel(P, armature=False).modes[(FrictionMode.PRESLIDING, Segment.ABOVE)]
    ev = np.linalg.eigvals(m.A)
    osc = ev[np.abs(ev.imag) > 1.0]
    assert len(osc) == 2
    wn = float(np.abs(osc[0]))
    zeta = float(-osc[0].real / wn)
    # the spring slope adds K_s = 0.35e-4 N m/deg -> negligible next to K_f
    k_s = P.spring.above_slope_Nm_per_deg * P.deg_per_motor_rad
    assert wn == pytest.approx(math.sqrt((P.K_f + k_s) / P.motor.J_kg_m2), rel=1e-6)
    c = P.friction.sigma1_Nm_s_per_rad + P.emf_damping
    assert zeta == pytest.approx(c / (2 * math.sqrt((P.K_f + k_s) * P.motor.J_kg_m2)), rel=1e-6)
    assert zeta == pytest.approx(0.70, abs=0.01)


def test_stopping_distance_from_sliding_matches_eq15() -> None:
    """Coasting to rest from sliding with m_app = 0: distance J omega^2 / (2 M_C) motor rad
    (eq. 15 with K_1 and 180/pi). Back-EMF is made negligible by R_a = 100 ohm (0.6 % of M_C at
    20 rad/s) and the spring is held by u, so m_app stays ~0 and the deceleration is M_C / J."""
    p = P.replace("motor", R_a_ohm=100.0)
    th0, w0 = 60.0, 20.0
    u = p.spring_torque(th0) * p.motor.R_a_ohm / (p.motor.K_t_Nm_per_A * p.motor.K_ch)
    plant = ThrottlePlant(p, armature=False)
    plant.x = np.array([w0, th0, P.friction.M_C_Nm])
    t_stop = P.motor.J_kg_m2 * w0 / P.friction.M_C_Nm  # 4 ms
    tr = plant.step(u, duration=t_stop * 1.001)
    assert [name for _, name in tr.events] == ["omega crosses 0 downward"]
    assert tr.events[0][0] == pytest.approx(t_stop, rel=1e-2)
    expected = P.deg_per_motor_rad * P.motor.J_kg_m2 * w0**2 / (2 * P.friction.M_C_Nm)
    assert plant.theta_deg - th0 == pytest.approx(expected, rel=1e-2)


def test_armature_current_follows_T_a() -> None:
    """i_a(t) = i_ss (1 - exp(-t / T_a)) with the rotor held still (J = 1 kg m^2: no back-EMF)."""
    plant = ThrottlePlant(P.replace("motor", J_kg_m2=1.0), armature=True)
    plant.x = np.array([0.0, 0.0, 50.0, 0.0])
    u = 4.0
    plant.step(u, duration=P.T_a)
    i_ss = P.motor.K_ch * u / P.motor.R_a_ohm
    assert plant.x[0] == pytest.approx(i_ss * (1 - math.exp(-1.0)), rel=1e-6)
    assert abs(plant.theta_deg - 50.0) < 1e-6


@pytest.mark.parametrize("theta", [15.0, 30.0, 60.0, 95.0])
def test_friction_holds_inside_band_and_slips_outside(theta: float) -> None:
    """At rest, u inside the friction band holds the plate; 10 % beyond its edge moves it."""
    m = P.motor
    half_band = P.friction.M_C_Nm * m.R_a_ohm / (m.K_t_Nm_per_A * m.K_ch)
    u_mid = hold_voltage(P, theta)
    for u, moves in [
        (u_mid + 0.8 * half_band, False),
        (u_mid - 0.8 * half_band, False),
        (u_mid + 1.1 * half_band, True),
        (u_mid - 1.1 * half_band, True),
    ]:
        plant = ThrottlePlant(P)
        plant.reset_at_rest(theta, u=u_mid)
        for _ in range(60):
            plant.step(u)
        travel = abs(plant.theta_deg - theta)
        if moves:
            assert travel > 1.0, (theta, u)
        else:  # presliding only: at most theta_ps
            assert travel <= P.friction.theta_ps_deg + 1e-9, (theta, u)


@pytest.mark.parametrize("start", [P.travel.theta_min_deg + 0.1, P.travel.theta_max_deg - 0.1])
def test_returns_to_limp_home_with_zero_voltage(start: float) -> None:
    plant = ThrottlePlant(P)
    plant.reset_at_rest(start)
    for _ in range(800):  # 4 s: near LH the net torque is only preload - M_C (10 % of M_C)
        plant.step(0.0)
    assert abs(plant.theta_deg - P.spring.theta_LH_deg) <= P.spring.lh_half_width_deg
    assert abs(plant.omega_rad_s) < 1e-6


def test_stops_are_inelastic_and_hold() -> None:
    plant = ThrottlePlant(P)
    plant.reset_at_rest(90.0)
    for _ in range(40):
        plant.step(4.0)
    assert plant.theta_deg == P.travel.theta_max_deg
    assert plant.omega_rad_s == 0.0


def _run_inputs() -> tuple[np.ndarray, np.ndarray]:
    """A run with sliding, reversals and presliding, away from the stops and the LH band."""
    x0 = CTModel(P).rest_state(50.0, u=hold_voltage(P, 50.0))
    u = np.r_[np.full(3, 2.5), np.full(3, -1.5), np.full(6, 0.6), np.full(3, -0.5)]
    return x0, u


def test_event_simulator_against_fixed_step_convergence() -> None:
    """RK4 with mode re-selection converges to the event-located simulator as h is halved."""
    x0, u = _run_inputs()
    plant = ThrottlePlant(P)
    plant.x = x0.copy()
    ev = [x0.copy()]
    for uk in u:
        plant.step(float(uk))
        ev.append(plant.x.copy())
    ev_a = np.array(ev)
    errs = []
    for h in (2e-5, 1e-5, 5e-6):
        ref = simulate_fixed_step(P, x0, u, h)
        errs.append(float(np.max(np.abs(ref[:, 2] - ev_a[:, 2]))))
    assert errs[2] < errs[1] < errs[0]
    assert errs[2] < 2e-3  # degrees


def test_event_simulator_independent_of_substep() -> None:
    x0, u = _run_inputs()
    finals = []
    for sub in (5e-4, 2.5e-4, 1.25e-4):
        plant = ThrottlePlant(P, substep=sub)
        plant.x = x0.copy()
        for uk in u:
            plant.step(float(uk))
        finals.append(plant.x.copy())
    assert np.allclose(finals[0], finals[2], rtol=0, atol=1e-7)
    assert np.allclose(finals[1], finals[2], rtol=0, atol=1e-7)


def test_sample_trace_records_peaks() -> None:
    plant = ThrottlePlant(P)
    plant.reset_at_rest(40.0, u=hold_voltage(P, 40.0))
    tr = plant.step(5.0)
    # the armature current rises toward (K_ch u - K_v omega)/R_a within the sample
    assert 2.0 < tr.max_abs_current_A < P.motor.K_ch * 5.0 / P.motor.R_a_ohm
    assert tr.max_abs_omega_rad_s == pytest.approx(abs(plant.omega_rad_s), rel=0.05)


def test_sensor_quantisation_noise_outliers_stuck() -> None:
    q = 0.11
    assert quantize(30.06, q) == pytest.approx(q * round(30.06 / q))
    assert abs(quantize(30.0, q) - 30.0) <= q / 2
    assert quantize(30.0, q, offset_deg=0.05) == pytest.approx(q * round(29.95 / q) + 0.05)
    s = AngleSensor(q, outliers={2: 2.0}, stuck=(4, 6))
    reads = [s.read(30.0 + 0.3 * k) for k in range(8)]
    assert reads[2] == pytest.approx(quantize(30.6, q) + 2.0)
    assert reads[4] == reads[5] == reads[6] == reads[3]
    assert reads[7] == pytest.approx(quantize(32.1, q))
    noisy = AngleSensor(q, noise_std_deg=0.05, seed=3)
    vals = np.array([noisy.read(30.0) for _ in range(2000)])
    assert 0.03 < vals.std() < 0.09
