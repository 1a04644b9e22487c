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


def tiny_config(tmp_path: Path, **design: object) -> Path:
    """The default file with a small synthesis (1 level, few regions, one sub-interval)."""
    import re

    from etcgen.config import default_config_path

    head, rest = default_config_path().read_text().split("[design]")
    section, tail = rest.split("[ukf]")
    values = {"levels": 1, "level_cap": 15, "switch_subdivisions": 1, **design}
    for k, v in values.items():
        section, n = re.subn(rf"^{k} = [^#\n]*", f"{k} = {v} ", section, flags=re.M)
        assert n == 1, k
    path = tmp_path / "tiny.toml"
    path.write_text(f"{head}[design]{section}[ukf]{tail}")
    return path


def test_synth_verify_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = tiny_config(tmp_path)
    args = ["--config", str(cfg), "--json"]
    cache = ["--cache", str(tmp_path / "cache")]
    out_file = tmp_path / "law.npz"
    assert main(["synth", *args, *cache, "--out", str(out_file), "--plot", str(tmp_path)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["reused"] is False and out["levels_reached"] == 1
    assert out["regions"] == sum(out["regions_per_level"])
    assert out["polytopes_per_level"] == out["regions_per_level"][1:]
    assert out["lps"] > 0 and out["seconds"]["total"] > 0
    assert out_file.read_bytes() == Path(out["controller"]).read_bytes()
    assert Path(out["plots"][0]).stat().st_size > 10_000
    assert main(["synth", *args, *cache]) == 0  # second run: from the cache
    again = json.loads(capsys.readouterr().out)
    assert again["reused"] is True and again["artifact_sha256"] == out["artifact_sha256"]
    rc = main(["verify", *args, "--controller", str(out_file), "--quick"])
    res = json.loads(capsys.readouterr().out)
    assert res["invariance"]["passed"] and res["closed_loop"]["passed"]
    assert rc == res["exit_status"] == (0 if res["passed"] else 1)


def test_synth_infeasible_current_limit(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = tiny_config(tmp_path, i_a_max_A=0.5)
    assert main(["synth", "--config", str(cfg), "--cache", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "design.i_a_max_A" in err and "0.5" in err
    assert not list(tmp_path.glob("controller-*"))  # nothing half-written


def test_synth_flash_budget_too_small(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = tiny_config(tmp_path, law_flash_kib=4)
    assert main(["synth", "--config", str(cfg), "--cache", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "design.law_flash_kib = 4 KiB (4096 bytes) cannot hold X^I" in err
    assert "bytes; allowed: at least" in err
    assert not list(tmp_path.glob("controller-*"))  # nothing half-written


def test_verify_missing_controller(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["verify", "--controller", str(tmp_path / "none.npz")]) == 2
    assert "no such file" in capsys.readouterr().err


def test_emit_and_check(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import os

    from etcgen.codegen.cross import cross_tools_available

    cfg = tiny_config(tmp_path)
    out = tmp_path / "src"
    args = ["--config", str(cfg), "--cache", str(tmp_path / "cache"), "--jobs", "1", "--quiet"]
    assert main(["emit", *args, "--out", str(out), "--json"]) == 0
    man = json.loads(capsys.readouterr().out)
    assert (out / "manifest.json").exists() and (out / "etc_controller.h").exists()
    assert man["levels"] == 1 and man["regions"] > 0
    if not cross_tools_available():
        if os.environ.get("CI") == "true":
            pytest.fail("arm-none-eabi-gcc missing under CI")
        pytest.skip("arm-none-eabi-gcc not installed (scripts/install.sh)")
    assert main(["check", "--mcu", "nxp_s32k144", "--sources", str(out), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["flash"]["bytes"] > man["table_bytes"] > 0
    assert res["time"]["status"] == "not measured"
    assert (
        main(["check", "--mcu", "nxp_s32k144", "--sources", str(out), "--instructions", "1"]) == 0
    )
    capsys.readouterr()
    assert main(["check", "--mcu", "no_such_part", "--sources", str(out)]) == 2
    assert "allowed" in capsys.readouterr().err
