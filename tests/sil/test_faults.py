"""Fault cases of the SIL bench (etcgen.bench.faults) with the generated etc_step and the PID: what
each fault may do to the plate."""

from __future__ import annotations

import math

import pytest

from etcgen.bench.faults import FAULTS, LH_BAND_DEG, FaultResult, run_faults
from etcgen.config import ThrottleParams, load_params
from etcgen.synthesis.artifact import ControllerArtifact

I_MAX_A, W_MAX, U_MAX = 2.0, 150.0, 5.0
#: a sensor fault may move the plate off the fault-free run by at most this [deg]: the
#: outliers reach 10 quanta (1.1 deg) and the filter gates or attenuates them
MAX_DEVIATION_DEG = 0.5
SS_ERROR_DEG = 0.155  # 0.1 deg of the tracking origin + half a quantum
LH_RETURN_MS = 1000.0  # the spring brings the plate back from 40 deg (physics, no control)


@pytest.fixture(scope="module")
def params(default_artifact: ControllerArtifact) -> ThrottleParams:
    return load_params()


@pytest.fixture(scope="module")
def results(default_artifact: ControllerArtifact, params: ThrottleParams) -> list[FaultResult]:
    return run_faults(["optimal", "pid"], default_artifact, params)


def _of(results: list[FaultResult], case: str, ctrl: str) -> FaultResult:
    return next(r for r in results if r.case == case and r.controller == ctrl)


def test_every_case_ran_for_both(results: list[FaultResult]) -> None:
    assert {(r.case, r.controller) for r in results} == {
        (c, n) for c in FAULTS for n in ("optimal", "pid")
    }


def test_time_optimal_keeps_the_limits_under_every_fault(results: list[FaultResult]) -> None:
    for r in (r for r in results if r.controller == "optimal"):
        s = r.summary
        assert math.isfinite(r.extra["max_abs_u_V"]) and r.extra["max_abs_u_V"] <= U_MAX
        assert s["max_current_A"] <= I_MAX_A and s["max_omega_rad_s"] <= W_MAX, r.case


@pytest.mark.parametrize("case", ["outliers", "noise", "stuck_sensor"])
def test_sensor_faults_barely_move_the_plate(results: list[FaultResult], case: str) -> None:
    r = _of(results, case, "optimal")
    assert r.extra["max_theta_dev_from_clean_deg"] <= MAX_DEVIATION_DEG, r.extra
    assert r.extra["final_err_deg"] <= SS_ERROR_DEG, r.extra


def test_supply_drop_still_settles(results: list[FaultResult]) -> None:
    r = _of(results, "supply_drop", "optimal")
    assert r.summary["worst_settling_ms"] <= 100.0 and r.extra["final_err_deg"] <= SS_ERROR_DEG


@pytest.mark.parametrize("ctrl", ["optimal", "pid"])
def test_power_loss_returns_the_plate_to_limp_home(
    results: list[FaultResult], params: ThrottleParams, ctrl: str
) -> None:
    r = _of(results, "power_loss", ctrl)
    assert r.extra["lh_return_ms"] <= LH_RETURN_MS
    assert abs(r.extra["final_theta_deg"] - params.spring.theta_LH_deg) <= LH_BAND_DEG
