"""The PIL firmware: firmware/pil (startup, linker script, frame loop) cross-compiled for the
Cortex-M4F with the generated UKF and model sources, the PID baseline and, given the emitted
sources, the time-optimal etc_step; every object beside its stack usage and call graph files."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

from etcgen.bench.pid import PidController
from etcgen.codegen.render import render, write_files
from etcgen.codegen.ukf_c import ukf_sources
from etcgen.config import ThrottleParams
from etcgen.paths import firmware_dir

PIL_DIR = firmware_dir() / "pil"
PID_DIR = firmware_dir() / "pid"
ARM_FLAGS = ["-mcpu=cortex-m4", "-mthumb", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard"]
C_FLAGS = ["-std=c99", "-Os", "-Wall", "-Wextra", "-Werror", "-pedantic", "-ffp-contract=off"]
#: per object: sections for --gc-sections, stack usage (.su) and call graph (.ci) files
AUX_FLAGS = ["-ffunction-sections", "-fdata-sections", "-fstack-usage", "-fcallgraph-info=su"]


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
        cc.append("-DETC_PIL_OPTIMAL")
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
