"""The paper's experiments (Sec. V, Figs. 10-12) as small reference definitions.

A scenario is a list of segments; each segment holds a reference (``("hold", r, seconds)``) or
ramps it linearly (``("ramp", r_end, slope_deg_s)``). The plate starts at rest at the first
reference, held for ``LEAD_S`` before the first change. Copy one to define your own.

``BEYOND_PAPER`` holds references the paper does not name (large steps, stop to
stop, sub-quantum steps through limp-home): ``etcgen sil --scenario beyond`` and
``benchmarks/bench_beyond.py`` run them; no test asserts the paper's figures on them.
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


BEYOND_PAPER: dict[str, Scenario] = {
    s.name: s
    for s in (
        Scenario("step50", "-", 20.0, (("hold", 70.0, 0.4), ("hold", 20.0, 0.4))),
        Scenario(
            "steps25_50",
            "-",
            30.0,
            (("hold", 55.0, 0.3), ("hold", 30.0, 0.3), ("hold", 80.0, 0.4), ("hold", 60.0, 0.3)),
        ),
        Scenario(
            "stop_to_stop",
            "-",
            14.0,
            (
                ("hold", 12.8, 0.3),
                ("hold", 13.5, 0.3),
                ("hold", 103.4, 0.4),
                ("hold", 102.0, 0.3),
                ("hold", 12.8, 0.5),
            ),
        ),
        Scenario(
            "lh_crossing_02",
            "-",
            19.9,
            (("hold", 20.1, 0.3), ("hold", 19.9, 0.3), ("hold", 20.05, 0.3), ("hold", 19.95, 0.3)),
        ),
        Scenario(
            "quantum_steps",
            "-",
            40.0,
            (("hold", 40.11, 0.3), ("hold", 40.0, 0.3), ("hold", 40.3, 0.3)),
        ),
    )
}


def select(name: str) -> list[Scenario]:
    """One scenario by name (of ``SCENARIOS`` or ``BEYOND_PAPER``), all of the paper's for
    ``all``, or all of ``BEYOND_PAPER`` for ``beyond``."""
    if name == "all":
        return list(SCENARIOS.values())
    if name == "beyond":
        return list(BEYOND_PAPER.values())
    known = {**SCENARIOS, **BEYOND_PAPER}
    if name not in known:
        raise KeyError(f"unknown scenario {name!r}; allowed: {', '.join(known)}, all, beyond")
    return [known[name]]
