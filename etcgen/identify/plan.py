"""The open-loop excitation plan: a voltage record that excites every fitted parameter safely.

The plan is a piecewise-linear voltage built from the BASE file's nominal torques (breakaway
voltage (preload + M_C) R_a / (K_t K_ch), eqs. 2, 7, 8 at rest), wide enough to cover the
robustness spread of a real throttle:

1. slow ramps up above limp-home (breakaway, Coulomb friction plus spring preload and slope),
   with two short reversals inside the friction band (presliding displacement and damping);
2. slow ramps back down through the friction band (spring minus friction: M_C and the spring
   separated) to rest at limp-home;
3. the same below limp-home with negative voltages, each crossing the LH band (theta_LH);
4. voltage steps of both signs from rest at limp-home, short enough to stop well inside the
   travel (inertia J and torque constant K_t = K_v through the back-EMF);
5. small steps and reversals at rest (presliding).

Safety on a real throttle: no voltage exceeds u_safe = i_max (R_a RA_LOW) / K_ch, so the
stall current stays within the current limit even at the lowest resistance of the spread; the
slow ramps reach a mechanical stop (if at all) at quasi-static speed and at such a voltage.
``check_plan`` verifies current, speed and stop-arrival speed by simulation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from etcgen.config import ThrottleParams

Array = NDArray[np.float64]

#: Lowest armature resistance of the robustness spread (cold copper), as a factor on BASE's:
#: the plan's largest voltage drives at most the current limit into a stalled motor there.
RA_LOW = 0.85
#: Share of that stall-safe voltage the plan uses at most (headroom for the chopper gain).
U_SHARE = 0.97
#: Speed bound the plan keeps [rad/s, motor side] (the throttle's omega limit).
OMEGA_BOUND = 150.0
#: Speed at which a mechanical stop counts as reached slowly [rad/s, motor side]: a third of the
#: speed limit, what a quasi-static ramp reaches on the softest spring of the spread.
SLOW_STOP_RAD_S = 50.0
#: Voltage ramp rate of the slow ramps [V/s]: quasi-static, the plate sliding at about a
#: quarter of a typical spring-slope's equilibrium speed per volt (~20 rad/s at 480 deg/V).
RAMP_V_PER_S = 0.12
#: Longest plan [s].
MAX_PLAN_S = 30.0


@dataclass(frozen=True)
class Plan:
    """A sampled open-loop voltage record and the bounds it was designed for."""

    t_s: Array
    u_volt: Array
    u_safe_V: float
    i_max_A: float
    omega_max_rad_s: float
    knots: list[tuple[float, float, str]]  # (time, voltage, what the segment excites)

    def to_csv(self) -> str:
        lines = ["t_s,u_volt"]
        lines += [f"{t:.6f},{u:.6f}" for t, u in zip(self.t_s, self.u_volt, strict=True)]
        return "\n".join(lines) + "\n"


def stall_safe_voltage(p: ThrottleParams) -> float:
    """Largest |u| whose stall current K_ch u / (R_a RA_LOW) is within limits.i_a_max_A."""
    m = p.motor
    return U_SHARE * p.limits.i_a_max_A * RA_LOW * m.R_a_ohm / m.K_ch


def build_plan(p: ThrottleParams, sample_s: float = 1e-3) -> Plan:
    """The excitation plan for a throttle near BASE ``p`` sampled every ``sample_s`` seconds."""
    s, fr = p.spring, p.friction
    vpn = p.volt_per_Nm
    u_safe = min(stall_safe_voltage(p), p.limits.u_max_V)
    brk_up = (s.above_preload_Nm + fr.M_C_Nm) * vpn  # breakaway above LH at rest
    brk_dn = (s.below_preload_Nm + fr.M_C_Nm) * vpn
    band = 2.0 * fr.M_C_Nm * vpn  # width of the friction band in volts
    r = RAMP_V_PER_S
    knots: list[tuple[float, float, str]] = [(0.0, 0.0, "rest at limp-home")]

    def go(u: float, dt: float, what: str) -> None:
        knots.append((knots[-1][0] + dt, u, what))

    def ramp(u: float, what: str, rate: float = r) -> None:
        go(u, abs(u - knots[-1][1]) / rate, what)

    def hold(dt: float, what: str) -> None:
        go(knots[-1][1], dt, what)

    hold(0.2, "rest at limp-home")
    # 1. up above LH: fast below the lowest breakaway of the spread, then slow, with reversals
    ramp(0.7 * brk_up, "presliding at limp-home", rate=2.0)
    for level in (1.02, 1.12):
        ramp(min(level * brk_up, u_safe), "breakaway and sliding up (M_C + spring above)")
        ramp(knots[-1][1] - 0.3 * band, "reversal into presliding", rate=1.0)
        hold(0.15, "presliding")
        ramp(knots[-1][1] + 0.3 * band, "presliding back", rate=1.0)
    ramp(min(1.3 * brk_up, u_safe), "sliding up to the upper stop, slowly")
    ramp(u_safe, "breakaway of a strong spring", rate=0.5)
    hold(0.1, "at rest")
    # 2. down through the friction band, then slowly back to limp-home, pushed home at the end
    ramp(0.75 * brk_up, "through the friction band", rate=1.0)
    ramp(0.0, "sliding down to limp-home (spring above - M_C)", rate=2.0 * r)
    go(-0.3 * brk_dn, 0.3, "pushed home across limp-home")
    hold(0.5, "pushed home across limp-home")
    ramp(0.0, "rest at limp-home", rate=1.0)
    hold(0.3, "rest at limp-home")
    # 3. below LH, the mirror image
    ramp(-0.7 * brk_dn, "presliding at limp-home", rate=2.0)
    ramp(-min(1.3 * brk_dn, u_safe), "breakaway and sliding down to the lower stop", rate=1.5 * r)
    ramp(-u_safe, "breakaway of a strong spring", rate=0.5)
    hold(0.1, "at rest")
    ramp(-0.5 * brk_dn, "through the friction band", rate=1.0)
    ramp(0.0, "sliding up to limp-home (spring below - M_C)", rate=2.0 * r)
    go(0.3 * brk_up, 0.3, "pushed home across limp-home")
    hold(0.5, "pushed home across limp-home")
    ramp(0.0, "rest at limp-home", rate=1.0)
    hold(0.3, "rest at limp-home")
    # 4. steps from rest, short enough to stop inside the travel; the spring returns the plate
    for u_step, dur, what in (
        (0.9 * u_safe, 0.035, "step up from rest (J, K_t)"),
        (-0.9 * u_safe, 0.02, "step down from rest (J, K_t)"),
        (0.75 * u_safe, 0.05, "step up from rest (J, K_t)"),
        (-0.75 * u_safe, 0.025, "step down from rest (J, K_t)"),
    ):
        go(u_step, 0.001, what)
        hold(dur, what)
        go(0.0, 0.001, "spring return across limp-home")
        hold(0.7, "spring return across limp-home")
    # 5. small steps and reversals at rest inside the friction band (presliding)
    for du in (0.3, -0.3, 0.15, -0.15, 0.3, 0.0):
        go(du * band, 0.001, "small step / reversal in presliding")
        hold(0.12, "presliding")
    if knots[-1][0] > MAX_PLAN_S:
        raise ValueError(f"plan lasts {knots[-1][0]:.1f} s: allowed at most {MAX_PLAN_S} s")
    tk = np.array([k[0] for k in knots])
    uk = np.array([k[1] for k in knots])
    n = int(np.floor(tk[-1] / sample_s)) + 1
    t = np.arange(n, dtype=np.float64) * sample_s
    u = np.asarray(np.interp(t, tk, uk), dtype=np.float64)
    return Plan(t, u, u_safe, p.limits.i_a_max_A, OMEGA_BOUND, knots)


def plan_text(plan: Plan) -> str:
    """What a user reads before running the plan on a bench: voltages and assumed bounds."""
    u = plan.u_volt
    lines = [
        f"excitation plan: {plan.t_s[-1]:.2f} s, {len(u)} samples every "
        f"{1e3 * (plan.t_s[1] - plan.t_s[0]):.3g} ms",
        f"  voltage range [{u.min():+.3f}, {u.max():+.3f}] V; bound |u| <= {plan.u_safe_V:.3f} V "
        f"(stall current within {plan.i_max_A:g} A at R_a x {RA_LOW})",
        f"  assumed: |i_a| <= {plan.i_max_A:g} A, |omega_m| <= {plan.omega_max_rad_s:g} rad/s, "
        f"stops reached at <= {SLOW_STOP_RAD_S:g} rad/s",
        "  segments (start s, end voltage V, purpose):",
    ]
    prev = None
    for t, v, what in plan.knots:
        if what != prev:
            lines.append(f"    {t:7.3f}  {v:+.3f}  {what}")
        prev = what
    return "\n".join(lines)


@dataclass(frozen=True)
class PlanCheck:
    """Worst case of a plan simulated on one throttle."""

    max_abs_current_A: float
    max_abs_omega_rad_s: float
    stop_arrival_rad_s: float  # fastest |omega| on arriving at a mechanical stop (0: none)


def check_plan(plan: Plan, q: ThrottleParams) -> PlanCheck:
    """Run the plan on throttle q (the CT plant, located events) and return its worst case."""
    from etcgen.model.plant import ThrottlePlant

    dt = float(plan.t_s[1] - plan.t_s[0])
    plant = ThrottlePlant(q)
    plant.reset_at_rest(q.spring.theta_LH_deg, u=float(plan.u_volt[0]), m_L=q.load.m_L_Nm)
    imax = wmax = arrive = 0.0
    for u in plan.u_volt:
        w_before = abs(plant.omega_rad_s)
        tr = plant.step(float(u), q.load.m_L_Nm, duration=dt)
        imax = max(imax, tr.max_abs_current_A)
        wmax = max(wmax, tr.max_abs_omega_rad_s)
        if any("stop reached" in name for _, name in tr.events):
            arrive = max(arrive, w_before, tr.max_abs_omega_rad_s)
    return PlanCheck(imax, wmax, arrive)
