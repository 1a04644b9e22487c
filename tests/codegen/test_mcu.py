"""MCU profiles and the one budget definition: worst instructions x CPI / clock <= 0.4 ms."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from etcgen.cli import main
from etcgen.codegen.cross import cross_tools_available
from etcgen.codegen.mcu import (
    BUDGET_S,
    McuError,
    check,
    check_text,
    default_profile,
    load_profiles,
)
from tests.codegen.conftest import Emitted


def test_mcu_profiles_and_budget() -> None:
    ps = load_profiles()
    assert {"nxp_s32k144", "nxp_s32k148", "st_stm32f407"} <= set(ps)
    s144 = ps["nxp_s32k144"]
    assert (s144.clock_hz, s144.flash_bytes, s144.sram_bytes) == (112e6, 512 * 1024, 64 * 1024)
    r = check("nxp_s32k144", 100_000, 1_000, None)
    assert r["time"]["status"] == "not measured" and r["passed"] is None
    n = s144.instruction_budget
    assert n * s144.cpi / s144.clock_hz <= BUDGET_S < (n + 1) * s144.cpi / s144.clock_hz
    assert check(s144, 100_000, 1_000, n)["passed"] is True
    assert check(s144, 100_000, 1_000, n + 1)["passed"] is False
    assert check(s144, 600 * 1024, 1_000, n)["passed"] is False
    assert "not measured" in check_text(r)
    with pytest.raises(McuError, match="unknown MCU profile 'x'; allowed: nxp_s32k144"):
        check("x", 0, 0, None)


def test_application_reserve_and_default_profile(tmp_path: Path) -> None:
    """The controller must fit the part's flash less the application reserve; the default
    profile is the 2 MB S32K148 class, the S32K144 keeps 64 KB for the application."""
    ps = load_profiles()
    d = default_profile(ps)
    assert d.name == "nxp_s32k148" and d.flash_bytes == 2048 * 1024
    s144 = ps["nxp_s32k144"]
    assert s144.reserve_bytes == 64 * 1024
    room = s144.controller_flash_bytes
    assert room == (512 - 64) * 1024
    assert check(s144, room, 0, None, {"law": room - 1})["flash"]["fits"] is True
    r = check(s144, room + 1, 0, None, {"law": room})
    assert r["flash"]["fits"] is False and "less the application's 65536" in check_text(r)
    bad = tmp_path / "p.toml"
    bad.write_text(
        '[a]\npart = "A"\ncore = "M4"\nclock_hz = 1\nflash_kib = 64\nsram_kib = 8\n'
        'reserve_kib = 64\ncpi = 1.0\ncpi_note = "x"\n'
    )
    with pytest.raises(McuError, match=r"reserve_kib = 64 must lie in \[0, flash_kib = 64\)"):
        load_profiles(bad)
    with pytest.raises(McuError, match="0 marked default"):
        default_profile({k: v for k, v in ps.items() if not v.default})


def test_check_reads_a_worst_case_file(fixed_law: Emitted, tmp_path: Path) -> None:
    """`etcgen check --instructions FILE` with the file `etcgen pil` writes (worst_of parts)."""
    if not cross_tools_available():
        if os.environ.get("CI") == "true":
            pytest.fail("arm-none-eabi-gcc missing in CI", pytrace=False)
        pytest.skip("arm-none-eabi-gcc not installed")
    prof = load_profiles()["nxp_s32k144"]
    for n, ok in ((prof.instruction_budget, 0), (prof.instruction_budget + 1, 1)):
        f = tmp_path / f"wc{n}.json"
        parts = {"scenario_worst": 100, "adversarial_worst": 200, "static_bound": n - 40}
        f.write_text(json.dumps({"worst_instructions": n, "worst_of": parts}))
        args = ["check", "--mcu", "nxp_s32k144", "--sources", str(fixed_law.dir)]
        assert main([*args, "--instructions", str(f)]) == ok
