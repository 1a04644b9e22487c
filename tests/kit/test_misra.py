"""MISRA C:2012 report on the SMALL artifact's sources and firmware/: every
finding documented, none of a required rule undocumented in generated code, every finding
listed, an undocumented one fails, and the table view of big files finds what the full
analysis finds."""

from __future__ import annotations

import json
import os
import re
import shutil
from pathlib import Path
from typing import Any

import pytest

from etcgen.cli import main
from etcgen.config import load_params
from etcgen.kit import misra
from etcgen.kit.emit import emit
from etcgen.paths import firmware_dir
from etcgen.synthesis.controller import synthesize

if not misra.cppcheck_available():
    if os.environ.get("CI") == "true":
        pytest.fail("cppcheck missing in CI", pytrace=False)
    pytest.skip("cppcheck not installed", allow_module_level=True)

FIRMWARE = firmware_dir()
ROW = re.compile(r"^\| (\d+) \| (\S+):(\d+) \| (\S*) \| (\S+)(?: \(.*\))? \| (\w+) \| (.+) \|$")


@pytest.fixture(scope="module")
def sources(tmp_path_factory: pytest.TempPathFactory) -> Path:
    p = load_params().replace("design", levels=2, level_cap=25, switch_subdivisions=1)
    d = tmp_path_factory.mktemp("misra_src") / "etc"
    emit(synthesize(p)[0], d, "fixed")
    return d


@pytest.fixture(scope="module")
def result(sources: Path) -> dict[str, Any]:
    return misra.write_report(sources, FIRMWARE)


def _rows(report: Path) -> list[tuple[str, ...]]:
    return [m.groups() for m in map(ROW.match, report.read_text().splitlines()) if m]


def test_every_finding_is_documented(result: dict[str, Any]) -> None:
    assert result["ok"], misra.summary_text(result)
    assert result["undocumented"] == 0 and result["unknown_rules"] == 0
    assert result["findings"] > 0  # the addon ran (advisory deviations exist)
    assert set(result["by_category"]) == {"generated", "firmware"}


def test_the_optional_estimator_paths_are_documented_too(tmp_path: Path) -> None:
    """The sources with the UKF's load terms (m_L, d_f), quantised update and shared sliding m_f
    and the step's rest detector on (code the default omits) have no undocumented finding
    either."""
    p = load_params().replace("design", levels=2, level_cap=25, switch_subdivisions=1)
    p = p.replace("ukf", load_state=True, friction_state=True, quantised_update=True)
    p = p.replace("ukf", slide_omega_rad_s=60.0)
    p = p.replace("prefilter", rest_samples=4)
    d = tmp_path / "etc"
    emit(synthesize(p)[0], d, "fixed", p)
    assert "cell_moments" in (d / "etc_ukf.c").read_text()
    assert "etc_model_apply(f->dynamics[0]" in (d / "etc_ukf.c").read_text()
    assert "hold = 1" in (d / "etc_step.c").read_text()
    res = misra.write_report(d, FIRMWARE)
    assert res["ok"] and res["undocumented"] == 0, misra.summary_text(res)


def test_no_undocumented_required_finding_in_generated_code(result: dict[str, Any]) -> None:
    assert result["by_category"]["generated"]["mandatory"] == 0
    assert result["undocumented_required_in_generated"] == 0
    # the reviewed required-rule deviations: the example's printf (the only one in the generated
    # code), the memcpy of the firmware's frame buffers
    rules = misra.rules()
    required = {
        rule
        for rule in result["by_rule"]
        if rules.get(rule, {}).get("category") in ("mandatory", "required")
    }
    assert result["required_in_generated"] <= 1 and required <= {"21.6", "21.15"}


def test_the_report_lists_each_finding(sources: Path, result: dict[str, Any]) -> None:
    rows = _rows(Path(result["report"]))
    assert len(rows) == result["findings"] + result["cppcheck_findings"]
    assert [int(r[0]) for r in rows] == list(range(1, len(rows) + 1))
    devs = {d.id: d for d in misra.deviations()}
    for _, where, line, scope, rule, category, status in rows:
        assert status.startswith("deviation ")
        dev = devs[status.split()[1]]
        assert dev.rule == rule and scope in dev.scopes
        if where.startswith("generated/"):
            text = (sources / where.split("/", 1)[1]).read_text().splitlines()
            assert 0 < int(line) <= len(text)
        assert category in (*misra.CATEGORIES, "cppcheck")
    report = Path(result["report"]).read_text()
    for dev_id in result["deviations_used"]:
        assert f"**{dev_id}**" in report and devs[dev_id].reason[:40] in report


def test_an_undocumented_finding_fails(
    sources: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "bad"
    shutil.copytree(sources, bad)
    step = bad / "etc_step.c"
    step.write_text(step.read_text() + "\nint32_t etc_octal(void) {\n    return 010;\n}\n")
    rc = main(["misra", "--sources", str(bad), "--firmware", "", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert rc == 1 and not out["ok"] and out["undocumented"] == 2
    rows = [r for r in _rows(Path(out["report"])) if r[6] == "UNDOCUMENTED"]
    # no prototype in a header (8.4) and an octal constant (7.1): required, no deviation
    assert [(r[1], r[3], r[4], r[5]) for r in rows] == [
        ("generated/etc_step.c", "etc_octal", "8.4", "required"),
        ("generated/etc_step.c", "etc_octal", "7.1", "required"),
    ]


def test_the_table_view_finds_what_the_full_analysis_finds(
    sources: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def key(f: misra.Finding) -> tuple[str, int, str, str]:
        return (f.file, f.line, f.rule, f.scope)

    full, reduced, _ = misra.analyse(sources, None, full=True)
    assert reduced == [] and all(not f.rule.startswith("cppcheck:") for f in full)
    monkeypatch.setattr(misra, "FULL_BYTES", 0)  # every file in its table view
    view, reduced, _ = misra.analyse(sources, None)
    assert {"etc_law.c", "etc_model.c"} <= set(reduced)
    assert len(view) > 100 and sorted(map(key, view)) == sorted(map(key, full))


def test_table_view_keeps_lines_and_extremes() -> None:
    rows = ["1, 2, 3,", "4, 5, 6,", "-7, 0, 1,", "0, 99, 2,", "3, 3, 3"]
    text = "static const int16_t t[15] = {\n" + "\n".join(f"    {r}" for r in rows) + "\n};\nx;\n"
    view = misra.table_view(text, keep=1).split("\n")
    assert len(view) == len(text.split("\n"))  # line numbers unchanged
    assert view[0] == "static const int16_t t[9] = {"  # the first line, the min's, the max's
    assert view[1:6] == ["    1, 2, 3,", "", "    -7, 0, 1,", "    0, 99, 2", ""]
    assert view[6:] == ["};", "x;", ""]


def test_scopes_name_functions_objects_and_macros() -> None:
    text = (
        "#define ETC_X 3\n#include <stdio.h>\nstatic const float k[2] = {\n    1.0f, 2.0f\n};\n"
        "static int f(int a, int b) {\n    return a + b; /* { */\n}\nint32_t g;\n"
    )
    assert misra.line_scopes(text) == ["ETC_X", "stdio.h", "k", "k", "k", "f", "f", "f", "g", ""]
