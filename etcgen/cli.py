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
from etcgen.synthesis.artifact import ArtifactError
from etcgen.synthesis.controller import DEFAULT_CACHE


def _common(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--config", metavar="FILE", default=None, help="throttle parameter file (default: shipped)"
    )
    parser.add_argument("--json", action="store_true", help="machine-readable summary on stdout")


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
    e.add_argument("--cache", metavar="DIR", default=str(DEFAULT_CACHE), help="artifact cache")
    e.add_argument("--jobs", type=int, default=2, help="worker processes of the synthesis")
    e.add_argument("--scheduler", metavar="ADDRESS", default=None, help=argparse.SUPPRESS)
    e.add_argument("--quiet", action="store_true", help="no progress bars")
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
    return ap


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


def _synth_summary(art: Any, path: Path, reused: bool) -> dict[str, Any]:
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
    return out


def cmd_synth(args: argparse.Namespace, p: ThrottleParams) -> dict[str, Any]:
    import shutil

    from etcgen.synthesis.controller import cached_synthesis
    from etcgen.synthesis.progress import Progress

    if args.levels is not None:
        p = p.replace("design", levels=args.levels)
    ctx, is_dask = _executor(args)
    with ctx as ex:
        executor = ex.get_executor() if is_dask else ex
        art, path, reused = cached_synthesis(
            p, args.cache, executor, Progress(not (args.quiet or args.json)), args.force
        )
    out = _synth_summary(art, path, reused)
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(path, args.out)
        out["written"] = args.out
    if args.plot:
        from etcgen.synthesis.plots import plot_levels

        out["plots"] = [str(f) for f in plot_levels(art, Path(args.plot))]
    if not args.json:
        print(_format_synth(out))
    return out


def _format_synth(out: dict[str, Any]) -> str:
    lines = [
        f"controller {out['controller']} ({'cached' if out['reused'] else 'synthesised'})",
        f"  levels reached {out['levels_reached']}, regions per level (0 = X^I) "
        f"{out['regions_per_level']}, {out['regions']} regions in all",
        f"  distinct hyperplanes {out['distinct_hyperplanes']} (paper: 9221 regions, 14 624)",
    ]
    if "seconds" in out:
        lines.append(f"  {out['seconds']['total']:.1f} s, {out['lps']} LPs")
    return "\n".join(lines)


def cmd_emit(args: argparse.Namespace, p: ThrottleParams) -> dict[str, Any]:
    from etcgen.codegen.emit import emit, footprint_text
    from etcgen.synthesis.artifact import load
    from etcgen.synthesis.controller import cached_synthesis
    from etcgen.synthesis.progress import Progress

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
    manifest = emit(art, Path(args.out), numeric=args.numeric)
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


def cmd_check(args: argparse.Namespace, p: ThrottleParams) -> dict[str, Any]:
    from etcgen.codegen.cross import CrossToolsMissingError, cortex_m4_footprint
    from etcgen.codegen.mcu import McuError, check, check_text, profile

    try:
        prof = profile(args.mcu)
        fp = cortex_m4_footprint(Path(args.sources), args.opt)
    except (McuError, CrossToolsMissingError, FileNotFoundError) as exc:
        raise ConfigError(str(exc)) from exc
    res = check(prof, fp.flash_bytes, fp.ram_bytes, _instructions(args.instructions))
    res["per_file"] = {k: {"flash": f, "ram": r} for k, (f, r) in fp.per_file.items()}
    res["opt"] = fp.opt
    if not args.json:
        print(check_text(res))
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


def cmd_model(args: argparse.Namespace, p: ThrottleParams) -> dict[str, Any]:
    from etcgen.model.pwa import PWAModel
    from etcgen.model.summary import format_summary, model_summary

    model = PWAModel(p)
    out = model_summary(p, model)
    if not args.json:
        print(format_summary(out))
    if args.validate:
        from sil.validation import format_validation, validate

        if args.trajectories < 1:
            raise ConfigError(f"--trajectories = {args.trajectories}: must be at least 1")
        res = validate(p, args.trajectories, seed=args.seed, model=model)
        out["validation"] = {k: dataclasses.asdict(v) for k, v in res.items()}
        if not args.json:
            print(format_validation(res))
    if args.plot:
        from sil.plots import plot_model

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
