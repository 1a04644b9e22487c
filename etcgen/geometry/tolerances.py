"""Named numerical tolerances of the polyhedral geometry layer.

Every tolerance used by :mod:`etcgen.geometry` lives here, so that the numerical
contract of the layer can be read (and changed) in one place.

Units. Almost all operations first *normalise* a polytope ``{x : A x <= b}`` so that
every row ``a_i`` has unit Euclidean norm. After normalisation ``b_i - a_i x`` is the
signed Euclidean distance of ``x`` to the hyperplane of row ``i`` (positive inside), so
the absolute tolerances below are **distances in the units of x**. The synthesis works
with states whose magnitudes are of order 1e-2 ... 1e3, for which these values are far
below any physically meaningful length but well above the accuracy of the LP solver.

The LP solver (Clarabel, an interior-point method) is run with its feasibility and
duality-gap tolerances tightened to ``LP_SOLVER_TOL``; on normalised problems the optimal
values are then accurate to about 1e-11 absolute at unit scale and about 1e-8 at scale
1e4 (measured). Tolerances that compare LP optimal values are therefore kept at 1e-7,
which is safe for polytopes of extent up to ~1e5; tolerances that are only applied to
exact arithmetic on given points can be tighter.
"""

from __future__ import annotations

#: Clarabel ``tol_feas`` / ``tol_gap_abs`` / ``tol_gap_rel`` (relative, dimensionless).
#: Tighter than Clarabel's default 1e-8 at ~10 % extra cost per LP.
LP_SOLVER_TOL: float = 1e-10

#: Rows whose coefficient vector has Euclidean norm ``<= ZERO_ROW_NORM`` are treated as
#: constant constraints ``0 <= b_i`` (units: raw coefficient units for a user-supplied
#: polytope; after Fourier-Motzkin the combined rows are first scaled by the size of the
#: rows they came from, so there it is a *relative* cancellation threshold).
ZERO_ROW_NORM: float = 1e-12

#: A constant row ``0 <= b_i`` is infeasible (the polytope is empty) when ``b_i < -CONST_ROW_TOL``
#: (same units as ``b_i``; after relative scaling in Fourier-Motzkin, relative units).
CONST_ROW_TOL: float = 1e-9

#: Normalised rows are treated as duplicates when they agree after rounding every
#: coefficient to this grid (dimensionless: the coefficients are direction cosines).
#: Only the duplicate with the smallest ``b`` is kept, which is exact when the rows are
#: bitwise equal after rounding and changes the set by at most ~``DUPLICATE_TOL * |x|``
#: otherwise. Near-duplicates that straddle a grid boundary are simply kept (harmless).
DUPLICATE_TOL: float = 1e-12

#: Default slack for point-membership tests: ``x`` is inside when every normalised row
#: satisfies ``a_i x <= b_i + FEAS_TOL`` (distance units). Also the emptiness threshold:
#: ``is_empty()`` means every point violates some row by more than this (Chebyshev radius
#: ``< -FEAS_TOL``), and the slack allowed for an LP point used as a facet certificate.
FEAS_TOL: float = 1e-9

#: Redundancy removal drops row ``i`` when ``max a_i x`` over the remaining rows is
#: ``<= b_i + REDUNDANCY_TOL`` (distance units). Dropping a row therefore enlarges the set by
#: at most this distance in the direction of ``a_i``. It must exceed the LP accuracy so
#: that rows touching the polytope in a single vertex (maximum exactly ``b_i``) are
#: recognised as redundant.
REDUNDANCY_TOL: float = 1e-7

#: A polytope (or a piece produced by a set difference) whose Chebyshev radius is
#: ``<= EMPTY_RADIUS_TOL`` is treated as *empty for covering purposes*: it contains no
#: ball of that radius, so it is lower dimensional or a thin sliver (distance units).
#: ``covers`` / ``difference`` are exact up to such slivers of width ``<= 2 * EMPTY_RADIUS_TOL``.
EMPTY_RADIUS_TOL: float = 1e-7

#: Upper bound imposed on the radius in the Chebyshev-ball LP so that it stays bounded for
#: unbounded polytopes (distance units). A returned radius equal to this cap means
#: "at least this large" (typically: the polytope is unbounded).
CHEBYSHEV_RADIUS_CAP: float = 1e6

#: In Fourier-Motzkin elimination and in :meth:`Polytope.interval`, a normalised row whose
#: coefficient of the eliminated variable has magnitude ``<= ELIM_ZERO_COEF`` is treated as
#: not involving that variable (dimensionless). This changes the set by at most
#: ``ELIM_ZERO_COEF * |u|`` and prevents noise coefficients from multiplying the row count.
ELIM_ZERO_COEF: float = 1e-12

#: Ray-shooting certificate used before LPs in redundancy removal: a row hit first by a ray
#: from the Chebyshev centre is certified non-redundant only if continuing along the ray
#: violates it by more than ``REDUNDANCY_TOL`` before any other row is hit. This factor
#: (>= 1) adds extra safety margin to that test (dimensionless).
RAY_CERTIFICATE_FACTOR: float = 10.0
