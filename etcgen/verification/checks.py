"""Checks of a controller artifact against the DT PWA model (what `etcgen verify` runs).

Every check drives the reference law (:class:`etcgen.synthesis.law.ReferenceLaw`, which reads
only the artifact) on the DT model of the artifact's own parameters and counts failures:

- ``invariance``: states of X^I (hit-and-run per piece, plus points near the facets): the law
  stays at level 0, its du meets every constraint and the successor lies in X^I.
- ``closed_loop``: from sampled states of level z the law reaches X^I in exactly z steps (the
  level drops by one each step), then stays 200 steps; no constraint violated.
- ``rest_coverage``: on an r grid, resting states at r +- d for every d <= 2 deg lie within
  level N; the largest covered step from rest per r.
- ``resting_in_xi``: resting equilibria theta = r on an r grid lie in X^I.
- ``prefilter``: DT closed loop with the paper's prefilter for steps up to 15 deg from rest
  never leaves the covered set and settles in X^I (``with_governor``: the same loop with the
  step's reference governor, reported beside it).
- ``optimality``: the MILP minimum steps (etcgen.verification.milp) against the table level.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from etcgen.config import stored_params
from etcgen.control.governor import (
    governed_reference,
    governor_step_deg,
    largest_rest_step_deg,
    off_lh_edges,
)
from etcgen.control.prefilter import Prefilter
from etcgen.geometry import Polytope
from etcgen.synthesis.artifact import ControllerArtifact
from etcgen.synthesis.augmented import I_R, I_TH, I_UP, I_W, NXB, AugmentedSystem
from etcgen.synthesis.law import OUTSIDE, ReferenceLaw
from etcgen.verification.milp import (
    FEASIBLE,
    INFEASIBLE,
    UNKNOWN,
    Target,
    plan_reaches,
    reachable_within,
)

Array = NDArray[np.float64]

#: Slack on the constraints of Sec. IV-A when checking a law's input (V, A, rad/s, deg).
CONSTRAINT_SLACK = 1e-9
#: Membership slack for "successor in X^I" (internal units).
XI_SLACK = 1e-7
STAY_STEPS = 200
REST_GRID_DEG = 0.05
REST_STEP_DEG = 2.0
PREFILTER_STEPS_DEG = (0.2, 1.0, 2.0, 5.0, 10.0, 15.0)
PREFILTER_SAMPLES = 80  # 400 ms
#: States of the optimality check lie this far inside their region (internal units).
INTERIOR_DEPTH = 1e-6
#: HiGHS time limit per MILP of the optimality check (a timeout counts as "unknown").
MILP_CHECK_TIME_S = 30.0
#: The MILP formulation of the check (etcgen.verification.milp): the convex hull, whose
#: relaxation proves "not in z - 1 steps" far faster than big-M (benchmarks/bench_milp.py).
MILP_FORMULATION = "hull"


@dataclass
class Verifier:
    """The artifact, its law, and the DT model it was synthesised on."""

    art: ControllerArtifact
    aug: AugmentedSystem = field(init=False)
    law: ReferenceLaw = field(init=False)
    xi: list[Polytope] = field(init=False)

    def __post_init__(self) -> None:
        self.aug = AugmentedSystem(stored_params(self.art.meta["params"]))
        self.law = ReferenceLaw(self.art)
        self.xi = self.art.xi_pieces()

    # ---- helpers ------------------------------------------------------------------------
    def to_si(self, X: Array) -> Array:
        return self.aug.to_si(X)

    def in_xi(self, X: Array) -> NDArray[np.bool_]:
        out = np.zeros(X.shape[0], dtype=bool)
        for P in self.xi:
            out |= P.contains_points(X, XI_SLACK)
        return out

    def successor_in_target(self, X: Array, du: Array, level: NDArray[Any]) -> NDArray[np.bool_]:
        """For internal states X of law levels ``level`` >= 0 with inputs du: the DT successor
        lies in the level z-1 set (X^I for z <= 1)."""
        succ = self.aug.step(X, du)
        nxt = self.law(self.to_si(succ)).level
        return np.where(level <= 1, self.in_xi(succ), (nxt >= 0) & (nxt <= level - 1))

    def constraints_ok(self, X: Array, du: Array) -> NDArray[np.bool_]:
        """Sec. IV-A constraints (design limits) for internal states X and inputs du."""
        p, m = self.aug.params, self.aug.params.motor
        x = self.to_si(X)
        u = x[:, I_UP] + du
        i_a = (m.K_ch * u - m.K_v_V_s_per_rad * x[:, I_W]) / m.R_a_ohm  # eq. (8)
        s = CONSTRAINT_SLACK
        ok = np.abs(i_a) <= p.design.i_a_max_A + s
        ok &= np.abs(u) <= p.limits.u_max_V + s
        ok &= np.abs(du) <= p.limits.du_max_V + s
        ok &= np.abs(x[:, I_W]) <= p.design.omega_max_rad_s + s
        t = p.travel
        for k in (I_TH, I_R):
            ok &= (x[:, k] >= t.theta_min_deg - s) & (x[:, k] <= t.theta_max_deg + s)
        return ok

    def apply(self, X: Array) -> tuple[Array, NDArray[np.intp]]:
        """du and level of the law for internal states X."""
        res = self.law(self.to_si(X))
        return res.du, res.level

    # ---- samples ------------------------------------------------------------------------
    def sample_region(self, k: int, n: int, rng: np.random.Generator) -> Array:
        """n states (internal xbar) of the projection of region k (hit-and-run in H)."""
        H = self.art.region(k)
        try:
            return H.sample_hit_and_run(n, rng, burn_in=30, thin=3, n_chains=8)[:, :NXB]
        except ValueError:
            return H.chebyshev()[0][None, :NXB]

    def sample_xi(self, n: int, rng: np.random.Generator) -> Array:
        """Hit-and-run samples per X^I piece and points just inside its facets."""
        per = max(2, n // (2 * len(self.xi)))
        out = []
        for P in self.xi:
            S = P.sample_hit_and_run(per, rng, burn_in=30, thin=3, n_chains=8)
            c = P.chebyshev()[0]
            # near facets: from the centre towards random samples, to 1e-6 of the boundary
            D = S - c
            AD = D @ P.A.T
            slack = P.b - P.A @ c
            with np.errstate(divide="ignore", invalid="ignore"):
                t = np.min(np.where(AD > 0, slack / AD, np.inf), axis=1)
            near = c + D * (t - 1e-6 / np.maximum(np.linalg.norm(D, axis=1), 1e-12))[:, None]
            out += [S, near[np.isfinite(near).all(axis=1)]]
        return np.vstack(out)[:n]

    def resting(self, theta: Array, r: Array) -> Array:
        rows = [self.aug.resting_state(t, q) for t, q in zip(theta, r, strict=True)]
        return np.array(rows).reshape(-1, NXB)

    # ---- checks -------------------------------------------------------------------------
    def invariance(self, n: int = 10000, seed: int = 1) -> dict[str, Any]:
        X = self.sample_xi(n, np.random.default_rng(seed))
        X = X[self.in_xi(X)]
        du, lev = self.apply(X)
        at0 = lev == 0
        ok = at0 & self.constraints_ok(X, du)
        succ = self.aug.step(X[ok], du[ok])
        ins = self.in_xi(succ)
        return {
            "states": int(X.shape[0]),
            "not_level_0": int((~at0).sum()),
            "constraint_violations": int((at0 & ~self.constraints_ok(X, du)).sum()),
            "successor_outside_xi": int((~ins).sum()),
            "passed": bool(at0.all() and ins.all() and ok.all()),
        }

    def closed_loop(self, per_level: int = 500, seed: int = 2) -> dict[str, Any]:
        rng = np.random.default_rng(seed)
        rows = []
        fails = 0
        for z in range(1, self.art.n_levels + 1):
            ks = self.art.regions_of_level(z)
            per = max(1, per_level // max(1, ks.size))
            X = np.vstack([self.sample_region(int(k), per, rng) for k in ks])
            _, lev = self.apply(X)
            X = X[lev == z]  # stratified by the law's level
            bad_drop = viol = left = faster = 0
            alive = np.ones(X.shape[0], dtype=bool)
            for step in range(z + STAY_STEPS):
                du, lev = self.apply(X)
                want = max(z - step, 0)  # z, z-1, ..., 1, then 0 (in X^I) for good
                wrong = alive & (lev != want)
                early = wrong & (lev >= 0) & (lev < want)  # faster than the table: a state
                # whose lower level was dropped (coverage loss), not a failure of the law
                faster += int(early.sum())
                alive &= ~early
                wrong &= ~early
                bad_drop += int((wrong & (step < z)).sum())
                left += int((wrong & (step >= z)).sum())
                alive &= ~wrong
                v = alive & ~self.constraints_ok(X, np.nan_to_num(du))
                viol += int(v.sum())
                alive &= ~v
                X = self.aug.step(X, np.nan_to_num(du))
            late = int((alive & ~self.in_xi(X)).sum())
            failed = bad_drop + viol + late + left
            fails += failed
            rows.append(
                {
                    "level": z,
                    "states": int(X.shape[0]),
                    "level_not_decreasing": bad_drop,
                    "faster_than_table": faster,
                    "left_xi": left,
                    "constraint_violations": viol,
                    "not_in_xi_at_end": late,
                }
            )
        return {"per_level": rows, "passed": fails == 0}

    def rest_coverage(self, n_r: int = 25, max_step: float = REST_STEP_DEG) -> dict[str, Any]:
        """Rest steps toward r on an r grid over the references the step passes to the law
        (the travel less ``prefilter.stop_inset_deg``); the starts span the whole travel."""
        t = self.aug.params.travel
        pf = Prefilter.from_params(self.aug.params)
        rs = np.linspace(pf.r_min_deg, pf.r_max_deg, n_r)
        ds = np.arange(REST_GRID_DEG, max_step + 1e-9, REST_GRID_DEG)
        gaps = []
        largest = []
        for r in rs:
            row = {"r_deg": float(r)}
            for side, name in ((1.0, "up"), (-1.0, "down")):
                th0 = r - side * ds  # start angle; the step is r - th0 = side * d
                inside = (th0 >= t.theta_min_deg) & (th0 <= t.theta_max_deg)
                inside &= off_lh_edges(self.aug.params, th0)
                X = self.resting(th0[inside], np.full(inside.sum(), r))
                _, lev = self.apply(X)
                miss = ds[inside][lev < 0]
                if miss.size:
                    gaps.append({"r_deg": float(r), "direction": name, "step_deg": float(miss[0])})
                row[name] = float(self._largest(r, side))
            largest.append(row)
        return {
            "r_grid": n_r,
            "r_range_deg": [pf.r_min_deg, pf.r_max_deg],
            "uncovered": gaps,
            "largest_step": largest,
            "passed": not gaps,
        }

    def _largest(self, r: float, side: float, limit: float = 30.0) -> float:
        """Largest d on the 0.05 deg grid with every rest step d' <= d covered (towards r)."""
        return largest_rest_step_deg(self.aug, self.law, r, side, limit)

    def resting_in_xi(self, n_r: int = 60) -> dict[str, Any]:
        t = self.aug.params.travel
        rs = np.linspace(t.theta_min_deg, t.theta_max_deg, n_r)
        X = self.resting(rs, rs)
        ins = self.in_xi(X)
        lh = self.aug.params.spring.theta_LH_deg
        return {
            "r_grid": n_r,
            "outside": [float(r) for r in rs[~ins]],
            "below_lh_in": int(ins[rs < lh].sum()),
            "above_lh_in": int(ins[rs > lh].sum()),
            "passed": bool(ins.all()),
        }

    def prefilter(self, n_r: int = 12) -> dict[str, Any]:
        """Steps of PREFILTER_STEPS_DEG up and down from rest on an r grid, DT closed loop."""
        p = self.aug.params
        t = p.travel
        pf = Prefilter.from_params(p)
        starts, refs = [], []
        for th in np.linspace(t.theta_min_deg, t.theta_max_deg, n_r):
            for d in PREFILTER_STEPS_DEG:
                for s in (1.0, -1.0):
                    if t.theta_min_deg <= th + s * d <= t.theta_max_deg:
                        starts.append(th)
                        refs.append(th + s * d)
        th0 = np.array(starts)
        r = np.array([pf.clamp(x) for x in refs])  # as the step clamps them
        outside, settled, _ = self._prefilter_loop(pf, th0, r, 0.0)
        e_gov = governor_step_deg(self.art)
        uncovered, settled_gov, governed = self._prefilter_loop(pf, th0, r, e_gov)
        return {
            "steps": int(th0.size),
            "left_covered_set": int(outside.sum()),
            "not_in_xi_after_400_ms": int((~settled).sum()),
            "worst": _runs(th0[outside], r[outside]),
            "with_governor": {
                "e_gov_deg": e_gov,
                "governed_samples": governed,
                "left_covered_set": int(uncovered.sum()),
                "not_in_xi_after_400_ms": int((~settled_gov).sum()),
                "worst": _runs(th0[uncovered], r[uncovered]),
            },
            "passed": bool(not outside.any() and settled.all()),
        }

    def _prefilter_loop(
        self, pf: Prefilter, th0: Array, r: Array, e_gov: float
    ) -> tuple[NDArray[np.bool_], NDArray[np.bool_], int]:
        """DT closed loop from rest at th0 towards r through the prefilter (and its rest snap):
        which runs left the covered set, which are in X^I after PREFILTER_SAMPLES, and how many
        samples the governor answered. With e_gov > 0 a state outside is asked once more at
        the governed reference (etcgen.control.governor, as the step does); du = 0 where
        neither answers (the fallback's place)."""
        X = self.resting(th0, th0)  # at rest at the old reference
        rf = np.array([pf.clamp(x) for x in th0])  # Prefilter.reset
        outside = np.zeros(th0.size, dtype=bool)
        governed = 0
        for _ in range(PREFILTER_SAMPLES):
            rf = pf.alpha * rf + (1 - pf.alpha) * r if pf.enabled else r
            at_rest = np.abs(X[:, I_W]) <= pf.snap_omega  # the rest snap (control/prefilter.py)
            rf = np.where((np.abs(r - rf) <= pf.snap_deg) & at_rest & (pf.snap_deg > 0), r, rf)
            X[:, I_R] = rf
            du, lev = self.apply(X)
            gov: dict[int, float] = {}  # the step's governor (theta is not scaled internally)
            for i in np.flatnonzero(lev == OUTSIDE):
                g = governed_reference(float(X[i, I_TH]), float(rf[i]), e_gov)
                if g is not None:
                    gov[int(i)] = pf.clamp(g)
            if gov:
                ask = np.fromiter(gov, dtype=np.intp)
                G = X[ask].copy()
                G[:, I_R] = list(gov.values())
                du_g, lev_g = self.apply(G)
                du[ask], lev[ask] = du_g, lev_g
                governed += int((lev_g >= 0).sum())
            outside |= lev == OUTSIDE
            X = self.aug.step(X, np.where(lev >= 0, du, 0.0))
        X[:, I_R] = r
        return outside, self.in_xi(X), governed

    def dynamics_used(self) -> dict[str, Any]:
        used = set(int(i) for i in self.art.arrays["region_dynamics"])
        names = self.art.meta["dynamics"]
        unused = [names[i] for i in range(len(names)) if i not in used]
        return {"dynamics": len(names), "used": len(used), "unused": unused}

    def optimality(
        self,
        n: int = 300,
        seed: int = 3,
        time_limit_s: float = MILP_CHECK_TIME_S,
        max_level: int | None = None,
    ) -> dict[str, Any]:
        """MILP (independent of the synthesis) against the table level z, for states stratified
        over levels 1..N, >= INTERIOR_DEPTH inside their region: X^I must be reachable in z
        steps (else the table promises a time the model cannot achieve: ``table_lower``) and
        not in z - 1 (else ``table_higher``: a lower-level region was dropped).

        Reachability in z steps is first tried on the law's own closed-loop plan, replayed
        on the DT model by ``plan_reaches`` (a feasible plan is a certificate, whoever found
        it); the MILP decides it only where that replay fails. Unreachability in z - 1 steps
        is always the MILP's proof (``certified_by_plan`` counts the former)."""
        rng = np.random.default_rng(seed)
        N = self.art.n_levels if max_level is None else min(max_level, self.art.n_levels)
        per = max(1, n // max(1, N))
        target = Target(tuple((P.A, P.b) for P in self.xi))
        counts = {"equal": 0, "table_higher": 0, "table_lower": 0, "unknown": 0}
        mismatches = []
        by_plan = 0
        pm, model = self.aug.params, self.aug.model
        for z in range(1, N + 1):
            for xs in self.interior_states(z, per, rng):
                plan = self._law_plan(xs, z)
                if plan.size == z and plan_reaches(pm, model, xs[:4], float(xs[4]), target, plan):
                    now = FEASIBLE
                    by_plan += 1
                else:
                    now, _ = reachable_within(
                        pm, model, xs[:4], float(xs[4]), target, z, time_limit_s, MILP_FORMULATION
                    )
                if now == INFEASIBLE:
                    kind = "table_lower"
                elif z > 1:
                    before, _ = reachable_within(
                        pm,
                        model,
                        xs[:4],
                        float(xs[4]),
                        target,
                        z - 1,
                        time_limit_s,
                        MILP_FORMULATION,
                    )
                    kind = {FEASIBLE: "table_higher", INFEASIBLE: "equal"}.get(before, "unknown")
                else:
                    kind = "equal" if now == FEASIBLE else "unknown"
                if now == UNKNOWN and kind != "table_lower":
                    kind = "unknown"
                counts[kind] += 1
                if kind != "equal":
                    mismatches.append({"level": z, "kind": kind, "xbar_si": xs.tolist()})
        decided = counts["equal"] + counts["table_higher"] + counts["table_lower"]
        return {
            "states": sum(counts.values()),
            **counts,
            "equal_share": counts["equal"] / max(1, decided),
            "certified_by_plan": by_plan,
            "formulation": MILP_FORMULATION,
            "time_limit_s": time_limit_s,
            "mismatches": mismatches,
            "passed": counts["table_lower"] == 0 and counts["equal"] >= 0.98 * decided,
        }

    def _law_plan(self, xbar_si: Array, steps: int) -> Array:
        """The du sequence of the reference law's closed loop on the DT model from xbar_si,
        for ``steps`` steps (shorter where the law gives up; the MILP then decides)."""
        X = self.aug.to_internal(np.asarray(xbar_si, dtype=float)[None, :])
        plan = []
        for _ in range(steps):
            du, lev = self.apply(X)
            if lev[0] < 0:
                break
            plan.append(float(du[0]))
            X = self.aug.step(X, du)
        return np.array(plan)

    def interior_states(self, z: int, n: int, rng: np.random.Generator) -> list[Array]:
        """Up to n states (SI) whose law level is z, sampled in level-z regions and at least
        INTERIOR_DEPTH inside the region that holds them."""
        ks = self.art.regions_of_level(z)
        out: list[Array] = []
        for _ in range(20 * n):
            if len(out) >= n or ks.size == 0:
                break
            k = int(rng.choice(ks))
            x = self.sample_region(k, 1, rng)
            if not _interior(self.art.region(k), x[0], INTERIOR_DEPTH):
                continue
            if self.apply(x)[1][0] == z:
                out.append(self.to_si(x)[0])
        return out


def _runs(th0: Array, r: Array, most: int = 10) -> list[dict[str, float]]:
    """The first ``most`` runs as {from_deg, to_deg}."""
    pairs = zip(th0[:most], r[:most], strict=True)
    return [{"from_deg": float(a), "to_deg": float(b)} for a, b in pairs]


def _interior(H: Polytope, x: Array, depth: float) -> bool:
    """Whether x lies at least ``depth`` inside proj H: the du interval is wider than
    2 depth and every row without du holds with slack ``depth``."""
    lo, hi = H.interval(x[None, :])
    if not hi[0] - lo[0] > 2 * depth:
        return False
    free = np.abs(H.A[:, -1]) < 1e-12
    return bool(np.all(H.A[free, :-1] @ x <= H.b[free] - depth))


def verify(art: ControllerArtifact, quick: bool = False) -> dict[str, Any]:
    """All checks; ``quick`` uses smaller samples (CI), the default the full sizes."""
    v = Verifier(art)
    out: dict[str, Any] = {
        "invariance": v.invariance(2000 if quick else 10000),
        "closed_loop": v.closed_loop(100 if quick else 500),
        "resting_in_xi": v.resting_in_xi(),
        "rest_coverage": v.rest_coverage(),
        "prefilter": v.prefilter(),
        "dynamics": v.dynamics_used(),
        "optimality": v.optimality(30 if quick else 300),
    }
    out["passed"] = all(c.get("passed", True) for c in out.values() if isinstance(c, dict))
    return out
