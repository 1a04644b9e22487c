"""CMake builds of the generated sources: host shared library and Cortex-M4F static library."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from etcgen.bench.cbuild import load
from etcgen.codegen.render import write_files
from etcgen.codegen.ukf_c import ukf_sources
from etcgen.config import load_params

ROOT = Path(__file__).resolve().parents[2]
P = load_params()


@pytest.fixture(scope="module")
def sources(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("emitted")
    write_files(d, ukf_sources(P))
    return d


def cmake_build(src: Path, build: Path, *extra: str) -> str:
    subprocess.run(
        ["cmake", "-S", str(ROOT), "-B", str(build), f"-DETC_SOURCES_DIR={src}", *extra],
        check=True,
        capture_output=True,
        text=True,
    )
    r = subprocess.run(
        ["cmake", "--build", str(build), "-j2"], check=True, capture_output=True, text=True
    )
    return r.stdout


def test_host_shared_library(sources: Path, tmp_path: Path) -> None:
    cmake_build(sources, tmp_path)
    so = next(tmp_path.glob("libetc_controller_shared.so"))
    ffi, lib = load(sources / "etc_ukf.h", so)
    f = ffi.new("etc_ukf_t *")
    lib.etc_ukf_init(f, 30.0, 0.47)
    assert lib.etc_ukf_update(f, 30.03) == 1
    assert abs(f.z[1] - 30.0) < 0.05


def test_cortex_m4_build_and_footprint(sources: Path, tmp_path: Path) -> None:
    if shutil.which("arm-none-eabi-gcc") is None:
        if os.environ.get("CI") == "true":
            pytest.fail("arm-none-eabi-gcc missing in CI (scripts/install.sh installs it)")
        pytest.skip("arm-none-eabi-gcc not installed (run scripts/install.sh)")
    out = cmake_build(sources, tmp_path, f"-DCMAKE_TOOLCHAIN_FILE={ROOT}/cmake/arm-none-eabi.cmake")
    total = re.search(r"^\s*(\d+)\s+(\d+)\s+(\d+)\s+\d+\s+\w+\s+\(TOTALS\)", out, re.M)
    assert total, out
    text, data, bss = map(int, total.groups())
    assert 0 < text + data < 512 * 1024  # flash of model + UKF + PID baseline
    assert data + bss == 0  # every table is const, every state is the caller's
