"""Step-response metrics on the true plant angle."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from etcgen.model.closed_loop import Record

SS_WINDOW_S = 0.1  # steady state: the last 100 ms of each dwell
SETTLE_BAND_DEG = 0.1
SETTLE_BAND_SHARE = 0.02
#: a limit cycle at rest turns the voltage back at least this often in the 100 ms window
LIMIT_CYCLE_REVERSALS = 4


def reversals(u: NDArray[np.float64]) -> int:
    """How often the sequence ``u`` turns back (sign changes of its nonzero differences)."""
    du = np.diff(u)
    du = du[du != 0.0]
    return int(np.count_nonzero(np.sign(du[1:]) != np.sign(du[:-1])))


@dataclass(frozen=True)
class StepMetrics:
    t_step_s: float
    step_deg: float
    settling_s: float  # enter and stay within max(0.1 deg, 2 % of the step) of theta_ss
    overshoot_deg: float  # largest excursion beyond theta_ss, away from where the plate was
    ss_error_deg: float  # |r - theta_ss|
    u_p2p_ss_V: float  # peak-to-peak voltage over the steady-state window
    u_reversals_ss: int = 0  # times the voltage turns back over the steady-state window
    max_current_A: float = 0.0  # true |i_a| over the dwell, every integration step
    max_omega_rad_s: float = 0.0  # true |omega_m| over the dwell, every integration step

    @property
    def limit_cycle(self) -> bool:
        """A limit cycle at rest: the voltage keeps moving over the steady-state window (more
        than the demand's 10 mV peak-to-peak) and turns back at least LIMIT_CYCLE_REVERSALS
        times, which a slow correction or the tail of a settling does not."""
        return (
            self.u_p2p_ss_V > STEP_LIMITS.u_p2p_V and self.u_reversals_ss >= LIMIT_CYCLE_REVERSALS
        )


def step_metrics(rec: Record) -> list[StepMetrics]:
    """Metrics of every reference step (instants where a held reference changes)."""
    r = rec.r
    changes = [k for k in range(1, len(r)) if r[k] != r[k - 1]]
    ends = [*changes[1:], len(r)]
    n_ss = round(SS_WINDOW_S / rec.T)
    out = []
    for k0, k1 in zip(changes, ends, strict=True):
        if k1 - k0 < 2 * n_ss or np.any(r[k0:k1] != r[k0]):
            continue  # a ramp (or a dwell too short for a steady state), not a step
        th = rec.theta[k0:k1]
        th_ss = float(np.mean(th[-n_ss:]))
        step = float(r[k0] - r[k0 - 1])
        band = max(SETTLE_BAND_DEG, SETTLE_BAND_SHARE * abs(step))
        outside = np.flatnonzero(np.abs(th - th_ss) > band)
        settle = (outside[-1] + 1) * rec.T if len(outside) else 0.0
        # beyond theta_ss on the far side from the plate's angle at the step: the step's
        # direction for a plate at rest; a step taken while the plate still moves towards
        # the previous reference may leave it on the other side of the new one
        side = np.sign(th_ss - th[0]) if abs(th_ss - th[0]) > band else np.sign(step)
        over = max(0.0, float(np.max((th - th_ss) * side)))
        u_ss = rec.u[k1 - n_ss : k1]
        out.append(
            StepMetrics(
                k0 * rec.T,
                step,
                settle,
                over,
                abs(float(r[k0]) - th_ss),
                float(np.ptp(u_ss)),
                reversals(u_ss),
                float(rec.max_abs_current[k0:k1].max()),
                float(rec.max_abs_omega[k0:k1].max()),
            )
        )
    return out


def plant_limit_misses(s: StepMetrics, i_a_max_A: float, omega_max_rad_s: float) -> list[str]:
    """ "current" and "speed" where the true plant went past demand 4's limits in the step."""
    out = []
    if s.max_current_A > i_a_max_A:
        out.append("current")
    if s.max_omega_rad_s > omega_max_rad_s:
        out.append("speed")
    return out


@dataclass(frozen=True)
class StepLimits:
    """The paper's bounds on one step (nominal plant, the paper's prefilter): settling
    within 55 ms for steps up to 2 deg and 75 ms above, overshoot 0.1 deg, steady-state error
    0.155 deg (0.1 deg of the tracking origin + half a quantum), u peak-to-peak 10 mV, and the
    true plant within 2 A and 150 rad/s (demand 4 with the design margins)."""

    small_step_deg: float = 2.0
    settling_small_s: float = 0.055
    settling_large_s: float = 0.075
    overshoot_deg: float = 0.1
    ss_error_deg: float = 0.155
    u_p2p_V: float = 0.010
    i_a_max_A: float = 2.0
    omega_max_rad_s: float = 150.0

    NAMES = ("settling", "overshoot", "ss_error", "u_p2p", "current", "speed")

    def is_small(self, s: StepMetrics) -> bool:
        return abs(s.step_deg) <= self.small_step_deg + 1e-9

    def settling_limit_s(self, s: StepMetrics) -> float:
        return self.settling_small_s if self.is_small(s) else self.settling_large_s

    def violations(self, s: StepMetrics) -> list[str]:
        """The bounds ``s`` misses (of NAMES)."""
        out = []
        if s.settling_s > self.settling_limit_s(s) + 1e-9:
            out.append("settling")
        if s.overshoot_deg > self.overshoot_deg:
            out.append("overshoot")
        if s.ss_error_deg > self.ss_error_deg:
            out.append("ss_error")
        if s.u_p2p_ss_V > self.u_p2p_V:
            out.append("u_p2p")
        return out + plant_limit_misses(s, self.i_a_max_A, self.omega_max_rad_s)


STEP_LIMITS = StepLimits()


@dataclass(frozen=True)
class Demands:
    """The demands of Sec. II-A on every step of a throttle of the spread (the robustness
    bench): settling within 100 ms (demand 1), overshoot 0.2 deg (demand 2; 0.1 deg on the
    nominal plant), steady-state error 0.155 deg (demand 1's 0.1 deg behind a 0.11 deg
    quantiser), u peak-to-peak 10 mV over the dwell's last 100 ms (demand 3: no limit cycle
    at rest), true |i_a| <= 2 A and |omega_m| <= 150 rad/s (demand 4, the design margins)."""

    settling_s: float = 0.100
    overshoot_deg: float = 0.2
    overshoot_nominal_deg: float = 0.1
    ss_error_deg: float = 0.155
    u_p2p_V: float = 0.010
    i_a_max_A: float = StepLimits.i_a_max_A
    omega_max_rad_s: float = StepLimits.omega_max_rad_s

    NAMES = StepLimits.NAMES

    def violations(self, s: StepMetrics, nominal: bool = False) -> list[str]:
        """The demands ``s`` misses (of NAMES); ``nominal``: the nominal plant's overshoot."""
        over = self.overshoot_nominal_deg if nominal else self.overshoot_deg
        out = []
        if s.settling_s > self.settling_s + 1e-9:
            out.append("settling")
        if s.overshoot_deg > over:
            out.append("overshoot")
        if s.ss_error_deg > self.ss_error_deg:
            out.append("ss_error")
        if s.u_p2p_ss_V > self.u_p2p_V:
            out.append("u_p2p")
        return out + plant_limit_misses(s, self.i_a_max_A, self.omega_max_rad_s)


DEMANDS = Demands()
