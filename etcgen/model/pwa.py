"""Discrete-time PWA throttle model (paper Sec. III, eqs. 11-16), with the honesty corrections.

x = [omega_m, theta, m_f, u_prev] (eq. 16 plus the previous input), input u, sampling time T.
Every dynamics i is an affine map x+ = A_i x + B_i u + f_i valid on a polyhedron
D_i = {(x, u) : H_i [x; u] <= h_i} of the bounded domain (eq. 11); u_prev+ = u always. u_prev is
the paper's u_{k-1} of the augmented state (eq. 19), so carrying it costs the synthesis nothing;
the model uses it for the armature lag: with ``design.armature_model = "delay"`` the voltage of
the previous sample acts for the first T_a = L_a/R_a of the sample (eq. 1's first-order lag has the
same current-time integral), with "static" it is eq. (8) exactly. Internally m_f is scaled by
``design.m_f_scale`` (the paper scales it "to the order of magnitude of 100"); the public methods
``step``/``step_batch``/``locate`` speak SI.

The friction cells are documented with their families below (``_composite_cells`` is the default,
``_sticking_cells`` the paper's eqs. 12-14 as printed) and in docs/dt-model.md, together with the
spring splits of correction (b) (``PWAModel._spring_splits``).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import expm
from scipy.optimize import linprog

from etcgen.config import ThrottleParams
from etcgen.model.ct import CTModel, FrictionMode, Segment, spring_line

Array = NDArray[np.float64]

NX = 4  # omega_m, theta, m_f, u_prev
STATE_NAMES = ("omega_rad_s", "theta_deg", "m_f_Nm", "u_prev_V")
VIOLATION_CHUNK = 2048  # points per block in violations() (block x rows floats in memory)
MIN_CELL_RADIUS = 1e-7  # Chebyshev radius (internal units) below which a cell is dropped as empty
M_F_BOX_FACTOR = (
    1.5  # the m_f domain is [-1.5 M_C, 1.5 M_C]; every update keeps |m_f+| <= (1+eps) M_C
)


@dataclass(frozen=True)
class Dynamics:
    """One affine dynamics x+ = A x + B u + f on D = {H [x; u] <= h} (internal coordinates)."""

    index: int
    name: str
    friction_cell: str
    segment: Segment
    variant: str  # spring split (correction b): "", ">above", ">below", "~x1", ...
    A: Array
    B: Array
    f: Array
    H: Array
    h: Array


@dataclass(frozen=True)
class Affine:
    """x+ = A x + B u + f in SI coordinates."""

    A: Array
    B: Array
    f: Array

    def row(self, i: int) -> tuple[Array, float]:
        """Row i of the map as coefficients on [x; u] and a constant."""
        return np.append(self.A[i], self.B[i]), float(self.f[i])

    def then(self, other: Affine) -> Affine:
        """The composition other(self(x, u), u): first this map, then ``other``."""
        return Affine(other.A @ self.A, other.A @ self.B + other.B, other.A @ self.f + other.f)

    def setting(self, i: int, value: float) -> Affine:
        """This map followed by x_i := value."""
        A, B, f = self.A.copy(), self.B.copy(), self.f.copy()
        A[i], B[i], f[i] = 0.0, 0.0, value
        return Affine(A, B, f)

    def remembering_input(self) -> Affine:
        """This map with u_prev+ := u (the last row of every sample update)."""
        A, B, f = self.A.copy(), self.B.copy(), self.f.copy()
        A[3], B[3], f[3] = 0.0, 1.0, 0.0
        return Affine(A, B, f)

    @staticmethod
    def identity() -> Affine:
        return Affine(np.eye(NX), np.zeros(NX), np.zeros(NX))

    @staticmethod
    def embed(m: Affine, input_index: int | None) -> Affine:
        """A 3-state ZOH on [omega, theta, m_f] acting in the 4-state space (u_prev unchanged);
        its input is the state u_prev (``input_index=3``) or the sample's input u (None)."""
        A, B, f = np.eye(NX), np.zeros(NX), np.zeros(NX)
        A[:3, :3], f[:3] = m.A, m.f
        if input_index is None:
            B[:3] = m.B
        else:
            A[:3, input_index] += m.B
        return Affine(A, B, f)


SpringLine = tuple[float, float]  # spring torque m_S = k theta_deg + m0 [N m] over one sample
Row = tuple[Array, float]  # coefficients on [omega, theta, m_f, u_prev, u] (SI), rhs: row.z <= rhs


@dataclass(frozen=True)
class CellSpec:
    """A friction cell of one spring segment: its conditions and its affine update (SI)."""

    name: str
    rows: list[Row]
    map: Affine


def _ge(row: Row, value: float) -> Row:
    """The condition a . z + c >= value as a row of H z <= h."""
    a, c = row
    return (-a, c - value)


def _le(row: Row, value: float) -> Row:
    """The condition a . z + c <= value as a row of H z <= h."""
    a, c = row
    return (a, value - c)


def zoh(A_c: Array, b_c: Array, f_c: Array, T: float) -> Affine:
    """Exact ZOH of dx/dt = A_c x + b_c u + f_c over T (augmented matrix exponential). The
    model's cells share few distinct CT modes and sub-intervals, so the exponentials are kept
    (the same inputs give the same bytes)."""
    A_c, b_c, f_c = (np.ascontiguousarray(a, dtype=np.float64) for a in (A_c, b_c, f_c))
    key = (A_c.shape[0], A_c.tobytes(), b_c.tobytes(), f_c.tobytes(), float(T))
    m = _zoh_cached(key)
    return Affine(m.A.copy(), m.B.copy(), m.f.copy())


@functools.lru_cache(maxsize=4096)
def _zoh_cached(key: tuple[int, bytes, bytes, bytes, float]) -> Affine:
    n, a, b, f, T = key
    A_c = np.frombuffer(a).reshape(n, n)
    b_c, f_c = np.frombuffer(b), np.frombuffer(f)
    M = np.zeros((n + 2, n + 2))
    M[:n, :n], M[:n, n], M[:n, n + 1] = A_c, b_c, f_c
    E = expm(M * T)
    return Affine(E[:n, :n], E[:n, n], E[:n, n + 1])


class PWAModel:
    """The DT PWA model of one parameter set (eq. 11), built from the CT modes with eq. (8)."""

    def __init__(self, params: ThrottleParams) -> None:
        self.p = params
        self.ct = CTModel(params, armature=False)
        self.scale = np.array([1.0, 1.0, params.design.m_f_scale, 1.0])  # internal = SI * scale
        M_C = params.friction.M_C_Nm
        self.box_lo_si = np.array(
            [
                -params.limits.omega_max_rad_s,
                params.travel.theta_min_deg,
                -M_F_BOX_FACTOR * M_C,
                -params.limits.u_max_V,
                -params.limits.u_max_V,
            ]
        )
        self.box_hi_si = -self.box_lo_si
        self.box_hi_si[1] = params.travel.theta_max_deg
        self.dynamics = self._build()
        self._H = np.vstack([d.H for d in self.dynamics])  # all cells' rows, contiguous per cell
        self._h = np.concatenate([d.h for d in self.dynamics])
        self._starts = np.cumsum([0] + [len(d.h) for d in self.dynamics[:-1]])

    # ---- affine maps (SI) --------------------------------------------------------------
    def _ct_affine(self, fm: FrictionMode, line: SpringLine) -> tuple[Array, Array, Array]:
        """CT mode matrices (eq. 8 applied) with the spring torque k theta + m0 of ``line``."""
        mode = self.ct.modes[(fm, Segment.BELOW)]
        k_b, m0_b = spring_line(self.p, Segment.BELOW)
        J = self.p.motor.J_kg_m2
        A, f = mode.A.copy(), mode.f + mode.B[:, 1] * self.p.load.m_L_Nm  # nominal load folded in
        if fm not in (FrictionMode.STOP_LOW, FrictionMode.STOP_HIGH):
            A[0, 1] += (k_b - line[0]) / J
            f[0] += (m0_b - line[1]) / J
        return A, mode.B[:, 0], f

    def applied_torque_row(self, line: SpringLine) -> tuple[Array, float]:
        """m_app (eqs. 3, 8) on [omega, theta, m_f, u_prev, u] plus a constant [N m], steady i_a."""
        m = self.p.motor
        g = m.K_t_Nm_per_A / m.R_a_ohm
        a = np.array([-g * m.K_v_V_s_per_rad, -line[0], 0.0, 0.0, g * m.K_ch])
        return a, -line[1] - self.p.load.m_L_Nm

    @property
    def input_delay(self) -> float:
        """Seconds at the start of a sample during which u_prev still acts (armature lag)."""
        return self.p.T_a if self.p.design.armature_model == "delay" else 0.0

    def _piece(self, fm: FrictionMode, line: SpringLine, t0: float, t1: float) -> Affine:
        """Exact ZOH of one CT mode over [t0, t1] of the sample; u_prev acts until input_delay."""
        A_c, b_c, f_c = self._ct_affine(fm, line)
        d = self.input_delay
        out = Affine.identity()
        if t0 < d:  # still the previous voltage (armature lag)
            m = zoh(A_c, b_c, f_c, min(t1, d) - t0)
            out = out.then(Affine.embed(m, input_index=3))
        if t1 > max(t0, d):
            m = zoh(A_c, b_c, f_c, t1 - max(t0, d))
            out = out.then(Affine.embed(m, input_index=None))
        return out

    def presliding(self, line: SpringLine, t0: float, t1: float) -> Affine:
        """ZOH of the CT presliding mode over [t0, t1] (eq. 9, second case; exact inside it)."""
        return self._piece(FrictionMode.PRESLIDING, line, t0, t1)

    def sliding(self, line: SpringLine, sign: float, t0: float, t1: float) -> Affine:
        """ZOH of the CT sliding mode in direction ``sign`` over [t0, t1]."""
        fm = FrictionMode.SLIDING_POS if sign > 0 else FrictionMode.SLIDING_NEG
        return self._piece(fm, line, t0, t1)

    def cells(self, line: SpringLine) -> list[CellSpec]:
        """The friction cells for one spring line (conditions and maps in SI)."""
        if self.p.design.stop_model == "sticking":
            return _sticking_cells(self, line)
        return _composite_cells(self, line)

    def _segment_conditions(self, seg: Segment) -> list[tuple[Array, float]]:
        e_th = np.array([0.0, 1.0, 0.0, 0.0, 0.0])
        lo, hi = self.p.lh_low_deg, self.p.lh_high_deg
        if seg is Segment.BELOW:
            return [(e_th, lo)]
        if seg is Segment.ABOVE:
            return [(-e_th, -hi)]
        return [(-e_th, -lo), (e_th, hi)]

    def _box_conditions(self) -> list[tuple[Array, float]]:
        rows = []
        for j in range(NX + 1):
            e = np.zeros(NX + 1)
            e[j] = 1.0
            rows += [(e, self.box_hi_si[j]), (-e, -self.box_lo_si[j])]
        return rows

    # ---- construction --------------------------------------------------------------------
    def _build(self) -> tuple[Dynamics, ...]:
        out: list[Dynamics] = []
        for seg in Segment:
            for variant, extra, line in self._spring_splits(seg):
                for cell in self.cells(line):
                    rows = self._box_conditions() + self._segment_conditions(seg)
                    d = self._make(len(out), cell, seg, variant, rows + extra + cell.rows)
                    if d is not None:
                        out.append(d)
        return tuple(out)

    def _reach(self, line: SpringLine, fric: float, t: float) -> Row:
        """theta after t if the plate slides with friction torque ``fric`` (constant accel)."""
        p = self.p
        c, J = p.deg_per_motor_rad, p.motor.J_kg_m2
        a, k = self.applied_torque_row(line)
        row = np.array([c * t, 1.0, 0.0, 0.0, 0.0]) + c * t * t / 2.0 * a / J
        return row, c * t * t / 2.0 * (k - fric) / J

    def _spring_splits(self, seg: Segment) -> list[tuple[str, list[Row], SpringLine]]:
        """Correction (b): which spring a sample starting in ``seg`` is modelled with.

        The spring's LH band (0.1 deg) holds a torque step of about 2 x preload. A sample that
        crosses it cannot be one affine map of a single segment, so the start region is split by
        the travel the plate makes sliding against full friction (theta_up / theta_dn: constant
        acceleration with the start segment's applied torque, affine in (x, u)):
          band start: stays (band ZOH, exact while inside) / leaves up / leaves down: the
              dynamics of the segment it leaves into (the band's steep spring extrapolated over
              the sample would bounce the plate back);
          below/above start: no crossing (own segment) / crossing theta_LH in sub-interval j of
              n: the spring torque frozen over the sample at the time-weighted mean of the two
              sides, (tau_j m_S(start side) + (T - tau_j) m_S(far side)) / T.
        """
        p, T, n = self.p, self.p.T, self.p.design.switch_subdivisions
        M = p.friction.M_C_Nm
        lo, hi, lh = p.lh_low_deg, p.lh_high_deg, p.spring.theta_LH_deg
        below, band, above = (spring_line(p, sg) for sg in Segment)
        if seg is Segment.BAND:
            up, dn = self._reach(above, M, T), self._reach(below, -M, T)
            return [
                ("", [_le(up, hi), _ge(dn, lo)], band),
                (">above", [_ge(up, hi)], above),
                (">below", [_le(dn, lo)], below),
            ]
        s = 1.0 if seg is Segment.BELOW else -1.0  # direction of a crossing
        own, far = (below, above) if s > 0 else (above, below)
        m_own, m_far = own[0] * lh + own[1], far[0] * lh + far[1]

        def before(t: float) -> Row:  # still on the own side at t: s (theta_pred(t) - lh) <= 0
            row, c = self._reach(own, s * M, t)
            return (s * row, s * (lh - c))

        ts = [i * T / n for i in range(1, n + 1)]
        out = [("", [before(t) for t in ts], own)]
        for j in range(n):
            tau = (j + 0.5) * T / n
            crossed = before(ts[j])
            rows = [before(t) for t in ts[:j]] + [(-crossed[0], -crossed[1])]
            m_eff = (tau * m_own + (T - tau) * m_far) / T
            out.append((f"~x{j + 1}", rows, (0.0, m_eff)))
        return out

    def spring_split_rows(self, seg: Segment) -> list[tuple[str, Array, Array]]:
        """The spring splits of a segment as (variant, H, h) in internal coordinates: the
        conditions {H [x; u] <= h} that select each variant (they partition the segment)."""
        S = np.append(self.scale, 1.0)
        out = []
        for variant, rows, _ in self._spring_splits(seg):
            H = np.array([r for r, _ in rows]).reshape(-1, NX + 1) / S
            out.append((variant, H, np.array([c for _, c in rows], dtype=float)))
        return out

    def _make(
        self, index: int, cell: CellSpec, seg: Segment, variant: str, rows: list[Row]
    ) -> Dynamics | None:
        S = np.append(self.scale, 1.0)  # [x; u] internal = S * [x; u] SI
        H = np.array([r for r, _ in rows]) / S  # row . z_si = (row / S) . z_int
        h = np.array([c for _, c in rows])
        nrm = np.linalg.norm(H, axis=1)
        H, h = H / nrm[:, None], h / nrm
        if _chebyshev_radius(H, h) <= MIN_CELL_RADIUS:
            return None
        sc, m = self.scale, cell.map.remembering_input()
        A = (sc[:, None] * m.A) / sc[None, :]
        B, f = sc * m.B, sc * m.f
        name = f"{cell.name}/{seg.name.lower()}{variant}"
        return Dynamics(index, name, cell.name, seg, variant, A, B, f, H, h)

    # ---- evaluation ----------------------------------------------------------------------
    def to_internal(self, X: Array) -> Array:
        return np.asarray(X, dtype=float) * self.scale

    def to_si(self, X: Array) -> Array:
        return np.asarray(X, dtype=float) / self.scale

    def violations(self, X_si: Array, U: Array) -> Array:
        """max_row (H_i z - h_i) for every point (rows) and dynamics (columns), internal units."""
        Z = np.column_stack([self.to_internal(np.atleast_2d(X_si)), np.atleast_1d(U)])
        out = np.empty((Z.shape[0], len(self.dynamics)))
        for k in range(0, Z.shape[0], VIOLATION_CHUNK):
            V = Z[k : k + VIOLATION_CHUNK] @ self._H.T - self._h
            out[k : k + VIOLATION_CHUNK] = np.maximum.reduceat(V, self._starts, axis=1)
        return out

    def locate(self, X_si: Array, U: Array, tol: float = 1e-9) -> Array:
        """Index of the dynamics active at each (x, u); ties go to the lowest index; -1 outside.

        Points outside the domain box are clipped to it first (the box only bounds the model).
        """
        X = np.clip(np.atleast_2d(X_si), self.box_lo_si[:NX], self.box_hi_si[:NX])
        U = np.clip(np.atleast_1d(U), self.box_lo_si[NX], self.box_hi_si[NX])
        inside = self.violations(X, U) <= tol
        idx = np.argmax(inside, axis=1)
        return np.where(inside.any(axis=1), idx, -1)

    def step_batch(self, X_si: Array, U: Array) -> tuple[Array, Array]:
        """x+ for many (x, u) at once (SI); also returns the active dynamics indices."""
        X = np.atleast_2d(np.asarray(X_si, dtype=float))
        U = np.broadcast_to(np.atleast_1d(np.asarray(U, dtype=float)), (X.shape[0],))
        idx = self.locate(X, U)
        if np.any(idx < 0):
            raise ValueError("step_batch: a point lies outside every dynamics' cell")
        Xi = self.to_internal(X)
        out = np.empty_like(Xi)
        for i in np.unique(idx):
            sel = idx == i
            d = self.dynamics[i]
            out[sel] = Xi[sel] @ d.A.T + np.outer(U[sel], d.B) + d.f
        return self.to_si(out), idx

    def step(self, x_si: Array, u: float) -> Array:
        """x+ for one (x, u) (SI)."""
        xn, _ = self.step_batch(np.asarray(x_si, dtype=float)[None, :], np.array([u]))
        return xn[0]

    def distinct_maps(self) -> int:
        """How many different affine maps the dynamics use (cells may share a map)."""
        keys = {
            np.round(np.concatenate([d.A.ravel(), d.B, d.f]), 12).tobytes() for d in self.dynamics
        }
        return len(keys)


def _chebyshev_radius(H: Array, h: Array) -> float:
    """Radius of the largest ball in {H z <= h} (rows normalised), capped at 1e3."""
    n = H.shape[1]
    c = np.zeros(n + 1)
    c[-1] = -1.0
    A_ub = np.column_stack([H, np.ones(len(h))])
    res = linprog(c, A_ub=A_ub, b_ub=h, bounds=[(None, None)] * n + [(0, 1e3)], method="highs")
    return float(res.x[-1]) if res.status == 0 else -1.0


# ---- friction cell families ------------------------------------------------------------------
I_W, I_TH, I_MF = 0, 1, 2
E_MF = np.array([0.0, 0.0, 1.0, 0.0, 0.0])


def _composite_cells(model: PWAModel, seg: SpringLine) -> list[CellSpec]:
    """Friction cells with every switch located to one of n sub-intervals of the sample.

    With t_i = i T / n and tau_j = (j + 1/2) T / n (the middle of sub-interval j):
      PS        |m_f| <= M and the presliding ZOH keeps |m_f(t_i)| <= M for i = 1..n: PS_T.
      BRK(s)j   presliding first reaches s m_f(t_{j+1}) >= M: breakaway at tau_j, then sliding:
                m_f+ := s (1 + eps) M  o  SL(s)_{T - tau_j}  o  m_f := s M  o  PS_{tau_j}.
      SL(s)     s m_f >= M and the sliding ZOH keeps s omega(t_i) >= 0: m_f+ := s(1+eps)M o SL_T.
      STK(s)j   sliding first predicts s omega(t_{j+1}) <= 0 (zero crossing, Sec. III-A): the plate
                stops at tau_j with the bonds strained at s M (the sticking update), then the
                presliding ZOH relaxes them: C_j = PS_{T - tau_j} o (omega := 0, m_f := s M) o
                SL(s)_{tau_j}; kept where C_j leaves |m_f+| <= M: friction holds the plate
                (correction a: it cannot when |m_app| > M, the presliding part then releases it).
      REV(s)j   the same crossing where C_j drives m_f+ past -s M: the plate reverses into sliding
                the other way, m_f+ := -s (1 + eps) M.
      RSL(s)j   the same crossing where C_j drives m_f+ past s M: it slides on in direction s
                (only from states that moved against their friction state), m_f+ := s (1+eps) M.
    """
    p, T, n = model.p, model.p.T, model.p.design.switch_subdivisions
    M, eps = p.friction.M_C_Nm, p.friction.epsilon
    ps_T = model.presliding(seg, 0.0, T)
    ps_t = [model.presliding(seg, 0.0, i * T / n) for i in range(1, n + 1)]
    cells = [
        CellSpec(
            "PS",
            [(E_MF, M), (-E_MF, M)]
            + [_le(m.row(I_MF), M) for m in ps_t]
            + [_ge(m.row(I_MF), -M) for m in ps_t],
            ps_T,
        )
    ]
    for s in (1.0, -1.0):
        sg = "+" if s > 0 else "-"
        for j in range(n):
            tau = (j + 0.5) * T / n
            earlier = [_le(m.row(I_MF), M) for m in ps_t[:j]]
            earlier += [_ge(m.row(I_MF), -M) for m in ps_t[:j]]
            a, c = ps_t[j].row(I_MF)
            reach = (-s * a, s * c - M)  # s m_f(t_{j+1}) >= M
            brk = (
                model.presliding(seg, 0.0, tau)
                .setting(I_MF, s * M)
                .then(model.sliding(seg, s, tau, T))
                .setting(I_MF, s * (1 + eps) * M)
            )
            w_a, w_c = brk.row(I_W)
            rows = [(E_MF, M), (-E_MF, M), *earlier, reach]
            cells.append(CellSpec(f"BRK{sg}{j + 1}", [*rows, (-s * w_a, s * w_c)], brk))
            # broke away and stopped again within the sample (s omega+ < 0 after the breakaway):
            # presliding over the sample, the bonds left strained at s M at the stop
            # (s (1 - eps) M: just inside presliding, never on the PS/SL boundary, where the
            # closed cells tie and the synthesis could plan with the other side's dynamics)
            stuck = ps_T.setting(I_MF, s * (1 - eps) * M)
            cells.append(CellSpec(f"BST{sg}{j + 1}", [*rows, (s * w_a, -s * w_c)], stuck))
    for s in (1.0, -1.0):
        sg = "+" if s > 0 else "-"
        region = [(-s * E_MF, -M)]  # s m_f >= M
        sl_t = [model.sliding(seg, s, 0.0, i * T / n) for i in range(1, n + 1)]

        def moving(m: Affine, s: float = s) -> Row:
            a, c = m.row(I_W)
            return (-s * a, s * c)  # s omega(t) >= 0

        cells.append(
            CellSpec(
                f"SL{sg}",
                region + [moving(m) for m in sl_t],
                model.sliding(seg, s, 0.0, T).setting(I_MF, s * (1 + eps) * M),
            )
        )
        for j in range(n):
            tau = (j + 0.5) * T / n
            a, c = sl_t[j].row(I_W)
            crossing = region + [moving(m) for m in sl_t[:j]] + [(s * a, -s * c)]
            stop = (
                model.sliding(seg, s, 0.0, tau)
                .setting(I_W, 0.0)
                .setting(I_MF, s * M)
                .then(model.presliding(seg, tau, T))
            )
            mf = stop.row(I_MF)
            held = [_le(mf, M), _ge(mf, -M)]
            cells.append(CellSpec(f"STK{sg}{j + 1}", crossing + held, stop))
            back = _ge(mf, M) if s < 0 else _le(mf, -M)
            cells.append(
                CellSpec(
                    f"REV{sg}{j + 1}", [*crossing, back], stop.setting(I_MF, -s * (1 + eps) * M)
                )
            )
            on = _ge(mf, M) if s > 0 else _le(mf, -M)
            cells.append(
                CellSpec(f"RSL{sg}{j + 1}", [*crossing, on], stop.setting(I_MF, s * (1 + eps) * M))
            )
    return cells


def _sticking_cells(model: PWAModel, seg: SpringLine) -> list[CellSpec]:
    """The paper's cells (Sec. III-A, eqs. 12-14 as printed) with correction (a).

    PS, BRK(s)   presliding ZOH while |m_f+| <= M, else the sliding ZOH from the start.
    SL(s)        sliding ZOH where the one-step prediction has no omega zero crossing.
    STK(s)       zero crossing and |m_app| <= M: eq. (12) omega+ = K_m m_app, eq. (13)
                 theta+ = theta + 180 K_1 J omega_m0 omega / (pi M_C), eq. (14) m_f+ = m_app.
    REV(s)       zero crossing and s m_app <= -M (friction cannot hold): the sliding ZOH of the
                 old direction continues through the reversal, m_f+ := s M.
    BACK(s)      zero crossing and s m_app >= M (moved against its friction state): as REV.
    """
    p, T = model.p, model.p.T
    fr = p.friction
    M, eps = fr.M_C_Nm, fr.epsilon
    ps = model.presliding(seg, 0.0, T)
    a, c = ps.row(I_MF)
    box = [(E_MF, M), (-E_MF, M)]
    cells = [
        CellSpec("PS", [*box, (a, M - c), (-a, M + c)], ps),
        CellSpec(
            "BRK+",
            [*box, (-a, c - M)],
            model.sliding(seg, 1.0, 0.0, T).setting(I_MF, (1 + eps) * M),
        ),
        CellSpec(
            "BRK-",
            [*box, (a, -M - c)],
            model.sliding(seg, -1.0, 0.0, T).setting(I_MF, -(1 + eps) * M),
        ),
    ]
    m_a, m_c = model.applied_torque_row(seg)
    c13 = p.deg_per_motor_rad * p.motor.J_kg_m2 * fr.omega_m0_rad_s / M  # eq. (13)
    A = np.zeros((NX, NX))
    A[0] = fr.K_m * m_a[:NX]  # eq. (12)
    A[1, 0], A[1, 1] = c13, 1.0  # eq. (13)
    A[2] = m_a[:NX]  # eq. (14)
    B = np.array([fr.K_m * m_a[NX], 0.0, m_a[NX], 1.0])
    stick = Affine(A, B, np.array([fr.K_m * m_c, 0.0, m_c, 0.0]))
    inside = (1 - eps) * M  # bonds strained just inside presliding (off the PS/SL boundary)
    for s in (1.0, -1.0):
        sg = "+" if s > 0 else "-"
        region = [(-s * E_MF, -M)]
        sl = model.sliding(seg, s, 0.0, T)
        wa, wc = sl.row(I_W)
        cross = [*region, (s * wa, -s * wc)]
        cells += [
            CellSpec(f"SL{sg}", [*region, (-s * wa, s * wc)], sl.setting(I_MF, s * (1 + eps) * M)),
            CellSpec(f"STK{sg}", [*cross, (m_a, M - m_c), (-m_a, M + m_c)], stick),
            CellSpec(f"REV{sg}", [*cross, (s * m_a, -M - s * m_c)], sl.setting(I_MF, s * inside)),
            CellSpec(f"BACK{sg}", [*cross, (-s * m_a, -M + s * m_c)], sl.setting(I_MF, s * inside)),
        ]
    return cells
