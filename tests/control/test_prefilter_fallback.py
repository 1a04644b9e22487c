"""Reference prefilter and fallback law (the Python reference)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from etcgen.config import load_params
from etcgen.control.fallback import fallback_voltage
from etcgen.control.prefilter import Prefilter
from etcgen.model.plant import ThrottlePlant

P = load_params()


def test_prefilter_is_the_papers_15ms_lag() -> None:
    assert P.prefilter.alpha == pytest.approx(math.exp(-P.T / 0.015), abs=1e-4)
    f = Prefilter.from_params(P)
    f.reset(30.0)
    out = [f.step(40.0) for _ in range(10)]
    k = np.arange(1, 11)
    assert np.allclose(out, 30.0 + 10.0 * (1 - P.prefilter.alpha**k))


def test_prefilter_clamps_and_can_be_switched_off() -> None:
    """References are clamped to the travel less the stop inset at each end."""
    inset = P.prefilter.stop_inset_deg
    assert 0.0 < inset < P.sensor.quantum_deg / 2  # finer than the sensor resolves
    f = Prefilter.from_params(P)
    f.reset(500.0)
    assert f.r_f_deg == pytest.approx(P.travel.theta_max_deg - inset)
    off = Prefilter.from_params(P.replace("prefilter", enabled=False))
    assert off.step(-90.0) == pytest.approx(P.travel.theta_min_deg + inset)
    assert off.step(55.0) == 55.0
    bare = Prefilter.from_params(P.replace("prefilter", enabled=False, stop_inset_deg=0.0))
    assert bare.step(-90.0) == P.travel.theta_min_deg


def test_rest_snap_ends_the_tail_inside_the_tracking_origin() -> None:
    """r_f jumps to r only once the tail is within the origin's error of r at rest."""
    d, w = P.design.tracking_error_deg, P.design.tracking_omega_rad_s
    f = Prefilter.from_params(P)
    f.reset(30.0)
    tail = []
    while 32.0 - f.step(32.0) > d:  # the filter alone, until its tail enters the origin
        tail.append(f.snap(32.0, 0.0))  # at rest, but still farther than d: no snap
    assert tail and all(32.0 - x > d for x in tail)
    assert f.snap(32.0, 1.5 * w) < 32.0  # moving: no snap
    assert f.snap(32.0, -0.5 * w) == 32.0  # at rest within d: r_f = r
    off = Prefilter.from_params(P.replace("prefilter", rest_snap=False))
    off.reset(32.0 - 0.5 * d)
    off.step(32.0)
    held = off.step(32.0)
    assert off.snap(32.0, 0.0) == held < 32.0


def test_far_side_snap_acts_only_on_a_reference_behind_the_filter() -> None:
    """r_f jumps to r where r lies strictly between the plate and r_f (a reversal while the
    plate moves), never in a step from rest or while r_f lies between the plate and r."""
    f = Prefilter.from_params(P)
    f.reset(38.0)
    for _ in range(4):  # a step up from rest: r_f between the plate and r
        r_f = f.step(46.0)
        assert f.far_side_snap(46.0, 38.5) == r_f < 46.0
    assert f.far_side_snap(46.0, 46.05) == 46.0  # the plate passed r: nothing left to soften
    f.reset(44.4)
    r_f = f.step(43.5)  # r reversed below r_f while the plate, at 42.3, is still below r
    assert r_f > 43.5
    assert f.far_side_snap(43.5, 42.3) == 43.5
    f.reset(44.4)
    r_f = f.step(41.0)  # r reversed below the plate as well: the filter's tail is kept
    assert f.far_side_snap(41.0, 42.3) == r_f
    off = Prefilter.from_params(P.replace("prefilter", far_side_snap=False))
    off.reset(44.4)
    r_f = off.step(43.5)
    assert off.far_side_snap(43.5, 42.3) == r_f > 43.5


@pytest.mark.parametrize(
    ("theta0", "r"), [(15.0, 90.0), (90.0, 15.0), (30.0, 32.0), (19.0, 21.0), (102.0, 13.5)]
)
def test_fallback_brings_the_plate_to_the_reference_within_limits(theta0: float, r: float) -> None:
    plant = ThrottlePlant(P)
    plant.reset_at_rest(theta0)
    u_prev, thetas = 0.0, []
    for _ in range(150):
        u = fallback_voltage(P, plant.omega_rad_s, plant.theta_deg, r, u_prev)
        assert abs(u) <= P.limits.u_max_V and abs(u - u_prev) <= P.limits.du_max_V
        tr = plant.step(u)
        assert tr.max_abs_current_A <= P.design.i_a_max_A
        assert tr.max_abs_omega_rad_s <= P.design.omega_max_rad_s
        thetas.append(plant.theta_deg)
        u_prev = u
    th = np.array(thetas)
    assert abs(th[-1] - r) <= 0.5
    overshoot = np.max((th - r) * np.sign(r - theta0))
    assert overshoot <= 0.3


@pytest.mark.parametrize(("theta0", "sign"), [(20.0, 1.0), (60.0, 1.0), (90.0, -1.0), (40.0, -1.0)])
def test_fallback_stops_a_fast_plate_short_of_the_reference(theta0: float, sign: float) -> None:
    """The law lost a fast move (a plant off the model near the speed limit): the plate runs at
    over 130 rad/s towards a reference 0.8 of the braking distance that the design current gives
    against the largest spring torque and Coulomb friction on the way (the back EMF and the
    spring's help make the true distance shorter). The fallback brakes at the design current
    with a deadbeat speed loop: no overshoot beyond 0.1 deg, the current within the design
    limit. (Braking like the two-sample loop at 0.8 of the current overshot 0.55-1.02 deg.)"""
    m = P.motor
    plant = ThrottlePlant(P)
    plant.reset_at_rest(theta0)
    while abs(plant.omega_rad_s) < 130.0:  # a current-limited acceleration (1.5 A, eq. 8)
        plant.step((m.R_a_ohm * sign * 1.5 + m.K_v_V_s_per_rad * plant.omega_rad_s) / m.K_ch)
    th, w = plant.theta_deg, plant.omega_rad_s
    spring = max(abs(P.spring_torque(th + sign * d)) for d in np.linspace(0.0, 6.0, 61))
    decel = (m.K_t_Nm_per_A * P.design.i_a_max_A - spring - P.friction.M_C_Nm) / m.J_kg_m2
    r = th + sign * 0.8 * w * w / (2.0 * decel) * P.deg_per_motor_rad
    u, thetas = 0.0, []
    for _ in range(100):
        u = fallback_voltage(P, plant.omega_rad_s, plant.theta_deg, r, u)
        tr = plant.step(u)
        assert tr.max_abs_current_A <= P.design.i_a_max_A
        thetas.append(plant.theta_deg)
    assert np.max((np.array(thetas) - r) * sign) <= 0.1
    assert abs(thetas[-1] - r) <= 0.5
