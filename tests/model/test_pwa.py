"""DT PWA model: well-posed partition, ZOH exactness, golden updates, DT against CT."""

from __future__ import annotations

import numpy as np
import pytest

from etcgen.config import load_params
from etcgen.geometry import Polytope
from etcgen.model.ct import Segment, spring_line
from etcgen.model.plant import ThrottlePlant
from etcgen.model.pwa import NX, PWAModel
from etcgen.model.validation import INPUT_CLASSES, hold_voltage, validate

P = load_params()
MODEL = PWAModel(P)
M_C, EPS = P.friction.M_C_Nm, P.friction.epsilon


def random_points(model: PWAModel, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    Z = rng.uniform(model.box_lo_si, model.box_hi_si, size=(n, NX + 1))
    return Z[:, :NX], Z[:, NX]


def test_partition_is_well_posed_on_random_points() -> None:
    """100 000 random (x, u) in the bounded domain: exactly one closed cell contains each."""
    X, U = random_points(MODEL, 100_000, seed=11)
    inside = MODEL.violations(X, U) <= 0.0
    counts = inside.sum(axis=1)
    assert np.all(counts == 1), np.bincount(counts)


def test_partition_near_switching_surfaces() -> None:
    """Points concentrated where the cells are small (near rest, near M_C, near the LH band)."""
    rng = np.random.default_rng(5)
    n = 50_000
    X = np.column_stack(
        [
            rng.normal(0.0, 15.0, n).clip(-150, 150),
            np.where(rng.random(n) < 0.5, rng.uniform(19.0, 21.0, n), rng.uniform(12.8, 103.4, n)),
            rng.uniform(-1.2 * M_C, 1.2 * M_C, n),
            rng.uniform(-5, 5, n),
        ]
    )
    U = rng.uniform(-5, 5, n)
    counts = (MODEL.violations(X, U) <= 0.0).sum(axis=1)
    assert np.all(counts == 1), np.bincount(counts)


def test_ties_go_to_the_lowest_index() -> None:
    """On a shared facet both closed cells contain the point; locate picks the lower index."""
    x = np.array([[10.0, 50.0, M_C, hold_voltage(P, 50.0)]])  # m_f = M_C: PS region meets SL+
    u = np.array([hold_voltage(P, 50.0)])
    containing = np.flatnonzero(MODEL.violations(x, u)[0] <= 1e-9)
    assert len(containing) >= 2
    assert MODEL.locate(x, u)[0] == containing.min()


def test_every_cell_is_full_dimensional() -> None:
    for d in MODEL.dynamics:
        _, radius = Polytope(d.H, d.h).chebyshev()
        assert radius > 1e-7, d.name


def test_dynamics_count_and_coverage_of_cell_kinds() -> None:
    kinds = {d.friction_cell.rstrip("0123456789") for d in MODEL.dynamics}
    assert {"PS", "BRK+", "BRK-", "SL+", "SL-", "STK+", "STK-", "REV+", "REV-"} <= kinds
    segs = {(d.segment, d.variant) for d in MODEL.dynamics}
    assert (Segment.BAND, ">above") in segs and (Segment.BELOW, "~x1") in segs
    paper_like = PWAModel(P.replace("design", stop_model="sticking", switch_subdivisions=1))
    assert len(paper_like.dynamics) < len(MODEL.dynamics)


def test_u_prev_is_remembered() -> None:
    X, U = random_points(MODEL, 2000, seed=2)
    Xn, _ = MODEL.step_batch(X, U)
    assert np.array_equal(Xn[:, 3], U)


def test_batch_equals_single_step() -> None:
    X, U = random_points(MODEL, 50, seed=3)
    Xn, _ = MODEL.step_batch(X, U)
    for k in range(50):
        assert np.allclose(MODEL.step(X[k], U[k]), Xn[k], rtol=0, atol=1e-12)


def test_internal_scaling_of_m_f() -> None:
    x = np.array([1.0, 30.0, 0.005, 0.2])
    assert MODEL.to_internal(x)[2] == pytest.approx(0.005 * P.design.m_f_scale)
    assert np.allclose(MODEL.to_si(MODEL.to_internal(x)), x)


STATIC = PWAModel(P.replace("design", armature_model="static"))


def ct_eq8_sample(x_ct: np.ndarray, u: float) -> ThrottlePlant:
    plant = ThrottlePlant(P, armature=False)
    plant.x = x_ct.copy()
    plant.step(u)
    return plant


def test_sliding_step_equals_ct_sample() -> None:
    """Within one sliding mode (no event in the sample) the DT step is the exact CT sample."""
    u = 3.0
    plant = ct_eq8_sample(np.array([60.0, 50.0, M_C]), u)
    assert plant.m_f_Nm == pytest.approx(M_C)  # stayed in sliding
    xn = STATIC.step(np.array([60.0, 50.0, (1 + EPS) * M_C, u]), u)
    assert abs(xn[1] - plant.theta_deg) <= 1e-6
    assert abs(xn[0] - plant.omega_rad_s) <= 1e-6
    assert xn[2] == pytest.approx((1 + EPS) * M_C)  # sliding push-over


def test_presliding_step_equals_ct_sample() -> None:
    u0 = hold_voltage(P, 40.0)
    x = np.array([0.0, 40.0, 0.0])
    plant = ct_eq8_sample(x, u0 + 0.2)
    assert abs(plant.m_f_Nm) < M_C  # stayed in presliding
    xn = STATIC.step(np.array([0.0, 40.0, 0.0, u0]), u0 + 0.2)
    assert abs(xn[1] - plant.theta_deg) <= 1e-6
    assert abs(xn[2] - plant.m_f_Nm) <= 1e-9


def test_sticking_update_golden_vector() -> None:
    """stop_model = "sticking": eqs. (12)-(14) as printed, computed here from the parameters."""
    model = PWAModel(P.replace("design", stop_model="sticking", switch_subdivisions=1))
    x = np.array([5.0, 60.0, (1 + EPS) * M_C, 0.5])  # slow sliding up
    u = hold_voltage(P, 60.0)  # applied torque ~ friction-free: stops within one sample
    k, m0 = spring_line(P, Segment.ABOVE)
    m = P.motor
    m_app = m.K_t_Nm_per_A * (m.K_ch * u - m.K_v_V_s_per_rad * 5.0) / m.R_a_ohm - (k * 60.0 + m0)
    c13 = 180.0 / np.pi * P.K_1 * m.J_kg_m2 * P.friction.omega_m0_rad_s / M_C
    expected = [P.friction.K_m * m_app, 60.0 + c13 * 5.0, m_app, u]
    xn = model.step(x, u)
    assert model.dynamics[model.locate(x[None], np.array([u]))[0]].friction_cell == "STK+"
    assert np.allclose(xn, expected, rtol=0, atol=1e-12)


def test_composite_stop_is_physical() -> None:
    """A coasting stop from sliding: the DT stop cell brings omega to ~0 within the sample and
    leaves the bonds strained at +M_C, relaxed afterwards by presliding (no spurious reversal)."""
    u = hold_voltage(P, 60.0)
    x = np.array([10.0, 60.0, (1 + EPS) * M_C, u])
    cells = []
    for _ in range(30):
        i = MODEL.locate(x[None], np.array([u]))[0]
        cells.append(MODEL.dynamics[i].friction_cell)
        x = MODEL.step(x, u)
    assert cells[0].startswith("STK+")
    assert all(c == "PS" for c in cells[1:])
    assert abs(x[0]) < 0.05
    m = P.motor
    m_app = m.K_t_Nm_per_A * m.K_ch * u / m.R_a_ohm - P.spring_torque(x[1])
    assert abs(x[2] - m_app) < 1e-5  # the bonds relaxed to the applied torque: held at rest


def count_sign_flips(omega: np.ndarray, threshold: float = 0.5) -> int:
    s = np.sign(omega[np.abs(omega) > threshold])
    return int(np.sum(s[1:] != s[:-1]))


def test_no_zero_velocity_oscillation_but_plain_zoh_has_it() -> None:
    """After a coasting stop (m_app small) the CT plant and the DT model come to rest; a plain
    ZOH of the sliding dynamics chosen by the sign of omega (no zero-crossing correction, the
    paper's Fig. 5) chatters around omega = 0 instead."""
    th, u = 60.0, hold_voltage(P, 60.0)
    plant = ThrottlePlant(P)
    plant.x = np.array([P.motor.K_ch * u / P.motor.R_a_ohm, 15.0, th, M_C])
    ct_w = []
    for _ in range(40):
        plant.step(u)
        ct_w.append(plant.omega_rad_s)
    x = np.array([15.0, th, (1 + EPS) * M_C, u])
    dt_w = []
    for _ in range(40):
        x = MODEL.step(x, u)
        dt_w.append(x[0])
    line = spring_line(P, Segment.ABOVE)
    maps = {s: MODEL.sliding(line, s, 0.0, P.T) for s in (1.0, -1.0)}
    z = np.array([15.0, th, 0.0, u])
    plain_w = []
    for _ in range(40):
        mp = maps[1.0 if z[0] >= 0 else -1.0]
        z = mp.A @ z + mp.B * u + mp.f
        plain_w.append(z[0])
    assert count_sign_flips(np.array(ct_w)) == 0
    assert count_sign_flips(np.array(dt_w)) == 0
    assert count_sign_flips(np.array(plain_w)) >= 10


@pytest.fixture(scope="module")
def validation() -> dict[str, object]:
    return validate(P, n_per_class=12, seed=4, model=MODEL)


@pytest.mark.parametrize("name", list(INPUT_CLASSES))
def test_dt_against_ct_per_input_class(name: str, validation: dict[str, object]) -> None:
    e = validation[name]
    assert e.one_step_max_deg <= 0.35  # type: ignore[attr-defined]
    assert e.six_step_worst_excess_deg <= 0.0  # type: ignore[attr-defined]


@pytest.mark.parametrize("torque_ratio", [-2.5, -1.6])
def test_no_stop_where_friction_cannot_hold(torque_ratio: float) -> None:
    """Correction (a): a zero crossing from sliding with |m_app| > M_C is not a stop-and-hold.
    The composite model stops the plate with the bonds at +M_C and lets presliding release it,
    so it moves back as the CT plant does; the paper-style family uses its REV cell there."""
    th, w = 60.0, 8.0
    m = P.motor
    u = (torque_ratio * M_C + P.spring_torque(th)) * m.R_a_ohm / (m.K_t_Nm_per_A * m.K_ch)
    u += m.K_v_V_s_per_rad * w / m.K_ch  # compensate the back-EMF at the start speed
    x0 = np.array([w, th, (1 + EPS) * M_C, u])
    xs = [x0]
    for _ in range(4):
        xs.append(MODEL.step(xs[-1], u))
    plant = ThrottlePlant(P)
    plant.x = np.array([(m.K_ch * u - m.K_v_V_s_per_rad * w) / m.R_a_ohm, w, th, M_C])
    for _ in range(4):
        plant.step(u)
    assert xs[-1][0] < -10.0 and plant.omega_rad_s < -10.0  # both move back, neither is held
    assert abs(xs[-1][1] - plant.theta_deg) < 0.35
    paper = PWAModel(P.replace("design", stop_model="sticking", switch_subdivisions=1))
    cell = paper.dynamics[paper.locate(x0[None], np.array([u]))[0]].friction_cell
    assert cell == "REV+"
