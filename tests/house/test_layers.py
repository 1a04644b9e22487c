"""The import-linter contracts of pyproject.toml can fail: every upward arrow between two layers
of the pipeline, planted into a copy of the package, is reported as broken, and the real tree
keeps every contract."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
#: lint-imports, run by the interpreter of the suite.
LINT = [sys.executable, "-c", "from importlinter.cli import lint_imports_command as c; c()"]


def _contracts() -> list[dict[str, object]]:
    conf = tomllib.loads((ROOT / "pyproject.toml").read_text())
    return list(conf["tool"]["importlinter"]["contracts"])


def _layer_contracts() -> dict[str, list[list[str]]]:
    """Every layers contract by name: its layers, top first; siblings of one layer in one list."""
    return {
        str(c["name"]): [[m.strip() for m in str(layer).split("|")] for layer in c["layers"]]
        for c in _contracts()
        if c["type"] == "layers"
    }


def _module_file(pkg_root: Path, module: str) -> Path:
    path = pkg_root.joinpath(*module.split("."))
    return path / "__init__.py" if path.is_dir() else path.with_suffix(".py")


def _lint(root: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(root)}
    cmd = [*LINT, "--config", str(ROOT / "pyproject.toml"), "--no-cache"]
    return subprocess.run(cmd, cwd=root, env=env, capture_output=True, text=True, timeout=300)


def test_the_tree_keeps_every_contract() -> None:
    res = subprocess.run(
        [*LINT, "--no-cache"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert res.returncode == 0, res.stdout[-3000:]
    assert f"{len(_contracts())} kept, 0 broken" in res.stdout


@pytest.mark.parametrize("contract", list(_layer_contracts()))
def test_every_upward_arrow_is_reported(tmp_path: Path, contract: str) -> None:
    shutil.copytree(ROOT / "etcgen", tmp_path / "etcgen", ignore=shutil.ignore_patterns("*.pyc"))
    layers = _layer_contracts()[contract]
    planted: list[tuple[str, str]] = []
    for hi, upper in enumerate(layers):
        for lower in layers[hi + 1 :]:
            for low_mod in lower:
                f = _module_file(tmp_path, low_mod)
                f.write_text(f.read_text() + f"\nimport {upper[0]}  # planted\n")
                planted.append((low_mod, upper[0]))
    res = _lint(tmp_path)
    assert res.returncode != 0
    missing = [a for a in planted if f"{a[0]} is not allowed to import {a[1]}" not in res.stdout]
    assert not missing, (missing, res.stdout[-2000:])


@pytest.mark.parametrize(
    "siblings", [s for ls in _layer_contracts().values() for s in ls if len(s) > 1], ids=str
)
def test_siblings_of_one_layer_are_independent(tmp_path: Path, siblings: list[str]) -> None:
    shutil.copytree(ROOT / "etcgen", tmp_path / "etcgen", ignore=shutil.ignore_patterns("*.pyc"))
    a, b = siblings[:2]
    f = _module_file(tmp_path, a)
    f.write_text(f.read_text() + f"\nimport {b}  # planted\n")
    res = _lint(tmp_path)
    assert res.returncode != 0 and f"{a} is not allowed to import {b}" in res.stdout
