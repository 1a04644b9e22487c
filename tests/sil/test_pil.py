"""Firmware-in-the-loop: the Cortex-M4F firmware under QEMU (UKF + PID baseline for now)."""

from __future__ import annotations

import os
import struct
import subprocess
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from etcgen.bench.metrics import step_metrics
from etcgen.bench.pid import PidController
from etcgen.bench.pil import (
    ARM_FLAGS,
    PilPidController,
    PilSession,
    build_firmware,
    frame,
    stack_depth,
    tools_available,
)
from etcgen.config import load_params
from etcgen.model.closed_loop import run
from etcgen.model.scenarios import SCENARIOS

P = load_params()

if not tools_available():
    if os.environ.get("CI") == "true":
        pytest.fail("arm-none-eabi-gcc / qemu-system-arm missing in CI", pytrace=False)
    pytest.skip("arm-none-eabi-gcc or qemu-system-arm not installed", allow_module_level=True)


@pytest.fixture(scope="module")
def elf(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return build_firmware(P, tmp_path_factory.mktemp("pil"))


@pytest.fixture
def session(elf: Path) -> Iterator[PilSession]:
    with PilSession(elf) as s:
        yield s


def test_bad_frames_get_defined_answers(session: PilSession) -> None:
    session.init(30.0)
    session.send_raw(b"\xa5\x09\x02" + bytes(8) + b"\x00")  # corrupted checksum
    assert session.receive() == (0xEE, b"\x01")
    session.send_raw(b"\xa5\x03\x02\x00")  # truncated: the frame stops
    assert session.receive() == (0xEE, b"\x04")
    session.send_raw(b"\xa5\x00")  # zero length
    assert session.receive() == (0xEE, b"\x02")
    session.send_raw(frame(0x07, b""))  # unknown command
    assert session.receive() == (0xEE, b"\x03")
    u_nan, status, _ = session.step(float("nan"), 32.0)  # NaN sample: defined, finite answer
    assert np.isfinite(u_nan) and status == 0
    u, _, ins = session.step(30.0, 32.0)  # and the firmware still works
    assert np.isfinite(u) and ins > 0


def test_pil_matches_host_pid_on_a_replayed_sequence(session: PilSession) -> None:
    host = PidController(P)
    rng = np.random.default_rng(0)
    theta = 30.0 + np.cumsum(rng.normal(0, 0.05, 200)).round(2)
    ref = np.where(np.arange(200) < 100, 31.0, 29.5)
    session.init(float(theta[0]))
    host.init(float(theta[0]))
    for th, r in zip(theta, ref, strict=True):
        u_pil, _, _ = session.step(float(th), float(r))
        assert u_pil == pytest.approx(host.step(float(th), float(r)), abs=1e-3)
        # the frames carry float32: compare against the float32 value too
        assert struct.unpack("<f", struct.pack("<f", u_pil))[0] == u_pil


def test_closed_loop_pil_agrees_with_sil(session: PilSession) -> None:
    sc = SCENARIOS["step02_below_lh"]
    pil = PilPidController(session)
    m_pil = step_metrics(run(pil, sc, P))
    m_sil = step_metrics(run(PidController(P), sc, P))
    for a, b in zip(m_pil, m_sil, strict=True):
        assert abs(a.settling_s - b.settling_s) <= P.T + 1e-9
        assert abs(a.ss_error_deg - b.ss_error_deg) <= 0.01
    # instructions per step (UKF update + PID + UKF predict), virtual clock of QEMU -icount
    worst = max(pil.instructions)
    assert 0 < worst < 0.4e-3 * 112e6 / 1.25  # within 0.4 ms on a 112 MHz Cortex-M4 at CPI 1.25


def test_stack_depth_flags_recursion_and_indirect_calls(tmp_path: Path) -> None:
    """The stack analysis of the image is sound: a cycle or a call through a pointer leaves
    the depth unbounded instead of silently undercounting."""
    src = tmp_path / "calls.c"
    src.write_text(
        "int f(int n);\nint (*volatile fp)(int) = f;\n"
        "int f(int n) { volatile int pad[8]; pad[0] = n; return n > 0 ? f(n - 1) + pad[0] : 0; }\n"
        "int g(int n) { return fp(n); }\n"
        "int h(int n) { volatile int big[100]; big[0] = n; return big[0]; }\n"
        "int main(void) { return f(3) + g(2) + h(1); }\n"
    )
    obj, elf = tmp_path / "calls.o", tmp_path / "calls.elf"
    cc = ["arm-none-eabi-gcc", *ARM_FLAGS, "-O0", "-fstack-usage", "-c", str(src), "-o", str(obj)]
    subprocess.run(cc, check=True, capture_output=True)
    link = ["arm-none-eabi-gcc", *ARM_FLAGS, "-nostdlib", "-Wl,-e,main", str(obj), "-o", str(elf)]
    subprocess.run(link, check=True, capture_output=True)
    st = stack_depth(elf, "main")
    assert not st["bounded"] and not st["fits"]
    assert "recursion through f" in st["flags"] and "indirect call in g" in st["flags"]
    h = stack_depth(elf, "h")
    assert h["bounded"] and h["bytes"] >= 400 and h["path"] == ["h"]
