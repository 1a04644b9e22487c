"""Generate the C sources of the DT PWA model (etc_model.h / etc_model.c)."""

from __future__ import annotations

from etcgen.codegen.model_tables import model_tables
from etcgen.codegen.render import render
from etcgen.config import ThrottleParams
from etcgen.model.pwa import PWAModel


def model_sources(p: ThrottleParams, model: PWAModel | None = None) -> dict[str, str]:
    model = PWAModel(p) if model is None else model
    t = model_tables(model)
    ctx = {
        "param_hash": p.hash(),
        "summary": f"DT PWA model: {len(model.dynamics)} dynamics, {len(t.h)} cell rows.",
        "ndyn": len(model.dynamics),
        "nrows": len(t.h),
        "m_f_scale": p.design.m_f_scale,
        "H": t.H.tolist(),
        "h": t.h.tolist(),
        "row0": t.row0,
        "A": [a.ravel().tolist() for a in t.A],
        "B": t.B.tolist(),
        "F": t.f.tolist(),
        "bucket0": t.bucket0,
        "nbuckets": len(t.bucket0) - 1,
        "split_H": t.split_H.tolist(),
        "split_h": t.split_h.tolist(),
        "split_row0": t.split_row0,
        "seg_split0": t.seg_split0,
        "nsplits": len(t.split_row0) - 1,
        "nsplit_rows": len(t.split_h),
        "bucket_cells": t.bucket_cells,
        "box_lo": t.box_lo.tolist(),
        "box_hi": t.box_hi.tolist(),
        "theta_lo": t.theta_lo,
        "theta_hi": t.theta_hi,
        "m_f_bound": t.m_f_bound,
    }
    return {name: render(f"{name}.j2", **ctx) for name in ("etc_model.h", "etc_model.c")}
