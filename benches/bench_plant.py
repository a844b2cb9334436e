"""Speed of the plant simulator (PMSModel.simulate: clamp → Γ → exact ZOH of G, in Rust)
against scipy.signal.dlsim of the linear part alone, as a ratio.

    python benches/bench_plant.py [--seconds 10] [--fs 20000] [--repeats 5]

Target (issue 3): the default plant simulates a 10 s, 20 kHz run in well under a second.
Also printed: the one-off cost of the ZOH discretisation and of the feed-forward design.
"""

from __future__ import annotations

import argparse
import os
import time

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import numpy as np
import scipy.signal
from pms import PMSModel, feedforward_filters


def best(fn, repeats):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--fs", type=float, default=20e3)
    ap.add_argument("--repeats", type=int, default=5)
    a = ap.parse_args()

    t0 = time.perf_counter()
    m = PMSModel.paper()
    t_model = time.perf_counter() - t0
    t0 = time.perf_counter()
    m.zoh_matrices(a.fs)
    t_zoh = time.perf_counter() - t0

    n = int(a.seconds * a.fs)
    t = np.arange(n) / a.fs
    u = 50 + 45 * np.sin(2 * np.pi * 3 * t) + 15 * np.sin(2 * np.pi * 47 * t)
    u += 5 * np.sin(2 * np.pi * 613 * t)

    t_sim = best(lambda: m.simulate(u, a.fs), a.repeats)
    t_noise = best(lambda: m.simulate(u, a.fs, noise=True, seed=1), a.repeats)
    Ad, Bd, Cd, Dd = (np.array(x) for x in m.zoh_matrices(a.fs))
    v = m.hysteresis.copy().apply(u)
    t_dlsim = best(
        lambda: scipy.signal.dlsim((Ad, Bd, Cd, Dd, 1 / a.fs), v), max(1, a.repeats // 2)
    )
    t0 = time.perf_counter()
    feedforward_filters(m, a.fs, prefilter_hz=2400.0)
    t_ff = time.perf_counter() - t0

    print(f"plant: paper() default, {a.seconds:g} s at {a.fs / 1e3:g} kHz = {n} samples")
    print(f"  PMSModel.paper()                 {t_model * 1e3:8.2f} ms (once)")
    print(f"  ZOH of G (expm, f64)             {t_zoh * 1e3:8.2f} ms (once per fs, cached)")
    print(
        f"  simulate (Γ + G in Rust)         {t_sim * 1e3:8.2f} ms  = {t_sim / n * 1e9:6.1f} ns/sample"
    )
    print(f"  simulate, noise=True             {t_noise * 1e3:8.2f} ms")
    print(
        f"  scipy dlsim of G alone           {t_dlsim * 1e3:8.2f} ms  = {t_dlsim / n * 1e9:6.1f} ns/sample"
    )
    print(f"  ratio dlsim(G) / simulate(Γ+G)   {t_dlsim / t_sim:8.1f} x")
    print(f"  real-time factor                 {a.seconds / t_sim:8.1f} x faster than real time")
    print(f"  feedforward_filters design       {t_ff * 1e3:8.2f} ms")


if __name__ == "__main__":
    main()
