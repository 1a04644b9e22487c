"""The Python control step (reference of etc_step): order of operations, bad input, limits."""

from __future__ import annotations

import math

import numpy as np
import pytest

from etcgen.config import ThrottleParams, load_params
from etcgen.control.step import BAD_INPUT, OUTSIDE, ControlStep
from etcgen.synthesis.artifact import ControllerArtifact
from etcgen.synthesis.law import ReferenceLaw

P = load_params()


def reference_step(art: ControllerArtifact, p: ThrottleParams) -> ControlStep:
    """The Python step of ``p`` on the float reference law of ``art``."""
    law = ReferenceLaw(art)

    def law_fn(x: np.ndarray) -> tuple[float, int]:
        r = law(x[None, :])
        return float(r.du[0]), int(r.level[0])

    box = art.meta["input_box_si"]
    return ControlStep(p, law_fn, np.array(box["lo"]), np.array(box["hi"]))


@pytest.fixture(scope="module")
def step(default_artifact: ControllerArtifact) -> ControlStep:
    return reference_step(default_artifact, P)


def test_a_new_reference_restarts_the_rest_count(default_artifact: ControllerArtifact) -> None:
    """The rest detector needs ``prefilter.rest_samples`` unchanged readings since the
    reference last changed: a step from rest moves the plate inside its quantum before the
    reading changes, so the quiet hold (at rest within the tracking origin) starts again only
    after that many samples at the new reference."""
    n = 4
    p = P.replace("prefilter", rest_samples=n)
    s = reference_step(default_artifact, p)
    th = 30.03
    s.init(th)
    expected = [False] * (n - 1) + [True] * (n + 1)
    assert [s.step(th, th).held for _ in range(2 * n)] == expected
    # a new reference within the tracking origin (the rest snap takes r_f there at once)
    r = th + 0.5 * p.design.tracking_error_deg
    assert [s.step(th, r).held for _ in range(2 * n)] == expected


def check_limits(u: float, u_before: float) -> None:
    assert math.isfinite(u)
    assert abs(u) <= P.limits.u_max_V + 1e-12
    assert abs(u - u_before) <= P.limits.du_max_V + 1e-12


def test_rest_is_quiet(step: ControlStep) -> None:
    step.init(30.03)
    us = [step.step(30.03, 30.03).u_volt for _ in range(40)]
    assert np.ptp(us[10:]) < 1e-3  # steady state: the voltage does not ring


@pytest.mark.parametrize(
    "bad",
    [math.nan, math.inf, -math.inf, -90.0, 400.0],
    ids=["nan", "inf", "-inf", "-90", "400"],
)
def test_bad_measurement_or_reference(step: ControlStep, bad: float) -> None:
    step.init(40.0)
    for _ in range(20):
        step.step(40.0, 40.0)
    before_x = step.ukf.x_si.copy()
    u0 = step.u_total
    res = step.step(bad, 40.0)
    assert res.status == BAD_INPUT and not res.accepted
    check_limits(res.u_volt, u0)
    assert np.all(np.isfinite(step.ukf.x_si)) and abs(step.ukf.x_si[1] - before_x[1]) < 0.05
    res = step.step(40.0, bad)
    assert res.status == BAD_INPUT
    assert step.prefilter.r_f_deg == pytest.approx(40.0, abs=1e-9)  # reference kept


def test_stuck_sensor_and_garbage_keep_limits(step: ControlStep) -> None:
    rng = np.random.default_rng(2)
    step.init(50.0)
    u_before = step.u_total
    meas = [50.0] * 50 + list(rng.uniform(-500, 500, 100)) + [math.nan, 50.0] * 20
    for k, m in enumerate(meas):
        res = step.step(float(m), 55.0 if k > 10 else 50.0)
        check_limits(res.u_volt, u_before)
        u_before = res.u_volt
        assert res.status >= 0 or res.status in (OUTSIDE, BAD_INPUT)
    assert np.all(np.isfinite(step.ukf.x_si)) and np.all(np.isfinite(step.ukf.P))


def test_load_offset_refreshed_above_level_0_and_held_in_the_invariant_set(
    default_artifact: ControllerArtifact,
) -> None:
    """With the m_L state on, the load offset R_a m_L^ / (K_t K_ch) the plant gets is refreshed
    on every sample the law answers above level 0 (or falls back) and kept while it answers
    level 0 (X^I: du = 0 keeps the applied voltage)."""
    p = P.replace("ukf", load_state=True)
    levels = [2, 1, 1, 0, 0, 0, 0, 1, 0, 0, OUTSIDE, 0]
    calls = iter(levels)

    def law_fn(x: np.ndarray) -> tuple[float, int]:
        return 0.0, next(calls)

    box = default_artifact.meta["input_box_si"]
    st = ControlStep(p, law_fn, np.array(box["lo"]), np.array(box["hi"]))
    st.init(30.03)
    m_Ls = [0.0012, -0.0009, 0.0003, 0.0015, -0.0015, 0.0, 0.0011, -0.0003, 0.001, 0.0, -0.002, 0.0]
    held = math.nan
    for level, m_L in zip(levels, m_Ls, strict=True):
        st.ukf.z[3] = m_L * p.design.m_f_scale
        res = st.step(30.03, 30.03)
        if level != 0:
            want = float(st.ukf.x_si[3]) * p.volt_per_Nm
            assert st.u_load == pytest.approx(want, rel=1e-12, abs=1e-15)
            held = st.u_load
        else:
            assert st.u_load == held
        assert res.status == level
    assert held == pytest.approx(-0.002 * p.volt_per_Nm, rel=1e-3)  # the fallback's sample
