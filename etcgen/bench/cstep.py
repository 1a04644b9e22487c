"""The generated ``etc_step`` on the host: an emitted source directory built into a shared
library (gcc, strict flags) and driven over cffi, one ``etc_ctx_t`` per instance."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from etcgen.bench.cbuild import build_shared, load


class CStep:
    """etc_init / etc_step of the sources in ``src_dir`` (written by ``etcgen emit``)."""

    def __init__(self, src_dir: str | Path, m_f_scale: float) -> None:
        d = Path(src_dir)
        sources = sorted(d.glob("etc_*.c"))
        so = build_shared(sources, [d], "etc_step")
        self.ffi, self.lib = load(d / "etc_controller.h", so)
        self.ctx: Any = self.ffi.new("etc_ctx_t *")
        self._u: Any = self.ffi.new("float *")
        self.m_f_scale = m_f_scale
        self.status = 0

    def init(self, theta_meas_deg: float) -> None:
        self.lib.etc_init(self.ctx, theta_meas_deg)

    def step(self, theta_meas_deg: float, ref_deg: float) -> float:
        self.status = int(self.lib.etc_step(self.ctx, theta_meas_deg, ref_deg, self._u))
        return float(self._u[0])

    @property
    def estimate(self) -> NDArray[np.float64]:
        """[omega_rad_s, theta_deg, m_f_Nm] of the filter (after the last prediction)."""
        z = self.ctx.ukf.z
        return np.array([z[0], z[1], z[2] / self.m_f_scale], dtype=float)

    @property
    def region(self) -> int:
        return int(self.lib.etc_law_region())

    @property
    def ctx_size(self) -> int:
        return int(self.lib.etc_ctx_size())
