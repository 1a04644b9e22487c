"""The DT PWA model as C tables (for the UKF's transition F): buckets and a locate tree per bucket.

The C code clips the lookup point to the domain box first, as ``PWAModel.locate`` does. Cells
are grouped into buckets by spring segment, spring split (correction b: a few rows decide it)
and friction region (|m_f| <= M_C, above, below). The cells of a bucket partition it, so a
binary tree over their facet hyperplanes (rows of their minimal representation that do not
restate the box) finds the active cell in a few row evaluations instead of testing the cells in
turn: a node sends the point to its left child where a z <= b, and a cell goes to every child
whose side it meets (it is split by the node's hyperplane); a leaf is the one cell left.
The split at each node is the facet that leaves the fewest cells in the larger child, so the
deepest path (the worst case of a sigma point) is short. A cell's side is decided on its
vertices (scipy's qhull). On a facet, float rounding may pick either neighbour, as the cell
scan did; ``ModelTables.locate`` is the tree's Python twin.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import HalfspaceIntersection

from etcgen.geometry import Polytope
from etcgen.model.ct import Segment
from etcgen.model.pwa import NX, PWAModel

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


def friction_region(cell: str) -> int:
    """0: the cell lies in |m_f| <= M_C, 1: m_f >= M_C, 2: m_f <= -M_C."""
    if cell.startswith(("PS", "BRK", "BST")):
        return 0
    return 1 if "+" in cell else 2


#: A vertex counts as on a hyperplane's side within this (relative to 1 + |b|, unit rows).
SIDE_TOL = 1e-7


@dataclass(frozen=True)
class LocateTree:
    """Binary trees over facet hyperplanes, one per bucket, in one node table.

    Node k tests a[k] z <= b[k] (z = [x internal, u]); next[k] = (child where it holds, child
    where not), a code: >= 0 a node, < 0 the leaf of cell -1 - code. Bucket j starts at the
    code root[j] (a leaf when the bucket holds one cell)."""

    a: Array  # (nodes, NX + 1), unit rows
    b: Array
    next: IntArray  # (nodes, 2)
    root: list[int]

    def depth(self) -> int:
        """Most row evaluations of one lookup (the deepest leaf over all buckets)."""

        def down(code: int) -> int:
            return 0 if code < 0 else 1 + max(down(int(c)) for c in self.next[code])

        return max((down(r) for r in self.root), default=0)

    def find(self, bucket: int, z: Array) -> int:
        code = self.root[bucket]
        while code >= 0:
            code = int(self.next[code, 0 if self.a[code] @ z <= self.b[code] else 1])
        return -1 - code


@dataclass(frozen=True)
class ModelTables:
    tree: LocateTree
    A: Array  # (cells, NX, NX)
    B: Array  # (cells, NX)
    f: Array
    split_H: Array  # spring-split condition rows (internal), variant v owns split_row0[v]:[v+1]
    split_h: Array
    split_row0: list[int]
    seg_split0: list[int]  # segment s owns the variants seg_split0[s]:seg_split0[s+1]
    box_lo: Array
    box_hi: Array
    theta_lo: float
    theta_hi: float
    m_f_bound: float  # M_C in internal units

    def locate(self, x: Array, u: float) -> int:
        """The cell the C ``etc_model_locate`` finds for (x internal, u), in float64."""
        z = np.clip(np.append(x, u), self.box_lo, self.box_hi)
        th, mf = z[1], z[2]
        seg = 0 if th <= self.theta_lo else (1 if th <= self.theta_hi else 2)
        reg = 1 if mf > self.m_f_bound else (2 if mf < -self.m_f_bound else 0)
        return self.tree.find(3 * self._split(seg, z) + reg, z)

    def _split(self, seg: int, z: Array) -> int:
        last = self.seg_split0[seg + 1] - 1
        for v in range(self.seg_split0[seg], last):
            r = slice(self.split_row0[v], self.split_row0[v + 1])
            if np.all(self.split_H[r] @ z <= self.split_h[r]):
                return v
        return last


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


def _facets(model: PWAModel, lo: Array, hi: Array) -> list[tuple[Array, Array]]:
    """Per cell the unit rows of its minimal representation that do not restate the box."""
    out = []
    for d in model.dynamics:
        m = Polytope(d.H, d.h).minimal().normalized()  # the cells already include the box rows
        inner = [k for k in range(len(m.b)) if not _is_box_row(m.A[k], m.b[k], lo, hi)]
        out.append((m.A[inner], m.b[inner]))
    return out


def _vertices(H: Array, h: Array) -> Array:
    """The vertices of the bounded cell {H z <= h} (qhull, from its Chebyshev centre)."""
    cell = Polytope(H, h).normalized()
    centre, _ = cell.chebyshev()
    return HalfspaceIntersection(np.hstack([cell.A, -cell.b[:, None]]), centre).intersections


def _sides(V: list[Array], a: Array, b: Array) -> tuple[BoolArray, BoolArray]:
    """below[c, k]: cell c lies in a_k z <= b_k; above[c, k]: in a_k z >= b_k."""
    tol = SIDE_TOL * (1.0 + np.abs(b))
    below = np.array([(v @ a.T).max(axis=0) <= b + tol for v in V])
    above = np.array([(v @ a.T).min(axis=0) >= b - tol for v in V])
    return below, above


class _TreeBuilder:
    """Grows the trees of all buckets into one node table (see the module docstring)."""

    def __init__(self) -> None:
        self.a: list[Array] = []
        self.b: list[float] = []
        self.next: list[list[int]] = []

    def grow(self, cells: list[int], a: Array, b: Array, V: list[Array]) -> int:
        """The code of a tree over ``cells`` (model indices) with the candidate rows (a, b)."""
        below, above = _sides([V[c] for c in cells], a, b)
        return self._node(np.arange(len(cells)), np.array(cells), a, b, below, above)

    def _node(
        self, S: IntArray, cells: IntArray, a: Array, b: Array, below: BoolArray, above: BoolArray
    ) -> int:
        if S.size == 1:
            return -1 - int(cells[S[0]])
        n_left = (~above[S]).sum(axis=0)  # cells meeting a z < b
        n_right = (~below[S]).sum(axis=0)
        progress = (n_left < S.size) & (n_right < S.size)
        if not progress.any():
            raise ValueError(
                f"model locate tree: no facet separates the cells {cells[S].tolist()} "
                "(they do not partition their bucket)"
            )
        score = np.where(progress, np.maximum(n_left, n_right) * 4096 + n_left + n_right, 1 << 40)
        k = int(np.argmin(score))
        me = len(self.b)
        self.a.append(a[k])
        self.b.append(float(b[k]))
        self.next.append([0, 0])
        self.next[me][0] = self._node(S[~above[S, k]], cells, a, b, below, above)
        self.next[me][1] = self._node(S[~below[S, k]], cells, a, b, below, above)
        return me


def _unique_rows(rows: list[tuple[Array, Array]]) -> tuple[Array, Array]:
    a = np.vstack([r[0] for r in rows])
    b = np.concatenate([r[1] for r in rows])
    _, first = np.unique(np.round(np.hstack([a, b[:, None]]), 9), axis=0, return_index=True)
    first.sort()
    return a[first], b[first]


def locate_tree(model: PWAModel, buckets: list[list[int]], lo: Array, hi: Array) -> LocateTree:
    """The per-bucket locate trees of ``model`` (cells in model index)."""
    facets = _facets(model, lo, hi)
    V = [_vertices(d.H, d.h) for d in model.dynamics]
    grow = _TreeBuilder()
    roots = []
    for cells in buckets:
        a, b = _unique_rows([facets[c] for c in cells])
        roots.append(grow.grow(cells, a, b, V))
    return LocateTree(
        a=np.array(grow.a).reshape(-1, NX + 1),
        b=np.array(grow.b),
        next=np.array(grow.next, dtype=np.int64).reshape(-1, 2),
        root=roots,
    )


def model_tables(model: PWAModel) -> ModelTables:
    lo = np.append(model.to_internal(model.box_lo_si[:NX]), model.box_lo_si[NX])
    hi = np.append(model.to_internal(model.box_hi_si[:NX]), model.box_hi_si[NX])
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
    if any(not b for b in buckets):
        raise ValueError("model tables: a (spring split, friction region) bucket holds no cell")
    p = model.p
    return ModelTables(
        tree=locate_tree(model, buckets, lo, hi),
        A=np.array([d.A for d in model.dynamics]),
        B=np.array([d.B for d in model.dynamics]),
        f=np.array([d.f for d in model.dynamics]),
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
