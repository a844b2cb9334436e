"""Identification on the bench family: named members and held-out seeds, two noise seeds each.

    PYTHONPATH=python python benches/bench_identify.py [--seeds 100 101 ...] [--names ...]
        [--noise-seeds 1 2] [--quick]

``--quick``: narrow_density and delay_2_mode with noise seed 1 only. BLAS runs on one thread
(``OPENBLAS_NUM_THREADS=1`` unless set): the compute times are those of one core, not of a
thread pool fighting other jobs for a shared machine's cores.

Each row plays ``pms.identify.identification_plan`` on a member (its output disturbance and
LVDT noise included), identifies, and scores the model against the member's *true* stage:

* delay error in samples at 20 kHz; extra-mode frequency error (% of the true mode, nearest
  match; "miss" if a mode is not found, "+k" for spurious ones);
* G error: max |Ĝ/G − 1| over 0.01 Hz-1 kHz, both with their delays (e^{−s·delay} exact);
* a held-out operating-kind signal (``signals.operating``, seed 7: 1-1500 Hz multisine of
  8 V peak on a 2 Hz triangle of ±40 V) played on the true stage and on the model, noise- and
  disturbance-free, from rest: the error's part above 50 Hz over y's RMS there, and the whole
  signal's NRMSE over its span (steady periods);
* W_m: "ok" if |W_m| ≥ the true relative error at every frequency 1 Hz - 2 kHz and ≤ 3× it
  where that exceeds 1 %; else what fails (max under-bound ratio u, max looseness l, 0 where
  the error stays under 1 %); "W/e" the median of |W_m| over the true error, 10 Hz - 2 kHz;
* the low band, 0.001-10 Hz (the creep's): "lo" the max of the true error over |W_m| below
  the lowest held-out line W_m was built on (1 Hz: there W_m is held at its value at that
  line, not measured) and from there to 10 Hz (measured),
  with the true error's max in the band (%); not a target of issue 12, reported for the
  robust synthesis, which reads W_m there;
* compute time of the fit (s), and the row's wall time (the bench's simulation included);
* "ok": every target of issue 12 met on the row (delay within ±0.25 sample; every true
  mode found within 1 % and none spurious; G within 3 %; > 50 Hz within 2 %; NRMSE ≤ 0.2 %;
  W_m ok; compute ≤ 300 s). The exit status is 1 if any row raised or missed a target.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy loads its BLAS

import argparse
import sys
import time

import numpy as np
from pms import benches
from pms.identify import identify, signals
from pms.identify.model import band_errors, nrmse

FS = 20000.0


def _resp(model, f):
    G = model.G()
    s = 2j * np.pi * f
    return np.array([complex(G(v)) for v in s]) * np.exp(-s * model.delay)


def score(bench, ident) -> dict:
    st, m = bench.stage, ident.model
    out = {"delay": (m.delay - st.delay) * FS}
    tm = [w for w, _ in st.extra_modes]
    im = [w for w, _ in m.extra_modes]
    errs = []
    for w in tm:
        if im:
            j = int(np.argmin([abs(v / w - 1) for v in im]))
            errs.append(100 * (im[j] / w - 1))
    out["modes"] = (len(tm), len(im), errs)
    f = np.geomspace(0.01, 1000.0, 400)
    out["G"] = 100 * float(np.max(np.abs(_resp(m, f) / _resp(st, f) - 1)))
    e = signals.operating(FS, u_min=st.u_min, u_max=st.u_max, periods=3, seed=7)
    yt = st.simulate(e.u, FS)
    ym = m.simulate(e.u, FS)
    seg = e.fit
    b = band_errors(ym[seg], yt[seg], FS)
    out["high"] = 100 * b.high
    out["nrmse"] = 100 * nrmse(ym[seg], yt[seg])
    f2 = np.geomspace(1.0, 2000.0, 300)
    true_err = np.abs(_resp(m, f2) / _resp(st, f2) - 1)
    wm = ident.W_m_at(f2)
    under = float(np.max(true_err / wm))
    big = true_err > 0.01
    loose = float(np.max(wm[big] / true_err[big])) if big.any() else 0.0
    out["wm"] = (under <= 1.0 and loose <= 3.0, under, loose)
    # how far above the error W_m sits where the error is small too (10 Hz - 2 kHz)
    mid = f2 >= 10.0
    out["wm_median"] = float(np.median(wm[mid] / true_err[mid]))
    # the low band: extrapolated below W_m's lowest line, measured from there to 10 Hz
    f_lo = max(1.0, float(np.min(ident.error_lines[0])))
    f3 = np.geomspace(1e-3, 10.0, 200)
    e3 = np.abs(_resp(m, f3) / _resp(st, f3) - 1)
    r3 = e3 / ident.W_m_at(f3)
    ext = f3 < f_lo
    out["low"] = (
        float(np.max(r3[ext])) if ext.any() else 0.0,
        float(np.max(r3[~ext])),
        100 * float(np.max(e3)),
        f_lo,
    )
    out["time"] = ident.compute_time
    out["ok"] = targets_met(out)
    return out


def targets_met(r: dict) -> bool:
    """Every target of issue 12 on one scored row (see the module docs)."""
    nt, nf, errs = r["modes"]
    modes = nf == nt and len(errs) == nt and all(abs(v) <= 1.0 for v in errs)
    return bool(
        abs(r["delay"]) <= 0.25
        and modes
        and r["G"] <= 3.0
        and r["high"] <= 2.0
        and r["nrmse"] <= 0.2
        and r["wm"][0]
        and r["time"] <= 300.0
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="*", default=[100, 101])
    ap.add_argument("--names", nargs="*", default=list(benches.NAMES))
    ap.add_argument("--noise-seeds", "--noise", dest="noise", type=int, nargs="*", default=[1, 2])
    ap.add_argument("--quick", action="store_true", help="two named members, noise seed 1")
    a = ap.parse_args(argv)
    if a.quick:
        a.names, a.seeds, a.noise = ["narrow_density", "delay_2_mode"], [], [1]
    members = [(nm, benches.named()[nm]) for nm in a.names]
    members += [(f"seed {s}", benches.draw(s)) for s in a.seeds]
    hdr = (
        f"{'member':22s} {'noise':>5s} {'delay':>7s} {'modes t/f: err %':>22s} {'G %':>6s} "
        f"{'>50Hz %':>8s} {'NRMSE %':>8s} {'W_m':>22s} {'W/e':>5s} "
        f"{'lo: ext/meas, err %':>21s} {'fit s':>7s} {'wall s':>6s} ok"
    )
    print(hdr)
    print("-" * len(hdr))
    fails = missed = rows = 0
    t_bench = time.perf_counter()
    for nm, b in members:
        for ns in a.noise:
            t0 = time.perf_counter()
            try:
                ident = identify(
                    lambda u, b=b, ns=ns: b.simulate(u, FS, seed=ns),
                    FS,
                    u_min=b.u_min,
                    u_max=b.u_max,
                )
            except Exception as exc:  # noqa: BLE001 - a failure on a member is a bug: report it
                fails += 1
                print(f"{nm:22s} {ns:5d} FAILED {type(exc).__name__}: {exc}")
                continue
            r = score(b, ident)
            rows += 1
            missed += not r["ok"]
            nt, nf, me = r["modes"]
            ms = f"{nt}/{nf}: " + (",".join(f"{v:+.2f}" for v in me) if me else "-")
            ok, under, loose = r["wm"]
            ws = ("ok" if ok else "FAIL") + f" u{under:.2f} l{loose:.1f}"
            print(
                f"{nm:22s} {ns:5d} {r['delay']:+7.3f} {ms:>22s} {r['G']:6.2f} "
                f"{r['high']:8.2f} {r['nrmse']:8.3f} {ws:>22s} {r['wm_median']:5.1f} "
                f"{r['low'][0]:6.2f}/{r['low'][1]:5.2f} {r['low'][2]:7.3f} "
                f"{r['time']:7.1f} {time.perf_counter() - t0:6.1f} "
                + ("ok" if r["ok"] else "MISS"),
                flush=True,
            )
    print(
        f"{rows - missed}/{rows + fails} rows meet every target, {fails} raised; "
        f"bench time per fit {ident_plan_time(members):.0f} s; "
        f"wall {time.perf_counter() - t_bench:.0f} s"
    )
    return 1 if fails or missed else 0


def ident_plan_time(members) -> float:
    """Bench time of the identification plan (s), the longest over the members' ranges."""
    from pms.identify import identification_plan

    return max(
        (identification_plan(FS, u_min=b.u_min, u_max=b.u_max).duration for _, b in members),
        default=0.0,
    )


if __name__ == "__main__":
    sys.exit(main())
