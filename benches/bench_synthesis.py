"""Speed of the synthesis part: the piezo D-K design (issue 4 target: under 30 s) and our µ
upper bound against SLICOT's AB13MD (as a ratio of time per frequency point).

    python benches/bench_synthesis.py [--repeats 3]

Prints the design's median and spread (min–max) over the runs, the measured µ / |S| targets,
and the µ-bound time ratio for the piezo structure (2 blocks: golden section, vectorised) and a
3-block structure (quasi-Newton per frequency).
"""

from __future__ import annotations

import argparse
import os
import time

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import control
import numpy as np
from pms import PMSModel
from pms.synthesis import design_feedback, freqresp, mu_upper_bound
from slycot import ab13md


def timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()

    model = PMSModel.paper()
    times, d = [], None
    for _ in range(a.repeats):
        t, d = timed(lambda: design_feedback(model))
        times.append(t)
    times = np.array(times)
    print(
        f"piezo D-K design (order ≤ 4): median {np.median(times):.2f} s, "
        f"spread {times.min():.2f}–{times.max():.2f} s over {a.repeats} runs (target < 30 s)"
    )
    m = d.margins
    print(
        f"  k_h = {d.k_h:.4f} µm/V, w_u = {d.w_u:.3f}; K_full {d.K_full.nstates} states "
        f"µ = {d.mu_peak_full:.3f}; K {d.K.nstates} states µ = {d.mu_peak:.3f} (target < 1)"
    )
    print(
        f"  |S(j2π·20)| = {m['S_20hz']:.3f} (target ≤ 0.12), |S(j2π·600)| = {m['S_600hz']:.2f}, "
        f"gm = {m['gm']:.2f}, pm = {m['pm']:.1f}°, crossover {m['crossover_hz']:.0f} Hz, "
        f"robustly stable over the slope range: {d.robust_stability['all_stable']}, "
        f"robust-stability µ = {d.robust_stability['mu_peak']:.3f} "
        f"(µ on {len(d.omega)} points up to {d.omega[-1] / (2 * np.pi):.0f} Hz)"
    )
    tr, dr = timed(lambda: design_feedback(model, reference_hz=600.0))
    mr = dr.margins
    print(
        f"reference-aware (600 Hz): K {dr.K.nstates} states, |S(j2π·600)| = "
        f"{mr['S_600hz']:.4f} (target ≲ 0.05), robust-stability µ = "
        f"{dr.robust_stability['mu_peak']:.3f}, robust-performance µ = {dr.mu_peak:.3f}, "
        f"|S(j2π·20)| = {mr['S_20hz']:.3f}, gm = {mr['gm']:.2f}, pm = {mr['pm']:.1f}°, "
        f"stable over the slope range: {dr.robust_stability['all_stable']} ({tr:.1f} s)"
    )
    t6, d6 = timed(lambda: design_feedback(model, order=6, d_orders=(2,), polish=False))
    print(
        f"  order ≤ 6 (reduction only, no polish): K {d6.K.nstates} states µ = {d6.mu_peak:.3f}, "
        f"|S(j2π·20)| = {d6.margins['S_20hz']:.3f} ({t6:.1f} s)"
    )

    # µ on a frequency grid of a random stable 4 × 4 system (smooth in ω, as in D-K)
    np.random.seed(0)
    M = freqresp(control.rss(8, 4, 4), np.logspace(-2, 2, 200))
    for blocks in ([(1, 1), (3, 3)], [(1, 1), (2, 2), (1, 1)]):
        t_ours, (mu, _) = timed(lambda M=M, blocks=blocks: mu_upper_bound(M, blocks))
        nb = np.array([r for r, _ in blocks])
        it = np.full(len(blocks), 2)
        t_ref, ref = timed(lambda M=M, nb=nb, it=it: [ab13md(Mk, nb, it)[0] for Mk in M])
        err = np.max(np.abs(mu / np.array(ref) - 1))
        print(
            f"mu_upper_bound {blocks}: {1e3 * t_ours / len(M):.3f} ms/freq, AB13MD "
            f"{1e3 * t_ref / len(M):.3f} ms/freq, time ratio ours/AB13MD = "
            f"{t_ours / t_ref:.2f}, max relative difference {err:.1e}"
        )


if __name__ == "__main__":
    main()
