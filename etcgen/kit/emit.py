"""Write the firmware source directory of a controller artifact (what `etcgen emit` runs).

The directory is self-contained (``gcc -std=c99 -c *.c`` with no other include path):
etc_controller.h (the public API), etc_law.h / etc_law.c (the law, from :mod:`law_tables`), the
UKF and DT model sources of the artifact's parameters, an example ``main.c`` (not an ``etc_*.c``
file, so the CMake build leaves it out) and ``manifest.json`` (files with sha256 and bytes,
per-table bytes, levels and regions of the artifact, hashes, tightening and index statistics).
All files are written or none (``render.write_files``).
"""

from __future__ import annotations

import hashlib
import json
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from etcgen import __version__
from etcgen.codegen.law_c import CTable, law_sources
from etcgen.codegen.render import render, write_files
from etcgen.codegen.step_c import step_sources
from etcgen.codegen.ukf_c import ukf_sources
from etcgen.config import ThrottleParams, stored_params
from etcgen.law.model import c_budget
from etcgen.law.tables import STRICT_DELTA, LawTables, build_tables
from etcgen.synthesis.artifact import ControllerArtifact

MANIFEST = "manifest.json"
MANIFEST_FORMAT = "etcgen-firmware"


def example_state(art: ControllerArtifact) -> list[float]:
    """An SI xbar of X^I for the example: the Chebyshev centre of the first piece."""
    centre = art.xi_pieces()[0].chebyshev()[0]
    return [float(v) for v in centre / art.scale]


def _params(art: ControllerArtifact, params: ThrottleParams | None) -> ThrottleParams:
    """The parameters of the step and UKF sources: the artifact's, or ``params`` when their
    synthesis sections equal the artifact's (the estimator, prefilter, sensor range and load
    sections may differ: the law does not depend on them)."""
    if params is None:
        return stored_params(art.meta["params"])
    theirs = stored_params(art.meta["params"]).synthesis_dict()
    differ = [name for name, d in params.synthesis_dict().items() if d != theirs[name]]
    if differ:
        raise ValueError(
            f"the parameters' sections {', '.join(differ)} differ from the artifact's "
            "(meta['params']): the law was synthesised for other ones; synthesise again"
        )
    return params


def law_manifest(
    art: ControllerArtifact, t: LawTables, layout: list[CTable], files: dict[str, str]
) -> dict[str, Any]:
    """The manifest of an emitted directory (deterministic: no time, no paths)."""
    tables = {x.name: x.bytes for x in layout}
    out: dict[str, Any] = {
        "format": MANIFEST_FORMAT,
        "etcgen_version": __version__,
        "param_hash": art.meta["param_hash"],
        "artifact_sha256": art.digest(),
        "numeric": t.numeric,
        "levels": art.n_levels,
        "regions": art.n_regions,
        "regions_per_level": [
            int((art.arrays["region_level"] == z).sum()) for z in range(t.levels + 1)
        ],
        "xi_pieces": int(t.store.xi_first.size - 1),
        "hyperplanes": int(t.store.rows.shape[0]),
        "row_refs": int(t.store.refs.size),
        "tables": tables,
        "table_bytes": int(sum(tables.values())),
        "files": {
            name: {"sha256": hashlib.sha256(text.encode()).hexdigest(), "bytes": len(text.encode())}
            for name, text in sorted(files.items())
        },
        "tightening": {
            "worst": t.worst_tightening,
            "median": float(np.median(t.tightening)) if t.tightening.size else 0.0,
            "strict_delta": STRICT_DELTA,
            "target_margin": t.target_margin,
        },
        "index": t.index.stats(),
    }
    out["source_bytes"] = int(sum(f["bytes"] for f in out["files"].values()))
    if t.fixed is not None:
        out["fixed_point"] = {
            "coef_bits": list(t.fixed.widths),
            "const_bits": t.fixed.c_width,
            "du_quantum_V": float(np.ldexp(1.0, -t.du_exp)),
            "input_exponents": [int(e) for e in t.quant.exp],
        }
    return out


def _with_tests(
    art: ControllerArtifact, t: LawTables, p: ThrottleParams, files: dict[str, str]
) -> dict[str, Any]:
    """Add the back-to-back vectors and runner (``tests/``) to ``files``, measure their
    structural coverage of the generated C in a staging directory and add its report
    (``tests/coverage.md``); returns the manifest's ``tests`` section."""
    from etcgen.kit import coverage, runner

    test_files, section = runner.test_sources(art, t, p)
    files.update(test_files)
    with tempfile.TemporaryDirectory(prefix="etc_emit_") as d:
        write_files(Path(d), files)
        cov = coverage.measure(Path(d))
    files[f"{runner.TESTS_DIR}/coverage.md"] = coverage.report_text(cov)
    section["coverage"] = {
        name: {k: c[k] for k in ("lines", "branches", "line_pct", "branch_pct")}
        | {"uncovered": len(c["uncovered"]), "unexplained": len(coverage.unexplained({name: c}))}
        for name, c in sorted(cov.items())
    }
    return section


def emit(
    art: ControllerArtifact,
    out_dir: str | Path,
    numeric: str = "fixed",
    params: ThrottleParams | None = None,
    tests: bool = False,
) -> dict[str, Any]:
    """Write the source directory of ``art`` into ``out_dir``; returns the manifest. With
    ``tests`` also the verification kit: back-to-back vectors, the C runner and the coverage
    report (``tests/``, see :mod:`etcgen.kit`)."""
    p = _params(art, params)
    t = build_tables(art, numeric)
    files, layout = law_sources(art, t, with_step=True, work_budget=p.firmware.law_work_budget)
    flash_budget = _check_flash(art, sum(x.bytes for x in layout))
    files.update(ukf_sources(p))
    files.update(step_sources(art, p))
    files["main.c"] = render(
        "main_example.c.j2",
        param_hash=art.meta["param_hash"],
        summary=f"Example caller of etc_law ({t.numeric}).",
        example_xbar=example_state(art),
    )
    test_section = _with_tests(art, t, p, files) if tests else None
    manifest = law_manifest(art, t, layout, files)
    manifest["step_param_hash"] = p.hash()  # the UKF / step / prefilter / firmware parameters
    manifest["work_budget"] = c_budget(p.firmware.law_work_budget)
    manifest["flash_budget_bytes"] = flash_budget
    if test_section is not None:
        manifest["tests"] = test_section
    files[MANIFEST] = json.dumps(manifest, indent=1, sort_keys=True) + "\n"
    write_files(Path(out_dir), files)
    _remove_stale(Path(out_dir), keep_tests=tests)
    return manifest


def _check_flash(art: ControllerArtifact, table_bytes: int) -> int:
    """The flash budget the artifact was synthesised for (bytes), which the law's tables must
    not exceed."""
    kib = art.meta["params"]["design"]["law_flash_kib"]
    budget = int(kib) * 1024
    if table_bytes > budget:
        raise ValueError(
            f"the law's tables take {table_bytes} bytes, more than design.law_flash_kib = "
            f"{kib} KiB ({budget} bytes) the artifact was synthesised for: synthesise with a "
            f"smaller design.law_flash_kib or design.level_cap"
        )
    return budget


def _remove_stale(out: Path, keep_tests: bool) -> None:
    """Drop what earlier runs derived from the directory's previous sources: the MISRA report
    (``etcgen misra``) and, unless written just now, the kit files of ``emit(tests=True)``
    (their vectors belong to the earlier law)."""
    from etcgen.kit.misra import REPORT
    from etcgen.kit.runner import KIT_FILES, TESTS_DIR

    (out / REPORT).unlink(missing_ok=True)
    if not keep_tests:
        for name in KIT_FILES:
            (out / TESTS_DIR / name).unlink(missing_ok=True)


def footprint_text(manifest: dict[str, Any]) -> str:
    """A short human-readable footprint of an emitted directory."""
    m = manifest
    ix = m["index"]
    lines = [
        f"controller {m['artifact_sha256'][:16]} (params {m['param_hash']}), {m['numeric']}: "
        f"{m['levels']} levels, {m['regions']} regions, {m['hyperplanes']} hyperplanes, "
        f"{m['row_refs']} row references",
        f"law tables: {m['table_bytes']} bytes ({m['table_bytes'] / 1024:.1f} KiB)"
        + (
            f" of the flash budget {m['flash_budget_bytes']} (design.law_flash_kib)"
            if "flash_budget_bytes" in m
            else ""
        ),
    ]
    for name, nbytes in sorted(m["tables"].items(), key=lambda kv: -kv[1]):
        lines.append(f"  {name:<16} {nbytes:>9} B")
    tt = m["tightening"]
    lines.append(
        f"tightening: worst {tt['worst']:.3g}, median {tt['median']:.3g} "
        f"(target margin {tt['target_margin']:.3g}, strictness {tt['strict_delta']:.0e})"
    )
    lines.append(
        f"index: one tree of {ix['nodes']} nodes, {ix['leaves']} leaves (depth "
        f"{ix['max_depth']}), {ix['entries']} entries; box test order "
        f"{'/'.join(ix['box_order'])}; largest list {ix['largest_candidate_list']}; static "
        f"worst case of a complete search {ix['static_bound']['instructions']} Cortex-M4 "
        f"instructions (lists of its leaf {ix['static_bound']['worst_leaf_candidates']})"
    )
    lines.append(f"sources: {len(m['files'])} files, {m['source_bytes']} bytes")
    if "tests" in m:
        ts = m["tests"]
        n_law, n_step = sum(ts["law_vectors"].values()), sum(ts["step_sequences"].values())
        lines.append(
            f"tests: {n_law} etc_law vectors, {len(ts['step_sequences'])} etc_step sequences "
            f"({n_step} samples); coverage by them (lines / branches):"
        )
        for name, c in ts["coverage"].items():
            lines.append(
                f"  {name:<12} {c['line_pct']:6.2f} % / {c['branch_pct']:6.2f} %, "
                f"{c['uncovered']} uncovered ({c['unexplained']} without a reason)"
            )
    return "\n".join(lines)
