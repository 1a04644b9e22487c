"""libFuzzer harnesses of the emitted C on the SMALL artifact's sources: the CI
smoke campaign (30 s law + 30 s step) and harnesses that bite on deliberately broken code."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pytest

from etcgen.cli import main
from etcgen.config import load_params
from etcgen.kit import fuzz
from etcgen.kit.emit import emit
from etcgen.synthesis.artifact import ControllerArtifact
from etcgen.synthesis.controller import synthesize

if not fuzz.fuzzer_available():
    if os.environ.get("CI") == "true":
        pytest.fail("clang-14 with libFuzzer (libclang-rt-14-dev) missing in CI", pytrace=False)
    pytest.skip("clang-14 or libFuzzer (libclang-rt-14-dev) not installed", allow_module_level=True)

SMOKE_S = 30.0  # per target: a minute of CI for both


@pytest.fixture(scope="module")
def small_artifact() -> ControllerArtifact:
    p = load_params().replace("design", levels=2, level_cap=25, switch_subdivisions=1)
    return synthesize(p)[0]


@pytest.fixture(scope="module")
def sources(small_artifact: ControllerArtifact, tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("fuzz_src") / "etc"
    emit(small_artifact, d, "fixed")
    return d


def _broken(src: Path, dest: Path, name: str, wrapper: str) -> Path:
    """A copy of ``src`` whose function ``name`` (in ``name``.c) is wrapped by ``wrapper``: the
    original is renamed ``<name>_real`` and ``wrapper`` defines ``name``."""
    shutil.copytree(src, dest)
    c = dest / f"{name}.c"
    c.write_text(f"#define {name} {name}_real\n{c.read_text()}\n#undef {name}\n{wrapper}\n")
    return dest


def test_smoke_campaign_finds_nothing(
    sources: Path, small_artifact: ControllerArtifact, tmp_path: Path
) -> None:
    out = fuzz.run_campaign(sources, "both", SMOKE_S, tmp_path / "work", art=small_artifact)
    print(fuzz.summary_text(out))
    assert out["ok"], fuzz.summary_text(out)
    law, step = out["targets"]["law"], out["targets"]["step"]
    assert law["violations"] == [] and step["violations"] == []
    assert law["exit_codes"] == [0] and step["exit_codes"] == [0]
    assert law["executions"] > 100_000  # ~10^5 inputs/s on one core
    assert step["executions"] > 500  # each input is up to 256 samples of etc_step
    assert law["corpus"] >= law["seeds"] > 0 and step["corpus"] >= step["seeds"] > 0
    assert law["coverage"] > 0 and step["coverage"] > law["coverage"]
    assert not any(Path(sources).glob("fuzz_*")), "nothing is written into the sources"


LAW_BUG = """int32_t etc_law(const float xbar[ETC_NXBAR], float *du_volt);
int32_t etc_law(const float xbar[ETC_NXBAR], float *du_volt) {
    int32_t z = etc_law_real(xbar, du_volt);
    if (z >= 0) {
        *du_volt = 10.0f;
    }
    return z;
}"""


def test_law_harness_bites_on_a_too_large_du(sources: Path, tmp_path: Path) -> None:
    """etc_law answering du = 10 V (> du_max = 5 V) for every covered state: found from an
    empty corpus within seconds."""
    bad = _broken(sources, tmp_path / "bad", "etc_law", LAW_BUG)
    out = fuzz.run_campaign(bad, "law", 60, tmp_path / "work", seed_corpus=False)
    law = out["targets"]["law"]
    assert not out["ok"] and len(law["findings"]) == 1
    assert any("INVARIANT VIOLATED" in v and "du" in v for v in law["violations"])
    assert law["seconds"] < 30
    crash = Path(law["findings"][0])
    assert crash.name.startswith("crash-") and crash.stat().st_size > 0


STEP_BUGS = {
    # the output tripled in the law's regions: |u - u_prev| > du_max, |u| > u_max
    "voltage": ("if (s >= 0) {\n        *u_volt *= 3.0f;\n    }", "u"),
    # an off-by-one level: status ETC_LAW_LEVELS + 1 is not a documented code
    "status": ("if (s == ETC_LAW_LEVELS) {\n        s = s + 1;\n    }", "undocumented status"),
}


@pytest.mark.parametrize("bug", sorted(STEP_BUGS))
def test_step_harness_bites(sources: Path, tmp_path: Path, bug: str) -> None:
    body, message = STEP_BUGS[bug]
    wrapper = f"""#include "etc_law.h"
int32_t etc_step(etc_ctx_t *ctx, float theta_meas_deg, float ref_deg, float *u_volt);
int32_t etc_step(etc_ctx_t *ctx, float theta_meas_deg, float ref_deg, float *u_volt) {{
    int32_t s = etc_step_real(ctx, theta_meas_deg, ref_deg, u_volt);
    {body}
    return s;
}}"""
    bad = _broken(sources, tmp_path / "bad", "etc_step", wrapper)
    out = fuzz.run_campaign(bad, "step", 60, tmp_path / "work")
    step = out["targets"]["step"]
    assert not out["ok"] and len(step["findings"]) == 1
    assert any("INVARIANT VIOLATED" in v and message in v for v in step["violations"])
    assert step["seconds"] < 30


def test_cli_exit_status(sources: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = _broken(sources, tmp_path / "bad", "etc_law", LAW_BUG)
    for src, status in ((sources, 0), (bad, 1)):
        work = tmp_path / f"work{status}"
        argv = ["fuzz", "--sources", str(src), "--target", "law", "--seconds", "3"]
        rc = main([*argv, "--out", str(work), "--json"])
        out = json.loads(capsys.readouterr().out)
        assert rc == status and out["ok"] == (status == 0)
        assert out["targets"]["law"]["executions"] > 0


def test_harness_limits_come_from_the_parameter_file(sources: Path) -> None:
    p = load_params()
    tight = p.replace("limits", u_max_V=4.0, du_max_V=0.5)
    law = fuzz.harness_source(sources, "law", tight)
    assert "fz_u_max = 4.0;" in law and "fz_du_max = 0.5;" in law
    step = fuzz.harness_source(sources, "step", p)
    assert f"fz_sensor_min = {p.sensor.min_deg!r};" in step
    assert f"fz_sensor_max = {p.sensor.max_deg!r};" in step


def test_the_work_dir_is_never_the_sources(sources: Path) -> None:
    with pytest.raises(ValueError, match="work directory"):
        fuzz.run_campaign(sources, "law", 1, sources / "fuzz")
