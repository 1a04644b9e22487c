"""CT throttle plant simulator: exact per-mode propagation with located switching events.

Between two samples the input u and the load torque m_L are held (zero-order hold). Inside a mode
the model is linear, so the state is propagated exactly by the matrix exponential of the augmented
system z = [x, u, m_L, 1]. Each step of ``substep`` seconds is checked against the mode's guards;
a guard that becomes positive is located by Brent's method on the exact solution, the state is
snapped onto the boundary and the next mode is selected (``CTModel.select_mode``).

A fixed-step RK4 integrator with mode re-selection at every step (``simulate_fixed_step``) serves
only as the convergence reference in the tests.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import expm
from scipy.optimize import brentq

from etcgen.config import ThrottleParams
from etcgen.model.ct import CTMode, CTModel, FrictionMode, Segment

Array = NDArray[np.float64]

GUARD_TOL = 1e-12  # a guard value above this (SI units of the guard) counts as crossed
EVENT_XTOL = 1e-12  # s, event time resolution
MAX_EVENTS_PER_SAMPLE = 256  # more is a Zeno-like chatter: raise instead of looping
ZENO_STEP = 1e-6  # s, forced progress when a switch would repeat at the same instant


@dataclass
class SampleTrace:
    """What happened inside one held-input interval."""

    max_abs_current_A: float = 0.0
    max_abs_omega_rad_s: float = 0.0
    events: list[tuple[float, str]] = field(default_factory=list)


class ThrottlePlant:
    """The simulated throttle (CT model, eqs. 1-10) with mechanical stops."""

    def __init__(
        self,
        params: ThrottleParams,
        armature: bool = True,
        substep: float = 2.5e-4,
    ) -> None:
        self.p = params
        self.model = CTModel(params, armature=armature)
        self.substep = substep
        self._phi_cache: dict[tuple[FrictionMode, Segment], Array] = {}
        self.x = self.model.rest_state(params.spring.theta_LH_deg)
        self.t = 0.0

    # ---- state access ------------------------------------------------------------------
    @property
    def theta_deg(self) -> float:
        return float(self.x[self.model.I_THETA])

    @property
    def omega_rad_s(self) -> float:
        return float(self.x[self.model.I_OMEGA])

    @property
    def m_f_Nm(self) -> float:
        return float(self.x[self.model.I_MF])

    def current_A(self, u: float) -> float:
        return self.model.current(self.x, u)

    def reset_at_rest(self, theta_deg: float, u: float = 0.0, m_L: float = 0.0) -> None:
        self.x = self.model.rest_state(theta_deg, u, m_L)
        self.t = 0.0

    # ---- propagation -------------------------------------------------------------------
    def _phi(self, key: tuple[FrictionMode, Segment]) -> Array:
        if key not in self._phi_cache:
            self._phi_cache[key] = expm(self.model.modes[key].augmented * self.substep)
        return self._phi_cache[key]

    def step(self, u: float, m_L: float = 0.0, duration: float | None = None) -> SampleTrace:
        """Advance by one held-input interval (default: one sample T)."""
        h = self.p.T if duration is None else duration
        trace = SampleTrace()
        n = self.model.n
        z = np.concatenate([self.x, [u, m_L, 1.0]])
        key, xs = self.model.select_mode(self.x, u, m_L)
        z[:n] = xs
        t = 0.0
        events = 0
        while t < h - EVENT_XTOL:
            mode = self.model.modes[key]
            dt = min(self.substep, h - t)
            phi = self._phi(key) if dt == self.substep else expm(mode.augmented * dt)
            z_next = phi @ z
            g = mode.G @ z_next
            if np.any(g > GUARD_TOL):
                t_ev, j = self._locate(mode.augmented, mode.G, z, dt)
                z = expm(mode.augmented * t_ev) @ z
                t += t_ev
                trace.events.append((self.t + t, mode.guard_names[j]))
                new_key, xs = self.model.select_mode(self._snap(z[:n], mode, j), u, m_L)
                z[:n] = xs
                if t_ev <= EVENT_XTOL and new_key == key:
                    # Zeno-like contact (a plate driven into a stop while its presliding state
                    # pushes it off): creep forward ZENO_STEP ignoring the guard, then re-clamp.
                    dz = min(ZENO_STEP, h - t)
                    z = expm(mode.augmented * dz) @ z
                    t += dz
                    new_key, xs = self.model.select_mode(self._clamp_travel(z[:n]), u, m_L)
                    z[:n] = xs
                key = new_key
                events += 1
                if events > MAX_EVENTS_PER_SAMPLE:
                    raise RuntimeError(f"plant: more than {MAX_EVENTS_PER_SAMPLE} mode switches")
            else:
                z = z_next
                t += dt
            self._record(trace, z[:n], u)
        self.x = z[:n].copy()
        self.t += h
        return trace

    def _locate(self, M: Array, G: Array, z0: Array, dt: float) -> tuple[float, int]:
        """Earliest time in (0, dt] at which a guard crosses zero, and that guard's index."""
        best_t, best_j = dt, -1
        g_end = G @ (expm(M * dt) @ z0)
        g0 = G @ z0
        for j in np.flatnonzero(g_end > GUARD_TOL):
            if g0[j] > 0.0:  # already on/over the boundary at the start: switch now
                return 0.0, int(j)
            row = G[j]
            tj = brentq(
                lambda s, row=row: float(row @ (expm(M * s) @ z0)), 0.0, dt, xtol=EVENT_XTOL
            )
            if tj < best_t:
                best_t, best_j = tj, int(j)
        return best_t, best_j if best_j >= 0 else int(np.argmax(g_end))

    def _snap(self, x: Array, mode: CTMode, j: int) -> Array:
        """Put the state exactly on the boundary of guard j (removes root-finding residue)."""
        m = self.model
        x = x.copy()
        name = mode.guard_names[j]
        M_C = self.p.friction.M_C_Nm
        if name == "m_f reaches +M_C":
            x[m.I_MF] = M_C
        elif name == "m_f reaches -M_C":
            x[m.I_MF] = -M_C
        elif name.startswith("omega crosses 0"):
            x[m.I_OMEGA] = 0.0
        elif name == "upper stop reached":
            x[m.I_THETA] = self.p.travel.theta_max_deg
        elif name == "lower stop reached":
            x[m.I_THETA] = self.p.travel.theta_min_deg
        elif name.startswith("spring segment left"):
            th = x[m.I_THETA]
            lo, hi = self.p.lh_low_deg, self.p.lh_high_deg
            x[m.I_THETA] = lo if abs(th - lo) < abs(th - hi) else hi
        return x

    def _clamp_travel(self, x: Array) -> Array:
        """Keep the plate inside the mechanical stops (inelastic: omega := 0 at a stop)."""
        m, t = self.model, self.p.travel
        x = x.copy()
        if x[m.I_THETA] >= t.theta_max_deg:
            x[m.I_THETA], x[m.I_OMEGA] = t.theta_max_deg, min(x[m.I_OMEGA], 0.0)
        elif x[m.I_THETA] <= t.theta_min_deg:
            x[m.I_THETA], x[m.I_OMEGA] = t.theta_min_deg, max(x[m.I_OMEGA], 0.0)
        return x

    def _record(self, trace: SampleTrace, x: Array, u: float) -> None:
        trace.max_abs_current_A = max(trace.max_abs_current_A, abs(self.model.current(x, u)))
        trace.max_abs_omega_rad_s = max(
            trace.max_abs_omega_rad_s, abs(float(x[self.model.I_OMEGA]))
        )


def simulate_fixed_step(
    params: ThrottleParams,
    x0: Array,
    inputs: Array,
    h: float,
    armature: bool = True,
    m_L: float = 0.0,
) -> Array:
    """Reference: RK4 with step h, mode re-selected at every step; returns the sampled states.

    ``inputs`` holds one voltage per sample T; the result has len(inputs) + 1 rows.
    """
    model = CTModel(params, armature=armature)
    steps = round(params.T / h)
    x = np.array(x0, dtype=float)
    out = [x.copy()]
    for u in inputs:
        for _ in range(steps):
            _, x = model.select_mode(x, float(u), m_L)
            k1 = model.derivative(x, u, m_L)
            k2 = model.derivative(x + 0.5 * h * k1, u, m_L)
            k3 = model.derivative(x + 0.5 * h * k2, u, m_L)
            k4 = model.derivative(x + h * k3, u, m_L)
            x = x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        _, x = model.select_mode(x, float(u), m_L)
        out.append(x.copy())
    return np.array(out)
