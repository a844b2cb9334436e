"""Tracking on held-out members of the bench family, as ``pms reproduce`` runs it.

    PYTHONPATH=python python benches/bench_track.py [--seeds 100 101 102] [--noise 0]
        [--method mixsyn] [--learning]

Each seed draws a member (``pms.benches.draw``: seeds 100-119 are held out, never tuned on),
identifies it from its own recording and runs the two scenarios with every controller
(:func:`pms.paper.reproduce.reproduce`, one H∞ solve per weight set by default, as the family
members of ``pms reproduce`` use). Printed per member and scenario: the scored error (µm, true
y) of feed-forward alone, the paper's composite, the reference-aware composite, the
reference-aware inner composite (every composite with the identified tones rejected; in the
outer loop through its inner feedback path into Γ̂⁻¹), and issue 11's
targets (sine600: composite_ref ≤ 0.05 µm RMS(r − y); square20: composite ≤ 0.10 µm
RMS(F r − y); the composite below feed-forward alone and feedback alone). With
``--learning`` the learning rows too (validated RMS on the true y).
"""

from __future__ import annotations

import argparse
import time

from pms import benches
from pms.paper.reproduce import reproduce, targets


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--seeds", type=int, nargs="*", default=[100, 101, 102])
    ap.add_argument("--noise", type=int, default=0, help="noise seed of the runs")
    ap.add_argument("--method", default="mixsyn", choices=("mixsyn", "dk"))
    ap.add_argument("--learning", action="store_true")
    args = ap.parse_args()
    held = set(benches.HELD_OUT_SEEDS)
    print(
        f"{'member':<9} {'scenario':<9} {'ff':>7} {'comp*':>7} {'comp_ref':>8} {'inner_ref':>9}  "
        f"target  comp*<ff,fb ref<ff,fb  inner_ref: target <ff,fb  s"
    )
    n_met = n_all = n_inner = 0
    for seed in args.seeds:
        bench = benches.draw(seed)
        t0 = time.perf_counter()
        rep = reproduce(
            bench, seed=args.noise, method=args.method, figures=False, learning=args.learning
        )
        dt = time.perf_counter() - t0
        tag = f"seed{seed}" + ("" if seed in held else "*")
        for sc in ("square20", "sine600"):
            rows = {r["controller"]: r for r in rep.rows if r["scenario"] == sc}
            t = targets(rows, sc)
            n_all += 1
            n_met += bool(t.get("target_met"))
            # the inner variant (README: output disturbances)
            inner = rows["composite_inner_ref"]["rms_um"]
            inner_met = bool(t.get("inner_ref_target_met"))
            inner_beats = bool(t.get("inner_ref_beats_single"))
            n_inner += inner_met
            print(
                f"{tag:<9} {sc:<9} {rows['feedforward']['rms_um']:7.3f} "
                f"{rows['composite']['rms_um']:7.3f} {rows['composite_ref']['rms_um']:8.3f} "
                f"{inner:9.3f}  "
                f"{'met' if t.get('target_met') else 'MISSED':<7} "
                f"{'yes' if t.get('composite_beats_single') else 'NO':<11} "
                f"{'yes' if t.get('composite_ref_beats_single') else 'NO':<9}  "
                f"{'met' if inner_met else 'MISSED':<6} {'yes' if inner_beats else 'NO':<7} "
                f"{dt:4.0f}",
                flush=True,
            )
        for r in rep.learning:
            print(
                f"{tag:<9} learning {r['scenario']:<9} {r['first_true_rms_um']:.4f} → "
                f"{r['validated_rms_um']:.4f} µm (validated, true y)",
                flush=True,
            )
    print(f"targets met on {n_met} of {n_all} member × scenario cells (* = not a held-out seed)")
    print(f"the same bounds met by composite_inner_ref on {n_inner} of {n_all}")


if __name__ == "__main__":
    main()
