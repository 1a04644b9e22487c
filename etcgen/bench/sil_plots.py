"""Plots of SIL bench runs like the paper's Figs. 10-12: one PNG per scenario, both controllers."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from etcgen.bench.sil import RunResult


def plot_scenario(results: list[RunResult], out_dir: Path) -> Path:
    """theta (true and measured), r and r_f, u, |i_a| and omega_m of one scenario."""
    out_dir.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(4, 1, figsize=(8, 9), sharex=True)
    first = results[0].record
    ax[0].plot(first.t, first.r, "k--", lw=1, label="r")
    for res in results:
        rec = res.record
        ax[0].plot(rec.t, rec.theta, lw=1.2, label=f"theta ({res.controller})")
        ax[0].step(
            rec.t,
            rec.theta_meas,
            where="post",
            lw=0.6,
            alpha=0.6,
            label=f"theta_meas ({res.controller})",
        )
        if res.r_f.size:
            ax[0].plot(rec.t, res.r_f, ":", lw=1, label="r_f")
        ax[1].step(rec.t, rec.u, where="post", lw=1, label=res.controller)
        ax[2].plot(rec.t, rec.max_abs_current, lw=1, label=res.controller)
        ax[3].plot(rec.t, rec.omega, lw=1, label=res.controller)
    for a, lab in zip(
        ax, ("angle [deg]", "u [V]", "max |i_a| [A]", "omega_m [rad/s]"), strict=True
    ):
        a.set_ylabel(lab)
        a.grid(True, alpha=0.3)
        a.legend(fontsize=7, loc="best")
    ax[-1].set_xlabel("t [s]")
    fig.suptitle(results[0].scenario)
    fig.tight_layout()
    path = out_dir / f"{results[0].scenario}.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
