"""UKF on the CT plant with the quantised angle (the Python reference)."""

from __future__ import annotations

import numpy as np
import pytest

from etcgen.config import ThrottleParams, load_params
from etcgen.estimation.ukf import ThrottleUKF, ukf_model_params
from etcgen.model.plant import ThrottlePlant
from etcgen.model.pwa import PWAModel
from etcgen.model.sensor import AngleSensor, quantize
from etcgen.model.validation import hold_voltage

P = load_params()
MODEL = PWAModel(ukf_model_params(P))  # the model the filter uses by default


def run(plant: ThrottlePlant, f: ThrottleUKF, sensor: AngleSensor, us: list[float]) -> dict:
    """Closed over the filter only (open-loop inputs): the order of etc_step (update, predict)."""
    rec: dict[str, list[float]] = {"w_err": [], "th_err": [], "w": [], "rejected": []}
    for u in us:
        r = f.update(sensor.read(plant.theta_deg))
        rec["w_err"].append(f.x_si[0] - plant.omega_rad_s)
        rec["th_err"].append(f.x_si[1] - plant.theta_deg)
        rec["w"].append(plant.omega_rad_s)
        rec["rejected"].append(not r.accepted)
        f.predict(u)
        plant.step(u)
    return rec


def test_rest_estimate_within_quantisation() -> None:
    """200 seeded rest positions: theta-hat error RMS <= 0.035 deg, max <= 0.06 deg."""
    rng = np.random.default_rng(2026)
    errs = []
    while len(errs) < 200:
        th = float(rng.uniform(13.5, 102.5))
        if abs(th - P.spring.theta_LH_deg) < 0.3:
            continue  # rest positions near LH need a holding voltage inside the narrow band
        u = hold_voltage(P, th) + float(rng.uniform(-0.2, 0.2))
        plant = ThrottlePlant(P)
        plant.reset_at_rest(th, u=u)
        sensor = AngleSensor.from_params(P)
        f = ThrottleUKF(P, MODEL)
        f.init(sensor.read(th), u)
        rec = run(plant, f, sensor, [u] * 20)
        errs.append(rec["th_err"][-1])
    e = np.array(errs)
    assert np.sqrt(np.mean(e**2)) <= 0.035
    assert np.max(np.abs(e)) <= 0.06


@pytest.mark.parametrize(("theta", "sign"), [(40.0, 1.0), (60.0, -1.0), (16.0, 1.0)])
def test_speed_estimate_during_a_2deg_move(theta: float, sign: float) -> None:
    """A 2-degree move (accelerate, brake, hold): omega-hat error within 10 % of the peak speed,
    and no sample is gated out while the plate moves."""
    u0 = hold_voltage(P, theta)
    target = theta + 2.0 * sign
    us = [u0] * 5 + [u0 + 1.4 * sign] * 2 + [u0 - 1.1 * sign] + [hold_voltage(P, target)] * 30
    plant = ThrottlePlant(P)
    plant.reset_at_rest(theta, u=u0)
    sensor = AngleSensor.from_params(P)
    f = ThrottleUKF(P, MODEL)
    f.init(sensor.read(theta), u0)
    rec = run(plant, f, sensor, us)
    peak = np.max(np.abs(rec["w"]))
    assert abs(plant.theta_deg - theta) > 1.0  # it really moved
    assert np.max(np.abs(rec["w_err"])) <= 0.1 * peak
    assert not any(rec["rejected"])


#: A known behaviour of the default filter (ukf.slide_omega_rad_s = 0).
SLIDING_LAG = (
    "UKF: m_f's process noise spreads the sigma points of a sliding mean across M_C; those below "
    "it fall into breakaway cells (switch at T/(2n), presliding damping until then), so omega-hat "
    "lags a fast move; ukf.slide_omega_rad_s removes the lag (the case below), but the lag is a "
    "braking reserve on weaker motors, so it is off (docs/results.md, settings not adopted)"
)


def _sliding_fast_error(p: object, theta: float, u: float) -> float:
    """Mean omega-hat error over samples 5.. of a fast move at a constant voltage (50-150 rad/s,
    inside the model's speed box)."""
    plant = ThrottlePlant(P)
    plant.reset_at_rest(theta)
    sensor = AngleSensor.from_params(P)
    f = ThrottleUKF(p, MODEL)  # type: ignore[arg-type]
    f.init(sensor.read(theta), 0.0)
    rec = run(plant, f, sensor, [u] * 18)
    w = np.abs(rec["w"][5:])
    assert 50.0 <= w.min() and w.max() <= 150.0  # sliding fast, inside the model's box
    assert not any(rec["rejected"])
    return float(np.mean(rec["w_err"][5:]))


FAST_MOVES = [(30.0, 1.75), (35.0, 1.3)]


#: Ratchet of the default filter's lag on FAST_MOVES (mean omega-hat error, rad/s): the figures
#: measured with the shipped filter are the bounds, so a larger lag fails; the target is no
#: systematic lag (within 1 rad/s, the speed quantum of the angle being 7.7 rad/s).
SLIDING_LAG_BOUND = {(30.0, 1.75): 3.53, (35.0, 1.3): 1.56}
SLIDING_LAG_TARGET = 1.0


@pytest.mark.parametrize(("theta", "u"), FAST_MOVES)
def test_speed_lag_while_sliding_fast_holds_its_ratchet(theta: float, u: float) -> None:
    """Once the plate slides, omega-hat lags by no more than today's figure (SLIDING_LAG: the
    target SLIDING_LAG_TARGET is not met by the default filter)."""
    assert abs(_sliding_fast_error(P, theta, u)) <= SLIDING_LAG_BOUND[(theta, u)]


@pytest.mark.parametrize(("theta", "u"), FAST_MOVES)
def test_sliding_sigma_points_share_m_f_above_the_slide_speed(theta: float, u: float) -> None:
    """With ukf.slide_omega_rad_s on, the same moves have no lag for the 3-state filter; without
    it that filter lags (negative mean error: omega-hat below the plate's speed)."""
    assert P.ukf.slide_omega_rad_s == 0.0  # off by default
    p3 = P.replace("ukf", load_state=False)  # the 3-state filter (m_L takes up part of the lag)
    assert _sliding_fast_error(p3.replace("ukf", slide_omega_rad_s=60.0), theta, u) == (
        pytest.approx(0.0, abs=1.0)
    )
    assert abs(_sliding_fast_error(p3, theta, u)) > 1.0


@pytest.mark.parametrize(
    ("nu", "Sz"),
    [
        (0.0, 0.02**2),
        (0.03, 0.02**2),
        (-0.08, 0.03**2),
        (0.12, 0.05**2),
        (0.0, 0.2**2),
        (0.0, 0.3**2),
    ],
)
def test_cell_moments_are_those_of_the_truncated_normal(nu: float, Sz: float) -> None:
    """The quantised update's shift and variance against scipy's truncated normal (the prior
    N(0, Sz) of the reading's error on the cell [nu - q/2, nu + q/2])."""
    from scipy.stats import truncnorm

    q = P.sensor.quantum_deg
    f = ThrottleUKF(P.replace("ukf", quantised_update=True), MODEL)
    sd = np.sqrt(Sz)
    cell = f._cell_moments(nu, Sz)
    if sd > 2.0 * q:  # a wide prior: the Gaussian update is used
        assert cell is None
        return
    assert cell is not None
    mean, var = truncnorm.stats((nu - q / 2) / sd, (nu + q / 2) / sd, scale=sd, moments="mv")
    assert cell[0] == pytest.approx(float(mean), abs=1e-9)
    assert cell[1] == pytest.approx(float(var), rel=1e-6, abs=1e-12)


def test_quantised_update_keeps_a_prediction_the_reading_explains() -> None:
    """At rest with a narrow prior inside the reading's cell, the cell update moves the angle
    less than the Gaussian q^2/12 update and keeps the variance within the cell's; a reading
    two cells away is still taken (it falls back to the Gaussian update)."""
    q = P.sensor.quantum_deg
    y = quantize(30.0, q)
    moved = {}
    for on in (False, True):
        f = ThrottleUKF(P.replace("ukf", quantised_update=on), MODEL)
        f.init(y + 0.03, 0.0)  # the estimate 0.03 deg above the cell centre
        f.P[1, 1] = 0.015**2
        f.update(y)
        moved[on] = abs(float(f.x_si[1]) - (y + 0.03))
        assert 0.0 < float(f.P[1, 1]) < q * q / 12.0
    assert moved[True] < 0.5 * moved[False]
    f = ThrottleUKF(P.replace("ukf", quantised_update=True), MODEL)
    f.init(y, 0.0)
    f.P[1, 1] = 0.05**2
    assert f.update(y + 2 * q).accepted and float(f.x_si[1]) > y + q


def test_single_outlier_is_gated_at_rest() -> None:
    th = 35.0
    u = hold_voltage(P, th)
    plant = ThrottlePlant(P)
    plant.reset_at_rest(th, u=u)
    f = ThrottleUKF(P, MODEL)
    f.init(quantize(th, P.sensor.quantum_deg), u)
    sensor = AngleSensor.from_params(P, outliers={15: 2.0})
    rec = run(plant, f, sensor, [u] * 30)
    assert rec["rejected"][15] and sum(rec["rejected"]) == 1
    assert abs(rec["th_err"][16]) <= 0.06


@pytest.mark.parametrize("theta_hat", [34.8, 35.02, 35.3])
def test_anchor_at_rest_zeroes_omega_and_clamps_theta(theta_hat: float) -> None:
    """omega^ := 0; theta^ is clamped into [reading - h, reading + h] (kept where inside);
    m_f^ and the covariance are untouched."""
    f = ThrottleUKF(P, MODEL)
    f.init(35.0)
    f.z[0], f.z[1], f.z[2] = 12.0, theta_hat, 3.0
    P_before, m_f_before = f.P.copy(), float(f.z[2])
    f.anchor_at_rest(35.0, 0.055)
    assert f.z[0] == 0.0
    assert f.z[1] == pytest.approx(min(max(theta_hat, 34.945), 35.055))
    assert float(f.z[2]) == m_f_before
    np.testing.assert_array_equal(f.P, P_before)


def test_sustained_disagreement_is_reacquired_not_locked_out() -> None:
    """The filter believes the plate 1 deg off (a stuck reading released, a missed move): the
    first gate_reacquire samples are gated as outliers, then the widened gate accepts the
    reading and the estimate returns to the plate within a few samples."""
    th = 35.0
    u = hold_voltage(P, th)
    plant = ThrottlePlant(P)
    plant.reset_at_rest(th, u=u)
    f = ThrottleUKF(P, MODEL)
    f.init(quantize(th + 1.0, P.sensor.quantum_deg), u)
    wrong = AngleSensor.from_params(P)
    for _ in range(40):  # the filter settles, confident, on a reading 1 deg high
        f.update(wrong.read(th) + 1.0)
        f.predict(u)
    rec = run(plant, f, AngleSensor.from_params(P), [u] * 30)
    n = P.ukf.gate_reacquire
    assert all(rec["rejected"][:n]), rec["rejected"][: n + 2]
    first = rec["rejected"].index(False)
    assert first <= n + 5 and not any(rec["rejected"][first:])
    assert abs(rec["th_err"][-1]) <= 0.06


def _sweep(
    p: ThrottleParams, plant_params: ThrottleParams, n: int, m_L: float = 0.0
) -> ThrottleUKF:
    """The filter of ``p`` after ``n`` samples of a slow voltage sweep around the holding voltage
    at 50 deg, which keeps the plate of ``plant_params`` sliding both ways (load ``m_L``)."""
    th = 50.0
    u0 = hold_voltage(plant_params, th)
    plant = ThrottlePlant(plant_params)
    plant.reset_at_rest(th, u=u0)
    sensor = AngleSensor.from_params(P)
    f = ThrottleUKF(p, MODEL)
    f.init(sensor.read(th), u0)
    rng = np.random.default_rng(1)
    for k in range(n):
        u = u0 + 1.2 * np.sin(2 * np.pi * k / 80.0) + 0.05 * rng.standard_normal()
        f.update(sensor.read(plant.theta_deg))
        f.predict(float(u))
        plant.step(float(u), m_L=m_L)
    return f


def test_load_torque_state_converges() -> None:
    """With the m_L state on, a constant load of 20 % M_C on a moving plate is estimated (a
    sliding plate is where m_L is observable)."""
    m_L = 0.2 * P.friction.M_C_Nm
    f = _sweep(P.replace("ukf", load_state=True), P, 200, m_L)
    assert f.x_si[3] == pytest.approx(m_L, abs=0.5 * m_L)


def test_friction_share_converges() -> None:
    """With m_L and d_f on, a throttle whose friction is 25 % below the file's: a sweep that
    slides the plate both ways tells the friction share (its torque changes sign with the
    motion) from a load (it does not): d_f^ near -0.25 and m_L^ near 0."""
    p = P.replace("ukf", load_state=True, friction_state=True)
    f = _sweep(p, P.replace("friction", M_C_Nm=0.75 * P.friction.M_C_Nm), 400)
    assert (f.n, f.i_load, f.i_fric) == (5, 3, 4)
    assert f.x_si[4] == pytest.approx(-0.25, abs=0.08)
    assert abs(f.x_si[3]) <= 0.1 * P.friction.M_C_Nm


@pytest.mark.parametrize(("load", "friction"), [(True, False), (False, True), (True, True)])
def test_load_offset_is_the_load_terms_torque(load: bool, friction: bool) -> None:
    """The step's offset is R_a (m_L + d_f m_f) / (K_t K_ch) of the estimate."""
    f = ThrottleUKF(P.replace("ukf", load_state=load, friction_state=friction), MODEL)
    f.init(40.0, 1.0)
    m_L, d_f, m_f = 0.0004, -0.2, 0.006
    f.z[2] = m_f * P.design.m_f_scale
    if load:
        f.z[f.i_load] = m_L * P.design.m_f_scale
    if friction:
        f.z[f.i_fric] = d_f
    m = P.motor
    want = m.R_a_ohm / (m.K_t_Nm_per_A * m.K_ch) * (m_L * load + d_f * m_f * friction)
    assert f.has_load_terms and f.load_offset_V() == pytest.approx(want, rel=1e-12)
    assert not ThrottleUKF(P, MODEL).has_load_terms


@pytest.mark.parametrize("omega", [0.0, 40.0, -90.0])
def test_load_terms_sigma_points_take_the_central_map(omega: float) -> None:
    """The load terms' own sigma points move only the offset; inside the central point's cell
    its map gives what locating them gives (the map is affine in the input)."""
    p = P.replace("ukf", load_state=True, friction_state=True)
    f, full = ThrottleUKF(p, MODEL), ThrottleUKF(p, MODEL)
    full.located = np.ones(2 * full.n + 1, dtype=bool)
    for g in (f, full):
        g.init(40.0, 1.0)
        g.z[0] = omega
        g.z[2] = np.sign(omega) * 1.01 * P.friction.M_C_Nm * P.design.m_f_scale
        g.P = g.P * 1e-6  # a narrow spread: every sigma point in the central point's cell
        g.predict(1.0)
    assert np.array_equal(full.last_dynamics, np.full(2 * f.n + 1, full.last_dynamics[0]))
    assert np.array_equal(f.last_dynamics, full.last_dynamics)
    assert np.allclose(f.z, full.z, rtol=1e-9, atol=1e-12)
    assert np.allclose(f.P, full.P, rtol=1e-7, atol=1e-15)


def _held_update(
    p: ThrottleParams, readings: list[float]
) -> tuple[ThrottleUKF, np.ndarray, np.ndarray]:
    """A filter with the m_L state fed ``readings`` (each update after a prediction at rest),
    and its estimate and covariance before the last update."""
    f = ThrottleUKF(p, MODEL)
    f.init(readings[0], hold_voltage(P, readings[0]))
    for y in readings[1:-1]:
        f.update(y)
        f.predict(hold_voltage(P, readings[0]))
    # m_L correlated with theta and the prediction off the reading, as in presliding (a stuck
    # plate's prediction leaves them apart and on the reading)
    f.P[3, 1] = f.P[1, 3] = 0.3 * np.sqrt(f.P[1, 1] * f.P[3, 3])
    f.z[1] -= 0.02
    z, P_prior = f.z.copy(), f.P.copy()
    f.update(readings[-1])
    return f, z, P_prior


@pytest.mark.parametrize("friction", [False, True])
def test_load_is_held_while_the_reading_rests(friction: bool) -> None:
    """After ``load_rest_samples`` unchanged readings the update leaves m_L^ (and d_f^) where
    they are; the other states and the whole covariance update as the Kalman update with
    H = theta."""
    p = P.replace("ukf", load_state=True, friction_state=friction)
    n = p.ukf.load_rest_samples
    assert n >= 1
    y = 40.04
    f, z, Pp = _held_update(p, [y] * (n + 2))
    assert np.array_equal(f.z[3:], z[3:]) and len(z) == 4 + friction
    model_err = p.ukf.model_error_deg + p.ukf.model_error_deg_per_rad_s * abs(z[0])
    S = Pp[1, 1] + f.R_noise + model_err**2 + f.R_quantum
    want_P = Pp - np.outer(Pp[:, 1], Pp[:, 1]) / S
    want_z = z + Pp[:, 1] * (y - z[1]) / S
    assert np.allclose(f.z[:3], want_z[:3], rtol=1e-12, atol=1e-12)
    assert np.allclose(f.P, want_P, rtol=1e-12, atol=1e-15)
    assert f.P[3, 3] < Pp[3, 3]


def test_load_moves_with_a_changing_reading_or_when_never_held() -> None:
    """A reading that changed within the last ``load_rest_samples`` samples, or the hold off
    (0), updates m_L like every other state."""
    p = P.replace("ukf", load_state=True)
    n = p.ukf.load_rest_samples
    moving = [40.04] * n + [40.15]
    for params, readings in ((p, moving), (p.replace("ukf", load_rest_samples=0), [40.04] * 8)):
        f, z, Pp = _held_update(params, readings)
        assert f.z[3] != z[3] and f.P[3, 3] < Pp[3, 3]


@pytest.mark.parametrize("omega", [0.0, 40.0, -80.0, 140.0])
def test_load_walk_widens_only_in_fast_moves(omega: float) -> None:
    """m_L's random walk gets ``q_m_L_moving_Nm`` more (in variance) where the estimated speed
    before the prediction exceeds ``moving_omega_rad_s``, and nothing else changes."""
    on = P.replace("ukf", load_state=True)
    off = on.replace("ukf", q_m_L_moving_Nm=0.0)
    assert on.ukf.q_m_L_moving_Nm > 0.0
    filters = [ThrottleUKF(p, MODEL) for p in (on, off)]
    for f in filters:
        f.init(40.0, 1.0)
        f.z[0] = omega
        f.predict(1.0)
    extra = filters[0].P - filters[1].P
    fast = abs(omega) > on.ukf.moving_omega_rad_s
    want = (on.ukf.q_m_L_moving_Nm * on.design.m_f_scale) ** 2 if fast else 0.0
    assert extra[3, 3] == pytest.approx(want, rel=1e-12, abs=1e-12)
    extra[3, 3] = 0.0
    assert np.all(extra == 0.0)
    assert np.array_equal(filters[0].z, filters[1].z)


def test_covariance_failure_path_resets_to_p0() -> None:
    f = ThrottleUKF(P, MODEL)
    f.init(30.0, hold_voltage(P, 30.0))
    f.P = -np.eye(f.n)  # not positive definite: both factorisations fail
    f.predict(hold_voltage(P, 30.0))
    assert f.cholesky_resets == 1
    assert np.all(np.isfinite(f.P)) and np.all(np.linalg.eigvalsh(f.P) > 0)


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
def test_non_finite_measurement_is_rejected(bad: float) -> None:
    f = ThrottleUKF(P, MODEL)
    f.init(30.0, hold_voltage(P, 30.0))
    before = f.x_si.copy()
    assert not f.update(bad).accepted
    assert np.array_equal(f.x_si, before)
