"""The motor's authority (torque per volt) learned at rest, step 5a of ``etc_step``.

The law's model converts torque to voltage with R_a / (K_t K_ch). A hot motor (R_a up to +35 %)
or warm magnets (K_t down to -12 %) give the plate less torque per volt: the law ramps the
voltage to where its model breaks the plate away, the plate stays, and the quantised reading
cannot tell the law why. The law then either waits there forever, short of r, or its estimate
runs off and it limit-cycles.

The friction band of a reading y is the set of voltages at which the model's plate stays at
rest at every angle within the reading's quantum: static friction holds at most M_C against the
spring (eq. 7), so the band is [(m_S(y - q/2) - M_C), (m_S(y + q/2) + M_C)] R_a / (K_t K_ch). A
reading unchanged for ``authority.rest_samples`` samples while the law's voltage lies beyond
that band by more than ``authority.margin_M_C`` M_C says the plant needs more voltage than the
model for the same torque (or less, beyond the band's other edge). The gain g of applied per
model voltage is then learned as the ratio of the law's voltage to the band's edge, and the
law's voltage is moved back to that edge: the applied voltage g u_law stays where it was, and
the law goes on from the model's breakaway. The UKF predicts with the model's voltage
u_applied / g. The gain is kept until ``etc_init``: it is the throttle's, not the step's.
"""

from __future__ import annotations

import math

import numpy as np

from etcgen.config import ThrottleParams


class AuthorityGain:
    """The learned gain g of applied per model voltage (1 until learned; fixed at 1 when
    ``authority.rest_samples`` is 0)."""

    def __init__(self, p: ThrottleParams) -> None:
        a = p.authority
        self.p = p
        self.rest_n = a.rest_samples
        self.gain_min, self.gain_max = a.gain_min, a.gain_max
        self.volt_per_Nm = p.volt_per_Nm
        # the law's voltage must lie this far beyond the band [V]; the edge this far from zero,
        # where a ratio of voltages would be noise
        self.margin_V = a.margin_M_C * p.friction.M_C_Nm * p.volt_per_Nm
        self.half_q = 0.5 * p.sensor.quantum_deg
        self.reset(math.nan)

    @property
    def enabled(self) -> bool:
        return self.rest_n > 0

    def reset(self, theta_meas_deg: float) -> None:
        self.gain = 1.0
        self.meas = float(np.float32(theta_meas_deg))  # the reading counted (float, as the C)
        self.count = 0  # samples it stayed unchanged with the law beyond the band (capped)

    def band(self, theta_meas_deg: float) -> tuple[float, float]:
        """The model's static friction band of a reading [V] (module doc)."""
        M_C, h = self.p.friction.M_C_Nm, self.half_q
        lo = (self.p.spring_torque(theta_meas_deg - h) - M_C) * self.volt_per_Nm
        hi = (self.p.spring_torque(theta_meas_deg + h) + M_C) * self.volt_per_Nm
        return lo, hi

    def skip(self, theta_meas_deg: float) -> None:
        """A sample the law does not run from rest (the quiet steady state): count from zero."""
        self.meas, self.count = float(np.float32(theta_meas_deg)), 0

    def learn(self, theta_meas_deg: float, u_law: float) -> float:
        """Count the sample and learn the gain once the count is full; returns the law's
        previous voltage to use (the band's edge after learning, else ``u_law``)."""
        if not self.enabled:
            return u_law
        lo, hi = self.band(theta_meas_deg)
        meas = float(np.float32(theta_meas_deg))
        beyond = u_law > hi + self.margin_V or u_law < lo - self.margin_V
        self.count = min(self.count + 1, self.rest_n) if beyond and meas == self.meas else 0
        self.meas = meas
        edge = hi if u_law > hi else lo
        if self.count < self.rest_n or abs(edge) <= self.margin_V or u_law * edge <= 0.0:
            return u_law
        self.gain = min(max(self.gain * u_law / edge, self.gain_min), self.gain_max)
        self.count = 0  # the new gain needs the same evidence
        return edge
