"""Independent minimum-time check: the fewest steps from a state to a target set, by MILP.

Written independently of the synthesis code, on the DT PWA model (eq. 11) with the constraints of
Sec. IV-A, as the big-M mixed-integer program that the paper's Sec. IV says online MPC would
have to solve (scipy.optimize.milp, HiGHS). For a horizon N the unknowns are, per step k < N:
the state x_k (internal coordinates), the input change du_k, one binary per candidate dynamics
(exactly one active, its cell rows enforced) and the successor parts z_{k,i} that equal
A_i x_k + B_i u_k + f_i when dynamics i is active and 0 otherwise; x_N must lie in one of the
target polytopes (one binary each). ``min_steps`` tries N = 1, 2, ... up to a limit.

Candidate dynamics per step are those whose cell meets an interval over-approximation of the
states reachable in k steps (propagated through every candidate's affine map), which keeps the
program small without excluding any feasible path. Big-M constants come from the same boxes.
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import Bounds, LinearConstraint, milp
from scipy.sparse import lil_matrix

from etcgen.config import ThrottleParams
from etcgen.model.pwa import NX, PWAModel

Array = NDArray[np.float64]

MILP_TIME_LIMIT_S = 60.0
BIG_M_PAD = 1.0  # added to every big-M bound (internal units)
#: The active cell must hold the state this far inside (normalised rows, internal units): the
#: closed cells share facets, and a plan on a facet could use a dynamics that the model's
#: lowest-index tie rule would not apply there.
CELL_MARGIN = 1e-6


@dataclass(frozen=True)
class Target:
    """A union of polytopes {xbar : A xbar <= b} over xbar = [x (internal), r]."""

    pieces: tuple[tuple[Array, Array], ...]


@dataclass(frozen=True)
class MinTimeResult:
    steps: int | None  # None: not reachable within the horizon limit
    inputs_du: Array  # the optimal du sequence (empty when unreachable)
    status: str


@contextlib.contextmanager
def stdout_to_stderr() -> Iterator[None]:
    """File descriptor 1 goes to stderr for the block: HiGHS (1.12, inside scipy) prints
    "HighsMipSolverData::transformNewIntegerFeasibleSolution tmpSolver.run();" to stdout
    whatever its output options, which would corrupt `etcgen verify --json`."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        os.dup2(2, 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)


def _state_box(model: PWAModel, p: ThrottleParams) -> tuple[Array, Array]:
    """Bounds of x (internal) from the constraints of Sec. IV-A (design limits)."""
    lo, hi = model.to_internal(model.box_lo_si[:NX]), model.to_internal(model.box_hi_si[:NX])
    w = p.design.omega_max_rad_s
    lo[0], hi[0] = -w, w
    return lo, hi


def _propagate(
    model: PWAModel, cand: list[int], lo: Array, hi: Array, u_lo: float, u_hi: float
) -> tuple[Array, Array]:
    """Interval hull of A_i x + B_i u + f_i over the box, for every candidate dynamics."""
    c, r = (lo + hi) / 2.0, (hi - lo) / 2.0
    uc, ur = (u_lo + u_hi) / 2.0, (u_hi - u_lo) / 2.0
    nlo, nhi = np.full(NX, np.inf), np.full(NX, -np.inf)
    for i in cand:
        d = model.dynamics[i]
        mid = d.A @ c + d.B * uc + d.f
        rad = np.abs(d.A) @ r + np.abs(d.B) * ur
        nlo, nhi = np.minimum(nlo, mid - rad), np.maximum(nhi, mid + rad)
    return nlo, nhi


def _meets(model: PWAModel, i: int, lo: Array, hi: Array, u_lo: float, u_hi: float) -> bool:
    """Cheap necessary test: no single cell row excludes the whole box."""
    d = model.dynamics[i]
    zlo, zhi = np.append(lo, u_lo), np.append(hi, u_hi)
    row_min = np.where(d.H > 0, d.H * zlo, d.H * zhi).sum(axis=1)
    return bool(np.all(row_min <= d.h + 1e-9))


FEASIBLE, INFEASIBLE, UNKNOWN = "feasible", "infeasible", "unknown"
#: Slack of the plan replay's checks (V, A, rad/s; target rows in internal units).
PLAN_SLACK = 1e-9


def plan_reaches(
    p: ThrottleParams, model: PWAModel, x0_si: Array, r_deg: float, target: Target, du: Array
) -> bool:
    """Whether the input changes ``du``, replayed on the DT PWA model from xbar0 = [x0, r],
    keep every constraint of Sec. IV-A and end in the target. A plan that does is a
    certificate of reachability in len(du) steps, whoever proposed it (the MILP's own
    solution, or a controller's closed loop)."""
    lim, m, s = p.limits, p.motor, PLAN_SLACK
    x = np.asarray(x0_si, dtype=float).copy()
    for d in du:
        u = x[3] + float(d)
        i_a = (m.K_ch * u - m.K_v_V_s_per_rad * x[0]) / m.R_a_ohm  # eq. (8)
        if abs(d) > lim.du_max_V + s or abs(u) > lim.u_max_V + s:
            return False
        if abs(i_a) > p.design.i_a_max_A + s:
            return False
        x = model.step(x, u)
        if abs(x[0]) > p.design.omega_max_rad_s + s:
            return False
        if not p.travel.theta_min_deg - s <= x[1] <= p.travel.theta_max_deg + s:
            return False
    xbar = np.append(model.to_internal(x), r_deg)
    return any(bool(np.all(A @ xbar <= b + s)) for A, b in target.pieces)


def reachable_within(
    p: ThrottleParams,
    model: PWAModel,
    x0_si: Array,
    r_deg: float,
    target: Target,
    steps: int,
    time_limit_s: float = MILP_TIME_LIMIT_S,
) -> tuple[str, Array]:
    """Whether some admissible input sequence brings xbar0 = [x0, r] into the target in exactly
    ``steps`` steps: (FEASIBLE, du sequence), (INFEASIBLE, []) or (UNKNOWN, []) when HiGHS hit
    its time limit."""
    x0 = model.to_internal(np.asarray(x0_si, dtype=float))
    return _solve(p, model, x0, r_deg, target, steps, time_limit_s)


def min_steps(
    p: ThrottleParams,
    model: PWAModel,
    x0_si: Array,
    r_deg: float,
    target: Target,
    max_steps: int,
    time_limit_s: float = MILP_TIME_LIMIT_S,
) -> MinTimeResult:
    """Fewest steps N <= max_steps to bring xbar0 = [x0, r] into the target, or None.
    A horizon whose MILP times out ends the search with status "unknown at N"."""
    for n in range(1, max_steps + 1):
        status, du = reachable_within(p, model, x0_si, r_deg, target, n, time_limit_s)
        if status == FEASIBLE:
            return MinTimeResult(n, du, "optimal")
        if status == UNKNOWN:
            return MinTimeResult(None, np.array([]), f"unknown at {n} steps (time limit)")
    return MinTimeResult(None, np.array([]), f"infeasible up to {max_steps} steps")


def _solve(
    p: ThrottleParams,
    model: PWAModel,
    x0: Array,
    r: float,
    target: Target,
    N: int,
    time_limit_s: float,
) -> tuple[str, Array]:
    lim, m = p.limits, p.motor
    box_lo, box_hi = _state_box(model, p)
    # reachable boxes and candidate dynamics per step
    los, his, cands = [x0.copy()], [x0.copy()], []
    for _k in range(N):
        lo, hi = los[-1], his[-1]
        u_lo = max(-lim.u_max_V, lo[3] - lim.du_max_V)
        u_hi = min(lim.u_max_V, hi[3] + lim.du_max_V)
        cand = [d.index for d in model.dynamics if _meets(model, d.index, lo, hi, u_lo, u_hi)]
        if not cand:
            return INFEASIBLE, np.array([])
        cands.append(cand)
        nlo, nhi = _propagate(model, cand, lo, hi, u_lo, u_hi)
        nlo, nhi = np.maximum(nlo, box_lo), np.minimum(nhi, box_hi)
        if np.any(nlo > nhi):
            return INFEASIBLE, np.array([])
        los.append(nlo)
        his.append(nhi)
    # variable layout: per step k: x_k (NX), du_k, delta_{k,i}, z_{k,i} (NX each); then x_N, eta_j
    idx: dict[tuple, int] = {}
    nv = 0

    def var(key: tuple, count: int = 1) -> int:
        nonlocal nv
        idx[key] = nv
        nv += count
        return idx[key]

    for k in range(N):
        var(("x", k), NX)
        var(("du", k))
        for i in cands[k]:
            var(("d", k, i))
            var(("z", k, i), NX)
    var(("x", N), NX)
    for j in range(len(target.pieces)):
        var(("eta", j))
    lb, ub = np.full(nv, -np.inf), np.full(nv, np.inf)
    integrality = np.zeros(nv)
    rows: list[tuple[dict[int, float], float, float]] = []

    def add(coefs: dict[int, float], lo: float, hi: float) -> None:
        rows.append((coefs, lo, hi))

    for k in range(N + 1):
        s = idx[("x", k)]
        lb[s : s + NX], ub[s : s + NX] = los[k], his[k]
    s = idx[("x", 0)]
    lb[s : s + NX], ub[s : s + NX] = x0, x0
    v_max = p.design.i_a_max_A * m.R_a_ohm  # |K_ch u - K_v omega| <= R_a i_max, eq. (8)
    for k in range(N):
        xs, du = idx[("x", k)], idx[("du", k)]
        lb[du], ub[du] = -lim.du_max_V, lim.du_max_V
        # |u| <= u_max with u = u_prev + du;  |i_a| <= i_max, eq. (8): (K_ch u - K_v w) / R_a
        add({xs + 3: 1.0, du: 1.0}, -lim.u_max_V, lim.u_max_V)
        add({xs + 3: m.K_ch, du: m.K_ch, xs: -m.K_v_V_s_per_rad}, -v_max, v_max)
        add({idx[("d", k, i)]: 1.0 for i in cands[k]}, 1.0, 1.0)
        zlo = np.append(los[k], max(-lim.u_max_V, los[k][3] - lim.du_max_V))
        zhi = np.append(his[k], min(lim.u_max_V, his[k][3] + lim.du_max_V))
        for i in cands[k]:
            d = model.dynamics[i]
            dv = idx[("d", k, i)]
            integrality[dv], lb[dv], ub[dv] = 1, 0, 1
            # cell rows with big-M: H [x; u_prev + du] <= h - margin + M (1 - delta)
            row_max = np.where(d.H > 0, d.H * zhi, d.H * zlo).sum(axis=1)
            for q in range(len(d.h)):
                big = max(row_max[q] - d.h[q], 0.0) + BIG_M_PAD
                co = {xs + j: d.H[q, j] for j in range(NX)}
                co[xs + 3] += d.H[q, NX]
                co[du] = d.H[q, NX]
                co[dv] = big
                add(co, -np.inf, d.h[q] - CELL_MARGIN + big)
            # z = delta * (A x + B u + f): |z - (A x + B u + f)| <= M (1 - delta), |z| <= M delta
            y_lo, y_hi = _propagate(model, [i], los[k], his[k], zlo[NX], zhi[NX])
            zs = idx[("z", k, i)]
            for j in range(NX):
                big = max(abs(y_lo[j]), abs(y_hi[j])) + BIG_M_PAD
                aff = {xs + c: -d.A[j, c] for c in range(NX)}
                aff[xs + 3] -= d.B[j]
                aff[du] = -d.B[j]
                for sign in (1.0, -1.0):
                    co = {key: sign * v for key, v in aff.items()}
                    co[zs + j] = sign * 1.0
                    co[dv] = big
                    add(co, -np.inf, sign * d.f[j] + big)
                add({zs + j: 1.0, dv: -big}, -np.inf, 0.0)
                add({zs + j: -1.0, dv: -big}, -np.inf, 0.0)
        xn = idx[("x", k + 1)]
        for j in range(NX):
            co = {xn + j: 1.0}
            for i in cands[k]:
                co[idx[("z", k, i)] + j] = -1.0
            add(co, 0.0, 0.0)
    # terminal set: [x_N, r] in one of the target pieces
    xN = idx[("x", N)]
    etas = []
    for j, (A, b) in enumerate(target.pieces):
        ev = idx[("eta", j)]
        etas.append(ev)
        integrality[ev], lb[ev], ub[ev] = 1, 0, 1
        zlo, zhi = np.append(los[N], r), np.append(his[N], r)
        row_max = np.where(A > 0, A * zhi, A * zlo).sum(axis=1)
        for q in range(len(b)):
            big = max(row_max[q] - b[q], 0.0) + BIG_M_PAD
            co = {xN + c: A[q, c] for c in range(NX)}
            co[ev] = big
            add(co, -np.inf, b[q] - A[q, NX] * r + big)
    add({ev: 1.0 for ev in etas}, 1.0, np.inf)
    C = lil_matrix((len(rows), nv))
    lo_v, hi_v = np.empty(len(rows)), np.empty(len(rows))
    for q, (co, lo_, hi_) in enumerate(rows):
        for key, v in co.items():
            C[q, key] = v
        lo_v[q], hi_v[q] = lo_, hi_
    with stdout_to_stderr():
        res = milp(
            np.zeros(nv),
            constraints=LinearConstraint(C.tocsr(), lo_v, hi_v),
            integrality=integrality,
            bounds=Bounds(lb, ub),
            options={"time_limit": time_limit_s},
        )
    if res.status == 0 and res.x is not None:
        return FEASIBLE, np.array([res.x[idx[("du", k)]] for k in range(N)])
    if res.status == 2:  # HiGHS proved infeasibility
        return INFEASIBLE, np.array([])
    return UNKNOWN, np.array([])  # time limit (1) or another non-final status
