"""Generic polyhedral geometry: H-polytopes ``{x : A x <= b}`` and finite unions.

Public entry points:

* :class:`Polytope` - immutable H-polytope with normalisation, Chebyshev ball, bounding
  box, redundancy removal, affine preimage, Pontryagin difference with boxes,
  Fourier-Motzkin projection, interval queries and hit-and-run sampling.
* :class:`PolytopeUnion`, :func:`covers`, :func:`difference`, :func:`remove_covered`,
  :func:`merge_convex_pairs`, :func:`envelope`, :func:`convex_union`, :func:`boxes_meet` -
  unions and exact covering tests.
* :func:`solve_lp`, :class:`ReusableLP`, :func:`lp_count`, :func:`reset_lp_count` - the
  Clarabel LP wrapper and its global LP counter.
* :mod:`etcgen.geometry.tolerances` - every numerical tolerance, documented.
"""

from . import tolerances
from .lp import (
    LPResult,
    LPStats,
    LPStatus,
    ReusableLP,
    lp_count,
    lp_stats,
    reset_lp_count,
    solve_lp,
)
from .polytope import GeometryError, Polytope, box_support, intersect_all, propagate_box
from .union import (
    PolytopeUnion,
    boxes_meet,
    convex_union,
    covers,
    difference,
    envelope,
    merge_convex_pairs,
    remove_covered,
)

__all__ = [
    "GeometryError",
    "LPResult",
    "LPStats",
    "LPStatus",
    "Polytope",
    "PolytopeUnion",
    "ReusableLP",
    "box_support",
    "boxes_meet",
    "convex_union",
    "covers",
    "difference",
    "envelope",
    "intersect_all",
    "lp_count",
    "lp_stats",
    "merge_convex_pairs",
    "propagate_box",
    "remove_covered",
    "reset_lp_count",
    "solve_lp",
    "tolerances",
]
