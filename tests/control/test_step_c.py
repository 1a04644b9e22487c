"""The generated etc_step (C, float32, via cffi) against the Python reference step (float64 UKF,
bit-exact model of the C law) on replayed sequences, and its behaviour on bad input.

Replay: theta_meas and r are recorded from closed-loop runs of the Python step on the CT plant
(quantised sensor) and fed open loop to both, so that the discontinuous law cannot make two
closed loops drift apart. Steps where the two take a different branch of a discontinuity (the
law's region or status, or the DT dynamics of a UKF sigma point) are counted as events; the
estimates then re-converge within ``SETTLE_STEPS``. Everywhere else the tolerances below hold.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from etcgen.bench.cstep import CStep
from etcgen.config import ThrottleParams, load_params
from etcgen.control.step import ControlStep, StepController, artifact_step
from etcgen.kit.emit import emit
from etcgen.model.closed_loop import run
from etcgen.model.scenarios import SCENARIOS
from etcgen.synthesis.artifact import ControllerArtifact

#: The shipped parameters (the default artifact is synthesised from their synthesis sections).
P = load_params()
#: ... with the UKF's m_L state on (the robustness runs), replayed from a plant with a weaker
#: motor (J +20 %, K_t = K_v -20 %), so that m_L moves in fast moves and its offset meets the
#: current limit
P_LOAD = P.replace("ukf", load_state=True)
WEAK_PLANT = P.replace(
    "motor",
    J_kg_m2=1.2 * P.motor.J_kg_m2,
    K_t_Nm_per_A=0.8 * P.motor.K_t_Nm_per_A,
    K_v_V_s_per_rad=0.8 * P.motor.K_v_V_s_per_rad,
)
#: ... a hot motor (R_a +35 %), on which the step learns the motor's authority at rest
HOT_PLANT = P.replace("motor", R_a_ohm=1.35 * P.motor.R_a_ohm)
#: ... with the step's rest detector on (off in the shipped file)
P_REST = P.replace("prefilter", rest_samples=4)
#: ... with the friction-share state d_f beside m_L, replayed from a throttle whose friction is
#: a quarter below the file's, so that d_f and its offset m_L + d_f m_f move
P_FRICTION = P_LOAD.replace("ukf", friction_state=True)
SLICK_PLANT = P.replace("friction", M_C_Nm=0.75 * P.friction.M_C_Nm)
TOL_THETA_DEG, TOL_OMEGA, TOL_U = 1e-3, 1e-2, 1e-3
SETTLE_STEPS = 10  # 50 ms after a discontinuity event
MAX_EVENT_SHARE = 0.02


#: The parameter files whose generated etc_step the tests compare with the Python step.
STEP_PARAMS = {"shipped": P, "load": P_LOAD, "rest": P_REST, "friction": P_FRICTION}


@pytest.fixture(scope="module")
def src_dirs(
    default_artifact: ControllerArtifact, tmp_path_factory: pytest.TempPathFactory
) -> dict[str, Path]:
    """The emitted sources of each of STEP_PARAMS, emitted once per module."""
    out = {}
    for name, p in STEP_PARAMS.items():
        out[name] = tmp_path_factory.mktemp(f"etc_step_{name}")
        emit(default_artifact, out[name], params=p)
    return out


@pytest.fixture(scope="module")
def src_dir(src_dirs: dict[str, Path]) -> Path:
    return src_dirs["shipped"]


def _c_step(art: ControllerArtifact, d: Path) -> CStep:
    return CStep(d, float(art.meta["params"]["design"]["m_f_scale"]))


@pytest.mark.parametrize("scenario", ["stairs15", "step1_through_lh", "ramp_through_lh"])
def test_c_step_equals_python_on_replay(
    default_artifact: ControllerArtifact, src_dir: Path, scenario: str
) -> None:
    _replay(default_artifact, src_dir, scenario, P, P)


def test_c_step_with_the_load_state_equals_python_on_replay(
    default_artifact: ControllerArtifact, src_dirs: dict[str, Path]
) -> None:
    """The m_L state with its faster walk in fast moves, and the current limit of its offset
    (also on a bad measurement, where the law is skipped), compared where they act."""
    seen = _replay(default_artifact, src_dirs["load"], "stairs15", P_LOAD, WEAK_PLANT, bad_at=(75,))
    assert seen["fast"] > 10  # compared samples with |omega^| above ukf.moving_omega_rad_s
    assert seen["limited"] > 0  # ... and with the offset cut to the current limit


def test_c_step_with_the_friction_state_equals_python_on_replay(
    default_artifact: ControllerArtifact, src_dirs: dict[str, Path]
) -> None:
    """The friction share d_f beside m_L: the offset R_a (m_L + d_f m_f) / (K_t K_ch) that the
    step adds, compared where it acts."""
    seen = _replay(
        default_artifact, src_dirs["friction"], "stairs2_above_lh", P_FRICTION, SLICK_PLANT
    )
    assert seen["friction"] > 100  # compared samples with |d_f^| above 5 %


def test_c_step_learning_the_authority_equals_python_on_replay(
    default_artifact: ControllerArtifact, src_dirs: dict[str, Path]
) -> None:
    """The authority learned at rest on a hot motor: the learned gain, the law's voltage moved
    to the friction band's edge and the current limit of the gained voltage, compared where
    they act."""
    assert P.authority.rest_samples > 0  # on in the shipped file
    seen = _replay(default_artifact, src_dirs["shipped"], "stairs2_above_lh", P, HOT_PLANT)
    assert seen["learned"] > 100  # compared samples with a learned gain


def test_c_step_with_the_rest_detector_equals_python_on_replay(
    default_artifact: ControllerArtifact, src_dirs: dict[str, Path]
) -> None:
    """The rest detector's anchoring and the quiet steady state (the applied voltage held),
    compared where they act: the 2 deg stairs rest within the tracking origin."""
    seen = _replay(default_artifact, src_dirs["rest"], "stairs2_above_lh", P_REST, P)
    assert seen["held"] > 20  # compared samples in the quiet steady state


def _replay(
    art: ControllerArtifact,
    d: Path,
    scenario: str,
    p: ThrottleParams,
    plant: ThrottleParams,
    bad_at: tuple[int, ...] = (),
) -> dict[str, int]:
    """Replay a closed-loop run of the Python step on ``plant`` through both steps (a NaN
    reading at the samples ``bad_at``); returns how many compared samples were fast moves, how
    many had the gained voltage or the load offset cut to the current limit, how many held the
    applied voltage, how many had a learned gain and how many a friction share off 0 by 5 %."""
    rec = run(StepController(artifact_step(art, params=p)), SCENARIOS[scenario], p, plant)
    meas = rec.theta_meas.copy()
    meas[list(bad_at)] = np.nan
    py, c = artifact_step(art, params=p), _c_step(art, d)
    py.init(float(meas[0]))
    c.init(float(meas[0]))
    events, since_event, worst = 0, SETTLE_STEPS + 1, np.zeros(3)
    seen = {"fast": 0, "limited": 0, "held": 0, "learned": 0, "friction": 0}
    for k in range(len(rec.r)):
        u_before = py.u_total
        res = py.step(float(meas[k]), float(rec.r[k]))
        limited = (
            (py.ukf.has_load_terms or py.authority.gain != 1.0)
            and not res.held  # the quiet steady state holds the applied voltage instead
            and _check_offset_limit(py, res.xbar, res.u_volt, u_before, p)
        )
        u_c = c.step(float(meas[k]), float(rec.r[k]))
        assert c.ctx.gain == pytest.approx(py.authority.gain, rel=TOL_U), k  # as u_law
        branch_differs = (
            py.law.region != c.region  # type: ignore[attr-defined]
            or res.status != c.status
            or list(py.ukf.last_dynamics) != list(c.ctx.ukf.dynamics)
        )
        if branch_differs:
            events, since_event = events + 1, 0
            continue
        since_event += 1
        if since_event <= SETTLE_STEPS:
            continue
        d_omega, d_theta = np.abs(py.ukf.x_si[:2] - c.estimate[:2])
        worst = np.maximum(worst, [d_theta, d_omega, abs(res.u_volt - u_c)])
        assert d_theta <= TOL_THETA_DEG and d_omega <= TOL_OMEGA, (k, d_theta, d_omega)
        assert abs(res.u_volt - u_c) <= TOL_U, (k, res.u_volt, u_c)
        seen["fast"] += abs(float(res.xbar[0])) > p.ukf.moving_omega_rad_s
        seen["limited"] += limited
        seen["held"] += res.held
        seen["learned"] += py.authority.gain != 1.0
        i_fric = py.ukf.i_fric
        if i_fric is not None:
            assert c.ctx.ukf.z[i_fric] == pytest.approx(py.ukf.x_si[i_fric], abs=1e-3), k
            seen["friction"] += abs(float(py.ukf.x_si[i_fric])) > 0.05
    assert events <= MAX_EVENT_SHARE * len(rec.r), events
    print(f"{scenario}: {len(rec.r)} steps, {events} events, worst dtheta/domega/du {worst}")
    return seen


def _check_offset_limit(
    py: ControlStep, xbar: np.ndarray, u: float, u_before: float, p: ThrottleParams
) -> bool:
    """The applied voltage is the learned gain times u_law plus the load offset (0 without the
    load terms), clipped to the voltages whose current (eq. 8 at the law's speed input) is
    within max(i_a,max, the law's own current), wherever the step's u and du saturation does
    not bind; returns whether the clip cut the voltage."""
    m, w = p.motor, float(xbar[0])
    i_cap = max(p.limits.i_a_max_A, _current(p, py.u_law, w))
    lo = (m.K_v_V_s_per_rad * w - m.R_a_ohm * i_cap) / m.K_ch
    hi = (m.K_v_V_s_per_rad * w + m.R_a_ohm * i_cap) / m.K_ch
    # R_a (m_L^ + d_f^ m_f^) / (K_t K_ch) as the last sample above level 0 found it
    offset = py.u_load
    want = py.authority.gain * py.u_law + offset
    lim = p.limits
    if abs(u) < lim.u_max_V and abs(u - u_before) < lim.du_max_V:
        assert u == pytest.approx(min(max(want, lo), hi), abs=1e-12), (u, want, lo, hi)
    return not lo <= want <= hi


def _current(p: ThrottleParams, u: float, omega: float) -> float:
    """|i_a| of eq. (8) at the voltage u and the speed omega."""
    m = p.motor
    return abs(m.K_ch * u - m.K_v_V_s_per_rad * omega) / m.R_a_ohm


def _limits_ok(art: ControllerArtifact, u: float, u_before: float) -> bool:
    lim = art.meta["params"]["limits"]
    return (
        math.isfinite(u)
        and abs(u) <= lim["u_max_V"] + 1e-6
        and abs(u - u_before) <= lim["du_max_V"] + 1e-6
    )


@pytest.mark.parametrize(
    "bad", [math.nan, math.inf, -math.inf, -90.0, 400.0], ids=["nan", "inf", "-inf", "-90", "400"]
)
def test_c_step_bad_input(default_artifact: ControllerArtifact, src_dir: Path, bad: float) -> None:
    c = _c_step(default_artifact, src_dir)
    c.init(40.0)
    u = 0.0
    for _ in range(20):
        u = c.step(40.0, 40.0)
    before = c.estimate
    for meas, ref in ((bad, 40.0), (40.0, bad)):
        u_next = c.step(meas, ref)
        assert c.status == -2 and c.ctx.accepted == 0  # ETC_BAD_INPUT
        assert _limits_ok(default_artifact, u_next, u)
        assert np.all(np.isfinite(c.estimate)) and abs(c.estimate[1] - before[1]) < 0.05
        u = u_next
    assert c.ctx.r_f == pytest.approx(40.0, abs=1e-4)  # the prefilter kept its state


def test_c_step_stuck_sensor_and_garbage(
    default_artifact: ControllerArtifact, src_dir: Path
) -> None:
    rng = np.random.default_rng(3)
    c = _c_step(default_artifact, src_dir)
    c.init(50.0)
    u = 0.0
    meas = [50.0] * 50 + list(rng.uniform(-500, 500, 100)) + [math.nan, 50.0] * 20
    for k, m in enumerate(meas):
        u_next = c.step(float(m), 55.0 if k > 10 else 50.0)
        assert _limits_ok(default_artifact, u_next, u), k
        u = u_next
    P = np.array([c.ctx.ukf.P[i] for i in range(len(c.ctx.ukf.P))])
    assert np.all(np.isfinite(c.estimate)) and np.all(np.isfinite(P))
    assert c.ctx_size == c.ffi.sizeof("etc_ctx_t")
