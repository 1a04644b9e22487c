"""`etcgen report`: the HTML page holds the bench's tables and plots (on a subset of runs)."""

from __future__ import annotations

import json
from pathlib import Path

from etcgen.bench.report import PAPER, write_report
from etcgen.config import load_params
from etcgen.synthesis.artifact import ControllerArtifact


def test_report_page_has_tables_figures_and_plots(
    default_artifact: ControllerArtifact, tmp_path: Path
) -> None:
    data = write_report(
        default_artifact, load_params(), tmp_path, 0, ["step02_below_lh"], ["power_loss"]
    )
    page = (tmp_path / "index.html").read_text()
    assert PAPER["step02_below_lh"] in page and "Without the prefilter" in page
    assert "power_loss" in page and "<img src='step02_below_lh.png'>" in page
    assert (tmp_path / "step02_below_lh.png").stat().st_size > 10_000
    saved = json.loads((tmp_path / "report.json").read_text())
    assert saved == json.loads(json.dumps(data, sort_keys=True))
    assert {r["controller"] for r in saved["nominal"]} == {"optimal", "pid"}
    off = saved["prefilter_off"][0]
    assert off["scenario"] == "step02_below_lh" and len(off["steps"]) == 2
    # without the prefilter the law takes a 0.2 deg step itself, faster than with it
    on = next(r for r in saved["nominal"] if r["controller"] == "optimal")
    assert off["worst_settling_ms"] <= on["worst_settling_ms"]
