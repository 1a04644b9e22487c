"""Generate the C UKF (etc_ukf.h / etc_ukf.c) with its model (etc_model.h / etc_model.c).

The constants come from the Python reference filter (``ThrottleUKF``) so that both use the same
weights, noise covariances and gate.
"""

from __future__ import annotations

import math

import numpy as np

from etcgen.codegen.model_c import model_sources
from etcgen.codegen.render import render
from etcgen.config import ThrottleParams
from etcgen.estimation.ukf import (
    CELL_P_MIN,
    CELL_SD_MAX_QUANTA,
    INV_SQRT2,
    INV_SQRT2PI,
    JITTER_REL,
    ThrottleUKF,
    ukf_model_params,
)
from etcgen.model.pwa import PWAModel


def ukf_sources(p: ThrottleParams, model: PWAModel | None = None) -> dict[str, str]:
    model = PWAModel(ukf_model_params(p)) if model is None else model
    f = ThrottleUKF(p, model)
    ctx = {
        "param_hash": p.hash(),
        "summary": f"UKF with {f.n} states, F = DT PWA model of {len(model.dynamics)} dynamics.",
        "n": f.n,
        "i_load": -1 if f.i_load is None else f.i_load,
        "i_fric": -1 if f.i_fric is None else f.i_fric,
        "wm0": f.wm[0],
        "wmi": f.wm[1],
        "wc0": f.wc[0],
        "wci": f.wc[1],
        "sqrt_c": math.sqrt(f._c),
        "q_diag": np.diag(f.Q).tolist(),
        "p0_diag": np.diag(f.P0).tolist(),
        "r_quantum": f.R_quantum,
        "r_noise": f.R_noise,
        "quantised": f.quantised,
        "half_q": 0.5 * p.sensor.quantum_deg,
        "cell_sd_max": CELL_SD_MAX_QUANTA * p.sensor.quantum_deg,
        "cell_p_min": CELL_P_MIN,
        "inv_sqrt2": INV_SQRT2,
        "inv_sqrt2pi": INV_SQRT2PI,
        "model_err0": p.ukf.model_error_deg,
        "model_err_w": p.ukf.model_error_deg_per_rad_s,
        "gate": p.ukf.gate_sigma,
        "reacquire": p.ukf.gate_reacquire,
        "volt_per_mL": f.volt_per_Nm / p.design.m_f_scale,
        "q_moving": f.q_moving,
        "slide_omega": f.slide_omega,
        "m_c_internal": f.m_c_internal,
        "moving_omega": f.moving_omega,
        "load_rest_n": f.load_rest.n,
        "jitter_rel": JITTER_REL,
    }
    out = model_sources(p, model)
    out.update({name: render(f"{name}.j2", **ctx) for name in ("etc_ukf.h", "etc_ukf.c")})
    return out
