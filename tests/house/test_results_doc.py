"""The results document's sections: a benchmark run with --results replaces its own section and
leaves every other section as it was."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))

import results


def test_a_section_is_replaced_in_place_and_others_are_kept() -> None:
    doc = results.HEADER + "\n" + results.section("a", "python a", "one", "2026-01-01")
    doc += "\n" + results.section("b", "python b", "two", "2026-01-01")
    new = results.replace_section(doc, "a", results.section("a", "python a", "uno", "2026-01-02"))
    assert "uno" in new and "one" not in new and "two" in new
    assert new.index("## a") < new.index("## b")  # in place, not appended
    added = results.replace_section(new, "c", results.section("c", "python c", "three"))
    assert added.startswith(new.rstrip("\n")) and added.rstrip().endswith("<!-- /bench:c -->")


def test_a_benchmark_run_with_the_flag_writes_its_output(tmp_path: Path) -> None:
    script = tmp_path / "bench_demo.py"
    doc = tmp_path / "results.md"
    here = str(Path(results.__file__).parent)
    script.write_text(
        f"import sys\nsys.path.insert(0, {here!r})\nimport results\n"
        "def main():\n    print('figure', sys.argv[1:])\n"
        f"results.run(main, doc=__import__('pathlib').Path({str(doc)!r}))\n"
    )
    plain = subprocess.run([sys.executable, str(script), "--x"], capture_output=True, text=True)
    assert plain.stdout.strip() == "figure ['--x']" and not doc.exists()
    run = [sys.executable, str(script), "--x", "--results"]
    flagged = subprocess.run(run, capture_output=True, text=True)
    assert flagged.stdout.strip() == "figure ['--x']"  # the flag is not the benchmark's
    text = doc.read_text()
    assert "`python benchmarks/bench_demo.py --x`" in text and "figure ['--x']" in text
