"""The emitted source directory: deterministic, self-contained, strict C99 on gcc and
arm-none-eabi-gcc, a manifest that matches the files and the artifact."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from etcgen import __version__
from etcgen.codegen.law_c import row_record_table
from etcgen.config import load_params
from etcgen.kit.emit import MANIFEST, emit, footprint_text
from etcgen.law.tables import PACKED_C_WIDTH, LawTablesError
from etcgen.synthesis.artifact import ControllerArtifact
from tests.conftest import small_params

from .conftest import Emitted

GCC = ["gcc", "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic", "-ffp-contract=off"]
ARM = ["-mcpu=cortex-m4", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard", "-mthumb"]


@pytest.fixture(scope="module", params=["fixed", "float"])
def law(request: pytest.FixtureRequest) -> Emitted:
    return request.getfixturevalue(f"{request.param}_law")


def test_emit_is_deterministic(
    small_artifact: ControllerArtifact, law: Emitted, tmp_path: Path
) -> None:
    again = emit(small_artifact, tmp_path / "b", law.numeric)
    names = sorted(p.name for p in law.dir.iterdir())
    assert names == sorted(p.name for p in (tmp_path / "b").iterdir())
    for name in names:
        assert (law.dir / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name
    assert again == law.manifest


def test_manifest_matches_files_and_artifact(
    law: Emitted, small_artifact: ControllerArtifact
) -> None:
    m = json.loads((law.dir / MANIFEST).read_text())
    assert m == law.manifest
    assert (m["levels"], m["regions"]) == (small_artifact.n_levels, small_artifact.n_regions)
    assert m["artifact_sha256"] == small_artifact.digest()
    assert m["param_hash"] == small_artifact.meta["param_hash"] and m["numeric"] == law.numeric
    for name, f in m["files"].items():
        data = (law.dir / name).read_bytes()
        assert f == {"sha256": hashlib.sha256(data).hexdigest(), "bytes": len(data)}
    assert set(m["files"]) == {p.name for p in law.dir.iterdir()} - {MANIFEST}
    assert m["table_bytes"] == sum(m["tables"].values())
    assert m["tightening"]["worst"] <= small_artifact.meta["margins"]["target_margin"]
    text = footprint_text(m)
    assert str(m["table_bytes"]) in text and "etc_shared" in text


def test_headers_name_version_hash_and_summary(
    law: Emitted, small_artifact: ControllerArtifact
) -> None:
    for name in ("etc_controller.h", "etc_law.h", "etc_law.c"):
        head = (law.dir / name).read_text()[:600]
        assert f"etcgen {__version__}" in head and small_artifact.meta["param_hash"] in head
        assert f"{small_artifact.n_regions} regions" in head and "table bytes" in head
    for p in law.dir.iterdir():  # no timestamp anywhere
        assert not re.search(r"\b20\d\d-\d\d-\d\d\b|\d\d:\d\d:\d\d", p.read_text()), p.name
    h = (law.dir / "etc_controller.h").read_text()
    assert "int32_t etc_law(const float xbar[ETC_NXBAR], float *du_volt);" in h
    assert "int32_t etc_law_region(void);" in h
    for decl in (
        "size_t etc_ctx_size(void);",
        "void etc_init(etc_ctx_t *ctx, float theta_meas_deg);",
        "int32_t etc_step(etc_ctx_t *ctx, float theta_meas_deg, float ref_deg, float *u_volt);",
    ):
        assert decl in h, decl


def test_public_names_carry_the_prefix(law: Emitted) -> None:
    c = (law.dir / "etc_law.c").read_text()
    for m in re.finditer(r"^(?!static)[a-z_][\w ]*?\b(\w+)\s*\(", c, re.M):
        assert m.group(1).startswith("etc_"), m.group(0)
    assert not re.search(r"\bmalloc\b|\bfree\b", c)
    for h in ("etc_controller.h", "etc_law.h"):
        for name in re.findall(r"#define\s+(\w+)", (law.dir / h).read_text()):
            assert name.startswith("ETC_"), name


def test_strict_gcc_build_and_example(law: Emitted, tmp_path: Path) -> None:
    sources = sorted(str(p) for p in law.dir.glob("*.c"))
    subprocess.run([*GCC, "-c", *sources], cwd=tmp_path, check=True, capture_output=True)
    exe = tmp_path / "example"
    subprocess.run([*GCC, *sources, "-lm", "-o", str(exe)], check=True, capture_output=True)
    out = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout
    assert out.startswith("etc_law: level 0, region ")


def test_cortex_m4_build(law: Emitted, tmp_path: Path) -> None:
    if shutil.which("arm-none-eabi-gcc") is None:
        if os.environ.get("CI") == "true":
            pytest.fail("arm-none-eabi-gcc missing in CI (scripts/install.sh installs it)")
        pytest.skip("arm-none-eabi-gcc not installed (run scripts/install.sh)")
    flags = ["arm-none-eabi-gcc", *GCC[1:], *ARM, "-Os"]
    for src in sorted(law.dir.glob("etc_*.c")):
        subprocess.run(
            [*flags, "-c", str(src), "-o", str(tmp_path / f"{src.stem}.o")],
            check=True,
            capture_output=True,
        )
    size = subprocess.run(
        ["arm-none-eabi-size", str(tmp_path / "etc_law.o")],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    text, data, bss = map(int, size.splitlines()[1].split()[:3])
    assert text > law.manifest["table_bytes"] and data + bss <= 16  # tables const, one int32


#: cppcheck's checks on the emitted sources (no warning is accepted); --error-exitcode makes any
#: finding fail the run.
CPPCHECK = [
    "cppcheck",
    "--enable=warning,style,performance,portability",
    "--std=c99",
    "--error-exitcode=1",
    "-q",
]


def test_cppcheck_finds_nothing(law: Emitted) -> None:
    if shutil.which("cppcheck") is None:
        if os.environ.get("CI") == "true":
            pytest.fail("cppcheck missing in CI (scripts/install.sh installs it)")
        pytest.skip("cppcheck not installed (run scripts/install.sh)")
    res = subprocess.run([*CPPCHECK, str(law.dir)], capture_output=True, text=True)
    assert res.returncode == 0 and res.stderr.strip() == "", res.stderr


def test_cppcheck_finds_nothing_with_the_rest_detector(
    small_artifact: ControllerArtifact, tmp_path: Path
) -> None:
    """The step's rest detector and quiet steady state (off in the shipped file) as well."""
    if shutil.which("cppcheck") is None:
        if os.environ.get("CI") == "true":
            pytest.fail("cppcheck missing in CI (scripts/install.sh installs it)")
        pytest.skip("cppcheck not installed (run scripts/install.sh)")
    d = tmp_path / "rest"
    emit(small_artifact, d, "fixed", small_params().replace("prefilter", rest_samples=4))
    assert "hold = 1" in (d / "etc_step.c").read_text()
    res = subprocess.run([*CPPCHECK, str(d)], capture_output=True, text=True)
    assert res.returncode == 0 and res.stderr.strip() == "", res.stderr


def test_emit_errors(small_artifact: ControllerArtifact, tmp_path: Path) -> None:
    with pytest.raises(LawTablesError, match="numeric must be one of fixed, float"):
        emit(small_artifact, tmp_path / "x", "double")
    with pytest.raises(ValueError, match="differ from the artifact's"):
        emit(small_artifact, tmp_path / "x", params=load_params())
    assert not (tmp_path / "x").exists()


def test_a_record_field_out_of_its_width_is_named(fixed_law: Emitted) -> None:
    """A row's coefficient, constant or packed header field that its width cannot hold stops
    the layout with the field, the value and the range it must lie in."""
    t = fixed_law.tables
    f = t.fixed
    assert f is not None
    row_record_table(t)  # the shipped fields fit

    def fails(message: str, **fields: np.ndarray) -> None:
        bad = dataclasses.replace(t, fixed=dataclasses.replace(f, **fields))
        with pytest.raises(ValueError, match=re.escape(message)):
            row_record_table(bad)

    bits, top = f.widths[0], 1 << (f.widths[0] - 1)
    W = f.W.copy()
    W[0, 0] = top
    fails(f"etc_hp W_0: {top} does not fit {bits} bits (signed: {-top} .. {top - 1})", W=W)
    bits, top = f.c_width, 1 << (f.c_width - 1)
    C = f.C.copy()
    C[-1] = -top - 1
    fails(f"etc_hp C: {-top - 1} does not fit {bits} bits (signed: {-top} .. {top - 1})", C=C)
    assert f.c_width == PACKED_C_WIDTH  # the small law packs k, the kind and sh with C
    k = f.k.copy()
    k[0] = 32
    fails("etc_hp k: 32 does not fit 5 bits (unsigned: 0 .. 31)", k=k)
