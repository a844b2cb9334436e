"""D-K iteration side by side: pms vs dkpy on the two published cases, in one run.

    python benches/bench_dk.py [--repeats 3] [--dkpy-repeats 1] [--dkpy-iterations 5 4]
                               [--case distillation aircraft] [--piezo]

Same plants (pms.synthesis.textbook: S&P §8.12.4 distillation, Mackenroth §14.1 aircraft — the
aircraft plant is checked against dkpy's own ``example_mackenroth2004_p430`` when dkpy is
installed), same design grids, 4th-order D-scales, SLICOT's SB10AD for the H∞ step in both
(pms: its own γ bisection to gamma_tol around SB10AD; dkpy: ``HinfSynSlicot`` = python-control's
``hinfsyn``). For each: µ per iteration, controller order, wall time (median and min–max over
the repeats), closed-loop stability, and µ of the final loop by SLICOT AB13MD on a grid 6×
denser than the design grid. dkpy's µ is its LMI bisection (``SsvLmiBisection``, cvxpy) on the
design grid; it returns the last iterate's controller. Without dkpy the pms rows are printed
alone. ``--piezo`` adds the piezo design (``design_feedback(PMSModel.paper())``) with its D-K
history. The aircraft row ends with the joint K–D polish of the best D-K controller
(``dk_iteration(polish=True)``, :func:`pms.synthesis.polish.polish_statespace`); the
distillation row without it (it gains < 1e-4 there and costs ≈ 4 s of the 10 s budget).
"""

from __future__ import annotations

import argparse
import os
import time

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import numpy as np
from pms.synthesis import dk_iteration, freqresp, lft_lower
from pms.synthesis.textbook import (
    AIRCRAFT_BLOCKS,
    DISTILLATION_BLOCKS,
    aircraft_omega,
    aircraft_plant,
    distillation_omega,
    distillation_plant,
)
from slycot import ab13md

try:
    import dkpy
except ImportError:  # the bench runs without it
    dkpy = None

CASES = {
    # name: (plant, nmeas, ncon, blocks, grid, pms settings, book / published µ)
    "distillation": (
        distillation_plant,
        2,
        2,
        DISTILLATION_BLOCKS,
        distillation_omega,
        {},
        "book 0.974 (S&P §8.12.4, Lundström's K_opt); D-K table: 1.02 after 3 iterations",
    ),
    "aircraft": (
        aircraft_plant,
        5,
        2,
        AIRCRAFT_BLOCKS,
        aircraft_omega,
        {"gamma_rel": 1.0001, "gamma_tol": 5e-5, "stall_tol": 5e-5, "max_iter": 15, "polish": True},
        "dkpy docs 0.9824 (Mackenroth §14.1, 4th-order scales, LMI H∞ step)",
    ),
}


def ab13md_peak(P, K, blocks, omega, nmeas, ncon):
    """max over ω of SLICOT AB13MD's µ bound for F_l(P, K); non-square blocks padded square."""
    M = freqresp(lft_lower(P, K, nmeas, ncon), omega)
    sizes = [max(r, c) for r, c in blocks]
    n = sum(sizes)
    ri, ci = [], []
    r0 = c0 = o = 0
    for (r, c), s in zip(blocks, sizes):
        ri += [(o + i, r0 + i) for i in range(c)]
        ci += [(o + j, c0 + j) for j in range(r)]
        r0, c0, o = r0 + c, c0 + r, o + s
    rows_to, rows_from = map(list, zip(*ri))
    cols_to, cols_from = map(list, zip(*ci))
    peak = 0.0
    for Mk in M:
        Z = np.zeros((n, n), complex)
        Z[np.ix_(rows_to, cols_to)] = Mk[np.ix_(rows_from, cols_from)]
        peak = max(peak, ab13md(Z, np.array(sizes), np.full(len(sizes), 2))[0])
    return peak


def stable(P, K, nmeas, ncon):
    cl = lft_lower(P, K, nmeas, ncon)
    return bool(np.all(np.linalg.eigvals(np.asarray(cl.A)).real < 0))


def spread(times):
    t = np.asarray(times)
    return f"median {np.median(t):.2f} s, min–max {t.min():.2f}–{t.max():.2f} s ({t.size} runs)"


def run_pms(name, repeats, d_order=4, extra=None):
    make, nmeas, ncon, blocks, grid, settings, _ = CASES[name]
    P, w = make(), grid()
    kw = {**settings, **(extra or {})}
    times, res = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        res = dk_iteration(
            P, nmeas=nmeas, ncon=ncon, blocks=blocks, omega=w, d_order=d_order, progress=False, **kw
        )
        times.append(time.perf_counter() - t0)
    dense = np.logspace(np.log10(w[0]), np.log10(w[-1]), 6 * len(w))
    label = ", ".join(f"{k}={v:g}" for k, v in {"d_order": d_order, **kw}.items())
    print(f"  pms ({label}):")
    for h in res.history:
        print(
            f"    it {h['iteration']:2d}: γ {h['gamma']:.4f}  µ {h['mu_peak']:.4f}  "
            f"bound with fitted D {h['bound_after']:.4f}  next scaling: {h['step']:17s} "
            f"→ γ {h['next_gamma']:.4f}  D orders {h['d_orders']}  K {h['order']} states  "
            f"{h['seconds']:.2f} s"
        )
    dk_mu = min(h["mu_peak"] for h in res.history if not h["step"].startswith("polish"))
    print(
        f"    D-K µ {dk_mu:.4f}; best µ {res.mu_peak:.4f} after {res.iterations} iterations "
        f"({res.stop_reason}{', then the K–D polish' if kw.get('polish') else ''}); "
        f"K {res.K.nstates} states; stable {stable(P, res.K, nmeas, ncon)}; AB13MD µ on "
        f"{dense.size} points {ab13md_peak(P, res.K, blocks, dense, nmeas, ncon):.4f}; "
        f"{spread(times)}"
    )
    return res


def run_dkpy(name, repeats, iterations):
    make, nmeas, ncon, blocks, grid, _, _ = CASES[name]
    P, w = make(), grid()
    bs = [dkpy.ComplexFullBlock(r, c) for r, c in blocks]
    times, out = [], None
    for _ in range(repeats):
        it = dkpy.DkIterFixedOrder(
            controller_synthesis=dkpy.HinfSynSlicot(),
            structured_singular_value=dkpy.SsvLmiBisection(n_jobs=1),
            d_scale_fit=dkpy.DScaleFitSlicot(),
            n_iterations=iterations,
            fit_order=4,
        )
        t0 = time.perf_counter()
        try:
            out = it.synthesize(P, nmeas, ncon, w, bs)
        except Exception as err:  # noqa: BLE001 (dkpy's solvers can fail mid-run: report it)
            out = err
        times.append(time.perf_counter() - t0)
    print(f"  dkpy {dkpy_version()} (DkIterFixedOrder, fit_order=4, n_iterations={iterations}):")
    if isinstance(out, Exception):
        print(f"    failed: {type(out).__name__}: {out}; {spread(times)}")
        return
    K, _, mu, iters, _ = out
    mus = [float(np.max(r.mu_omega)) for r in iters]
    print("    µ per iteration (its design grid): " + ", ".join(f"{m:.4f}" for m in mus))
    if K is None:
        print(f"    no controller returned; {spread(times)}")
        return
    dense = np.logspace(np.log10(w[0]), np.log10(w[-1]), 6 * len(w))
    ok = stable(P, K, nmeas, ncon)
    ab = ab13md_peak(P, K, blocks, dense, nmeas, ncon) if ok else float("nan")
    print(
        f"    returned µ {float(mu):.4f} (last iterate), best over iterations {min(mus):.4f}; "
        f"K {K.nstates} states; stable {ok}; AB13MD µ of the returned loop on {dense.size} "
        f"points {ab:.4f}; {spread(times)}"
    )


def dkpy_version():
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("dkpy")
    except PackageNotFoundError:
        return "?"


def check_aircraft_plant():
    """Our aircraft plant against dkpy's construction of the same data."""
    eg = dkpy.utilities.example_mackenroth2004_p430()["P"]
    P, w = aircraft_plant(), aircraft_omega(200)
    a, b = freqresp(P, w), freqresp(eg, w)
    err = np.max(np.abs(a - b)) / np.max(np.abs(b))
    print(
        f"  aircraft plant vs dkpy's example_mackenroth2004_p430: max relative difference "
        f"{err:.1e} ({P.nstates} vs {eg.nstates} states)"
    )


def piezo():
    from pms import PMSModel
    from pms.synthesis import design_feedback

    t0 = time.perf_counter()
    d = design_feedback(PMSModel.paper())
    t = time.perf_counter() - t0
    print(f"piezo design_feedback(PMSModel.paper()): {t:.2f} s (target ≤ 30 s)")
    for h in d.history:
        print(
            f"  it {h['iteration']:2d}: γ {h['gamma']:.4f}  µ {h['mu_peak']:.4f}  "
            f"next: {h.get('step', '?')}  {h['seconds']:.2f} s"
        )
    print(
        f"  K_full {d.K_full.nstates} states µ = {d.mu_peak_full:.4f}; K {d.K.nstates} states "
        f"µ = {d.mu_peak:.4f} (on {len(d.omega)} check points)"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3, help="pms repeats per case")
    ap.add_argument("--dkpy-repeats", type=int, default=1, help="dkpy repeats (it is slow)")
    ap.add_argument(
        "--dkpy-iterations",
        type=int,
        nargs=2,
        default=(5, 4),
        metavar=("DIST", "AIR"),
        help="dkpy iterations per case",
    )
    ap.add_argument("--case", nargs="+", choices=list(CASES), default=list(CASES))
    ap.add_argument("--piezo", action="store_true", help="also run the piezo design")
    a = ap.parse_args()
    if dkpy is None:
        print("dkpy not installed: pms only (pip install 'pms[bench]' for the comparison)")
    for name in a.case:
        print(f"{name}: {CASES[name][6]}")
        if name == "aircraft" and dkpy is not None:
            check_aircraft_plant()
        run_pms(name, a.repeats)
        if name == "aircraft":
            run_pms(name, 1, d_order=6)
        if dkpy is not None and a.dkpy_repeats > 0:
            run_dkpy(name, a.dkpy_repeats, a.dkpy_iterations[list(CASES).index(name)])
    if a.piezo:
        piezo()


if __name__ == "__main__":
    main()
