"""Figures of the model (``etcgen model --plot DIR``): CT vs DT responses, friction cells."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from etcgen.config import ThrottleParams
from etcgen.model.pwa import PWAModel
from etcgen.model.validation import INPUT_CLASSES, hold_voltage, inside_dt_domain, run_ct


def plot_model(p: ThrottleParams, model: PWAModel, out_dir: Path) -> list[Path]:
    out_dir.mkdir(parents=True, exist_ok=True)
    return [
        plot_ct_vs_dt(p, model, out_dir / "ct_vs_dt.png"),
        plot_friction_cells(p, model, out_dir / "friction_cells.png"),
    ]


def plot_ct_vs_dt(p: ThrottleParams, model: PWAModel, path: Path) -> Path:
    """One run per input class: CT plant angle, DT free run and DT one-step predictions."""
    fig, axes = plt.subplots(3, 2, figsize=(11, 9), sharex=True)
    for ax, (i, (name, gen)) in zip(axes.ravel(), enumerate(INPUT_CLASSES.items()), strict=True):
        rng = np.random.default_rng([7, i])
        tr = None
        while tr is None or not inside_dt_domain(p, tr):  # the DT model has no stops
            tr = run_ct(p, *gen(p, rng), inside_only=True)
        t_ms = 1e3 * p.T * np.arange(len(tr.x))
        one, _ = model.step_batch(tr.x[:-1], tr.u)
        free = [tr.x[0]]
        for u in tr.u:
            free.append(model.step(free[-1], u))
        ax.plot(t_ms, tr.x[:, 1], "k-", label="CT plant")
        ax.plot(t_ms, np.array(free)[:, 1], "C0--", label="DT free run")
        ax.plot(t_ms[1:], one[:, 1], "C1.", ms=4, label="DT one step")
        ax.set_title(name.replace("_", " "))
        ax.set_ylabel("theta [deg]")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("t [ms]")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_friction_cells(p: ThrottleParams, model: PWAModel, path: Path) -> Path:
    """Active friction cell over (omega_m, m_f) at theta = 30 deg, u = u_prev = holding voltage
    (the paper's Fig. 6 cells, with the one-step switch predictions that involve all states)."""
    M = p.friction.M_C_Nm
    w = np.linspace(-40.0, 40.0, 321)
    mf = np.linspace(-1.4 * M, 1.4 * M, 281)
    W, MF = np.meshgrid(w, mf)
    u = hold_voltage(p, 30.0)
    X = np.column_stack([W.ravel(), np.full(W.size, 30.0), MF.ravel(), np.full(W.size, u)])
    idx = model.locate(X, np.full(W.size, u))
    names = [model.dynamics[i].friction_cell.rstrip("0123456789") for i in idx]
    kinds = sorted(set(names))
    code = np.array([kinds.index(n) for n in names]).reshape(W.shape)
    fig, ax = plt.subplots(figsize=(8, 6))
    cmap = plt.get_cmap("tab10", len(kinds))
    im = ax.pcolormesh(
        W, MF * 1e3, code, cmap=cmap, vmin=-0.5, vmax=len(kinds) - 0.5, shading="auto"
    )
    cbar = fig.colorbar(im, ticks=range(len(kinds)))
    cbar.ax.set_yticklabels(kinds)
    for y in (-M, M):
        ax.axhline(y * 1e3, color="k", lw=0.8)
    ax.set_xlabel("omega_m [rad/s]")
    ax.set_ylabel("m_f [mN m]")
    ax.set_title(f"DT friction cells at theta = 30 deg, u = u_prev = {u:.3f} V")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
