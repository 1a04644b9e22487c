"""``etcgen identify``: plan an excitation experiment, or fit a parameter file to bench logs."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from etcgen.config import ConfigError, ThrottleParams, default_config_path
from etcgen.identify.fit import MAX_EVALUATIONS


def add_parser(subparsers: Any) -> None:
    """Register ``identify`` on the top-level subparsers."""
    i = subparsers.add_parser(
        "identify", help="excitation plan (--experiment) or the parameter file from bench logs"
    )
    i.add_argument(
        "--config", metavar="BASE", default=None, help="BASE parameter file (default: shipped)"
    )
    i.add_argument("--json", action="store_true", help="machine-readable summary on stdout")
    i.add_argument("logs", nargs="*", metavar="LOG.csv", help="logs t_s,u_volt,theta_deg[,i_a_A]")
    i.add_argument("--experiment", action="store_true", help="write the excitation plan to --out")
    i.add_argument("--out", metavar="FILE", required=True, help="plan CSV or parameter file")
    i.add_argument("--sample-ms", type=float, default=1.0, help="plan sample time (default 1)")
    i.add_argument("--plot", metavar="DIR", default=None, help="measured vs simulated angle")
    i.add_argument("--quiet", action="store_true", help="no progress bar")
    i.add_argument(
        "--max-evaluations", type=int, default=MAX_EVALUATIONS, help="fit iterations at most"
    )
    i.add_argument("--jobs", type=int, default=2, help="worker processes of the fit (default 2)")
    i.set_defaults(func=cmd_identify)


def cmd_identify(args: argparse.Namespace, p: ThrottleParams) -> dict[str, Any]:
    if args.experiment:
        return _experiment(args, p)
    if not args.logs:
        raise ConfigError("identify: give LOG.csv files to fit, or --experiment for the plan")
    return _identify(args, p)


def _experiment(args: argparse.Namespace, p: ThrottleParams) -> dict[str, Any]:
    from etcgen.identify.logs import MAX_DT_S, MIN_DT_S
    from etcgen.identify.plan import build_plan, plan_text

    if args.logs:
        raise ConfigError("identify --experiment takes no logs")
    dt = args.sample_ms * 1e-3
    if not MIN_DT_S <= dt <= MAX_DT_S:
        raise ConfigError(
            f"--sample-ms = {args.sample_ms}: allowed range [{MIN_DT_S * 1e3:g}, "
            f"{MAX_DT_S * 1e3:g}]"
        )
    plan = build_plan(p, dt)
    Path(args.out).write_text(plan.to_csv())
    if not args.json:
        print(plan_text(plan))
        print(f"wrote {args.out}")
    return {
        "out": args.out,
        "duration_s": float(plan.t_s[-1]),
        "samples": len(plan.t_s),
        "u_min_V": float(plan.u_volt.min()),
        "u_max_V": float(plan.u_volt.max()),
        "u_safe_V": plan.u_safe_V,
        "i_max_A": plan.i_max_A,
        "omega_max_rad_s": plan.omega_max_rad_s,
    }


def _identify(args: argparse.Namespace, p: ThrottleParams) -> dict[str, Any]:
    from tqdm import tqdm

    from etcgen.identify.fit import fit
    from etcgen.identify.logs import read_log
    from etcgen.identify.report import (
        parameter_file,
        plot_fit,
        summary,
        summary_text,
        write_parameter_file,
    )

    logs = [read_log(f, p) for f in args.logs]
    base_path = Path(args.config) if args.config else default_config_path()
    bar = tqdm(desc="identify", unit=" evaluations", disable=args.quiet or args.json)

    def progress(n: int, cost: float) -> None:
        bar.update(1)
        bar.set_postfix(cost=f"{cost:.4g}")

    try:
        res = fit(logs, p, progress=progress, max_nfev=args.max_evaluations, jobs=args.jobs)
    finally:
        bar.close()
    text = parameter_file(base_path.read_text(), res, list(args.logs))
    write_parameter_file(args.out, text)
    out = summary(res, p)
    out["out"] = args.out
    if not args.json:
        print(summary_text(out))
        print(f"wrote {args.out}")
    if args.plot:
        files = plot_fit(res, logs, Path(args.plot))
        out["plots"] = [str(f) for f in files]
        if not args.json:
            print("wrote " + ", ".join(out["plots"]))
    return out
