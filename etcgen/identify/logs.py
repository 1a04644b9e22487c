"""Reading and checking bench logs: ``t_s,u_volt,theta_deg[,i_a_A]`` at a fixed sample time.

Row k holds the time t_k, the voltage applied from t_k to t_k+1 (held), the angle the sensor
read at t_k (quantised) and, optionally, the armature current a bench probe read at t_k. Every
check names the file, the column and the row (the line number in the file, header = 1).
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from etcgen.config import ConfigError, ThrottleParams

Array = NDArray[np.float64]

REQUIRED = ("t_s", "u_volt", "theta_deg")
OPTIONAL = ("i_a_A",)
#: Sample times a log may have [s].
MIN_DT_S, MAX_DT_S = 5e-4, 5e-3
#: Relative jitter of a time step that still counts as the fixed sample time.
DT_REL_TOL = 1e-3
#: Shortest log [s]: a few electromechanical time constants and one return of the spring.
MIN_LOG_S = 1.0


class LogError(ConfigError):
    """A log cannot be used; the message names the file, the column and the row."""


@dataclass(frozen=True)
class BenchLog:
    """One checked log."""

    path: str
    dt: float
    t: Array
    u: Array
    theta: Array
    current: Array | None

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0] + self.dt)


def read_log(path: str | Path, p: ThrottleParams) -> BenchLog:
    """Parse and check one log against the BASE file's sensor range and voltage limit."""
    name = str(path)
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise LogError(f"{name}: cannot read: {exc.strerror}") from None
    rows = list(csv.reader(text.splitlines()))
    if not rows:
        raise LogError(f"{name}: empty file; expected the header {','.join(REQUIRED)}[,i_a_A]")
    header = [h.strip() for h in rows[0]]
    for h in header:
        if h not in REQUIRED + OPTIONAL:
            raise LogError(
                f"{name}: column {h!r} in the header (row 1): allowed columns "
                f"{', '.join(REQUIRED + OPTIONAL)}"
            )
    for h in REQUIRED:
        if h not in header:
            raise LogError(
                f"{name}: column {h!r} missing in the header (row 1): {','.join(header)}"
            )
    if len(set(header)) != len(header):
        raise LogError(f"{name}: a column appears twice in the header (row 1)")
    data = np.empty((len(rows) - 1, len(header)))
    for r, row in enumerate(rows[1:]):
        line = r + 2
        if len(row) != len(header):
            raise LogError(f"{name}: row {line}: {len(row)} cells, the header has {len(header)}")
        for c, cell in enumerate(row):
            try:
                v = float(cell)
            except ValueError:
                what = "empty cell" if not cell.strip() else f"{cell!r} is not a number"
                raise LogError(f"{name}: column {header[c]}, row {line}: {what}") from None
            if not math.isfinite(v):
                raise LogError(f"{name}: column {header[c]}, row {line}: {cell!r} is not finite")
            data[r, c] = v
    col = {h: data[:, i] for i, h in enumerate(header)}
    t, u, th = col["t_s"], col["u_volt"], col["theta_deg"]
    if len(t) < 2:
        raise LogError(f"{name}: {len(t)} data rows: too short")
    d = np.diff(t)
    bad = np.flatnonzero(d <= 0.0)
    if bad.size:
        raise LogError(
            f"{name}: column t_s, row {bad[0] + 3}: time {float(t[bad[0] + 1])!r} does not "
            "increase "
            f"(previous {float(t[bad[0]])!r})"
        )
    dt = float(np.median(d))
    bad = np.flatnonzero(np.abs(d - dt) > DT_REL_TOL * dt)
    if bad.size:
        raise LogError(
            f"{name}: column t_s, row {bad[0] + 3}: step {d[bad[0]]:.6g} s differs from the "
            f"log's fixed sample time {dt:.6g} s"
        )
    if not MIN_DT_S - 1e-12 <= dt <= MAX_DT_S + 1e-12:
        raise LogError(
            f"{name}: column t_s: sample time {dt * 1e3:.4g} ms: allowed range "
            f"[{MIN_DT_S * 1e3:g}, {MAX_DT_S * 1e3:g}] ms"
        )
    if (len(t)) * dt < MIN_LOG_S:
        raise LogError(
            f"{name}: {len(t)} rows ({len(t) * dt:.3g} s): too short, at least {MIN_LOG_S:g} s"
        )
    sen = p.sensor
    bad = np.flatnonzero((th < sen.min_deg) | (th > sen.max_deg))
    if bad.size:
        raise LogError(
            f"{name}: column theta_deg, row {bad[0] + 2}: {float(th[bad[0]])!r} deg outside the "
            f"sensor range [{sen.min_deg}, {sen.max_deg}] deg"
        )
    u_max = p.limits.u_max_V
    bad = np.flatnonzero(np.abs(u) > u_max)
    if bad.size:
        raise LogError(
            f"{name}: column u_volt, row {bad[0] + 2}: {float(u[bad[0]])!r} V beyond the voltage "
            f"limit +-{u_max} V"
        )
    return BenchLog(name, dt, t, u, th, col.get("i_a_A"))


def write_log(
    path: str | Path, t: Array, u: Array, theta: Array, current: Array | None = None
) -> None:
    """Write a log in the format read_log reads (used to record simulated benches)."""
    head = "t_s,u_volt,theta_deg" + (",i_a_A" if current is not None else "")
    lines = [head]
    for k in range(len(t)):
        row = f"{t[k]:.6f},{u[k]:.6f},{theta[k]:.6f}"
        if current is not None:
            row += f",{current[k]:.6f}"
        lines.append(row)
    Path(path).write_text("\n".join(lines) + "\n")
