"""Generate the C sources of the DT PWA model (etc_model.h / etc_model.c)."""

from __future__ import annotations

import numpy as np

from etcgen.codegen.model_tables import model_tables
from etcgen.codegen.render import render
from etcgen.config import ThrottleParams
from etcgen.model.pwa import PWAModel

INT16_MAX = 32767


def _distinct_maps(A: np.ndarray, B: np.ndarray, f: np.ndarray) -> tuple[list[int], np.ndarray]:
    """The first dynamics of each distinct float32 affine map (A, B, f), and every dynamics'
    map number: cells that share a map store it once."""
    keys = np.hstack([A.reshape(len(A), -1), B, f]).astype(np.float32)
    _, first, inv = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    order = np.argsort(first)  # maps numbered in the order of their first dynamics
    rank = np.empty_like(order)
    rank[order] = np.arange(order.size)
    return [int(first[k]) for k in order], rank[inv.ravel()]


def model_sources(p: ThrottleParams, model: PWAModel | None = None) -> dict[str, str]:
    model = PWAModel(p) if model is None else model
    t = model_tables(model)
    maps, map_of = _distinct_maps(t.A, t.B, t.f)
    if len(t.tree.b) > INT16_MAX or len(model.dynamics) > INT16_MAX:
        raise ValueError(
            f"model: {len(t.tree.b)} locate-tree nodes, {len(model.dynamics)} dynamics "
            f"(the int16 node codes allow at most {INT16_MAX} of each)"
        )
    ctx = {
        "param_hash": p.hash(),
        "summary": f"DT PWA model: {len(model.dynamics)} dynamics, {len(t.tree.b)} locate-tree "
        f"nodes (at most {t.tree.depth()} rows a lookup).",
        "ndyn": len(model.dynamics),
        "m_f_scale": p.design.m_f_scale,
        "nodes": list(zip(t.tree.a.tolist(), t.tree.b.tolist(), t.tree.next.tolist(), strict=True)),
        "roots": t.tree.root,
        "depth": t.tree.depth(),
        "A": [t.A[k].ravel().tolist() for k in maps],
        "B": t.B[maps].tolist(),
        "F": t.f[maps].tolist(),
        "nmaps": len(maps),
        "map_of": map_of.tolist(),
        "map_ctype": "uint8_t" if len(maps) <= 256 else "uint16_t",
        "nbuckets": len(t.tree.root),
        "split_H": t.split_H.tolist(),
        "split_h": t.split_h.tolist(),
        "split_row0": t.split_row0,
        "seg_split0": t.seg_split0,
        "nsplits": len(t.split_row0) - 1,
        "nsplit_rows": len(t.split_h),
        "box_lo": t.box_lo.tolist(),
        "box_hi": t.box_hi.tolist(),
        "theta_lo": t.theta_lo,
        "theta_hi": t.theta_hi,
        "m_f_bound": t.m_f_bound,
    }
    return {name: render(f"{name}.j2", **ctx) for name in ("etc_model.h", "etc_model.c")}
