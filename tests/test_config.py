"""Parameter file: defaults against the paper's relations, and one test per kind of bad input."""

from __future__ import annotations

import math
import subprocess
import sys
import tomllib
from pathlib import Path
from typing import Any

import pytest

from etcgen.config import ConfigError, default_config_path, load_params, params_from_dict


def raw_default() -> dict[str, Any]:
    return tomllib.loads(default_config_path().read_text())


def test_default_matches_paper_relations() -> None:
    p = load_params()
    assert p.T == pytest.approx(0.005)
    assert p.T_m == pytest.approx(0.014, rel=1e-3)  # paper: T_m = 14 ms
    assert p.T_a == pytest.approx(0.0005, rel=1e-3)  # paper: T_a = 0.5 ms
    assert p.stop_speed_one_sample == pytest.approx(25.0, rel=1e-3)  # M_C T / J = 25 rad/s
    # friction costs M_C / K_t = 0.49 A of the 2 A limit
    assert p.friction.M_C_Nm / p.motor.K_t_Nm_per_A == pytest.approx(0.49, abs=0.005)
    assert p.no_load_speed == pytest.approx(857.1, abs=1.0)
    # K_f: m_f reaches M_C after theta_ps of plate travel (eq. 10 with K_1 placed physically)
    travel_motor_rad = math.radians(p.friction.theta_ps_deg) * p.motor.gear_ratio
    assert p.K_f * travel_motor_rad == pytest.approx(p.friction.M_C_Nm)
    assert p.presliding_zeta == pytest.approx(0.7, abs=0.01)


def test_holding_band_at_30_deg() -> None:
    """throttle-parameters.md: holding at 30 deg needs u between about 0.07 V and 0.88 V."""
    p = load_params()
    m = p.motor
    volt_per_Nm = m.R_a_ohm / (m.K_t_Nm_per_A * m.K_ch)
    lo = (p.spring_torque(30.0) - p.friction.M_C_Nm) * volt_per_Nm
    hi = (p.spring_torque(30.0) + p.friction.M_C_Nm) * volt_per_Nm
    assert lo == pytest.approx(0.07, abs=0.01)
    assert hi == pytest.approx(0.88, abs=0.01)


def test_spring_is_continuous_with_three_segments() -> None:
    p = load_params()
    for edge in (p.lh_low_deg, p.lh_high_deg):
        assert p.spring_torque(edge - 1e-9) == pytest.approx(p.spring_torque(edge + 1e-9), abs=1e-8)
    assert p.spring_torque(p.spring.theta_LH_deg) == pytest.approx(0.0, abs=1e-5)


def test_hash_is_stable_and_keyed_by_values() -> None:
    p = load_params()
    assert p.hash() == load_params().hash()
    assert p.hash() != p.replace("friction", M_C_Nm=0.007).hash()
    assert p.hash(levels=6) != p.hash(levels=7)


def expect_error(data: dict[str, Any], *fragments: str) -> None:
    with pytest.raises(ConfigError) as exc:
        params_from_dict(data)
    msg = str(exc.value)
    for frag in fragments:
        assert frag in msg, msg


def test_missing_field() -> None:
    d = raw_default()
    del d["motor"]["J_kg_m2"]
    expect_error(d, "missing field motor.J_kg_m2")


def test_missing_section() -> None:
    d = raw_default()
    del d["sensor"]
    expect_error(d, "missing section [sensor]")


def test_unknown_field_typo() -> None:
    d = raw_default()
    d["motor"]["R_a_ohms"] = 2.0
    expect_error(d, "unknown field motor.R_a_ohms", "R_a_ohm")


def test_unknown_section() -> None:
    d = raw_default()
    d["motors"] = {}
    expect_error(d, "unknown section [motors]")


def test_wrong_type() -> None:
    d = raw_default()
    d["motor"]["R_a_ohm"] = "2.0"
    expect_error(d, "motor.R_a_ohm = '2.0'", "must be a number")


def test_wrong_type_integer() -> None:
    d = raw_default()
    d["design"]["levels"] = 6.5
    expect_error(d, "design.levels = 6.5", "integer")


@pytest.mark.parametrize(
    ("field", "value", "allowed"),
    [("gain_min", 1.2, "allowed range [0.1, 1.0]"), ("gain_max", 0.9, "allowed range [1.0, 10.0]")],
)
def test_authority_gain_range_must_contain_one(field: str, value: float, allowed: str) -> None:
    """The learned gain starts at 1 (the model's own motor): its range must contain it."""
    d = raw_default()
    d["authority"][field] = value
    expect_error(d, f"authority.{field} = {value}", allowed)


def test_non_physical_inertia() -> None:
    d = raw_default()
    d["motor"]["J_kg_m2"] = 0.0
    expect_error(d, "motor.J_kg_m2 = 0.0", "allowed range (0.0")


def test_empty_angle_range() -> None:
    d = raw_default()
    d["travel"]["theta_max_deg"] = 12.0
    expect_error(d, "travel.theta_max_deg = 12.0", "empty angle range")


def test_angle_range_without_limp_home() -> None:
    d = raw_default()
    d["travel"]["theta_min_deg"] = 25.0
    expect_error(d, "spring.theta_LH_deg = 20.0", "inside the travel")


def test_current_limit_below_what_moving_needs() -> None:
    d = raw_default()
    d["limits"]["i_a_max_A"] = 1.0
    d["design"]["i_a_max_A"] = 1.0
    expect_error(d, "limits.i_a_max_A = 1.0", "1.24")


def test_spring_preload_not_above_friction() -> None:
    d = raw_default()
    d["spring"]["above_preload_Nm"] = 0.006
    expect_error(d, "spring.above_preload_Nm = 0.006", "friction.M_C_Nm")


def test_design_limit_above_hard_limit() -> None:
    d = raw_default()
    d["design"]["omega_max_rad_s"] = 160.0
    expect_error(d, "design.omega_max_rad_s = 160.0", "150.0")


def test_bad_choice() -> None:
    d = raw_default()
    d["design"]["stop_model"] = "magic"
    expect_error(d, "design.stop_model = 'magic'", "'composite'")


def test_non_finite_value() -> None:
    d = raw_default()
    d["friction"]["M_C_Nm"] = float("inf")
    expect_error(d, "friction.M_C_Nm = inf", "finite")


def test_unreadable_and_invalid_toml(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="cannot read"):
        load_params(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[motor\nR_a_ohm = 2")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_params(bad)


def test_cli_reports_bad_file_without_traceback(tmp_path: Path) -> None:
    text = default_config_path().read_text().replace("J_kg_m2 = 1.372e-6", "J_kg_m2 = -1.0")
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    r = subprocess.run(
        [sys.executable, "-m", "etcgen", "model", "--config", str(bad)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert r.returncode == 2
    assert "motor.J_kg_m2 = -1.0" in r.stderr
    assert "Traceback" not in r.stderr


def test_stored_params_fill_new_estimator_fields_but_not_synthesis_ones() -> None:
    """An artifact written before a field was added: the estimator / prefilter / sensor fields
    come from the shipped default, a missing synthesis field is an error naming it."""
    from etcgen.config import stored_params

    full = load_params().to_dict()
    old = {k: dict(v) for k, v in full.items()}
    del old["ukf"]["gate_reacquire"]
    assert stored_params(old) == load_params()
    del old["limits"]["u_max_V"]
    with pytest.raises(ConfigError, match=r"limits\.u_max_V"):
        stored_params(old)
