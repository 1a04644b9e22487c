"""Generate etc_step.c, the C twin of :class:`etcgen.control.step.ControlStep`.

The constants come from the parameters (prefilter, travel, sensor range, limits, the fallback's
gains from :mod:`etcgen.control.fallback`) and from the artifact (the law's input box, used to
clamp the estimate, and the governor distance of :mod:`etcgen.control.governor`), so that C and
Python run the same step.
"""

from __future__ import annotations

import math
from typing import Any

from etcgen.codegen.render import render
from etcgen.config import ThrottleParams
from etcgen.control import fallback as fb
from etcgen.control.authority import AuthorityGain
from etcgen.control.governor import governor_step_deg
from etcgen.control.prefilter import Prefilter
from etcgen.estimation.ukf import ThrottleUKF
from etcgen.synthesis.artifact import ControllerArtifact


def fallback_constants(p: ThrottleParams) -> dict[str, float]:
    """The fallback law's derived constants (the same expressions as ``fallback_voltage``)."""
    m, fr, s = p.motor, p.friction, p.spring
    i_fb = fb.FALLBACK_CURRENT_SHARE * p.design.i_a_max_A
    return {
        "fb_i": i_fb,
        "fb_w": fb.FALLBACK_SPEED_SHARE * p.design.omega_max_rad_s,
        "fb_two_a": 2.0 * fb.fallback_deceleration(p),
        "fb_approach": 1.0 / fb.APPROACH_T,
        "rad_per_deg": 1.0 / p.deg_per_motor_rad,
        "j_kt_t": m.J_kg_m2 / (m.K_t_Nm_per_A * fb.SPEED_LOOP_T),
        "fb_i_brake": fb.BRAKE_CURRENT_SHARE * p.design.i_a_max_A,
        "j_kt_t_brake": m.J_kg_m2 / (m.K_t_Nm_per_A * p.T),
        "inv_kt": 1.0 / m.K_t_Nm_per_A,
        "m_c": fr.M_C_Nm,
        "r_a": m.R_a_ohm,
        "k_v": m.K_v_V_s_per_rad,
        "inv_k_ch": 1.0 / m.K_ch,
        "sp_lo": p.lh_low_deg,
        "sp_hi": p.lh_high_deg,
        "sp_theta_lh": s.theta_LH_deg,
        "sp_below_pre": s.below_preload_Nm,
        "sp_below_slope": s.below_slope_Nm_per_deg,
        "sp_above_pre": s.above_preload_Nm,
        "sp_above_slope": s.above_slope_Nm_per_deg,
    }


def step_sources(art: ControllerArtifact, p: ThrottleParams) -> dict[str, str]:
    """{"etc_step.c": text} for the artifact's law and the parameters' estimator."""
    box = art.meta["input_box_si"]
    ukf = ThrottleUKF(p)
    pf = Prefilter.from_params(p)
    au = AuthorityGain(p)
    ctx: dict[str, Any] = {
        "param_hash": p.hash(),
        "summary": "Control step: prefilter, UKF, time-optimal law, fallback, saturation.",
        "n": ukf.n,
        "alpha": p.prefilter.alpha if p.prefilter.enabled else 0.0,
        "snap_deg": pf.snap_deg,
        "snap_omega": pf.snap_omega,
        "far_side_snap": pf.far_side,
        "rest_samples": p.prefilter.rest_samples,
        "rest_tol": p.design.tracking_error_deg,
        "half_quantum": 0.5 * p.sensor.quantum_deg,
        "r_min": pf.r_min_deg,  # the travel less prefilter.stop_inset_deg
        "r_max": pf.r_max_deg,
        "sensor_min": p.sensor.min_deg,
        "sensor_max": p.sensor.max_deg,
        "box_lo": [float(v) for v in box["lo"][:3]],
        "box_hi": [float(v) for v in box["hi"][:3]],
        "mf_scale": p.design.m_f_scale,
        "u_max": p.limits.u_max_V,
        "du_max": p.limits.du_max_V,
        "governor_deg": governor_step_deg(art),
        "k_ch": p.motor.K_ch,
        "i_max": p.limits.i_a_max_A,
        "authority_n": p.authority.rest_samples,
        "authority_margin": au.margin_V,
        "authority_gain_min": p.authority.gain_min,
        "authority_gain_max": p.authority.gain_max,
        "volt_per_Nm": p.volt_per_Nm,
        **fallback_constants(p),
    }
    assert all(math.isfinite(v) for v in ctx.values() if isinstance(v, float))
    return {"etc_step.c": render("etc_step.c.j2", **ctx)}
