"""Firmware-in-the-loop: the Cortex-M4F firmware under QEMU (mps2-an386), driven over its UART.

``build_firmware`` cross-compiles firmware/pil (startup, linker script, frame loop) with the
generated UKF and model sources and the PID baseline. ``PilSession`` starts
``qemu-system-arm -icount shift=0`` (one virtual nanosecond per instruction; the board's 25 MHz
SysTick then ticks once per 40 instructions) with the UART on stdin/stdout, and always stops it.

``worst_case_report`` (what `etcgen pil` writes for `etcgen check --instructions FILE`): the
scenarios, adversarial states through etc_law (command 0x05) and etc_step from a set context
(0x06), bad inputs, per-operation costs fitted on those calls and the static bound of etc_law
priced with them (``etcgen.law.cost``), an exact trace cross-check of the SysTick counts,
flash / RAM (``image_size``) and the worst stack depth of etc_step (``stack_depth``).
"""

from __future__ import annotations

import dataclasses
import os
import re
import select
import shutil
import struct
import subprocess
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from etcgen.bench.pid import PidController
from etcgen.codegen.render import render, write_files
from etcgen.codegen.ukf_c import ukf_sources
from etcgen.config import ThrottleParams
from etcgen.control.governor import governor_step_deg
from etcgen.paths import firmware_dir

PIL_DIR = firmware_dir() / "pil"
PID_DIR = firmware_dir() / "pid"
ARM_FLAGS = ["-mcpu=cortex-m4", "-mthumb", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard"]
C_FLAGS = ["-std=c99", "-Os", "-Wall", "-Wextra", "-Werror", "-pedantic", "-ffp-contract=off"]
#: per object: sections for --gc-sections, stack usage (.su) and call graph (.ci) files
AUX_FLAGS = ["-ffunction-sections", "-fdata-sections", "-fstack-usage", "-fcallgraph-info=su"]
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
    (commands 0x03 .. 0x06), its UKF being the emitted one. Every source is compiled to its own
    object next to its stack usage (``.su``) and call graph (``.ci``) files, then linked."""
    if controller_dir is None:
        files = ukf_sources(p)
    else:
        files = {f.name: f.read_text() for f in sorted(controller_dir.glob("etc_*.[ch]"))}
    files["etc_pid_params.c"] = pid_params_source(p)
    write_files(out_dir, files)
    sources = [out_dir / n for n in sorted(files) if n.endswith(".c")]
    sources += [PID_DIR / "etc_pid.c", PIL_DIR / "startup.c", PIL_DIR / "pil_main.c"]
    cc = ["arm-none-eabi-gcc", *ARM_FLAGS, *C_FLAGS, *AUX_FLAGS, f"-I{out_dir}", f"-I{PID_DIR}"]
    if controller_dir is not None:
        cc.append("-DETC_PIL_TOM")
    objs = []
    for src in sources:
        obj = out_dir / f"{src.stem}.o"
        subprocess.run([*cc, "-c", str(src), "-o", str(obj)], check=True, capture_output=True)
        objs.append(obj)
    elf = out_dir / "etc_pil.elf"
    cmd = ["arm-none-eabi-gcc", *ARM_FLAGS, *[str(o) for o in objs]]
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
        self.session.init_tom(theta_meas_deg)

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


def _run_scenarios(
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
        rows, worst, _ = _run_scenarios(session, scenarios, controllers, p)
    at_mcu = {
        prof.name: {name: 1e3 * prof.seconds(w) for name, w in worst.items()}
        for prof in load_profiles().values()
    }
    return {"runs": rows, "worst_instructions": worst, "worst_ms_at_mcu": at_mcu}


# ---- the image: size and stack -------------------------------------------------------------------

#: The controller's objects in the PIL image (the emitted sources).
CONTROLLER_OBJECTS = ("etc_law.o", "etc_model.o", "etc_step.o", "etc_ukf.o")
#: Stack budget of one etc_step call (bytes).
STACK_BUDGET = 2048


def _size(path: Path) -> tuple[int, int, int]:
    """(text, data, bss) of an object or ELF (arm-none-eabi-size; text holds .rodata)."""
    out = subprocess.run(["arm-none-eabi-size", str(path)], check=True, capture_output=True)
    text, data, bss = (int(v) for v in out.stdout.decode().splitlines()[1].split()[:3])
    return text, data, bss


def image_size(elf: Path) -> dict[str, Any]:
    """Flash (text + data) and RAM (data + bss, without the stack) of the linked image and
    of the controller's objects alone (as compiled, before --gc-sections)."""
    text, data, bss = _size(elf)
    per = {}
    for name in CONTROLLER_OBJECTS:
        obj = elf.parent / name
        if obj.exists():
            t, d, b = _size(obj)
            per[name] = {"flash": t + d, "ram": d + b}
    return {
        "image": {"flash": text + data, "ram": data + bss},
        "controller": {
            "flash": sum(v["flash"] for v in per.values()),
            "ram": sum(v["ram"] for v in per.values()),
            "per_object": per,
        },
    }


def _frames_su(build_dir: Path) -> dict[str, tuple[int, str]]:
    """Function -> (bytes, qualifier) of every .su file (the largest if a name repeats)."""
    out: dict[str, tuple[int, str]] = {}
    for su in sorted(build_dir.glob("*.su")):
        for line in su.read_text().splitlines():
            loc, nbytes, qual = line.split("\t")
            name = loc.rsplit(":", 1)[-1]
            if name not in out or int(nbytes) > out[name][0]:
                out[name] = (int(nbytes), qual)
    return out


def _disassembly(elf: Path) -> dict[str, list[tuple[str, str]]]:
    """Function -> its instructions (mnemonic, operands) from objdump of the linked image."""
    text = subprocess.run(
        ["arm-none-eabi-objdump", "-d", "--no-show-raw-insn", str(elf)],
        check=True,
        capture_output=True,
    ).stdout.decode()
    funcs: dict[str, list[tuple[str, str]]] = {}
    cur: list[tuple[str, str]] | None = None
    for line in text.splitlines():
        head = re.match(r"^[0-9a-f]+ <([^>]+)>:$", line)
        if head:
            cur = funcs.setdefault(head.group(1), [])
            continue
        ins = re.match(r"^\s+[0-9a-f]+:\s+(\S+)\s*(.*)$", line)
        if ins and cur is not None:
            cur.append((ins.group(1), ins.group(2)))
    return funcs


def _prologue_frame(code: list[tuple[str, str]]) -> int:
    """Stack bytes a function without a .su entry (the C library) reserves in its prologue."""
    total = 0
    for mnem, ops in code[:12]:
        regs = re.search(r"\{([^}]*)\}", ops)
        if mnem.startswith(("push", "stmdb")) and regs and "sp!" in ops + "sp!":
            total += 4 * _count_regs(regs.group(1))
        elif mnem.startswith("vpush") and regs:
            total += (8 if "d" in regs.group(1) else 4) * _count_regs(regs.group(1))
        elif mnem.startswith("sub") and ops.startswith("sp,"):
            imm = re.search(r"#(\d+)", ops)
            total += int(imm.group(1)) if imm else 0
    return total


def _count_regs(spec: str) -> int:
    n = 0
    for part in spec.split(","):
        a = re.findall(r"\d+", part)
        n += int(a[1]) - int(a[0]) + 1 if "-" in part and len(a) == 2 else 1
    return n


def _callees(code: list[tuple[str, str]], funcs: set[str]) -> tuple[set[str], bool]:
    """(functions called or tail-called, an indirect call or jump seen)."""
    out, indirect = set(), False
    for mnem, ops in code:
        target = re.search(r"<([^>+]+)>", ops)
        if mnem.startswith("bl") and not mnem.startswith("blx"):
            if target:
                out.add(target.group(1))
        elif mnem.startswith("blx") or (mnem.startswith("bx") and "lr" not in ops):
            indirect = True
        elif mnem.startswith("b") and target and target.group(1) in funcs:
            out.add(target.group(1))  # a tail call (a branch to another function's start)
    return out, indirect


def stack_depth(elf: Path, root: str = "etc_step") -> dict[str, Any]:
    """Worst stack depth of ``root`` over the call graph of the linked image: frames from
    -fstack-usage (.su next to the objects) or, for the C library, from the prologue; calls
    from the disassembly. Recursion or an indirect call makes it unbounded (``bounded``
    False, and the path found so far is reported)."""
    su = _frames_su(elf.parent)
    funcs = _disassembly(elf)
    flags: list[str] = []
    memo: dict[str, tuple[int, list[str]]] = {}

    def depth(f: str, path: tuple[str, ...]) -> tuple[int, list[str]]:
        if f in path:
            flags.append(f"recursion through {f}")
            return 0, [f]
        if f in memo:
            return memo[f]
        code = funcs.get(f, [])
        frame = su[f][0] if f in su else _prologue_frame(code)
        if f in su and su[f][1] != "static":
            flags.append(f"{f}: {su[f][1]} stack")
        calls, indirect = _callees(code, set(funcs))
        if indirect:
            flags.append(f"indirect call in {f}")
        best: tuple[int, list[str]] = (0, [])
        for c in sorted(calls - {f} if f not in calls else calls):
            best = max(best, depth(c, (*path, f)), key=lambda x: x[0])
        memo[f] = (frame + best[0], [f, *best[1]])
        return memo[f]

    if root not in funcs:
        raise ValueError(f"{root} is not in {elf}")
    nbytes, chain = depth(root, ())
    return {
        "root": root,
        "bytes": nbytes,
        "path": chain,
        "bounded": not flags,
        "flags": sorted(set(flags)),
        "budget": STACK_BUDGET,
        "fits": not flags and nbytes <= STACK_BUDGET,
    }


# ---- an exact cross-check of the instruction counts ----------------------------------------------


def _one_insn_flags() -> list[str]:
    """QEMU options for one instruction per translation block (the flag moved in 8.1)."""
    out = subprocess.run(["qemu-system-arm", "--version"], capture_output=True, text=True).stdout
    m = re.search(r"version (\d+)\.(\d+)", out)
    new = m is not None and (int(m.group(1)), int(m.group(2))) >= (8, 1)
    return ["-accel", "tcg,one-insn-per-tb=on"] if new else ["-singlestep"]


def _call_sites(elf: Path, function: str) -> tuple[int, set[int]]:
    """(entry address, return addresses of every bl to it) in the linked image."""
    text = subprocess.run(
        ["arm-none-eabi-objdump", "-d", str(elf)], check=True, capture_output=True
    ).stdout.decode()
    lines = text.splitlines()
    entry, rets = -1, set()
    for i, line in enumerate(lines):
        head = re.match(rf"^([0-9a-f]+) <{re.escape(function)}>:$", line)
        if head:
            entry = int(head.group(1), 16)
        if re.search(rf"\sbl\s+[0-9a-f]+ <{re.escape(function)}>", line):
            nxt = re.match(r"^\s+([0-9a-f]+):", lines[i + 1])
            if nxt:
                rets.add(int(nxt.group(1), 16))
    if entry < 0 or not rets:
        raise ValueError(f"{function} is not called in {elf}")
    return entry, rets


def trace_instructions(elf: Path, frames: list[bytes], function: str) -> list[int]:
    """Exact instructions of every call of ``function`` (entry to return, the bl included)
    while the firmware serves ``frames``, from a QEMU execution trace with one instruction per
    block (``-d exec,nochain``): independent of the icount clock that SysTick counts."""
    import tempfile

    entry, rets = _call_sites(elf, function)
    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / "trace.log"
        cmd = ["qemu-system-arm", "-machine", "mps2-an386", "-cpu", "cortex-m4", "-icount"]
        cmd += ["shift=0", *_one_insn_flags(), "-d", "exec,nochain", "-D", str(log)]
        cmd += ["-display", "none", "-monitor", "none", "-serial", "stdio", "-kernel", str(elf)]
        with _Qemu(cmd) as session:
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


class _Qemu(PilSession):
    """A PilSession on an explicit QEMU command line."""

    def __init__(self, cmd: list[str]) -> None:
        self.proc = subprocess.Popen(
            cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL
        )


# ---- the worst case: adversarial states, static bound, the budget -------------------------------

#: SysTick resolution: a measured count may be short by up to one tick.
RESOLUTION = INSTRUCTIONS_PER_TICK


@dataclass(frozen=True)
class AdversarialSizes:
    """How many states of each kind the worst-case run pushes through the firmware."""

    per_region: int = 2  # hit-and-run samples per region of level N
    other: int = 400  # near facets (in and out), outside, bad inputs
    steps: int = 600  # of the good states, also through etc_step
    deep_leaves: int = 200  # the index's worst leaves whose cell centres are pushed through


def adversarial_states(
    art: Any, deep: NDArray[np.float64], rng: np.random.Generator, n: AdversarialSizes
) -> dict[str, NDArray[np.float64]]:
    """SI states by kind: near facets (1e-6 .. 1e-3 inside and outside), in the regions of
    level N, outside the covered set, the deepest sub-cells of every leaf (``deep``), corners
    of the input box, non-finite and out-of-range components."""
    from etcgen.law import vectors as lv

    top = int(art.arrays["region_level"].max(initial=0))
    uni = lv.uniform_states(art, n.per_region, rng)
    lo, hi = (np.asarray(art.meta["input_box_si"][k], dtype=float) for k in ("lo", "hi"))
    corners = np.array([[(lo, hi)[(i >> j) & 1][j] for j in range(lo.size)] for i in range(32)])
    base = np.vstack(list(uni.values()))
    return {
        "facet_in": lv.facet_states(art, n.other, rng, -1.0),
        "facet_out": lv.facet_states(art, n.other, rng, 1.0),
        f"level_{top}": uni[top],
        "outside": lv.outside_states(art, n.other, rng),
        "deepest": np.clip(deep, lo, hi) if deep.size else deep.reshape(0, lo.size),
        "box_corners": corners,
        "nonfinite": lv.nonfinite_states(base, max(1, n.other // 4), rng),
        "out_of_range": lv.out_of_range_states(art, base, max(1, n.other // 4), rng),
    }


def bad_step_inputs(p: ThrottleParams) -> list[tuple[float, float]]:
    """(theta_meas, ref) pairs etc_step must reject: NaN, inf, beyond the sensor range."""
    lo, hi = p.sensor.min_deg, p.sensor.max_deg
    nan, inf = float("nan"), float("inf")
    good = 0.5 * (lo + hi)
    beyond = float(np.nextafter(np.float32(hi), np.float32(np.inf)))
    pairs = [(nan, good), (good, nan), (inf, good), (good, -inf), (-inf, inf)]
    return [*pairs, (hi + 1.0, good), (good, lo - 1.0), (beyond, good)]


def _law_calls(
    session: PilSession, X: NDArray[np.float64]
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """(instructions, status) of etc_law on every state."""
    runs = [session.law(x) for x in X]
    return (
        np.array([r[2] for r in runs], dtype=np.int64),
        np.array([r[1] for r in runs], dtype=np.int64),
    )


def _step_runs(session: PilSession, X: NDArray[np.float64], m_f_scale: float) -> NDArray[np.int64]:
    """etc_step instructions from contexts whose law input is (about) each state."""
    out = []
    for x in X:
        z = [x[0], x[1], x[2] * m_f_scale]
        out.append(session.state_step(z, float(x[3]), float(x[4]), float(x[1]), float(x[4]))[2])
    return np.array(out, dtype=np.int64)


def _figures(ins: Any) -> dict[str, Any]:
    a = np.asarray(ins, dtype=np.int64)
    if a.size == 0:
        return {"n": 0, "median": 0.0, "worst": 0}
    return {"n": int(a.size), "median": float(np.median(a)), "worst": int(a.max())}


@dataclass
class _Measured:
    """The adversarial measurements of one firmware."""

    states: dict[str, NDArray[np.float64]]
    law: NDArray[np.int64]  # per state of the concatenated kinds
    steps: NDArray[np.int64]  # etc_step of the heaviest good law states
    step_law: NDArray[np.int64]  # etc_law of those states
    governable: NDArray[np.bool_]  # the step may call etc_law twice (governor, etc_step.c 5.)
    bad_steps: NDArray[np.int64]
    law_calls: int  # etc_law calls an etc_step makes at most


def _measure(
    session: PilSession,
    states: dict[str, NDArray[np.float64]],
    p: ThrottleParams,
    n_steps: int,
    e_gov: float,
) -> _Measured:
    X = np.vstack(list(states.values()))
    law, status = _law_calls(session, X)
    good = np.flatnonzero(np.all(np.isfinite(X), axis=1))
    pick = good[np.argsort(-law[good], kind="stable")[:n_steps]]
    steps = _step_runs(session, X[pick], p.design.m_f_scale)
    # the step's estimate is the state itself (theta_meas = theta^): the governor can ask the
    # law a second time where the law is outside and r_f lies farther than e_gov
    far = np.abs(X[pick, 4] - X[pick, 1]) > e_gov
    governable = (status[pick] < 0) & far & (e_gov > 0.0)
    bad = [session.state_step([0.0, th, 0.0], 0.0, r, th, r)[2] for th, r in bad_step_inputs(p)]
    return _Measured(
        states,
        law,
        steps,
        law[pick],
        governable,
        np.array(bad, dtype=np.int64),
        2 if e_gov > 0.0 else 1,
    )


def _cross_check(elf: Path, X: NDArray[np.float64], measured: NDArray[np.int64]) -> dict[str, Any]:
    """Exact traced instructions of etc_law on a few states against the SysTick counts."""
    frames = [frame(0x05, struct.pack("<5f", *[float(v) for v in x])) for x in X]
    exact = np.array(trace_instructions(elf, frames, "etc_law"), dtype=np.int64)
    diff = measured - exact
    return {
        "states": int(X.shape[0]),
        "exact": exact.tolist(),
        "systick": measured.tolist(),
        "max_abs_difference": int(np.abs(diff).max(initial=0)),
        "agrees": bool(exact.size == X.shape[0] and np.all(np.abs(diff) <= RESOLUTION)),
    }


def worst_case_report(
    p: ThrottleParams,
    art: Any,
    controller_dir: Path,
    out_dir: Path,
    scenarios: list[Any],
    sizes: AdversarialSizes | None = None,
    seed: int = 7,
) -> dict[str, Any]:
    """Everything `etcgen check --instructions FILE` and the budget test need: scenario and
    adversarial instructions of etc_law and etc_step, per-operation costs measured on them,
    the static bound of a complete etc_law search (the index's, at the fitted costs), an
    exact trace cross-check, image size and stack depth, the time at every MCU profile."""
    from etcgen.law.cost import count_ops, fit_costs, static_bound
    from etcgen.law.model import c_budget
    from etcgen.law.tables import build_tables

    n = sizes or AdversarialSizes()
    t = build_tables(art, "fixed")
    budget = c_budget(p.firmware.law_work_budget)
    elf = build_firmware(p, out_dir, controller_dir)
    states = adversarial_states(art, np.zeros((0, 5)), np.random.default_rng(seed), n)
    X = np.vstack(list(states.values()))
    with PilSession(elf) as session:
        costs = fit_costs(count_ops(t, X, budget), _law_calls(session, X)[0])
        first = static_bound(t, costs, deep=n.deep_leaves)
        deep = np.array(first["deep_states"], dtype=float).reshape(-1, 5)
        states["deepest"] = np.clip(
            deep, *[np.asarray(art.meta["input_box_si"][k]) for k in ("lo", "hi")]
        )
        m = _measure(session, states, p, n.steps, governor_step_deg(art))
        runs, _, every = _run_scenarios(session, scenarios, ["optimal"], p)
    X = np.vstack(list(states.values()))
    counts = count_ops(t, X, budget)
    costs = fit_costs(counts, m.law)
    box = static_bound(t, costs)
    top = np.argsort(-m.law, kind="stable")[:4]
    return _assemble(
        elf,
        runs,
        every.get("optimal", []),
        m,
        costs,
        box,
        budget_bound(t, admissible_costs(costs, counts, m.law), budget, m.law_calls),
        _cross_check(elf, X[top], m.law[top]),
    )


def admissible_costs(fitted: Any, counts: dict[str, Any], measured: NDArray[Any]) -> list[Any]:
    """The per-operation cost models that bound every measured etc_law call (within the
    icount resolution): the one fitted to these calls, and the shipped
    ``law_cost.DEFAULT_COSTS`` (the units the C code charges) where it bounds them too. Both
    are models of the same calls; the non-negative least-squares fit shares the cost of
    operations that always occur together (a node descent and its coordinate tests) unevenly,
    so its ratio to the units can be far from 1 although the prices agree."""
    from etcgen.law.cost import DEFAULT_COSTS

    out = [fitted]
    if np.all(DEFAULT_COSTS.price(counts) + RESOLUTION >= measured):
        out.append(DEFAULT_COSTS)
    return out


def budget_bound(t: Any, models: list[Any], budget: int, calls: int) -> dict[str, Any]:
    """The most instructions the law's searches of one etc_step can take under the work budget
    (shared by its ``calls`` etc_law calls): each call's fixed part and set overheads, plus the
    budget priced at the largest ratio of a per-operation cost to the work units the C code
    charges for it (etcgen/law/cost.py: the units are the default costs). Every model
    in ``models`` bounds the measured calls (``admissible_costs``); the smallest bound is
    taken, and its model named."""
    from etcgen.law.cost import DEFAULT_COSTS, work_costs

    units = work_costs(t)
    ops = ("nodes", "candidates", "coords", "box_pass", "rows")

    priced = ops if units.sets == 0 else ("sets", *ops)  # sets inside the budget's units

    def bound(costs: Any) -> tuple[int, int, float, Any]:  # (instructions, per call, ratio, costs)
        ratio = max(getattr(costs, op) / max(getattr(units, op), 1) for op in priced)
        per_call = costs.fixed + (costs.sets * len(t.index.sets) if units.sets == 0 else 0)
        return calls * per_call + int(np.ceil(ratio * budget)), per_call, ratio, costs

    total, per_call, ratio, costs = min((bound(c) for c in models), key=lambda b: b[0])
    return {
        "budget": budget,
        "units": {op: getattr(units, op) for op in ("sets", *ops)},
        "costs": "shipped" if costs is DEFAULT_COSTS else "fitted",
        "largest_cost_ratio": ratio,
        "calls": calls,
        "etc_law": total - (calls - 1) * per_call,
        "instructions": total,
    }


def _assemble(
    elf: Path,
    runs: list[dict[str, Any]],
    scenario_steps: list[int],
    m: _Measured,
    costs: Any,
    box: dict[str, Any],
    budgeted: dict[str, Any],
    cross: dict[str, Any],
) -> dict[str, Any]:
    from etcgen.codegen.mcu import load_profiles

    kinds, start = {}, 0
    for name, X in m.states.items():
        kinds[name] = _figures(m.law[start : start + X.shape[0]])
        start += X.shape[0]
    # etc_step beyond its etc_law, on steps that call the law once
    once = ~m.governable if (~m.governable).any() else np.ones_like(m.governable)
    step_rest = int(np.max((m.steps - m.step_law)[once], initial=0))
    law_bound = int(box["instructions"])
    step_law = min(m.law_calls * law_bound, int(budgeted["instructions"]))
    adv_step = int(max(m.steps.max(initial=0), m.bad_steps.max(initial=0)))
    figures = {
        "scenario_worst": int(max(scenario_steps, default=0)),
        "adversarial_worst": adv_step,
        "static_bound": step_law + step_rest,
    }
    worst = max(figures.values()) + RESOLUTION
    return {
        "worst_instructions": worst,
        "worst_of": figures,
        "elf": str(elf),
        "resolution_instructions": RESOLUTION,
        "scenarios": {"runs": runs, "etc_step": _figures(scenario_steps)},
        "adversarial": {
            "etc_law": {"all": _figures(m.law), "per_kind": kinds},
            "etc_step": _figures(m.steps),
            "etc_step_bad_input": _figures(m.bad_steps),
            "etc_step_beyond_law_worst": step_rest,
            "etc_step_governed_calls": int(m.governable.sum()),
        },
        "static_bound": {
            "etc_law": min(law_bound, int(budgeted["etc_law"])),
            "etc_step": step_law + step_rest,
            "law_calls_per_step": m.law_calls,
            "complete_search": box,
            "work_budget": budgeted,
            "note": "etc_step = the smaller of the complete search's bound x the law calls a "
            "step makes at most (2 with the reference governor) and the work budget's bound, + "
            "the most etc_step measured beyond its etc_law",
        },
        "costs": costs.as_dict(),
        "cross_check": cross,
        "size": image_size(elf),
        "stack": stack_depth(elf, "etc_step"),
        "stack_image": stack_depth(elf, "etc_reset_handler"),
        "at_mcu": {
            prof.name: {
                "ms": 1e3 * prof.seconds(worst),
                "budget_ms": 0.4,
                "instruction_budget": prof.instruction_budget,
                "fits": prof.seconds(worst) <= 0.4e-3,
            }
            for prof in load_profiles().values()
        },
    }
