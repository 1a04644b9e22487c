"""Continuous-time switched-linear throttle model (paper Sec. II-B, eqs. 1-10).

State (SI, plate angle in degrees, everything else motor side):
  with armature dynamics  x = [i_a, omega_m, theta, m_f]
  with eq. (8)            x = [omega_m, theta, m_f]     (i_a = (K_ch u - K_v omega_m) / R_a)
Inputs: u [V] and the load torque m_L [N m].

Each mode is linear: dx/dt = A x + B [u, m_L] + f, valid while every guard g = G [x, u, m_L, 1]
stays <= 0. Modes combine a friction mode (reset-integrator presliding, sliding up, sliding down,
pinned at a mechanical stop) with a segment of the continuous three-piece return spring.

This module does not import the DT model.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np
from numpy.typing import NDArray

from etcgen.config import ThrottleParams

Array = NDArray[np.float64]


class FrictionMode(IntEnum):
    PRESLIDING = 0  # dm_f/dt = K_f omega, friction torque m_f + sigma_1 omega  (eq. 9, 2nd case)
    SLIDING_POS = 1  # omega >= 0, m_f = +M_C, dm_f/dt = 0                       (eq. 9, 1st case)
    SLIDING_NEG = 2  # omega <= 0, m_f = -M_C, dm_f/dt = 0
    STOP_LOW = 3  # plate pinned at theta_min (inelastic stop), friction state frozen
    STOP_HIGH = 4  # plate pinned at theta_max


class Segment(IntEnum):
    BELOW = 0  # theta < theta_LH - half band
    BAND = 1  # inside the limp-home band (steep interpolation, Fig. 3b)
    ABOVE = 2  # theta > theta_LH + half band


@dataclass(frozen=True)
class CTMode:
    """One linear mode: dx/dt = A x + B [u, m_L] + f while G [x, u, m_L, 1] <= 0."""

    friction: FrictionMode
    segment: Segment
    A: Array
    B: Array
    f: Array
    G: Array
    guard_names: tuple[str, ...]

    @property
    def augmented(self) -> Array:
        """Matrix M of dz/dt = M z for z = [x, u, m_L, 1] with the inputs held constant."""
        n = self.A.shape[0]
        M = np.zeros((n + 3, n + 3))
        M[:n, :n] = self.A
        M[:n, n : n + 2] = self.B
        M[:n, n + 2] = self.f
        return M


def spring_line(p: ThrottleParams, seg: Segment) -> tuple[float, float]:
    """Spring torque of one segment as m_S = k theta_deg + m0 [N m], eq. (7)."""
    s = p.spring
    if seg is Segment.BELOW:
        return s.below_slope_Nm_per_deg, -s.below_preload_Nm - s.below_slope_Nm_per_deg * (
            s.theta_LH_deg
        )
    if seg is Segment.ABOVE:
        return s.above_slope_Nm_per_deg, s.above_preload_Nm - s.above_slope_Nm_per_deg * (
            s.theta_LH_deg
        )
    lo, hi = p.lh_low_deg, p.lh_high_deg
    m_lo, m_hi = p.spring_torque(lo), p.spring_torque(hi)
    k = (m_hi - m_lo) / (hi - lo)
    return k, m_lo - k * lo


def segment_of(p: ThrottleParams, theta_deg: float, omega: float = 0.0) -> Segment:
    """Spring segment at theta; exactly on a band edge, the segment the plate moves into."""
    lo, hi = p.lh_low_deg, p.lh_high_deg
    if theta_deg < lo or (theta_deg == lo and omega < 0.0):
        return Segment.BELOW
    if theta_deg > hi or (theta_deg == hi and omega > 0.0):
        return Segment.ABOVE
    return Segment.BAND


class CTModel:
    """The CT switched-linear model of one parameter set; ``armature=False`` applies eq. (8)."""

    def __init__(self, params: ThrottleParams, armature: bool = True) -> None:
        self.p = params
        self.armature = armature
        self.n = 4 if armature else 3
        self.state_names = (
            ("i_a_A", "omega_rad_s", "theta_deg", "m_f_Nm")
            if armature
            else ("omega_rad_s", "theta_deg", "m_f_Nm")
        )
        o = 1 if armature else 0
        self.I_OMEGA, self.I_THETA, self.I_MF = o, o + 1, o + 2
        self.modes: dict[tuple[FrictionMode, Segment], CTMode] = {
            (fm, seg): self._build_mode(fm, seg) for fm in FrictionMode for seg in Segment
        }

    # ---- affine pieces -------------------------------------------------------------------
    def _torque_rows(self, seg: Segment) -> tuple[Array, Array, float]:
        """m_app = K_t i_a - m_S(theta) - m_L as a x + b [u, m_L] + c (eqs. 2, 3, 8)."""
        p, m = self.p, self.p.motor
        k, m0 = spring_line(p, seg)
        a = np.zeros(self.n)
        b = np.array([0.0, -1.0])
        if self.armature:
            a[0] = m.K_t_Nm_per_A
        else:  # eq. (8): i_a = (K_ch u - K_v omega) / R_a
            a[self.I_OMEGA] = -m.K_t_Nm_per_A * m.K_v_V_s_per_rad / m.R_a_ohm
            b[0] = m.K_t_Nm_per_A * m.K_ch / m.R_a_ohm
        a[self.I_THETA] = -k
        return a, b, -m0

    def applied_torque(self, x: Array, u: float, m_L: float) -> float:
        a, b, c = self._torque_rows(segment_of(self.p, float(x[self.I_THETA])))
        return float(a @ x + b @ np.array([u, m_L]) + c)

    def current(self, x: Array, u: float) -> float:
        if self.armature:
            return float(x[0])
        m = self.p.motor
        return (m.K_ch * u - m.K_v_V_s_per_rad * float(x[self.I_OMEGA])) / m.R_a_ohm

    def _build_mode(self, fm: FrictionMode, seg: Segment) -> CTMode:
        p, m, fr = self.p, self.p.motor, self.p.friction
        n, iw, it, imf = self.n, self.I_OMEGA, self.I_THETA, self.I_MF
        A, B, f = np.zeros((n, n)), np.zeros((n, 2)), np.zeros(n)
        if self.armature:  # eq. (1): L_a di/dt = K_ch u - K_v omega - R_a i_a
            A[0, 0] = -m.R_a_ohm / m.L_a_H
            A[0, iw] = -m.K_v_V_s_per_rad / m.L_a_H
            B[0, 0] = m.K_ch / m.L_a_H
        a, b, c = self._torque_rows(seg)
        pinned = fm in (FrictionMode.STOP_LOW, FrictionMode.STOP_HIGH)
        if not pinned:
            # eq. (4): J domega/dt = m_app - friction torque
            A[iw, :] = a / m.J_kg_m2
            B[iw, :] = b / m.J_kg_m2
            f[iw] = c / m.J_kg_m2
            A[it, iw] = p.deg_per_motor_rad  # eq. (5) with 180/pi (theta in degrees)
        if fm is FrictionMode.PRESLIDING:
            A[iw, imf] -= 1.0 / m.J_kg_m2
            A[iw, iw] -= fr.sigma1_Nm_s_per_rad / m.J_kg_m2
            A[imf, iw] = p.K_f  # eq. (9), presliding: dm_f/dt = K_f omega
        elif fm is FrictionMode.SLIDING_POS:
            f[iw] -= fr.M_C_Nm / m.J_kg_m2
        elif fm is FrictionMode.SLIDING_NEG:
            f[iw] += fr.M_C_Nm / m.J_kg_m2
        G, names = self._guards(fm, seg, a, b, c)
        return CTMode(fm, seg, A, B, f, G, names)

    def _guards(
        self, fm: FrictionMode, seg: Segment, a: Array, b: Array, c: float
    ) -> tuple[Array, tuple[str, ...]]:
        """Rows [g_x, g_u, g_L, g_1]: the mode is valid while every row times [x,u,m_L,1] <= 0."""
        p, n = self.p, self.n
        M_C = p.friction.M_C_Nm
        rows: list[Array] = []
        names: list[str] = []

        def row(coef_x: dict[int, float], const: float, name: str, ab: Array | None = None) -> None:
            r = np.zeros(n + 3)
            for i, v in coef_x.items():
                r[i] = v
            if ab is not None:
                r[:n] += ab[:n]
                r[n : n + 2] += ab[n : n + 2]
            r[n + 2] += const
            rows.append(r)
            names.append(name)

        iw, it, imf = self.I_OMEGA, self.I_THETA, self.I_MF
        t = p.travel
        if fm is FrictionMode.PRESLIDING:
            row({imf: 1.0}, -M_C, "m_f reaches +M_C")
            row({imf: -1.0}, -M_C, "m_f reaches -M_C")
        elif fm is FrictionMode.SLIDING_POS:
            row({iw: -1.0}, 0.0, "omega crosses 0 downward")
        elif fm is FrictionMode.SLIDING_NEG:
            row({iw: 1.0}, 0.0, "omega crosses 0 upward")
        m_app = np.concatenate([a, b, [c]])
        if fm is FrictionMode.STOP_HIGH:  # pinned while m_app - m_f >= 0
            e = np.zeros(n + 3)
            e[imf] = 1.0
            row({}, 0.0, "torque pulls off the upper stop", e - m_app)
            return np.array(rows), tuple(names)
        if fm is FrictionMode.STOP_LOW:  # pinned while m_app - m_f <= 0
            e = np.zeros(n + 3)
            e[imf] = 1.0
            row({}, 0.0, "torque pulls off the lower stop", m_app - e)
            return np.array(rows), tuple(names)
        row({it: 1.0}, -t.theta_max_deg, "upper stop reached")
        row({it: -1.0}, t.theta_min_deg, "lower stop reached")
        if seg is not Segment.ABOVE:
            hi = p.lh_low_deg if seg is Segment.BELOW else p.lh_high_deg
            row({it: 1.0}, -hi, "spring segment left upward")
        if seg is not Segment.BELOW:
            lo = p.lh_high_deg if seg is Segment.ABOVE else p.lh_low_deg
            row({it: -1.0}, lo, "spring segment left downward")
        return np.array(rows), tuple(names)

    # ---- mode selection (boundary rules) ----------------------------------------------------
    def select_mode(
        self, x: Array, u: float, m_L: float
    ) -> tuple[tuple[FrictionMode, Segment], Array]:
        """The mode valid at x (and x with friction/stop variables snapped to that mode).

        Rules at the boundaries: a plate at a stop moving into it, or at rest and pushed into it,
        is pinned (inelastic impact, omega := 0); m_f at or beyond +-M_C slides if it moves (or
        rests and the applied torque exceeds M_C), otherwise it is presliding with m_f clipped.
        """
        p = self.p
        x = np.array(x, dtype=float)
        iw, it, imf = self.I_OMEGA, self.I_THETA, self.I_MF
        M_C = p.friction.M_C_Nm
        th = x[it]
        seg = segment_of(p, th, float(x[iw]))
        m_app = self.applied_torque(x, u, m_L)
        t = p.travel
        if th >= t.theta_max_deg and x[iw] >= 0.0:
            x[it], x[iw], x[imf] = t.theta_max_deg, 0.0, min(x[imf], M_C)
            if m_app - x[imf] >= 0.0:
                return (FrictionMode.STOP_HIGH, seg), x
        elif th <= t.theta_min_deg and x[iw] <= 0.0:
            x[it], x[iw], x[imf] = t.theta_min_deg, 0.0, max(x[imf], -M_C)
            if m_app - x[imf] <= 0.0:
                return (FrictionMode.STOP_LOW, seg), x
        w, mf = x[iw], x[imf]
        if mf >= M_C:
            x[imf] = M_C
            if w > 0.0 or (w == 0.0 and m_app > M_C):
                return (FrictionMode.SLIDING_POS, seg), x
        elif mf <= -M_C:
            x[imf] = -M_C
            if w < 0.0 or (w == 0.0 and m_app < -M_C):
                return (FrictionMode.SLIDING_NEG, seg), x
        return (FrictionMode.PRESLIDING, seg), x

    def derivative(self, x: Array, u: float, m_L: float) -> Array:
        """dx/dt in the mode valid at x (used by the fixed-step reference integrator)."""
        key, xs = self.select_mode(x, u, m_L)
        mode = self.modes[key]
        return mode.A @ xs + mode.B @ np.array([u, m_L]) + mode.f

    def rest_state(self, theta_deg: float, u: float = 0.0, m_L: float = 0.0) -> Array:
        """Plate at rest at theta with the friction state holding the applied torque (clipped)."""
        x = np.zeros(self.n)
        x[self.I_THETA] = theta_deg
        if self.armature:
            x[0] = self.p.motor.K_ch * u / self.p.motor.R_a_ohm
        m_app = self.applied_torque(x, u, m_L)
        M_C = self.p.friction.M_C_Nm
        x[self.I_MF] = float(np.clip(m_app, -M_C, M_C))
        return x
