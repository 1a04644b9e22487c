"""The worst case of etc_step in the firmware: adversarial states through etc_law and etc_step
from a set context, bad inputs, per-operation costs fitted on those calls
(``etcgen.law.cost.fit_costs``), the static bound of a complete etc_law search priced with
them, the work budget's bound, an exact trace cross-check of the SysTick counts, the image's
size and stack depth, the time at every MCU profile; and its text for ``etcgen pil``."""

from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from etcgen.bench.pil.build import build_firmware
from etcgen.bench.pil.elf import image_size, stack_depth
from etcgen.bench.pil.session import (
    INSTRUCTIONS_PER_TICK,
    PilSession,
    frame,
    run_scenarios,
    trace_instructions,
)
from etcgen.config import ThrottleParams
from etcgen.control.governor import governor_step_deg

#: SysTick resolution: a measured count may be short by up to one tick.
RESOLUTION = INSTRUCTIONS_PER_TICK


@dataclass(frozen=True)
class AdversarialSizes:
    """How many states of each kind the worst-case run pushes through the firmware."""

    per_region: int = 2  # hit-and-run samples per region of level N
    other: int = 400  # near facets (in and out), outside, bad inputs
    steps: int = 600  # of the good states, also through etc_step
    deep_leaves: int = 200  # the index's worst leaves whose cell centres are pushed through


def adversarial_states(
    art: Any, deep: NDArray[np.float64], rng: np.random.Generator, n: AdversarialSizes
) -> dict[str, NDArray[np.float64]]:
    """SI states by kind: near facets (1e-6 .. 1e-3 inside and outside), in the regions of
    level N, outside the covered set, the deepest sub-cells of every leaf (``deep``), corners
    of the input box, non-finite and out-of-range components."""
    from etcgen.law import vectors as lv

    top = int(art.arrays["region_level"].max(initial=0))
    uni = lv.uniform_states(art, n.per_region, rng)
    lo, hi = (np.asarray(art.meta["input_box_si"][k], dtype=float) for k in ("lo", "hi"))
    corners = np.array([[(lo, hi)[(i >> j) & 1][j] for j in range(lo.size)] for i in range(32)])
    base = np.vstack(list(uni.values()))
    return {
        "facet_in": lv.facet_states(art, n.other, rng, -1.0),
        "facet_out": lv.facet_states(art, n.other, rng, 1.0),
        f"level_{top}": uni[top],
        "outside": lv.outside_states(art, n.other, rng),
        "deepest": np.clip(deep, lo, hi) if deep.size else deep.reshape(0, lo.size),
        "box_corners": corners,
        "nonfinite": lv.nonfinite_states(base, max(1, n.other // 4), rng),
        "out_of_range": lv.out_of_range_states(art, base, max(1, n.other // 4), rng),
    }


def bad_step_inputs(p: ThrottleParams) -> list[tuple[float, float]]:
    """(theta_meas, ref) pairs etc_step must reject: NaN, inf, beyond the sensor range."""
    lo, hi = p.sensor.min_deg, p.sensor.max_deg
    nan, inf = float("nan"), float("inf")
    good = 0.5 * (lo + hi)
    beyond = float(np.nextafter(np.float32(hi), np.float32(np.inf)))
    pairs = [(nan, good), (good, nan), (inf, good), (good, -inf), (-inf, inf)]
    return [*pairs, (hi + 1.0, good), (good, lo - 1.0), (beyond, good)]


def _law_calls(
    session: PilSession, X: NDArray[np.float64]
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """(instructions, status) of etc_law on every state."""
    runs = [session.law(x) for x in X]
    return (
        np.array([r[2] for r in runs], dtype=np.int64),
        np.array([r[1] for r in runs], dtype=np.int64),
    )


def _step_runs(session: PilSession, X: NDArray[np.float64], m_f_scale: float) -> NDArray[np.int64]:
    """etc_step instructions from contexts whose law input is (about) each state."""
    out = []
    for x in X:
        z = [x[0], x[1], x[2] * m_f_scale]
        out.append(session.state_step(z, float(x[3]), float(x[4]), float(x[1]), float(x[4]))[2])
    return np.array(out, dtype=np.int64)


def _figures(ins: Any) -> dict[str, Any]:
    a = np.asarray(ins, dtype=np.int64)
    if a.size == 0:
        return {"n": 0, "median": 0.0, "worst": 0}
    return {"n": int(a.size), "median": float(np.median(a)), "worst": int(a.max())}


@dataclass
class _Measured:
    """The adversarial measurements of one firmware."""

    states: dict[str, NDArray[np.float64]]
    law: NDArray[np.int64]  # per state of the concatenated kinds
    steps: NDArray[np.int64]  # etc_step of the heaviest good law states
    step_law: NDArray[np.int64]  # etc_law of those states
    governable: NDArray[np.bool_]  # the step may call etc_law twice (governor, etc_step.c 5.)
    bad_steps: NDArray[np.int64]
    law_calls: int  # etc_law calls an etc_step makes at most


def _measure(
    session: PilSession,
    states: dict[str, NDArray[np.float64]],
    p: ThrottleParams,
    n_steps: int,
    e_gov: float,
) -> _Measured:
    X = np.vstack(list(states.values()))
    law, status = _law_calls(session, X)
    good = np.flatnonzero(np.all(np.isfinite(X), axis=1))
    pick = good[np.argsort(-law[good], kind="stable")[:n_steps]]
    steps = _step_runs(session, X[pick], p.design.m_f_scale)
    # the step's estimate is the state itself (theta_meas = theta^): the governor can ask the
    # law a second time where the law is outside and r_f lies farther than e_gov
    far = np.abs(X[pick, 4] - X[pick, 1]) > e_gov
    governable = (status[pick] < 0) & far & (e_gov > 0.0)
    bad = [session.state_step([0.0, th, 0.0], 0.0, r, th, r)[2] for th, r in bad_step_inputs(p)]
    return _Measured(
        states,
        law,
        steps,
        law[pick],
        governable,
        np.array(bad, dtype=np.int64),
        2 if e_gov > 0.0 else 1,
    )


def _cross_check(elf: Path, X: NDArray[np.float64], measured: NDArray[np.int64]) -> dict[str, Any]:
    """Exact traced instructions of etc_law on a few states against the SysTick counts."""
    frames = [frame(0x05, struct.pack("<5f", *[float(v) for v in x])) for x in X]
    exact = np.array(trace_instructions(elf, frames, "etc_law"), dtype=np.int64)
    diff = measured - exact
    return {
        "states": int(X.shape[0]),
        "exact": exact.tolist(),
        "systick": measured.tolist(),
        "max_abs_difference": int(np.abs(diff).max(initial=0)),
        "agrees": bool(exact.size == X.shape[0] and np.all(np.abs(diff) <= RESOLUTION)),
    }


def worst_case_report(
    p: ThrottleParams,
    art: Any,
    controller_dir: Path,
    out_dir: Path,
    scenarios: list[Any],
    sizes: AdversarialSizes | None = None,
    seed: int = 7,
) -> dict[str, Any]:
    """Everything `etcgen check --instructions FILE` and the budget test need: scenario and
    adversarial instructions of etc_law and etc_step, per-operation costs measured on them,
    the static bound of a complete etc_law search (the index's, at the fitted costs), an
    exact trace cross-check, image size and stack depth, the time at every MCU profile."""
    from etcgen.law.cost import count_ops, fit_costs, static_bound
    from etcgen.law.model import c_budget
    from etcgen.law.tables import build_tables

    n = sizes or AdversarialSizes()
    t = build_tables(art, "fixed")
    budget = c_budget(p.firmware.law_work_budget)
    elf = build_firmware(p, out_dir, controller_dir)
    states = adversarial_states(art, np.zeros((0, 5)), np.random.default_rng(seed), n)
    X = np.vstack(list(states.values()))
    with PilSession(elf) as session:
        costs = fit_costs(count_ops(t, X, budget), _law_calls(session, X)[0])
        first = static_bound(t, costs, deep=n.deep_leaves)
        deep = np.array(first["deep_states"], dtype=float).reshape(-1, 5)
        states["deepest"] = np.clip(
            deep, *[np.asarray(art.meta["input_box_si"][k]) for k in ("lo", "hi")]
        )
        m = _measure(session, states, p, n.steps, governor_step_deg(art))
        runs, _, every = run_scenarios(session, scenarios, ["optimal"], p)
    X = np.vstack(list(states.values()))
    counts = count_ops(t, X, budget)
    costs = fit_costs(counts, m.law)
    box = static_bound(t, costs)
    top = np.argsort(-m.law, kind="stable")[:4]
    return _assemble(
        elf,
        runs,
        every.get("optimal", []),
        m,
        costs,
        box,
        budget_bound(t, admissible_costs(costs, counts, m.law), budget, m.law_calls),
        _cross_check(elf, X[top], m.law[top]),
    )


def admissible_costs(fitted: Any, counts: dict[str, Any], measured: NDArray[Any]) -> list[Any]:
    """The per-operation cost models that bound every measured etc_law call (within the
    icount resolution): the one fitted to these calls, and the shipped
    ``law_cost.DEFAULT_COSTS`` (the units the C code charges) where it bounds them too. Both
    are models of the same calls; the non-negative least-squares fit shares the cost of
    operations that always occur together (a node descent and its coordinate tests) unevenly,
    so its ratio to the units can be far from 1 although the prices agree."""
    from etcgen.law.cost import DEFAULT_COSTS

    out = [fitted]
    if np.all(DEFAULT_COSTS.price(counts) + RESOLUTION >= measured):
        out.append(DEFAULT_COSTS)
    return out


def budget_bound(t: Any, models: list[Any], budget: int, calls: int) -> dict[str, Any]:
    """The most instructions the law's searches of one etc_step can take under the work budget
    (shared by its ``calls`` etc_law calls): each call's fixed part and set overheads, plus the
    budget priced at the largest ratio of a per-operation cost to the work units the C code
    charges for it (etcgen/law/cost.py: the units are the default costs). Every model
    in ``models`` bounds the measured calls (``admissible_costs``); the smallest bound is
    taken, and its model named."""
    from etcgen.law.cost import DEFAULT_COSTS, work_costs

    units = work_costs(t)
    ops = ("nodes", "candidates", "coords", "box_pass", "rows")

    priced = ops if units.sets == 0 else ("sets", *ops)  # sets inside the budget's units

    def bound(costs: Any) -> tuple[int, int, float, Any]:  # (instructions, per call, ratio, costs)
        ratio = max(getattr(costs, op) / max(getattr(units, op), 1) for op in priced)
        per_call = costs.fixed + (costs.sets * len(t.index.sets) if units.sets == 0 else 0)
        return calls * per_call + int(np.ceil(ratio * budget)), per_call, ratio, costs

    total, per_call, ratio, costs = min((bound(c) for c in models), key=lambda b: b[0])
    return {
        "budget": budget,
        "units": {op: getattr(units, op) for op in ("sets", *ops)},
        "costs": "shipped" if costs is DEFAULT_COSTS else "fitted",
        "largest_cost_ratio": ratio,
        "calls": calls,
        "etc_law": total - (calls - 1) * per_call,
        "instructions": total,
    }


def _assemble(
    elf: Path,
    runs: list[dict[str, Any]],
    scenario_steps: list[int],
    m: _Measured,
    costs: Any,
    box: dict[str, Any],
    budgeted: dict[str, Any],
    cross: dict[str, Any],
) -> dict[str, Any]:
    from etcgen.codegen.mcu import load_profiles

    kinds, start = {}, 0
    for name, X in m.states.items():
        kinds[name] = _figures(m.law[start : start + X.shape[0]])
        start += X.shape[0]
    # etc_step beyond its etc_law, on steps that call the law once
    once = ~m.governable if (~m.governable).any() else np.ones_like(m.governable)
    step_rest = int(np.max((m.steps - m.step_law)[once], initial=0))
    law_bound = int(box["instructions"])
    step_law = min(m.law_calls * law_bound, int(budgeted["instructions"]))
    adv_step = int(max(m.steps.max(initial=0), m.bad_steps.max(initial=0)))
    figures = {
        "scenario_worst": int(max(scenario_steps, default=0)),
        "adversarial_worst": adv_step,
        "static_bound": step_law + step_rest,
    }
    worst = max(figures.values()) + RESOLUTION
    return {
        "worst_instructions": worst,
        "worst_of": figures,
        "elf": str(elf),
        "resolution_instructions": RESOLUTION,
        "scenarios": {"runs": runs, "etc_step": _figures(scenario_steps)},
        "adversarial": {
            "etc_law": {"all": _figures(m.law), "per_kind": kinds},
            "etc_step": _figures(m.steps),
            "etc_step_bad_input": _figures(m.bad_steps),
            "etc_step_beyond_law_worst": step_rest,
            "etc_step_governed_calls": int(m.governable.sum()),
        },
        "static_bound": {
            "etc_law": min(law_bound, int(budgeted["etc_law"])),
            "etc_step": step_law + step_rest,
            "law_calls_per_step": m.law_calls,
            "complete_search": box,
            "work_budget": budgeted,
            "note": "etc_step = the smaller of the complete search's bound x the law calls a "
            "step makes at most (2 with the reference governor) and the work budget's bound, + "
            "the most etc_step measured beyond its etc_law",
        },
        "costs": costs.as_dict(),
        "cross_check": cross,
        "size": image_size(elf),
        "stack": stack_depth(elf, "etc_step"),
        "stack_image": stack_depth(elf, "etc_reset_handler"),
        "at_mcu": {
            prof.name: {
                "ms": 1e3 * prof.seconds(worst),
                "budget_ms": 0.4,
                "instruction_budget": prof.instruction_budget,
                "fits": prof.seconds(worst) <= 0.4e-3,
            }
            for prof in load_profiles().values()
        },
    }


def pil_text(out: dict[str, Any]) -> str:
    """What ``etcgen pil`` prints of its result: per run the settling and instructions per step;
    with the worst-case report, the bounds, the image's size and stack, the time per MCU."""
    lines = []
    for r in out["runs"]:
        settle = max((s["settling_s"] for s in r["steps"]), default=0.0)
        lines.append(
            f"{r['scenario']:<18} {r['controller']:<4} worst settling {1e3 * settle:5.1f} ms, "
            f"instructions per step median {r['instructions_median']:.0f}, "
            f"worst {r['instructions_worst']}"
        )
    if "worst_of" in out:
        adv = out["adversarial"]
        w = out["worst_of"]
        lines.append(
            f"etc_step worst: scenarios {w['scenario_worst']}, adversarial {w['adversarial_worst']}"
            f", static bound {w['static_bound']} (etc_law {out['static_bound']['etc_law']}); "
            f"adversarial etc_law median {adv['etc_law']['all']['median']:.0f}, worst "
            f"{adv['etc_law']['all']['worst']}"
        )
        size, st = out["size"], out["stack"]
        lines.append(
            f"image flash {size['image']['flash']} B, RAM {size['image']['ram']} B; controller "
            f"flash {size['controller']['flash']} B, RAM {size['controller']['ram']} B; stack of "
            f"etc_step {st['bytes']} B ({'ok' if st['fits'] else 'OVER or unbounded'})"
        )
        for mcu, v in out["at_mcu"].items():
            ok = "ok" if v["fits"] else "OVER BUDGET"
            lines.append(
                f"  {mcu}: {out['worst_instructions']} instructions = {v['ms']:.3f} ms ({ok})"
            )
    return "\n".join(lines)
