"""Back-to-back test vectors of an emitted controller, computed by the Python reference.

Two kinds:

* **etc_law vectors**: the state categories of :mod:`etcgen.law.vectors` (region
  Chebyshev centres, points just inside / outside facets, hit-and-run states of every region,
  out-of-domain and NaN/inf states), rounded to float32 as the C receives them. The expected
  (status, region, du) is the bit-exact Python model of the emitted tables
  (:class:`etcgen.law.model.LawModel`); the float reference law's level is stored too,
  so that the C runner also checks the refinement (C level never below the reference's, equal
  on most in-set states).
* **etc_step sequences**: (theta_meas, r) recorded from closed-loop runs of the Python
  reference step on the CT plant over the SIL scenarios, plus fault sequences derived from them
  (NaN/inf and out-of-range samples, outliers, a stuck sensor, references beyond the travel).
  They are replayed open loop, so the expected outputs are the Python step's (float64 UKF,
  bit-exact law model) on exactly those inputs: u, status, the estimate, the law's region, the
  gate's verdict and every sigma point's DT dynamics (where the float32 C takes the other side
  of one of these discontinuities, the runner counts an event instead of comparing values; see
  ``STEP_TOL``).

Everything is seeded: the same artifact and parameters give the same vectors.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from etcgen.config import ThrottleParams
from etcgen.control.step import ControlStep, StepController, artifact_step
from etcgen.law.model import LawModel, c_budget
from etcgen.law.tables import LawTables
from etcgen.law.vectors import CATEGORIES, law_states
from etcgen.synthesis.artifact import ControllerArtifact
from etcgen.synthesis.law import BAD_INPUT, ReferenceLaw

Array = NDArray[np.float64]
#: Seed of the vectors (not the layout-choice seed of law_tables: an independent sample).
VECTOR_SEED = 2026
#: Uniform states in all (per region: UNIFORM_TOTAL / regions, clipped to the range below).
UNIFORM_TOTAL = 8000
PER_REGION = (3, 40)
OTHER_PER_CATEGORY = 1500
#: etc_law: status and region exact; |du - du_model| at most this (the model is bit-exact,
#: so 0 on the host; the margin allows one float32 rounding at 5 V on another FPU).
LAW_DU_TOL = 1e-6
#: uniform in-set states whose C level may differ from the reference's (tightening; the
#: layout is chosen for <= 0.1 % on another sample)
LAW_LEVEL_DIFF_SHARE = 0.005
#: etc_step tolerances against the Python step outside event windows (as tests/control), the
#: speed's also relative: while measurements are gated out the filter predicts open loop and
#: float32 rounding accumulates with |omega|, hence the relative term
STEP_TOL = {"theta_deg": 1e-3, "omega_rad_s": 1e-2, "omega_rel": 1e-3, "u_volt": 1e-3}
STEP_SETTLE = 10  # samples after an event (different region/status/sigma dynamics) not compared
STEP_MAX_EVENT_SHARE = 0.02
#: Budget vectors: the law vectors with the most work, at these shares of their median work
#: (0: a budget of 1, below the first descent).
BUDGET_STATES = 100
BUDGET_SHARES = (0.0, 0.05, 0.3, 0.7, 1.2)
#: ... and of these many, a budget that refuses the descent of their second set.
BUDGET_BETWEEN_SETS = 20
#: Fault sequences checked for the contract only (u finite, within the limits, a documented
#: status): their measurements contradict the model (the plate passes its stop; it does not
#: move under full voltage), so the filter gates them out and predicts open loop, where the
#: float32 C and the float64 reference drift apart without a measurement to pull them back.
CONTRACT_ONLY = ("meas_beyond_travel", "far_ref_from_rest", "far_ref_from_lh")
#: scenarios recorded in closed loop (etcgen/model/scenarios.py), the base of the fault sequences
SEQUENCE_SCENARIOS = (
    "square2_below_lh",
    "step1_through_lh",
    "step02_below_lh",
    "ramp_through_lh",
    "stairs2_above_lh",
    "stairs15",
)


@dataclass(frozen=True)
class LawVectors:
    X: NDArray[np.float32]  # (n, 5) SI xbar
    category: NDArray[np.int32]  # index into CATEGORIES
    level: NDArray[np.int32]  # expected etc_law return (bit-exact model)
    region: NDArray[np.int32]
    du: NDArray[np.float32]
    ref_level: NDArray[np.int32]  # the float reference law's level

    @property
    def n(self) -> int:
        return int(self.X.shape[0])


@dataclass(frozen=True)
class BudgetVectors:
    """etc_law_budgeted calls whose budget stops the search: the model's expectations."""

    X: NDArray[np.float32]  # (n, 5) SI xbar
    budget: NDArray[np.int64]  # work units allowed
    level: NDArray[np.int32]
    region: NDArray[np.int32]
    du: NDArray[np.float32]
    work: NDArray[np.int64]  # expected etc_law_work()
    truncated: NDArray[np.int32]  # expected etc_law_truncated()

    @property
    def n(self) -> int:
        return int(self.X.shape[0])


@dataclass(frozen=True)
class StepSequence:
    name: str
    theta0: float  # etc_init's angle
    meas: NDArray[np.float32]
    ref: NDArray[np.float32]
    u: NDArray[np.float32]
    status: NDArray[np.int32]
    theta_hat: NDArray[np.float32]
    omega_hat: NDArray[np.float32]
    region: NDArray[np.int32]
    accepted: NDArray[np.int32]  # 1: the UKF accepted the measurement
    dynamics: NDArray[np.int32]  # (n, sigma points)
    compare: bool = True  # False: the contract only (see CONTRACT_ONLY)

    @property
    def n(self) -> int:
        return int(self.meas.size)


def law_vectors(art: ControllerArtifact, tables: LawTables, work_budget: int = 0) -> LawVectors:
    """The etc_law vectors of ``art`` with the expectations of the emitted ``tables`` and
    work budget (``firmware.law_work_budget``, 0: none)."""
    rng = np.random.default_rng(VECTOR_SEED)
    per_region = int(np.clip(UNIFORM_TOTAL // max(art.n_regions, 1), *PER_REGION))
    states = law_states(art, rng, per_region=per_region, n_other=OTHER_PER_CATEGORY)
    X32 = np.vstack([states[c] for c in CATEGORIES]).astype(np.float32)
    cat = np.concatenate([np.full(states[c].shape[0], i) for i, c in enumerate(CATEGORIES)])
    X = X32.astype(np.float64)
    got, ref = LawModel(tables, budget=c_budget(work_budget))(X), ReferenceLaw(art)(X)
    return LawVectors(
        X32,
        cat.astype(np.int32),
        got.level.astype(np.int32),
        got.region.astype(np.int32),
        got.du.astype(np.float32),
        ref.level.astype(np.int32),
    )


def budget_vectors(tables: LawTables, law: LawVectors) -> BudgetVectors:
    """etc_law_budgeted vectors: the law vectors with the most work, each at the budgets
    BUDGET_SHARES of their median work (searches stopped before, inside and after the level
    they find), and at one unit less than the set after their first one needs
    (a search stopped between two sets: only the first set pays the tree's descent, the
    second needs its set overhead): every branch of the budget code."""
    good = law.level != BAD_INPUT
    X = law.X[good].astype(np.float64)
    model = LawModel(tables)
    full = model.search(X)
    pick = np.argsort(-full.work, kind="stable")[:BUDGET_STATES]
    X, work = X[pick], full.work[pick]
    ends = full.set_end[pick]
    searched = ends >= 0
    two = np.flatnonzero(searched.sum(axis=1) >= 2)[:BUDGET_BETWEEN_SETS]  # a second set
    first_end = ends[two, np.argmax(searched[two], axis=1)]
    median = float(np.median(work))
    groups = [(X, np.full(X.shape[0], max(1, int(s * median)))) for s in BUDGET_SHARES]
    groups.append((X[two], first_end + model.costs.sets - 1))
    out: list[tuple[NDArray[Any], ...]] = []
    for Xg, budgets in groups:
        for b in np.unique(budgets):
            sel = budgets == b
            model.budget = int(b)
            found = model.search(Xg[sel])
            r, n = found.result, int(sel.sum())
            out.append(
                (Xg[sel], np.full(n, b), r.level, r.region, r.du, found.work, found.truncated)
            )
    cols = [np.concatenate(c) for c in zip(*out, strict=True)]
    return BudgetVectors(
        cols[0].astype(np.float32),
        cols[1].astype(np.int64),
        cols[2].astype(np.int32),
        cols[3].astype(np.int32),
        cols[4].astype(np.float32),
        cols[5].astype(np.int64),
        cols[6].astype(np.int32),
    )


Inputs = tuple[str, Array, Array, float]  # name, theta_meas, r, etc_init's angle


def _faults(name: str, meas: Array, ref: Array, p: ThrottleParams) -> list[Inputs]:
    """Open-loop fault sequences derived from one recording (fixed positions, no randomness
    beyond a seeded generator)."""
    rng = np.random.default_rng(VECTOR_SEED + len(name))
    n, q, sen, tr = meas.size, p.sensor.quantum_deg, p.sensor, p.travel
    bad_m, bad_r = meas.copy(), ref.copy()
    idx = np.arange(n // 4, n, max(n // 12, 1))
    alt = np.arange(idx.size) % 2 == 0
    bad_m[idx[0::3]] = math.nan
    bad_m[idx[1::3]] = np.where(alt[1::3], math.inf, sen.max_deg + 50.0)
    bad_r[idx[2::3]] = np.where(alt[2::3], -math.inf, sen.min_deg - 5.0)
    spikes = meas.copy()
    at = rng.choice(np.arange(10, n), size=max(n // 40, 2), replace=False)
    spikes[at] += rng.choice([-1.0, 1.0], at.size) * q * rng.integers(2, 40, at.size)
    stuck = meas.copy()
    stuck[n // 3 :] = meas[n // 3]
    half = n - n // 2
    beyond = ref.copy()
    beyond[n // 2 :] = np.where(
        np.arange(half) < half // 2, tr.theta_max_deg + 3, tr.theta_min_deg - 3
    )
    # the measurement walks (plausibly fast) to just inside the sensor's range, beyond the
    # travel, and holds there: the estimate leaves the law's input box on both sides
    lo, hi = sen.min_deg + q, sen.max_deg - q
    walk = np.concatenate([np.linspace(meas[0], hi, n // 2), np.linspace(hi, lo, n - n // 2)])
    walk = np.clip(np.round(walk / q) * q, lo, hi)
    # at rest in the LH band, a reference at the far stop: the fallback starts inside the band
    lh = float(np.round(p.spring.theta_LH_deg / q) * q)
    return [
        (f"{name}:bad_input", bad_m, bad_r, float(meas[0])),
        (f"{name}:outliers", spikes, ref, float(meas[0])),
        (f"{name}:stuck_sensor", stuck, ref, float(meas[0])),
        (f"{name}:ref_beyond_travel", meas, beyond, float(meas[0])),
        (f"{name}:meas_beyond_travel", walk, ref, float(meas[0])),
        (
            f"{name}:far_ref_from_rest",
            np.full(n, meas[0]),
            np.full(n, tr.theta_max_deg),
            float(meas[0]),
        ),
        (f"{name}:far_ref_from_lh", np.full(n, lh), np.full(n, tr.theta_max_deg), lh),
        (f"{name}:init_invalid", meas, ref, math.nan),
    ]


def replay(s: ControlStep, name: str, meas: Array, ref: Array, theta0: float) -> StepSequence:
    """The outputs of the Python step ``s`` on the float32-rounded inputs (what the C gets).
    ``s`` carries the law's last region over from the previous sequence, as the C does."""
    m32, r32, t32 = meas.astype(np.float32), ref.astype(np.float32), float(np.float32(theta0))
    s.init(t32)
    rows: list[tuple[float, int, float, float, int, int, list[int]]] = []
    for k in range(m32.size):
        res = s.step(float(m32[k]), float(r32[k]))
        x = s.ukf.x_si
        region = s.law.region  # type: ignore[attr-defined]
        rows.append(
            (
                res.u_volt,
                res.status,
                x[1],
                x[0],
                region,
                int(res.accepted),
                [int(d) for d in s.ukf.last_dynamics],
            )
        )
    u, st, th, om, reg, acc, dyn = zip(*rows, strict=True)
    return StepSequence(
        name,
        t32,
        m32,
        r32,
        np.array(u, np.float32),
        np.array(st, np.int32),
        np.array(th, np.float32),
        np.array(om, np.float32),
        np.array(reg, np.int32),
        np.array(acc, np.int32),
        np.array(dyn, np.int32),
        name.rsplit(":", 1)[-1] not in CONTRACT_ONLY,
    )


def step_sequences(
    art: ControllerArtifact,
    p: ThrottleParams,
    numeric: str,
    scenarios: tuple[str, ...] = SEQUENCE_SCENARIOS,
    with_faults: tuple[str, ...] = ("stairs15",),
) -> list[StepSequence]:
    """Closed-loop recordings of ``scenarios`` and the fault sequences of the recordings named
    in ``with_faults``, replayed in order by one Python step (as the C runner replays them
    with one context)."""
    from etcgen.model.closed_loop import run
    from etcgen.model.scenarios import SCENARIOS

    s = artifact_step(art, numeric, p)
    inputs: list[Inputs] = []
    for name in scenarios:
        rec = run(StepController(s), SCENARIOS[name], p)
        inputs.append((name, rec.theta_meas, rec.r, float(rec.theta_meas[0])))
        if name in with_faults:
            inputs += _faults(name, rec.theta_meas, rec.r, p)
    s.law.region = -1  # type: ignore[attr-defined]  # as etc_law_region() before any call
    return [replay(s, *x) for x in inputs]
