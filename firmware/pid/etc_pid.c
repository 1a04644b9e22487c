#include "etc_pid.h"

#include <math.h>

static float clampf(float x, float lo, float hi) { return (x < lo) ? lo : ((x > hi) ? hi : x); }

static float minf(float a, float b) { return (a < b) ? a : b; }

static float maxf(float a, float b) { return (a > b) ? a : b; }

static int is_finite(float x) { return (x - x) == 0.0f; } /* false for NaN and +-inf */

static float sign_dead(float x, float dead) {
    return (x > dead) ? 1.0f : ((x < -dead) ? -1.0f : 0.0f);
}

/* Spring feedforward at angle th: the preload jump at theta_LH (interpolated over the band) plus
 * the slope of the segment, i.e. m_S(theta) turned into volts through eq. (8) at rest. */
static float spring_ff(const etc_pid_params_t *p, float th) {
    float d = th - p->theta_lh_deg;
    float jump = clampf(d / p->lh_half_band_deg, -1.0f, 1.0f) * p->u_lh_V;
    float slope = (d >= 0.0f) ? p->u_slope_above_V_per_deg : p->u_slope_below_V_per_deg;
    return jump + (slope * d);
}

void etc_pid_init(const etc_pid_params_t *p, etc_pid_state_t *s, float theta_meas_deg) {
    s->integral_V = p->kp_V_per_deg * (1.0f - p->b_setpoint) * theta_meas_deg;
    s->d_filtered_deg_s = 0.0f;
    s->theta_prev_deg = theta_meas_deg;
    s->u_prev_V = spring_ff(p, theta_meas_deg);
}

float etc_pid_step(const etc_pid_params_t *p, etc_pid_state_t *s, float theta_meas_deg,
                   float ref_deg) {
    float e, a, d_raw, u_lin, u, omega, omega_raw, u_lo, u_hi, u_ff, u_w, u_emf;
    float w_brake, w_up, w_dn;
    if (!is_finite(theta_meas_deg) || !is_finite(ref_deg)) {
        return s->u_prev_V; /* NaN/inf input: hold the previous voltage, state untouched */
    }
    e = ref_deg - theta_meas_deg;
    /* derivative on the measurement, first-order filtered (backward Euler) */
    d_raw = (theta_meas_deg - s->theta_prev_deg) / p->T_s;
    a = p->T_s / (p->td_filter_s + p->T_s);
    s->d_filtered_deg_s += a * (d_raw - s->d_filtered_deg_s);
    s->theta_prev_deg = theta_meas_deg;
    u_lin = ((p->kp_V_per_deg * ((p->b_setpoint * ref_deg) - theta_meas_deg)) -
             (p->kd_V_s_per_deg * s->d_filtered_deg_s)) +
            s->integral_V;
    u = (u_lin + spring_ff(p, ref_deg)) + (p->u_friction_V * sign_dead(e, p->dead_zone_deg));
    /* current limit through eq. (8); each bound takes the back-EMF of the filtered speed or
     * of the last sample's mean speed, whichever is tighter (the filtered one lags a hard
     * braking: 2.02 A on a reversal of the random references without the second) */
    omega = s->d_filtered_deg_s / p->deg_per_motor_rad;
    omega_raw = d_raw / p->deg_per_motor_rad;
    u_lo = ((-p->i_max_A * p->R_a_ohm) + (p->K_v_V_s_per_rad * maxf(omega, omega_raw))) / p->K_ch;
    u_hi = ((p->i_max_A * p->R_a_ohm) + (p->K_v_V_s_per_rad * minf(omega, omega_raw))) / p->K_ch;
    /* speed limit: at most the current that brings omega to +-omega_max in T_w (first order),
     * on top of what holds a speed against the spring and Coulomb friction, through eq. (8) */
    u_ff = spring_ff(p, theta_meas_deg);
    u_w = (p->R_a_ohm * p->speed_gain_A_per_rad_s) / p->K_ch;
    u_emf = (p->K_v_V_s_per_rad * omega) / p->K_ch;
    /* braking curve (a proximate time-optimal servo): towards the reference the limit is the
     * speed from which the plate stops at it with the deceleration a, sqrt(2 a d), d = |e| less
     * the distance covered in the lead time (the speed loop's lag); never below the floor, so
     * that the small steps are the linear PID's alone */
    w_brake = (fabsf(e) / p->deg_per_motor_rad) - (p->brake_lead_s * fabsf(omega));
    w_brake = sqrtf((2.0f * p->brake_decel_rad_s2) * maxf(w_brake, 0.0f));
    w_brake = clampf(w_brake, p->brake_floor_rad_s, p->omega_max_rad_s);
    w_up = (e > 0.0f) ? w_brake : p->omega_max_rad_s;
    w_dn = (e < 0.0f) ? w_brake : p->omega_max_rad_s;
    u_hi = minf(u_hi, ((u_ff + u_emf) + p->u_friction_full_V) + (u_w * (w_up - omega)));
    u_lo = maxf(u_lo, ((u_ff + u_emf) - p->u_friction_full_V) - (u_w * (w_dn + omega)));
    u_lo = (u_lo > (s->u_prev_V - p->du_max_V)) ? u_lo : (s->u_prev_V - p->du_max_V);
    u_hi = (u_hi < (s->u_prev_V + p->du_max_V)) ? u_hi : (s->u_prev_V + p->du_max_V);
    u_lo = (u_lo > -p->u_max_V) ? u_lo : -p->u_max_V;
    u_hi = (u_hi < p->u_max_V) ? u_hi : p->u_max_V;
    /* integrate only outside the dead zone and while not limited (anti-windup) */
    if (((e > p->dead_zone_deg) || (e < -p->dead_zone_deg)) && (u > u_lo) && (u < u_hi)) {
        s->integral_V += (p->ki_V_per_deg_s * p->T_s) * e;
    }
    u = clampf(u, u_lo, u_hi);
    s->u_prev_V = u;
    return u;
}
