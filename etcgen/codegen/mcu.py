"""MCU budget check (what `etcgen check --mcu NAME` runs): footprint and time against a part.

One definition of the time budget everywhere: worst instructions x CPI / clock <= 0.4 ms
(``BUDGET_S``). The profiles (``etcgen/data/mcu_profiles.toml``) give each part's clock, flash,
SRAM and an assumed CPI (stated in the file). The instruction count is the worst ARM count of
``etc_step`` measured elsewhere; until it is measured the time check says "not measured".
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

#: Worst-case time of one controller step (s).
BUDGET_S = 0.4e-3
#: Flash kept beside the law's tables for the rest of the controller (the step, the UKF, the DT
#: model's tables and the law's code), KiB; `etcgen check` measures what they take.
CONTROLLER_REST_KIB = 32
_FIELDS = ("part", "core", "clock_hz", "flash_kib", "sram_kib", "cpi", "cpi_note")


class McuError(ValueError):
    """An unknown profile or a malformed profile file."""


@dataclass(frozen=True)
class McuProfile:
    name: str
    part: str
    core: str
    clock_hz: float
    flash_bytes: int
    sram_bytes: int
    cpi: float
    cpi_note: str
    reserve_bytes: int = 0  # flash kept for the application
    default: bool = False

    @property
    def controller_flash_bytes(self) -> int:
        """Flash the controller (law and the rest) may take: the part's less the reserve."""
        return self.flash_bytes - self.reserve_bytes

    @property
    def law_flash_kib(self) -> int:
        """Flash the law's tables may take (``design.law_flash_kib`` of ``--mcu``): the
        controller's flash less CONTROLLER_REST_KIB."""
        kib = self.controller_flash_bytes // 1024 - CONTROLLER_REST_KIB
        if kib < 1:
            raise McuError(
                f"MCU profile [{self.name}]: flash_kib less reserve_kib leaves "
                f"{self.controller_flash_bytes // 1024} KiB, not more than the "
                f"{CONTROLLER_REST_KIB} KiB the controller needs beside the law"
            )
        return kib

    def seconds(self, instructions: int) -> float:
        """Time of ``instructions`` at the assumed CPI."""
        return instructions * self.cpi / self.clock_hz

    @property
    def instruction_budget(self) -> int:
        """Most instructions that fit BUDGET_S."""
        return int(BUDGET_S * self.clock_hz / self.cpi)


def _profile(name: str, d: dict[str, Any]) -> McuProfile:
    missing = [f for f in _FIELDS if f not in d]
    if missing:
        raise McuError(f"MCU profile [{name}] lacks {', '.join(missing)}")
    if not (d["clock_hz"] > 0 and d["cpi"] > 0 and d["flash_kib"] > 0 and d["sram_kib"] > 0):
        raise McuError(f"MCU profile [{name}]: clock_hz, cpi, flash_kib, sram_kib must be > 0")
    reserve = d.get("reserve_kib", 0)
    if not 0 <= reserve < d["flash_kib"]:
        raise McuError(
            f"MCU profile [{name}]: reserve_kib = {reserve} must lie in [0, flash_kib = "
            f"{d['flash_kib']})"
        )
    return McuProfile(
        name=name,
        part=str(d["part"]),
        core=str(d["core"]),
        clock_hz=float(d["clock_hz"]),
        flash_bytes=int(d["flash_kib"]) * 1024,
        sram_bytes=int(d["sram_kib"]) * 1024,
        cpi=float(d["cpi"]),
        cpi_note=str(d["cpi_note"]),
        reserve_bytes=int(reserve) * 1024,
        default=bool(d.get("default", False)),
    )


def load_profiles(path: str | Path | None = None) -> dict[str, McuProfile]:
    """The shipped profiles (or those of ``path``), by name."""
    if path is None:
        text = resources.files("etcgen.data").joinpath("mcu_profiles.toml").read_text()
    else:
        text = Path(path).read_text()
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise McuError(f"MCU profile file is not valid TOML: {e}") from None
    return {name: _profile(name, d) for name, d in sorted(data.items())}


def default_profile(profiles: dict[str, McuProfile] | None = None) -> McuProfile:
    """The reference part (``default = true``, exactly one profile)."""
    ps = load_profiles() if profiles is None else profiles
    marked = [p for p in ps.values() if p.default]
    if len(marked) != 1:
        raise McuError(f"MCU profiles: {len(marked)} marked default = true; exactly one must be")
    return marked[0]


def profile(name: str, profiles: dict[str, McuProfile] | None = None) -> McuProfile:
    ps = load_profiles() if profiles is None else profiles
    if name not in ps:
        raise McuError(f"unknown MCU profile {name!r}; allowed: {', '.join(sorted(ps))}")
    return ps[name]


def check(
    mcu: str | McuProfile,
    flash_bytes: int,
    ram_bytes: int,
    worst_instructions: int | None,
    parts: dict[str, int] | None = None,
) -> dict[str, Any]:
    """Flash, RAM and time of the controller against the part (its flash less the application
    reserve); ``parts``: flash bytes by part of the controller (law, rest), reported beside.
    ``passed`` is None while the time is not measured and every measured figure fits."""
    p = profile(mcu) if isinstance(mcu, str) else mcu
    if flash_bytes < 0 or ram_bytes < 0:
        raise McuError("flash_bytes and ram_bytes must be >= 0")
    out: dict[str, Any] = {
        "mcu": p.name,
        "part": p.part,
        "core": p.core,
        "clock_hz": p.clock_hz,
        "cpi": p.cpi,
        "cpi_note": p.cpi_note,
        "flash": {
            "bytes": flash_bytes,
            "limit": p.controller_flash_bytes,
            "part_bytes": p.flash_bytes,
            "reserve_bytes": p.reserve_bytes,
            "fits": flash_bytes <= p.controller_flash_bytes,
            "parts": dict(parts or {}),
        },
        "ram": {"bytes": ram_bytes, "limit": p.sram_bytes, "fits": ram_bytes <= p.sram_bytes},
        "budget": "worst instructions x cpi / clock <= 0.4 ms",
    }
    if worst_instructions is None:
        out["time"] = {"status": "not measured", "budget_s": BUDGET_S, "fits": None}
    else:
        if worst_instructions < 0:
            raise McuError("worst_instructions must be >= 0")
        t = p.seconds(worst_instructions)
        out["time"] = {
            "status": "measured",
            "instructions": worst_instructions,
            "instruction_budget": p.instruction_budget,
            "seconds": t,
            "budget_s": BUDGET_S,
            "fits": t <= BUDGET_S,
        }
    fits = out["flash"]["fits"] and out["ram"]["fits"]
    out["passed"] = False if not fits or out["time"]["fits"] is False else out["time"]["fits"]
    return out


def check_text(result: dict[str, Any]) -> str:
    """A few lines for the terminal."""
    r = result
    lines = [
        f"{r['part']} ({r['core']}, {r['clock_hz'] / 1e6:g} MHz, CPI {r['cpi']} {r['cpi_note']})"
    ]
    for k in ("flash", "ram"):
        v = r[k]
        ok = "ok" if v["fits"] else "DOES NOT FIT"
        extra = ""
        if k == "flash" and v.get("reserve_bytes"):
            extra = f" (the part's {v['part_bytes']} less the application's {v['reserve_bytes']})"
        lines.append(f"  {k}: {v['bytes']} of {v['limit']} bytes{extra} ({ok})")
        for name, b in (v.get("parts") or {}).items():
            lines.append(f"    {name}: {b} bytes")
    for name, b in (r.get("static_bounds") or {}).items():
        ok = "ok" if r["ms"][name] <= BUDGET_S * 1e3 else "OVER BUDGET, not in the verdict"
        lines.append(
            f"  static worst case {name}: {b} instructions = {r['ms'][name]:.3f} ms ({ok})"
        )
    t = r["time"]
    if t["status"] == "not measured":
        lines.append("  time: not measured (worst instruction count of etc_step)")
    else:
        ok = "ok" if t["fits"] else "OVER BUDGET"
        lines.append(
            f"  time: {t['instructions']} instructions x {r['cpi']} / clock = "
            f"{t['seconds'] * 1e3:.3f} ms of {t['budget_s'] * 1e3:.1f} ms ({ok})"
        )
    return "\n".join(lines)
