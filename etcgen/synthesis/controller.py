"""The synthesis pipeline (Sec. IV): parameters -> X^I -> X^1..X^N -> controller artifact.

``synthesize`` runs the stages and returns the artifact and a log (seconds, LPs, per-level
statistics: everything that depends on timing or scheduling, which the artifact leaves out).
``cached_synthesis`` keys the artifact by the parameter hash under ``build/controllers``.
"""

from __future__ import annotations

import json
import time
from concurrent.futures import Executor
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from etcgen.config import ConfigError, ThrottleParams
from etcgen.geometry import Polytope, lp_count
from etcgen.synthesis import tasks
from etcgen.synthesis.artifact import (
    ControllerArtifact,
    base_meta,
    load,
    save,
    stack_polytopes,
)
from etcgen.synthesis.augmented import XBAR_NAMES, AugmentedSystem
from etcgen.synthesis.invariant import CONTROL_MARGIN_FRACTION, ZERO_BONUS, InvariantSet
from etcgen.synthesis.invariant import invariant_set as compute_invariant_set
from etcgen.synthesis.levels import INTERVAL_TOL, MEMBER_TOL, Levels, levels
from etcgen.synthesis.progress import Progress

DEFAULT_CACHE = Path("build") / "controllers"
#: Revision of the synthesis algorithm: part of the cache key, so a cached artifact of an older
#: algorithm is never reused. Bump it with every change that changes the artifact.
SYNTHESIS_REVISION = 2
#: The active-dynamics test of the law accepts a cell row violated by at most this (the DT
#: model's own cell tolerance, ``PWAModel.locate``).
CELL_TOL = 1e-9
#: Distinct hyperplanes are counted on rows rounded to this many decimals.
HYPERPLANE_DECIMALS = 9


class SynthesisError(ConfigError):
    """The parameter set admits no controller (names the constraint that fails)."""


def synthesize(
    params: ThrottleParams,
    executor: Executor | None = None,
    progress: Progress | None = None,
) -> tuple[ControllerArtifact, dict[str, Any]]:
    """Run the synthesis of Sec. IV for ``params``; returns (artifact, log)."""
    t0, lp0, rlp0 = time.perf_counter(), lp_count(), tasks.REMOTE_LPS
    if progress is not None:
        progress.note("augmented system (eqs. 19-25)")
    aug = AugmentedSystem(params)
    tasks.register_system(aug)
    check_feasible(aug)
    t_aug = time.perf_counter() - t0
    if progress is not None:
        progress.note("invariant set X^I (eqs. 26-33)")
    xi = compute_invariant_set(aug)
    if not xi.certified or len(xi.pieces) == 0:
        raise SynthesisError(
            "no control-invariant set: X^I could not be certified inside the tracking origin "
            "(design.tracking_error_deg, design.tracking_omega_rad_s); widen it or relax "
            "design.i_a_max_A"
        )
    t_xi = time.perf_counter() - t0 - t_aug
    L = levels(aug, xi, params.design.levels, executor=executor, progress=progress)
    art = build_artifact(aug, xi, L)
    log = {
        "param_hash": params.hash(),
        "artifact_sha256": art.digest(),
        "seconds": {
            "augmented": t_aug,
            "invariant": t_xi,
            "levels": L.stats["seconds"],
            "total": time.perf_counter() - t0,
        },
        "lps": int(lp_count() - lp0 + tasks.REMOTE_LPS - rlp0),
        "invariant": xi.stats,
        "levels": [lev.stats for lev in L.levels],
        "flash": {
            "budget_bytes": int(L.stats["flash_budget_bytes"]),
            "xi_bytes": int(L.stats["flash_xi_bytes"]),
            "estimate_bytes": int(L.stats["flash_bytes"]),
        },
    }
    return art, log


def check_feasible(aug: AugmentedSystem) -> None:
    """Clear errors for parameter sets the synthesis cannot serve (before any long work)."""
    p = aug.params
    need = max(p.current_to_move(t) for t in (p.travel.theta_min_deg, p.travel.theta_max_deg))
    if p.design.i_a_max_A <= need:
        raise SynthesisError(
            f"design.i_a_max_A = {p.design.i_a_max_A} A cannot move the plate: holding it at the "
            f"stops against spring and friction needs {need:.3f} A; allowed: > {need:.3f} A"
        )
    if not aug.dynamics:
        raise SynthesisError("no DT dynamics satisfies the constraints of Sec. IV-A")
    if aug.T0.is_empty():
        raise SynthesisError(
            "the tracking origin T^0 (eq. 27) is empty under the constraints: check "
            "design.tracking_error_deg and design.tracking_omega_rad_s"
        )


def build_artifact(aug: AugmentedSystem, xi: InvariantSet, L: Levels) -> ControllerArtifact:
    """The artifact of a synthesis result: H_i^0 of the certificate (level 0), then the kept
    H_i^z of every level in their selection order (the search order)."""
    regions: list[Polytope] = []
    lev_of, dyn_of, sw_of = [], [], []
    for k in xi.certificate:
        i, H = xi.H0[k]
        regions.append(H.minimal())
        lev_of.append(0)
        dyn_of.append(i)
        sw_of.append(0)
    for lev in L.levels:
        for (i, H), s in zip(lev.H, lev.switches, strict=True):
            regions.append(H)
            lev_of.append(lev.z)
            dyn_of.append(i)
            sw_of.append(s)
    rA, rb, rptr = stack_polytopes(regions)
    xA, xb, xptr = stack_polytopes(list(xi.pieces))
    cA, cb, cptr = stack_polytopes([d.D for d in aug.dynamics])
    arrays: dict[str, NDArray[Any]] = {
        "region_A": rA,
        "region_b": rb,
        "region_ptr": rptr,
        "region_level": np.array(lev_of, dtype=np.int32),
        "region_dynamics": np.array(dyn_of, dtype=np.int32),
        "region_switches": np.array(sw_of, dtype=np.int32),
        "xi_A": xA,
        "xi_b": xb,
        "xi_ptr": xptr,
        "cell_A": cA,
        "cell_b": cb,
        "cell_ptr": cptr,
    }
    return ControllerArtifact(_meta(aug, L, arrays), arrays)


def _meta(aug: AugmentedSystem, L: Levels, arrays: dict[str, Any]) -> dict[str, Any]:
    p, model = aug.params, aug.model
    lev = arrays["region_level"]
    rows = np.column_stack([arrays["region_A"], arrays["region_b"]])
    distinct = np.unique(np.round(rows, HYPERPLANE_DECIMALS), axis=0).shape[0]
    used = sorted({int(i) for i in arrays["region_dynamics"]})
    lo = np.append(model.box_lo_si[:4], p.travel.theta_min_deg)
    hi = np.append(model.box_hi_si[:4], p.travel.theta_max_deg)
    return {
        **base_meta(),
        "param_hash": p.hash(),
        "params": p.to_dict(),
        "xbar": list(XBAR_NAMES),
        "xbar_si_units": ["rad/s", "deg", "N m", "V", "deg"],
        "scale": [*model.scale.tolist(), 1.0],
        "input_box_si": {"lo": lo.tolist(), "hi": hi.tolist()},
        "margins": {
            "target_margin": p.design.target_margin,
            "i_a_max_A": p.design.i_a_max_A,
            "omega_max_rad_s": p.design.omega_max_rad_s,
        },
        "law": {
            "interval_tol": INTERVAL_TOL,
            "xi_member_tol": MEMBER_TOL,
            "cell_tol": CELL_TOL,
            "zero_margin_fraction": CONTROL_MARGIN_FRACTION,
            "zero_bonus": ZERO_BONUS,
            "rule": "level 0 if in X^I (du = 0 if feasible with margin), else the first level "
            "with a non-empty interval; widest interval's midpoint; ties to the earlier region; "
            "the region's dynamics must be the active one (lower cell index wins a tie)",
        },
        "dynamics": [d.name for d in aug.dynamics],
        "dynamics_used": len(used),
        "levels_requested": p.design.levels,
        "levels_reached": L.n_levels,
        "regions_per_level": [int((lev == z).sum()) for z in range(L.n_levels + 1)],
        "regions": int(lev.shape[0]),
        "row_refs": int(rows.shape[0]),
        "distinct_hyperplanes": int(distinct),
        "xi_pieces": int(arrays["xi_ptr"].shape[0] - 1),
        "invariance_certified": True,
    }


# ---- cache -------------------------------------------------------------------------------------


def cache_path(params: ThrottleParams, cache_dir: str | Path = DEFAULT_CACHE) -> Path:
    key = params.synthesis_hash(synthesis=SYNTHESIS_REVISION)
    return Path(cache_dir) / f"controller-{key}.npz"


def cached_synthesis(
    params: ThrottleParams,
    cache_dir: str | Path = DEFAULT_CACHE,
    executor: Executor | None = None,
    progress: Progress | None = None,
    force: bool = False,
) -> tuple[ControllerArtifact, Path, bool]:
    """The artifact of ``params`` from the cache, or synthesised and cached (with its
    sidecar log ``*.log.json``). Returns (artifact, path, reused)."""
    path = cache_path(params, cache_dir)
    if path.exists() and not force:
        return load(path), path, True
    art, log = synthesize(params, executor, progress)
    save(art, path)
    path.with_suffix(".log.json").write_text(json.dumps(log, indent=1, sort_keys=True) + "\n")
    return art, path, False
