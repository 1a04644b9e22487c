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
    return ap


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
    except ConfigError as exc:
        print(f"etcgen: error: {exc}", file=sys.stderr)
        return 2
    if args.json:
        json.dump(out, sys.stdout, indent=2, sort_keys=True)
        sys.stdout.write("\n")
    return 0
