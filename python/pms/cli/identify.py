"""``pms identify``: the identification experiments out, recorded data in, a model out.

    pms identify --write-input plan.csv --fs 20000 --u-min -20 --u-max 120
        writes the input sequence to play (column u, V); record y (µm) alongside it;
    pms identify data.csv --fs 20000 --out model.json [--figure fit.png]
        fits the model to the record (columns u, y; see pms.identify.csvio for the format),
        prints a summary, writes the model as JSON and a figure of measured vs model.

The record must be the sequence written by ``--write-input`` with the same settings (it is
regenerated and compared); u_min/u_max default to the recorded range.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import pms


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "identify",
        help="identify a PMS model from recorded u, y (or write the input to record)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("data", nargs="?", help="CSV record with columns u (V) and y (µm)")
    p.add_argument("--fs", type=float, required=True, help="sampling rate of the record (Hz)")
    p.add_argument("--out", default="model.json", help="model JSON to write (model.json)")
    p.add_argument(
        "--figure", default=None, help="PNG of measured vs model (default: beside --out, .png)"
    )
    p.add_argument("--u-min", type=float, default=None, help="input range low end (V)")
    p.add_argument("--u-max", type=float, default=None, help="input range high end (V)")
    p.add_argument("--n", type=int, default=None, help="Preisach grid cells (default 200)")
    p.add_argument(
        "--pairs", type=int, default=None, help="creep pairs (default: chosen 2-6 on held-out data)"
    )
    p.add_argument(
        "--write-input",
        metavar="CSV",
        default=None,
        help="write the input sequence to play and exit (needs --u-min/--u-max)",
    )
    return p


def run(args) -> int:
    from pms import _checks
    from pms.identify import csvio, signals
    from pms.identify.model import fit_recording, identification_plan
    from pms.identify.plots import identification_figure

    if args.write_input:
        if args.u_min is None or args.u_max is None:
            raise ValueError("--write-input needs --u-min and --u-max")
        plan = identification_plan(args.fs, u_min=args.u_min, u_max=args.u_max)
        csvio.write_csv(
            args.write_input,
            {"u": plan.u},
            comment=f"pms identification input: fs = {args.fs:g} Hz, "
            f"u in [{args.u_min:g}, {args.u_max:g}] V, {plan.duration:.1f} s",
        )
        print(
            f"wrote {args.write_input}: {plan.u.size} samples, {plan.duration:.1f} s at "
            f"{args.fs:g} Hz; play it and record y (µm) in a column beside u"
        )
        return 0
    if not args.data:
        raise ValueError("give a CSV record (columns u, y) or --write-input")
    cols = csvio.read_csv(args.data)
    u, y = cols["u"], cols["y"]
    for name, x in (("u", u), ("y", y)):
        bad = ~np.isfinite(x)
        if bad.any():
            raise ValueError(
                f"{args.data}: column {name} has {int(bad.sum())} non-finite "
                f"values (first at row {int(np.argmax(bad))})"
            )
    u_min = float(np.min(u)) if args.u_min is None else args.u_min
    u_max = float(np.max(u)) if args.u_max is None else args.u_max
    signals.check_range(u_min, u_max)
    _checks.in_range(f"{args.data}: u", u, u_min, u_max)
    plan = identification_plan(args.fs, u_min=u_min, u_max=u_max)
    if u.size != plan.u.size:
        raise ValueError(
            f"{args.data}: {u.size} samples, but the identification sequence for fs = "
            f"{args.fs:g} Hz, u in [{u_min:g}, {u_max:g}] V has {plan.u.size} "
            f"({plan.duration:.1f} s); record the input of `pms identify --write-input`"
        )
    dev = np.abs(u - plan.u)
    k = int(np.argmax(dev))
    if dev[k] > 1e-4 * (u_max - u_min):
        raise ValueError(
            f"{args.data}: u is not the identification sequence (off by {dev[k]:.3g} V at row "
            f"{k}); record the input written by `pms identify --write-input` with these settings"
        )
    ident = fit_recording(plan, y, n=args.n, pairs=args.pairs)
    print(ident.summary())
    pms.save(ident.model, args.out)
    fig = args.figure or str(Path(args.out).with_suffix(".png"))
    identification_figure(ident, fig)
    print(f"wrote {args.out} and {fig}")
    return 0
