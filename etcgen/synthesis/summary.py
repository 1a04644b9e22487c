"""What ``etcgen synth`` reports of a controller: the artifact's figures and, where the sidecar
log of its synthesis exists, the time, the LP count and the kept polytopes and capped loss per
level."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from etcgen.synthesis.artifact import ControllerArtifact

#: The paper's law, for scale (Sec. V): regions and distinct hyperplanes.
PAPER_REGIONS, PAPER_HYPERPLANES = 9221, 14624


def synthesis_summary(art: ControllerArtifact, path: Path, reused: bool) -> dict[str, Any]:
    """The figures of the controller at ``path`` (``reused``: taken from the cache)."""
    m = art.meta
    out = {
        "controller": str(path),
        "reused": reused,
        "param_hash": m["param_hash"],
        "artifact_sha256": art.digest(),
        "levels_reached": m["levels_reached"],
        "regions_per_level": m["regions_per_level"],
        "regions": m["regions"],
        "distinct_hyperplanes": m["distinct_hyperplanes"],
        "row_refs": m["row_refs"],
        "xi_pieces": m["xi_pieces"],
        "dynamics_used": m["dynamics_used"],
    }
    log = path.with_suffix(".log.json")
    if log.exists():
        L = json.loads(log.read_text())
        out["seconds"] = L["seconds"]
        out["lps"] = L["lps"]
        out["polytopes_per_level"] = [int(s["kept"]) for s in L["levels"]]
        out["sampled_loss_per_level"] = [s["capped_loss"] for s in L["levels"]]
        if "flash" in L:  # logs written before the law had a flash budget lack it
            out["flash"] = {
                **L["flash"],
                "bytes_per_level": [int(s["flash_bytes"]) for s in L["levels"]],
                "share_per_level": [int(s["flash_share"]) for s in L["levels"]],
                "flash_bound_levels": [
                    z for z, s in enumerate(L["levels"], 1) if s.get("flash_full")
                ],
            }
    return out


def format_synthesis(out: dict[str, Any]) -> str:
    """``synthesis_summary`` as the lines ``etcgen synth`` prints."""
    lines = [
        f"controller {out['controller']} ({'cached' if out['reused'] else 'synthesised'})",
        f"  levels reached {out['levels_reached']}, regions per level (0 = X^I) "
        f"{out['regions_per_level']}, {out['regions']} regions in all",
        f"  distinct hyperplanes {out['distinct_hyperplanes']} "
        f"(paper: {PAPER_REGIONS} regions, {PAPER_HYPERPLANES})",
    ]
    if "seconds" in out:
        lines.append(f"  {out['seconds']['total']:.1f} s, {out['lps']} LPs")
    if "sampled_loss_per_level" in out:
        loss = ", ".join(f"{x:.3f}" for x in out["sampled_loss_per_level"])
        lines.append(f"  sampled capped loss per level (1..N) {loss}")
    if "flash" in out:
        f = out["flash"]
        full = f["flash_bound_levels"]
        lines.append(
            f"  law tables (estimate) {f['estimate_bytes']} of {f['budget_bytes']} bytes: X^I "
            f"{f['xi_bytes']}, per level {f['bytes_per_level']}; "
            + (f"the flash share ended level(s) {full}" if full else "no level ended by flash")
        )
    return "\n".join(lines)
