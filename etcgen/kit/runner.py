"""The pure-C back-to-back runner of an emitted controller: its sources (written by
``etcgen emit --tests`` into ``DIR/tests/``), and builds / runs on the host (gcc) and on the
PIL board under QEMU (arm-none-eabi-gcc, semihosting).

The CMake build runs the same sources with CTest (``CMakeLists.txt``); the functions here are
what the Python tests and the coverage measurement use.
"""

from __future__ import annotations

import math
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from etcgen.codegen.law_runner import STRICT as STRICT_FLAGS
from etcgen.codegen.render import c_float, render
from etcgen.config import ThrottleParams
from etcgen.control.prefilter import Prefilter
from etcgen.kit import vectors as vec
from etcgen.law.tables import LawTables
from etcgen.law.vectors import CATEGORIES
from etcgen.paths import firmware_dir
from etcgen.synthesis.artifact import ControllerArtifact

TESTS_DIR = "tests"
#: The runner's sources in DIR/tests (the platform mains are alternatives)
RUNNER_SOURCES = ("etc_vectors.c", "etc_test_runner.c")
HOST_MAIN, QEMU_MAIN = "etc_test_host.c", "etc_test_qemu.c"
PASS_LINE = "ETC_TESTS PASS"
KIT_FILES = (
    "etc_vectors.h",
    "etc_vectors.c",
    "etc_test_runner.h",
    "etc_test_runner.c",
    HOST_MAIN,
    QEMU_MAIN,
    "coverage.md",
)
FIRMWARE = firmware_dir()
ARM_FLAGS = ["-mcpu=cortex-m4", "-mthumb", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard"]
QEMU_TIMEOUT_S = 600.0


def c_value(x: float) -> str:
    """A float32 C expression, also for NaN and infinities (<math.h>)."""
    if math.isnan(x):
        return "NAN"
    if math.isinf(x):
        return "INFINITY" if x > 0 else "-INFINITY"
    return c_float(x)


def _vector_row(x: Any, du: float, *fields: str) -> str:
    """One C initialiser {{x}, du, fields...} of a law or budget vector."""
    xs = ", ".join(c_value(float(a)) for a in x)
    return f"{{{{{xs}}}, {c_value(float(du))}, {', '.join(fields)}}}"


def _law_rows(v: vec.LawVectors) -> list[str]:
    return [
        _vector_row(
            v.X[i], v.du[i], *(str(int(f[i])) for f in (v.level, v.region, v.ref_level, v.category))
        )
        for i in range(v.n)
    ]


def _budget_rows(v: vec.BudgetVectors) -> list[str]:
    return [
        _vector_row(
            v.X[i],
            v.du[i],
            f"{int(v.budget[i])}u",
            f"{int(v.work[i])}u",
            *(str(int(f[i])) for f in (v.level, v.region, v.truncated)),
        )
        for i in range(v.n)
    ]


def _step_rows(seqs: list[vec.StepSequence]) -> tuple[list[str], list[dict[str, Any]]]:
    rows: list[str] = []
    index: list[dict[str, Any]] = []
    for s in seqs:
        index.append(
            {
                "name": s.name,
                "theta0": c_value(s.theta0),
                "first": len(rows),
                "count": s.n,
                "compare": int(s.compare),
            }
        )
        for k in range(s.n):
            vals = (s.meas[k], s.ref[k], s.u[k], s.theta_hat[k], s.omega_hat[k])
            head = ", ".join(c_value(float(a)) for a in vals)
            dyn = ", ".join(str(int(d)) for d in s.dynamics[k])
            ints = f"{int(s.status[k])}, {int(s.region[k])}, {int(s.accepted[k])}"
            rows.append(f"{{{head}, {ints}, {{{dyn}}}}}")
    return rows, index


def test_sources(
    art: ControllerArtifact, tables: LawTables, p: ThrottleParams
) -> tuple[dict[str, str], dict[str, Any]]:
    """({'tests/<file>': text}, the manifest's 'tests' section) for an emitted directory."""
    law = vec.law_vectors(art, tables, p.firmware.law_work_budget)
    budget = vec.budget_vectors(tables, law)
    seqs = vec.step_sequences(art, p, tables.numeric)
    step_rows, index = _step_rows(seqs)
    common = {"param_hash": art.meta["param_hash"]}
    ctx = {
        "law_rows": _law_rows(law),
        "budget_rows": _budget_rows(budget),
        "step_rows": step_rows,
        "sequences": index,
        "categories": list(CATEGORIES),
        "law_du_tol": vec.LAW_DU_TOL,
        "level_diff_share": vec.LAW_LEVEL_DIFF_SHARE,
        "tol": vec.STEP_TOL,
        "settle": vec.STEP_SETTLE,
        "max_event_share": vec.STEP_MAX_EVENT_SHARE,
        "u_max": p.limits.u_max_V,
        "du_max": p.limits.du_max_V,
        "r_min": Prefilter.from_params(p).r_min_deg,  # the lowest reference: an invalid init
        "levels": art.n_levels,
        "reacquire": p.ukf.gate_reacquire,
        **common,
    }
    files = {}
    for name in ("etc_vectors.h", "etc_vectors.c", "etc_test_runner.h", "etc_test_runner.c"):
        files[name] = render(f"kit/{name}.j2", summary="Back-to-back test vectors.", **ctx)
    for name in (HOST_MAIN, QEMU_MAIN):
        files[name] = render(f"kit/{name}.j2", summary="Back-to-back runner main.", **common)
    section = {
        "law_vectors": {c: int((law.category == i).sum()) for i, c in enumerate(CATEGORIES)},
        "budget_vectors": budget.n,
        "step_sequences": {s.name: s.n for s in seqs},
        "contract_only": [s.name for s in seqs if not s.compare],
        "seed": vec.VECTOR_SEED,
        "tolerances": {
            "law_du_V": vec.LAW_DU_TOL,
            "law_level_diff_share": vec.LAW_LEVEL_DIFF_SHARE,
            "step": vec.STEP_TOL,
            "step_settle_samples": vec.STEP_SETTLE,
            "step_max_event_share": vec.STEP_MAX_EVENT_SHARE,
        },
    }
    return {f"{TESTS_DIR}/{k}": v for k, v in files.items()}, section


class BuildError(RuntimeError):
    """A compiler or linker failure, with the tail of its output."""


def compile_cmd(cmd: list[str], cwd: Path | None = None) -> None:
    """Run a compiler command; raise BuildError with its stderr on failure."""
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=cwd)
    if r.returncode != 0:
        raise BuildError(f"{Path(cmd[0]).name} failed ({r.returncode}):\n{r.stderr[-4000:]}")


@dataclass(frozen=True)
class RunnerResult:
    passed: bool
    log: str


def _sources(src: Path, main: str) -> list[str]:
    law = sorted(str(f) for f in src.glob("etc_*.c"))
    tests = [str(src / TESTS_DIR / n) for n in (*RUNNER_SOURCES, main)]
    return law + tests


def build_host(src: Path, exe: Path, flags: list[str] | None = None) -> Path:
    """gcc the host runner of the emitted directory ``src`` (strict flags, -O2 by default)."""
    exe.parent.mkdir(parents=True, exist_ok=True)
    opt = ["-O2"] if flags is None else flags
    cmd = ["gcc", *STRICT_FLAGS, *opt, f"-I{src}", f"-I{src / TESTS_DIR}"]
    cmd += [*_sources(src, HOST_MAIN), "-o", str(exe), "-lm"]
    compile_cmd(cmd)
    return exe


def run_host(exe: Path, cwd: Path | None = None) -> RunnerResult:
    r = subprocess.run([str(exe)], capture_output=True, text=True, cwd=cwd, timeout=600)
    return RunnerResult(r.returncode == 0 and PASS_LINE in r.stdout, r.stdout + r.stderr)


def cross_tools_present() -> bool:
    return all(shutil.which(t) for t in ("arm-none-eabi-gcc", "qemu-system-arm"))


def build_qemu(src: Path, elf: Path) -> Path:
    """arm-none-eabi-gcc the runner for QEMU's mps2-an386 (Cortex-M4F, -Os)."""
    elf.parent.mkdir(parents=True, exist_ok=True)
    pil = FIRMWARE / "pil"
    cmd = ["arm-none-eabi-gcc", *ARM_FLAGS, *STRICT_FLAGS, "-Os", f"-I{src}"]
    cmd += [f"-I{src / TESTS_DIR}", *_sources(src, QEMU_MAIN), str(pil / "startup.c")]
    cmd += ["-nostartfiles", "--specs=nano.specs", "--specs=nosys.specs", "-Wl,--gc-sections"]
    cmd += [f"-T{pil / 'mps2_an386.ld'}", "-o", str(elf), "-lm"]
    compile_cmd(cmd)
    return elf


def qemu_command(elf: Path) -> list[str]:
    return [
        "qemu-system-arm", "-machine", "mps2-an386", "-cpu", "cortex-m4", "-semihosting",
        "-display", "none", "-monitor", "none", "-serial", "none", "-kernel", str(elf),
    ]  # fmt: skip


def run_qemu(elf: Path, timeout_s: float = QEMU_TIMEOUT_S) -> RunnerResult:
    """Run the runner on the board; QEMU ends itself through semihosting SYS_EXIT (killed on
    timeout)."""
    try:
        r = subprocess.run(qemu_command(elf), capture_output=True, text=True, timeout=timeout_s)
    except subprocess.TimeoutExpired as exc:
        out = exc.stdout.decode() if isinstance(exc.stdout, bytes) else str(exc.stdout or "")
        return RunnerResult(False, out + f"\nQEMU timed out after {timeout_s} s")
    log = r.stdout + r.stderr  # QEMU writes the semihosting console to stderr
    return RunnerResult(r.returncode == 0 and PASS_LINE in log, log)


def failed_checks(log: str) -> int | None:
    """The runner's count of failed checks, None if the log has none (it crashed)."""
    for line in log.splitlines():
        if line.startswith("failed checks: "):
            return int(line.split(":")[1])
    return None


def summary_lines(log: str) -> list[str]:
    """The per-group lines of a runner log (etc_law:, etc_step ...)."""
    return [
        ln
        for ln in log.splitlines()
        if ln.startswith(("api:", "covariance", "etc_law:", "etc_step "))
    ]
