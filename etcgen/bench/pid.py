"""The PID + feedforward baseline (firmware/pid/etc_pid.c) and its tuning.

Tuning by the damping optimum (Deur et al. 2004, the paper's reference [3]) on the linearised
plant theta(s)/u(s) = K_g / (s (T_m s + 1) (T_sigma s + 1)), with K_g = K_ch/K_v x 180/(pi N)
deg/(V s), T_m the electromechanical time constant and T_sigma = T/2 + T_a the parasitic lag of
sampling and armature. With a PID u = K_P e + K_I int e - K_D dtheta/dt the closed-loop
characteristic polynomial is
  a4 s^4 + a3 s^3 + a2 s^2 + a1 s + a0,  a4 = T_m T_sigma, a3 = T_m + T_sigma,
  a2 = 1 + K_g K_D, a1 = K_g K_P, a0 = K_g K_I,
and the damping optimum sets the characteristic ratios D_i = a_i a_{i-2} / a_{i-1}^2:
  a2 = D_4 a3^2 / a4, a1 = a2^2 / (2 a3), a0 = a1^2 / (2 a2)   (D_3 = D_2 = 1/2).
The plant fixes a3 and a4, so D_4 alone sets the derivative gain. D_4 = 0.4 instead of the
textbook 1/2: K_D acts on the 0.11-degree quantised angle, where each quantum step is a
22 deg/s derivative spike; with D_4 = 1/2 the SIL (nominal plant) overshot 0.118 deg on the 2 deg
squares, 0.109 deg on the 2 deg stairs and up to 0.127 deg on the random references' <= 2 deg
steps; with 0.4 (and the friction share below) 0.078, 0.064 and at most 0.092 deg, settling in 70
and 55 ms. The linear closed loop is then slower (T_e = a1/a0 24.7 instead of 19.8 ms) with the
same 6-7 % linear overshoot; lower D_4 (0.35) settled some random <= 2 deg steps only after 135 ms.
Friction compensation: 0.5 M_C R_a / (K_t K_ch) sign(e) outside a dead zone of 1.5 quanta;
limp-home compensation: the spring preload, sign(theta - theta_LH); spring slope feedforward.
Limits, through eq. (8) with omega from the filtered derivative: the design current, and the
design speed by a first-order speed loop: u is capped at the voltage whose current
J (omega_max - omega) / (K_t T_w) + M_C / K_t (plus the spring's holding voltage) would drive
omega towards omega_max in T_w (symmetric for -omega_max). Without it the 15 deg stairs reached
198 rad/s on the nominal plant (limit 150) and 253 rad/s on drawn plants.
Braking curve (a proximate time-optimal servo): towards the reference that speed limit is
lowered to sqrt(2 a d), the speed from which the plate stops over the distance d left to the
reference (less what it covers in the speed loop's lag) at half the design current's
deceleration. The I-PD alone brings a 15 deg step in at 55-63 rad/s over its last degree, the
integral wound up over the move: without the curve the nominal 15 deg stairs overshot
0.310 deg (u p2p 415 mV in the following hold), the random references' > 2 deg steps up to
0.872 deg (41 of 109 above 0.1 deg), and 169 of the 300 15 deg steps of 50 drawn plants
overshot 0.2 deg; with it 0.071 deg (2.6 mV), 0.190 deg (7 of 109) and 44 of 300. The price:
the 1 deg step through LH settles in 110 instead of 85 ms (overshoot 0.084 instead of
0.299 deg). The current limit takes the tighter of the filtered and the last sample's speed:
the curve's hard braking otherwise reached 2.02 A on a reversal of the random references.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from etcgen.bench.cbuild import build_shared, load
from etcgen.config import ThrottleParams
from etcgen.paths import firmware_dir

PID_DIR = firmware_dir() / "pid"
#: of M_C: the integrator supplies the rest. Full compensation overshot (0.16 against 0.12 deg
#: with 0.7 and D_4 = 1/2); with D_4 = 0.4, 0.7 settled the 2 deg squares in 120 ms, 0.5 in 70 ms
FRICTION_COMP_SHARE = 0.5
#: a4 a2 / a3^2, the characteristic ratio that sets K_D (see the module docstring)
D4_RATIO = 0.4
SPEED_LOOP_T = 0.01  # s, T_w of the speed limiter (two samples: the derivative lags ~1.5 T)
DEAD_ZONE_QUANTA = 1.5  # friction compensation and integrator dead zone, in quanta
#: The braking curve of the speed limit (etc_pid.c): the deceleration is this share of the one
#: the design current gives the bare rotor, K_t i_max / J; the rest is the reserve for the spring
#: (which pushes the plate on towards LH), the parameter spread and the speed loop's lag
BRAKE_SHARE = 0.5
BRAKE_LEAD_S = SPEED_LOOP_T + 0.005  # s: T_w plus one sample of the derivative's delay
#: rad/s: the curve limits no lower, the linear PID brings the plate the rest of the way (the
#: 2 deg squares settle in 70 ms with or without the curve)
BRAKE_FLOOR_RAD_S = 30.0
SETPOINT_WEIGHT = 0.0  # u_P = K_P (b r - theta): b = 0 is I-PD, no overshoot from the PID zeros


@dataclass(frozen=True)
class PidGains:
    kp: float
    ki: float
    kd: float
    T_e: float  # equivalent time constant a1 / a0 of the closed loop [s]


def damping_optimum(p: ThrottleParams) -> PidGains:
    m = p.motor
    K_g = m.K_ch / m.K_v_V_s_per_rad * p.deg_per_motor_rad
    T_sig = p.T / 2.0 + p.T_a
    a4, a3 = p.T_m * T_sig, p.T_m + T_sig
    a2 = D4_RATIO * a3**2 / a4  # D_4
    a1 = a2**2 / (2.0 * a3)  # D_3 = 1/2
    a0 = a1**2 / (2.0 * a2)  # D_2 = 1/2
    return PidGains(kp=a1 / K_g, ki=a0 / K_g, kd=(a2 - 1.0) / K_g, T_e=a1 / a0)


class PidController:
    """The C baseline over cffi: ``step(theta_meas_deg, ref_deg) -> u_volt``."""

    def __init__(self, p: ThrottleParams) -> None:
        lib_path = build_shared([PID_DIR / "etc_pid.c"], [PID_DIR], "etc_pid")
        self.ffi, self.lib = load(PID_DIR / "etc_pid.h", lib_path)
        g = damping_optimum(p)
        m, s = p.motor, p.spring
        v_per_Nm = p.volt_per_Nm
        self.gains = g
        self.params = self.ffi.new(
            "etc_pid_params_t *",
            {
                "T_s": p.T,
                "kp_V_per_deg": g.kp,
                "b_setpoint": SETPOINT_WEIGHT,
                "ki_V_per_deg_s": g.ki,
                "kd_V_s_per_deg": g.kd,
                "td_filter_s": p.T,
                "u_friction_V": FRICTION_COMP_SHARE * p.friction.M_C_Nm * v_per_Nm,
                "dead_zone_deg": DEAD_ZONE_QUANTA * p.sensor.quantum_deg,
                "u_lh_V": 0.5 * (s.above_preload_Nm + s.below_preload_Nm) * v_per_Nm,
                "theta_lh_deg": s.theta_LH_deg,
                "lh_half_band_deg": s.lh_half_width_deg,
                "u_slope_above_V_per_deg": s.above_slope_Nm_per_deg * v_per_Nm,
                "u_slope_below_V_per_deg": s.below_slope_Nm_per_deg * v_per_Nm,
                "u_max_V": p.limits.u_max_V,
                "du_max_V": p.limits.du_max_V,
                "i_max_A": p.design.i_a_max_A,
                "R_a_ohm": m.R_a_ohm,
                "K_v_V_s_per_rad": m.K_v_V_s_per_rad,
                "K_ch": m.K_ch,
                "deg_per_motor_rad": p.deg_per_motor_rad,
                "omega_max_rad_s": p.design.omega_max_rad_s,
                "speed_gain_A_per_rad_s": m.J_kg_m2 / (m.K_t_Nm_per_A * SPEED_LOOP_T),
                "u_friction_full_V": p.friction.M_C_Nm * v_per_Nm,
                "brake_decel_rad_s2": BRAKE_SHARE * p.design.i_a_max_A * m.K_t_Nm_per_A / m.J_kg_m2,
                "brake_lead_s": BRAKE_LEAD_S,
                "brake_floor_rad_s": BRAKE_FLOOR_RAD_S,
            },
        )
        self.state = self.ffi.new("etc_pid_state_t *")

    def init(self, theta_meas_deg: float) -> None:
        self.lib.etc_pid_init(self.params, self.state, theta_meas_deg)

    def step(self, theta_meas_deg: float, ref_deg: float) -> float:
        u = float(self.lib.etc_pid_step(self.params, self.state, theta_meas_deg, ref_deg))
        assert math.isfinite(u)
        return u
