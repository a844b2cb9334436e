"""Robust piezo designs with the hysteresis sector and the model error W_m (issue 13, items 1, 3).

For each design (paper weights, reference-aware 20 Hz, reference-aware 600 Hz) × model: µ per
D-K iteration, the final µ on the polish grid and on the independent dense grid (the proof),
|S| at 20 Hz and at f_ref, the sampled gain range (ZOH of k·G with the Tustin K at 20 kHz),
controller states and times. Two sources of W_m:

* the stand-in (default): the paper model and the nominal counterpart of bench members, each
  with ``standin_model_error`` fitted by ``model_error_bound``;
* ``--identified``: the identification's own W_m and model (``pms.identify.identify``, run as
  ``pms.paper.reproduce`` runs it: 20 kHz, noise seeds 1001, 1002, …), for ``paper`` (the
  paper bench, ``default_bench()``) or a named member, read from ``--cache`` DIR
  (``c_NAME.ident.pkl`` / ``NAME.ident.pkl``: a pickled ``Identification`` or a dict with
  ``model`` and ``W_m``) or identified and stored there; ``LABEL=PATH`` reads a pickle.
  The designs use ``pms.synthesis.ROBUST_DESIGNS``, which ``reproduce(model_error=True)``
  uses too (``--settings plain``: the same orders with the paper's w1 and no D-K options).

    OPENBLAS_NUM_THREADS=1 PYTHONPATH=python python benches/bench_robust.py [--members a,b]
        [--designs paper,ref20,ref600] [--order N]
    OPENBLAS_NUM_THREADS=1 PYTHONPATH=python python benches/bench_robust.py \
        --identified paper,narrow_density,delay_2_mode --cache /tmp/me --settings bench
"""

from __future__ import annotations

import argparse
import pickle
import time
from pathlib import Path

import numpy as np
import pms
from pms.errors import DesignInfeasible
from pms.synthesis import (
    design_feedback,
    design_model_error,
    model_error_bound,
    robust_design_options,
    standin_model_error,
)

#: reference frequency of each design (None: the paper's weights)
REFERENCE_HZ = {"paper": None, "ref20": 20.0, "ref600": 600.0}

#: the shipped settings of each design (``pms.synthesis.ROBUST_DESIGNS``): every weight
#: stated. All three use w1 = paper_w1_rolloff(100) (the paper's 350π/(s + 1e-4) times a
#: 2nd-order Butterworth at 100 Hz), w2 = the paper's 0.1 (s + 1000π)/(s + 10000π), wr = 0.1,
#: wn = 1e-4, d weight 1, the sector for excursions ≥ 25 % (w_u = 0.290 on the paper model);
#: every design ends with the polish on the true three-block structure (``structure_polish``).
#: The reference term gain·2ζω_r s/(s² + 2ζω_r s + ω_r²) is added to w1 for the
#: reference-aware designs, with 5 (20 Hz) and 8 (600 Hz) states: the smallest orders that prove
#: µ < 1 on the identified paper bench and narrow_density (4 states: 1.470 / 1.047 on the paper
#: bench; 600 Hz with 6 or 7 states: 1.378 on narrow_density).
DESIGNS = {name: robust_design_options(ref) for name, ref in REFERENCE_HZ.items()}


def options(name: str, order: int | None = None) -> dict:
    """design_feedback keywords of a shipped design (``order`` overrides its order)."""
    opts = robust_design_options(REFERENCE_HZ[name])
    if order is not None:
        opts["order"] = order
    return opts


def plain_options(name: str, order: int | None = None) -> dict:
    """design_feedback keywords with only the robust designs' orders and the structure polish
    (the paper's w1, reference gain 25 / ζ 0.002): what reproduce(model_error=True) used before
    it took ROBUST_DESIGNS; the W_m is passed separately."""
    ref = REFERENCE_HZ[name]
    opts = {"method": "dk", "structure_polish": True}
    opts["order"] = robust_design_options(ref)["order"]
    if ref is not None:
        opts["reference_hz"] = ref
    if order is not None:
        opts["order"] = order
    return opts


def _wm_at(W_m, f_hz) -> np.ndarray:
    return np.abs(np.array([complex(W_m(2j * np.pi * f)) for f in f_hz]))


def run(model, label: str, designs, order: int | None, W_m=None, settings="bench") -> None:
    """Design and report; a given ``W_m`` is the identification's (relative to model.G() with
    the exact delay: ``model_error_base="model"``), else the stand-in (relative to design_G)."""
    base = "model"
    if W_m is None:
        f, e = standin_model_error(model)
        W_m = model_error_bound(f, e, order=3)
        base = "design"
    fq = (1.0, 20.0, 600.0, 1000.0, 1e4)
    print(
        f"[{label}] W_m: "
        + ", ".join(f"{100 * v:.1f} % at {f:g} Hz" for f, v in zip(fq, _wm_at(W_m, fq)))
    )
    if base == "model":
        # the synthesis plant has the creep (creep_in_plant, the default with base "model"):
        # only the Padé's error is added; the old conversion (creep counted as error) beside it
        for creep, what in ((True, "creep in G_d, Padé added"), (False, "creep counted, old")):
            wd = _wm_at(design_model_error(model, W_m, creep=creep), (0.001,) + fq)
            print(
                f"[{label}] W_m relative to design_G ({what}): "
                + ", ".join(f"{100 * v:.1f} % at {f:g} Hz" for f, v in zip((0.001,) + fq, wd))
            )
    for name in designs:
        t0 = time.perf_counter()
        opts = plain_options(name, order) if settings == "plain" else options(name, order)
        try:
            d = design_feedback(model, model_error=W_m, model_error_base=base, **opts)
        except DesignInfeasible as err:
            print(f"[{label} / {name}] DesignInfeasible ({time.perf_counter() - t0:.1f} s): {err}")
            continue
        dt = time.perf_counter() - t0
        s = d.summary()
        hist = " ".join(f"{h['mu_peak']:.4f}" for h in d.history)
        fref = d.reference_hz
        sref = f"  |S(f_ref={fref:g})| {d.S_at_reference:.4f}" if fref else ""
        lo, hi = s["sampled_stable_range"]
        how = {"dk": "D-K µ per iteration", "mixsyn": "H∞ µ", "rank_one": "rank-one H∞ µ"}
        print(f"[{label} / {name}] {how[d.method]}: {hist} (γ {d.gamma:.4f})")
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
        print(f"    synthesis plant with the creep: {d.synthesis_creep}")
        if d.order_note:
            print(f"    order: {d.order_note}")
        if d.retries:
            print(f"    retried: {d.summary()['retries']}")
        if d.reference_addon:
            cands = "; ".join(
                f"rate {c['rate_hz']:.3g} Hz: µ {c['mu']:.4f}"
                for c in d.reference_addon["candidates"]
            )
            print(
                f"    reference add-on: {d.reference_addon['outcome']}"
                + (f" [{cands}]" if cands else "")
            )
        if s["proof_notes"]:
            print(f"    why not: {s['proof_notes']}")
            print(f"    no K of any order reaches µ below {d.robust_performance_lower_bound():.4f}")
        ROWS.append(
            (
                label,
                name,
                d.gamma,
                d.mu_check_peak,
                d.margins["S_20hz"],
                d.S_at_reference,
                (lo, hi),
                d.K.nstates,
                d.robust_performance_proven,
            )
        )


#: one row per design run: (model, design, γ, µ proof, |S(20)|, |S(f_ref)|, sampled range,
#: states, proven)
ROWS: list = []


def table() -> None:
    """The summary of every design run, one line each."""
    print(
        "\nmodel | design | γ | µ (proof grid) | |S(20 Hz)| | |S(f_ref)| | sampled × k_h | states | proven"
    )
    for lab, nm, g, mu, s20, sref, (lo, hi), n, ok in ROWS:
        sr = "—" if sref is None else f"{sref:.4f}"
        print(
            f"{lab} | {nm} | {g:.4f} | {mu:.4f} | {s20:.4f} | {sr} | {lo:.3g}–{hi:.3g} | {n} | {ok}"
        )


def identified(spec: str, cache: Path | None, fs: float = 20000.0, seed: int = 0):
    """(label, model, W_m) of ``spec`` (``paper``, a member name, or ``LABEL=PATH``)."""
    if "=" in spec:
        label, path = spec.split("=", 1)
        paths = [Path(path)]
    else:
        label = spec
        paths = (
            [] if cache is None else [cache / f"c_{spec}.ident.pkl", cache / f"{spec}.ident.pkl"]
        )
    for p in paths:
        if p.exists():
            with open(p, "rb") as fh:
                obj = pickle.load(fh)
            if isinstance(obj, dict):
                return label, obj["model"], obj["W_m"]
            return label, obj.model, obj.W_m
    if "=" in spec:
        raise SystemExit(f"{paths[0]} does not exist")
    from pms.identify import identify
    from pms.paper.scenarios import default_bench

    bench = default_bench() if spec == "paper" else pms.benches.named()[spec]
    calls = [0]

    def play(u):  # as pms.paper.reproduce plays it: fresh noise per experiment
        calls[0] += 1
        return bench.simulate(np.asarray(u, float), fs, noise=True, seed=seed + 1000 + calls[0])

    t0 = time.perf_counter()
    ident = identify(play, fs, u_min=float(bench.u_min), u_max=float(bench.u_max))
    print(f"[{label}] identified in {time.perf_counter() - t0:.1f} s")
    if cache is not None:
        cache.mkdir(parents=True, exist_ok=True)
        with open(cache / f"{spec}.ident.pkl", "wb") as fh:
            pickle.dump({"model": ident.model, "W_m": ident.W_m}, fh)
    return label, ident.model, ident.W_m


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--members", default="narrow_density,delay_1")
    ap.add_argument("--designs", default="paper,ref20,ref600")
    ap.add_argument("--order", type=int, default=None, help="override every design's order")
    ap.add_argument("--no-paper", action="store_true")
    ap.add_argument(
        "--identified",
        default=None,
        help="comma-separated: paper, member names or LABEL=PATH (identified model and W_m)",
    )
    ap.add_argument("--cache", type=Path, default=None, help="identification cache directory")
    ap.add_argument("--settings", choices=("bench", "plain"), default="bench")
    a = ap.parse_args()
    designs = [x for x in a.designs.split(",") if x]
    if a.identified:
        for spec in [x for x in a.identified.split(",") if x]:
            label, model, W_m = identified(spec, a.cache)
            run(model, f"{label} (identified W_m)", designs, a.order, W_m, a.settings)
        table()
        return
    if not a.no_paper:
        run(pms.PMSModel.paper(), "paper model", designs, a.order)
    named = pms.benches.named()
    for m in [x for x in a.members.split(",") if x]:
        run(named[m].stage, m, designs, a.order)
    table()


if __name__ == "__main__":
    main()
