"""A small log of a throttle off BASE is fitted back towards its true values."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from etcgen.cli import main
from etcgen.config import load_params
from etcgen.identify import plan as plan_module
from etcgen.identify.logs import write_log
from etcgen.identify.plan import build_plan
from etcgen.identify.sim import simulate

P = load_params()


def _true_throttle():
    m = P.motor
    return (
        P.replace("friction", M_C_Nm=0.92 * P.friction.M_C_Nm)
        .replace(
            "motor",
            K_t_Nm_per_A=0.96 * m.K_t_Nm_per_A,
            K_v_V_s_per_rad=0.96 * m.K_v_V_s_per_rad,
            J_kg_m2=1.08 * m.J_kg_m2,
        )
        .replace("spring", above_preload_Nm=1.05 * P.spring.above_preload_Nm)
    )


def test_identify_fits_a_small_log_and_writes_a_file_every_command_accepts(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    q = _true_throttle()
    monkeypatch.setattr(plan_module, "RAMP_V_PER_S", 0.3)  # a shorter plan: a small log
    plan = build_plan(P, sample_s=5e-3)
    sim = simulate(q, plan.u_volt, 5e-3, q.spring.theta_LH_deg)
    th = 0.11 * np.round(sim.theta_deg[0] / 0.11)
    log = tmp_path / "bench.csv"
    write_log(log, plan.t_s, plan.u_volt, th)
    out = tmp_path / "my.toml"
    plots = tmp_path / "plots"
    argv = ["identify", str(log), "--out", str(out), "--quiet", "--max-evaluations", "8"]
    assert main([*argv, "--plot", str(plots)]) == 0
    text = capsys.readouterr().out
    (png,) = plots.glob("*.png")  # one figure per log: measured against simulated, residual
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.name in text
    assert "J, M_C and the spring torques are known only in proportion to it" in text
    ident = load_params(out)
    raw = out.read_text()
    assert "K_t_Nm_per_A = " in raw and "# [I] identified +- " in raw
    # R_a is right (BASE's), so the angle alone identifies the motor and the torques; BASE is
    # 4-9 % off each
    for sec, name in (
        ("motor", "K_t_Nm_per_A"),
        ("motor", "J_kg_m2"),
        ("friction", "M_C_Nm"),
        ("spring", "above_preload_Nm"),
    ):
        true = getattr(getattr(q, sec), name)
        assert getattr(getattr(ident, sec), name) == pytest.approx(true, rel=0.02), name
    assert ident.motor.K_v_V_s_per_rad == ident.motor.K_t_Nm_per_A
    assert ident.motor.L_a_H == P.motor.L_a_H  # datasheet values stay BASE's
    assert tomllib.loads(raw)["design"] == P.to_dict()["design"]
    assert main(["model", "--config", str(out)]) == 0
