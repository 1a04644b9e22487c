"""The verification kit of `etcgen emit --tests`: the pure-C runner
passes on the host, under CTest and under QEMU, and fails on a corrupted table; the coverage
report names a reason for every uncovered spot; the emitted directory is deterministic."""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from etcgen.kit import runner
from etcgen.kit.coverage import COVERED_FILES
from etcgen.kit.emit import MANIFEST, emit
from etcgen.kit.vectors import SEQUENCE_SCENARIOS
from etcgen.law.vectors import CATEGORIES
from etcgen.synthesis.artifact import ControllerArtifact

ROOT = Path(__file__).resolve().parents[2]


def _needs_cross() -> None:
    if not runner.cross_tools_present():
        if os.environ.get("CI") == "true":
            pytest.fail("arm-none-eabi-gcc / qemu-system-arm missing under CI=true")
        pytest.skip("arm-none-eabi-gcc / qemu-system-arm not installed (scripts/install.sh)")


@pytest.fixture(scope="module")
def kit(small_artifact: ControllerArtifact, tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("kit")
    emit(small_artifact, d, tests=True)
    return d


def _manifest(d: Path) -> dict:
    return json.loads((d / MANIFEST).read_text())


def _corrupt_region_box(src: Path, dst: Path) -> None:
    """A copy of the emitted directory whose first region box has an empty theta range."""
    shutil.copytree(src, dst)
    law = dst / "etc_law.c"
    text = law.read_text()
    m = re.search(r"etc_reg_box(?:\[\d+\])+\s*=\s*\{\s*\{?\s*(\d+)", text)
    assert m, "etc_reg_box not found"
    law.write_text(text[: m.start(1)] + "65535" + text[m.end(1) :])


def test_host_runner_passes_every_group(kit: Path, tmp_path: Path) -> None:
    res = runner.run_host(runner.build_host(kit, tmp_path / "runner"))
    assert res.passed, res.log[-3000:]
    assert runner.failed_checks(res.log) == 0
    lines = runner.summary_lines(res.log)
    law = next(ln for ln in lines if ln.startswith("etc_law:"))
    for c in CATEGORIES:
        n = _manifest(kit)["tests"]["law_vectors"][c]
        assert n > 0 and f" {c} {n}/{n}" in law, (c, law)
    for name in SEQUENCE_SCENARIOS:
        assert any(ln.startswith(f"etc_step {name}: ") and " 0 failed" in ln for ln in lines)
    assert any(ln.startswith("api: 5 checks, 0 failed") for ln in lines)
    assert any(ln.startswith("covariance faults: 4 checks, 0 failed") for ln in lines)


def test_a_corrupted_table_entry_fails_the_runner(kit: Path, tmp_path: Path) -> None:
    bad = tmp_path / "bad"
    _corrupt_region_box(kit, bad)
    res = runner.run_host(runner.build_host(bad, tmp_path / "runner_bad"))
    assert not res.passed and "ETC_TESTS FAIL" in res.log
    assert (runner.failed_checks(res.log) or 0) > 0
    assert "etc_law vector " in res.log  # the failing vectors are named


def test_ctest_runs_the_runner(kit: Path, tmp_path: Path) -> None:
    b = tmp_path / "host"
    subprocess.run(
        ["cmake", "-S", str(ROOT), "-B", str(b), f"-DETC_SOURCES_DIR={kit}"],
        check=True,
        capture_output=True,
    )
    subprocess.run(["cmake", "--build", str(b), "-j2"], check=True, capture_output=True)
    r = subprocess.run(["ctest", "--test-dir", str(b)], capture_output=True, text=True)
    assert r.returncode == 0 and "100% tests passed" in r.stdout, r.stdout[-2000:]
    assert "etc_back_to_back_host" in r.stdout


def test_qemu_runner_passes_and_bites(kit: Path, tmp_path: Path) -> None:
    _needs_cross()
    res = runner.run_qemu(runner.build_qemu(kit, tmp_path / "runner.elf"))
    assert res.passed, res.log[-3000:]
    host = runner.run_host(runner.build_host(kit, tmp_path / "runner"))
    assert runner.summary_lines(res.log) == runner.summary_lines(host.log)  # the same figures
    bad = tmp_path / "bad"
    _corrupt_region_box(kit, bad)
    res_bad = runner.run_qemu(runner.build_qemu(bad, tmp_path / "bad.elf"))
    assert not res_bad.passed and (runner.failed_checks(res_bad.log) or 0) > 0


def test_coverage_per_file_with_a_reason_for_every_gap(kit: Path) -> None:
    cov = _manifest(kit)["tests"]["coverage"]
    assert sorted(cov) == sorted(COVERED_FILES)
    for name, c in cov.items():
        assert c["unexplained"] == 0, name
        assert 0 < c["lines"][0] <= c["lines"][1] and 0 < c["branches"][0] <= c["branches"][1]
        assert c["line_pct"] >= 95.0 and c["branch_pct"] >= 90.0, (name, c)
    report = (kit / "tests" / "coverage.md").read_text()
    for name in COVERED_FILES:
        assert f"| {name} |" in report
    assert "UNEXPLAINED" not in report


def test_emit_with_tests_is_deterministic_and_traceable(
    small_artifact: ControllerArtifact, kit: Path, tmp_path: Path
) -> None:
    again = tmp_path / "again"
    m2 = emit(small_artifact, again, tests=True)
    m1 = _manifest(kit)
    assert m1 == m2
    for name, f in m1["files"].items():
        data = (kit / name).read_bytes()
        assert hashlib.sha256(data).hexdigest() == f["sha256"] and len(data) == f["bytes"], name
        assert (again / name).read_bytes() == data, name
    assert any(n.startswith("tests/") for n in m1["files"])
    assert m1["artifact_sha256"] == small_artifact.digest()
    assert m1["param_hash"] == small_artifact.meta["param_hash"] and m1["step_param_hash"]


def test_emit_without_tests_removes_stale_kit(
    small_artifact: ControllerArtifact, kit: Path, tmp_path: Path
) -> None:
    d = tmp_path / "d"
    shutil.copytree(kit, d)  # an emitted directory with its kit
    assert (d / "tests" / "etc_vectors.c").exists()
    (d / "misra_report.md").write_text("findings of the earlier sources\n")
    m = emit(small_artifact, d)
    assert not any((d / "tests").glob("etc_*")) and "tests" not in m
    assert not (d / "misra_report.md").exists()
