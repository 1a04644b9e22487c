"""Identification of drawn throttles from the shipped plan: identified against true values.

For each of ``--draws`` throttles drawn from the robustness spread (``etcgen.bench.robust``:
draw number seed + i) the shipped excitation plan
(``etcgen identify --experiment``) is run on the CT plant (``etcgen.model.plant``, located
switching events) with the sensor's quantisation (``etcgen.model.sensor``), logged once with and
once without a current column at 1 mA resolution, and identified with the default file as BASE.
Prints per parameter the worst error of the draws, against the bounds (and goals: half), and
the wall time of the slowest identification. A constant load torque is not separable from the
spring preloads (it adds to the spring on both segments), so the preloads are compared as the
angle sees them: above + m_L and below - m_L.

    python benchmarks/bench_identify.py [--draws 20] [--json FILE] [--results]

The loop closed on the identified throttles (identify -> synth -> emit -> SIL) is
``benchmarks/bench_identify_loop.py``.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")  # small matrices: BLAS threads only contend
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np
import results  # benchmarks/results.py: --results writes docs/results.md

from etcgen.bench.robust import Throttle, draw_plant
from etcgen.config import ConfigError, ThrottleParams, load_params
from etcgen.identify.fit import MAX_EVALUATIONS, fit
from etcgen.identify.logs import read_log, write_log
from etcgen.identify.plan import build_plan
from etcgen.model.plant import ThrottlePlant
from etcgen.model.sensor import AngleSensor

#: Bounds on |identified - true| (relative, or degrees for theta_LH); the goals are half.
BOUNDS = {
    "R_a_ohm": 0.05,
    "K_t_Nm_per_A": 0.05,
    "J_kg_m2": 0.10,
    "M_C_Nm": 0.10,
    "above_preload_Nm": 0.05,
    "below_preload_Nm": 0.05,
    "theta_LH_deg": 0.08,
}
CURRENT_RESOLUTION_A = 1e-3


def record_plan(thr: Throttle, u: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """The plan run on a drawn throttle: quantised angle and the true current at each sample
    start (the angle read before the sample's voltage acts)."""
    q, m_L = thr.params, thr.m_L_Nm
    plant = ThrottlePlant(q)
    plant.reset_at_rest(q.spring.theta_LH_deg, u=float(u[0]), m_L=m_L)
    sensor = AngleSensor.from_params(q)
    th = np.empty(len(u))
    cur = np.empty(len(u))
    for k, uk in enumerate(u):
        th[k] = sensor.read(plant.theta_deg)
        cur[k] = plant.current_A(float(uk))
        plant.step(float(uk), m_L, duration=dt)
    return th, cur


def true_value(thr: Throttle, name: str) -> float:
    """The true value of a fitted parameter; the preloads as the angle sees them: a constant
    load torque adds to the spring on both segments (above + m_L, below - m_L)."""
    q = thr.params
    if name == "above_preload_Nm":
        return q.spring.above_preload_Nm + thr.m_L_Nm
    if name == "below_preload_Nm":
        return q.spring.below_preload_Nm - thr.m_L_Nm
    for sec in ("motor", "friction", "spring"):
        if hasattr(getattr(q, sec), name):
            return float(getattr(getattr(q, sec), name))
    raise KeyError(name)


def errors(thr: Throttle, values: dict[str, float], base: ThrottleParams) -> dict[str, float]:
    """Identified against true: relative errors, theta_LH in degrees; without R_a fitted the
    R_a-proportional ones (J, M_C, preloads) also as products with R_a."""
    q = thr.params
    out = {}
    for name in BOUNDS:
        if name not in values:
            continue
        tv = true_value(thr, name)
        out[name] = values[name] - tv if name == "theta_LH_deg" else values[name] / tv - 1.0
    if "R_a_ohm" not in values:
        r_true = q.motor.R_a_ohm
        r_base = base.motor.R_a_ohm
        for name in ("J_kg_m2", "M_C_Nm", "above_preload_Nm", "below_preload_Nm"):
            out[name + " x R_a"] = values[name] * r_base / (true_value(thr, name) * r_true) - 1.0
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--draws", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", metavar="FILE", default=None)
    ap.add_argument("--jobs", type=int, default=2, help="worker processes of each fit")
    ap.add_argument("--max-evaluations", type=int, default=MAX_EVALUATIONS, help="per fit")
    args = ap.parse_args(argv)
    base = load_params()
    plan = build_plan(base)
    dt = float(plan.t_s[1] - plan.t_s[0])
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for d in range(args.draws):
            thr = draw_plant(base, args.seed + d)
            th, cur = record_plan(thr, plan.u_volt, dt)
            cur_q = CURRENT_RESOLUTION_A * np.round(cur / CURRENT_RESOLUTION_A)
            for with_current in (True, False):
                path = Path(tmp) / f"draw{d}_{int(with_current)}.csv"
                write_log(path, plan.t_s, plan.u_volt, th, cur_q if with_current else None)
                t0 = time.perf_counter()
                try:
                    res = fit(
                        [read_log(path, base)], base, max_nfev=args.max_evaluations, jobs=args.jobs
                    )
                except ConfigError as exc:
                    rows.append({"draw": d, "current": with_current, "error": str(exc)})
                    print(f"draw {d:2d} current={with_current}: {exc}", flush=True)
                    continue
                wall = time.perf_counter() - t0
                err = errors(thr, res.values, base)
                rows.append(
                    {
                        "draw": d,
                        "current": with_current,
                        "wall_s": wall,
                        "errors": err,
                        "fit_rms_deg": res.fit_rms_deg,
                        "validation_rms_deg": res.validation_rms_deg,
                        "nfev": res.nfev,
                    }
                )
                worst = ", ".join(f"{k} {v:+.4f}" for k, v in err.items())
                print(
                    f"draw {d:2d} current={with_current!s:5}: {wall:5.1f} s, fit rms "
                    f"{res.fit_rms_deg:.4f} deg, validation {res.validation_rms_deg:.4f} deg; "
                    f"{worst}",
                    flush=True,
                )
    print(summary_table(rows))
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2))
    return 0


def summary_table(rows: list[dict]) -> str:
    """Worst |error| of the draws per parameter, with and without the current column."""
    lines = [
        f"{'parameter':<28} {'bound':>7} {'goal':>7} {'worst (with i_a)':>17} "
        f"{'worst (angle only)':>19}"
    ]
    keys: list[str] = []
    for r in rows:
        for k in r.get("errors", {}):
            if k not in keys:
                keys.append(k)
    for k in keys:
        b = BOUNDS.get(k.replace(" x R_a", ""), float("nan"))
        cells = []
        for cur in (True, False):
            vals = [
                abs(r["errors"][k])
                for r in rows
                if r["current"] is cur and k in r.get("errors", {})
            ]
            cells.append(max(vals) if vals else float("nan"))
        unit = " deg" if k == "theta_LH_deg" else ""

        def fmt(v: float, unit: str = unit) -> str:
            return f"{v:.4f}{unit}" if unit else f"{100 * v:.2f} %"

        lines.append(f"{k:<28} {fmt(b):>7} {fmt(b / 2):>7} {fmt(cells[0]):>17} {fmt(cells[1]):>19}")
    ok = [r for r in rows if "wall_s" in r]
    failed = [r for r in rows if "error" in r]
    if ok:
        lines.append(
            f"slowest identification {max(r['wall_s'] for r in ok):.1f} s "
            f"(mean {np.mean([r['wall_s'] for r in ok]):.1f} s) of {len(ok)} fits; "
            f"worst validation rms {max(r['validation_rms_deg'] for r in ok):.4f} deg"
        )
    if failed:
        lines.append(f"{len(failed)} fits refused: " + "; ".join(r["error"] for r in failed))
    return "\n".join(lines)


if __name__ == "__main__":
    results.run(main)
