"""The firmware under QEMU (mps2-an386), driven over its UART: ``PilSession`` starts
``qemu-system-arm -icount shift=0`` (one virtual nanosecond per instruction; the board's 25 MHz
SysTick then ticks once per 40 instructions) with the UART on stdin/stdout and always stops it;
the frame protocol of firmware/pil/pil_main.c; controller adapters for the closed loop; an exact
execution trace of one function's calls, independent of the SysTick clock."""

from __future__ import annotations

import dataclasses
import os
import re
import select
import struct
import subprocess
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np

from etcgen.bench.pil.build import build_firmware
from etcgen.bench.pil.elf import call_sites
from etcgen.config import ThrottleParams

INSTRUCTIONS_PER_TICK = 40  # -icount shift=0: 1 GHz virtual clock, SysTick at 25 MHz
FRAME_TIMEOUT_S = 10.0
ERROR_CMD = 0xEE


class PilSession:
    """A running QEMU with the firmware; use as a context manager (QEMU is always stopped)."""

    def __init__(self, elf: Path) -> None:
        cmd = ["qemu-system-arm", "-machine", "mps2-an386", "-cpu", "cortex-m4", "-icount"]
        cmd += ["shift=0", "-display", "none", "-monitor", "none", "-serial", "stdio"]
        cmd += ["-kernel", str(elf)]
        self.proc = subprocess.Popen(
            cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL
        )

    def __enter__(self) -> PilSession:
        return self

    def __exit__(
        self, t: type[BaseException] | None, e: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait(timeout=10)
        for pipe in (self.proc.stdin, self.proc.stdout):
            if pipe is not None:
                pipe.close()

    # ---- frames --------------------------------------------------------------------------
    def send_raw(self, data: bytes) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write(data)
        self.proc.stdin.flush()

    def _read(self, n: int) -> bytes:
        assert self.proc.stdout is not None
        fd, out = self.proc.stdout.fileno(), b""
        while len(out) < n:
            ready, _, _ = select.select([fd], [], [], FRAME_TIMEOUT_S)
            if not ready:
                raise TimeoutError("PIL: no answer from the firmware")
            chunk = os.read(fd, n - len(out))
            if not chunk:
                raise ConnectionError("PIL: QEMU closed the serial line")
            out += chunk
        return out

    def receive(self) -> tuple[int, bytes]:
        """(cmd, payload) of the next response frame; checks start byte and checksum."""
        while self._read(1) != b"\x5a":
            pass
        n = self._read(1)[0]
        body = self._read(n)
        chk = self._read(1)[0]
        x = n
        for b in body:
            x ^= b
        if x != chk:
            raise ConnectionError("PIL: bad checksum in a response frame")
        return body[0], body[1:]

    def request(self, cmd: int, payload: bytes) -> tuple[int, bytes]:
        self.send_raw(frame(cmd, payload))
        return self.receive()

    def init(self, theta_meas_deg: float) -> None:
        cmd, _ = self.request(0x01, struct.pack("<f", theta_meas_deg))
        if cmd != 0x01:
            raise ConnectionError(f"PIL: init answered with command {cmd:#x}")

    def init_optimal(self, theta_meas_deg: float) -> None:
        cmd, _ = self.request(0x03, struct.pack("<f", theta_meas_deg))
        if cmd != 0x03:
            raise ConnectionError(f"PIL: etc_init answered with command {cmd:#x}")

    def law(self, xbar: Any) -> tuple[float, int, int]:
        """(du_volt, status, instructions) of one etc_law call on xbar (SI, 5 floats)."""
        cmd, payload = self.request(0x05, struct.pack("<5f", *[float(v) for v in xbar]))
        if cmd != 0x05:
            raise ConnectionError(f"PIL: etc_law answered with command {cmd:#x}")
        du, status, ticks = struct.unpack("<fiI", payload)
        return du, status, ticks * INSTRUCTIONS_PER_TICK

    def state_step(
        self, z: Any, u_law: float, r_f: float, theta_meas_deg: float, ref_deg: float
    ) -> tuple[float, int, int]:
        """(u_volt, status, instructions) of one etc_step from a set context: etc_init, the UKF
        estimate z (internal units, 3), the law's previous voltage and the prefiltered
        reference set, then etc_step(theta_meas_deg, ref_deg) (only the step is counted)."""
        vals = [*[float(v) for v in z[:3]], u_law, r_f, theta_meas_deg, ref_deg]
        cmd, payload = self.request(0x06, struct.pack("<7f", *vals))
        if cmd != 0x06:
            raise ConnectionError(f"PIL: state step answered with command {cmd:#x}")
        u, status, ticks = struct.unpack("<fiI", payload)
        return u, status, ticks * INSTRUCTIONS_PER_TICK

    def step(
        self, theta_meas_deg: float, ref_deg: float, optimal: bool = False
    ) -> tuple[float, int, int]:
        """(u_volt, status, instructions) of one PID step, or of one etc_step with ``optimal``
        (instructions from SysTick ticks)."""
        want = 0x04 if optimal else 0x02
        cmd, payload = self.request(want, struct.pack("<ff", theta_meas_deg, ref_deg))
        if cmd != want:
            raise ConnectionError(f"PIL: step answered with command {cmd:#x}")
        u, status, ticks = struct.unpack("<fiI", payload)
        return u, status, ticks * INSTRUCTIONS_PER_TICK


def frame(cmd: int, payload: bytes) -> bytes:
    body = bytes([cmd]) + payload
    chk = len(body)
    for b in body:
        chk ^= b
    return bytes([0xA5, len(body)]) + body + bytes([chk])


class PilOptimalController:
    """Adapter for closed_loop.run: the generated etc_step in the firmware under QEMU."""

    def __init__(self, session: PilSession) -> None:
        self.session = session
        self.instructions: list[int] = []
        self.status: list[int] = []

    def init(self, theta_meas_deg: float) -> None:
        self.session.init_optimal(theta_meas_deg)

    def step(self, theta_meas_deg: float, ref_deg: float) -> float:
        u, status, ins = self.session.step(theta_meas_deg, ref_deg, optimal=True)
        self.instructions.append(ins)
        self.status.append(status)
        return u


class PilPidController:
    """Adapter for closed_loop.run: the PID baseline running in the firmware under QEMU."""

    def __init__(self, session: PilSession) -> None:
        self.session = session
        self.instructions: list[int] = []

    def init(self, theta_meas_deg: float) -> None:
        self.session.init(theta_meas_deg)

    def step(self, theta_meas_deg: float, ref_deg: float) -> float:
        u, _, ins = self.session.step(theta_meas_deg, ref_deg)
        self.instructions.append(ins)
        return u


def run_scenarios(
    session: PilSession, scenarios: list[Any], controllers: list[str], p: ThrottleParams
) -> tuple[list[dict[str, Any]], dict[str, int], dict[str, list[int]]]:
    """(rows per run, worst instructions per controller, all step counts per controller)."""
    from etcgen.bench.metrics import step_metrics
    from etcgen.model.closed_loop import run

    rows: list[dict[str, Any]] = []
    worst: dict[str, int] = {}
    every: dict[str, list[int]] = {}
    for sc in scenarios:
        for name in controllers:
            ctrl: PilOptimalController | PilPidController = (
                PilOptimalController(session) if name == "optimal" else PilPidController(session)
            )
            rec = run(ctrl, sc, p)
            ins = ctrl.instructions
            worst[name] = max(worst.get(name, 0), max(ins))
            every.setdefault(name, []).extend(ins)
            rows.append(
                {
                    "scenario": sc.name,
                    "controller": name,
                    "steps": [dataclasses.asdict(s) for s in step_metrics(rec)],
                    "instructions_median": float(np.median(ins)),
                    "instructions_worst": int(max(ins)),
                }
            )
    return rows, worst, every


def run_pil(
    scenarios: list[Any],
    controllers: list[str],
    p: ThrottleParams,
    controller_dir: Path | None,
    out_dir: Path,
) -> dict[str, Any]:
    """The scenarios with each controller in the firmware under QEMU: step metrics (as SIL)
    and instructions per step (median, worst), the worst converted at every MCU profile."""
    from etcgen.codegen.mcu import load_profiles

    elf = build_firmware(p, out_dir, controller_dir if "optimal" in controllers else None)
    with PilSession(elf) as session:
        rows, worst, _ = run_scenarios(session, scenarios, controllers, p)
    at_mcu = {
        prof.name: {name: 1e3 * prof.seconds(w) for name, w in worst.items()}
        for prof in load_profiles().values()
    }
    return {"runs": rows, "worst_instructions": worst, "worst_ms_at_mcu": at_mcu}


# ---- an exact cross-check of the instruction counts ----------------------------------------------


def _one_insn_flags() -> list[str]:
    """QEMU options for one instruction per translation block (the flag moved in 8.1)."""
    out = subprocess.run(["qemu-system-arm", "--version"], capture_output=True, text=True).stdout
    m = re.search(r"version (\d+)\.(\d+)", out)
    new = m is not None and (int(m.group(1)), int(m.group(2))) >= (8, 1)
    return ["-accel", "tcg,one-insn-per-tb=on"] if new else ["-singlestep"]


def trace_instructions(elf: Path, frames: list[bytes], function: str) -> list[int]:
    """Exact instructions of every call of ``function`` (entry to return, the bl included)
    while the firmware serves ``frames``, from a QEMU execution trace with one instruction per
    block (``-d exec,nochain``): independent of the icount clock that SysTick counts."""
    import tempfile

    entry, rets = call_sites(elf, function)
    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / "trace.log"
        cmd = ["qemu-system-arm", "-machine", "mps2-an386", "-cpu", "cortex-m4", "-icount"]
        cmd += ["shift=0", *_one_insn_flags(), "-d", "exec,nochain", "-D", str(log)]
        cmd += ["-display", "none", "-monitor", "none", "-serial", "stdio", "-kernel", str(elf)]
        with QemuSession(cmd) as session:
            for f in frames:
                session.send_raw(f)
                session.receive()
        pcs = [
            int(m.group(1), 16) for m in re.finditer(r"\[[0-9a-f]+/([0-9a-f]+)/", log.read_text())
        ]
    out, start = [], None
    for i, pc in enumerate(pcs):
        if pc == entry and start is None:
            start = i
        elif pc in rets and start is not None:
            out.append(i - start + 1)
            start = None
    return out


class QemuSession(PilSession):
    """A PilSession on an explicit QEMU command line."""

    def __init__(self, cmd: list[str]) -> None:
        self.proc = subprocess.Popen(
            cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL
        )
