"""Augmented tracking system of the paper's Sec. IV-A (eqs. 19-25) and the tracking origin (27).

Coordinates are INTERNAL (those of :class:`etcgen.model.pwa.PWAModel`, m_f scaled by
``design.m_f_scale``):

    xbar = [omega_rad_s, theta_deg, m_f * scale, u_prev_V, r_deg]   (eq. 19, 5-D)
    ubar = du_V = u - u_prev                                         (eq. 20, scalar)

For every PWA dynamics i (x+ = A_i x + B_i u + f_i on {H_i [x; u] <= h_i}) the augmented
dynamics is xbar+ = Abar_i xbar + Bbar_i du + fbar_i (eq. 22a) with u = u_prev + du, r+ = r;
its domain Dbar_i (eq. 22c) is the PWA cell with u substituted, intersected with the state and
input constraints (eq. 24) built from the DESIGN limits of the parameter file. Polytopes over
(xbar, du) live in R^6 with du last, so that eliminating du is ``Polytope.eliminate_last``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from etcgen.config import ThrottleParams
from etcgen.geometry import Polytope
from etcgen.geometry.tolerances import EMPTY_RADIUS_TOL
from etcgen.model.pwa import NX, PWAModel

Array = NDArray[np.float64]

NXB = NX + 1  # augmented state dimension (eq. 19)
I_W, I_TH, I_MF, I_UP, I_R = range(NXB)
XBAR_NAMES = ("omega_rad_s", "theta_deg", "m_f_scaled", "u_prev_V", "r_deg")

#: Augmented cells with a Chebyshev radius at or below this (internal units) are dropped as
#: empty or flat: they hold no ball a law could use and only add LPs downstream.
MIN_AUG_CELL_RADIUS = 1e-6
#: A one-step set H_i (eq. 28/37) thinner than this is treated as empty (internal units).
MIN_PRE_RADIUS = EMPTY_RADIUS_TOL


@dataclass(frozen=True)
class AugmentedDynamics:
    """One augmented dynamics: xbar+ = A xbar + B du + f on the cell D in R^6 (eq. 22)."""

    index: int  # position in AugmentedSystem.dynamics
    model_index: int  # index of the PWA dynamics in PWAModel.dynamics
    name: str
    A: Array  # (5, 5), Abar_i
    B: Array  # (5,), Bbar_i
    f: Array  # (5,), fbar_i
    D: Polytope  # Dbar_i over (xbar, du), normalised

    def successor(self, X: Array, du: Array) -> Array:
        """xbar+ for rows of X (k, 5) and inputs du (k,), eq. (22a)."""
        X2 = np.atleast_2d(X)
        return X2 @ self.A.T + np.outer(np.atleast_1d(du), self.B) + self.f


def _augment_map(A: Array, B: Array, f: Array) -> tuple[Array, Array, Array]:
    """eq. (22a) from eq. (11): u = u_prev + du, r+ = r."""
    Ab = np.zeros((NXB, NXB))
    Ab[:NX, :NX] = A
    Ab[:NX, I_UP] += B  # B u = B u_prev + B du
    Ab[I_R, I_R] = 1.0  # r+ = r
    Bb = np.append(B, 0.0)
    fb = np.append(f, 0.0)
    return Ab, Bb, fb


def _augment_cell(H: Array, h: Array) -> Polytope:
    """The PWA cell {H [x; u] <= h} over (xbar, du): u = u_prev + du, r free (eq. 22c)."""
    Hb = np.zeros((H.shape[0], NXB + 1))
    Hb[:, :NX] = H[:, :NX]
    Hb[:, I_UP] += H[:, NX]
    Hb[:, NXB] = H[:, NX]
    return Polytope(Hb, h)


def constraint_rows(params: ThrottleParams) -> Polytope:
    """State and input constraints C^x xbar + C^u du <= C^c of Sec. IV-A (eq. 24), in R^6.

    theta, r in the travel; |omega| <= design.omega_max; |i_a| <= design.i_a_max with
    i_a = (K_ch u - K_v omega) / R_a (eq. 8); |u| <= u_max; |du| <= du_max; u = u_prev + du.
    """
    t, d, lim, m = params.travel, params.design, params.limits, params.motor
    rows: list[tuple[Array, float]] = []

    def e(*pairs: tuple[int, float]) -> Array:
        v = np.zeros(NXB + 1)
        for k, c in pairs:
            v[k] += c
        return v

    for k in (I_TH, I_R):
        rows += [(e((k, 1.0)), t.theta_max_deg), (e((k, -1.0)), -t.theta_min_deg)]
    rows += [(e((I_W, 1.0)), d.omega_max_rad_s), (e((I_W, -1.0)), d.omega_max_rad_s)]
    i_a = e(
        (I_UP, m.K_ch / m.R_a_ohm), (NXB, m.K_ch / m.R_a_ohm), (I_W, -m.K_v_V_s_per_rad / m.R_a_ohm)
    )
    rows += [(i_a, d.i_a_max_A), (-i_a, d.i_a_max_A)]  # eq. (8)
    u = e((I_UP, 1.0), (NXB, 1.0))
    rows += [(u, lim.u_max_V), (-u, lim.u_max_V)]
    rows += [(e((NXB, 1.0)), lim.du_max_V), (e((NXB, -1.0)), lim.du_max_V)]
    return Polytope(np.array([r for r, _ in rows]), np.array([c for _, c in rows]))


class AugmentedSystem:
    """The augmented PWA tracking system (eqs. 19-25) of one parameter set."""

    def __init__(self, params: ThrottleParams, model: PWAModel | None = None) -> None:
        self.params = params
        self.model = model if model is not None else PWAModel(params)
        self.constraints = constraint_rows(params)  # eq. (24)
        box = self._domain_box()
        self.dynamics = self._build(box)
        self.P = self._feasible_states(box)  # eq. (25)
        self.T0 = self._tracking_origin()  # eq. (27)

    # ---- construction ------------------------------------------------------------------
    def _domain_box(self) -> Polytope:
        """The PWA model's domain box on x (internal) with r free, in R^6."""
        sc = self.model.scale
        lo = np.append(self.model.box_lo_si[:NX] * sc, [-np.inf, -np.inf])
        hi = np.append(self.model.box_hi_si[:NX] * sc, [np.inf, np.inf])
        return Polytope.from_box(lo, hi)

    def _build(self, box: Polytope) -> tuple[AugmentedDynamics, ...]:
        out: list[AugmentedDynamics] = []
        for d in self.model.dynamics:
            D = _augment_cell(d.H, d.h).intersect(self.constraints).intersect(box).normalized()
            if D.is_canonical_empty or D.chebyshev()[1] <= MIN_AUG_CELL_RADIUS:
                continue
            Ab, Bb, fb = _augment_map(d.A, d.B, d.f)
            out.append(AugmentedDynamics(len(out), d.index, d.name, Ab, Bb, fb, D))
        return tuple(out)

    def _feasible_states(self, box: Polytope) -> Polytope:
        """eq. (25): P = {xbar : exists du with the constraints (24)}, by eliminating du."""
        return self.constraints.intersect(box).eliminate_last()

    def _tracking_origin(self) -> Polytope:
        """eq. (27): T0 = {xbar in P : |omega| <= tracking_omega, |r - theta| <= tracking_error}."""
        d = self.params.design
        A = np.zeros((4, NXB))
        A[0, I_W], A[1, I_W] = 1.0, -1.0
        A[2, I_R], A[2, I_TH] = 1.0, -1.0
        A[3, I_R], A[3, I_TH] = -1.0, 1.0
        b = np.array([d.tracking_omega_rad_s] * 2 + [d.tracking_error_deg] * 2)
        return self.P.intersect(Polytope(A, b)).minimal()

    # ---- one-step sets -----------------------------------------------------------------
    def pre(self, i: int, target: Polytope) -> Polytope | None:
        """eq. (28)/(37): H_i = {(xbar, du) in Dbar_i : Abar_i xbar + Bbar_i du + fbar_i in target}.

        ``target`` must be a subset of P, so that the successor satisfies the state
        constraints (eq. 35). Every projection of a one-step set is: Dbar_i lies in the
        constraints (24) and the domain box, whose projection is P. Returns None when H_i
        holds no ball of radius MIN_PRE_RADIUS.
        """
        d = self.dynamics[i]
        M = np.column_stack([d.A, d.B])
        H = d.D.intersect(target.preimage(M, d.f)).normalized()
        if H.is_canonical_empty or H.chebyshev()[1] <= MIN_PRE_RADIUS:
            return None
        return H

    @staticmethod
    def proj(H: Polytope) -> Polytope:
        """eq. (30): R = {xbar : exists du, (xbar, du) in H}, exact Fourier-Motzkin of du."""
        return H.eliminate_last()

    # ---- evaluation --------------------------------------------------------------------
    def to_internal(self, X_si: Array) -> Array:
        """xbar in SI (m_f in N m) -> internal coordinates."""
        return np.atleast_2d(X_si) * np.append(self.model.scale, 1.0)

    def to_si(self, X: Array) -> Array:
        """xbar internal -> SI (m_f in N m)."""
        return np.atleast_2d(X) / np.append(self.model.scale, 1.0)

    def step(self, X: Array, du: Array) -> Array:
        """xbar+ (internal) for rows of X (internal) and du, by ``PWAModel.step_batch``."""
        X2 = np.atleast_2d(np.asarray(X, dtype=float))
        du1 = np.broadcast_to(np.atleast_1d(du), (X2.shape[0],))
        x_si = self.model.to_si(X2[:, :NX])
        xn_si, _ = self.model.step_batch(x_si, x_si[:, I_UP] + du1)
        return np.column_stack([self.model.to_internal(xn_si), X2[:, I_R]])

    def resting_state(
        self, theta_deg: float, r_deg: float | None = None, u_V: float | None = None
    ) -> Array:
        """A resting equilibrium (internal xbar): omega = 0, u_prev = u_V (default: the
        holding voltage against spring and load) and m_f = m_app, the applied torque of
        eqs. (3), (8), so that presliding with du = 0 keeps it at rest."""
        p, m = self.params, self.params.motor
        g = m.K_t_Nm_per_A / m.R_a_ohm
        load = p.spring_torque(theta_deg) + p.load.m_L_Nm
        u = load / (g * m.K_ch) if u_V is None else u_V
        m_app = g * m.K_ch * u - load
        r = theta_deg if r_deg is None else r_deg
        return self.to_internal(np.array([0.0, theta_deg, m_app, u, r]))[0]

    def summary(self) -> dict[str, int]:
        """Counts for reports: PWA dynamics, augmented dynamics kept."""
        return {"pwa_dynamics": len(self.model.dynamics), "augmented_dynamics": len(self.dynamics)}
