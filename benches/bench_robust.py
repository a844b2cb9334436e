"""Robust piezo designs with the hysteresis sector and the model error W_m (issue 13, items 1, 3).

For each design (paper weights, reference-aware 20 Hz, reference-aware 600 Hz) × model (the
paper model, and the nominal counterpart of bench members, each with the stand-in W_m of
``standin_model_error`` fitted by ``model_error_bound``): µ per D-K iteration, the final µ on
the polish grid and on the independent dense grid (the proof), |S| at 20 Hz and at f_ref, the
sampled gain range (ZOH of k·G with the Tustin K at 20 kHz), controller states and times.

    OPENBLAS_NUM_THREADS=1 PYTHONPATH=python python benches/bench_robust.py [--members a,b]
        [--designs paper,ref20,ref600] [--order N]
"""

from __future__ import annotations

import argparse
import time

import pms
from pms.synthesis import (
    design_feedback,
    model_error_bound,
    paper_w1_rolloff,
    standin_model_error,
)

#: the shipped settings of each design: every weight stated. All three use w1 =
#: paper_w1_rolloff(100) (the paper's 350π/(s + 1e-4) times a 2nd-order Butterworth at 100 Hz),
#: w2 = the paper's 0.1 (s + 1000π)/(s + 10000π), wr = 0.1, wn = 1e-4, d weight 1, the sector
#: for excursions ≥ 25 % (w_u = 0.290 on the paper model) and W_m = the stand-in; every design
#: ends with the polish on the true three-block structure (``structure_polish``). The reference
#: term gain·2ζω_r s/(s² + 2ζω_r s + ω_r²) is added to w1 for the reference-aware designs.
DESIGNS = {
    "paper": {"order": 4, "structure_polish": True},
    "ref20": {
        "reference_hz": 20.0,
        "reference_gain": 25.0,
        "reference_zeta": 0.002,
        "order": 7,
        "structure_polish": True,
        "d_orders": (2,),
        "max_iter": 10,
        "dk_options": {"patience": 3},
    },
    "ref600": {
        "reference_hz": 600.0,
        "reference_gain": 20.0,
        "reference_zeta": 0.001,
        "order": 8,  # with the structure polish; without it 10 were needed (8: µ 1.0245)
        "structure_polish": True,
        "d_orders": (2,),
        "max_iter": 10,
        "dk_options": {"patience": 3},
    },
}


def options(name: str, order: int | None = None) -> dict:
    """design_feedback keywords of a shipped design (``order`` overrides its order)."""
    opts = dict(DESIGNS[name])
    opts["w1"] = paper_w1_rolloff(100.0)
    if order is not None:
        opts["order"] = order
    return opts


def run(model, label: str, designs, order: int | None) -> None:
    f, e = standin_model_error(model)
    W_m = model_error_bound(f, e, order=3)
    for name in designs:
        t0 = time.perf_counter()
        d = design_feedback(model, model_error=W_m, **options(name, order))
        dt = time.perf_counter() - t0
        s = d.summary()
        hist = " ".join(f"{h['mu_peak']:.4f}" for h in d.history)
        fref = d.reference_hz
        sref = f"  |S(f_ref={fref:g})| {d.S_at_reference:.4f}" if fref else ""
        lo, hi = s["sampled_stable_range"]
        print(f"[{label} / {name}] D-K µ per iteration: {hist}")
        print(
            f"    µ polish grid {d.mu_peak:.4f} (cover), dense grid {d.mu_check_peak:.4f} "
            f"(3 blocks, {s['n_check']} pts), RS {d.mu_rs_check_peak:.4f}, K_full "
            f"{d.mu_peak_full:.4f}; |S(20 Hz)| {d.margins['S_20hz']:.4f}{sref}"
        )
        print(
            f"    sampled stable {lo:.3g}–{hi:.3g} × k_h; states {d.K.nstates}; "
            f"D-K {d.dk_seconds:.1f} s, total {dt:.1f} s; RP proven "
            f"{d.robust_performance_proven}, RS proven {d.robust_stability_proven}"
        )
        sp = d.structure_polish_mu
        if sp:
            print(
                f"    structure polish (3 blocks, its grid): µ {sp['before']:.4f} → {sp['after']:.4f}"
            )
        if s["proof_notes"]:
            print(f"    why not: {s['proof_notes']}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--members", default="narrow_density,delay_1")
    ap.add_argument("--designs", default="paper,ref20,ref600")
    ap.add_argument("--order", type=int, default=None, help="override every design's order")
    ap.add_argument("--no-paper", action="store_true")
    a = ap.parse_args()
    designs = [x for x in a.designs.split(",") if x]
    if not a.no_paper:
        run(pms.PMSModel.paper(), "paper model", designs, a.order)
    named = pms.benches.named()
    for m in [x for x in a.members.split(",") if x]:
        run(named[m].stage, m, designs, a.order)


if __name__ == "__main__":
    main()
