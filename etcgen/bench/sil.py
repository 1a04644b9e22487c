"""The SIL bench: the paper's experiments in closed loop for the time-optimal
controller (the generated etc_step, host build over cffi) and the PID + feedforward baseline,
with per-step metrics, ramp tracking, limits and the levels / fallbacks the law used.

``run_bench`` is what ``etcgen sil`` runs; ``bench_table`` formats its result.
"""

from __future__ import annotations

import dataclasses
import hashlib
import time
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

import etcgen
from etcgen.bench.cstep import CStep
from etcgen.bench.metrics import DEMANDS, StepMetrics, step_metrics
from etcgen.bench.pid import PidController
from etcgen.bench.random_refs import robust_reference
from etcgen.bench.robust import (
    DEVIATIONS,
    EDGES,
    N_CORNERS,
    Throttle,
    corner_plant,
    describe_corner,
    deviation_thirds,
    draw_load,
    draw_plant,
    edge_plant,
    plant_deviation,
)
from etcgen.config import ThrottleParams
from etcgen.kit.emit import emit
from etcgen.model.closed_loop import Record, run
from etcgen.model.plant import SampleTrace, ThrottlePlant
from etcgen.model.scenarios import SCENARIOS, Scenario
from etcgen.model.sensor import AngleSensor
from etcgen.paths import build_dir
from etcgen.synthesis.artifact import ControllerArtifact
from etcgen.synthesis.law import OUTSIDE

Array = NDArray[np.float64]
#: The controllers of the bench: "optimal" is the time-optimal law of Sec. IV with its UKF and
#: prefilter (the generated etc_step), "pid" the PID + feedforward baseline (firmware/pid).
CONTROLLERS = ("optimal", "pid")
#: The ramp is judged outside and inside LH +- this band (paper Fig. 11b).
RAMP_LH_BAND_DEG = 0.5


class OptimalController:
    """The generated etc_step as the harness's Controller; logs status, r_f and call time."""

    def __init__(self, src_dir: Path, m_f_scale: float) -> None:
        self.c = CStep(src_dir, m_f_scale)
        self.status: list[int] = []
        self.governed: list[bool] = []
        self.r_f: list[float] = []
        self.seconds: list[float] = []

    def init(self, theta_meas_deg: float) -> None:
        self.c.init(theta_meas_deg)
        self.status, self.governed, self.r_f, self.seconds = [], [], [], []

    def step(self, theta_meas_deg: float, ref_deg: float) -> float:
        t0 = time.perf_counter()
        u = self.c.step(theta_meas_deg, ref_deg)
        self.seconds.append(time.perf_counter() - t0)
        self.status.append(self.c.status)
        self.governed.append(bool(self.c.ctx.governed))
        self.r_f.append(float(self.c.ctx.r_f))
        return u


def _codegen_stamp(templates: Path | None = None) -> str:
    """Hash of the code that decides the emitted sources: the templates the emitter renders
    (``templates``; default the ``etcgen.templates`` resources) and every module of the
    ``etcgen`` package (the code generator and what it reads: the model, the filter, the control
    step), so that cached sources are emitted again when any of it changes, wherever the package
    is installed from."""
    h = hashlib.sha256()
    if templates is None:
        templates = Path(str(resources.files("etcgen.templates")))
    package = Path(etcgen.__file__).parent
    for d, pattern in ((templates, "*.j2"), (package, "*.py")):
        for f in sorted(d.rglob(pattern)):
            h.update(str(f.relative_to(d)).encode() + f.read_bytes())
    return h.hexdigest()[:12]


def sources_for(art: ControllerArtifact, params: ThrottleParams) -> Path:
    """Emitted sources of the artifact with the step parameters ``params`` (cached by both and
    by the code generator's own hash)."""
    key = f"{art.digest()[:12]}-{params.hash()[:12]}-{_codegen_stamp()}"
    d = build_dir() / "sil" / f"src-{key}"
    if not (d / "manifest.json").exists():
        emit(art, d, "fixed", params)
    return d


@dataclass
class RunResult:
    """One scenario with one controller."""

    scenario: str
    controller: str
    record: Record
    steps: list[StepMetrics]
    max_current_A: float
    max_omega_rad_s: float
    ramp: dict[str, float] = field(default_factory=dict)
    levels: dict[int, int] = field(default_factory=dict)  # level (or -1 fallback) -> samples
    governed: int = 0  # samples the law answered for the governed reference
    step_us: tuple[float, float] = (0.0, 0.0)  # median, worst wall time per etc_step
    r_f: Array = field(default_factory=lambda: np.zeros(0))

    def summary(self) -> dict[str, Any]:
        st = self.steps
        out: dict[str, Any] = {
            "scenario": self.scenario,
            "controller": self.controller,
            "steps": [dataclasses.asdict(s) for s in st],
            "worst_settling_ms": 1e3 * max((s.settling_s for s in st), default=0.0),
            "worst_overshoot_deg": max((s.overshoot_deg for s in st), default=0.0),
            "mean_ss_error_deg": float(np.mean([s.ss_error_deg for s in st])) if st else 0.0,
            "worst_ss_error_deg": max((s.ss_error_deg for s in st), default=0.0),
            "worst_u_p2p_mV": 1e3 * max((s.u_p2p_ss_V for s in st), default=0.0),
            "max_current_A": self.max_current_A,
            "max_omega_rad_s": self.max_omega_rad_s,
            "fallback_samples": self.levels.get(OUTSIDE, 0),
            "governed_samples": self.governed,
            "levels": {str(k): v for k, v in sorted(self.levels.items())},
        }
        if self.ramp:
            out["ramp"] = self.ramp
        if self.controller == "optimal":
            out["step_us_median"], out["step_us_worst"] = self.step_us
        return out


def ramp_metrics(rec: Record, r_f: Array, p: ThrottleParams) -> dict[str, float]:
    """max |r_f - theta| and |r - theta| outside and inside LH +- RAMP_LH_BAND_DEG while the
    reference ramps (and until it holds again)."""
    moving = np.flatnonzero(np.diff(rec.r) != 0)
    if moving.size == 0:
        return {}
    sel = np.arange(moving[0], min(moving[-1] + 2, len(rec.r)))
    th = rec.theta[sel]
    near = np.abs(th - p.spring.theta_LH_deg) <= RAMP_LH_BAND_DEG
    e_f = np.abs(r_f[sel] - th) if r_f.size else np.abs(rec.r[sel] - th)
    e_r = np.abs(rec.r[sel] - th)

    def worst(e: Array, m: NDArray[np.bool_]) -> float:
        return float(e[m].max()) if m.any() else 0.0

    return {
        "max_rf_err_outside_lh_deg": worst(e_f, ~near),
        "max_rf_err_inside_lh_deg": worst(e_f, near),
        "max_r_err_outside_lh_deg": worst(e_r, ~near),
        "max_r_err_inside_lh_deg": worst(e_r, near),
        "u_p2p_V": float(np.ptp(rec.u[sel])),
    }


def run_one(
    name: str,
    controller: Any,
    scenario: Scenario,
    params: ThrottleParams,
    plant_params: ThrottleParams | None = None,
    sensor: AngleSensor | None = None,
    m_L_Nm: float = 0.0,
    load_from_s: float = 0.0,
    power_loss_from_s: float | None = None,
    const_load_Nm: float = 0.0,
) -> RunResult:
    """``scenario`` with one controller on the plant ``plant_params`` (default: the design),
    a load step ``m_L_Nm`` from ``load_from_s`` and a constant load ``const_load_Nm``."""
    plant = LoadedPlant(params if plant_params is None else plant_params, const_load_Nm)
    rec = run(
        controller,
        scenario,
        params,
        plant_params,
        sensor,
        m_L_Nm,
        load_from_s,
        power_loss_from_s,
        plant,
    )
    levels: dict[int, int] = {}
    governed = 0
    r_f = np.zeros(0)
    step_us = (0.0, 0.0)
    if isinstance(controller, OptimalController):
        vals, counts = np.unique(controller.status, return_counts=True)
        levels = {int(v): int(c) for v, c in zip(vals, counts, strict=True)}
        governed = int(sum(controller.governed))
        r_f = np.array(controller.r_f)
        us = 1e6 * np.array(controller.seconds)
        step_us = (float(np.median(us)), float(us.max()))
    return RunResult(
        scenario.name,
        name,
        rec,
        step_metrics(rec),
        float(rec.max_abs_current.max()),
        float(rec.max_abs_omega.max()),
        ramp_metrics(rec, r_f, params)
        if any(seg[0] == "ramp" for seg in scenario.segments)
        else {},
        levels,
        governed,
        step_us,
        r_f,
    )


def make_controllers(
    names: list[str], art: ControllerArtifact | None, params: ThrottleParams
) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for name in names:
        if name == "optimal":
            if art is None:
                raise ValueError("the time-optimal controller needs an artifact")
            out[name] = OptimalController(sources_for(art, params), params.design.m_f_scale)
        elif name == "pid":
            out[name] = PidController(params)
        else:
            raise ValueError(f"unknown controller {name!r}; allowed: {', '.join(CONTROLLERS)}")
    return out


def run_bench(
    scenarios: list[Scenario],
    controllers: list[str],
    params: ThrottleParams,
    art: ControllerArtifact | None,
    plant_params: ThrottleParams | None = None,
) -> list[RunResult]:
    """Every scenario with every controller, on the nominal (or ``plant_params``) plant."""
    ctrl = make_controllers(controllers, art, params)
    return [
        run_one(name, c, sc, params, plant_params) for sc in scenarios for name, c in ctrl.items()
    ]


#: The metric columns of the bench tables (bench_table, etcgen.bench.faults.fault_table).
METRIC_HEAD = (
    f"{'settle ms':>9} {'over deg':>8} {'ss err':>7} {'u p2p mV':>8} {'|i| A':>6} {'|w| rad/s':>9}"
)


def metric_cells(s: dict[str, Any]) -> str:
    """The METRIC_HEAD columns of one RunResult.summary()."""
    return (
        f"{s['worst_settling_ms']:>9.1f} {s['worst_overshoot_deg']:>8.3f} "
        f"{s['worst_ss_error_deg']:>7.3f} {s['worst_u_p2p_mV']:>8.1f} "
        f"{s['max_current_A']:>6.2f} {s['max_omega_rad_s']:>9.1f}"
    )


def bench_table(results: list[RunResult]) -> str:
    """One line per scenario and controller."""
    head = f"{'scenario':<18} {'ctrl':<4} {METRIC_HEAD} {'fallback':>8} {'governed':>8}"
    lines = [head, "-" * len(head)]
    for r in results:
        s = r.summary()
        lines.append(
            f"{r.scenario:<18} {r.controller:<4} {metric_cells(s)} {s['fallback_samples']:>8d} "
            f"{s['governed_samples']:>8d}"
        )
        if r.ramp:
            rp = r.ramp
            lines.append(
                f"{'':<18} ramp: |r_f-theta| {rp['max_rf_err_outside_lh_deg']:.3f} outside / "
                f"{rp['max_rf_err_inside_lh_deg']:.3f} inside LH, |r-theta| "
                f"{rp['max_r_err_outside_lh_deg']:.3f} / {rp['max_r_err_inside_lh_deg']:.3f} deg"
            )
    return "\n".join(lines)


#: The named scenarios of the robustness runs: 2-degree squares and stairs, the 15-degree stairs.
ROBUST_SCENARIOS = ("square2_below_lh", "stairs2_above_lh", "stairs15")
#: The load step of a robustness run comes this long after the start (plate at rest).
ROBUST_LOAD_AT_S = 0.05
#: The kinds of throttles ``run_robust`` runs on: seeded draws of the spread, each factor alone
#: at each edge (``robust.EDGES``), the corners of the motor box.
ROBUST_PLANTS = ("draws", "edges", "corners")


def robust_params(params: ThrottleParams) -> ThrottleParams:
    """The time-optimal controller's parameters with the UKF's m_L state on (it takes up a
    load torque and any steady torque error of the model): a fault case's variant."""
    return params.replace("ukf", load_state=True)


def robust_controllers(
    controllers: list[str], art: ControllerArtifact | None, params: ThrottleParams
) -> dict[str, Any]:
    """The controllers with the time-optimal one on ``robust_params``."""
    ctrl: dict[str, Any] = {}
    for name in controllers:
        p = robust_params(params) if name == "optimal" else params
        ctrl.update(make_controllers([name], art, p))
    return ctrl


class LoadedPlant(ThrottlePlant):
    """The CT plant with a constant load torque (motor side) on top of the run's load step,
    at rest from the start too (airflow on the plate)."""

    def __init__(self, params: ThrottleParams, m_L_Nm: float) -> None:
        super().__init__(params)
        self.m_const = m_L_Nm

    def reset_at_rest(self, theta_deg: float, u: float = 0.0, m_L: float = 0.0) -> None:
        super().reset_at_rest(theta_deg, u, m_L + self.m_const)

    def step(self, u: float, m_L: float = 0.0, duration: float | None = None) -> SampleTrace:
        return super().step(u, m_L + self.m_const, duration)


def robust_throttle(params: ThrottleParams, kind: str, i: int, seed0: int = 0) -> Throttle:
    """Throttle ``i`` of ``kind`` (ROBUST_PLANTS): draw seed0 + i, edge i, corner i."""
    if kind == "draws":
        return draw_plant(params, seed0 + i)
    if kind == "edges":
        return edge_plant(params, EDGES[i])
    if kind == "corners":
        return corner_plant(params, i)
    raise ValueError(f"unknown plant kind {kind!r}; allowed: {', '.join(ROBUST_PLANTS)}")


def robust_count(kind: str, n: int) -> int:
    """How many throttles ``run_robust`` runs for ``kind`` and a requested ``n``: n draws, all
    the edges or corners (n ignored)."""
    return {"draws": n, "edges": len(EDGES), "corners": N_CORNERS}[kind]


def judge_steps(steps: list[StepMetrics], nominal: bool = False) -> dict[str, Any]:
    """Every step against every demand (``metrics.DEMANDS``): steps, those meeting all, the
    misses per demand and the limit cycles at rest."""
    miss = {d: 0 for d in DEMANDS.NAMES}
    ok = 0
    for s in steps:
        v = DEMANDS.violations(s, nominal)
        ok += not v
        for d in v:
            miss[d] += 1
    return {
        "n": len(steps),
        "ok": ok,
        "miss": miss,
        "limit_cycles": sum(s.limit_cycle for s in steps),
    }


def _robust_job(job: tuple[Any, ...]) -> list[dict[str, Any]]:
    """One throttle of ``run_robust``: every case with every controller (a worker's unit)."""
    params, kind, i, seed0, src, names, random_steps, scenarios = job
    ctrl: dict[str, Any] = {}
    for name in names:
        if name == "optimal":
            ctrl[name] = OptimalController(src, params.design.m_f_scale)
        else:
            ctrl.update(make_controllers([name], None, params))
    t = robust_throttle(params, kind, i, seed0)
    m_L = draw_load(params, seed0 + i)
    label = {"draws": f"draw {seed0 + i}", "edges": EDGES[i] if kind == "edges" else ""}.get(
        kind, describe_corner(i)
    )
    cases: list[tuple[Scenario, float]] = [(SCENARIOS[n], m_L) for n in scenarios]
    if random_steps:
        cases.insert(0, (robust_reference(params, seed0 + i, random_steps), 0.0))
    rows = []
    for sc, load_step in cases:
        for name, c in ctrl.items():
            res = run_one(
                name, c, sc, params, t.params, None, load_step, ROBUST_LOAD_AT_S, None, t.m_L_Nm
            )
            s = res.summary()
            for st, d in zip(s["steps"], res.steps, strict=True):
                st["limit_cycle"] = d.limit_cycle
                st["violations"] = DEMANDS.violations(d)
            rows.append(
                {
                    "draw": i,
                    "label": label,
                    "case": "random" if sc.name.startswith("random") else sc.name,
                    "m_L_Nm": load_step,
                    "plant": plant_deviation(params, t),
                    **judge_steps(res.steps),
                    **s,
                }
            )
    return rows


def run_robust(
    n: int,
    controllers: list[str],
    params: ThrottleParams,
    art: ControllerArtifact | None,
    seed0: int = 0,
    kind: str = "draws",
    random_steps: int = 0,
    scenarios: tuple[str, ...] = ROBUST_SCENARIOS,
    jobs: int = 1,
    indices: list[int] | None = None,
) -> dict[str, Any]:
    """The controllers, as the parameter file configures them, on throttles of the spread
    (``etcgen.bench.robust``): ``kind`` "draws" (N seeded draws), "edges" (each factor alone
    at each edge) or "corners" (the motor box). On each throttle, with its constant load: the
    named ``scenarios`` with a +-20 % M_C load step at ROBUST_LOAD_AT_S, and with
    ``random_steps`` > 0 that many seeded random steps (``random_refs.robust_reference``).
    Every step is judged by every demand (``judge_steps``). ``jobs`` worker processes (one
    throttle each); ``indices``: only those throttles of the kind. Returns the worst figures
    and the step totals per controller, and one row per throttle, case and controller."""
    count = robust_count(kind, n)
    todo = list(range(count)) if indices is None else list(indices)
    if any(not 0 <= i < count for i in todo):
        raise ValueError(f"throttle indices {todo}: allowed range [0, {count - 1}]")
    src = sources_for(art, params) if "optimal" in controllers and art is not None else None
    if "optimal" in controllers and src is None:
        raise ValueError("the time-optimal controller needs an artifact")
    work = [(params, kind, i, seed0, src, controllers, random_steps, scenarios) for i in todo]
    rows: list[dict[str, Any]] = []
    if jobs > 1 and len(todo) > 1:
        from concurrent.futures import ProcessPoolExecutor

        if src is not None:  # build the host library once, before the workers load it
            CStep(src, params.design.m_f_scale)

        with ProcessPoolExecutor(min(jobs, len(todo))) as ex:
            for part in ex.map(_robust_job, work):
                rows += part
    else:
        for w in work:
            rows += _robust_job(w)
    worst: dict[str, Any] = {}
    lim = params.limits
    for name in controllers:
        mine = [r for r in rows if r["controller"] == name]
        worst[name] = {
            "worst_settling_ms": max(r["worst_settling_ms"] for r in mine),
            "worst_overshoot_deg": max(r["worst_overshoot_deg"] for r in mine),
            "current_excess": max(r["max_current_A"] for r in mine) / lim.i_a_max_A - 1.0,
            "speed_excess": max(r["max_omega_rad_s"] for r in mine) / lim.omega_max_rad_s - 1.0,
            "fallback_samples": sum(r["fallback_samples"] for r in mine),
            "steps": sum(r["n"] for r in mine),
            "steps_ok": sum(r["ok"] for r in mine),
            "limit_cycles": sum(r["limit_cycles"] for r in mine),
            "miss": {d: sum(r["miss"][d] for r in mine) for d in DEMANDS.NAMES},
        }
    return {
        "draws": count,
        "kind": kind,
        "seed0": seed0,
        "indices": todo,
        "worst": worst,
        "rows": rows,
    }


def robust_table(rob: dict[str, Any]) -> str:
    """Per controller: steps meeting every demand, misses per demand, limit cycles at rest,
    the worst figures; then per throttle (edges and corners) or per deviation third (draws)
    the share of steps meeting every demand."""
    names = list(rob["worst"])
    lines = []
    for name, w in rob["worst"].items():
        miss = ", ".join(f"{d} {k}" for d, k in w["miss"].items())
        pct = 100.0 * w["steps_ok"] / max(1, w["steps"])
        lines.append(
            f"{name}: {w['steps_ok']}/{w['steps']} steps meet every demand ({pct:.1f} %); "
            f"limit cycles at rest {w['limit_cycles']}; missed: {miss}"
        )
        lines.append(
            f"  worst settling {w['worst_settling_ms']:.0f} ms, overshoot "
            f"{w['worst_overshoot_deg']:.3f} deg, current excess "
            f"{100 * w['current_excess']:+.1f} %, speed excess {100 * w['speed_excess']:+.1f} %, "
            f"fallback samples {w['fallback_samples']}"
        )
    rows = rob["rows"]
    if rob["kind"] == "draws":
        lines.append("steps missing a demand / steps, by the third of each deviation:")
        th = {c: deviation_thirds(rows, c, lambda r: r["n"] - r["ok"], DEVIATIONS) for c in names}
        lines.append(
            f"{'deviation':<14}" + "".join(f" {c + ' low / mid / high':>36}" for c in names)
        )
        for dev in DEVIATIONS:
            cells = [" / ".join(f"{m}/{k}" for m, k in th[c][dev]) for c in names]
            lines.append(f"{dev:<14}" + "".join(f" {cell:>36}" for cell in cells))
    else:
        lines.append(
            f"{'throttle':<14}"
            + "".join(f" {c + ' ok/steps  lc  worst ms/deg':>38}" for c in names)
        )
        for i in rob["indices"]:
            cells = []
            label = ""
            for c in names:
                mine = [r for r in rows if r["draw"] == i and r["controller"] == c]
                label = mine[0]["label"]
                ok, tot = sum(r["ok"] for r in mine), sum(r["n"] for r in mine)
                lc = sum(r["limit_cycles"] for r in mine)
                ws = max(r["worst_settling_ms"] for r in mine)
                wo = max(r["worst_overshoot_deg"] for r in mine)
                cells.append(f"{ok:>4}/{tot:<4} {lc:>3}  {ws:>4.0f}/{wo:.3f}")
            lines.append(f"{label:<14}" + "".join(f" {cell:>38}" for cell in cells))
    return "\n".join(lines)


#: The parameter sections that describe the simulated plant (``etcgen sil --plant-config``).
PLANT_SECTIONS = ("motor", "friction", "spring")


def plant_note(p: ThrottleParams, plant: ThrottleParams | None) -> str | None:
    """A note for a simulated plant off the design with an estimator that has no load state:
    without the m_L state the time-optimal controller keeps far fewer robust runs in bound."""
    if plant is None or p.ukf.load_state:
        return None
    d, q = p.to_dict(), plant.to_dict()
    off = [f"[{s}]" for s in PLANT_SECTIONS if d[s] != q[s]]
    if not off:
        return None
    return (
        f"note: the simulated plant differs from the design in {', '.join(off)} and the "
        "estimator has no load state (ukf.load_state = false); for a plant off the design "
        "keep the shipped ukf.load_state = true"
    )
