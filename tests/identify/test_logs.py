"""Bad logs are refused with the file, the column and the row named, and nothing is written."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from etcgen.cli import main
from etcgen.config import load_params
from etcgen.identify.fit import quasi_static_guess
from etcgen.identify.logs import LogError, read_log, write_log

P = load_params()


def _good(n: int = 1500, dt: float = 1e-3) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = np.arange(n) * dt
    u = 0.5 * np.sin(2 * np.pi * t)
    th = 20.0 + 0.11 * np.round(10 * np.sin(2 * np.pi * t))
    return t, u, th


def _csv(tmp_path: Path, text: str) -> Path:
    f = tmp_path / "log.csv"
    f.write_text(text)
    return f


def _rows(t: np.ndarray, u: np.ndarray, th: np.ndarray) -> list[str]:
    return [f"{a:.6f},{b:.6f},{c:.6f}" for a, b, c in zip(t, u, th, strict=True)]


def test_a_good_log_reads_with_its_sample_time(tmp_path: Path) -> None:
    t, u, th = _good()
    f = tmp_path / "ok.csv"
    write_log(f, t, u, th, current=0.1 * u)
    log = read_log(f, P)
    assert log.dt == pytest.approx(1e-3)
    assert log.current is not None and len(log.theta) == len(t)


@pytest.mark.parametrize(
    ("header", "match"),
    [
        ("t_s,u_volt", "column 'theta_deg' missing"),
        ("t_s,u_volt,theta", "column 'theta'"),
        ("time,u_volt,theta_deg", "column 'time'"),
    ],
)
def test_a_missing_or_misnamed_column_is_named(tmp_path: Path, header: str, match: str) -> None:
    t, u, th = _good()
    body = [",".join(r.split(",")[: len(header.split(","))]) for r in _rows(t, u, th)]
    with pytest.raises(LogError, match=match):
        read_log(_csv(tmp_path, "\n".join([header, *body])), P)


def _broken(tmp_path: Path, row: int, col: int, cell: str) -> Path:
    t, u, th = _good()
    rows = [r.split(",") for r in _rows(t, u, th)]
    rows[row][col] = cell
    return _csv(tmp_path, "\n".join(["t_s,u_volt,theta_deg", *(",".join(r) for r in rows)]))


@pytest.mark.parametrize(
    ("row", "col", "cell", "match"),
    [
        (40, 1, "nan", r"column u_volt, row 42: 'nan' is not finite"),
        (40, 2, "", r"column theta_deg, row 42: empty cell"),
        (7, 0, "0.002", r"column t_s, row 9: time 0.002 does not increase"),
        (7, 0, "0.0075", r"column t_s, row 9: step"),
        (100, 2, "120.0", r"column theta_deg, row 102: 120.0 deg outside the sensor range"),
        (100, 1, "7.5", r"column u_volt, row 102: 7.5 V beyond the voltage limit"),
    ],
)
def test_a_bad_cell_is_named_by_file_column_and_row(
    tmp_path: Path, row: int, col: int, cell: str, match: str
) -> None:
    f = _broken(tmp_path, row, col, cell)
    with pytest.raises(LogError, match=match) as exc:
        read_log(f, P)
    assert str(f) in str(exc.value)


def test_a_log_too_short_or_off_the_sample_range_is_refused(tmp_path: Path) -> None:
    t, u, th = _good(n=300)
    f = tmp_path / "short.csv"
    write_log(f, t, u, th)
    with pytest.raises(LogError, match="too short"):
        read_log(f, P)
    t, u, th = _good(n=200, dt=0.01)
    write_log(f, t, u, th)
    with pytest.raises(LogError, match=r"sample time 10 ms: allowed range \[0.5, 5\] ms"):
        read_log(f, P)


def test_no_sliding_below_limp_home_makes_the_lower_spring_not_identifiable(
    tmp_path: Path,
) -> None:
    # the plate only ever slides above limp-home: a slow rise from LH and back
    n = 4000
    t = np.arange(n) * 1e-3
    th = 20.0 + 40.0 * np.sin(np.pi * t / 4.0)
    u = 0.9 + 0.1 * np.cos(np.pi * t / 4.0)
    f = tmp_path / "above_only.csv"
    write_log(f, t, u, 0.11 * np.round(th / 0.11))
    with pytest.raises(LogError, match="below_preload_Nm is not identifiable from these logs"):
        quasi_static_guess([read_log(f, P)], P)


def test_the_command_refuses_a_bad_log_and_writes_no_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    f = _broken(tmp_path, 40, 2, "")
    out = tmp_path / "my.toml"
    assert main(["identify", str(f), "--out", str(out)]) == 2
    assert "column theta_deg, row 42: empty cell" in capsys.readouterr().err
    assert not out.exists()


def _angle_log(tmp_path: Path, th: np.ndarray, current: np.ndarray | None = None) -> Path:
    """A 1 ms log of the angle ``th`` (quantised as the sensor reads it) under a small voltage."""
    t = np.arange(len(th)) * 1e-3
    f = tmp_path / "unexciting.csv"
    write_log(f, t, 0.5 * np.sin(2 * np.pi * t), 0.11 * np.round(th / 0.11), current)
    return f


def _sine(mean: float, amp: float, hz: float, n: int = 3000) -> np.ndarray:
    return mean + amp * np.sin(2 * np.pi * hz * np.arange(n) * 1e-3)


def _one_way() -> np.ndarray:
    """Held at 45 deg, a fast fall to 35 deg (100 deg/s), then a slow one to 14 deg (10 deg/s):
    the plate slides only downwards, on both segments."""
    return np.concatenate(
        [np.full(200, 45.0), np.linspace(45.0, 35.0, 100), np.linspace(35.0, 14.0, 2100)]
    )


@pytest.mark.parametrize(
    ("theta", "with_current", "match"),
    [
        (_sine(30.0, 8.0, 1.5), False, r"theta_LH_deg .*no log crosses the limp-home band"),
        (_sine(20.0, 5.0, 0.25), False, r"J_kg_m2 .*never moves faster than"),
        (_sine(25.0, 10.0, 1.5), True, r"R_a_ohm .*never exceeds 0.1 A"),
        (_sine(17.3, 3.3, 4.0), False, r"above_preload_Nm .*never slides above limp-home"),
        (_one_way(), False, r"M_C_Nm .*never slides both ways"),
    ],
    ids=["no-LH-crossing", "no-fast-move", "no-current", "no-upper-slide", "one-way"],
)
def test_an_experiment_that_does_not_excite_a_parameter_names_it_and_writes_nothing(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    theta: np.ndarray,
    with_current: bool,
    match: str,
) -> None:
    cur = np.full(len(theta), 0.05) if with_current else None
    f = _angle_log(tmp_path, theta, cur)
    out = tmp_path / "my.toml"
    assert main(["identify", str(f), "--out", str(out), "--quiet", "--jobs", "1"]) == 2
    err = capsys.readouterr().err
    assert re.search(match, err), err
    assert "is not identifiable from these logs" in err
    assert not out.exists()
