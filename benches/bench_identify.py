"""Identification on the bench family: named members and held-out seeds, two noise seeds each.

    PYTHONPATH=python python benches/bench_identify.py [--seeds 100 101 ...] [--names ...]
        [--noise 1 2] [--quick]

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
* W_m: "ok" if |W_m| ≥ the true relative error at every frequency to 2 kHz and ≤ 3× it
  where that exceeds 1 %; else what fails (max under-bound ratio u, max looseness l, 0 where
  the error stays under 1 %); "W/e" the median of |W_m| over the true error, 10 Hz - 2 kHz;
* compute time of the fit (s), and the row's wall time (the bench's simulation included).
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
    out["time"] = ident.compute_time
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="*", default=[100, 101])
    ap.add_argument("--names", nargs="*", default=list(benches.NAMES))
    ap.add_argument("--noise", type=int, nargs="*", default=[1, 2])
    ap.add_argument("--quick", action="store_true", help="two named members, noise seed 1")
    a = ap.parse_args(argv)
    if a.quick:
        a.names, a.seeds, a.noise = ["narrow_density", "delay_2_mode"], [], [1]
    members = [(nm, benches.named()[nm]) for nm in a.names]
    members += [(f"seed {s}", benches.draw(s)) for s in a.seeds]
    hdr = (
        f"{'member':22s} {'noise':>5s} {'delay':>7s} {'modes t/f: err %':>22s} {'G %':>6s} "
        f"{'>50Hz %':>8s} {'NRMSE %':>8s} {'W_m':>22s} {'W/e':>5s} {'fit s':>7s} {'wall s':>6s}"
    )
    print(hdr)
    print("-" * len(hdr))
    fails = 0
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
            nt, nf, me = r["modes"]
            ms = f"{nt}/{nf}: " + (",".join(f"{v:+.2f}" for v in me) if me else "-")
            ok, under, loose = r["wm"]
            ws = ("ok" if ok else "FAIL") + f" u{under:.2f} l{loose:.1f}"
            print(
                f"{nm:22s} {ns:5d} {r['delay']:+7.3f} {ms:>22s} {r['G']:6.2f} "
                f"{r['high']:8.2f} {r['nrmse']:8.3f} {ws:>22s} {r['wm_median']:5.1f} {r['time']:7.1f} "
                f"{time.perf_counter() - t0:6.1f}",
                flush=True,
            )
    return 1 if fails else 0


if __name__ == "__main__":
    sys.exit(main())
