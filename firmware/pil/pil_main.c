/* Firmware-in-the-loop main for QEMU mps2-an386: one frame in, one step, one frame out.
 *
 * Request  : 0xA5, len, cmd, payload[len - 1], checksum   (checksum = xor of len..payload)
 *   cmd 0x01 init  payload: float theta_meas_deg
 *   cmd 0x02 step  payload: float theta_meas_deg, float ref_deg
 *   cmd 0x03 init and cmd 0x04 step: the same for the time-optimal etc_step (built with
 *            -DETC_PIL_OPTIMAL and the emitted controller sources)
 *   cmd 0x05 law   payload: float xbar[5]: etc_law alone on xbar (-DETC_PIL_OPTIMAL)
 *   cmd 0x06 state step payload: float z[3] (UKF estimate, internal units), u_law, r_f,
 *            theta_meas_deg, ref_deg: etc_init, the context set to these, then one etc_step
 *            (only the etc_step is timed; -DETC_PIL_OPTIMAL)
 * Response : 0x5A, len, cmd, payload[len - 1], checksum
 *   step payload: float u_volt, int32 status, uint32 systick ticks spent in the step
 *   (law: du_volt, status, ticks of the etc_law call)
 *   error (cmd 0xEE) payload: uint8 reason (1 checksum, 2 length, 3 unknown command,
 *                                           4 truncated: a byte missing for BYTE_TIMEOUT_TICKS)
 * The PID step runs the UKF update, the PID baseline and the UKF prediction (status: 1 if the
 * measurement was accepted); the etc_step answers its own status (level, ETC_OUTSIDE, ...). */
#include <stdint.h>
#include <string.h>

#include "etc_pid.h"
#include "etc_ukf.h"
#ifdef ETC_PIL_OPTIMAL
#include "etc_controller.h"
#endif

#define UART_DATA (*(volatile uint32_t *)0x40004000u)
#define UART_STATE (*(volatile uint32_t *)0x40004004u)
#define UART_CTRL (*(volatile uint32_t *)0x40004008u)
#define UART_BAUDDIV (*(volatile uint32_t *)0x40004010u)
#define SYST_CSR (*(volatile uint32_t *)0xE000E010u)
#define SYST_RVR (*(volatile uint32_t *)0xE000E014u)
#define SYST_CVR (*(volatile uint32_t *)0xE000E018u)
#define MAX_LEN 32u
#define BYTE_TIMEOUT_TICKS 250000u /* 10 ms of the 25 MHz SysTick between two bytes of a frame */

extern const etc_pid_params_t etc_pil_pid_params;
static etc_pid_state_t pid;
static etc_ukf_t ukf;
#ifdef ETC_PIL_OPTIMAL
static etc_ctx_t optimal;
#endif

static uint8_t rx(void) {
    while (!(UART_STATE & 2u)) {
    }
    return (uint8_t)UART_DATA;
}

/* The next byte of a frame, or -1 when none arrives within BYTE_TIMEOUT_TICKS. */
static int32_t rx_timeout(void) {
    uint32_t start = SYST_CVR;
    while (!(UART_STATE & 2u)) {
        if (((start - SYST_CVR) & 0x00FFFFFFu) > BYTE_TIMEOUT_TICKS) {
            return -1;
        }
    }
    {
        uint32_t b = UART_DATA & 0xFFu;
        return (int32_t)b;
    }
}

static void tx(uint8_t b) {
    while (UART_STATE & 1u) {
    }
    UART_DATA = b;
}

static void send(uint8_t cmd, const uint8_t *payload, uint8_t n) {
    uint8_t chk = (uint8_t)(n + 1u) ^ cmd, i;
    tx(0x5Au);
    tx((uint8_t)(n + 1u));
    tx(cmd);
    for (i = 0; i < n; ++i) {
        tx(payload[i]);
        chk ^= payload[i];
    }
    tx(chk);
}

static void send_error(uint8_t reason) { send(0xEEu, &reason, 1u); }

static float get_f32(const uint8_t *p) {
    float v;
    (void)memcpy(&v, p, sizeof v);
    return v;
}

static uint32_t t_start;

static void tic(void) {
    SYST_CVR = 0u;
    t_start = SYST_CVR;
}

static uint32_t toc(void) {
    uint32_t t1 = SYST_CVR;
    return (t_start - t1) & 0x00FFFFFFu; /* SysTick counts down */
}

static void send_result(uint8_t cmd, float u, int32_t status, uint32_t ticks) {
    uint8_t out[12];
    (void)memcpy(out, &u, 4);
    (void)memcpy(out + 4, &status, 4);
    (void)memcpy(out + 8, &ticks, 4);
    send(cmd, out, 12u);
}

static void do_step(const uint8_t *payload, uint8_t cmd) {
    float theta = get_f32(payload), ref = get_f32(payload + 4), u = 0.0f;
    int32_t status;
    uint32_t ticks;
    tic();
    if (cmd == 0x02u) {
        status = etc_ukf_update(&ukf, theta);
        u = etc_pid_step(&etc_pil_pid_params, &pid, theta, ref);
        etc_ukf_predict(&ukf, u);
    } else {
#ifdef ETC_PIL_OPTIMAL
        status = etc_step(&optimal, theta, ref, &u);
#else
        status = 0;
#endif
    }
    ticks = toc();
    send_result(cmd, u, status, ticks);
}

#ifdef ETC_PIL_OPTIMAL
static void do_law(const uint8_t *payload) {
    float x[ETC_NXBAR], du = 0.0f;
    int32_t j, status;
    uint32_t ticks;
    for (j = 0; j < ETC_NXBAR; ++j) {
        x[j] = get_f32(payload + 4 * j);
    }
    tic();
    status = etc_law(x, &du);
    ticks = toc();
    send_result(0x05u, du, status, ticks);
}

static void do_state_step(const uint8_t *payload) {
    float theta = get_f32(payload + 20), ref = get_f32(payload + 24), u = 0.0f;
    int32_t j, status;
    uint32_t ticks;
    etc_init(&optimal, theta);
    for (j = 0; j < 3; ++j) {
        optimal.ukf.z[j] = get_f32(payload + 4 * j);
    }
    optimal.u_law = get_f32(payload + 12);
    optimal.u_total = optimal.u_law;
    optimal.r_f = get_f32(payload + 16);
    tic();
    status = etc_step(&optimal, theta, ref, &u);
    ticks = toc();
    send_result(0x06u, u, status, ticks);
}
#endif

int main(void) {
    uint8_t buf[MAX_LEN];
    UART_BAUDDIV = 16u;
    UART_CTRL = 3u; /* TX and RX enable */
    SYST_RVR = 0x00FFFFFFu;
    SYST_CVR = 0u;
    SYST_CSR = 5u; /* enable, processor clock, no interrupt */
    for (;;) {
        int32_t len, i, b, chk;
        if (rx() != 0xA5u) {
            continue; /* resynchronise on the start byte */
        }
        len = rx_timeout();
        if (len < 0) {
            send_error(4u);
            continue;
        }
        if (len == 0 || len > (int32_t)MAX_LEN) {
            send_error(2u);
            continue;
        }
        chk = len;
        for (i = 0; i < len; ++i) {
            b = rx_timeout();
            if (b < 0) {
                break;
            }
            buf[i] = (uint8_t)b;
            chk ^= b;
        }
        b = i < len ? -1 : rx_timeout();
        if (b < 0) {
            send_error(4u);
            continue;
        }
        if (b != chk) {
            send_error(1u);
        } else if (buf[0] == 0x01u && len == 5) {
            float theta = get_f32(buf + 1);
            etc_pid_init(&etc_pil_pid_params, &pid, theta);
            etc_ukf_init(&ukf, theta, 0.0f);
            send(0x01u, buf + 1, 4u);
        } else if (buf[0] == 0x02u && len == 9) {
            do_step(buf + 1, 0x02u);
#ifdef ETC_PIL_OPTIMAL
        } else if (buf[0] == 0x03u && len == 5) {
            etc_init(&optimal, get_f32(buf + 1));
            send(0x03u, buf + 1, 4u);
        } else if (buf[0] == 0x04u && len == 9) {
            do_step(buf + 1, 0x04u);
        } else if (buf[0] == 0x05u && len == 21) {
            do_law(buf + 1);
        } else if (buf[0] == 0x06u && len == 29) {
            do_state_step(buf + 1);
#endif
        } else {
            send_error(3u);
        }
    }
}
