"""The command line: machine-readable output, plots, and user errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from etcgen.cli import main
from etcgen.config import load_params
from etcgen.model.pwa import PWAModel


def test_model_json_summary(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["model", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    p = load_params()
    assert out["parameter_hash"] == p.hash()
    assert out["dynamics"] == len(PWAModel(p).dynamics)
    assert sum(out["dynamics_per_friction_cell"].values()) == out["dynamics"]
    assert out["derived"]["T_m_ms"] == pytest.approx(14.0, rel=1e-3)
    assert out["derived"]["M_C_T_over_J_rad_s"] == pytest.approx(25.0, rel=1e-3)


def test_model_validate_and_plot(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["model", "--json", "--validate", "--trajectories", "2", "--plot", str(tmp_path)])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out["validation"]) == {
        "steps_from_stiction",
        "steps_from_presliding",
        "ramps",
        "prbs",
        "lh_crossings",
        "hard_braking",
    }
    for f in out["plots"]:
        assert Path(f).stat().st_size > 10_000  # a real PNG, not an empty file
    assert {Path(f).name for f in out["plots"]} == {"ct_vs_dt.png", "friction_cells.png"}


def test_bad_option_value_is_a_user_error(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["model", "--validate", "--trajectories", "0"]) == 2
    assert "--trajectories = 0" in capsys.readouterr().err
