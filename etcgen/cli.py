"""Command line: ``etcgen <command> [--config FILE] [--json] ...``.

User errors (a bad parameter file, a bad option) print one line naming the problem and exit 2,
without a traceback.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path
from typing import Any

from etcgen import __version__
from etcgen.config import ConfigError, ThrottleParams, load_params
from etcgen.identify.cli import add_parser as identify_parser
from etcgen.paths import firmware_dir
from etcgen.synthesis.artifact import ArtifactError
from etcgen.synthesis.controller import DEFAULT_CACHE


def _common(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--config", metavar="FILE", default=None, help="throttle parameter file (default: shipped)"
    )
    parser.add_argument("--json", action="store_true", help="machine-readable summary on stdout")


def _synthesis_options(parser: argparse.ArgumentParser) -> None:
    """The options of a command that runs or reuses the synthesis of its --config."""
    parser.add_argument("--cache", metavar="DIR", default=str(DEFAULT_CACHE), help="artifact cache")
    parser.add_argument("--jobs", type=int, default=2, help="worker processes of the synthesis")
    parser.add_argument("--scheduler", metavar="ADDRESS", default=None, help=argparse.SUPPRESS)
    parser.add_argument("--quiet", action="store_true", help="no progress bars")


def _mcu_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--mcu",
        metavar="NAME",
        default=None,
        help="size the law to this part's flash (etcgen/data/mcu_profiles.toml): sets "
        "design.law_flash_kib",
    )


def _for_mcu(args: argparse.Namespace, p: ThrottleParams) -> ThrottleParams:
    """``p`` with the law's flash budget of ``--mcu`` (unchanged without it)."""
    if args.mcu is None:
        return p
    from etcgen.codegen.mcu import McuError, profile

    try:
        kib = profile(args.mcu).law_flash_kib
    except McuError as exc:
        raise ConfigError(f"--mcu: {exc}") from exc
    return p.replace("design", law_flash_kib=kib)


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="etcgen", description=__doc__)
    ap.add_argument("--version", action="version", version=f"etcgen {__version__}")
    sub = ap.add_subparsers(dest="command", required=True)
    m = sub.add_parser("model", help="CT/DT model summary, validation against the CT plant, plots")
    _common(m)
    m.add_argument("--validate", action="store_true", help="DT vs CT on the seeded input classes")
    m.add_argument("--trajectories", type=int, default=20, help="runs per input class (validate)")
    m.add_argument("--seed", type=int, default=1, help="seed of the input generator (validate)")
    m.add_argument("--plot", metavar="DIR", default=None, help="write PNG figures to DIR")
    m.set_defaults(func=cmd_model)

    s = sub.add_parser("synth", help="synthesise the time-optimal law (Sec. IV) into an artifact")
    _common(s)
    s.add_argument("--out", metavar="FILE", default=None, help="also write the artifact here")
    s.add_argument("--cache", metavar="DIR", default=str(DEFAULT_CACHE), help="artifact cache")
    s.add_argument("--force", action="store_true", help="synthesise even if cached")
    s.add_argument("--jobs", type=int, default=1, help="worker processes (default 1)")
    s.add_argument(
        "--scheduler", metavar="ADDRESS", default=None, help="dask.distributed scheduler address"
    )
    s.add_argument("--levels", type=int, default=None, help="override design.levels")
    _mcu_option(s)
    s.add_argument("--plot", metavar="DIR", default=None, help="cuts through X^I..X^N (Fig. 8)")
    s.add_argument("--quiet", action="store_true", help="no progress bars")
    s.set_defaults(func=cmd_synth)

    v = sub.add_parser("verify", help="check an artifact against the DT model (and a MILP)")
    _common(v)
    v.add_argument("--controller", metavar="FILE", default=None, help="artifact (default: cache)")
    v.add_argument("--quick", action="store_true", help="smaller samples (as CI)")
    v.set_defaults(func=cmd_verify)

    e = sub.add_parser(
        "emit", help="C99 firmware sources of the law (runs or reuses the synthesis)"
    )
    _common(e)
    e.add_argument("--controller", metavar="FILE", default=None, help="artifact (default: synth)")
    e.add_argument("--out", metavar="DIR", default="build/etc_sources", help="source directory")
    e.add_argument("--numeric", choices=("fixed", "float"), default="fixed")
    e.add_argument(
        "--tests",
        action="store_true",
        help="also the verification kit in DIR/tests: back-to-back vectors, C runner, coverage",
    )
    _synthesis_options(e)
    _mcu_option(e)
    e.set_defaults(func=cmd_emit)

    c = sub.add_parser("check", help="flash, RAM and time budget of emitted sources on an MCU")
    _common(c)
    c.add_argument("--mcu", required=True, help="profile name (etcgen/data/mcu_profiles.toml)")
    c.add_argument("--sources", metavar="DIR", default="build/etc_sources", help="emitted dir")
    c.add_argument(
        "--instructions",
        metavar="N|FILE",
        default=None,
        help="worst ARM instructions per etc_step, or a JSON file with 'worst_instructions'",
    )
    c.add_argument("--opt", choices=("-Os", "-O2"), default="-Os")
    c.set_defaults(func=cmd_check)

    b = sub.add_parser("sil", help="SIL bench: the paper's experiments in closed loop (Sec. V)")
    _common(b)
    b.add_argument(
        "--scenario",
        default="all",
        help="scenario name (etcgen.model.scenarios), all (the paper's) or beyond (references "
        "the paper does not name)",
    )
    b.add_argument("--controller", choices=("optimal", "pid", "both"), default="both")
    b.add_argument("--artifact", metavar="FILE", default=None, help="artifact (default: synth)")
    b.add_argument("--plant-config", metavar="FILE", default=None, help="simulated plant's file")
    b.add_argument("--prefilter", metavar="ALPHA|off", default=None, help="override the prefilter")
    b.add_argument("--plot", metavar="DIR", default=None, help="one PNG per scenario")
    b.add_argument(
        "--robust",
        type=int,
        default=0,
        metavar="N",
        help="N throttles of the spread (etcgen.bench.robust), every step judged by every demand",
    )
    b.add_argument(
        "--robust-kind",
        choices=("draws", "edges", "corners"),
        default="draws",
        help="with --robust: seeded draws, each factor alone at each edge, or the motor corners",
    )
    b.add_argument(
        "--random-steps",
        type=int,
        default=0,
        metavar="K",
        help="with --robust: K seeded random reference steps per throttle besides the scenarios",
    )
    b.add_argument(
        "--faults",
        nargs="?",
        const="all",
        default=None,
        metavar="CASE",
        help="fault cases: outliers, noise, stuck_sensor, supply_drop, power_loss",
    )
    _synthesis_options(b)
    b.set_defaults(func=cmd_sil)

    f = sub.add_parser("pil", help="firmware-in-the-loop: the Cortex-M4F image under QEMU")
    _common(f)
    f.add_argument("--scenario", default="step1_through_lh", help="scenario name or all")
    f.add_argument("--controller", choices=("optimal", "pid", "both"), default="optimal")
    f.add_argument("--artifact", metavar="FILE", default=None, help="artifact (default: synth)")
    f.add_argument("--out", metavar="DIR", default="build/pil", help="firmware build directory")
    f.add_argument(
        "--instructions-out",
        metavar="FILE",
        default="build/pil/instructions.json",
        help="worst-case file (scenarios, adversarial states, static bound, size, stack), "
        "for etcgen check --instructions FILE",
    )
    f.add_argument(
        "--adversarial",
        type=int,
        default=400,
        metavar="N",
        help="adversarial states per kind through etc_law and etc_step (optimal)",
    )
    f.add_argument(
        "--deep-leaves",
        type=int,
        default=200,
        metavar="N",
        help="the index's N worst leaves: their cell centres are adversarial states",
    )
    _synthesis_options(f)
    f.set_defaults(func=cmd_pil)
    _kit_parsers(sub)

    rp = sub.add_parser("report", help="HTML page: the SIL bench next to the paper's figures")
    _common(rp)
    rp.add_argument("--out", metavar="DIR", default="build/report", help="output directory")
    rp.add_argument("--artifact", metavar="FILE", default=None, help="artifact (default: synth)")
    rp.add_argument("--robust", type=int, default=3, metavar="N", help="plant draws (0: none)")
    _synthesis_options(rp)
    rp.set_defaults(func=cmd_report)
    identify_parser(sub)
    return ap


def _kit_parsers(sub: Any) -> None:
    """etcgen fuzz and etcgen misra (the verification kit)."""
    z = sub.add_parser("fuzz", help="libFuzzer campaign over etc_law / etc_step of emitted sources")
    _common(z)
    z.add_argument("--sources", metavar="DIR", default="build/etc_sources", help="emitted dir")
    z.add_argument("--target", choices=("law", "step", "both"), default="both")
    z.add_argument("--seconds", type=float, default=60.0, help="fuzzing time per target")
    z.add_argument("--jobs", type=int, default=1, help="fuzzer processes per target")
    z.add_argument("--seed", type=int, default=1, help="libFuzzer seed of the first process")
    z.add_argument("--out", metavar="DIR", default="build/kit/fuzz", help="work dir (not DIR)")
    z.add_argument("--controller", metavar="FILE", default=None, help="artifact for the seeds")
    z.set_defaults(func=cmd_fuzz)

    r = sub.add_parser("misra", help="MISRA C:2012 report (cppcheck) of emitted sources, firmware")
    _common(r)
    r.add_argument("--sources", metavar="DIR", default="build/etc_sources", help="emitted dir")
    r.add_argument(
        "--firmware", metavar="DIR", default=None, help="hand-written C (default: shipped; '' none)"
    )
    r.add_argument("--full", action="store_true", help="no table view of the large law tables")
    r.set_defaults(func=cmd_misra)


def _executor(args: argparse.Namespace) -> Any:
    """(context manager, is_dask): the context yields a ProcessPoolExecutor for --jobs > 1,
    None for inline work, or a dask Client (whose ``get_executor()`` is used) for --scheduler."""
    import contextlib
    from concurrent.futures import ProcessPoolExecutor

    if args.scheduler:
        try:
            from distributed import Client
        except ImportError as exc:
            raise ConfigError(
                "--scheduler needs the dask extra: pip install 'etcgen[dask]'"
            ) from exc
        return contextlib.closing(Client(args.scheduler)), True
    if args.jobs < 1:
        raise ConfigError(f"--jobs = {args.jobs}: must be at least 1")
    if args.jobs == 1:
        return contextlib.nullcontext(None), False
    return ProcessPoolExecutor(args.jobs), False


def cmd_synth(args: argparse.Namespace, p: ThrottleParams) -> dict[str, Any]:
    import shutil

    from etcgen.synthesis.controller import cached_synthesis
    from etcgen.synthesis.progress import Progress
    from etcgen.synthesis.summary import format_synthesis, synthesis_summary

    if args.levels is not None:
        p = p.replace("design", levels=args.levels)
    p = _for_mcu(args, p)
    ctx, is_dask = _executor(args)
    with ctx as ex:
        executor = ex.get_executor() if is_dask else ex
        art, path, reused = cached_synthesis(
            p, args.cache, executor, Progress(not (args.quiet or args.json)), args.force
        )
    out = synthesis_summary(art, path, reused)
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(path, args.out)
        out["written"] = args.out
    if args.plot:
        from etcgen.synthesis.plots import plot_levels

        out["plots"] = [str(f) for f in plot_levels(art, Path(args.plot))]
    if not args.json:
        print(format_synthesis(out))
    return out


def cmd_emit(args: argparse.Namespace, p: ThrottleParams) -> dict[str, Any]:
    from etcgen.kit.emit import emit, footprint_text
    from etcgen.synthesis.artifact import load
    from etcgen.synthesis.controller import cached_synthesis
    from etcgen.synthesis.progress import Progress

    if args.controller and args.mcu:
        raise ConfigError("--mcu sizes the synthesis: give it without --controller")
    p = _for_mcu(args, p)
    if args.controller:
        path = Path(args.controller)
        if not path.exists():
            raise ConfigError(f"--controller {path}: no such file")
        art, reused = load(path), True
    else:
        ctx, is_dask = _executor(args)
        with ctx as ex:
            executor = ex.get_executor() if is_dask else ex
            art, path, reused = cached_synthesis(
                p, args.cache, executor, Progress(not (args.quiet or args.json))
            )
    # the config's estimator, prefilter and sensor sections go into etc_step (with --controller
    # only when --config is given: the artifact's own parameters otherwise)
    step_params = p if (args.config or not args.controller) else None
    try:
        manifest = emit(
            art, Path(args.out), numeric=args.numeric, params=step_params, tests=args.tests
        )
    except ValueError as exc:
        raise ConfigError(str(exc)) from exc
    except RuntimeError as exc:  # the kit's build or back-to-back run (--tests); nothing written
        raise ConfigError(f"--tests: {exc}") from exc
    out = {"out": args.out, "controller": str(path), "reused_controller": reused, **manifest}
    if not args.json:
        print(f"wrote {args.out} from {path} ({'cached' if reused else 'synthesised'})")
        print(footprint_text(manifest))
    return out


def _instructions(arg: str | None) -> int | None:
    if arg is None:
        return None
    if arg.isdigit():
        return int(arg)
    path = Path(arg)
    if not path.exists():
        raise ConfigError(f"--instructions {arg}: neither a count nor an existing file")
    try:
        return int(json.loads(path.read_text())["worst_instructions"])
    except (ValueError, KeyError, TypeError) as exc:
        raise ConfigError(f"--instructions {arg}: no integer 'worst_instructions' ({exc})") from exc


def _worst_of(arg: str | None) -> dict[str, int]:
    """The parts of a worst-case file's count (scenarios, adversarial, static bound), if any."""
    if arg is None or arg.isdigit():
        return {}
    data = json.loads(Path(arg).read_text())
    parts = data.get("worst_of", {}) if isinstance(data, dict) else {}
    return {str(k): int(v) for k, v in parts.items()}


def _prefilter(p: ThrottleParams, arg: str | None) -> ThrottleParams:
    if arg is None:
        return p
    if arg == "off":
        return p.replace("prefilter", enabled=False)
    try:
        alpha = float(arg)
    except ValueError as exc:
        raise ConfigError(f"--prefilter {arg!r}: a pole alpha in [0, 1) or off") from exc
    return p.replace("prefilter", enabled=True, alpha=alpha)


def _artifact(args: argparse.Namespace, p: ThrottleParams) -> Any:
    from etcgen.synthesis.artifact import load
    from etcgen.synthesis.controller import cached_synthesis
    from etcgen.synthesis.progress import Progress

    if args.artifact:
        path = Path(args.artifact)
        if not path.exists():
            raise ConfigError(f"--artifact {path}: no such file")
        return load(path)
    ctx, is_dask = _executor(args)
    with ctx as ex:
        executor = ex.get_executor() if is_dask else ex
        art, _, _ = cached_synthesis(
            p, args.cache, executor, Progress(not (args.quiet or args.json))
        )
    return art


def cmd_sil(args: argparse.Namespace, p: ThrottleParams) -> dict[str, Any]:
    from etcgen.bench.sil import bench_table, plant_note, run_bench
    from etcgen.model.scenarios import select

    try:
        scenarios = select(args.scenario)
    except KeyError as exc:
        raise ConfigError(f"--scenario: {exc.args[0]}") from exc
    p = _prefilter(p, args.prefilter)
    plant = load_params(args.plant_config) if args.plant_config else None
    names = ["optimal", "pid"] if args.controller == "both" else [args.controller]
    note = plant_note(p, plant) if "optimal" in names else None
    if note is not None:
        print(note, file=sys.stderr)
    art = _artifact(args, p) if "optimal" in names else None
    if args.robust < 0:
        raise ConfigError(f"--robust {args.robust}: a number of draws >= 0")
    if args.faults:
        return _sil_faults(args, names, p, art)
    if args.robust:
        from etcgen.bench.sil import robust_table, run_robust

        if args.random_steps < 0:
            raise ConfigError(f"--random-steps {args.random_steps}: a number of steps >= 0")
        rob = run_robust(
            args.robust, names, p, art, kind=args.robust_kind, random_steps=args.random_steps
        )
        if not args.json:
            print(robust_table(rob))
        return rob
    try:
        results = run_bench(scenarios, names, p, art, plant)
    except ValueError as exc:
        raise ConfigError(str(exc)) from exc
    if args.plot:
        from etcgen.bench.sil_plots import plot_scenario

        for sc in scenarios:
            plot_scenario([r for r in results if r.scenario == sc.name], Path(args.plot))
    if not args.json:
        print(bench_table(results))
    return {"results": [r.summary() for r in results]}


def _sil_faults(
    args: argparse.Namespace, names: list[str], p: ThrottleParams, art: Any
) -> dict[str, Any]:
    from etcgen.bench.faults import FAULTS, fault_table, run_faults

    cases = list(FAULTS) if args.faults == "all" else [args.faults]
    if cases[0] not in FAULTS:
        raise ConfigError(f"--faults {args.faults}: unknown; allowed: {', '.join(FAULTS)}, all")
    res = run_faults(names, art, p, cases)
    if not args.json:
        print(fault_table(res))
    return {"faults": [{"case": r.case, **r.summary, **r.extra} for r in res]}


def cmd_report(args: argparse.Namespace, p: ThrottleParams) -> dict[str, Any]:
    from etcgen.bench.report import write_report

    if args.robust < 0:
        raise ConfigError(f"--robust {args.robust}: a number of draws >= 0")
    data = write_report(_artifact(args, p), p, Path(args.out), args.robust)
    if not args.json:
        print(f"wrote {Path(args.out) / 'index.html'} ({len(data['plots'])} plots)")
    return data


def cmd_pil(args: argparse.Namespace, p: ThrottleParams) -> dict[str, Any]:
    from etcgen.bench.pil import (
        AdversarialSizes,
        pil_text,
        run_pil,
        tools_available,
        worst_case_report,
    )
    from etcgen.bench.sil import sources_for
    from etcgen.model.scenarios import select

    if not tools_available():
        raise ConfigError("arm-none-eabi-gcc / qemu-system-arm missing: run scripts/install.sh")
    try:
        scenarios = select(args.scenario)
    except KeyError as exc:
        raise ConfigError(f"--scenario: {exc.args[0]}") from exc
    if args.adversarial < 1 or args.deep_leaves < 0:
        raise ConfigError("--adversarial must be >= 1 and --deep-leaves >= 0")
    names = ["optimal", "pid"] if args.controller == "both" else [args.controller]
    out: dict[str, Any] = {"runs": []}
    if "optimal" in names:
        art = _artifact(args, p)
        sizes = AdversarialSizes(other=args.adversarial, deep_leaves=args.deep_leaves)
        out = worst_case_report(p, art, sources_for(art, p), Path(args.out), scenarios, sizes)
        out["runs"] = out["scenarios"]["runs"]
    if "pid" in names:
        pid = run_pil(scenarios, ["pid"], p, None, Path(args.out) / "pid")
        out["runs"] = out["runs"] + pid["runs"]
        out["pid_worst_instructions"] = pid["worst_instructions"]["pid"]
        out.setdefault("worst_instructions", pid["worst_instructions"]["pid"])
    ins_file = Path(args.instructions_out)
    ins_file.parent.mkdir(parents=True, exist_ok=True)
    ins_file.write_text(json.dumps(out, indent=1) + "\n")
    if not args.json:
        print(pil_text(out))
        print(f"wrote {ins_file} (etcgen check --instructions {ins_file})")
    return out


#: The law's tables of its search index (the rest are the regions' rows, boxes and starts).
INDEX_TABLES = ("etc_node_", "etc_leaf_")


def _law_parts(law: int, tables: dict[str, int] | None) -> dict[str, int]:
    """The law's flash (``law`` bytes of etc_law's object) by part: the regions' tables, the
    index and the search code, where the manifest gives the tables' bytes."""
    if not tables:
        return {"law (tables and search)": law}
    index = sum(b for name, b in tables.items() if name.startswith(INDEX_TABLES))
    regions = sum(tables.values()) - index
    return {
        "law: regions' tables": regions,
        "law: index": index,
        "law: search code": law - regions - index,
    }


def cmd_check(args: argparse.Namespace, p: ThrottleParams) -> dict[str, Any]:
    from etcgen.codegen.cross import CrossToolsMissingError, cortex_m4_footprint
    from etcgen.codegen.mcu import McuError, check, check_text, profile

    try:
        prof = profile(args.mcu)
        fp = cortex_m4_footprint(Path(args.sources), args.opt)
    except (McuError, CrossToolsMissingError, FileNotFoundError) as exc:
        raise ConfigError(str(exc)) from exc
    law = sum(f for k, (f, _) in fp.per_file.items() if k.startswith("etc_law"))
    man = Path(args.sources) / "manifest.json"
    manifest = json.loads(man.read_text()) if man.exists() else {}
    parts = {
        **_law_parts(law, manifest.get("tables")),
        "rest of the controller": fp.flash_bytes - law,
    }
    res = check(prof, fp.flash_bytes, fp.ram_bytes, _instructions(args.instructions), parts)
    if manifest:  # the complete law search's bound, from the index (etcgen emit)
        sb = manifest.get("index", {}).get("static_bound", {})
        if "instructions" in sb:
            res["static_bounds"] = {"etc_law (complete search)": int(sb["instructions"])}
            res["ms"] = {k: 1e3 * prof.seconds(v) for k, v in res["static_bounds"].items()}
    res["per_file"] = {k: {"flash": f, "ram": r} for k, (f, r) in fp.per_file.items()}
    res["opt"] = fp.opt
    worst_of = _worst_of(args.instructions)
    if worst_of:
        res["time"]["worst_of"] = worst_of
    if not args.json:
        print(check_text(res))
        if worst_of:
            print("  the larger of " + ", ".join(f"{k} {v}" for k, v in worst_of.items()))
    res["exit_status"] = 1 if res["passed"] is False else 0
    return res


def cmd_verify(args: argparse.Namespace, p: ThrottleParams) -> dict[str, Any]:
    from etcgen.synthesis.artifact import load
    from etcgen.synthesis.controller import cache_path
    from etcgen.verification.checks import verify

    path = Path(args.controller) if args.controller else cache_path(p)
    if not path.exists():
        raise ConfigError(f"--controller {path}: no such file (run `etcgen synth` first)")
    res = verify(load(path), quick=args.quick)
    if not args.json:
        for name, r in res.items():
            if isinstance(r, dict):
                brief = {k: v for k, v in r.items() if not isinstance(v, list)}
                print(f"{name}: {brief}")
        print("PASSED" if res["passed"] else "FAILED")
    res["exit_status"] = 0 if res["passed"] else 1
    return res


def _sources_dir(arg: str) -> Path:
    src = Path(arg)
    if not (src / "etc_controller.h").exists():
        raise ConfigError(f"--sources {src}: not an emitted source directory (etcgen emit)")
    return src


def _seed_artifact(args: argparse.Namespace, p: ThrottleParams, src: Path) -> Any:
    """The artifact of the emitted sources, for realistic seeds: --controller, or the cached
    one of the config when its digest is the manifest's; None otherwise."""
    from etcgen.synthesis.artifact import load
    from etcgen.synthesis.controller import cache_path

    if args.controller:
        return load(Path(args.controller))
    path, man = cache_path(p), src / "manifest.json"
    if not (path.exists() and man.exists()):
        return None
    art = load(path)
    return art if art.digest() == json.loads(man.read_text()).get("artifact_sha256") else None


def cmd_fuzz(args: argparse.Namespace, p: ThrottleParams) -> dict[str, Any]:
    from etcgen.kit import fuzz

    src = _sources_dir(args.sources)
    if not fuzz.fuzzer_available():
        raise ConfigError(f"{fuzz.CLANG} with libFuzzer (libclang-rt-14-dev) is not installed")
    art = _seed_artifact(args, p, src)
    try:
        out = fuzz.run_campaign(
            src,
            args.target,
            args.seconds,
            Path(args.out),
            art=art,
            params=p,
            jobs=args.jobs,
            seed=args.seed,
        )
    except ValueError as exc:
        raise ConfigError(str(exc)) from exc
    if not args.json:
        print(fuzz.summary_text(out))
    return {**out, "exit_status": 0 if out["ok"] else 1}


def cmd_misra(args: argparse.Namespace, p: ThrottleParams) -> dict[str, Any]:
    from etcgen.kit import misra

    src = _sources_dir(args.sources)
    if not misra.cppcheck_available():
        raise ConfigError("cppcheck is not installed")
    fw = firmware_dir() if args.firmware is None else Path(args.firmware) if args.firmware else None
    if fw is not None and not fw.is_dir():
        raise ConfigError(f"--firmware {fw}: no such directory")
    out = misra.write_report(src, fw, full=args.full)
    if not args.json:
        print(misra.summary_text(out))
    return {**out, "exit_status": 0 if out["ok"] else 1}


def cmd_model(args: argparse.Namespace, p: ThrottleParams) -> dict[str, Any]:
    from etcgen.model.pwa import PWAModel
    from etcgen.model.summary import format_summary, model_summary

    model = PWAModel(p)
    out = model_summary(p, model)
    if not args.json:
        print(format_summary(out))
    if args.validate:
        from etcgen.model.validation import format_validation, validate

        if args.trajectories < 1:
            raise ConfigError(f"--trajectories = {args.trajectories}: must be at least 1")
        res = validate(p, args.trajectories, seed=args.seed, model=model)
        out["validation"] = {k: dataclasses.asdict(v) for k, v in res.items()}
        if not args.json:
            print(format_validation(res))
    if args.plot:
        from etcgen.model.plots import plot_model

        files = plot_model(p, model, Path(args.plot))
        out["plots"] = [str(f) for f in files]
        if not args.json:
            print("wrote " + ", ".join(out["plots"]))
    return out


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        params = load_params(args.config)
        out = args.func(args, params)
    except (ConfigError, ArtifactError) as exc:
        print(f"etcgen: error: {exc}", file=sys.stderr)
        return 2
    if args.json:
        json.dump(out, sys.stdout, indent=2, sort_keys=True)
        sys.stdout.write("\n")
    return int(out.get("exit_status", 0))
