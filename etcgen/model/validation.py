"""DT PWA model against the CT plant on seeded open-loop input classes.

Each class generates trajectories of the CT plant (with armature dynamics, exact switching) from a
defined start and a voltage sequence; the DT model is then started from the CT state at every sample
and compared one step and six steps ahead, and in free run from the first sample.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from etcgen.config import ThrottleParams
from etcgen.model.ct import FrictionMode
from etcgen.model.plant import ThrottlePlant
from etcgen.model.pwa import PWAModel

Array = NDArray[np.float64]

SAMPLES = 60  # 300 ms per trajectory
SIX = 6
ONE_STEP_BOUND_DEG = 0.35
SIX_STEP_BOUND_DEG = 0.3
SIX_STEP_TRAVEL_SHARE = 0.15


@dataclass(frozen=True)
class Trajectory:
    """Sampled CT run: DT-coordinate states x_k (k = 0..K) and the held inputs u_k."""

    x: Array  # (K+1, 4): omega, theta, m_f, u_prev in the DT representation
    u: Array  # (K,)


def hold_voltage(p: ThrottleParams, theta_deg: float, m_f: float = 0.0) -> float:
    """u that makes the applied torque equal m_f at rest at theta (eqs. 3 and 8)."""
    return (p.spring_torque(theta_deg) + m_f) * p.volt_per_Nm


def _clip_u(p: ThrottleParams, u: Array) -> Array:
    return np.clip(u, -p.limits.u_max_V, p.limits.u_max_V)


# ---- input classes: (params, rng) -> (start angle, start friction state, inputs) -------------
InputClass = Callable[[ThrottleParams, np.random.Generator], tuple[float, float, Array]]


def _burst(p: ThrottleParams, th: float, mf: float, du: float, n_on: int) -> Array:
    u0 = hold_voltage(p, th, mf)
    u = np.full(SAMPLES, u0)
    u[:n_on] += du
    return _clip_u(p, u)


def steps_from_stiction(p: ThrottleParams, rng: np.random.Generator) -> tuple[float, float, Array]:
    th = float(rng.uniform(22.0, 90.0) if rng.random() < 0.7 else rng.uniform(14.0, 18.5))
    du = float(rng.choice([-1, 1]) * rng.choice([0.2, 0.5, 1.0, 2.0, 3.0]))
    return th, 0.0, _burst(p, th, 0.0, du, int(rng.integers(1, 6)))


def steps_from_presliding(
    p: ThrottleParams, rng: np.random.Generator
) -> tuple[float, float, Array]:
    th = float(rng.uniform(22.0, 90.0))
    mf = float(rng.choice([-1, 1]) * rng.uniform(0.5, 0.95) * p.friction.M_C_Nm)
    du = float(rng.choice([-1, 1]) * rng.choice([0.1, 0.3, 0.8, 1.5, 3.0]))
    return th, mf, _burst(p, th, mf, du, int(rng.integers(1, 6)))


def ramps(p: ThrottleParams, rng: np.random.Generator) -> tuple[float, float, Array]:
    th = float(rng.uniform(25.0, 80.0))
    u0 = hold_voltage(p, th)
    slope = float(rng.choice([-1, 1]) * rng.uniform(0.01, 0.04))  # V per sample
    k = np.arange(SAMPLES)
    n_up = int(rng.integers(10, 25))
    u = u0 + slope * np.minimum(k, n_up) - slope * np.maximum(k - n_up, 0) * 1.5
    return th, 0.0, _clip_u(p, u)


def prbs(p: ThrottleParams, rng: np.random.Generator) -> tuple[float, float, Array]:
    th = float(rng.uniform(35.0, 75.0))
    u0 = hold_voltage(p, th)
    amp = float(rng.uniform(0.3, 1.2))
    levels, k = [], 0
    sign = 1.0
    while k < SAMPLES:
        n = int(rng.integers(2, 7))
        levels += [u0 + sign * amp] * n
        sign, k = -sign, k + n
    return th, 0.0, _clip_u(p, np.array(levels[:SAMPLES]))


def lh_crossings(p: ThrottleParams, rng: np.random.Generator) -> tuple[float, float, Array]:
    lh = p.spring.theta_LH_deg
    up = rng.random() < 0.5
    th = float(lh - rng.uniform(0.3, 1.5) if up else lh + rng.uniform(0.3, 1.5))
    target = lh + (1.0 if up else -1.0) * float(rng.uniform(0.3, 1.5))
    du = (1.0 if up else -1.0) * float(rng.choice([0.6, 1.0, 2.0]))
    u = _burst(p, th, 0.0, du, int(rng.integers(2, 6)))
    u[u == u[-1]] = hold_voltage(p, target)
    return th, 0.0, _clip_u(p, u)


def hard_braking(p: ThrottleParams, rng: np.random.Generator) -> tuple[float, float, Array]:
    up = rng.random() < 0.5
    th = float(rng.uniform(25.0, 45.0) if up else rng.uniform(60.0, 85.0))
    s = 1.0 if up else -1.0
    n_acc = int(rng.integers(2, 5))
    amp, brake = float(rng.uniform(1.0, 2.5)), float(rng.uniform(1.0, 5.0))
    u = np.full(SAMPLES, np.nan)
    u[:n_acc] = s * amp
    u[n_acc] = -s * brake  # one hard braking sample, then the holding voltage
    return th, 0.0, u  # NaNs are filled with the holding voltage of wherever the plate is


INPUT_CLASSES: dict[str, InputClass] = {
    "steps_from_stiction": steps_from_stiction,
    "steps_from_presliding": steps_from_presliding,
    "ramps": ramps,
    "prbs": prbs,
    "lh_crossings": lh_crossings,
    "hard_braking": hard_braking,
}


def dt_state(plant: ThrottlePlant, u: float, u_prev: float) -> Array:
    """The CT plant state in the DT model's representation [omega, theta, m_f, u_prev]
    (sliding: m_f = +-(1 + eps) M_C); u selects the mode at a boundary."""
    (fm, _), x = plant.model.select_mode(plant.x, u, 0.0)
    m = plant.model
    mf = float(x[m.I_MF])
    fr = plant.p.friction
    if fm is FrictionMode.SLIDING_POS:
        mf = (1.0 + fr.epsilon) * fr.M_C_Nm
    elif fm is FrictionMode.SLIDING_NEG:
        mf = -(1.0 + fr.epsilon) * fr.M_C_Nm
    return np.array([x[m.I_OMEGA], x[m.I_THETA], mf, u_prev])


def current_limited(p: ThrottleParams, u: float, omega: float) -> float:
    """u clipped to +-u_max and to the window where the steady armature current (eq. 8) stays
    within +-i_a_max: every controller of this plant respects the current limit, and so do the
    validation inputs (the DT model is used inside it)."""
    m, lim = p.motor, p.limits
    emf = m.K_v_V_s_per_rad * omega
    lo = (-lim.i_a_max_A * m.R_a_ohm + emf) / m.K_ch
    hi = (lim.i_a_max_A * m.R_a_ohm + emf) / m.K_ch
    return float(np.clip(np.clip(u, lo, hi), -lim.u_max_V, lim.u_max_V))


def run_ct(
    p: ThrottleParams, theta0: float, mf0: float, u: Array, inside_only: bool = False
) -> Trajectory | None:
    """CT plant (armature on) from rest at theta0 with friction state mf0 under inputs u.

    With ``inside_only`` the run is abandoned (None) as soon as it leaves the DT domain."""
    plant = ThrottlePlant(p)
    u_hold = hold_voltage(p, theta0, mf0)
    plant.reset_at_rest(theta0, u=u_hold)
    xs, us = [], []
    u_prev = u_hold
    for uk in u:
        uk = hold_voltage(p, plant.theta_deg, 0.0) if np.isnan(uk) else float(uk)
        uk = current_limited(p, uk, plant.omega_rad_s)
        xs.append(dt_state(plant, uk, u_prev))
        us.append(uk)
        plant.step(uk)
        u_prev = uk
        if inside_only and not _inside(p, plant.omega_rad_s, plant.theta_deg):
            return None
    xs.append(dt_state(plant, us[-1], u_prev))
    return Trajectory(np.array(xs), np.array(us))


def _inside(p: ThrottleParams, omega: float, theta: float, margin_deg: float = 0.5) -> bool:
    t = p.travel
    return (
        abs(omega) <= p.limits.omega_max_rad_s
        and t.theta_min_deg + margin_deg <= theta <= t.theta_max_deg - margin_deg
    )


def inside_dt_domain(p: ThrottleParams, tr: Trajectory, margin_deg: float = 0.5) -> bool:
    """The DT model has no stops and |omega| <= omega_max: compare only runs that stay inside."""
    t = p.travel
    return bool(
        np.all(np.abs(tr.x[:, 0]) <= p.limits.omega_max_rad_s)
        and np.all(tr.x[:, 1] >= t.theta_min_deg + margin_deg)
        and np.all(tr.x[:, 1] <= t.theta_max_deg - margin_deg)
    )


@dataclass(frozen=True)
class ClassErrors:
    one_step_max_deg: float
    six_step_max_deg: float
    six_step_worst_excess_deg: float  # max over windows of error - (0.3 + 15 % travel); <= 0 passes
    free_run_max_deg: float
    trajectories: int

    @property
    def passed(self) -> bool:
        """The DT model's acceptance bounds: one-step <= 0.35 deg, six-step <= 0.3 deg + 15 %."""
        return self.one_step_max_deg <= ONE_STEP_BOUND_DEG and self.six_step_worst_excess_deg <= 0


def compare(model: PWAModel, trajs: list[Trajectory]) -> ClassErrors:
    one, six, excess, free = 0.0, 0.0, -np.inf, 0.0
    for tr in trajs:
        K = len(tr.u)
        # one-step: DT started from every CT sample
        xn, _ = model.step_batch(tr.x[:-1], tr.u)
        one = max(one, float(np.max(np.abs(xn[:, 1] - tr.x[1:, 1]))))
        # six-step windows
        X = tr.x[: K - SIX + 1].copy()
        for j in range(SIX):
            X, _ = model.step_batch(X, tr.u[j : K - SIX + 1 + j])
        err = np.abs(X[:, 1] - tr.x[SIX:, 1])
        travel = np.abs(tr.x[SIX:, 1] - tr.x[: K - SIX + 1, 1])
        six = max(six, float(err.max()))
        bound = SIX_STEP_BOUND_DEG + SIX_STEP_TRAVEL_SHARE * travel
        excess = max(excess, float(np.max(err - bound)))
        # free run over the whole trajectory
        x = tr.x[0]
        for k in range(K):
            x = model.step(x, tr.u[k])
            free = max(free, abs(float(x[1] - tr.x[k + 1, 1])))
    return ClassErrors(one, six, excess, free, len(trajs))


def validate(
    p: ThrottleParams, n_per_class: int = 20, seed: int = 1, model: PWAModel | None = None
) -> dict[str, ClassErrors]:
    """Per input class: DT one-step, six-step and free-run angle errors against the CT plant."""
    model = PWAModel(p) if model is None else model
    out = {}
    for i, (name, gen) in enumerate(INPUT_CLASSES.items()):
        rng = np.random.default_rng([seed, i])
        trajs: list[Trajectory] = []
        while len(trajs) < n_per_class:
            tr = run_ct(p, *gen(p, rng), inside_only=True)
            if tr is not None and inside_dt_domain(p, tr):
                trajs.append(tr)
        out[name] = compare(model, trajs)
    return out


def format_validation(res: dict[str, ClassErrors]) -> str:
    lines = [
        "DT vs CT angle errors [deg] (bounds: one-step <= 0.35, six-step <= 0.3 + 15 % of travel)",
        f"  {'class':24s} {'runs':>4s} {'1-step':>7s} {'6-step':>7s} {'excess':>7s} "
        f"{'free 300ms':>10s}  verdict",
    ]
    for name, e in res.items():
        lines.append(
            f"  {name:24s} {e.trajectories:4d} {e.one_step_max_deg:7.3f} {e.six_step_max_deg:7.3f} "
            f"{e.six_step_worst_excess_deg:+7.3f} {e.free_run_max_deg:10.3f}  "
            + ("pass" if e.passed else "FAIL")
        )
    return "\n".join(lines)
