"""The motor's authority learned at rest (etcgen.control.authority) against the friction band
computed here from the paper's static friction: |m_S(theta) - u K_t K_ch / R_a| <= M_C holds the
plate (eqs. 2, 7, 8)."""

from __future__ import annotations

import pytest

from etcgen.config import load_params
from etcgen.control.authority import AuthorityGain

P = load_params()
Y = 40.04  # a reading above limp-home [deg]


def _band(y: float) -> tuple[float, float]:
    """Voltages holding the plate at every angle within the reading's quantum."""
    m, M_C, h = P.motor, P.friction.M_C_Nm, 0.5 * P.sensor.quantum_deg
    v = m.R_a_ohm / (m.K_t_Nm_per_A * m.K_ch)  # V per N m
    return (P.spring_torque(y - h) - M_C) * v, (P.spring_torque(y + h) + M_C) * v


def _stuck(a: AuthorityGain, y: float, u: float, n: int) -> list[float]:
    """The law's voltage u held for n samples of the reading y; the voltages learn returns."""
    return [a.learn(y, u) for _ in range(n)]


def test_band_is_the_static_friction_band_of_the_reading() -> None:
    a = AuthorityGain(P)
    assert a.band(Y) == pytest.approx(_band(Y), rel=1e-12)
    lo, hi = a.band(Y)
    assert 0.0 < lo < hi  # above limp-home the spring needs a positive holding voltage


def test_a_stuck_plate_beyond_the_band_learns_the_ratio_and_restarts_at_the_edge() -> None:
    a = AuthorityGain(P)
    n = P.authority.rest_samples
    a.reset(Y)
    _, hi = _band(Y)
    assert _stuck(a, Y, 1.3 * hi, n - 1) == [1.3 * hi] * (n - 1) and a.gain == 1.0  # not yet
    assert a.learn(Y, 1.3 * hi) == pytest.approx(hi) and a.gain == pytest.approx(1.3)
    # the law goes on from the edge: once more beyond it for n samples, the gain grows again
    _stuck(a, Y, 1.1 * hi, n)
    assert a.gain == pytest.approx(1.3 * 1.1)


def test_below_the_band_the_gain_falls() -> None:
    """Below limp-home the spring pushes up: the band is negative and a law pulling the plate
    down harder than the model needs, with the plate stuck, means a weaker motor too."""
    a = AuthorityGain(P)
    y = 14.96
    a.reset(y)
    lo, hi = _band(y)
    assert lo < hi < 0.0
    _stuck(a, y, 1.2 * lo, P.authority.rest_samples)
    assert a.gain == pytest.approx(1.2)


def test_no_learning_while_moving_within_the_margin_or_when_off() -> None:
    n = P.authority.rest_samples
    _, hi = _band(Y)
    margin = P.authority.margin_M_C * P.friction.M_C_Nm * P.volt_per_Nm
    moving = AuthorityGain(P)
    for k in range(4 * n):  # the reading changes every other sample
        moving.learn(Y + (k // 2) * P.sensor.quantum_deg, 1.5 * hi)
    breaking_away = AuthorityGain(P)
    _stuck(breaking_away, Y, hi + 0.9 * margin, 4 * n)
    off = AuthorityGain(P.replace("authority", rest_samples=0))
    assert _stuck(off, Y, 1.5 * hi, 4 * n) == [1.5 * hi] * (4 * n)
    assert moving.gain == breaking_away.gain == off.gain == 1.0


def test_gain_stays_in_its_range() -> None:
    a = AuthorityGain(P)
    _, hi = _band(Y)
    for _ in range(10):
        _stuck(a, Y, 3.0 * hi, P.authority.rest_samples)
    assert a.gain == P.authority.gain_max
    a.reset(Y)
    assert a.gain == 1.0
