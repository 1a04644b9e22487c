"""SIL bench pieces: scenarios, metrics, harness, and the PID + feedforward baseline in C."""

from __future__ import annotations

import shutil
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from etcgen.bench.metrics import step_metrics
from etcgen.bench.pid import D4_RATIO, PidController, damping_optimum
from etcgen.bench.robust import (
    DEVIATIONS,
    EDGES,
    N_CORNERS,
    ROBUST_OVERSHOOT_DEG,
    Spread,
    corner_plant,
    describe_corner,
    deviation_thirds,
    draw_plant,
    draw_throttle,
    edge_plant,
    plant_deviation,
)
from etcgen.config import ConfigError, ThrottleParams, load_params
from etcgen.model.closed_loop import Record, run
from etcgen.model.scenarios import LEAD_S, SCENARIOS, select

P = load_params()


def test_scenarios_follow_the_paper_table() -> None:
    assert len(select("all")) == 6
    sq = SCENARIOS["square2_below_lh"].reference(P.T)
    lead = round(LEAD_S / P.T)
    assert set(np.unique(sq)) == {16.0, 18.0}
    assert len(sq) == lead + 6 * 40  # 3 periods of 2 x 200 ms
    ramp = SCENARIOS["ramp_through_lh"].reference(P.T)
    slope1 = np.diff(ramp[lead : lead + 50]) / P.T
    assert np.allclose(slope1, 10.0, rtol=0.02)
    assert ramp[-1] == 25.0
    st = SCENARIOS["stairs15"].reference(P.T)
    assert list(dict.fromkeys(st)) == [15.0, 30.0, 45.0, 60.0]
    with pytest.raises(KeyError, match="allowed"):
        select("nope")


def synthetic(theta: np.ndarray, r: np.ndarray, u: np.ndarray) -> Record:
    z = np.zeros_like(theta)
    return Record(P.T, r, theta, theta, u, z, z, z)


def test_metrics_on_a_known_response() -> None:
    """A first-order response with a known overshoot bump and a ringing voltage."""
    n0, n = 20, 80
    r = np.r_[np.full(n0, 10.0), np.full(n, 12.0)]
    k = np.arange(n)
    th = 12.0 - 2.0 * np.exp(-k / 4.0)
    th[10] += 0.4  # overshoot 0.4 - (2 e^-2.5 = 0.164) above 12: excursion 0.236
    u = np.r_[np.zeros(n0), 1.0 + 0.01 * (-1.0) ** k]
    m = step_metrics(synthetic(np.r_[np.full(n0, 10.0), th], r, u))[0]
    assert m.step_deg == 2.0
    assert m.overshoot_deg == pytest.approx(th[10] - np.mean(th[-20:]), abs=1e-9)
    # band 0.1 deg: 2 e^{-k/4} < 0.1 from k = 12 on, but the bump at k = 10 is outside
    assert m.settling_s == pytest.approx(12 * P.T)
    assert m.u_p2p_ss_V == pytest.approx(0.02)
    assert m.ss_error_deg == pytest.approx(12.0 - np.mean(th[-20:]))


def test_overshoot_of_a_step_taken_while_the_plate_still_moves() -> None:
    """r 98 -> 94 while the plate climbs from 85 towards 98: it approaches 94 from below, so
    only an excursion above 94 is an overshoot (not its start 9 deg below)."""
    n0, n = 20, 80
    r = np.r_[np.full(n0, 98.0), np.full(n, 94.0)]
    k = np.arange(n)
    th = 94.0 - 9.0 * np.exp(-k / 3.0)
    th[12] = 94.3  # a bump above the new reference
    m = step_metrics(synthetic(np.r_[np.full(n0, 85.0), th], r, np.zeros(n0 + n)))[0]
    assert m.step_deg == -4.0
    assert m.overshoot_deg == pytest.approx(94.3 - np.mean(th[-20:]), abs=1e-9)


def test_damping_optimum_ratios() -> None:
    g = damping_optimum(P)
    m = P.motor
    K_g = m.K_ch / m.K_v_V_s_per_rad * P.deg_per_motor_rad
    T_s = P.T / 2 + P.T_a
    a = [K_g * g.ki, K_g * g.kp, 1 + K_g * g.kd, P.T_m + T_s, P.T_m * T_s]
    ratios = [a[i] * a[i - 2] / a[i - 1] ** 2 for i in (2, 3, 4)]  # D_i = a_i a_{i-2} / a_{i-1}^2
    assert ratios == pytest.approx([0.5, 0.5, D4_RATIO])


def test_pid_baseline_on_the_2deg_square() -> None:
    """The baseline meets the paper's figures for it on 2 deg steps: settling <= 80 ms,
    overshoot <= 0.1 deg and steady-state voltage activity <= 0.25 V peak-to-peak, within the
    current limit."""
    rec = run(PidController(P), SCENARIOS["square2_below_lh"], P)
    ms = step_metrics(rec)
    assert len(ms) == 6
    assert max(m.settling_s for m in ms) <= 0.080
    assert max(m.overshoot_deg for m in ms) <= 0.1
    assert max(m.u_p2p_ss_V for m in ms) <= 0.25
    assert max(m.ss_error_deg for m in ms) <= 0.155
    assert rec.max_abs_current.max() <= P.limits.i_a_max_A


def test_pid_keeps_the_speed_limit_on_15deg_steps() -> None:
    """The speed loop of the baseline keeps |omega_m| within the plant's limit on the 15 deg
    stairs, while the first samples still get the full design current; its braking curve
    brings the plate in without more overshoot than the robustness bound (0.2 deg)."""
    rec = run(PidController(P), SCENARIOS["stairs15"], P)
    assert rec.max_abs_omega.max() <= P.limits.omega_max_rad_s
    assert max(m.overshoot_deg for m in step_metrics(rec)) <= ROBUST_OVERSHOOT_DEG
    assert rec.max_abs_current.max() >= 0.95 * P.design.i_a_max_A
    assert rec.max_abs_current.max() <= P.limits.i_a_max_A


def test_harness_drives_a_plant_it_is_given() -> None:
    """``run(..., plant=...)`` resets that plant at the scenario's start and drives it (the
    oracle benchmark reads its true state); the record is the one of a plant of its own."""
    from etcgen.model.plant import ThrottlePlant

    sc = SCENARIOS["step02_below_lh"]
    plant = ThrottlePlant(P)
    plant.reset_at_rest(60.0)
    given = run(PidController(P), sc, P, plant=plant)
    own = run(PidController(P), sc, P)
    assert plant.t == pytest.approx(len(given.r) * P.T)
    assert plant.theta_deg == pytest.approx(own.theta[-1], abs=0.05)
    assert np.array_equal(given.theta, own.theta)


def test_pid_survives_nan_measurement() -> None:
    c = PidController(P)
    c.init(30.0)
    u0 = c.step(30.0, 30.0)
    assert c.step(float("nan"), 31.0) == u0
    assert c.step(30.0, float("inf")) == u0
    assert np.isfinite(c.step(30.0, 31.0))


def test_cached_sources_follow_the_templates_the_emitter_reads(tmp_path: Path) -> None:
    """The SIL source cache is keyed by the templates the emitter renders (the etcgen.templates
    resources, wherever the package is installed from) and by the etcgen modules: a changed
    template gives a new key, so stale sources are never compiled into the bench."""
    from etcgen.bench.sil import _codegen_stamp

    real = Path(str(resources.files("etcgen.templates")))
    copy = tmp_path / "templates"
    shutil.copytree(real, copy)
    assert _codegen_stamp(copy) == _codegen_stamp()  # the default is the emitter's templates
    before = _codegen_stamp(copy)
    f = copy / "etc_ukf.c.j2"
    f.write_text(f.read_text() + "\n/* changed */\n")
    assert _codegen_stamp(copy) != before


def test_throttle_draws_stay_in_the_spread_and_return_to_limp_home() -> None:
    """Seeded draws: every factor within its range of the spread (the spread's figures, written
    here independently), both preloads above the drawn M_C (the spring returns the plate to
    LH), the constant load within +-0.8 mN m; the same generator state, the same throttle."""
    box = {
        "R_a": (0.85, 1.35),
        "K": (0.88, 1.05),
        "J": (0.9, 1.15),
        "M_C": (0.75, 1.2),
        "above_preload": (0.9, 1.1),
        "below_preload": (0.9, 1.1),
        "above_slope": (0.85, 1.15),
        "below_slope": (0.85, 1.15),
        "sigma1": (0.5, 1.5),
        "theta_LH_deg": (-0.25, 0.25),
        "load_Nm": (-0.0008, 0.0008),
    }
    rng = np.random.default_rng(5)
    seen = {n: [] for n in box}
    for _ in range(200):
        t = draw_throttle(P, rng)
        q = t.params
        assert min(q.spring.above_preload_Nm, q.spring.below_preload_Nm) > q.friction.M_C_Nm
        assert q.motor.K_v_V_s_per_rad / P.motor.K_v_V_s_per_rad == pytest.approx(
            q.motor.K_t_Nm_per_A / P.motor.K_t_Nm_per_A
        )
        for n, v in plant_deviation(P, t).items():
            lo, hi = box[n]
            assert lo - 1e-12 <= v <= hi + 1e-12, (n, v)
            seen[n].append(v)
    for n, (lo, hi) in box.items():  # uniform: each factor comes near both edges
        v = np.array(seen[n])
        assert v.min() < lo + 0.1 * (hi - lo) and v.max() > hi - 0.1 * (hi - lo), n
    # independent: the drawn R_a says nothing about the drawn K
    assert abs(np.corrcoef(seen["R_a"], seen["K"])[0, 1]) < 0.2
    assert draw_plant(P, 7) == draw_plant(P, 7) and draw_plant(P, 7) != draw_plant(P, 8)


def test_draws_redraw_a_throttle_whose_spring_cannot_return_to_limp_home() -> None:
    """With M_C's range reaching past the preloads' lower edge, some raw draws would leave a
    preload at or below M_C: those are redrawn, so M_C ends up below both preloads always, and
    the high-M_C draws pair with high preloads."""
    wide = Spread(M_C=(0.9, 1.2))
    rng = np.random.default_rng(1)
    ts = [draw_throttle(P, rng, wide) for _ in range(100)]
    for t in ts:
        q = t.params
        assert min(q.spring.above_preload_Nm, q.spring.below_preload_Nm) > q.friction.M_C_Nm
    mc = np.array([plant_deviation(P, t)["M_C"] for t in ts])
    assert mc.max() > 1.1  # not all high-M_C draws rejected


def test_each_edge_is_one_factor_alone_at_its_edge() -> None:
    """Edge R_a+ is the design with R_a x 1.35 only; M_C+ takes both preloads at x 1.1 (else the
    spring could not return the plate); preload- takes M_C x 0.75; every edge is admissible."""
    assert len(EDGES) == 18
    d = plant_deviation(P, edge_plant(P, "R_a+"))
    assert d["R_a"] == pytest.approx(1.35)
    assert all(
        d[n] == pytest.approx(0.0 if n in ("theta_LH_deg", "load_Nm") else 1.0)
        for n in DEVIATIONS
        if n != "R_a"
    )
    m = plant_deviation(P, edge_plant(P, "M_C+"))
    assert (m["M_C"], m["above_preload"], m["below_preload"]) == pytest.approx((1.2, 1.1, 1.1))
    pl = plant_deviation(P, edge_plant(P, "preload-"))
    assert (pl["M_C"], pl["above_preload"], pl["below_preload"]) == pytest.approx((0.75, 0.9, 0.9))
    assert edge_plant(P, "load_Nm-").m_L_Nm == pytest.approx(-0.0008)
    assert plant_deviation(P, edge_plant(P, "theta_LH_deg+"))["theta_LH_deg"] == pytest.approx(0.25)
    for label in EDGES:
        q = edge_plant(P, label).params
        assert min(q.spring.above_preload_Nm, q.spring.below_preload_Nm) > q.friction.M_C_Nm
    with pytest.raises(ValueError, match="unknown edge"):
        edge_plant(P, "R_a")


@pytest.mark.parametrize(
    ("spread", "match"),
    [
        (Spread(R_a=(1.2, 1.1)), r"spread\.R_a = \[1\.2, 1\.1\]: an empty range"),
        (Spread(load_Nm=(0.001, -0.001)), r"spread\.load_Nm .*empty range"),
        (Spread(J=(0.0, 1.1)), r"spread\.J .*factors must be > 0"),
        (Spread(M_C=(0.75, 1.25)), r"spread\.M_C upper edge 1\.25.*allowed: < 1\.21"),
        (Spread(preload=(0.7, 1.1), M_C=(0.95, 1.1)), r"spread\.preload lower edge 0\.7.*> 0\.8"),
    ],
)
def test_an_inconsistent_spread_is_rejected_naming_field_and_range(
    spread: Spread, match: str
) -> None:
    """An empty range, a factor <= 0, or an M_C edge that a preload edge cannot exceed (the
    default file: M_C 6.86 mN m, preloads 7.6 mN m, so M_C's upper edge must stay below
    1.1 x 7.6 / 6.86 = 1.219 and the preloads' lower edge above 0.95 x 6.86 / 7.6 = 0.857)."""
    with pytest.raises(ConfigError, match=match):
        draw_throttle(P, np.random.default_rng(0), spread)


def test_plant_deviation_reports_the_drawn_factors() -> None:
    """The design against itself deviates nowhere; a corner's motor factors are its edges."""
    assert plant_deviation(P, P) == {
        n: (0.0 if n in ("theta_LH_deg", "load_Nm") else 1.0) for n in DEVIATIONS
    }
    d = plant_deviation(P, corner_plant(P, 0b0101))  # J+, K-, R_a+, M_C-
    assert [d["J"], d["K"], d["R_a"], d["M_C"]] == pytest.approx([1.15, 0.88, 1.35, 0.75])
    t = draw_plant(P, 3)
    assert d != plant_deviation(P, t)
    assert plant_deviation(P, t)["theta_LH_deg"] == pytest.approx(
        t.params.spring.theta_LH_deg - P.spring.theta_LH_deg
    )
    assert plant_deviation(P, t)["load_Nm"] == t.m_L_Nm


def test_deviation_thirds_name_the_parameter_the_misses_follow() -> None:
    """Nine draws of two runs each: both runs of the three highest-J draws overshoot 0.2 deg and
    one run at middle J settles after 100 ms. The J thirds count the missing runs 0, 1 and 6 of
    6; M_C, drawn independently of J, spreads the same 7 over its thirds; a controller is
    judged on its own rows only."""
    rows = []
    for d in range(9):
        plant = {n: 1.0 for n in DEVIATIONS} | {
            "J": 0.8 + 0.05 * d,
            "M_C": 1.2 - 0.05 * ((d * 4) % 9),
        }
        for sc in ("a", "b"):
            heavy = d >= 6
            slow = d == 4 and sc == "a"
            rows.append(
                {
                    "draw": d,
                    "controller": "optimal",
                    "plant": plant,
                    "worst_settling_ms": 150.0 if slow else 60.0,
                    "worst_overshoot_deg": 0.3 if heavy else 0.05,
                }
            )
    rows.append({**rows[0], "controller": "pid", "worst_overshoot_deg": 1.0})
    t = deviation_thirds(rows, "optimal")
    assert t["J"] == [(0, 6), (1, 6), (6, 6)]
    assert sum(m for m, _ in t["M_C"]) == 7 and max(m for m, _ in t["M_C"]) < 6
    assert deviation_thirds(rows, "pid")["J"] == [(0, 0), (0, 0), (1, 1)]


def test_corner_plants_are_the_16_corners_of_the_motor_box() -> None:
    corners = [corner_plant(P, i).params for i in range(N_CORNERS)]
    signs = {tuple(np.sign(np.round(_motor_factors(q) - 1.0, 9))) for q in corners}
    assert len(signs) == 16 and all(0.0 not in s for s in signs)  # every corner, once
    lo, hi = np.array([0.9, 0.88, 0.85, 0.75]), np.array([1.15, 1.05, 1.35, 1.2])
    for i, q in enumerate(corners):
        f = _motor_factors(q)
        assert np.all(np.isclose(f, lo) | np.isclose(f, hi)), i
        assert min(q.spring.above_preload_Nm, q.spring.below_preload_Nm) > q.friction.M_C_Nm
        label = describe_corner(i)
        assert label.count("+") == bin(i).count("1") and len(label.split()) == 4
    with pytest.raises(ValueError, match="corner index 16"):
        corner_plant(P, 16)


def _motor_factors(q: ThrottleParams) -> np.ndarray:
    """(J, K_t, R_a, M_C) of q relative to the shipped parameters."""
    return np.array(
        [
            q.motor.J_kg_m2 / P.motor.J_kg_m2,
            q.motor.K_t_Nm_per_A / P.motor.K_t_Nm_per_A,
            q.motor.R_a_ohm / P.motor.R_a_ohm,
            q.friction.M_C_Nm / P.friction.M_C_Nm,
        ]
    )
