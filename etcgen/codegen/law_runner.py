"""A standalone driver of the generated etc_law (templates/etc_law_runner.c.j2) for the tests
and the benchmark: built with gcc next to (not into) an emitted directory, fed a binary file of
float32 states, it writes (level, region, du) per state or per-call times. Unlike the cffi
binding it can run under sanitizers and valgrind."""

from __future__ import annotations

import subprocess
import tempfile
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from etcgen.codegen.render import render
from etcgen.synthesis.law import LawResult

STRICT = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-ffp-contract=off"]
SANITIZE = ["-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-g", "-O1"]
RECORD = np.dtype([("level", "<i4"), ("region", "<i4"), ("du", "<f4")])


def build_runner(src: Path, out: Path, flags: list[str], param_hash: str = "n/a") -> Path:
    """gcc the runner with the emitted law sources of ``src`` into the executable ``out``."""
    out.parent.mkdir(parents=True, exist_ok=True)
    main = out.with_suffix(".c")
    main.write_text(
        render("etc_law_runner.c.j2", param_hash=param_hash, summary="etc_law test driver.")
    )
    cmd = ["gcc", *STRICT, *flags, f"-I{src}", str(main), str(src / "etc_law.c"), "-o", str(out)]
    subprocess.run([*cmd, "-lm"], check=True, capture_output=True, text=True)
    return out


def _write_states(X: NDArray[np.floating], path: Path) -> None:
    np.ascontiguousarray(np.atleast_2d(X), dtype="<f4").tofile(path)


def run_states(exe: Path, X: NDArray[np.floating]) -> tuple[LawResult, str]:
    """(results of etc_law for the states, the driver's stderr). Raises on a non-zero exit."""
    with tempfile.TemporaryDirectory() as d:
        inp, outp = Path(d) / "x.bin", Path(d) / "y.bin"
        _write_states(X, inp)
        r = subprocess.run([str(exe), "run", str(inp), str(outp)], capture_output=True, text=True)
        if r.returncode != 0:
            raise RuntimeError(f"{exe.name} failed ({r.returncode}): {r.stderr[-2000:]}")
        rec = np.fromfile(outp, dtype=RECORD)
    res = LawResult(
        rec["du"].astype(np.float64), rec["level"].astype(np.intp), rec["region"].astype(np.intp)
    )
    return res, r.stderr


def time_states(exe: Path, X: NDArray[np.floating], repeats: int = 5) -> NDArray[np.int64]:
    """Per-state time of one etc_law call (ns, the fastest of ``repeats``)."""
    with tempfile.TemporaryDirectory() as d:
        inp, outp = Path(d) / "x.bin", Path(d) / "t.bin"
        _write_states(X, inp)
        subprocess.run(
            [str(exe), "time", str(inp), str(outp), str(repeats)], check=True, capture_output=True
        )
        return np.fromfile(outp, dtype="<i8")
