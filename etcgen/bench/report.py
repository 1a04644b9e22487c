"""`etcgen report --out DIR`: one HTML page with the SIL bench next to the paper's figures.

Runs the paper's experiments with both controllers (prefilter on and off), the fault cases and
N robustness draws, draws one PNG per scenario and writes ``DIR/index.html`` (tables first,
then the plots) and ``DIR/report.json`` (every figure of the page).
"""

from __future__ import annotations

import html
import json
from pathlib import Path
from typing import Any

from etcgen import __version__
from etcgen.bench.faults import FaultResult, run_faults
from etcgen.bench.sil import RunResult, robust_table, run_bench, run_robust
from etcgen.config import ThrottleParams
from etcgen.model.scenarios import SCENARIOS
from etcgen.synthesis.artifact import ControllerArtifact

#: What the paper reports per experiment (Sec. V); PID: its reference [3] on Fig. 10a.
PAPER = {
    "square2_below_lh": "~50 ms, very small overshoot, u ringing ~4 mV (PID: 80 ms, 0.25 V)",
    "step1_through_lh": "~50 ms, no overshoot",
    "step02_below_lh": "~40 ms, no overshoot",
    "ramp_through_lh": "|r - theta| < 0.1 deg, 0.25 deg at the LH edge; u activity ~2 V "
    "(PID: 0.6 V)",
    "stairs2_above_lh": "~40 ms, nicely damped, current limit respected",
    "stairs15": "~65 ms (omega limit binds)",
}
#: Rest-to-rest physical limits (throttle-parameters.md): current-limited bang-bang at 30 deg.
PHYSICAL_MS = {0.2: 4.0, 1.0: 10.0, 2.0: 14.0, 15.0: 45.0}


def _table(head: list[str], rows: list[list[Any]]) -> str:
    def cell(v: Any) -> str:
        if isinstance(v, float):
            return f"{v:.3g}" if abs(v) < 1e4 else f"{v:.0f}"
        return html.escape(str(v))

    th = "".join(f"<th>{html.escape(h)}</th>" for h in head)
    body = "".join("<tr>" + "".join(f"<td>{cell(v)}</td>" for v in r) + "</tr>" for r in rows)
    return f"<table><tr>{th}</tr>{body}</table>"


def _by(results: list[RunResult], scenario: str, ctrl: str) -> dict[str, Any] | None:
    for r in results:
        if r.scenario == scenario and r.controller == ctrl:
            return r.summary()
    return None


def paper_rows(results: list[RunResult]) -> list[list[Any]]:
    rows = []
    for name, sc in SCENARIOS.items():
        t, p = _by(results, name, "optimal"), _by(results, name, "pid")
        if t is None:
            continue
        ratio = (
            p["worst_settling_ms"] / t["worst_settling_ms"] if p and t["worst_settling_ms"] else ""
        )
        rows.append(
            [
                f"{name} ({sc.paper})",
                PAPER[name],
                t["worst_settling_ms"],
                t["worst_overshoot_deg"],
                t["mean_ss_error_deg"],
                t["worst_u_p2p_mV"],
                t["max_current_A"],
                t["max_omega_rad_s"],
                t["fallback_samples"],
                p["worst_settling_ms"] if p else "",
                p["worst_overshoot_deg"] if p else "",
                p["worst_u_p2p_mV"] if p else "",
                ratio,
            ]
        )
    return rows


PAPER_HEAD = [
    "scenario",
    "paper",
    "settle ms",
    "overshoot deg",
    "mean ss err deg",
    "u p2p mV",
    "max |i_a| A",
    "max |omega| rad/s",
    "fallback samples",
    "PID settle ms",
    "PID overshoot deg",
    "PID u p2p mV",
    "PID / optimal settle",
]


def prefilter_off_rows(results: list[RunResult]) -> list[list[Any]]:
    """Per step of the prefilter-off runs (time-optimal): settling next to the physical bound."""
    rows = []
    for r in results:
        if r.controller != "optimal":
            continue
        for s in r.steps:
            size = abs(s.step_deg)
            bound = min(PHYSICAL_MS, key=lambda a: abs(a - size))
            near = abs(bound - size) <= 0.05 * max(size, 0.2)
            rows.append(
                [
                    r.scenario,
                    round(s.t_step_s, 3),
                    round(s.step_deg, 3),
                    1e3 * s.settling_s,
                    s.overshoot_deg,
                    PHYSICAL_MS[bound] if near else "",
                    r.levels.get(-1, 0),
                ]
            )
    return rows


def fault_rows(results: list[FaultResult]) -> list[list[Any]]:
    return [
        [
            r.case,
            r.controller,
            r.summary["worst_settling_ms"],
            r.summary["worst_overshoot_deg"],
            r.summary["max_current_A"],
            r.summary["max_omega_rad_s"],
            ", ".join(f"{k} {v:.3g}" for k, v in r.extra.items()),
        ]
        for r in results
    ]


def robust_rows(rob: dict[str, Any]) -> list[list[Any]]:
    return [
        [
            name,
            rob["draws"],
            f"{w['steps_ok']}/{w['steps']}",
            w["limit_cycles"],
            w["worst_settling_ms"],
            w["worst_overshoot_deg"],
            100.0 * w["current_excess"],
            100.0 * w["speed_excess"],
            w["fallback_samples"],
        ]
        for name, w in rob["worst"].items()
    ]


def collect(
    art: ControllerArtifact,
    p: ThrottleParams,
    robust_draws: int,
    scenarios: list[str] | None = None,
    fault_cases: list[str] | None = None,
) -> dict[str, Any]:
    """Every run of the report (the figures and the RunResults for the plots); all scenarios
    and fault cases unless named."""
    sc = [SCENARIOS[n] for n in (scenarios or list(SCENARIOS))]
    nominal = run_bench(sc, ["optimal", "pid"], p, art)
    off = run_bench(sc, ["optimal"], p.replace("prefilter", enabled=False), art)
    faults = run_faults(["optimal", "pid"], art, p, fault_cases)
    rob = run_robust(robust_draws, ["optimal", "pid"], p, art) if robust_draws else None
    return {"nominal": nominal, "prefilter_off": off, "faults": faults, "robust": rob}


def write_report(
    art: ControllerArtifact,
    p: ThrottleParams,
    out: Path,
    robust_draws: int = 3,
    scenarios: list[str] | None = None,
    fault_cases: list[str] | None = None,
) -> dict[str, Any]:
    """Run everything and write DIR/index.html, DIR/report.json and DIR/<scenario>.png."""
    from etcgen.bench.sil_plots import plot_scenario

    runs = collect(art, p, robust_draws, scenarios, fault_cases)
    out.mkdir(parents=True, exist_ok=True)
    plots = []
    for name in scenarios or list(SCENARIOS):
        res = [r for r in runs["nominal"] if r.scenario == name]
        plots.append(plot_scenario(res, out).name)
    tables = {
        "paper": paper_rows(runs["nominal"]),
        "prefilter_off": prefilter_off_rows(runs["prefilter_off"]),
        "faults": fault_rows(runs["faults"]),
        "robust": robust_rows(runs["robust"]) if runs["robust"] else [],
    }
    rtext = robust_table(runs["robust"]) if runs["robust"] else ""
    (out / "index.html").write_text(_page(art, p, tables, plots, rtext))
    data = {
        "etcgen_version": __version__,
        "artifact_sha256": art.digest(),
        "param_hash": p.hash(),
        "nominal": [r.summary() for r in runs["nominal"]],
        "prefilter_off": [r.summary() for r in runs["prefilter_off"]],
        "faults": [{"case": r.case, **r.summary, **r.extra} for r in runs["faults"]],
        "robust": runs["robust"]["worst"] if runs["robust"] else None,
        "plots": plots,
    }
    (out / "report.json").write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")
    return data


STYLE = (
    "body{font-family:sans-serif;max-width:1200px;margin:2em auto}"
    "table{border-collapse:collapse;margin:1em 0;font-size:0.9em}"
    "td,th{border:1px solid #bbb;padding:3px 6px;text-align:right}"
    "td:first-child,td:nth-child(2){text-align:left}img{max-width:100%}"
)


def _page(
    art: ControllerArtifact,
    p: ThrottleParams,
    t: dict[str, list[list[Any]]],
    plots: list[str],
    robust_text: str = "",
) -> str:
    parts = [
        f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>etcgen SIL report</title>"
        f"<style>{STYLE}</style></head><body>",
        "<h1>etcgen SIL report</h1>",
        f"<p>etcgen {__version__}; artifact {art.digest()[:16]} ({art.n_levels} levels, "
        f"{art.n_regions} regions); parameters {p.hash()}. The generated etc_step (host build "
        "over cffi) and the PID baseline on the CT plant, quantised angle only.</p>",
        "<h2>The paper's experiments (Sec. V, Figs. 10-12), prefilter on</h2>",
        _table(PAPER_HEAD, t["paper"]),
        "<h2>Without the prefilter (time-optimal)</h2><p>Settling per step; the physical "
        "bound is the current-limited rest-to-rest move of throttle-parameters.md.</p>",
        _table(
            [
                "scenario",
                "t s",
                "step deg",
                "settle ms",
                "overshoot deg",
                "physical ms",
                "fallback",
            ],
            t["prefilter_off"],
        ),
        "<h2>Fault cases</h2><p>etcgen.bench.faults; the time-optimal controller as shipped (the "
        "supply drop with the m_L state on).</p>",
        _table(
            ["case", "ctrl", "settle ms", "overshoot deg", "max |i_a| A", "max |omega|", "fault"],
            t["faults"],
        ),
    ]
    if t["robust"]:
        parts += [
            "<h2>Robustness (throttles of the spread with load steps)</h2><p>Every step "
            "judged by every demand of Sec. II-A (etcgen.bench.metrics.DEMANDS); the tables "
            "below give the steps missing a demand per deviation third or per throttle.</p>",
            _table(
                [
                    "ctrl",
                    "throttles",
                    "steps meeting every demand",
                    "limit cycles at rest",
                    "worst settle ms",
                    "worst overshoot deg",
                    "current excess %",
                    "speed excess %",
                    "fallback samples",
                ],
                t["robust"],
            ),
            f"<pre>{html.escape(robust_text)}</pre>",
        ]
    parts.append("<h2>Plots</h2>")
    parts += [f"<h3>{html.escape(n)}</h3><img src='{html.escape(n)}'>" for n in plots]
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"
