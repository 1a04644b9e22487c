"""Build C sources into a host shared library with gcc (cached under build/ by content hash)
and bind it with cffi, the declarations read from the C header (not retyped)."""

from __future__ import annotations

import hashlib
import re
import subprocess
from pathlib import Path
from typing import Any

import cffi

ROOT = Path(__file__).resolve().parent.parent
CFLAGS = ["-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic", "-ffp-contract=off"]


def build_shared(sources: list[Path], include_dirs: list[Path], name: str) -> Path:
    """gcc -shared of ``sources``; rebuilt only when a source, header or flag changes."""
    h = hashlib.sha256(" ".join(CFLAGS).encode())
    headers = [f for d in include_dirs for f in sorted(d.glob("*.h"))]
    for f in [*sources, *headers]:
        h.update(f.read_bytes())
    out = ROOT / "build" / "sil" / f"lib{name}-{h.hexdigest()[:12]}.so"
    if not out.exists():
        out.parent.mkdir(parents=True, exist_ok=True)
        cmd = ["gcc", *CFLAGS, "-fPIC", "-shared", "-o", str(out)]
        cmd += [f"-I{d}" for d in include_dirs] + [str(s) for s in sources] + ["-lm"]
        subprocess.run(cmd, check=True, capture_output=True, text=True)
    return out


INT_DEFINE = re.compile(r"\s*#\s*define\s+[A-Za-z_]\w*\s+-?\d+\s*$")


def declarations(header: Path) -> str:
    """The header's declarations for cffi: integer #defines kept (cffi knows them), every other
    preprocessor line (guards, includes, float constants) removed."""
    lines = header.read_text().splitlines()
    return "\n".join(x for x in lines if INT_DEFINE.match(x) or not re.match(r"\s*#", x))


def load(header: Path, library: Path) -> tuple[cffi.FFI, Any]:
    ffi = cffi.FFI()
    ffi.cdef(declarations(header))
    return ffi, ffi.dlopen(str(library))
