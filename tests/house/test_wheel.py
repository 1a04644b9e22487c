"""The wheel works outside the checkout: built from the tree, installed into a fresh virtual
environment, and run from an empty directory on a small configuration (``etcgen emit``,
``etcgen check``, ``etcgen emit --tests``). Templates, firmware, MCU profiles and the default
throttle must come from the installed package, never from the checkout."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import venv
from pathlib import Path

import pytest

from tests.test_cli import tiny_config

ROOT = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.slow


def _run(cmd: list[str], cwd: Path, env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    res = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=900)
    assert res.returncode == 0, f"{cmd}:\n{res.stdout[-3000:]}\n{res.stderr[-3000:]}"
    return res


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, str]]:
    """(etcgen executable of a fresh venv with only the wheel installed, its environment)."""
    tmp = tmp_path_factory.mktemp("wheel")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    _run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(tmp), str(ROOT)],
        tmp,
        env,
    )
    wheel = next(tmp.glob("etcgen-*.whl"))
    # The venv sees the site's numpy, scipy, ... (no download) but not the checkout's etcgen:
    # the editable install's finder lives in the site and is shadowed by the wheel.
    venv.EnvBuilder(system_site_packages=True, with_pip=True).create(tmp / "venv")
    py = tmp / "venv" / "bin" / "python"
    _run(
        [str(py), "-m", "pip", "install", "-q", "--no-deps", "--force-reinstall", str(wheel)],
        tmp,
        env,
    )
    return tmp / "venv" / "bin" / "etcgen", env


def test_the_installed_package_is_not_the_checkout(installed: tuple[Path, dict[str, str]]) -> None:
    exe, env = installed
    py = exe.parent / "python"
    code = "import etcgen, etcgen.paths as p; print(etcgen.__file__); print(p.firmware_dir())"
    out = _run([str(py), "-c", code], exe.parent, env).stdout.split()
    assert all(str(ROOT) not in line for line in out), out
    check = "import importlib.util as u; print(u.find_spec('sil'))"
    assert _run([str(py), "-c", check], exe.parent, env).stdout.strip() == "None"


def test_emit_check_and_kit_from_outside_the_checkout(
    installed: tuple[Path, dict[str, str]], tmp_path: Path
) -> None:
    exe, env = installed
    work = tmp_path / "user"
    work.mkdir()
    cfg = tiny_config(tmp_path)
    common = ["--config", str(cfg)]
    _run([str(exe), "emit", *common, "--out", "src"], work, env)
    manifest = json.loads((work / "src" / "manifest.json").read_text())
    assert manifest["levels"] == 1 and (work / "src" / "etc_law.c").stat().st_size > 1000
    res = _run(
        [str(exe), "check", *common, "--mcu", "nxp_s32k148", "--sources", "src", "--json"],
        work,
        env,
    )
    fit = json.loads(res.stdout)
    assert fit["flash"]["fits"] and fit["ram"]["fits"] and fit["flash"]["bytes"] > 1000
    _run([str(exe), "emit", *common, "--out", "kit", "--tests"], work, env)
    assert (work / "kit" / "tests" / "etc_test_runner.c").exists()
    assert (work / "kit" / "tests" / "coverage.md").stat().st_size > 100
    assert any((work / "build" / "controllers").glob("controller-*.npz"))  # the user's cache
