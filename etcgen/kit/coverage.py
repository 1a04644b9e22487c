"""Structural coverage of the generated C by the back-to-back vectors (gcc --coverage, gcovr).

The host runner (etcgen/kit/runner.py) is built without optimisation and with gcov
instrumentation, run once, and gcovr summarises statement (line) and branch coverage per
generated file. Every line or branch the vectors do not reach is listed with its reason: the
generator marks code that no input can reach (defensive checks of the tables' own invariants)
with a ``/* coverage: <reason> */`` comment on the line or the line above; an uncovered spot
without one is ``unexplained`` (a gap in the vectors, or dead code to remove).
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

from etcgen.codegen.law_runner import STRICT
from etcgen.kit.runner import HOST_MAIN, RUNNER_SOURCES, TESTS_DIR, compile_cmd, failed_checks

#: The generated files whose coverage counts (the runner and the vectors are not product code)
COVERED_FILES = ("etc_law.c", "etc_ukf.c", "etc_model.c", "etc_step.c")
REASON_TAG = "coverage:"
REASON_LOOKBACK = 4  # lines above an uncovered line searched for its annotation


class CoverageError(RuntimeError):
    pass


def _build(src: Path, work: Path) -> Path:
    """Compile every source to its own object (so the .gcda land in ``work``) and link."""
    objs = []
    sources = [src / n for n in COVERED_FILES if (src / n).exists()]
    sources += [src / TESTS_DIR / n for n in (*RUNNER_SOURCES, HOST_MAIN)]
    for s in sources:
        o = work / (s.stem + ".o")
        cmd = ["gcc", *STRICT, "-O0", "--coverage", f"-I{src}", f"-I{src / TESTS_DIR}"]
        compile_cmd([*cmd, "-c", str(s), "-o", str(o)])
        objs.append(str(o))
    exe = work / "etc_test_coverage"
    compile_cmd(["gcc", "--coverage", *objs, "-o", str(exe), "-lm"])
    return exe


def _gcovr(src: Path, work: Path) -> dict[str, Any]:
    cmd = [sys.executable, "-m", "gcovr", "--root", str(src), "--object-directory", str(work)]
    cmd += ["--json", "-", *(f"--filter={re.escape(str(src / n))}" for n in COVERED_FILES)]
    r = subprocess.run(cmd, check=True, capture_output=True, text=True, cwd=work)
    return dict(json.loads(r.stdout))


def _reason(lines: list[str], n: int) -> str | None:
    """The ``coverage:`` annotation of line n (1-based): a comment on the line or in the lines
    just above it (a block comment may span lines; its text up to ``*/``)."""
    for k in range(n - 1, max(n - 1 - REASON_LOOKBACK, -1), -1):
        if REASON_TAG in lines[k]:
            text = lines[k].split(REASON_TAG, 1)[1]
            j = k
            while "*/" not in text and j + 1 < len(lines):
                j += 1
                text += " " + lines[j].strip().lstrip("*").strip()
            return " ".join(text.split("*/", 1)[0].split())
    return None


def _file_report(src: Path, f: dict[str, Any]) -> dict[str, Any]:
    name = Path(f["file"]).name
    text = (src / name).read_text().splitlines()
    lines = [ln for ln in f["lines"] if not ln.get("gcovr/noncode", False)]
    n_lines = len(lines)
    hit_lines = sum(1 for ln in lines if ln["count"] > 0)
    branches = [(ln["line_number"], b) for ln in lines for b in ln.get("branches", [])]
    hit_br = sum(1 for _, b in branches if b["count"] > 0)
    gaps = []
    for ln in lines:
        n = int(ln["line_number"])
        missed_br = sum(1 for b in ln.get("branches", []) if b["count"] == 0)
        if ln["count"] == 0 or missed_br:
            what = "line" if ln["count"] == 0 else f"{missed_br} branch(es)"
            src_line = text[n - 1].strip() if n <= len(text) else ""
            reason = _reason(text, n)
            gaps.append({"line": n, "what": what, "code": src_line[:100], "reason": reason})
    return {
        "lines": [hit_lines, n_lines],
        "branches": [hit_br, len(branches)],
        "line_pct": round(100.0 * hit_lines / max(n_lines, 1), 2),
        "branch_pct": round(100.0 * hit_br / max(len(branches), 1), 2),
        "uncovered": gaps,
    }


def measure(src: Path) -> dict[str, Any]:
    """{file: {lines: [hit, total], branches: [hit, total], line_pct, branch_pct, uncovered}}
    of the generated files of the emitted directory ``src`` (with its tests/ sources)."""
    with tempfile.TemporaryDirectory(prefix="etc_cov_") as d:
        work = Path(d)
        exe = _build(src, work)
        r = subprocess.run([str(exe)], capture_output=True, text=True, cwd=work, timeout=900)
        if failed_checks(r.stdout) != 0:
            raise CoverageError(f"the coverage build of the runner failed:\n{r.stdout[-3000:]}")
        data = _gcovr(src, work)
    return {Path(f["file"]).name: _file_report(src, f) for f in data["files"]}


def unexplained(cov: dict[str, Any]) -> list[str]:
    """'file:line what' of every uncovered spot without a reason."""
    return [
        f"{name}:{g['line']} {g['what']}: {g['code']}"
        for name, c in cov.items()
        for g in c["uncovered"]
        if g["reason"] is None
    ]


def report_text(cov: dict[str, Any]) -> str:
    """The coverage report shipped in DIR/tests/coverage.md."""
    out = [
        "# Structural coverage of the generated C by the back-to-back vectors",
        "",
        "gcc --coverage -O0, one run of the host runner (tests/etc_test_host.c), gcovr.",
        "",
        "| file | statements (lines) | branches |",
        "|---|---|---|",
    ]
    for name, c in sorted(cov.items()):
        ln, br = c["lines"], c["branches"]
        out.append(
            f"| {name} | {ln[0]}/{ln[1]} ({c['line_pct']} %) | {br[0]}/{br[1]} "
            f"({c['branch_pct']} %) |"
        )
    out += ["", "## Not covered, with the reason", ""]
    for name, c in sorted(cov.items()):
        for g in c["uncovered"]:
            why = g["reason"] or "UNEXPLAINED (no coverage annotation)"
            out.append(f"- `{name}:{g['line']}` {g['what']}: `{g['code']}`: {why}")
    if not any(c["uncovered"] for c in cov.values()):
        out.append("- nothing: every line and branch is covered")
    return "\n".join(out) + "\n"
