"""Angle sensor model: quantisation (round to nearest), noise, outliers, offset, stuck faults."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from etcgen.config import ThrottleParams


def quantize(theta_deg: float, quantum_deg: float, offset_deg: float = 0.0) -> float:
    """theta_meas = q round((theta - offset)/q) + offset (round half to even, numpy's rule)."""
    return float(quantum_deg * np.round((theta_deg - offset_deg) / quantum_deg) + offset_deg)


@dataclass
class UnchangedReading:
    """How many samples in a row the reading has stayed unchanged, capped at ``n`` (compared in
    float32, as the generated C code compares its float argument)."""

    n: int
    meas: float = math.nan  # the reading it counts [deg]
    count: int = 0

    def reset(self, theta_meas_deg: float) -> None:
        self.meas, self.count = float(np.float32(theta_meas_deg)), 0

    def rests(self, theta_meas_deg: float) -> bool:
        """Count this reading; whether it has now stayed unchanged for ``n`` samples (never
        with ``n`` <= 0: the counter is off and keeps no state)."""
        if self.n <= 0:
            return False
        meas = float(np.float32(theta_meas_deg))
        if meas == self.meas:
            self.count = min(self.count + 1, self.n)
        else:
            self.meas, self.count = meas, 0
        return self.count >= self.n


@dataclass
class AngleSensor:
    """The potentiometer + A/D of the throttle (paper Sec. III-C: 0.11 deg quantisation).

    ``outliers`` maps a sample index to an additive error [deg] applied after quantisation;
    ``stuck`` is an optional (first, last) sample range during which the reading is frozen.
    """

    quantum_deg: float
    offset_deg: float = 0.0
    noise_std_deg: float = 0.0
    seed: int = 0
    outliers: dict[int, float] = field(default_factory=dict)
    stuck: tuple[int, int] | None = None
    _rng: np.random.Generator = field(init=False, repr=False)
    _k: int = field(init=False, default=0)
    _last: float = field(init=False, default=float("nan"))

    def __post_init__(self) -> None:
        self._rng = np.random.default_rng(self.seed)

    @classmethod
    def from_params(cls, p: ThrottleParams, **kw: object) -> AngleSensor:
        s = p.sensor
        return cls(s.quantum_deg, s.offset_deg, s.noise_std_deg, **kw)  # type: ignore[arg-type]

    def read(self, theta_deg: float) -> float:
        """One sample of the measured angle for the true angle theta_deg."""
        k = self._k
        self._k += 1
        if self.stuck is not None and self.stuck[0] <= k <= self.stuck[1] and k > 0:
            return self._last
        noisy = theta_deg
        if self.noise_std_deg > 0.0:
            noisy += float(self._rng.normal(0.0, self.noise_std_deg))
        value = quantize(noisy, self.quantum_deg, self.offset_deg) + self.outliers.get(k, 0.0)
        self._last = value
        return value
