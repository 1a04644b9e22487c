"""Cortex-M4F footprint of an emitted source directory (Debian's gcc-arm-none-eabi).

Each ``etc_*.c`` is compiled as the firmware build compiles it (``CROSS_FLAGS``, -Os or -O2) and
``arm-none-eabi-size`` gives flash (.text + .rodata + .data: size's "text" already holds .rodata)
and RAM (.data + .bss) of the objects. The linked PIL image adds
the startup code, the C library and the stack.
"""

from __future__ import annotations

import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

CROSS_CC = "arm-none-eabi-gcc"
CROSS_SIZE = "arm-none-eabi-size"
CROSS_FLAGS = [
    "-std=c99",
    "-mcpu=cortex-m4",
    "-mthumb",
    "-mfpu=fpv4-sp-d16",
    "-mfloat-abi=hard",
    "-ffp-contract=off",
    "-Wall",
    "-Wextra",
    "-Werror",
    "-pedantic",
    "-ffunction-sections",
    "-fdata-sections",
]


class CrossToolsMissingError(RuntimeError):
    """arm-none-eabi-gcc is not installed (scripts/install.sh installs it)."""


@dataclass(frozen=True)
class Footprint:
    flash_bytes: int
    ram_bytes: int
    per_file: dict[str, tuple[int, int]]  # file -> (flash, RAM)
    opt: str


def cross_tools_available() -> bool:
    return shutil.which(CROSS_CC) is not None and shutil.which(CROSS_SIZE) is not None


def cortex_m4_footprint(source_dir: Path, opt: str = "-Os") -> Footprint:
    """Compile every etc_*.c of ``source_dir`` for the Cortex-M4F and sum the section sizes."""
    if not cross_tools_available():
        raise CrossToolsMissingError(f"{CROSS_CC} not found: run scripts/install.sh")
    sources = sorted(Path(source_dir).glob("etc_*.c"))
    if not sources:
        raise FileNotFoundError(f"{source_dir}: no etc_*.c sources (run `etcgen emit`)")
    per: dict[str, tuple[int, int]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for src in sources:
            obj = Path(tmp) / (src.stem + ".o")
            cmd = [CROSS_CC, *CROSS_FLAGS, opt, f"-I{source_dir}", "-c", str(src), "-o", str(obj)]
            subprocess.run(cmd, check=True, capture_output=True, text=True)
            out = subprocess.run([CROSS_SIZE, str(obj)], check=True, capture_output=True, text=True)
            text, data, bss = (int(v) for v in out.stdout.splitlines()[1].split()[:3])
            per[src.name] = (text + data, data + bss)
    return Footprint(sum(f for f, _ in per.values()), sum(r for _, r in per.values()), per, opt)
