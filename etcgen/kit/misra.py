"""MISRA C:2012 report of the emitted C and the hand-written firmware:
``etcgen misra``.

cppcheck (Debian, 2.10) with its ``misra`` addon checks the emitted sources (the files of
``manifest.json``) and ``firmware/``. Every finding is listed individually in
``<sources>/misra_report.md`` with its rule, the rule's category and either the documented
deviation that covers it (``misra_deviations.toml``: one entry per rule and construct, i.e. per
file and function / object / macro, each with its reason) or ``UNDOCUMENTED``. An undocumented
finding, a cppcheck error or an unknown rule makes the check fail.

Large law tables: cppcheck needs many minutes on the ~2 MB ``etc_law.c`` of the default
controller (its value flow over the const initialisers). A file above ``FULL_BYTES`` is
therefore analysed in a *table view*: every line of code and every declaration is kept, but
each long const initialiser keeps only its first ``KEEP_LINES`` lines and the lines holding its
smallest and largest entry (the entries are uniform literals of one code-generator filter; the
extremes carry the widest essential type). Line numbers are preserved (the cut lines are blank),
so findings point at the real file; cppcheck's own (non-MISRA) value-flow findings of such a
view are dropped. ``full=True`` (``etcgen misra --full``) analyses everything.
"""

from __future__ import annotations

import fnmatch
import json
import re
import shutil
import subprocess
import tempfile
import time
import tomllib
from collections import Counter
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

CPPCHECK = "cppcheck"
REPORT = "misra_report.md"
FULL_BYTES = 400_000
KEEP_LINES = 4
CATEGORIES = ("mandatory", "required", "advisory")
OPTIONS = ["--addon=misra", "--std=c99", "--language=c", "--platform=unix32", "-q"]
TEMPLATE = "{file}\t{line}\t{column}\t{severity}\t{id}\t{message}"
MISRA_ID = "misra-c2012-"
IGNORED = ("missingIncludeSystem", "checkersReport")


@dataclass(frozen=True)
class Finding:
    """One cppcheck message; ``rule`` is set for MISRA findings."""

    file: str  # path as reported (relative to the checked group's directory)
    group: str  # "generated" or "firmware"
    line: int
    column: int
    rule: str
    message: str
    scope: str = ""

    @property
    def where(self) -> str:
        return f"{self.group}/{self.file}:{self.line}"


@dataclass(frozen=True)
class Deviation:
    id: str
    rule: str
    files: tuple[str, ...]
    scopes: tuple[str, ...]
    reason: str

    def covers(self, f: Finding) -> bool:
        name = Path(f.file).name
        return (
            f.rule == self.rule
            and any(fnmatch.fnmatch(name, p) for p in self.files)
            and f.scope in self.scopes
        )


def _data(name: str) -> dict[str, Any]:
    return tomllib.loads(resources.files("etcgen.kit").joinpath(name).read_text())


def rules() -> dict[str, dict[str, str]]:
    """{rule number: {category, summary}} (misra_rules.toml)."""
    return dict(_data("misra_rules.toml")["rules"])


def deviations() -> list[Deviation]:
    out = []
    for d in _data("misra_deviations.toml")["deviation"]:
        out.append(
            Deviation(d["id"], d["rule"], tuple(d["files"]), tuple(d["scopes"]), d["reason"])
        )
    return out


def cppcheck_available() -> bool:
    return shutil.which(CPPCHECK) is not None


def cppcheck_version() -> str:
    r = subprocess.run([CPPCHECK, "--version"], capture_output=True, text=True, check=False)
    return r.stdout.strip()


# ---------------------------------------------------------------- scopes


_COMMENT = re.compile(r"/\*.*?\*/|//[^\n]*", re.S)
_FUNC = re.compile(r"(\w+)\s*\((?:[^()]|\([^()]*\))*\)\s*$")
_NAME = re.compile(r"(\w+)\s*(?:\[[^\]]*\]\s*)*(?:=|;|$)")


def _blank_comments(text: str) -> str:
    """Comments replaced by spaces (newlines kept, so line numbers stay)."""
    return _COMMENT.sub(lambda m: re.sub(r"[^\n]", " ", m.group(0)), text)


def _decl_name(stmt: str) -> str:
    s = stmt.strip()
    if s.startswith("#"):
        m = re.match(r"#\s*(define|include|if|ifdef|ifndef|error)\s*[<\"]?([\w./]*)", s)
        return m.group(2) if m else "#"
    f = _FUNC.search(s)
    if f:
        return f.group(1)
    m = re.search(r"struct\s+(\w+)\s*$", s)
    if m:
        return m.group(1)
    m = _NAME.search(s.rstrip("= {").strip() + ";")
    return m.group(1) if m else "file"


def line_scopes(text: str) -> list[str]:
    """For every line (index 0 = line 1): the function it lies in, or the file-scope object,
    type, macro or header it declares (the key of a deviation's ``scopes``)."""
    out: list[str] = []
    depth, block, stmt = 0, "", ""
    for line in _blank_comments(text).split("\n"):
        if depth == 0 and line.strip().startswith("#"):
            out.append(_decl_name(line))
            continue
        label = block if depth > 0 else ""
        for ch in line:
            if depth == 0 and ch == "{":
                block = _decl_name(stmt)
                label = label or block
            if ch == "{":
                depth += 1
            elif ch == "}":
                depth -= 1
                stmt = "" if depth == 0 else stmt
            elif depth == 0:
                stmt = "" if ch == ";" else stmt + ch
        if not label and line.strip():
            label = block if depth > 0 else _decl_name(stmt.strip() or line.strip().rstrip(";"))
        out.append(label)
    return out


# ---------------------------------------------------------------- the analysis view


def _number(tok: str) -> float | None:
    t = tok.strip().rstrip("uUlLfF")
    try:
        return float(t)
    except ValueError:
        return None


_HEAD = re.compile(r"^(static\s+const\s+\w+\s+\w+)\[(\d+)\]((?:\[[^\]]+\])*)\s*=\s*\{\s*$")


def _units(lines: list[str], body: range) -> list[list[int]]:
    """The initialiser's lines grouped into whole elements: a unit ends where the brace depth
    inside the initialiser returns to 0 (a row of a 2-D table may span lines)."""
    units: list[list[int]] = []
    depth, cur = 0, []
    for k in body:
        cur.append(k)
        depth += lines[k].count("{") - lines[k].count("}")
        if depth == 0:
            units.append(cur)
            cur = []
    return units + ([cur] if cur else [])


def _reduce(lines: list[str], out: list[str], i: int, body: range, keep: int) -> None:
    """Cut the initialiser of the table declared on line i (see :func:`table_view`)."""
    m = _HEAD.match(lines[i])
    assert m is not None
    units = _units(lines, body)
    text = {id(u): " ".join(lines[k] for k in u) for u in units}
    vals = {
        key: [v for v in map(_number, re.split(r"[,{}\s]+", text[key])) if v is not None]
        for key in text
    }
    with_vals = [u for u in units if vals[id(u)]]
    lo = min(with_vals, key=lambda u: min(vals[id(u)]))
    hi = max(with_vals, key=lambda u: max(vals[id(u)]))
    kept = [u for n, u in enumerate(units) if n < keep or u is lo or u is hi]
    count = 0
    for u in units:
        if any(u is k for k in kept):
            rows = len(re.findall(r"\{[^{}]*\}", text[id(u)]))
            count += rows if m.group(3) else len(vals[id(u)])
        else:
            for k in u:
                out[k] = ""
    for u in kept:
        last = u[-1]
        out[last] = lines[last].rstrip().rstrip(",") + ("" if u is kept[-1] else ",")
    out[i] = f"{m.group(1)}[{count}]{m.group(3)} = {{"


def table_view(text: str, keep: int = KEEP_LINES) -> str:
    """``text`` with each long initialiser reduced (see the module doc): its first ``keep``
    elements (lines of a 1-D table, rows of a 2-D one) and those holding its smallest and
    largest entry; the array's first dimension (an integer literal; a table with a macro
    dimension is left alone) is rewritten to the kept element count; line numbers unchanged."""
    lines = text.split("\n")
    out = list(lines)
    i = 0
    while i < len(lines):
        end = i + 1
        if _HEAD.match(lines[i]):
            while end < len(lines) and not lines[end].startswith("};"):
                end += 1
            if end - i - 1 > keep + 2:
                _reduce(lines, out, i, range(i + 1, end), keep)
        i = end
    return "\n".join(out)


def _stage(files: list[Path], dest: Path, full: bool) -> list[str]:
    """Copy ``files`` to ``dest`` (big ones as their table view); the names of the reduced."""
    dest.mkdir(parents=True, exist_ok=True)
    reduced = []
    for f in files:
        text = f.read_text()
        if not full and len(text.encode()) > FULL_BYTES:
            text = table_view(text)
            reduced.append(f.name)
        (dest / f.name).write_text(text)
    return reduced


# ---------------------------------------------------------------- running cppcheck


def generated_files(src: Path) -> list[Path]:
    """The emitted C files: those of manifest.json, else every *.c / *.h of ``src``."""
    man = src / "manifest.json"
    if man.exists():
        names = json.loads(man.read_text())["files"]
        return [src / n for n in sorted(names) if n.endswith((".c", ".h")) and "/" not in n]
    return sorted([*src.glob("*.c"), *src.glob("*.h")])


def firmware_files(fw: Path) -> list[Path]:
    return sorted([*fw.rglob("*.c"), *fw.rglob("*.h")])


def _parse(out: str, group: str, texts: dict[str, str], reduced: list[str]) -> list[Finding]:
    """cppcheck's output rows; a MISRA finding's rule is its number ("10.4"), any other
    cppcheck message's "cppcheck:<id>" (also listed, also needs a deviation; not taken from a
    file in its table view, whose cut tables falsify value-flow checks such as bounds)."""
    findings = []
    scopes = {name: line_scopes(t) for name, t in texts.items()}
    for row in out.splitlines():
        parts = row.split("\t")
        if len(parts) != 6 or parts[4] in IGNORED:
            continue
        file, line, col, _sev, ident, msg = parts
        if file not in texts:
            continue  # a header of another group, reported there
        misra = ident.startswith(MISRA_ID)
        if not misra and file in reduced:
            continue
        rule = ident[len(MISRA_ID) :] if misra else f"cppcheck:{ident}"
        n = int(line) if line.isdigit() else 0
        sc = scopes[file]
        scope = sc[n - 1] if 0 < n <= len(sc) else ""
        findings.append(Finding(file, group, n, int(col or 0), rule, "" if misra else msg, scope))
    return findings


def run_cppcheck(
    files: list[Path], group: str, include: list[Path], work: Path, full: bool = False
) -> tuple[list[Finding], list[str]]:
    """cppcheck + misra addon over ``files`` (staged into ``work/group``); (findings, the
    files analysed in their table view)."""
    stage = work / group
    reduced = _stage(files, stage, full)
    rel = [str(Path(f.name)) for f in files]
    inc = [f"-I{d}" for d in include]
    cmd = [CPPCHECK, *OPTIONS, f"--template={TEMPLATE}", *inc, *rel]
    r = subprocess.run(cmd, cwd=stage, capture_output=True, text=True, check=False)
    texts = {f.name: f.read_text() for f in files}
    return _parse(r.stdout + "\n" + r.stderr, group, texts, reduced), reduced


def _firmware_groups(fw: Path) -> list[tuple[str, list[Path]]]:
    """firmware/ by folder (each folder is staged flat, like its build)."""
    groups = []
    for d in sorted({f.parent for f in firmware_files(fw)}):
        groups.append((f"firmware/{d.relative_to(fw)}", firmware_files(d)))
    return groups


def analyse(
    src: Path, firmware: Path | None, full: bool = False
) -> tuple[list[Finding], list[str], float]:
    """(findings of the generated sources and the firmware, reduced files, seconds)."""
    t0 = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="etc-misra-") as d:
        work = Path(d)
        findings, reduced = run_cppcheck(generated_files(src), "generated", [], work, full)
        if firmware is not None:
            for group, files in _firmware_groups(firmware):
                inc = [work / "generated", firmware / "pid"]
                f, _ = run_cppcheck(files, group, inc, work, full)
                findings += f
    return findings, reduced, time.monotonic() - t0


# ---------------------------------------------------------------- the report

Row = tuple[Finding, str, Deviation | None]


def classify(findings: list[Finding]) -> list[Row]:
    """(finding, category, the deviation covering it or None), generated code first; the
    category of a non-MISRA cppcheck message is ``cppcheck``, of a rule missing from
    misra_rules.toml ``unknown``."""
    known, devs = rules(), deviations()
    out: list[Row] = []
    order = sorted(
        findings, key=lambda f: (f.group != "generated", f.group, f.file, f.line, f.column)
    )
    for f in order:
        cat = (
            "cppcheck"
            if f.rule.startswith("cppcheck:")
            else known.get(f.rule, {}).get("category", "unknown")
        )
        out.append((f, cat, next((d for d in devs if d.covers(f)), None)))
    return out


def _rule_key(rule: str) -> tuple[int, ...]:
    return tuple(int(x) for x in rule.split(".") if x.isdigit()) or (999,)


def _top(group: str) -> str:
    return group.split("/")[0]


def counts(rows: list[Row]) -> dict[str, Any]:
    """Totals: per group and category, per rule, deviated / undocumented."""
    misra = [r for r in rows if r[1] != "cppcheck"]
    per = {
        g: Counter(c for f, c, _ in misra if _top(f.group) == g) for g in ("generated", "firmware")
    }
    req = [r for r in misra if r[0].group == "generated" and r[1] in ("mandatory", "required")]
    used = Counter(d.id for _, _, d in rows if d is not None)
    return {
        "findings": len(misra),
        "cppcheck_findings": len(rows) - len(misra),
        "deviated": sum(used.values()),
        "undocumented": sum(1 for r in rows if r[2] is None),
        "by_category": {g: {c: per[g].get(c, 0) for c in CATEGORIES} for g in per},
        "unknown_rules": sum(1 for r in misra if r[1] == "unknown"),
        "by_rule": dict(
            sorted(Counter(f.rule for f, _, _ in rows).items(), key=lambda kv: _rule_key(kv[0]))
        ),
        "required_in_generated": len(req),
        "undocumented_required_in_generated": sum(1 for r in req if r[2] is None),
        "deviations_used": dict(sorted(used.items())),
    }


def _rule_table(rows: list[Row]) -> list[str]:
    known = rules()
    per = Counter((f.rule, _top(f.group)) for f, _, _ in rows)
    undoc = Counter(f.rule for f, _, d in rows if d is None)
    cat = {f.rule: c for f, c, _ in rows}
    out = [
        "| rule | category | summary | generated | firmware | undocumented |",
        "|---|---|---|---|---|---|",
    ]
    for rule in sorted(cat, key=_rule_key):
        summary = known.get(rule, {}).get("summary", "(a cppcheck check, not MISRA)")
        out.append(
            f"| {rule} | {cat[rule]} | {summary} | {per[(rule, 'generated')]} "
            f"| {per[(rule, 'firmware')]} | {undoc[rule]} |"
        )
    return out


def _header_lines(header: dict[str, Any]) -> list[str]:
    out = [
        "# MISRA C:2012 report",
        "",
        f"`etcgen misra` ({header['cppcheck']} with its misra addon, `{' '.join(OPTIONS)}`) over",
        f"the emitted sources ({', '.join(header['generated'])})",
        f"and the hand-written firmware ({header['firmware'] or 'not checked'}).",
        "Rule numbers come from the addon; the categories and one-line summaries are ours",
        "(etcgen/kit/misra_rules.toml); the deviations with their reasons are",
        "etcgen/kit/misra_deviations.toml (one entry per rule and construct).",
        "",
    ]
    if header["reduced"]:
        out += [
            "Analysed in the table view (every line of code; long const initialisers reduced to",
            f"their first {KEEP_LINES} lines and the lines of their extreme entries; `--full` for",
            f"everything): {', '.join(header['reduced'])}.",
            "",
        ]
    return out


def _summary_lines(c: dict[str, Any]) -> list[str]:
    out = ["## Summary", ""]
    for g, cats in c["by_category"].items():
        out.append(f"- {g}: " + ", ".join(f"{k} {v}" for k, v in cats.items()))
    out += [
        f"- {c['findings']} MISRA findings and {c['cppcheck_findings']} other cppcheck findings: "
        f"{c['deviated']} covered by documented deviations, {c['undocumented']} undocumented",
        f"- mandatory/required findings in generated code: {c['required_in_generated']} "
        f"({c['undocumented_required_in_generated']} undocumented)",
        "",
    ]
    return out


def report_text(rows: list[Row], c: dict[str, Any], header: dict[str, Any]) -> str:
    """misra_report.md: summary, counts per rule, the deviations used, every finding."""
    lines = [
        *_header_lines(header),
        *_summary_lines(c),
        *_rule_table(rows),
        "",
        "## Deviations",
        "",
    ]
    used = c["deviations_used"]
    for d in deviations():
        if d.id in used:
            lines.append(
                f"- **{d.id}** (rule {d.rule}; {', '.join(d.files)}: {', '.join(d.scopes)}; "
                f"{used[d.id]} findings): {d.reason}"
            )
    lines += ["", "## Findings", ""]
    lines += ["| # | location | scope | rule | category | status |", "|---|---|---|---|---|---|"]
    for i, (f, cat, dev) in enumerate(rows, 1):
        status = f"deviation {dev.id}" if dev else "UNDOCUMENTED"
        note = f" ({f.message})" if f.message else ""
        lines.append(f"| {i} | {f.where} | {f.scope} | {f.rule}{note} | {cat} | {status} |")
    return "\n".join(lines) + "\n"


def write_report(
    src_dir: Path, firmware_dir: Path | None = None, full: bool = False
) -> dict[str, Any]:
    """Check ``src_dir`` (and ``firmware_dir``), write ``src_dir/misra_report.md``; the counts
    (``ok``: no undocumented finding, no cppcheck error)."""
    src = Path(src_dir)
    findings, reduced, seconds = analyse(src, firmware_dir, full)
    rows = classify(findings)
    c = counts(rows)
    header = {
        "cppcheck": cppcheck_version(),
        "generated": [f.name for f in generated_files(src)],
        "firmware": str(firmware_dir) if firmware_dir else "",
        "reduced": reduced,
    }
    path = src / REPORT
    path.write_text(report_text(rows, c, header))
    ok = c["undocumented"] == 0 and c["unknown_rules"] == 0
    return {**c, "ok": ok, "report": str(path), "seconds": round(seconds, 1), "reduced": reduced}


def summary_text(out: dict[str, Any]) -> str:
    lines = [f"MISRA C:2012 report {out['report']} ({out['seconds']} s)"]
    for g, cats in out["by_category"].items():
        lines.append(
            f"  {g}: " + ", ".join(f"{k} {v}" for k, v in cats.items() if k != "unknown" or v)
        )
    lines.append(
        f"  {out['findings']} MISRA findings + {out['cppcheck_findings']} other cppcheck findings: "
        f"{out['deviated']} covered by documented deviations, {out['undocumented']} undocumented"
    )
    if out["reduced"]:
        lines.append(f"  table view: {', '.join(out['reduced'])}")
    lines.append("  OK" if out["ok"] else "  FAILED: undocumented findings (see the report)")
    return "\n".join(lines)
