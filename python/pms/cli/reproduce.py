"""``pms reproduce``: the paper's experiments on the simulated bench, with a report."""

from __future__ import annotations

import argparse
import sys
import time
from typing import Any

__all__ = ["add_parser", "run"]


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register the ``reproduce`` subcommand on an argparse ``subparsers`` object."""
    p = subparsers.add_parser(
        "reproduce",
        help="run the paper's experiments (§5.3) on the paper bench and the bench family",
        description=(
            "On the paper bench and named members of pms.benches: identify each bench from its "
            "own recording, design the feed-forward, H∞ feedback and composite controllers, run "
            "the 20 Hz square and 600 Hz sine, print one table per bench and a summary, and "
            "write report.json, report.md (and each bench's own report and the paper bench's "
            "figures) into --out. --quick: the paper bench alone."
        ),
    )
    p.add_argument("--quick", action="store_true", help="the paper bench alone (no family members)")
    p.add_argument(
        "--bench",
        action="append",
        default=None,
        metavar="NAME",
        help="a named member of pms.benches to run (repeatable; default: the paper bench "
        "followed by narrow_density, delay_1, delay_2_mode, two_modes_disturbed)",
    )
    p.add_argument("--out", default="pms-reproduce", help="output directory (default: %(default)s)")
    p.add_argument("--fs", type=float, default=20000.0, help="control rate in Hz (default: 20000)")
    p.add_argument("--seed", type=int, default=0, help="noise seed (default: 0)")
    p.add_argument(
        "--method",
        choices=("auto", "dk", "mixsyn", "rank_one"),
        default="auto",
        help="feedback synthesis: D-K iteration (the paper), one H∞ solve, one rank-one "
        "mixed-sensitivity H∞ solve (µ ≤ √2 γ), or auto = dk on the paper bench and mixsyn on "
        "the family members (default: auto)",
    )
    p.add_argument(
        "--nominal",
        action="store_true",
        help="design on the nominal paper model instead of identifying the bench",
    )
    p.add_argument(
        "--duration-scale",
        type=float,
        default=1.0,
        help="scale every run's length (default: 1; e.g. 0.5 for a quick look)",
    )
    p.add_argument(
        "--no-learning",
        action="store_true",
        help="skip the learning-control rows (20 ILC trials per scenario and a raster)",
    )
    p.add_argument(
        "--model-error",
        action="store_true",
        help="design every H∞ feedback against the identification's own error bound W_m too "
        "(the µ-structure gets a model-error block; a few minutes per design)",
    )
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument(
        "--jobs",
        type=int,
        default=2,
        help="benches run at once in worker processes (default: %(default)s)",
    )
    return p


def run(args: argparse.Namespace) -> int:
    """Run ``pms.paper.reproduce`` with progress on stderr and the table on stdout."""
    from pms.paper.report import format_family_table, format_table
    from pms.paper.reproduce import reproduce_family

    t0 = time.perf_counter()

    def progress(msg: str) -> None:
        print(f"[{time.perf_counter() - t0:6.1f} s] {msg}", file=sys.stderr, flush=True)

    names = ["paper_like"] if args.quick else args.bench
    try:
        fam = reproduce_family(
            names,
            fs=args.fs,
            seed=args.seed,
            out=args.out,
            method=args.method,
            identify=False if args.nominal else None,
            figures=not args.no_figures,
            duration_scale=args.duration_scale,
            progress=progress,
            jobs=args.jobs,
            learning=not args.no_learning,
            model_error=args.model_error,
        )
    except ValueError as exc:  # pms.errors derive from ValueError (identification included)
        print(f"pms reproduce: error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 2
    for report in fam.reports.values():
        print(format_table(report))
        print(f"design model: {report.design_model}")
        print()
    print(format_family_table(fam))
    print()
    n_fig = sum(len(r.figures) for r in fam.reports.values())
    print(
        f"wrote {args.out}/report.json, {args.out}/report.md, one report per bench and {n_fig} "
        f"figures in {fam.elapsed_s:.1f} s"
    )
    return 0
