"""Speed of the Preisach operator Γ and its inverse (Rust, pms.Preisach) against a naive numpy
relay grid and a pure-Python staircase, in ns/step, side by side, as ratios.

    python benches/bench_preisach.py [--samples 1000000] [--repeats 5]

The Rust side runs ``apply()`` on ~1e6-sample arrays; the references get fewer steps. The
input is a quasi-static drive with many nested reversals (sum of three sines and a small
random walk) that keeps within [u_min, u_max]; the inverse is asked for the outputs that input
produced (so every target is reachable). Ratios compare the same (step) model; the Rust linear
mode is shown too. Targets (issue 2): forward <= 30 ns/step, inverse <= 200 ns/step, flat in N,
and >= 300x the numpy relay grid at N = 100.
"""

from __future__ import annotations

import argparse
import os
import time

# Single-threaded BLAS: on a shared 2-core machine OpenBLAS threads in the reference's
# dot product oversubscribe the cores and make it look 100x slower than it is.
for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import numpy as np
from pms import Preisach

U_MIN, U_MAX = -20.0, 120.0


def drive(m: int, seed: int = 0) -> np.ndarray:
    t = np.arange(m) / 20_000.0
    rng = np.random.default_rng(seed)
    walk = np.cumsum(rng.normal(0.0, 0.05, m))
    walk -= np.linspace(walk[0], walk[-1], m)
    u = (
        50
        + 45 * np.sin(2 * np.pi * 3 * t)
        + 15 * np.sin(2 * np.pi * 47 * t)
        + 5 * np.sin(2 * np.pi * 613 * t)
    )
    return np.clip(u + walk, U_MIN, U_MAX)


class NumpyRelayGrid:
    """Every relay stepped every sample (O(N^2) per step)."""

    def __init__(self, w: np.ndarray):
        n = w.shape[0]
        h = (U_MAX - U_MIN) / n
        i, j = np.tril_indices(n)
        self.alpha = U_MIN + (i + 1) * h
        self.beta = U_MIN + j * h
        self.w = w[i, j]
        self.state = np.zeros(i.size, dtype=bool)

    def _step(self, state, x):
        state[x >= self.alpha] = True
        state[x <= self.beta] = False
        return float(self.w @ state)

    def apply(self, u):
        return np.array([self._step(self.state, x) for x in u])

    def inverse(self, y, iters=40):
        """Bisection on the input, each trial stepping a copy of the whole relay grid."""
        out = np.empty(len(y))
        for k, target in enumerate(y):
            lo, hi = U_MIN, U_MAX
            for _ in range(iters):
                mid = 0.5 * (lo + hi)
                if self._step(self.state.copy(), mid) < target:
                    lo = mid
                else:
                    hi = mid
            self._step(self.state, hi)
            out[k] = hi
        return out


class PyStaircase:
    """The same algorithm as the Rust core (step mode) in pure Python: Everett table and a
    stack of dominant extrema with the output stored at each."""

    def __init__(self, w: np.ndarray):
        n = w.shape[0]
        self.n = n
        self.h = (U_MAX - U_MIN) / n
        suffix = np.cumsum(w[:, ::-1], axis=1)[:, ::-1]  # sum_{j>=q} w[p, j]
        c = np.zeros((n + 1, n + 1))
        c[1:, :n] = np.cumsum(suffix, axis=0)
        self.c = c.tolist()
        self.total = c[n][0]
        self.stack = [(0.0, 0.0)]  # (x, relay sum); even index = min
        self.x, self.z = 0.0, 0.0

    def _e(self, a, b):
        p = min(self.n, max(0, int(np.floor(a))))
        q = min(self.n, max(0, int(np.ceil(b))))
        return self.c[p][q]

    def step(self, u):
        x = (u - U_MIN) / self.h
        if abs(x - round(x)) <= 1e-9:
            x = float(round(x))
        s = self.stack
        if x <= 0:
            self.stack, self.x, self.z = [(0.0, 0.0)], 0.0, 0.0
            return 0.0
        if x >= self.n:
            self.stack = [(0.0, 0.0), (float(self.n), self.total)]
            self.x, self.z = float(self.n), self.total
            return self.total
        if x == self.x:
            return self.z
        rising = bool(x > self.x)
        if (len(s) % 2 == 1) != rising:
            s.append((float(np.ceil(self.x) if rising else np.floor(self.x)), self.z))
        k = len(s) - 1
        if rising:
            while k >= 2 and x >= s[k - 1][0]:
                del s[-2:]
                k -= 2
            z = s[k][1] + self._e(x, s[k][0])
        else:
            while k >= 3 and x <= s[k - 1][0]:
                del s[-2:]
                k -= 2
            z = s[k][1] - self._e(s[k][0], x)
        self.x, self.z = x, z
        return z

    def apply(self, u):
        return [self.step(x) for x in u]

    def inverse(self, y):
        """Smallest (rise) / largest (fall) grid edge reaching each target, by a walk down the
        staircase and a binary search over the edges of the branch."""
        out = []
        for z in y:
            s, x0, z0 = self.stack, self.x, self.z
            k = len(s) - 1
            if z == z0:
                x = x0
            elif z > z0:
                base, lim = (s[k], k - 1) if len(s) % 2 == 1 else ((np.ceil(x0), z0), k)
                lo = x0
                while True:
                    hx, hy = s[lim] if lim >= 1 else (float(self.n), self.total)
                    if z <= hy or lim < 1:
                        break
                    base, lo, lim = s[lim - 1], hx, lim - 2
                a, b = int(np.ceil(lo)), int(hx)
                q = int(np.ceil(base[0]))
                while a < b:
                    mid = (a + b) // 2
                    if base[1] + self.c[mid][q] >= z:
                        b = mid
                    else:
                        a = mid + 1
                x = float(a)
            else:
                base, lim = ((np.floor(x0), z0), k) if len(s) % 2 == 1 else (s[k], k - 1)
                hi = x0
                while True:
                    lx, ly = s[lim]
                    if z >= ly or lim == 0:
                        break
                    base, hi, lim = s[lim - 1], lx, lim - 2
                a, b = int(np.ceil(lx)), int(np.floor(hi))
                p = int(np.floor(base[0]))
                while a < b:
                    mid = (a + b + 1) // 2
                    if base[1] - self.c[p][mid] <= z:
                        a = mid
                    else:
                        b = mid - 1
                x = float(a)
            u = U_MIN + x * self.h
            self.step(u)
            out.append(u)
        return out


def timed(fn, steps, repeats):
    """Median and (min, max) ns/step over repeats."""
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append((time.perf_counter() - t0) / steps * 1e9)
    ts = np.array(ts)
    return float(np.median(ts)), float(ts.min()), float(ts.max())


def fmt(t):
    med, lo, hi = t
    return f"{med:10.1f} [{lo:.1f}-{hi:.1f}]"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=1_000_000)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    m = args.samples
    u = drive(m)
    print(f"Preisach ns/step, median [min-max] over {args.repeats} repeats; Rust on {m} samples")
    hdr = (
        f"{'N':>5} {'op':>4} | {'rust linear':>24} {'rust step':>24} | "
        f"{'numpy grid':>12} {'py stair':>12} | {'x grid':>9} {'x py':>7}"
    )
    print(hdr)
    print("-" * len(hdr))
    for n in (50, 100, 200, 1000):
        res = {}
        for mode in ("linear", "step"):
            H = Preisach.gaussian(n, U_MIN, U_MAX, output_span=80.0, width=15.0, interpolation=mode)
            y = H.copy().apply(u)
            fwd = timed(lambda H=H: (H.reset(), H.apply(u)), m, args.repeats)
            Hi = H.inverse()
            inv = timed(lambda Hi=Hi, y=y: (Hi.reset(), Hi.apply(y)), m, args.repeats)
            res[mode] = (fwd, inv, y)
        w = Preisach.gaussian(n, U_MIN, U_MAX, output_span=80.0, width=15.0).weights
        m_grid = max(200, 400_000 // (n * n) * 10)
        m_py = 20_000
        ref_u, ref_y_py = u[:m_grid], u[:m_py]
        g = NumpyRelayGrid(w)
        g_fwd = timed(lambda g=g, r=ref_u: g.apply(r), m_grid, 1)
        # Cross-check the step model against the grid and the Python staircase on the same input.
        g2 = NumpyRelayGrid(w)
        assert np.allclose(g2.apply(ref_u), res["step"][2][:m_grid], atol=1e-9)
        p = PyStaircase(w)
        p_fwd = timed(lambda p=p, r=ref_y_py: p.apply(r), m_py, 1)
        p2 = PyStaircase(w)
        assert np.allclose(p2.apply(ref_y_py), res["step"][2][:m_py], atol=1e-9)
        y_step = res["step"][2]
        m_ginv = max(20, m_grid // 40)
        g3 = NumpyRelayGrid(w)
        g_inv = timed(lambda g=g3, r=y_step[:m_ginv]: g.inverse(r), m_ginv, 1)
        p3 = PyStaircase(w)
        p_inv = timed(lambda p=p3, r=y_step[:m_py]: p.inverse(r), m_py, 1)
        hs = Preisach(w, U_MIN, U_MAX, interpolation="step").inverse()
        assert np.allclose(PyStaircase(w).inverse(y_step[:m_py]), hs.apply(y_step[:m_py]))
        for op, gt, pt, idx in (("fwd", g_fwd, p_fwd, 0), ("inv", g_inv, p_inv, 1)):
            rl, rs = res["linear"][idx], res["step"][idx]
            print(
                f"{n:>5} {op:>4} | {fmt(rl):>24} {fmt(rs):>24} | {gt[0]:12.0f} {pt[0]:12.0f} |"
                f" {gt[0] / rs[0]:8.0f}x {pt[0] / rs[0]:6.0f}x"
            )
    print("ratios: reference ns/step / Rust step-mode ns/step (same model, same input)")


if __name__ == "__main__":
    main()
