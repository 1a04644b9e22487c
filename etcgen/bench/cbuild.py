"""Build C sources into a host shared library with gcc (cached under build/ by content hash)
and bind it with cffi, the declarations read from the C header (not retyped)."""

from __future__ import annotations

import hashlib
import re
import subprocess
from pathlib import Path
from typing import Any

import cffi

from etcgen.paths import build_dir

CFLAGS = ["-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic", "-ffp-contract=off"]


def build_shared(sources: list[Path], include_dirs: list[Path], name: str) -> Path:
    """gcc -shared of ``sources``; rebuilt only when a source, header or flag changes."""
    h = hashlib.sha256(" ".join(CFLAGS).encode())
    headers = [f for d in include_dirs for f in sorted(d.glob("*.h"))]
    for f in [*sources, *headers]:
        h.update(f.read_bytes())
    out = build_dir() / "sil" / f"lib{name}-{h.hexdigest()[:12]}.so"
    if not out.exists():
        out.parent.mkdir(parents=True, exist_ok=True)
        cmd = ["gcc", *CFLAGS, "-fPIC", "-shared", "-o", str(out)]
        cmd += [f"-I{d}" for d in include_dirs] + [str(s) for s in sources] + ["-lm"]
        subprocess.run(cmd, check=True, capture_output=True, text=True)
    return out


INT_DEFINE = re.compile(r"\s*#\s*define\s+[A-Za-z_]\w*\s+-?\d+\s*$")


LOCAL_INCLUDE = re.compile(r'\s*#\s*include\s+"([^"]+)"')


def declarations(header: Path, _seen: set[Path] | None = None) -> str:
    """The header's declarations for cffi: local ``#include "x.h"`` headers first (each once,
    from the same folder), integer #defines kept (cffi knows them), every other preprocessor
    line (guards, system includes, float constants) removed."""
    seen = set() if _seen is None else _seen
    seen.add(header.resolve())
    out: list[str] = []
    for line in header.read_text().splitlines():
        inc = LOCAL_INCLUDE.match(line)
        if inc:
            dep = (header.parent / inc.group(1)).resolve()
            if dep not in seen:
                out.append(declarations(dep, seen))
        elif INT_DEFINE.match(line) or not re.match(r"\s*#", line):
            out.append(line)
    return "\n".join(out)


def load(header: Path, library: Path) -> tuple[cffi.FFI, Any]:
    ffi = cffi.FFI()
    ffi.cdef(declarations(header))
    return ffi, ffi.dlopen(str(library))
