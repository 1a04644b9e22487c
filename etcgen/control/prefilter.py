"""Reference prefilter of paper Sec. V: r_f(k) = alpha r_f(k-1) + (1 - alpha) r(k).

alpha = 0.7165 is the paper's 15 ms time constant at T = 5 ms (exp(-5/15)). The reference is first
clamped to the travel [theta_min, theta_max] (the law is synthesised for r in that range only).
With ``prefilter.enabled = false`` the output is the clamped reference itself.
"""

from __future__ import annotations

from dataclasses import dataclass

from etcgen.config import ThrottleParams


@dataclass
class Prefilter:
    alpha: float
    enabled: bool
    r_min_deg: float
    r_max_deg: float
    r_f_deg: float = 0.0

    @classmethod
    def from_params(cls, p: ThrottleParams) -> Prefilter:
        return cls(
            p.prefilter.alpha, p.prefilter.enabled, p.travel.theta_min_deg, p.travel.theta_max_deg
        )

    def clamp(self, ref_deg: float) -> float:
        return min(max(ref_deg, self.r_min_deg), self.r_max_deg)

    def reset(self, r_f_deg: float) -> None:
        self.r_f_deg = self.clamp(r_f_deg)

    def step(self, ref_deg: float) -> float:
        """One sample: the filtered reference used by the law in this same sample."""
        r = self.clamp(ref_deg)
        self.r_f_deg = self.alpha * self.r_f_deg + (1.0 - self.alpha) * r if self.enabled else r
        return self.r_f_deg
