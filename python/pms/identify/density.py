"""A low-dimensional Preisach density on a fine uniform grid: fine near the diagonal, coarse away.

The stages of the bench family (and real ones) have a density with structure narrower than a
volt near the diagonal α = β (the small minor loops, i.e. the local slope seen by the fast part
of an operating signal) and a broad, smooth remainder. A uniform grid fine enough for the first
has thousands of cells (n(n+1)/2 = 20 100 at n = 200), too many for a regression on a few
minutes of data; a coarse one (48 cells of 2.9 V) smears the near-diagonal peak over a cell and
gets the small-signal slope wrong, which the linear fit then absorbs.

Here the density is a tensor product of hat functions in the relay width w = α − β (knots at
0, 1, 2, 3, 4, 6, 8, … cells: geometric, fine at the diagonal) and in the relay centre
m = (α + β)/2 (hats ``spacing`` cells apart), plus a separate set for the diagonal cells (the
reversible part, relays narrower than one cell). Each basis function k is a non-negative
(n, n) table of cell weights P_k (density at the cell's centroid × the cell's area), so for
coefficients θ ≥ 0 the weights w = Σ θ_k P_k are ≥ 0 and Γ(u) = offset + Σ θ_k Γ_k(u) with Γ_k
the fresh operator of P_k: the regression matrix has K ≈ 300 columns however fine the grid, and
each column is one pass of the Rust operator over the (decimated) input.

θ_k is the density (µm/V²) at basis function k's knot, so the smoothness penalty takes plain
differences of θ between neighbouring knots (in width: per knot, i.e. per octave far from the
diagonal; along the diagonal: per ``spacing`` cells).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import pms

__all__ = ["DensityBasis", "width_knots"]


def width_knots(n: int) -> np.ndarray:
    """Knots in relay width (cells) 1, 2, 3, 4, 6, 8, 11, 16, … (ratio ≈ √2), ending at n − 1."""
    k = [1.0, 2.0, 3.0]
    while k[-1] < n - 1:
        k.append(float(np.round(k[-1] * np.sqrt(2.0))))
    k = [v for v in k if v < n - 1] + [float(n - 1)]
    return np.unique(np.asarray(k))


def _hats(x: np.ndarray, knots: np.ndarray) -> np.ndarray:
    """Piecewise-linear hat functions at ``knots`` evaluated at x: (x.size, knots.size), rows
    summing to 1 inside [knots[0], knots[-1]] (constant beyond the ends)."""
    x = np.clip(x, knots[0], knots[-1])
    H = np.zeros((x.size, knots.size))
    if knots.size == 1:
        H[:, 0] = 1.0
        return H
    i = np.clip(np.searchsorted(knots, x, side="right") - 1, 0, knots.size - 2)
    t = (x - knots[i]) / (knots[i + 1] - knots[i])
    r = np.arange(x.size)
    H[r, i] = 1.0 - t
    H[r, i + 1] += t
    return H


@dataclass(frozen=True)
class DensityBasis:
    """The basis on an ``n``-cell grid over [u_min, u_max] (see the module docstring).

    ``tables``: (K, n(n+1)/2) cell weights of each basis function in ``np.tril_indices(n)``
    order; ``kind`` 0 for the diagonal set, 1 for the off-diagonal tensor set; ``iw``/``im``
    the width and centre knot index of each function (for the penalty)."""

    n: int
    u_min: float
    u_max: float
    spacing: float
    tables: np.ndarray
    kind: np.ndarray
    iw: np.ndarray
    im: np.ndarray

    @classmethod
    def make(cls, n: int, u_min: float, u_max: float, spacing: float = 8.0) -> DensityBasis:
        n = int(n)
        if n < 8:
            raise ValueError(f"density basis: n must be at least 8 cells, got {n}")
        h = (u_max - u_min) / n
        i, j = np.tril_indices(n)
        d = (i - j).astype(float)
        m = 0.5 * (i + j) + 0.5  # centre in cells from u_min (centroid along the diagonal)
        area = np.where(d == 0, 0.5, 1.0) * h * h
        nm = max(2, int(np.ceil(n / spacing)) + 1)
        mk = np.linspace(0.0, float(n), nm)
        wk = width_knots(n)
        tables, kind, iw, im = [], [], [], []
        # diagonal cells: a 1-D set of hats along the diagonal
        diag = d == 0
        Hm = _hats(m[diag], mk)
        for b in range(nm):
            t = np.zeros(d.size)
            t[diag] = Hm[:, b] * area[diag]
            if t.any():
                tables.append(t)
                kind.append(0)
                iw.append(-1)
                im.append(b)
        # off-diagonal: width hats × centre hats
        off = ~diag
        Hw = _hats(d[off], wk)
        Hm = _hats(m[off], mk)
        for a in range(wk.size):
            for b in range(nm):
                v = Hw[:, a] * Hm[:, b]
                if not np.any(v > 1e-12):
                    continue
                t = np.zeros(d.size)
                t[off] = v * area[off]
                tables.append(t)
                kind.append(1)
                iw.append(a)
                im.append(b)
        return cls(
            n,
            float(u_min),
            float(u_max),
            float(spacing),
            np.array(tables),
            np.array(kind),
            np.array(iw),
            np.array(im),
        )

    @property
    def size(self) -> int:
        return int(self.tables.shape[0])

    def weights(self, theta: np.ndarray) -> np.ndarray:
        """The (n, n) cell weights of coefficients θ (≥ 0)."""
        w = np.zeros((self.n, self.n))
        w[np.tril_indices(self.n)] = np.asarray(theta, float) @ self.tables
        return w

    def operator(self, theta: np.ndarray, offset: float = 0.0) -> pms.Preisach:
        return pms.Preisach(
            self.weights(theta), self.u_min, self.u_max, offset=offset, interpolation="linear"
        )

    def columns(self, u: np.ndarray) -> np.ndarray:
        """Γ_k(u) of every basis function from a fresh operator: (len(u), K), so that
        ``operator(θ, c).apply(u) == c + columns(u) @ θ`` for a fresh operator."""
        u = np.ascontiguousarray(u, float)
        out = np.empty((u.size, self.size))
        w = np.zeros((self.n, self.n))
        ii = np.tril_indices(self.n)
        for k in range(self.size):
            w[ii] = self.tables[k]
            out[:, k] = pms.Preisach(w, self.u_min, self.u_max).apply(u)
        return out

    def penalty(self) -> np.ndarray:
        """Differences of θ between neighbouring knots: along the width (diagonal → first
        width knot included) and along the diagonal. Rows × K."""
        idx = {
            (int(a), int(b), int(c)): k
            for k, (a, b, c) in enumerate(zip(self.kind, self.iw, self.im))
        }
        rows = []
        for (kd, a, b), k in idx.items():
            nbs = [(kd, a, b + 1)]
            if kd == 0:
                nbs.append((1, 0, b))
            else:
                nbs.append((1, a + 1, b))
            for nb in nbs:
                if nb in idx:
                    r = np.zeros(self.size)
                    r[k], r[idx[nb]] = 1.0, -1.0
                    rows.append(r)
        return np.array(rows)
