"""Reachable boxes for the MILP check: which dynamics a k-step path from x0 can use, and where.

An over-approximation of the states reachable from x0 in k steps, as a union of at most
``BOX_CAP`` boxes per step (internal coordinates). Each box is split by the dynamics whose cell
it meets; the box, with the input range of Sec. IV-A (|u| <= u_max, |du| <= du_max, the current
limit of eq. 8), is tightened by that cell's rows (interval constraint propagation), and its
image under the cell's affine map (eq. 11), clipped to the state constraints, is a box of the
next step. A backward pass keeps only the boxes (and dynamics) from which the last step's boxes
can meet the target. A box hull over all dynamics at once would cover the whole state box after
two steps (the current alone moves omega by about 100 rad/s per sample), which made the MILPs
ten times larger than needed and their infeasibility proofs time out.

Every set here contains the true one, so dropping a dynamics or a target piece never drops a
feasible path; an empty result proves that the target is out of reach in N steps.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from etcgen.config import ThrottleParams
from etcgen.model.pwa import PWAModel

Array = NDArray[np.float64]

#: Boxes kept per step; more are merged into hulls (grouped along the widest coordinate).
BOX_CAP = 48
#: Slack of every box test (internal units): the sets stay over-approximations under rounding.
BOX_TOL = 1e-9
#: Sweeps of interval constraint propagation over a cell's rows.
TIGHTEN_SWEEPS = 3


@dataclass(frozen=True)
class StepBox:
    """One step's candidate dynamics, each with the hull of its [x; u] boxes, and the hull
    of those boxes (z = [x; u], internal)."""

    cells: dict[int, tuple[Array, Array]]
    lo: Array
    hi: Array


@dataclass(frozen=True)
class Reach:
    steps: list[StepBox]  # k = 0 .. N-1
    final_lo: Array  # hull of the boxes after N steps that meet the target
    final_hi: Array
    pieces: list[int]  # target pieces that one of those boxes meets


def tighten(G: Array, g: Array, lo: Array, hi: Array) -> tuple[Array, Array] | None:
    """The box [lo, hi] narrowed by the rows G z <= g (bounds propagation), or None if some
    row excludes the whole box."""
    lo, hi = lo.copy(), hi.copy()
    pos, neg = G > 1e-12, G < -1e-12
    Gs = np.where(pos | neg, G, 1.0)
    for _ in range(TIGHTEN_SWEEPS):
        mins = np.where(pos, G * lo, np.where(neg, G * hi, 0.0))
        total = mins.sum(axis=1)
        if np.any(total > g + BOX_TOL):
            return None
        bound = ((g + BOX_TOL - total)[:, None] + mins) / Gs  # G_qj z_j <= g_q - sum_{l != j}
        hi = np.minimum(hi, np.where(pos, bound, np.inf).min(axis=0))
        lo = np.maximum(lo, np.where(neg, bound, -np.inf).max(axis=0))
        if np.any(lo > hi + BOX_TOL):
            return None
        hi = np.maximum(hi, lo)
    return lo, hi


def input_rows(p: ThrottleParams) -> tuple[Array, Array]:
    """Rows G [x; u] <= g of the input constraints of Sec. IV-A: |u| <= u_max,
    |u - u_prev| <= du_max and |K_ch u - K_v omega| <= R_a i_max (eq. 8); omega and u_prev
    are unscaled in the internal coordinates."""
    lim, m = p.limits, p.motor
    v_max = p.design.i_a_max_A * m.R_a_ohm
    kv, kc = m.K_v_V_s_per_rad, m.K_ch
    G = np.array(
        [
            [0, 0, 0, 0, 1.0],
            [0, 0, 0, 0, -1.0],
            [0, 0, 0, -1.0, 1.0],
            [0, 0, 0, 1.0, -1.0],
            [-kv, 0, 0, 0, kc],
            [kv, 0, 0, 0, -kc],
        ]
    )
    g = np.array([lim.u_max_V, lim.u_max_V, lim.du_max_V, lim.du_max_V, v_max, v_max])
    return G, g


class _Cells:
    """All cells' rows stacked, for a vectorised 'which cells can meet this box' test."""

    def __init__(self, model: PWAModel) -> None:
        self.H = np.vstack([d.H for d in model.dynamics])
        self.h = np.concatenate([d.h for d in model.dynamics])
        sizes = [len(d.h) for d in model.dynamics]
        self.starts = np.cumsum([0, *sizes[:-1]])

    def meeting(self, zlo: Array, zhi: Array) -> NDArray[np.intp]:
        row_min = np.where(self.H > 0, self.H * zlo, self.H * zhi).sum(axis=1)
        bad = (row_min > self.h + BOX_TOL).astype(np.int8)
        return np.flatnonzero(np.maximum.reduceat(bad, self.starts) == 0)


Boxes = list[tuple[Array, Array]]


def _merge(boxes: Boxes, width: Array) -> tuple[Boxes, NDArray[np.intp]]:
    """At most BOX_CAP boxes: sorted along the coordinate of widest spread (relative to the
    state box) and hulled in consecutive groups; also each input box's group index."""
    if len(boxes) <= BOX_CAP:
        return boxes, np.arange(len(boxes))
    lo = np.array([b[0] for b in boxes])
    hi = np.array([b[1] for b in boxes])
    mid = (lo + hi) / 2.0
    axis = int(np.argmax((mid.max(axis=0) - mid.min(axis=0)) / width))
    order = np.argsort(mid[:, axis], kind="stable")
    group = np.empty(len(boxes), dtype=np.intp)
    merged = []
    for gi, chunk in enumerate(np.array_split(order, BOX_CAP)):
        group[chunk] = gi
        merged.append((lo[chunk].min(axis=0), hi[chunk].max(axis=0)))
    return merged, group


def reach(
    p: ThrottleParams,
    model: PWAModel,
    x0: Array,
    N: int,
    target: list[tuple[Array, Array]],
    r: float,
    state_lo: Array,
    state_hi: Array,
) -> Reach | None:
    """The boxes of N steps from x0 (internal) that can end in the target (pieces A [x; r] <= b),
    inside the state constraints [state_lo, state_hi], or None if no path can: then the target
    is provably out of reach in N steps."""
    cells, (Gu, gu) = _Cells(model), input_rows(p)
    lim = p.limits
    layers: list[list[tuple[Array, Array]]] = [[(x0.copy(), x0.copy())]]
    # per step: (parent box, dynamics, tightened [x; u] box, child box before merging)
    edges: list[list[tuple[int, int, Array, Array, int]]] = []
    width = np.maximum(state_hi - state_lo, 1e-12)
    rows: dict[int, tuple[Array, Array]] = {}  # cell rows with the input rows, per dynamics
    for _k in range(N):
        children: list[tuple[Array, Array]] = []
        step_edges: list[tuple[int, int, Array, Array, int]] = []
        for b, (lo, hi) in enumerate(layers[-1]):
            z0 = tighten(Gu, gu, np.append(lo, -lim.u_max_V), np.append(hi, lim.u_max_V))
            if z0 is None:
                continue
            for i in cells.meeting(*z0):
                d = model.dynamics[i]
                if i not in rows:
                    rows[i] = (np.vstack([d.H, Gu]), np.concatenate([d.h, gu]))
                z = tighten(*rows[i], *z0)
                if z is None:
                    continue
                img = _image(d.A, d.B, d.f, *z)
                nlo, nhi = np.maximum(img[0], state_lo), np.minimum(img[1], state_hi)
                if np.any(nlo > nhi + BOX_TOL):
                    continue
                step_edges.append((b, int(i), z[0], z[1], len(children)))
                children.append((nlo, np.maximum(nhi, nlo)))
        if not children:
            return None
        merged, group = _merge(children, width)
        step_edges = [(b, i, zl, zh, int(group[c])) for b, i, zl, zh, c in step_edges]
        layers.append(merged)
        edges.append(step_edges)
    return _backward(layers, edges, target, r)


def _image(A: Array, B: Array, f: Array, zlo: Array, zhi: Array) -> tuple[Array, Array]:
    """Interval image of the box [x; u] under x+ = A x + B u + f."""
    M = np.column_stack([A, B])
    c, rad = (zlo + zhi) / 2.0, (zhi - zlo) / 2.0
    mid = M @ c + f
    spread = np.abs(M) @ rad
    return mid - spread, mid + spread


def _backward(
    layers: list[list[tuple[Array, Array]]],
    edges: list[list[tuple[int, int, Array, Array, int]]],
    target: list[tuple[Array, Array]],
    r: float,
) -> Reach | None:
    """Keep the boxes and dynamics from which the target can still be met."""
    alive: set[int] = set()
    pieces: set[int] = set()
    for c, (lo, hi) in enumerate(layers[-1]):
        for j, (A, b) in enumerate(target):
            zlo, zhi = np.append(lo, r), np.append(hi, r)
            if np.all(np.where(A > 0, A * zlo, A * zhi).sum(axis=1) <= b + BOX_TOL):
                alive.add(c)
                pieces.add(j)
    if not alive:
        return None
    final = [layers[-1][c] for c in sorted(alive)]
    steps: list[StepBox] = []
    for k in range(len(edges) - 1, -1, -1):
        live = [e for e in edges[k] if e[4] in alive]
        cells: dict[int, tuple[Array, Array]] = {}
        for _b, i, zl, zh, _c in live:
            if i in cells:
                zl, zh = np.minimum(cells[i][0], zl), np.maximum(cells[i][1], zh)
            cells[i] = (zl, zh)
        alive = {e[0] for e in live}
        lo = np.min([c[0] for c in cells.values()], axis=0)
        hi = np.max([c[1] for c in cells.values()], axis=0)
        steps.append(StepBox(dict(sorted(cells.items())), lo, hi))
    steps.reverse()
    flo = np.min([bx[0] for bx in final], axis=0)
    fhi = np.max([bx[1] for bx in final], axis=0)
    return Reach(steps, flo, fhi, sorted(pieces))
