"""Firmware-in-the-loop: the Cortex-M4F firmware under QEMU (mps2-an386), driven over its UART.

``build_firmware`` cross-compiles firmware/pil (startup, linker script, frame loop) with the
generated UKF and model sources and the PID baseline. ``PilSession`` starts
``qemu-system-arm -icount shift=0`` (one virtual nanosecond per instruction; the board's 25 MHz
SysTick then ticks once per 40 instructions) with the UART on stdin/stdout, and always stops it.
"""

from __future__ import annotations

import dataclasses
import os
import select
import shutil
import struct
import subprocess
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np

from etcgen.codegen.render import render, write_files
from etcgen.codegen.ukf_c import ukf_sources
from etcgen.config import ThrottleParams
from sil.cbuild import ROOT
from sil.pid import PidController

PIL_DIR = ROOT / "firmware" / "pil"
PID_DIR = ROOT / "firmware" / "pid"
ARM_FLAGS = ["-mcpu=cortex-m4", "-mthumb", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard"]
C_FLAGS = ["-std=c99", "-Os", "-Wall", "-Wextra", "-Werror", "-pedantic", "-ffp-contract=off"]
INSTRUCTIONS_PER_TICK = 40  # -icount shift=0: 1 GHz virtual clock, SysTick at 25 MHz
FRAME_TIMEOUT_S = 10.0
ERROR_CMD = 0xEE


def tools_available() -> bool:
    return all(shutil.which(t) for t in ("arm-none-eabi-gcc", "qemu-system-arm"))


def pid_params_source(p: ThrottleParams) -> str:
    ctrl = PidController(p)
    ffi = ctrl.ffi
    fields = [(name, getattr(ctrl.params, name)) for name, _ in ffi.typeof(ctrl.params[0]).fields]
    return render(
        "etc_pid_params.c.j2",
        param_hash=p.hash(),
        summary="PID + feedforward baseline parameters.",
        fields=fields,
    )


def build_firmware(p: ThrottleParams, out_dir: Path, controller_dir: Path | None = None) -> Path:
    """The PIL ELF for parameter set p (sources written to out_dir). With ``controller_dir``
    (sources emitted by ``etcgen emit`` for p) the firmware also runs the time-optimal etc_step
    (commands 0x03 / 0x04), its UKF being the emitted one."""
    if controller_dir is None:
        files = ukf_sources(p)
    else:
        files = {f.name: f.read_text() for f in sorted(controller_dir.glob("etc_*.[ch]"))}
    files["etc_pid_params.c"] = pid_params_source(p)
    write_files(out_dir, files)
    sources = [out_dir / n for n in sorted(files) if n.endswith(".c")]
    sources += [PID_DIR / "etc_pid.c", PIL_DIR / "startup.c", PIL_DIR / "pil_main.c"]
    elf = out_dir / "etc_pil.elf"
    cmd = ["arm-none-eabi-gcc", *ARM_FLAGS, *C_FLAGS, f"-I{out_dir}", f"-I{PID_DIR}"]
    if controller_dir is not None:
        cmd.append("-DETC_PIL_TOM")
    cmd += [str(s) for s in sources]
    cmd += ["-nostartfiles", "--specs=nano.specs", "--specs=nosys.specs", "-Wl,--gc-sections"]
    cmd += [f"-T{PIL_DIR / 'mps2_an386.ld'}", "-o", str(elf), "-lm"]
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    return elf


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

    def init_tom(self, theta_meas_deg: float) -> None:
        cmd, _ = self.request(0x03, struct.pack("<f", theta_meas_deg))
        if cmd != 0x03:
            raise ConnectionError(f"PIL: etc_init answered with command {cmd:#x}")

    def step(
        self, theta_meas_deg: float, ref_deg: float, tom: bool = False
    ) -> tuple[float, int, int]:
        """(u_volt, status, instructions) of one PID step, or of one etc_step with ``tom``
        (instructions from SysTick ticks)."""
        want = 0x04 if tom else 0x02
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


class PilTomController:
    """Adapter for sil.harness.run: the generated etc_step in the firmware under QEMU."""

    def __init__(self, session: PilSession) -> None:
        self.session = session
        self.instructions: list[int] = []
        self.status: list[int] = []

    def init(self, theta_meas_deg: float) -> None:
        self.session.init_tom(theta_meas_deg)

    def step(self, theta_meas_deg: float, ref_deg: float) -> float:
        u, status, ins = self.session.step(theta_meas_deg, ref_deg, tom=True)
        self.instructions.append(ins)
        self.status.append(status)
        return u


class PilPidController:
    """Adapter for sil.harness.run: the PID baseline running in the firmware under QEMU."""

    def __init__(self, session: PilSession) -> None:
        self.session = session
        self.instructions: list[int] = []

    def init(self, theta_meas_deg: float) -> None:
        self.session.init(theta_meas_deg)

    def step(self, theta_meas_deg: float, ref_deg: float) -> float:
        u, _, ins = self.session.step(theta_meas_deg, ref_deg)
        self.instructions.append(ins)
        return u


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
    from sil.harness import run
    from sil.metrics import step_metrics

    elf = build_firmware(p, out_dir, controller_dir if "tom" in controllers else None)
    rows: list[dict[str, Any]] = []
    worst: dict[str, int] = {}
    with PilSession(elf) as session:
        for sc in scenarios:
            for name in controllers:
                ctrl: PilTomController | PilPidController = (
                    PilTomController(session) if name == "tom" else PilPidController(session)
                )
                rec = run(ctrl, sc, p)
                ins = ctrl.instructions
                worst[name] = max(worst.get(name, 0), max(ins))
                rows.append(
                    {
                        "scenario": sc.name,
                        "controller": name,
                        "steps": [dataclasses.asdict(s) for s in step_metrics(rec)],
                        "instructions_median": float(np.median(ins)),
                        "instructions_worst": int(max(ins)),
                    }
                )
    at_mcu = {
        prof.name: {name: 1e3 * prof.seconds(w) for name, w in worst.items()}
        for prof in load_profiles().values()
    }
    return {"runs": rows, "worst_instructions": worst, "worst_ms_at_mcu": at_mcu}
