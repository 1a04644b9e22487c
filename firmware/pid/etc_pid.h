/* PID + feedforward baseline for the electronic throttle (Deur et al., IEEE TIA 40(3) 2004, the
 * paper's reference [3]): PID tuned by the damping optimum on the linearised plant, with a
 * setpoint weight on P and D on the measurement (fewer controller zeros: less overshoot), the
 * current limited through eq. (8), the speed limited by a first-order speed loop (lowered to a
 * braking curve towards the reference), friction compensation (a share of M_C, etcgen/bench/pid.py)
 * times sign(e) with a dead zone, limp-home compensation (the spring preload jump, sign of
 * theta - theta_LH) and spring slope feedforward. Static memory, C99, no floats beyond float32.
 * All angles in degrees, voltages in volts, times in seconds. */
#ifndef ETC_PID_H
#define ETC_PID_H

typedef struct etc_pid_params {
    float T_s;            /* sampling time */
    float kp_V_per_deg;   /* proportional gain */
    float b_setpoint;     /* setpoint weight of the P term: u_P = kp (b r - theta); 0 is I-PD */
    float ki_V_per_deg_s; /* integral gain */
    float kd_V_s_per_deg; /* derivative gain (on the measurement) */
    float td_filter_s;    /* first-order filter time constant of the derivative */
    float u_friction_V;   /* friction compensation amplitude M_C R_a / (K_t K_ch) */
    float dead_zone_deg;  /* |e| below it: no friction compensation, integrator held */
    float u_lh_V;         /* limp-home compensation: spring preload R_a / (K_t K_ch) */
    float theta_lh_deg;   /* limp-home angle */
    float lh_half_band_deg; /* inside theta_LH +- this the LH compensation is interpolated */
    float u_slope_above_V_per_deg; /* spring slope feedforward above theta_LH */
    float u_slope_below_V_per_deg; /* spring slope feedforward below theta_LH */
    float u_max_V;        /* |u| limit */
    float du_max_V;       /* |u_k - u_{k-1}| limit */
    float i_max_A;        /* armature current limit, enforced through eq. (8) */
    float R_a_ohm;        /* armature resistance */
    float K_v_V_s_per_rad; /* back-EMF constant */
    float K_ch;           /* chopper gain */
    float deg_per_motor_rad; /* plate degrees per motor radian, 180 / (pi N) */
    float omega_max_rad_s; /* speed limit: the voltage is capped so |omega| approaches it */
    float speed_gain_A_per_rad_s; /* J / (K_t T_w): current per rad/s below the speed limit */
    float u_friction_full_V; /* M_C R_a / (K_t K_ch): holds a speed against Coulomb friction */
    float brake_decel_rad_s2; /* braking curve: towards the reference |omega| is limited to
                                 sqrt(2 a d), the speed the plate stops from at a over d */
    float brake_lead_s;   /* d = |e| less the distance omega covers in this time */
    float brake_floor_rad_s; /* the braking curve limits no lower than this */
} etc_pid_params_t;

typedef struct etc_pid_state {
    float integral_V;
    float d_filtered_deg_s;
    float theta_prev_deg;
    float u_prev_V;
} etc_pid_state_t;

/* Bumpless start at rest at theta_meas (the integrator takes the P term's offset). */
void etc_pid_init(const etc_pid_params_t *p, etc_pid_state_t *s, float theta_meas_deg);
/* One sample: returns the voltage (always finite, within +-u_max and the du limit). */
float etc_pid_step(const etc_pid_params_t *p, etc_pid_state_t *s, float theta_meas_deg,
                   float ref_deg);

#endif
