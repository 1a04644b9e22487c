"""libFuzzer campaigns over the emitted C: ``etcgen fuzz``.

Two harnesses (``templates/kit/fuzz_law.c.j2``, ``fuzz_step.c.j2``) are rendered next to, not
into, an emitted source directory and built with clang 14 and
``-fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all``:

* ``law``: ``etc_law`` on one xbar per input (raw float bit patterns mixed with values mapped
  into the law's input box);
* ``step``: ``etc_init`` and a sequence of ``etc_step`` calls per input (raw bits, values beyond
  and inside the sensor range, a drifting plausible plate).

The harnesses check the documented invariants on every call and abort on a violation, so
libFuzzer records the input as a crash; the limits (u_max, du_max, the sensor range) come from
the parameter file, not from the code under test. The seed corpus is made of realistic states:
region and X^I centres of the artifact (when it is at hand) and rest / step sequences.
"""

from __future__ import annotations

import functools
import hashlib
import math
import re
import shutil
import struct
import subprocess
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from etcgen.codegen.render import render
from etcgen.config import ThrottleParams, load_params
from etcgen.synthesis.artifact import ControllerArtifact

CLANG = "clang-14"
TARGETS = ("law", "step")
SANITIZE = ["-fsanitize=fuzzer,address,undefined", "-fno-sanitize-recover=all"]
CFLAGS = ["-std=c99", "-g", "-O1", "-ffp-contract=off", "-Wall", "-Wextra", "-Werror", "-pedantic"]
MAX_LEN = {"law": 32, "step": 5 + 9 * 256}  # one xbar; an init and up to 256 samples (1.28 s)
DRIFT_DEG = 1.0  # the plausible plate moves up to 1 deg per 5 ms sample
FINDING = re.compile(r"^(crash|leak|timeout|oom)-")
MESSAGE = re.compile(
    r"INVARIANT VIOLATED: .*|runtime error: .*|ERROR: (AddressSanitizer|libFuzzer).*"
)


@dataclass
class TargetResult:
    """One libFuzzer run of one harness."""

    target: str
    seconds: float
    executions: int
    corpus: int
    seeds: int
    coverage: int
    counters: int  # coverage points of the instrumented code (libFuzzer's inline counters)
    findings: list[str] = field(default_factory=list)
    violations: list[str] = field(default_factory=list)
    exit_codes: list[int] = field(default_factory=list)


@functools.lru_cache(maxsize=1)
def fuzzer_available() -> bool:
    """clang-14 with the libFuzzer runtime (libclang-rt-14-dev) present and working."""
    if shutil.which(CLANG) is None:
        return False
    with tempfile.TemporaryDirectory() as d:
        src = Path(d) / "t.c"
        src.write_text(
            "#include <stddef.h>\n#include <stdint.h>\n"
            "int LLVMFuzzerTestOneInput(const uint8_t *d, size_t n) {\n"
            "    (void)d; (void)n; return 0;\n}\n"
        )
        r = subprocess.run(
            [CLANG, *SANITIZE, str(src), "-o", str(Path(d) / "t")], capture_output=True, check=False
        )
        return r.returncode == 0


def _c_double(x: float) -> str:
    v = float(x)
    if not math.isfinite(v):
        raise ValueError(f"non-finite limit {x!r}")
    return repr(v)


def law_box(src: Path) -> tuple[list[float], list[float]]:
    """The law's input box (etc_in_lo / etc_in_hi of etc_law.c): the sampling range only."""
    text = (src / "etc_law.c").read_text()

    def table(name: str) -> list[float]:
        m = re.search(rf"{name}\[[^\]]*\]\s*=\s*\{{([^}}]*)\}}", text)
        if m is None:
            raise ValueError(f"{src / 'etc_law.c'}: no table {name}")
        return [float(v.strip().rstrip("fF")) for v in m.group(1).split(",") if v.strip()]

    return table("etc_in_lo"), table("etc_in_hi")


def harness_source(src: Path, target: str, params: ThrottleParams) -> str:
    """The rendered harness of ``target`` for the sources in ``src``."""
    if target not in TARGETS:
        raise ValueError(f"unknown fuzz target {target!r} (law, step)")
    ctx: dict[str, Any] = {
        "param_hash": params.hash(),
        "summary": f"libFuzzer harness ({target}) of {src.name}.",
        "u_max": _c_double(params.limits.u_max_V),
        "du_max": _c_double(params.limits.du_max_V),
    }
    if target == "law":
        lo, hi = law_box(src)
        ctx.update(box_lo=[_c_double(v) for v in lo], box_hi=[_c_double(v) for v in hi])
    else:
        ctx.update(
            sensor_min=_c_double(params.sensor.min_deg),
            sensor_max=_c_double(params.sensor.max_deg),
            drift=_c_double(DRIFT_DEG),
        )
    return render(f"kit/fuzz_{target}.c.j2", **ctx)


def _target_sources(src: Path, target: str) -> list[Path]:
    if target == "law":
        return [src / "etc_law.c"]
    return sorted(src.glob("etc_*.c"))


def build(src: Path, target: str, work_dir: Path, params: ThrottleParams) -> Path:
    """The fuzzer executable of ``target`` (rebuilt only when a source or flag changes)."""
    harness = harness_source(src, target, params)
    sources = _target_sources(src, target)
    h = hashlib.sha256(" ".join([CLANG, *SANITIZE, *CFLAGS]).encode() + harness.encode())
    for f in [*sources, *sorted(src.glob("*.h"))]:
        h.update(f.read_bytes())
    work_dir.mkdir(parents=True, exist_ok=True)
    exe = work_dir / f"fuzz_{target}-{h.hexdigest()[:12]}"
    if not exe.exists():
        c = work_dir / f"fuzz_{target}.c"
        c.write_text(harness)
        cmd = [CLANG, *CFLAGS, *SANITIZE, f"-I{src}", str(c), *map(str, sources), "-lm"]
        r = subprocess.run([*cmd, "-o", str(exe)], capture_output=True, text=True, check=False)
        if r.returncode != 0:
            raise RuntimeError(f"building the {target} harness failed:\n{r.stderr[-4000:]}")
    return exe


# ---------------------------------------------------------------- seed corpus


def _raw(x: float) -> bytes:
    """A component in raw-bits mode (mode byte 0) with the float32 value x."""
    return b"\x00" + struct.pack("<f", x)


def law_seeds(src: Path, art: ControllerArtifact | None, n_max: int = 400) -> list[bytes]:
    """xbar seeds in raw-bits mode: centres of (a sample of) the regions and X^I pieces when the
    artifact is given, states just outside them, and resting states over the law's box."""
    lo, hi = law_box(src)
    states: list[np.ndarray] = []
    if art is not None:
        from etcgen.law.vectors import facet_states
        from etcgen.synthesis.augmented import NXB

        rng = np.random.default_rng(0)
        polys = [art.region(k) for k in range(art.n_regions)] + art.xi_pieces()
        pick = rng.choice(len(polys), size=min(len(polys), n_max // 2), replace=False)
        states += [polys[int(k)].chebyshev()[0][:NXB] / art.scale for k in sorted(pick)]
        states += list(facet_states(art, n_max // 8, rng, 1.0))
    for theta in np.linspace(lo[1], hi[1], 12):
        for dr in (0.0, 0.5, -2.0):
            states.append(np.array([0.0, theta, 0.0, 0.0, np.clip(theta + dr, lo[4], hi[4])]))
    return [b"".join(_raw(float(v)) for v in x) for x in states]


def _theta_drift(delta: float) -> bytes:
    """theta mode 4: previous measurement + delta (|delta| <= DRIFT_DEG)."""
    d = max(-DRIFT_DEG, min(DRIFT_DEG, delta))
    return struct.pack("<I", round((d + DRIFT_DEG) / (2 * DRIFT_DEG) * 0xFFFFFFFF))


def _sample(delta: float, ref: float | None) -> bytes:
    """One etc_step record: drifting theta, and ref raw (mode 0) or held (mode 8)."""
    if ref is None:
        return bytes([0x84]) + _theta_drift(delta) + bytes(4)
    return bytes([0x04]) + _theta_drift(delta) + struct.pack("<f", ref)


def step_seeds(params: ThrottleParams, n_samples: int = 200) -> list[bytes]:
    """Rest and step-response sequences: the measured plate approaches the reference like a
    first-order loop (time constant 25 ms), a few with a NaN or an out-of-range sample."""
    lo, hi = params.sensor.min_deg, params.sensor.max_deg
    seeds = []
    for theta0 in (lo + 5.0, params.lh_low_deg, 30.0, 60.0, hi - 8.0):
        for step in (0.0, 0.5, -1.0, 5.0, 20.0, -15.0):
            ref = min(hi - 5.0, max(lo + 2.0, theta0 + step))
            out = [_raw(theta0)]
            theta = theta0
            for k in range(n_samples):
                delta = 0.2 * (ref - theta)
                theta += max(-DRIFT_DEG, min(DRIFT_DEG, delta))
                out.append(_sample(delta, ref if k == 0 else None))
            seeds.append(b"".join(out))
    bad = bytearray(seeds[8])
    for k, value in ((20, math.nan), (40, hi + 3.0)):  # a NaN and an out-of-range measurement
        at = 5 + 9 * k
        bad[at : at + 5] = b"\x00" + struct.pack("<f", value)
    seeds.append(bytes(bad))
    return seeds


def write_seeds(corpus: Path, seeds: list[bytes]) -> int:
    corpus.mkdir(parents=True, exist_ok=True)
    for s in seeds:
        (corpus / f"seed-{hashlib.sha1(s).hexdigest()}").write_bytes(s)
    return len(seeds)


# ---------------------------------------------------------------- running


def _parse_log(log: str) -> tuple[int, int, list[str], int]:
    """(executions, coverage, violation / sanitizer messages, counters) of a libFuzzer log."""
    m = re.findall(r"stat::number_of_executed_units:\s*(\d+)", log)
    runs = [int(x) for x in re.findall(r"^#(\d+)\s", log, re.M)]
    executions = int(m[-1]) if m else max(runs, default=0)
    cov = [int(x) for x in re.findall(r"\bcov: (\d+)", log)]
    messages = [x.group(0).strip() for x in MESSAGE.finditer(log)]
    counters = re.findall(r"\((\d+) inline 8-bit counters\)", log)
    return (
        executions,
        max(cov, default=0),
        list(dict.fromkeys(messages))[:20],
        int(counters[0]) if counters else 0,
    )


def fuzz(
    exe: Path, target: str, corpus: Path, seconds: float, out: Path, jobs: int = 1, seed: int = 1
) -> TargetResult:
    """``jobs`` libFuzzer processes on a shared corpus for ``seconds`` (each stops at its
    first finding); crash files go to ``out/findings_<target>/``."""
    found = out / f"findings_{target}"
    found.mkdir(parents=True, exist_ok=True)
    n_seeds = len(list(corpus.iterdir()))
    opts = [
        f"-max_total_time={max(1, round(seconds))}",
        f"-max_len={MAX_LEN[target]}",
        "-timeout=10",
        "-rss_limit_mb=2048",
        "-print_final_stats=1",
        f"-artifact_prefix={found}/",
    ]
    logs = [out / f"fuzz_{target}-{j}.log" for j in range(jobs)]
    t0 = time.monotonic()
    procs = []
    for j, log in enumerate(logs):
        with log.open("w") as f:
            cmd = [str(exe), *opts, f"-seed={seed + j}", str(corpus)]
            procs.append(subprocess.Popen(cmd, stdout=f, stderr=subprocess.STDOUT, cwd=out))
    codes = [p.wait(timeout=seconds + 600) for p in procs]
    elapsed = time.monotonic() - t0
    parsed = [_parse_log(log.read_text(errors="replace")) for log in logs]
    return TargetResult(
        target=target,
        seconds=round(elapsed, 1),
        executions=sum(p[0] for p in parsed),
        corpus=len(list(corpus.iterdir())),
        seeds=n_seeds,
        coverage=max(p[1] for p in parsed),
        counters=max(p[3] for p in parsed),
        findings=sorted(str(f) for f in found.iterdir() if FINDING.match(f.name)),
        violations=list(dict.fromkeys(m for p in parsed for m in p[2])),
        exit_codes=codes,
    )


def run_campaign(
    src_dir: Path,
    target: str,
    seconds: float,
    work_dir: Path,
    *,
    art: ControllerArtifact | None = None,
    params: ThrottleParams | None = None,
    jobs: int = 1,
    seed: int = 1,
    seed_corpus: bool = True,
) -> dict[str, Any]:
    """Fuzz ``target`` (law, step or both, ``seconds`` each) on the sources of ``src_dir``;
    the work (harness, executables, corpus, crash files, logs) goes to ``work_dir``. Returns the
    totals and the per-target results; ``ok`` is False on any finding."""
    p = params if params is not None else load_params()
    src, work = Path(src_dir).resolve(), Path(work_dir).resolve()
    if work == src or src in work.parents:
        raise ValueError("the fuzz work directory must not be the emitted directory")
    results = []
    for t in TARGETS if target == "both" else (target,):
        exe = build(src, t, work / "bin", p)
        corpus = work / f"corpus_{t}"
        corpus.mkdir(parents=True, exist_ok=True)
        if seed_corpus:
            write_seeds(corpus, law_seeds(src, art) if t == "law" else step_seeds(p))
        results.append(fuzz(exe, t, corpus, seconds, work, jobs, seed))
    findings = sum(len(r.findings) for r in results)
    return {
        "sources": str(src),
        "work_dir": str(work),
        "seconds_per_target": seconds,
        "executions": sum(r.executions for r in results),
        "findings": findings,
        "ok": findings == 0,
        "targets": {r.target: asdict(r) for r in results},
    }


def summary_text(out: dict[str, Any]) -> str:
    lines = [f"fuzz {out['sources']} ({out['seconds_per_target']} s per target)"]
    for t, r in out["targets"].items():
        lines.append(
            f"  {t}: {r['executions']} executions in {r['seconds']} s, corpus {r['corpus']} "
            f"(seeds {r['seeds']}), coverage {r['coverage']} of {r['counters']} counters, "
            f"findings {len(r['findings'])}"
        )
        lines += [f"    {f}" for f in r["findings"]] + [f"    {v}" for v in r["violations"]]
    lines.append("  OK: no findings" if out["ok"] else f"  FAILED: {out['findings']} finding(s)")
    return "\n".join(lines)
