"""One strict Jinja environment for every generated C file.

Numbers reach the templates only through filters that round-trip (a float32 literal parses back
to the same float32; a double literal to the same double), undefined names are errors, and the
output is deterministic: the same inputs give the same bytes (no timestamps, sorted iteration).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from importlib import resources
from pathlib import Path
from typing import Any

import jinja2
import numpy as np

from etcgen import __version__


def c_float(x: float) -> str:
    """A float32 literal that parses back to the same float32 value (9 significant digits)."""
    v = float(np.float32(x))
    if not math.isfinite(v):
        raise ValueError(f"c_float: non-finite value {x!r} cannot be a C constant")
    s = f"{v:.9g}"
    if "e" not in s and "." not in s:
        s += ".0"
    return s + "f"


def c_int(x: int) -> str:
    v = int(x)
    if not -(2**31) <= v < 2**31:
        raise ValueError(f"c_int: {x!r} does not fit int32_t")
    return str(v)


def c_int64(x: int) -> str:
    """An int64_t constant (INT64_C from <stdint.h>)."""
    v = int(x)
    if not -(2**63) < v < 2**63:
        raise ValueError(f"c_int64: {x!r} does not fit int64_t")
    return f"INT64_C({v})"


def c_floats(xs: Iterable[float], per_line: int = 6, indent: int = 4) -> str:
    """Comma-separated float32 literals, wrapped ``per_line`` to a line."""
    items = [c_float(x) for x in xs]
    pad = " " * indent
    lines = [", ".join(items[i : i + per_line]) for i in range(0, len(items), per_line)]
    return (",\n" + pad).join(lines)


def c_uint(x: int) -> str:
    """A uint32_t constant (suffix u)."""
    v = int(x)
    if not 0 <= v < 2**32:
        raise ValueError(f"c_uint: {x!r} does not fit uint32_t")
    return f"{v}u"


def c_uint32_or_int(x: int) -> str:
    """An int32_t constant, or a uint32_t one (suffix u) for 2^31 <= x < 2^32."""
    v = int(x)
    return f"{v}u" if 2**31 <= v < 2**32 else c_int(v)


def c_ints(xs: Iterable[int], per_line: int = 12, indent: int = 4) -> str:
    """Table entries: int32_t values, or uint32_t ones of an unsigned table."""
    items = [c_uint32_or_int(x) for x in xs]
    pad = " " * indent
    lines = [", ".join(items[i : i + per_line]) for i in range(0, len(items), per_line)]
    return (",\n" + pad).join(lines)


def environment() -> jinja2.Environment:
    env = jinja2.Environment(
        loader=jinja2.FileSystemLoader(str(resources.files("etcgen.templates"))),
        undefined=jinja2.StrictUndefined,
        keep_trailing_newline=True,
        trim_blocks=True,
        lstrip_blocks=True,
        autoescape=False,
    )
    env.filters.update(
        c_float=c_float,
        c_int=c_int,
        c_uint=c_uint,
        c_int64=c_int64,
        c_floats=c_floats,
        c_ints=c_ints,
    )
    env.globals["etcgen_version"] = __version__
    return env


def render(template: str, **context: Any) -> str:
    return environment().get_template(template).render(**context)


def write_files(out_dir: Path, files: dict[str, str]) -> list[Path]:
    """Write all files or none: each is written to a temporary name, then renamed. A name may
    hold a subdirectory (``tests/etc_vectors.c``)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    tmp = {}
    for name in files:
        dest = out_dir / name
        tmp[name] = dest.parent / f".{dest.name}.tmp"
    try:
        for name, text in sorted(files.items()):
            tmp[name].parent.mkdir(parents=True, exist_ok=True)
            tmp[name].write_text(text)
    except OSError:
        for t in tmp.values():
            t.unlink(missing_ok=True)
        raise
    paths = []
    for name in sorted(files):
        dest = out_dir / name
        tmp[name].replace(dest)
        paths.append(dest)
    return paths
