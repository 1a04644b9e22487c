"""Reference prefilter of paper Sec. V: r_f(k) = alpha r_f(k-1) + (1 - alpha) r(k).

alpha = 0.7165 is the paper's 15 ms time constant at T = 5 ms (exp(-5/15)). The reference is first
clamped to the travel [theta_min, theta_max] (the law is synthesised for r in that range only),
less ``prefilter.stop_inset_deg`` at each end: every target set of the synthesis is shrunk by
the design's target margin, which leaves a thin layer next to each stop (about 0.02 deg on the
default law) from which a rest step toward that stop is not covered. With
``prefilter.enabled = false`` the output is the clamped reference itself.

Rest snap (``prefilter.rest_snap``, beyond the paper): once the filter's tail lies within the
tracking origin T^0 of r (|r - r_f| <= design.tracking_error_deg, eq. 27) and the plate is at rest
(|omega^| <= design.tracking_omega_rad_s), r_f jumps to r. The law holds a state of X^I still,
so a plate that stuck with r_f still creeping would follow the last tenth of a degree in
stick-slip hops, each a new breakaway; the snap makes that one small step, which the law
covers (a 0.1 deg step from rest).

Far-side snap (``prefilter.far_side_snap``, beyond the paper): where the (clamped) reference r
lies strictly between the estimated plate angle and r_f, r_f jumps to r. The filter softens the
approach from the plate towards r; an r_f beyond r only remains after the reference reversed
(r moved back past r_f while the plate was still on its way), and following it would carry the
plate past r in the old direction before the law may turn it (a random reference that stepped
back 20 ms after a step overshot 0.8 deg). It never acts in a step from rest, where r_f lies
between the plate and r.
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
    snap_deg: float = 0.0  # the rest snap's reference distance (0: no snap)
    snap_omega: float = 0.0  # ... and its speed (rad/s)
    far_side: bool = False  # the far-side snap
    r_f_deg: float = 0.0

    @classmethod
    def from_params(cls, p: ThrottleParams) -> Prefilter:
        snap = p.prefilter.enabled and p.prefilter.rest_snap
        return cls(
            p.prefilter.alpha,
            p.prefilter.enabled,
            p.travel.theta_min_deg + p.prefilter.stop_inset_deg,
            p.travel.theta_max_deg - p.prefilter.stop_inset_deg,
            p.design.tracking_error_deg if snap else 0.0,
            p.design.tracking_omega_rad_s if snap else 0.0,
            p.prefilter.enabled and p.prefilter.far_side_snap,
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

    def far_side_snap(self, ref_deg: float, theta_deg: float) -> float:
        """The far-side snap (module doc) after ``step``, with the estimated angle: r_f."""
        r = self.clamp(ref_deg)
        if self.far_side and (r - theta_deg) * (self.r_f_deg - r) > 0.0:
            self.r_f_deg = r
        return self.r_f_deg

    def snap(self, ref_deg: float, omega_rad_s: float) -> float:
        """The rest snap (module doc) after ``step``, with the estimated speed: r_f."""
        r = self.clamp(ref_deg)
        if (
            self.snap_deg > 0.0
            and abs(r - self.r_f_deg) <= self.snap_deg
            and abs(omega_rad_s) <= self.snap_omega
        ):
            self.r_f_deg = r
        return self.r_f_deg
