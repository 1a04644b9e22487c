"""Output-error fit of the CT throttle model to bench logs (scipy.optimize.least_squares).

The fitted parameters (``FITTED``) enter the project's CT model (eqs. 1-10, with the LuGre
micro-damping sigma_1 and a constant load torque m_L); L_a, K_ch and the gear ratio stay at the
BASE file's (datasheet) values. The residual is the simulated minus the measured angle, over the
quantiser's standard deviation q / sqrt(12), and, where the log has a current column, the
simulated minus the measured current over its resolution's. Each log is simulated from rest by
``etcgen.identify.sim`` (the plant's located switching events); its last ``HOLDOUT_SHARE`` is
not fitted and gives the validation residual.

Identifiability: the angle alone sees the motor through K_t K_ch / (R_a J) and K_t K_v / (R_a J)
(eqs. 1, 4, 8), so K_t = K_v is identified, but J and every torque (M_C, the spring) only
through their product with R_a: without a current column R_a stays at BASE's and J, M_C and the
spring torques are known in proportion to it. A current column gives R_a (and so all).

A constant load torque m_L is not fitted apart from the spring: it adds to the spring torque on
both segments and in the LH band alike (eq. 4), so the angle sees only above_preload + m_L and
below_preload - m_L; the identified preloads carry it, and load.m_L_Nm stays BASE's.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from etcgen.config import ThrottleParams
from etcgen.identify.logs import BenchLog, LogError
from etcgen.identify.sim import BatchPlant

Array = NDArray[np.float64]

#: Last share of every log held out of the fit for validation.
HOLDOUT_SHARE = 0.15
#: Least-squares iterations at most (each one simulation and one batched Jacobian): the fit
#: of the shipped plan settles within them from the quasi-static start.
MAX_EVALUATIONS = 15
#: Forward-difference step of the Jacobian in the scaled parameters (factors on BASE, or
#: 0.1 deg / 0.1 M_C units): large against the simulation's event-time resolution, small
#: against the parameters' spread.
FD_STEP = 1e-3
#: Plate speed window of the quasi-static first guess [deg/s]: sliding, yet slow enough that
#: J domega/dt is small against the torques (the plan's ramps slide at 20-120 deg/s).
QS_SPEED_DEG_S = (3.0, 250.0)
#: Smoothing window of the angle derivative for the first guess [s].
QS_WINDOW_S = 0.04
#: Distance from limp-home and the stops below which a sample does not count as sliding on a
#: spring segment [deg].
QS_MARGIN_DEG = 1.0
#: How far from BASE's limp-home a rest without voltage counts as a rest at limp-home [deg]:
#: twice the assembly tolerance of theta_LH.
LH_SEARCH_DEG = 0.5
#: A fit whose angle residual exceeds this many times the quantiser's q / sqrt(12) has stopped in
#: a local minimum (a model that can follow the plant leaves only the quantisation). It is solved
#: once more from where it stopped with theta_LH back at the mean rest reading at limp-home (a
#: plate resting in the narrow LH band reads the quantum cell that holds theta_LH, eq. 7): the
#: minimum it finds otherwise trades theta_LH a quantum off against the torques. The lower cost
#: is kept.
RESTART_RMS_FACTOR = 1.25
#: Least standard deviation of a current residual [A]: so that the current, read far finer
#: than the angle, does not drown the angle residual (the fit would trade the angle for the
#: armature lag between samples).
CURRENT_SIGMA_FLOOR_A = 5e-3


@dataclass(frozen=True)
class Param:
    """A fitted parameter: its field, how the scaled value maps to it, and its bounds."""

    name: str  # key in the report and the parameter file
    section: str
    kind: str  # "factor": value = x * BASE; "shift": value = BASE + x * unit
    lo: float
    hi: float
    unit: float = 1.0


FITTED: tuple[Param, ...] = (
    Param("K_t_Nm_per_A", "motor", "factor", 0.5, 2.0),
    Param("J_kg_m2", "motor", "factor", 0.3, 3.0),
    Param("M_C_Nm", "friction", "factor", 0.2, 3.0),
    Param("theta_ps_deg", "friction", "factor", 0.1, 5.0),
    Param("sigma1_Nm_s_per_rad", "friction", "factor", 0.02, 10.0),
    Param("above_preload_Nm", "spring", "factor", 0.2, 3.0),
    Param("above_slope_Nm_per_deg", "spring", "factor", 0.05, 5.0),
    Param("below_preload_Nm", "spring", "factor", 0.2, 3.0),
    Param("below_slope_Nm_per_deg", "spring", "factor", 0.05, 5.0),
    Param("theta_LH_deg", "spring", "shift", -20.0, 20.0, 0.1),
)
R_A = Param("R_a_ohm", "motor", "factor", 0.3, 3.0)
#: Fitted as factors relative to K_t's (see fit()): the inertia and every torque.
SCALE_WITH_K = frozenset(
    {
        "J_kg_m2",
        "M_C_Nm",
        "sigma1_Nm_s_per_rad",
        "above_preload_Nm",
        "above_slope_Nm_per_deg",
        "below_preload_Nm",
        "below_slope_Nm_per_deg",
    }
)


def _with_values(base: ThrottleParams, values: dict[str, float]) -> ThrottleParams:
    """BASE with the given fields replaced (K_v follows K_t), not validated: for simulation."""
    sections: dict[str, Any] = {}
    for prm in (*FITTED, R_A):
        if prm.name in values:
            sections.setdefault(prm.section, {})[prm.name] = values[prm.name]
    if "K_t_Nm_per_A" in values:
        sections["motor"]["K_v_V_s_per_rad"] = values["K_t_Nm_per_A"]
    changes = {
        sec: dataclasses.replace(getattr(base, sec), **vals) for sec, vals in sections.items()
    }
    return dataclasses.replace(base, **changes)


@dataclass
class FitResult:
    """What the fit found, with its uncertainty and residuals."""

    params: ThrottleParams
    values: dict[str, float]
    std_errors: dict[str, float]
    correlation: Array
    names: list[str]
    start: str  # which start the fit began from: "quasi-static" or "BASE"
    fit_rms_deg: float
    validation_rms_deg: float
    fit_rms_A: float | None
    validation_rms_A: float | None
    nfev: int
    has_current: bool
    first_guess: dict[str, float]
    simulated: list[Array] = field(default_factory=list)  # angle per log over the whole log
    simulated_current: list[Array] = field(default_factory=list)
    n_fit: list[int] = field(default_factory=list)  # fitted samples per log
    restarted: bool = False  # solved once more from a local minimum (RESTART_RMS_FACTOR)


def _smooth_speed(log: BenchLog) -> Array:
    """Plate speed [deg/s] from the quantised angle: least-squares slope over QS_WINDOW_S."""
    w = max(3, round(QS_WINDOW_S / log.dt) | 1)
    k = np.arange(w) - w // 2
    kernel = k / (np.sum(k * k) * log.dt)
    # the ends are padded with the first and last reading (a plate at rest), not with zeros
    padded = np.pad(log.theta, w // 2, mode="edge")
    return np.convolve(padded, kernel[::-1], mode="valid")


def not_identifiable(name: str, why: str) -> LogError:
    return LogError(f"{name} is not identifiable from these logs ({why})")


def quasi_static_guess(logs: Sequence[BenchLog], base: ThrottleParams) -> dict[str, float]:
    """First guess of the friction and spring torques from the slow sliding of the ramps.

    On a slowly sliding plate eqs. (1), (4), (8) reduce to the torque balance
    K_t (K_ch u - K_v omega) / R_a = m_S(theta) + sign(omega) M_C (+ m_L, absorbed by the
    preloads), linear in the preloads, the slopes and M_C: solved by least squares over the
    samples sliding on either segment. Raises the "not identifiable" error for a segment or a
    direction the logs never slide on.
    """
    m = base.motor
    th_lh, t = base.spring.theta_LH_deg, base.travel
    rows: list[Array] = []
    ys: list[Array] = []
    seen: dict[str, set[int]] = {"above": set(), "below": set()}
    for log in logs:
        v = _smooth_speed(log)
        w_m = v / base.deg_per_motor_rad
        th = log.theta
        sliding = (np.abs(v) > QS_SPEED_DEG_S[0]) & (np.abs(v) < QS_SPEED_DEG_S[1])
        inside = (th > t.theta_min_deg + QS_MARGIN_DEG) & (th < t.theta_max_deg - QS_MARGIN_DEG)
        for side, mask in (
            ("above", th > th_lh + QS_MARGIN_DEG),
            ("below", th < th_lh - QS_MARGIN_DEG),
        ):
            sel = sliding & inside & mask
            if not sel.any():
                continue
            s = np.sign(v[sel])
            seen[side].update(int(x) for x in np.unique(s))
            a = np.zeros((int(sel.sum()), 5))
            d = th[sel] - th_lh
            if side == "above":
                a[:, 0], a[:, 1] = 1.0, d
            else:
                a[:, 2], a[:, 3] = -1.0, d
            a[:, 4] = s
            rows.append(a)
            ys.append(
                m.K_t_Nm_per_A * (m.K_ch * log.u[sel] - m.K_v_V_s_per_rad * w_m[sel]) / m.R_a_ohm
            )
    for side in ("above", "below"):
        if not seen[side]:
            raise not_identifiable(f"{side}_preload_Nm", f"the plate never slides {side} limp-home")
    if not any(len(s) == 2 for s in seen.values()):
        raise not_identifiable("M_C_Nm", "the plate never slides both ways on one spring segment")
    a_all, y_all = np.vstack(rows), np.concatenate(ys)
    sol, *_ = np.linalg.lstsq(a_all, y_all, rcond=None)
    guess = {
        "above_preload_Nm": float(sol[0]),
        "above_slope_Nm_per_deg": float(sol[1]),
        "below_preload_Nm": float(sol[2]),
        "below_slope_Nm_per_deg": float(sol[3]),
        "M_C_Nm": float(sol[4]),
    }
    for key, val in guess.items():
        ref = getattr(base.spring if "preload" in key or "slope" in key else base.friction, key)
        if not val > 0.0:  # a slope the ramps cannot resolve: keep BASE's
            guess[key] = ref
    lh = _limp_home_guess(logs, base)
    if lh is not None:
        guess["theta_LH_deg"] = lh
    return guess


def _limp_home_guess(logs: Sequence[BenchLog], base: ThrottleParams) -> float | None:
    """theta_LH from the plate at rest without voltage near BASE's limp-home: the spring's
    torque jumps by the two preloads across the band, so the plate rests inside it (eq. 7);
    the mean reading over such rests (from above and from below) is within half a quantum."""
    vals = []
    for log in logs:
        v = _smooth_speed(log)
        near = np.abs(log.theta - base.spring.theta_LH_deg) < LH_SEARCH_DEG
        rest = (np.abs(v) < 0.5) & (log.u == 0.0) & near
        if rest.any():
            vals.append(log.theta[rest])
    return float(np.mean(np.concatenate(vals))) if vals else None


def _emf_guess(logs: Sequence[BenchLog], base: ThrottleParams, r_a: float) -> float | None:
    """K_v = (K_ch u - R_a i_a) / omega on the slowly sliding samples (eq. 1, di/dt = 0)."""
    m = base.motor
    num, den = 0.0, 0.0
    for log in logs:
        if log.current is None:
            continue
        v = _smooth_speed(log)
        w_m = v / base.deg_per_motor_rad
        steady = (np.abs(v) > 20.0) & (np.abs(v) < QS_SPEED_DEG_S[1])
        e = m.K_ch * log.u[steady] - r_a * log.current[steady]
        num += float(np.sum(e * w_m[steady]))
        den += float(np.sum(w_m[steady] ** 2))
    return num / den if den > 0.0 else None


def _current_guess(logs: Sequence[BenchLog], base: ThrottleParams) -> float | None:
    """R_a = K_ch u / i_a at rest (eq. 1 with omega = 0, di/dt = 0) where the current is large."""
    m = base.motor
    vals: list[Array] = []
    for log in logs:
        if log.current is None:
            continue
        v = _smooth_speed(log)
        rest = (np.abs(v) < 0.5) & (np.abs(log.current) > 0.1) & (np.abs(log.u) > 0.1)
        rest[1:] &= log.u[1:] == log.u[:-1]
        if rest.any():
            vals.append(m.K_ch * log.u[rest] / log.current[rest])
    if not vals:
        return None
    return float(np.median(np.concatenate(vals)))


def _check_excitation(logs: Sequence[BenchLog], base: ThrottleParams, has_current: bool) -> None:
    th_lh = base.spring.theta_LH_deg
    if not any(
        np.any(lg.theta < th_lh - base.sensor.quantum_deg)
        and np.any(lg.theta > th_lh + base.sensor.quantum_deg)
        for lg in logs
    ):
        raise not_identifiable("theta_LH_deg", "no log crosses the limp-home band")
    fast = max(float(np.max(np.abs(_smooth_speed(lg)))) for lg in logs) / base.deg_per_motor_rad
    if fast < 20.0:
        raise not_identifiable(
            "J_kg_m2", f"the plate never moves faster than {fast:.3g} rad/s (no voltage steps)"
        )
    if has_current and not any(
        lg.current is not None and np.any(np.abs(lg.current) > 0.1) for lg in logs
    ):
        raise not_identifiable("R_a_ohm", "the current column never exceeds 0.1 A")


def _current_sigma(logs: Sequence[BenchLog]) -> float:
    """Standard deviation of the current reading: its resolution / sqrt(12), at least
    CURRENT_SIGMA_FLOOR_A (model error of the armature circuit between samples)."""
    steps = []
    for lg in logs:
        if lg.current is not None:
            d = np.diff(np.unique(lg.current))
            if d.size:
                steps.append(float(d.min()))
    res = min(steps) if steps else 1e-3
    return max(res / math.sqrt(12.0), CURRENT_SIGMA_FLOOR_A)


def fit(
    logs: Sequence[BenchLog],
    base: ThrottleParams,
    progress: Callable[[int, float], None] | None = None,
    max_nfev: int = MAX_EVALUATIONS,
    jobs: int = 1,
) -> FitResult:
    """Fit FITTED (and R_a with a current column) to the logs; see the module docstring.
    ``jobs`` > 1 simulates the Jacobian's batch in that many worker processes."""
    if jobs > 1:
        with ProcessPoolExecutor(jobs) as ex:
            return _fit(logs, base, progress, max_nfev, jobs, ex)
    return _fit(logs, base, progress, max_nfev, 1, None)


def _simulate_batch(
    plist: list[ThrottleParams],
    records: list[tuple[float, Array, float]],
    lengths: list[int],
    q: float,
) -> list[tuple[Array, Array]]:
    """Every parameter set through every log record (dt, u, first angle) from rest: the angle
    and the current per log. The start is at rest at theta_LH where the first reading lies
    within a quantum of it (a plate resting in the band), else at the first reading."""
    out = []
    for (dt, u, th_first), n in zip(records, lengths, strict=True):
        th0 = []
        for pp in plist:
            lh = pp.spring.theta_LH_deg
            th0.append(lh if abs(th_first - lh) <= q else th_first)
        res = BatchPlant(plist, dt).run(
            u[:n], np.array(th0), np.array([pp.load.m_L_Nm for pp in plist])
        )
        out.append((res.theta_deg, res.current_A))
    return out


def _fit(
    logs: Sequence[BenchLog],
    base: ThrottleParams,
    progress: Callable[[int, float], None] | None,
    max_nfev: int,
    jobs: int,
    pool: ProcessPoolExecutor | None,
) -> FitResult:
    if len({lg.dt for lg in logs}) > 1:
        dts = ", ".join(f"{lg.path}: {lg.dt * 1e3:g} ms" for lg in logs)
        raise LogError(f"the logs have different sample times ({dts}): give one sample time")
    has_current = all(lg.current is not None for lg in logs)
    _check_excitation(logs, base, has_current)
    q = base.sensor.quantum_deg
    sig_th = q / math.sqrt(12.0)
    sig_i = _current_sigma(logs)
    params = list(FITTED) + ([R_A] if has_current else [])
    names = [pr.name for pr in params]

    def base_value(pr: Param) -> float:
        return float(getattr(getattr(base, pr.section), pr.name))

    i_k = names.index("K_t_Nm_per_A")
    # J and the torques are scaled with K_t: the angle pins their ratios to K_t firmly and K_t
    # itself only weakly (through the back-EMF), so this puts the weak direction on one axis
    with_k = np.array([pr.name in SCALE_WITH_K for pr in params])

    def values_of(x: Array) -> dict[str, float]:
        out = {}
        for pr, xi, wk in zip(params, x, with_k, strict=True):
            f = xi * (x[i_k] if wk else 1.0)
            out[pr.name] = (
                base_value(pr) * f if pr.kind == "factor" else base_value(pr) + xi * pr.unit
            )
        return out

    def x_of(vals: dict[str, float]) -> Array:
        xk = vals.get("K_t_Nm_per_A", base_value(params[i_k])) / base_value(params[i_k])
        x = []
        for pr, wk in zip(params, with_k, strict=True):
            v = vals.get(pr.name, base_value(pr))
            xi = v / base_value(pr) if pr.kind == "factor" else (v - base_value(pr)) / pr.unit
            if wk:
                xi /= xk
            x.append(float(np.clip(xi, pr.lo + 1e-6, pr.hi - 1e-6)))
        return np.array(x)

    def value_jacobian(x: Array) -> Array:
        """d values / d x (the delta method carries the covariance to the values)."""
        D = np.zeros((len(x), len(x)))
        for i, (pr, wk) in enumerate(zip(params, with_k, strict=True)):
            if pr.kind != "factor":
                D[i, i] = pr.unit
                continue
            D[i, i] = base_value(pr) * (x[i_k] if wk else 1.0)
            if wk:
                D[i, i_k] = base_value(pr) * x[i]
        return D

    n_fit = [max(2, int(len(lg.u) * (1.0 - HOLDOUT_SHARE))) for lg in logs]

    records = [(lg.dt, lg.u, float(lg.theta[0])) for lg in logs]

    def simulate(xs: Sequence[Array], whole: bool = False) -> list[tuple[Array, Array]]:
        """Angle and current of every log for every parameter vector: [(theta, i) per log];
        a batch split over the worker processes, if any."""
        plist = [_with_values(base, values_of(x)) for x in xs]
        lengths = [len(lg.u) if whole else nf for lg, nf in zip(logs, n_fit, strict=True)]
        if pool is None or len(plist) < 2:
            return _simulate_batch(plist, records, lengths, q)
        k = -(-len(plist) // jobs)
        chunks = [plist[i : i + k] for i in range(0, len(plist), k)]
        m = len(chunks)
        parts = list(pool.map(_simulate_batch, chunks, [records] * m, [lengths] * m, [q] * m))
        return [
            (np.vstack([p[n][0] for p in parts]), np.vstack([p[n][1] for p in parts]))
            for n in range(len(logs))
        ]

    def residuals(sims: list[tuple[Array, Array]], j: int) -> Array:
        parts = []
        for lg, nf, (th, cur) in zip(logs, n_fit, sims, strict=True):
            parts.append((th[j, :nf] - lg.theta[:nf]) / sig_th)
            if has_current and lg.current is not None:
                parts.append((cur[j, :nf] - lg.current[:nf]) / sig_i)
        return np.concatenate(parts)

    # ---- starts: BASE and the quasi-static first guess ------------------------------------
    guess = quasi_static_guess(logs, base)
    r_guess = _current_guess(logs, base) if has_current else None
    if has_current and r_guess is None:
        raise not_identifiable("R_a_ohm", "no sample at rest with a current above 0.1 A")
    if r_guess is not None:  # the torques of the balance scale with 1/R_a
        scale = base.motor.R_a_ohm / r_guess
        guess = {k: v * scale if k != "theta_LH_deg" else v for k, v in guess.items()}
        guess["R_a_ohm"] = r_guess
        k_guess = _emf_guess(logs, base, r_guess)
        if k_guess is not None and k_guess > 0.0:  # the torques of the balance scale with K_t
            kk = k_guess / base.motor.K_t_Nm_per_A
            guess = {k: v * kk if k != "theta_LH_deg" else v for k, v in guess.items()}
            guess["R_a_ohm"] = r_guess
            guess["K_t_Nm_per_A"] = k_guess
    x_base = x_of({})
    x_qs = x_of(guess)
    sims = simulate([x_base, x_qs])
    cost = [float(np.sum(residuals(sims, j) ** 2)) for j in range(2)]
    start = "quasi-static" if cost[1] <= cost[0] else "BASE"
    x0 = x_qs if start == "quasi-static" else x_base

    cache: dict[bytes, Array] = {}
    evals = [0]

    def fun(x: Array) -> Array:
        key = x.tobytes()
        if key not in cache:
            cache.clear()
            cache[key] = residuals(simulate([x]), 0)
            evals[0] += 1
            if progress is not None:
                progress(evals[0], float(np.sum(cache[key] ** 2)))
        return cache[key]

    def jac(x: Array) -> Array:
        f0 = fun(x)
        xs = []
        steps = []
        for i in range(len(x)):
            h = FD_STEP if x[i] + FD_STEP <= hi[i] else -FD_STEP
            xi = x.copy()
            xi[i] += h
            xs.append(xi)
            steps.append(h)
        sims_j = simulate(xs)
        J = np.empty((f0.size, len(x)))
        for i in range(len(x)):
            J[:, i] = (residuals(sims_j, i) - f0) / steps[i]
        evals[0] += 1
        if progress is not None:
            progress(evals[0], float(np.sum(f0**2)))
        return J

    lo = np.array([pr.lo for pr in params])
    hi = np.array([pr.hi for pr in params])

    def solve(x_start: Array) -> Any:
        return least_squares(
            fun, x_start, jac=jac, bounds=(lo, hi), method="trf", x_scale=1.0, max_nfev=max_nfev
        )

    def angle_rms_deg(f: Array) -> float:
        """The fitted angle residual's rms [deg] from the stacked residual vector."""
        parts, at = [], 0
        for lg, nf in zip(logs, n_fit, strict=True):
            parts.append(f[at : at + nf])
            at += 2 * nf if has_current and lg.current is not None else nf
        return float(np.sqrt(np.mean(np.concatenate(parts) ** 2))) * sig_th

    sol = solve(x0)
    restarted = False
    if angle_rms_deg(sol.fun) > RESTART_RMS_FACTOR * sig_th:  # a local minimum
        x_re = sol.x.copy()
        if "theta_LH_deg" in guess:
            i_lh = names.index("theta_LH_deg")
            x_re[i_lh] = x_qs[i_lh]
        else:
            x_re = x_base if start == "quasi-static" else x_qs
        again = solve(x_re)
        restarted = again.cost < sol.cost
        if restarted:
            sol = again
    x = sol.x
    Jm = sol.jac
    dof = max(1, Jm.shape[0] - Jm.shape[1])
    s2 = float(np.sum(sol.fun**2)) / dof
    col = np.linalg.norm(Jm, axis=0)
    for i, pr in enumerate(params):
        if col[i] <= 1e-9 * max(float(col.max()), 1e-300):
            raise not_identifiable(pr.name, "the logs' residual does not depend on it")
    D = value_jacobian(x)
    cov = D @ np.linalg.pinv(Jm.T @ Jm) @ D.T * s2
    sd = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    corr = cov / np.outer(np.where(sd > 0, sd, 1.0), np.where(sd > 0, sd, 1.0))
    values = values_of(x)
    std = {pr.name: float(sdi) for pr, sdi in zip(params, sd, strict=True)}
    fitted = _with_values(base, values)

    # ---- residuals on the fitted and the held-out parts -----------------------------------
    whole = simulate([x], whole=True)
    fit_e, val_e, fit_i, val_i = [], [], [], []
    for lg, nf, (th, cur) in zip(logs, n_fit, whole, strict=True):
        e = th[0] - lg.theta
        fit_e.append(e[:nf])
        val_e.append(e[nf:])
        if lg.current is not None:
            ei = cur[0] - lg.current
            fit_i.append(ei[:nf])
            val_i.append(ei[nf:])

    def rms(parts: list[Array]) -> float:
        a = np.concatenate(parts) if parts else np.zeros(0)
        return float(np.sqrt(np.mean(a**2))) if a.size else float("nan")

    return FitResult(
        params=fitted,
        values=values,
        std_errors=std,
        correlation=corr,
        names=names,
        start=start,
        fit_rms_deg=rms(fit_e),
        validation_rms_deg=rms(val_e),
        fit_rms_A=rms(fit_i) if has_current else None,
        validation_rms_A=rms(val_i) if has_current else None,
        nfev=evals[0],
        has_current=has_current,
        first_guess=guess,
        simulated=[w[0][0] for w in whole],
        simulated_current=[w[1][0] for w in whole],
        n_fit=n_fit,
        restarted=restarted,
    )
