"""Independent minimum-time check: the fewest steps from a state to a target set, by MILP.

Written independently of the synthesis code, on the DT PWA model (eq. 11) with the constraints of
Sec. IV-A, as the big-M mixed-integer program that the paper's Sec. IV says online MPC would
have to solve (scipy.optimize.milp, HiGHS). For a horizon N the unknowns are, per step k < N:
the state x_k (internal coordinates), the input change du_k, one binary per candidate dynamics
(exactly one active, its cell rows enforced) and the successor parts z_{k,i} that equal
A_i x_k + B_i u_k + f_i when dynamics i is active and 0 otherwise; x_N must lie in one of the
target polytopes (one binary each). ``min_steps`` tries N = 1, 2, ... up to a limit.

Candidate dynamics per step are those whose cell meets a union of boxes that over-approximates
the states reachable in k steps and from which the target can still be met
(etcgen.verification.reach_boxes); that keeps the program small without excluding any feasible
path, and the same boxes bound the variables. Two formulations: the convex hull of each step's
disjunction (the default; its relaxation is tight, so infeasibility proofs are fast) and big-M,
kept as a cross-check.
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import Bounds, LinearConstraint, milp
from scipy.sparse import coo_matrix

from etcgen.config import ThrottleParams
from etcgen.model.pwa import NX, PWAModel
from etcgen.verification.reach_boxes import Reach, reach

Array = NDArray[np.float64]

MILP_TIME_LIMIT_S = 60.0
BIG_M_PAD = 1.0  # added to every big-M bound (internal units)
#: The active cell must hold the state this far inside (normalised rows, internal units): the
#: closed cells share facets, and a plan on a facet could use a dynamics that the model's
#: lowest-index tie rule would not apply there.
CELL_MARGIN = 1e-6
#: The plan's end state must lie this far inside a target piece: HiGHS holds rows to about
#: 1e-7, and a plan is only reported feasible once its replay (``plan_reaches``) ends in the
#: target with PLAN_SLACK.
TARGET_MARGIN = 1e-6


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
    model: PWAModel, i: int, lo: Array, hi: Array, u_lo: float, u_hi: float
) -> tuple[Array, Array]:
    """Interval hull of A_i x + B_i u + f_i over the box of (x, u)."""
    c, r = (lo + hi) / 2.0, (hi - lo) / 2.0
    uc, ur = (u_lo + u_hi) / 2.0, (u_hi - u_lo) / 2.0
    d = model.dynamics[i]
    mid = d.A @ c + d.B * uc + d.f
    rad = np.abs(d.A) @ r + np.abs(d.B) * ur
    return mid - rad, mid + rad


FEASIBLE, INFEASIBLE, UNKNOWN = "feasible", "infeasible", "unknown"
FORMULATIONS = ("hull", "bigm")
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
    formulation: str = "hull",
) -> tuple[str, Array]:
    """Whether some admissible input sequence brings xbar0 = [x0, r] into the target in exactly
    ``steps`` steps: (FEASIBLE, du sequence), (INFEASIBLE, []) or (UNKNOWN, []) when HiGHS hit
    its time limit. FEASIBLE is certified: the plan replays on the DT model (``plan_reaches``).
    ``formulation`` is "hull" (convex hull, the default) or "bigm"."""
    if formulation not in FORMULATIONS:
        raise ValueError(f"formulation: {formulation!r} is not one of {', '.join(FORMULATIONS)}")
    x0 = model.to_internal(np.asarray(x0_si, dtype=float))
    solve = _solve_hull if formulation == "hull" else _solve_bigm
    status, du = solve(p, model, x0, r_deg, target, steps, time_limit_s)
    if status == FEASIBLE and not plan_reaches(p, model, x0_si, r_deg, target, du):
        return UNKNOWN, np.array([])  # the solver's plan does not replay: no certificate
    return status, du


def min_steps(
    p: ThrottleParams,
    model: PWAModel,
    x0_si: Array,
    r_deg: float,
    target: Target,
    max_steps: int,
    time_limit_s: float = MILP_TIME_LIMIT_S,
    formulation: str = "hull",
) -> MinTimeResult:
    """Fewest steps N <= max_steps to bring xbar0 = [x0, r] into the target, or None.
    A horizon whose MILP times out ends the search with status "unknown at N"."""
    for n in range(1, max_steps + 1):
        status, du = reachable_within(p, model, x0_si, r_deg, target, n, time_limit_s, formulation)
        if status == FEASIBLE:
            return MinTimeResult(n, du, "optimal")
        if status == UNKNOWN:
            return MinTimeResult(None, np.array([]), f"unknown at {n} steps (time limit)")
    return MinTimeResult(None, np.array([]), f"infeasible up to {max_steps} steps")


def _reach_boxes(
    p: ThrottleParams,
    model: PWAModel,
    x0: Array,
    N: int,
    target: Target,
    r: float,
) -> Reach | None:
    """The reachable boxes and candidate dynamics per step (etcgen.verification.reach_boxes),
    or None if the target is provably out of reach in N steps."""
    lo, hi = _state_box(model, p)
    return reach(p, model, x0, N, list(target.pieces), r, lo, hi)


class _Program:
    """A mixed-integer feasibility program built row by row: named variable blocks with
    bounds, sparse rows lo <= a x <= hi, solved by HiGHS (scipy.optimize.milp)."""

    def __init__(self) -> None:
        self.idx: dict[tuple[Any, ...], int] = {}
        self.lb: list[float] = []
        self.ub: list[float] = []
        self.integer: list[float] = []
        self.rows: list[tuple[dict[int, float], float, float]] = []

    def var(self, key: tuple[Any, ...], lo: Array | float, hi: Array | float, n: int = 1) -> int:
        """A block of n variables lo <= v <= hi; its first index."""
        self.idx[key] = start = len(self.lb)
        self.lb += list(np.broadcast_to(lo, n).astype(float))
        self.ub += list(np.broadcast_to(hi, n).astype(float))
        self.integer += [0.0] * n
        return start

    def binary(self, key: tuple[Any, ...]) -> int:
        v = self.var(key, 0.0, 1.0)
        self.integer[v] = 1.0
        return v

    def add(self, coefs: dict[int, float], lo: float, hi: float) -> None:
        self.rows.append((coefs, lo, hi))

    def _run(self, c: Array, integer: bool, time_limit_s: float) -> Any:
        ri = [q for q, (co, _, _) in enumerate(self.rows) for _ in co]
        ci = [col for co, _, _ in self.rows for col in co]
        vals = [v for co, _, _ in self.rows for v in co.values()]
        C = coo_matrix((vals, (ri, ci)), shape=(len(self.rows), len(self.lb))).tocsr()
        lo_v = np.array([row[1] for row in self.rows])
        hi_v = np.array([row[2] for row in self.rows])
        with stdout_to_stderr():
            return milp(
                c,
                constraints=LinearConstraint(C, lo_v, hi_v),
                integrality=np.array(self.integer) if integer else None,
                bounds=Bounds(np.array(self.lb), np.array(self.ub)),
                options={"time_limit": time_limit_s},
            )

    def _polished(self, x: Array, time_limit_s: float) -> Array:
        """The solution again with its binaries fixed to 0 / 1 exactly (an LP): HiGHS accepts a
        binary within 1e-6 of an integer, and in the hull formulation delta_i = 1 - 1e-6 scales
        f_i (up to ~1e2 in internal units) into an error the plan replay would see."""
        integer = np.array(self.integer) > 0
        lb, ub = np.array(self.lb), np.array(self.ub)
        lb[integer] = ub[integer] = np.round(x[integer])
        fixed = _Program()
        fixed.idx, fixed.rows, fixed.integer = self.idx, self.rows, [0.0] * len(self.lb)
        fixed.lb, fixed.ub = list(lb), list(ub)
        res = fixed._run(np.zeros(len(lb)), False, time_limit_s)
        return np.asarray(res.x) if res.status == 0 and res.x is not None else x

    def solve(self, time_limit_s: float) -> tuple[str, Array]:
        """(FEASIBLE, x), (INFEASIBLE, []) or (UNKNOWN, []) at the time limit."""
        res = self._run(np.zeros(len(self.lb)), True, time_limit_s)
        if res.status == 0 and res.x is not None:
            return FEASIBLE, self._polished(np.asarray(res.x), time_limit_s)
        if res.status == 2:  # HiGHS proved infeasibility
            return INFEASIBLE, np.array([])
        return UNKNOWN, np.array([])  # time limit (1) or another non-final status


def _input_rows(prog: _Program, p: ThrottleParams, xs: int, du: int) -> None:
    """|u| <= u_max with u = u_prev + du; |i_a| <= i_max from eq. (8): |K_ch u - K_v w| <= R_a i."""
    lim, m = p.limits, p.motor
    v_max = p.design.i_a_max_A * m.R_a_ohm
    prog.add({xs + 3: 1.0, du: 1.0}, -lim.u_max_V, lim.u_max_V)
    prog.add({xs + 3: m.K_ch, du: m.K_ch, xs: -m.K_v_V_s_per_rad}, -v_max, v_max)


def _x_blocks(R: Reach, x0: Array) -> _Program:
    """A program with the state blocks x_0 = x0, x_1 .. x_N inside the reach boxes."""
    prog = _Program()
    prog.var(("x", 0), x0, x0, NX)
    for k, st in enumerate(R.steps[1:], start=1):
        prog.var(("x", k), st.lo[:NX], st.hi[:NX], NX)
    prog.var(("x", len(R.steps)), R.final_lo, R.final_hi, NX)
    return prog


def _plan(prog: _Program, sol: Array, N: int) -> Array:
    return np.array([sol[prog.idx[("du", k)]] for k in range(N)])


def _solve_bigm(
    p: ThrottleParams,
    model: PWAModel,
    x0: Array,
    r: float,
    target: Target,
    N: int,
    time_limit_s: float,
) -> tuple[str, Array]:
    """Big-M formulation: per step and candidate dynamics a binary delta and the successor
    part z = delta (A x + B u + f), the cell rows relaxed by M (1 - delta)."""
    R = _reach_boxes(p, model, x0, N, target, r)
    if R is None:
        return INFEASIBLE, np.array([])
    prog = _x_blocks(R, x0)
    for k, st in enumerate(R.steps):
        xs = prog.idx[("x", k)]
        du = prog.var(("du", k), -p.limits.du_max_V, p.limits.du_max_V)
        _input_rows(prog, p, xs, du)
        zlo, zhi = st.lo, st.hi
        parts: list[int] = []
        for i in st.cells:
            d = model.dynamics[i]
            dv = prog.binary(("d", k, i))
            # cell rows with big-M: H [x; u_prev + du] <= h - margin + M (1 - delta)
            row_max = np.where(d.H > 0, d.H * zhi, d.H * zlo).sum(axis=1)
            for q in range(len(d.h)):
                big = max(row_max[q] - d.h[q], 0.0) + BIG_M_PAD
                co = {xs + j: d.H[q, j] for j in range(NX)}
                co[xs + 3] += d.H[q, NX]
                co[du] = d.H[q, NX]
                co[dv] = big
                prog.add(co, -np.inf, d.h[q] - CELL_MARGIN + big)
            # z = delta * (A x + B u + f): |z - (A x + B u + f)| <= M (1 - delta), |z| <= M delta
            y_lo, y_hi = _propagate(model, i, zlo[:NX], zhi[:NX], zlo[NX], zhi[NX])
            zs = prog.var(("z", k, i), -np.inf, np.inf, NX)
            parts.append(zs)
            for j in range(NX):
                big = max(abs(y_lo[j]), abs(y_hi[j])) + BIG_M_PAD
                aff = {xs + c: -d.A[j, c] for c in range(NX)}
                aff[xs + 3] -= d.B[j]
                aff[du] = -d.B[j]
                for sign in (1.0, -1.0):
                    co = {key: sign * v for key, v in aff.items()}
                    co[zs + j] = sign * 1.0
                    co[dv] = big
                    prog.add(co, -np.inf, sign * d.f[j] + big)
                prog.add({zs + j: 1.0, dv: -big}, -np.inf, 0.0)
                prog.add({zs + j: -1.0, dv: -big}, -np.inf, 0.0)
        prog.add({prog.idx[("d", k, i)]: 1.0 for i in st.cells}, 1.0, 1.0)
        xn = prog.idx[("x", k + 1)]
        for j in range(NX):
            prog.add({xn + j: 1.0, **{zs + j: -1.0 for zs in parts}}, 0.0, 0.0)
    # terminal set: [x_N, r] in one of the target pieces
    xN = prog.idx[("x", N)]
    etas = []
    for j in R.pieces:
        A, b = target.pieces[j]
        ev = prog.binary(("eta", j))
        etas.append(ev)
        zlo, zhi = np.append(R.final_lo, r), np.append(R.final_hi, r)
        row_max = np.where(A > 0, A * zhi, A * zlo).sum(axis=1)
        for q in range(len(b)):
            big = max(row_max[q] - b[q], 0.0) + BIG_M_PAD
            co = {xN + c: A[q, c] for c in range(NX)}
            co[ev] = big
            prog.add(co, -np.inf, b[q] - TARGET_MARGIN - A[q, NX] * r + big)
    prog.add({ev: 1.0 for ev in etas}, 1.0, np.inf)
    status, sol = prog.solve(time_limit_s)
    return status, (_plan(prog, sol, N) if status == FEASIBLE else np.array([]))


def _solve_hull(
    p: ThrottleParams,
    model: PWAModel,
    x0: Array,
    r: float,
    target: Target,
    N: int,
    time_limit_s: float,
) -> tuple[str, Array]:
    """Convex-hull (disaggregated) formulation: per step the state and input split into one
    copy per candidate dynamics, x = sum_i x_i, u = sum_i u_i, with H_i [x_i; u_i] <= h_i delta_i
    and the reach box scaled by delta_i; the successor is sum_i A_i x_i + B_i u_i + f_i delta_i
    (eq. 11 on the active one). Its LP relaxation is the convex hull of each step's
    disjunction, far tighter than big-M, which is what lets HiGHS prove infeasibility.
    The terminal union is split the same way."""
    R = _reach_boxes(p, model, x0, N, target, r)
    if R is None:
        return INFEASIBLE, np.array([])
    prog = _hull_program(p, model, x0, r, target, R)
    status, sol = prog.solve(time_limit_s)
    return status, (_plan(prog, sol, N) if status == FEASIBLE else np.array([]))


def _hull_program(
    p: ThrottleParams, model: PWAModel, x0: Array, r: float, target: Target, R: Reach
) -> _Program:
    prog = _x_blocks(R, x0)
    for k, st in enumerate(R.steps):
        xs = prog.idx[("x", k)]
        du = prog.var(("du", k), -p.limits.du_max_V, p.limits.du_max_V)
        _input_rows(prog, p, xs, du)
        split: dict[int, int] = {}
        for i, (zlo, zhi) in st.cells.items():
            d = model.dynamics[i]
            dv = prog.binary(("d", k, i))
            zs = split[i] = prog.var(("xu", k, i), np.minimum(zlo, 0), np.maximum(zhi, 0), NX + 1)
            for q in range(len(d.h)):  # H_i [x_i; u_i] <= (h_i - margin) delta_i
                co = {zs + c: d.H[q, c] for c in range(NX + 1)}
                co[dv] = -(d.h[q] - CELL_MARGIN)
                prog.add(co, -np.inf, 0.0)
            for c in range(NX + 1):  # lo delta_i <= [x_i; u_i] <= hi delta_i
                prog.add({zs + c: 1.0, dv: -zhi[c]}, -np.inf, 0.0)
                prog.add({zs + c: 1.0, dv: -zlo[c]}, 0.0, np.inf)
        prog.add({prog.idx[("d", k, i)]: 1.0 for i in st.cells}, 1.0, 1.0)
        for c in range(NX):  # x = sum_i x_i
            prog.add({xs + c: 1.0, **{zs + c: -1.0 for zs in split.values()}}, 0.0, 0.0)
        # u_prev + du = sum_i u_i
        prog.add({xs + 3: 1.0, du: 1.0, **{zs + NX: -1.0 for zs in split.values()}}, 0.0, 0.0)
        xn = prog.idx[("x", k + 1)]
        for j in range(NX):  # eq. (11): x+ = sum_i A_i x_i + B_i u_i + f_i delta_i
            co = {xn + j: 1.0}
            for i, zs in split.items():
                d = model.dynamics[i]
                for c in range(NX):
                    co[zs + c] = co.get(zs + c, 0.0) - d.A[j, c]
                co[zs + NX] = -d.B[j]
                co[prog.idx[("d", k, i)]] = -d.f[j]
            prog.add(co, 0.0, 0.0)
    _hull_terminal(prog, target, R, r, prog.idx[("x", len(R.steps))])
    return prog


def _hull_terminal(prog: _Program, target: Target, R: Reach, r: float, xN: int) -> None:
    """[x_N, r] in one target piece: x_N = sum_j y_j, A_j [y_j; r eta_j] <= b_j eta_j, the
    final reach box scaled by eta_j; only the pieces that box can meet."""
    lo, hi = R.final_lo, R.final_hi
    parts = []
    for j in R.pieces:
        A, b = target.pieces[j]
        ev = prog.binary(("eta", j))
        ys = prog.var(("y", j), np.minimum(lo, 0), np.maximum(hi, 0), NX)
        parts.append((ev, ys))
        for q in range(len(b)):
            co = {ys + c: A[q, c] for c in range(NX)}
            co[ev] = A[q, NX] * r - (b[q] - TARGET_MARGIN)
            prog.add(co, -np.inf, 0.0)
        for c in range(NX):
            prog.add({ys + c: 1.0, ev: -hi[c]}, -np.inf, 0.0)
            prog.add({ys + c: 1.0, ev: -lo[c]}, 0.0, np.inf)
    prog.add({ev: 1.0 for ev, _ in parts}, 1.0, 1.0)  # an empty row: infeasible
    for c in range(NX):
        prog.add({xN + c: 1.0, **{ys + c: -1.0 for _, ys in parts}}, 0.0, 0.0)
