"""The batched simulation is the CT plant; the excitation plan is safe across the spread."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from etcgen.cli import main
from etcgen.config import load_params
from etcgen.identify import sim
from etcgen.identify.plan import SLOW_STOP_RAD_S, build_plan, check_plan, stall_safe_voltage
from etcgen.identify.sim import BatchPlant
from etcgen.model.plant import ThrottlePlant

P = load_params()


def test_the_batch_follows_the_plant_through_stops_and_limp_home(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # guards checked as often as the plant checks them (its sub-step): the same trajectory
    monkeypatch.setattr(sim, "MAX_SUBSTEP_S", 2.5e-4)
    dt = 1e-3
    t = np.arange(2500) * dt
    u = np.clip(1.3 * np.sin(2 * np.pi * 0.6 * t) + 0.2, -1.3, 1.4)
    q = P.replace("motor", J_kg_m2=1.1 * P.motor.J_kg_m2)
    out = BatchPlant([P, q], dt).run(u, P.spring.theta_LH_deg)
    for j, params in enumerate((P, q)):
        plant = ThrottlePlant(params)
        plant.reset_at_rest(params.spring.theta_LH_deg, u=float(u[0]))
        ref = []
        for uk in u:
            ref.append(plant.theta_deg)
            plant.step(float(uk), duration=dt)
        ref_a = np.array(ref)
        assert ref_a.max() == pytest.approx(P.travel.theta_max_deg, abs=0.01)  # both stops
        assert ref_a.min() == pytest.approx(P.travel.theta_min_deg, abs=0.01)
        assert np.max(np.abs(out.theta_deg[j] - ref_a)) < 1e-6


def _throttle(r: float, k: float, j: float, mc: float, pre: float) -> object:
    m, s = P.motor, P.spring
    return (
        P.replace("friction", M_C_Nm=P.friction.M_C_Nm * mc)
        .replace(
            "spring",
            above_preload_Nm=s.above_preload_Nm * pre,
            below_preload_Nm=s.below_preload_Nm * pre,
        )
        .replace(
            "motor",
            R_a_ohm=m.R_a_ohm * r,
            K_t_Nm_per_A=m.K_t_Nm_per_A * k,
            K_v_V_s_per_rad=m.K_v_V_s_per_rad * k,
            J_kg_m2=m.J_kg_m2 * j,
        )
    )


@pytest.mark.parametrize(
    "corner",
    [
        (0.85, 1.05, 0.9, 0.75, 1.1),  # cold copper, strong magnet, light, easy: fastest plate
        (0.85, 0.88, 0.9, 0.85, 0.9),  # cold copper, weak magnet, weak spring
    ],
)
def test_the_plan_keeps_current_speed_and_stop_arrival_within_bounds(corner: tuple) -> None:
    plan = build_plan(P)
    assert plan.t_s[-1] <= 30.0
    assert np.max(np.abs(plan.u_volt)) <= stall_safe_voltage(P) + 1e-12
    # the stall current at the plan's largest voltage, at the lowest resistance of the spread
    assert P.motor.K_ch * np.max(np.abs(plan.u_volt)) / (0.85 * P.motor.R_a_ohm) <= 2.0
    chk = check_plan(plan, _throttle(*corner))
    assert chk.max_abs_current_A <= P.limits.i_a_max_A
    assert chk.max_abs_omega_rad_s <= 150.0
    assert chk.stop_arrival_rad_s <= SLOW_STOP_RAD_S


def test_the_experiment_command_writes_the_plan_and_prints_its_bounds(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "plan.csv"
    assert main(["identify", "--experiment", "--out", str(out), "--sample-ms", "2"]) == 0
    text = capsys.readouterr().out
    rows = out.read_text().splitlines()
    assert rows[0] == "t_s,u_volt"
    t, u = np.loadtxt(rows[1:], delimiter=",", unpack=True)
    assert np.allclose(np.diff(t), 2e-3) and t[-1] <= 30.0
    u_safe = stall_safe_voltage(P)
    assert np.max(np.abs(u)) <= u_safe + 1e-6
    assert f"bound |u| <= {u_safe:.3f} V" in text
    assert "|i_a| <= 2 A, |omega_m| <= 150 rad/s" in text
    bad = tmp_path / "bad.csv"
    assert main(["identify", "--experiment", "--out", str(bad), "--sample-ms", "7"]) == 2
    assert "--sample-ms = 7.0: allowed range [0.5, 5]" in capsys.readouterr().err
    assert not bad.exists()
