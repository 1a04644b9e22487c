"""The independent MILP minimum-time check, on the tracking-origin box as target."""

from __future__ import annotations

import os

import numpy as np
import pytest

from etcgen.config import load_params
from etcgen.model.pwa import PWAModel
from etcgen.model.validation import hold_voltage
from etcgen.verification.milp import (
    FORMULATIONS,
    INFEASIBLE,
    Target,
    min_steps,
    plan_reaches,
    reachable_within,
    stdout_to_stderr,
)

P = load_params()
MODEL = PWAModel(P)
# xbar = [omega, theta, m_f (scaled), u_prev, r]: |omega| <= 1, |r - theta| <= 0.1 (eq. 27)
T0 = Target(
    (
        (
            np.array(
                [[1, 0, 0, 0, 0], [-1, 0, 0, 0, 0], [0, -1, 0, 0, 1], [0, 1, 0, 0, -1]], float
            ),
            np.array([1.0, 1.0, 0.1, 0.1]),
        ),
    )
)


def in_t0(x: np.ndarray, r: float) -> bool:
    return abs(x[0]) <= 1.0 + 1e-6 and abs(r - x[1]) <= 0.1 + 1e-6


@pytest.mark.parametrize(("theta0", "step"), [(40.0, 0.5), (40.0, 1.0), (70.0, -1.0)])
@pytest.mark.parametrize("formulation", FORMULATIONS)
def test_min_time_plan_is_real_and_minimal(theta0: float, step: float, formulation: str) -> None:
    """Both formulations (written apart) find a plan that replays, and prove one step fewer
    infeasible; so they agree on the minimum."""
    u0 = hold_voltage(P, theta0)
    x0 = np.array([0.0, theta0, 0.0, u0])
    res = min_steps(P, MODEL, x0, theta0 + step, T0, max_steps=6, formulation=formulation)
    assert res.steps is not None
    # the plan, replayed on the DT model, reaches the target within every limit
    x, u = x0.copy(), u0
    for du in res.inputs_du:
        assert abs(du) <= P.limits.du_max_V + 1e-6
        u += du
        assert abs(u) <= P.limits.u_max_V + 1e-6
        i_a = (P.motor.K_ch * u - P.motor.K_v_V_s_per_rad * x[0]) / P.motor.R_a_ohm
        assert abs(i_a) <= P.design.i_a_max_A + 1e-6
        x = MODEL.step(x, u)
        assert abs(x[0]) <= P.design.omega_max_rad_s + 1e-6
    assert in_t0(x, theta0 + step)
    assert plan_reaches(P, MODEL, x0, theta0 + step, T0, res.inputs_du)
    # one step fewer is infeasible
    if res.steps > 1:
        n = res.steps - 1
        status, _ = reachable_within(P, MODEL, x0, theta0 + step, T0, n, formulation=formulation)
        assert status == INFEASIBLE
    # physical lower bound (throttle-parameters.md): a rest-to-rest move of 0.5 deg or more takes
    # longer than one 5 ms sample (bang-bang at the current limit: 1 deg ~ 10 ms)
    assert res.steps >= 2


def test_larger_steps_take_no_fewer_steps() -> None:
    u0 = hold_voltage(P, 40.0)
    x0 = np.array([0.0, 40.0, 0.0, u0])
    n = [min_steps(P, MODEL, x0, 40.0 + s, T0, max_steps=6).steps for s in (0.3, 1.0, 2.0)]
    assert None not in n
    assert n == sorted(n)


def test_solver_output_on_stdout_goes_to_stderr(capfd: pytest.CaptureFixture[str]) -> None:
    """A C-level write to stdout inside the MILP block (HiGHS prints one regardless of its
    options) lands on stderr, so `etcgen verify --json` stays parseable; stdout is back after."""
    with stdout_to_stderr():
        os.write(1, b"solver noise\n")
    os.write(1, b"after\n")
    out, err = capfd.readouterr()
    assert "solver noise" in err and "solver noise" not in out
    assert out == "after\n"


def test_plan_replay_rejects_plans_that_miss_or_break_a_limit() -> None:
    """The certificate ``plan_reaches``: the MILP's plan for a 1 deg step passes; holding the
    voltage (du = 0) does not reach the target; a du beyond du_max or a plan that drives
    the current past its limit is rejected even if it would end in the target."""
    theta0 = 40.0
    u0 = hold_voltage(P, theta0)
    x0 = np.array([0.0, theta0, 0.0, u0])
    res = min_steps(P, MODEL, x0, theta0 + 1.0, T0, max_steps=6)
    assert res.steps is not None and plan_reaches(P, MODEL, x0, theta0 + 1.0, T0, res.inputs_du)
    assert not plan_reaches(P, MODEL, x0, theta0 + 1.0, T0, np.zeros(res.steps))
    too_big = np.array([P.limits.du_max_V + 0.01])
    assert not plan_reaches(P, MODEL, x0, theta0, T0, too_big)
    # a full-voltage kick at rest asks for K_ch u_max / R_a, well above the design current
    kick = np.array([P.limits.u_max_V - u0, -(P.limits.u_max_V - u0)])
    assert P.motor.K_ch * P.limits.u_max_V / P.motor.R_a_ohm > P.design.i_a_max_A
    assert not plan_reaches(P, MODEL, x0, theta0, T0, kick)
    # at rest in the target already: the empty plan is a certificate of 0 steps
    assert plan_reaches(P, MODEL, x0, theta0, T0, np.array([]))


def test_unknown_formulation_is_refused() -> None:
    x0 = np.array([0.0, 40.0, 0.0, hold_voltage(P, 40.0)])
    with pytest.raises(ValueError, match="formulation: 'hull-ish'"):
        reachable_within(P, MODEL, x0, 41.0, T0, 2, formulation="hull-ish")
