"""The DT PWA model as C tables (for the UKF's transition F): minimal cell rows, buckets.

Rows that only restate the domain box are dropped (the C code clips the lookup point to the box
first, as ``PWAModel.locate`` does), and the rest are reduced to a minimal representation.
Cells are grouped into buckets by spring segment, spring split (correction b: a few rows decide
it) and friction region (|m_f| <= M_C, above, below); within a bucket the cells keep their model
order, so the lowest-index tie rule of ``PWAModel.locate`` is kept.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from etcgen.geometry import Polytope
from etcgen.model.ct import Segment
from etcgen.model.pwa import NX, PWAModel

Array = NDArray[np.float64]


def friction_region(cell: str) -> int:
    """0: the cell lies in |m_f| <= M_C, 1: m_f >= M_C, 2: m_f <= -M_C."""
    if cell.startswith(("PS", "BRK", "BST")):
        return 0
    return 1 if "+" in cell else 2


@dataclass(frozen=True)
class ModelTables:
    H: Array  # (rows, NX + 1) internal coordinates
    h: Array
    row0: list[int]  # cell i owns rows row0[i]:row0[i+1]
    A: Array  # (cells, NX, NX)
    B: Array  # (cells, NX)
    f: Array
    bucket0: list[int]  # bucket b owns bucket_cells[bucket0[b]:bucket0[b+1]]
    bucket_cells: list[int]
    split_H: Array  # spring-split condition rows (internal), variant v owns split_row0[v]:[v+1]
    split_h: Array
    split_row0: list[int]
    seg_split0: list[int]  # segment s owns the variants seg_split0[s]:seg_split0[s+1]
    box_lo: Array
    box_hi: Array
    theta_lo: float
    theta_hi: float
    m_f_bound: float  # M_C in internal units


BOX_ROW_TOL = 1e-9  # a normalised row equal to a box facet within this is dropped


def _is_box_row(a: Array, b: float, lo: Array, hi: Array) -> bool:
    """Row a z <= b is one of the domain box's facets (z_j <= hi_j or -z_j <= -lo_j)."""
    nz = np.flatnonzero(np.abs(a) > 1e-12)
    if len(nz) != 1:
        return False
    j = int(nz[0])
    scale = abs(float(a[j]))
    bound = hi[j] if a[j] > 0 else -lo[j]
    return abs(b / scale - bound) <= BOX_ROW_TOL * max(1.0, abs(bound))


def model_tables(model: PWAModel) -> ModelTables:
    lo = np.append(model.to_internal(model.box_lo_si[:NX]), model.box_lo_si[NX])
    hi = np.append(model.to_internal(model.box_hi_si[:NX]), model.box_hi_si[NX])
    rows_H, rows_h, row0 = [], [], [0]
    for d in model.dynamics:
        m = Polytope(d.H, d.h).minimal()  # the cells already include the box rows
        inner = [k for k in range(len(m.b)) if not _is_box_row(m.A[k], m.b[k], lo, hi)]
        rows_H.append(m.A[inner])
        rows_h.append(m.b[inner])
        row0.append(row0[-1] + len(inner))
    # buckets: (segment, spring split, friction region), cells in model order
    split_H, split_h, split_row0, seg_split0 = [], [], [0], [0]
    variant_id: dict[tuple[int, str], int] = {}
    for seg in Segment:
        for variant, H, h in model.spring_split_rows(seg):
            variant_id[(int(seg), variant)] = len(variant_id)
            nrm = np.linalg.norm(H, axis=1)
            split_H.append(H / nrm[:, None])
            split_h.append(h / nrm)
            split_row0.append(split_row0[-1] + len(h))
        seg_split0.append(len(variant_id))
    buckets: list[list[int]] = [[] for _ in range(3 * len(variant_id))]
    for d in model.dynamics:
        v = variant_id[(int(d.segment), d.variant)]
        buckets[3 * v + friction_region(d.friction_cell)].append(d.index)
    bucket0 = [0]
    for b in buckets:
        bucket0.append(bucket0[-1] + len(b))
    p = model.p
    return ModelTables(
        H=np.vstack(rows_H),
        h=np.concatenate(rows_h),
        row0=row0,
        A=np.array([d.A for d in model.dynamics]),
        B=np.array([d.B for d in model.dynamics]),
        f=np.array([d.f for d in model.dynamics]),
        bucket0=bucket0,
        bucket_cells=[i for b in buckets for i in b],
        split_H=np.vstack(split_H),
        split_h=np.concatenate(split_h),
        split_row0=split_row0,
        seg_split0=seg_split0,
        box_lo=lo,
        box_hi=hi,
        theta_lo=p.lh_low_deg,
        theta_hi=p.lh_high_deg,
        m_f_bound=p.friction.M_C_Nm * p.design.m_f_scale,
    )


SEGMENTS = [s.name.lower() for s in Segment]
