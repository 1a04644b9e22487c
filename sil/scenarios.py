"""The paper's experiments (Sec. V, Figs. 10-12) as small reference definitions.

A scenario is a list of segments; each segment holds a reference (``("hold", r, seconds)``) or
ramps it linearly (``("ramp", r_end, slope_deg_s)``). The plate starts at rest at the first
reference, held for ``LEAD_S`` before the first change. Copy one to define your own.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

LEAD_S = 0.1


@dataclass(frozen=True)
class Scenario:
    name: str
    paper: str
    start_deg: float
    segments: tuple[tuple[str, float, float], ...]

    def reference(self, T: float) -> NDArray[np.float64]:
        """The reference at every sample, starting with the lead-in hold."""
        r = [self.start_deg] * round(LEAD_S / T)
        cur = self.start_deg
        for kind, value, arg in self.segments:
            if kind == "hold":
                r += [value] * round(arg / T)
                cur = value
            else:  # ramp to value at arg deg/s
                n = max(1, round(abs(value - cur) / (arg * T)))
                r += list(np.linspace(cur, value, n + 1)[1:])
                cur = value
        return np.array(r, dtype=float)


def _alternate(
    a: float, b: float, dwell: float, periods: int
) -> tuple[tuple[str, float, float], ...]:
    return tuple(seg for _ in range(periods) for seg in (("hold", b, dwell), ("hold", a, dwell)))


SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in (
        Scenario("square2_below_lh", "Fig. 10a", 16.0, _alternate(16.0, 18.0, 0.2, 3)),
        Scenario("step1_through_lh", "Fig. 10b", 19.5, (("hold", 20.5, 0.3), ("hold", 19.5, 0.3))),
        Scenario("step02_below_lh", "Fig. 11a", 17.0, (("hold", 17.2, 0.3), ("hold", 17.0, 0.3))),
        Scenario(
            "ramp_through_lh",
            "Fig. 11b",
            15.0,
            (("ramp", 20.5, 10.0), ("ramp", 25.0, 40.0), ("hold", 25.0, 0.2)),
        ),
        Scenario(
            "stairs2_above_lh",
            "Fig. 12a",
            30.0,
            tuple(("hold", 30.0 + 2.0 * k, 0.2) for k in range(1, 6)),
        ),
        Scenario(
            "stairs15",
            "Fig. 12b",
            15.0,
            tuple(("hold", r, 0.3) for r in (30.0, 45.0, 60.0, 45.0, 30.0, 15.0)),
        ),
    )
}


def select(name: str) -> list[Scenario]:
    """One scenario by name, or all of them for ``all``."""
    if name == "all":
        return list(SCENARIOS.values())
    if name not in SCENARIOS:
        raise KeyError(f"unknown scenario {name!r}; allowed: {', '.join(SCENARIOS)}, all")
    return [SCENARIOS[name]]
