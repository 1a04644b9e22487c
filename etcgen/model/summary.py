"""Human- and machine-readable summary of the CT and DT models (``etcgen model``)."""

from __future__ import annotations

from collections import Counter
from typing import Any

from etcgen.config import ThrottleParams
from etcgen.model.pwa import STATE_NAMES, PWAModel


def model_summary(p: ThrottleParams, model: PWAModel) -> dict[str, Any]:
    """Dynamics counts, domain, scalings and the derived constants the paper quotes."""
    families = Counter(d.friction_cell.rstrip("0123456789") for d in model.dynamics)
    splits = Counter(d.segment.name.lower() + d.variant for d in model.dynamics)
    t = p.travel
    return {
        "parameter_hash": p.hash(),
        "dynamics": len(model.dynamics),
        "distinct_affine_maps": model.distinct_maps(),
        "paper_dynamics": 30,
        "dynamics_per_friction_cell": dict(sorted(families.items())),
        "dynamics_per_spring_split": dict(sorted(splits.items())),
        "state": list(STATE_NAMES),
        "input": "u_V",
        "domain_box_si": {
            name: [float(lo), float(hi)]
            for name, lo, hi in zip(
                [*STATE_NAMES, "u_V"], model.box_lo_si, model.box_hi_si, strict=True
            )
        },
        "internal_scaling": dict(zip(STATE_NAMES, map(float, model.scale), strict=True)),
        "options": {
            "stop_model": p.design.stop_model,
            "switch_subdivisions": p.design.switch_subdivisions,
            "armature_model": p.design.armature_model,
        },
        "derived": {
            "T_m_ms": 1e3 * p.T_m,
            "T_a_ms": 1e3 * p.T_a,
            "M_C_T_over_J_rad_s": p.stop_speed_one_sample,
            "K_f_Nm_per_rad": p.K_f,
            "presliding_omega_n_rad_s": p.presliding_omega_n,
            "presliding_zeta": p.presliding_zeta,
            "no_load_speed_rad_s": p.no_load_speed,
            "friction_current_A": p.friction.M_C_Nm / p.motor.K_t_Nm_per_A,
            "current_to_move_at_min_stop_A": p.current_to_move(t.theta_min_deg),
            "current_to_move_at_max_stop_A": p.current_to_move(t.theta_max_deg),
        },
    }


def format_summary(s: dict[str, Any]) -> str:
    d = s["derived"]
    lines = [
        f"DT PWA model: {s['dynamics']} dynamics ({s['distinct_affine_maps']} distinct affine maps;"
        f" the paper has {s['paper_dynamics']}), parameter hash {s['parameter_hash']}",
        "  per friction cell: "
        + ", ".join(f"{k} {v}" for k, v in s["dynamics_per_friction_cell"].items()),
        "  per spring split:  "
        + ", ".join(f"{k} {v}" for k, v in s["dynamics_per_spring_split"].items()),
        "  options: " + ", ".join(f"{k}={v}" for k, v in s["options"].items()),
        "  state "
        + str(s["state"])
        + ", input u_V; internal scaling "
        + ", ".join(f"{k} x{v:g}" for k, v in s["internal_scaling"].items()),
        "  domain: "
        + ", ".join(f"{k} [{lo:g}, {hi:g}]" for k, (lo, hi) in s["domain_box_si"].items()),
        "Derived constants:",
        f"  T_m = {d['T_m_ms']:.2f} ms, T_a = {d['T_a_ms']:.2f} ms, "
        f"M_C T / J = {d['M_C_T_over_J_rad_s']:.2f} rad/s, K_f = {d['K_f_Nm_per_rad']:.4g} N m/rad",
        f"  presliding mode: omega_n = {d['presliding_omega_n_rad_s']:.1f} rad/s, "
        f"zeta = {d['presliding_zeta']:.3f}",
        f"  no-load speed = {d['no_load_speed_rad_s']:.0f} rad/s, "
        f"friction costs {d['friction_current_A']:.3f} A",
        f"  current to move at the stops: {d['current_to_move_at_min_stop_A']:.3f} A (closed), "
        f"{d['current_to_move_at_max_stop_A']:.3f} A (open)",
    ]
    return "\n".join(lines)
