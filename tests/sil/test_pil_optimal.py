"""Firmware-in-the-loop with the time-optimal etc_step: the emitted controller cross-compiled
for the Cortex-M4F, run under QEMU, against the host build of the same sources."""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from etcgen.bench.metrics import step_metrics
from etcgen.bench.pil import PilOptimalController, PilSession, build_firmware, tools_available
from etcgen.bench.sil import OptimalController, sources_for
from etcgen.config import ThrottleParams, load_params
from etcgen.model.closed_loop import run
from etcgen.model.scenarios import SCENARIOS
from etcgen.synthesis.artifact import ControllerArtifact

if not tools_available():
    if os.environ.get("CI") == "true":
        pytest.fail("arm-none-eabi-gcc / qemu-system-arm missing in CI", pytrace=False)
    pytest.skip("arm-none-eabi-gcc or qemu-system-arm not installed", allow_module_level=True)


@pytest.fixture(scope="module")
def params(default_artifact: ControllerArtifact) -> ThrottleParams:
    return load_params()  # the default artifact is synthesised from these


@pytest.fixture(scope="module")
def src(default_artifact: ControllerArtifact, params: ThrottleParams) -> Path:
    return sources_for(default_artifact, params)


@pytest.fixture(scope="module")
def session(
    params: ThrottleParams, src: Path, tmp_path_factory: pytest.TempPathFactory
) -> Iterator[PilSession]:
    elf = build_firmware(params, tmp_path_factory.mktemp("pil_optimal"), src)
    with PilSession(elf) as s:
        yield s


def test_pil_etc_step_equals_host_on_replay(
    session: PilSession, src: Path, params: ThrottleParams
) -> None:
    """Recorded theta_meas, r of a SIL run fed open loop to the firmware and the host build."""
    sc = SCENARIOS["step1_through_lh"]
    rec = run(OptimalController(src, params.design.m_f_scale), sc, params)
    host = OptimalController(src, params.design.m_f_scale)
    pil = PilOptimalController(session)
    host.init(float(rec.theta_meas[0]))
    pil.init(float(rec.theta_meas[0]))
    differ = 0
    for th, r in zip(rec.theta_meas, rec.r, strict=True):
        u_h = host.step(float(th), float(r))
        u_p = pil.step(float(th), float(r))
        if pil.status[-1] != host.status[-1]:
            differ += 1
            continue
        assert u_p == pytest.approx(u_h, abs=1e-3)
    assert differ <= 0.01 * len(rec.r)
    assert 0 < max(pil.instructions)
    print(
        f"etc_step instructions: median {np.median(pil.instructions):.0f}, "
        f"worst {max(pil.instructions)} over {len(pil.instructions)} steps; differ {differ}"
    )


def test_pil_closed_loop_agrees_with_sil(
    session: PilSession, src: Path, params: ThrottleParams
) -> None:
    sc = SCENARIOS["step02_below_lh"]
    m_pil = step_metrics(run(PilOptimalController(session), sc, params))
    m_sil = step_metrics(run(OptimalController(src, params.design.m_f_scale), sc, params))
    assert len(m_pil) == len(m_sil) == 2
    for a, b in zip(m_pil, m_sil, strict=True):
        assert abs(a.settling_s - b.settling_s) <= params.T + 1e-9
        assert abs(a.ss_error_deg - b.ss_error_deg) <= 0.01
