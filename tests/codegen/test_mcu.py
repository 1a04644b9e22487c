"""MCU profiles and the one budget definition: worst instructions x CPI / clock <= 0.4 ms."""

from __future__ import annotations

import pytest

from etcgen.codegen.mcu import BUDGET_S, McuError, check, check_text, load_profiles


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
