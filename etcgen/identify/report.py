"""The identified parameter file, the printed report and the plots of an identification."""

from __future__ import annotations

import os
import re
import textwrap
from pathlib import Path
from typing import Any

import numpy as np

from etcgen.config import ConfigError, ThrottleParams, params_from_dict
from etcgen.identify.fit import FitResult
from etcgen.identify.logs import BenchLog

_SECTION = re.compile(r"^\s*\[(\w+)\]")
_ASSIGN = re.compile(r"^(\s*)(\w+)(\s*=\s*)([^#\s][^#]*?)(\s*)(#.*)?$")

NO_CURRENT_NOTE = (
    "no current column: R_a is BASE's, and J, M_C and the spring torques are known only in "
    "proportion to it (the angle sees the motor through K_t / (R_a J) and K_t K_v / (R_a J)); "
    "log i_a_A to identify R_a"
)


def _fmt(v: float) -> str:
    return f"{v:.6g}" if v != 0.0 else "0.0"


def parameter_file(base_text: str, res: FitResult, sources: list[str]) -> str:
    """BASE's text with every fitted value replaced and marked [I] with its standard error."""
    vals = dict(res.values)
    sd = dict(res.std_errors)
    if "K_t_Nm_per_A" in vals:
        vals["K_v_V_s_per_rad"] = vals["K_t_Nm_per_A"]
        sd["K_v_V_s_per_rad"] = sd["K_t_Nm_per_A"]
    section_of = {name: sec for sec, fields in res.params.to_dict().items() for name in fields}
    out = []
    section = ""
    src = ", ".join(Path(s).name for s in sources)
    for line in base_text.splitlines():
        m = _SECTION.match(line)
        if m:
            section = m.group(1)
        a = _ASSIGN.match(line)
        if a and a.group(2) in vals and section_of.get(a.group(2)) == section:
            name = a.group(2)
            note = "= K_t" if name == "K_v_V_s_per_rad" else f"+- {_fmt(sd[name])} (std. error)"
            line = f"{a.group(1)}{name}{a.group(3)}{_fmt(vals[name])}  # [I] identified {note}"
        out.append(line)
    head = [
        f"# Identified by etcgen identify from {src}: values marked [I] are fitted (output error",
        "# on the CT model), with their standard errors from the Jacobian; the rest is BASE's.",
    ]
    if not res.has_current:
        head += ["# Note: " + line for line in textwrap.wrap(NO_CURRENT_NOTE + ".", 92)]
    return "\n".join(head + out) + "\n"


def write_parameter_file(path: str | Path, text: str) -> ThrottleParams:
    """Validate the text as a parameter file, then write it (nothing written if invalid)."""
    import tomllib

    try:
        params = params_from_dict(tomllib.loads(text))
    except ConfigError as exc:
        raise ConfigError(f"the identified parameters are not a valid file: {exc}") from None
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)
    return params


def summary(res: FitResult, base: ThrottleParams) -> dict[str, Any]:
    rows = {}
    for name in res.names:
        sec = next(s for s, f in base.to_dict().items() if name in f)
        rows[name] = {
            "value": res.values[name],
            "std_error": res.std_errors[name],
            "base": float(getattr(getattr(base, sec), name)),
            "first_guess": res.first_guess.get(name),
        }
    return {
        "parameters": rows,
        "correlation": {"names": res.names, "matrix": np.round(res.correlation, 4).tolist()},
        "start": res.start,
        "restarted": res.restarted,
        "fit_rms_deg": res.fit_rms_deg,
        "validation_rms_deg": res.validation_rms_deg,
        "fit_rms_A": res.fit_rms_A,
        "validation_rms_A": res.validation_rms_A,
        "evaluations": res.nfev,
        "note": None if res.has_current else NO_CURRENT_NOTE,
    }


def summary_text(out: dict[str, Any]) -> str:
    lines = [f"{'parameter':<24} {'identified':>12} {'std. error':>11} {'BASE':>12}"]
    for name, r in out["parameters"].items():
        lines.append(f"{name:<24} {r['value']:>12.5g} {r['std_error']:>11.3g} {r['base']:>12.5g}")
    lines.append(
        f"angle residual rms: fit {out['fit_rms_deg']:.4f} deg, held-out validation "
        f"{out['validation_rms_deg']:.4f} deg"
    )
    if out["fit_rms_A"] is not None:
        lines.append(
            f"current residual rms: fit {1e3 * out['fit_rms_A']:.2f} mA, validation "
            f"{1e3 * out['validation_rms_A']:.2f} mA"
        )
    names = out["correlation"]["names"]
    mat = np.array(out["correlation"]["matrix"])
    strong = [
        f"{names[i]}/{names[j]} {mat[i, j]:+.2f}"
        for i in range(len(names))
        for j in range(i + 1, len(names))
        if abs(mat[i, j]) > 0.9
    ]
    lines.append("strong correlations (|r| > 0.9): " + (", ".join(strong) or "none"))
    again = ", restarted once from a local minimum" if out["restarted"] else ""
    lines.append(
        f"fit started from the {out['start']} guess{again}, {out['evaluations']} evaluations"
    )
    if out["note"]:
        lines.append(f"note: {out['note']}")
    return "\n".join(lines)


def plot_fit(res: FitResult, logs: list[BenchLog], out_dir: Path) -> list[Path]:
    """Measured against simulated angle and the residual, one figure per log."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    files = []
    for k, lg in enumerate(logs):
        sim = res.simulated[k]
        nf = res.n_fit[k]
        fig, (a1, a2) = plt.subplots(2, 1, sharex=True, figsize=(10, 6))
        a1.plot(lg.t, lg.theta, lw=0.8, label="measured")
        a1.plot(lg.t, sim, lw=0.8, label="simulated (identified)")
        a1.axvline(lg.t[nf - 1], color="k", ls="--", lw=0.6, label="held out from here")
        a1.set_ylabel("theta [deg]")
        a1.legend(loc="upper right")
        a2.plot(lg.t, sim - lg.theta, lw=0.6)
        a2.axvline(lg.t[nf - 1], color="k", ls="--", lw=0.6)
        a2.set_ylabel("simulated - measured [deg]")
        a2.set_xlabel("t [s]")
        fig.suptitle(Path(lg.path).name)
        f = out_dir / f"identify_{k}_{Path(lg.path).stem}.png"
        fig.savefig(f, dpi=110)
        plt.close(fig)
        files.append(f)
    return files
