"""Fallback law for states outside the covered set of the time-optimal law.

A current-limited move toward the reference along a braking curve, in three lines:

1. desired speed  omega* = sign(e) min(omega_fb, sqrt(2 a_fb |e|)) - e / T_fb near the target,
   e = (r - theta) in motor radians, with a_fb the deceleration that the fallback current
   i_fb = ``FALLBACK_CURRENT_SHARE`` x design.i_a_max_A leaves after spring and friction, and
   omega_fb = ``FALLBACK_SPEED_SHARE`` x design.omega_max_rad_s;
2. current  i* = J (omega* - omega) / (K_t T_track) + (m_S(theta) + M_C sign(omega*)) / K_t,
   clipped to +-i_fb (spring and friction feedforward, a first-order speed loop of T_track).
   Braking, where the speed loop decelerates the plate ((omega* - omega) omega < 0), is an
   emergency: the law has just lost a fast move (a plant or an estimate off the model near
   the speed limit), so the loop is deadbeat (T_track = T) and may use the design current
   (``BRAKE_CURRENT_SHARE``); while braking, the current of eq. (8) only falls as the
   plate slows (the back EMF shrinks), so the limit holds through the sample;
3. voltage  u = (R_a i* + K_v omega) / K_ch (eq. 8 inverted), clipped to +-u_max and to
   u_prev +- du_max.

It keeps |i_a| <= i_fb (design.i_a_max_A while braking), |omega| <= omega_fb (with margin) and
|u|, |du| within their limits, and brings the plate to rest near r, where the time-optimal law's
sets take over.
"""

from __future__ import annotations

import math

from etcgen.config import ThrottleParams

FALLBACK_CURRENT_SHARE = 0.8  # of design.i_a_max_A
FALLBACK_SPEED_SHARE = 0.6  # of design.omega_max_rad_s
SPEED_LOOP_T = 0.01  # s, time constant of the speed loop (two samples)
BRAKE_CURRENT_SHARE = 1.0  # of design.i_a_max_A, while braking (the law's own current)
APPROACH_T = 0.02  # s, time constant of the final approach (linear zone of the braking curve)


def fallback_deceleration(p: ThrottleParams) -> float:
    """a_fb [rad/s^2]: what i_fb leaves after the largest spring torque and Coulomb friction."""
    m, fr = p.motor, p.friction
    i_fb = FALLBACK_CURRENT_SHARE * p.design.i_a_max_A
    spring_max = max(
        abs(p.spring_torque(p.travel.theta_min_deg)), abs(p.spring_torque(p.travel.theta_max_deg))
    )
    return max((m.K_t_Nm_per_A * i_fb - spring_max - fr.M_C_Nm) / m.J_kg_m2, 1.0)


def armature_current(p: ThrottleParams, u: float, omega_rad_s: float) -> float:
    """Steady armature current of eq. (8): (K_ch u - K_v omega) / R_a [A]."""
    m = p.motor
    return (m.K_ch * u - m.K_v_V_s_per_rad * omega_rad_s) / m.R_a_ohm


def voltage_for_current(p: ThrottleParams, i_a: float, omega_rad_s: float) -> float:
    """eq. (8) inverted: the voltage that drives the current i_a at the speed omega."""
    m = p.motor
    return (m.R_a_ohm * i_a + m.K_v_V_s_per_rad * omega_rad_s) / m.K_ch


def fallback_voltage(
    p: ThrottleParams, omega_rad_s: float, theta_deg: float, r_deg: float, u_prev: float
) -> float:
    """The fallback law's voltage for estimated omega and theta and the reference r."""
    m, fr = p.motor, p.friction
    i_fb = FALLBACK_CURRENT_SHARE * p.design.i_a_max_A
    w_fb = FALLBACK_SPEED_SHARE * p.design.omega_max_rad_s
    a_fb = fallback_deceleration(p)
    e = (r_deg - theta_deg) / p.deg_per_motor_rad  # motor rad
    w_star = math.copysign(min(w_fb, math.sqrt(2.0 * a_fb * abs(e)), abs(e) / APPROACH_T), e)
    friction = fr.M_C_Nm * (math.copysign(1.0, w_star) if w_star != 0.0 else 0.0)
    braking = (w_star - omega_rad_s) * omega_rad_s < 0.0
    t_loop = p.T if braking else SPEED_LOOP_T
    i_lim = BRAKE_CURRENT_SHARE * p.design.i_a_max_A if braking else i_fb
    i_star = m.J_kg_m2 * (w_star - omega_rad_s) / (m.K_t_Nm_per_A * t_loop)
    i_star += (p.spring_torque(theta_deg) + friction) / m.K_t_Nm_per_A
    i_star = min(max(i_star, -i_lim), i_lim)
    u = voltage_for_current(p, i_star, omega_rad_s)
    lim = p.limits
    u = min(max(u, u_prev - lim.du_max_V), u_prev + lim.du_max_V)
    return min(max(u, -lim.u_max_V), lim.u_max_V)
