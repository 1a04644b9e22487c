"""The generated C UKF against the Python reference on replayed sequences."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from etcgen.bench.cbuild import build_shared, load
from etcgen.codegen.render import write_files
from etcgen.codegen.ukf_c import ukf_sources
from etcgen.config import load_params
from etcgen.estimation.ukf import ThrottleUKF
from etcgen.model.plant import ThrottlePlant
from etcgen.model.pwa import PWAModel
from etcgen.model.sensor import AngleSensor
from etcgen.model.validation import current_limited, hold_voltage

P0 = load_params()
MODEL = PWAModel(P0)


def build(p: object, tmp: Path) -> tuple:
    write_files(tmp, ukf_sources(p, MODEL))  # type: ignore[arg-type]
    so = build_shared([tmp / "etc_model.c", tmp / "etc_ukf.c"], [tmp], "etc_ukf")
    return load(tmp / "etc_ukf.h", so)


def recorded_run(seed: int, n: int = 300) -> tuple[list[float], list[float], float]:
    """theta_meas and u of a CT-plant run under a simple current-limited tracking loop."""
    plant = ThrottlePlant(P0)
    u0 = hold_voltage(P0, 30.0)
    plant.reset_at_rest(30.0, u=u0)
    sensor = AngleSensor.from_params(P0, outliers={150: 0.33})
    rng = np.random.default_rng(seed)
    meas, us, target = [], [], 30.0
    for k in range(n):
        if k % 60 == 0:
            target = float(rng.uniform(15.0, 90.0))
        e = target - plant.theta_deg
        u = hold_voltage(P0, plant.theta_deg) + 0.3 * e - 0.02 * plant.omega_rad_s
        u = current_limited(P0, u, plant.omega_rad_s)
        meas.append(sensor.read(plant.theta_deg))
        us.append(u)
        plant.step(u)
    return meas, us, u0


@pytest.mark.parametrize(
    ("load_state", "friction_state", "options"),
    [(False, False, False), (True, False, False), (True, True, False), (False, False, True)],
)
def test_c_ukf_matches_python_on_replay(
    load_state: bool, friction_state: bool, options: bool, tmp_path: Path
) -> None:
    """Replayed measurements and voltages; ``options``: the quantised update and the shared m_f
    of fast sliding (``ukf.quantised_update``, ``ukf.slide_omega_rad_s``), off by default."""
    p = P0.replace("ukf", load_state=load_state, friction_state=friction_state)
    if options:
        p = p.replace("ukf", quantised_update=True, slide_omega_rad_s=60.0)
    ffi, lib = build(p, tmp_path)
    meas, us, u0 = recorded_run(seed=3)
    ref = ThrottleUKF(p, MODEL)
    ref.init(meas[0], u0)
    c = ffi.new("etc_ukf_t *")
    lib.etc_ukf_init(c, meas[0], u0)
    fast = 0
    for y, u in zip(meas, us, strict=True):
        assert bool(lib.etc_ukf_update(c, y)) == ref.update(y).accepted
        z = np.array(list(c.z)) / ref.scale
        assert abs(z[1] - ref.x_si[1]) <= 1e-3  # deg
        assert abs(z[0] - ref.x_si[0]) <= 1e-2  # rad/s
        w_before = abs(float(ref.x_si[0]))  # the speed that decides the walk of this prediction
        ref.predict(u)
        lib.etc_ukf_predict(c, u)
        assert list(c.dynamics) == ref.last_dynamics.tolist()
        if load_state:  # m_L and its variance, also where the walk widens in fast moves
            assert abs(c.z[3] / ref.scale[3] - ref.x_si[3]) <= 1e-6  # N m
            if abs(w_before - p.ukf.moving_omega_rad_s) > 0.1:  # float32 decides it alike
                assert c.P[3 * ref.n + 3] == pytest.approx(ref.P[3, 3], rel=1e-3)
            fast += w_before > p.ukf.moving_omega_rad_s
        if ref.i_fric is not None:  # d_f, and the offset the step compensates
            assert abs(c.z[ref.i_fric] - ref.x_si[ref.i_fric]) <= 1e-4
            assert lib.etc_ukf_load_offset(c) == pytest.approx(ref.load_offset_V(), abs=1e-5)
    if load_state:
        assert fast > 10
    if ref.i_fric is not None:  # the replay moved d_f off its start
        assert abs(ref.x_si[ref.i_fric]) > 1e-3
    if options:  # both options acted in this replay
        assert ref.cell_updates > 50 and ref.shared_m_f_predictions > 5, (
            ref.cell_updates,
            ref.shared_m_f_predictions,
        )


def test_c_ukf_covariance_failure_path(tmp_path: Path) -> None:
    ffi, lib = build(P0, tmp_path)
    c = ffi.new("etc_ukf_t *")
    lib.etc_ukf_init(c, 30.0, hold_voltage(P0, 30.0))
    for i in range(9):
        c.P[i] = -1.0 if i % 4 == 0 else 0.0
    lib.etc_ukf_predict(c, hold_voltage(P0, 30.0))
    assert c.cholesky_resets == 1
    assert all(np.isfinite(list(c.P)))


def test_c_ukf_rejects_non_finite_measurements(tmp_path: Path) -> None:
    ffi, lib = build(P0, tmp_path)
    c = ffi.new("etc_ukf_t *")
    lib.etc_ukf_init(c, 30.0, hold_voltage(P0, 30.0))
    before = list(c.z)
    for bad in (float("nan"), float("inf"), -float("inf")):
        assert lib.etc_ukf_update(c, bad) == 0
        assert list(c.z) == before
