"""Cuts through X^I and X^1..X^N like the paper's Fig. 8 ([m_f u_{k-1} r] = [60 2 30])."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from etcgen.synthesis.artifact import ControllerArtifact
from etcgen.synthesis.law import ReferenceLaw

#: The paper's cut: scaled m_f = 60, u_{k-1} = 2 V, r = 30 deg.
FIG8_CUT = {"m_f_scaled": 60.0, "u_prev_V": 2.0, "r_deg": 30.0}
GRID = 300


def level_map(
    art: ControllerArtifact, cut: dict[str, float], theta: np.ndarray, omega: np.ndarray
) -> np.ndarray:
    """Law level on the (theta, omega) grid of a cut (-1: outside the covered set)."""
    T, W = np.meshgrid(theta, omega)
    scale = art.scale
    X = np.column_stack(
        [
            W.ravel(),
            T.ravel(),
            np.full(T.size, cut["m_f_scaled"] / scale[2]),
            np.full(T.size, cut["u_prev_V"]),
            np.full(T.size, cut["r_deg"]),
        ]
    )
    return ReferenceLaw(art)(X).level.reshape(T.shape)


def plot_levels(
    art: ControllerArtifact, out_dir: Path, cut: dict[str, float] | None = None
) -> list[Path]:
    """PNG of the level map on the cut (default: the paper's Fig. 8 cut)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import BoundaryNorm, ListedColormap

    cut = FIG8_CUT if cut is None else cut
    N = art.n_levels
    r = cut["r_deg"]
    theta = np.linspace(r - 6.0, r + 6.0, GRID)
    omega = np.linspace(-150.0, 150.0, GRID)
    lev = level_map(art, cut, theta, omega)
    out_dir.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(7, 5))
    colors = ["#ffffff"] + [plt.get_cmap("viridis")(k / max(1, N)) for k in range(N + 1)]
    cmap = ListedColormap(colors)
    norm = BoundaryNorm(np.arange(-1.5, N + 1.5), cmap.N)
    im = ax.pcolormesh(theta, omega, np.where(lev < 0, -1, lev), cmap=cmap, norm=norm)
    cb = fig.colorbar(im, ax=ax, ticks=range(-1, N + 1))
    cb.ax.set_yticklabels(["outside", "X^I"] + [f"X^{z}" for z in range(1, N + 1)])
    ax.set_xlabel("theta [deg]")
    ax.set_ylabel("omega_m [rad/s]")
    ax.set_title(
        f"levels on the cut m_f = {cut['m_f_scaled']:g} (scaled), u_prev = {cut['u_prev_V']:g} V, "
        f"r = {r:g} deg",
        fontsize=9,
    )
    path = out_dir / "levels_cut.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return [path]
