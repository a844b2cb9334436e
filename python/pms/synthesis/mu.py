"""Structured singular value: the D-scaling upper bound for full complex blocks.

Block convention (the same as MATLAB's ``mussv``): ``blocks[i] = (rows, cols)`` is the shape of the
uncertainty block Δ_i. The loop is closed as w = Δ z with z = M w, so M has Σ cols rows (the z
channels, grouped block by block) and Σ rows columns (the w channels).

For full complex blocks the upper bound

    µ(M) ≤ inf_{d > 0} σ̄(D_l M D_r⁻¹),   D_l = diag(d_i I_cols_i),  D_r = diag(d_i I_rows_i)

is what SLICOT's AB13MD computes (with no real blocks its G-scaling is absent), and it is exact
for up to three full blocks. log σ̄(D_l M D_r⁻¹) is convex in x = log d (Sezginer & Overton 1990),
so any local minimum is the global one:

* two blocks: one free scale; a golden-section search on the exact σ̄, vectorised over all
  frequencies at once (the piezo and most textbook robust-performance problems);
* more blocks: the Frobenius (Osborne) minimiser as a start, then quasi-Newton on the log of
  Schatten-t norms of increasing t (smooth, converging to σ̄), then on σ̄ itself; the best exact
  σ̄ found is returned. The gradient of log σ̄ with respect to x_k is ‖u_k‖² − ‖v_k‖² (u, v the
  top singular vectors split by block), so each evaluation is one SVD.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import minimize

__all__ = ["check_blocks", "mu_upper_bound"]

_XMAX = 30.0  # |log d| bound: beyond e^30 a block is decoupled and its scale is irrelevant
_GOLDEN = (np.sqrt(5.0) - 1.0) / 2.0


def check_blocks(blocks, p: int | None = None, q: int | None = None) -> list[tuple[int, int]]:
    """Validate a block structure; return it as a list of (rows, cols) int pairs.

    If p and q are given, check that it fits a p × q matrix M (Σ cols = p, Σ rows = q).
    """
    try:
        out = [(int(r), int(c)) for r, c in blocks]
        ok = all(float(r) == int(r) and float(c) == int(c) for r, c in blocks)
    except (TypeError, ValueError):
        raise ValueError(f"blocks must be a list of (rows, cols) integer pairs, got {blocks!r}")
    if not out:
        raise ValueError("blocks is empty: give at least one (rows, cols) uncertainty block")
    if not ok or any(r < 1 or c < 1 for r, c in out):
        raise ValueError(f"block sizes must be positive integers, got {blocks!r}")
    if p is not None and q is not None:
        sc = sum(c for _, c in out)
        sr = sum(r for r, _ in out)
        if (sc, sr) != (p, q):
            raise ValueError(
                f"blocks {out} do not fit M: they need M of shape (…, {sc}, {sr}) "
                f"(Σ cols × Σ rows), M is (…, {p}, {q})"
            )
    return out


def _index_maps(blocks):
    """For each row of M (z channel) and column (w channel), the block it belongs to."""
    row_blk = np.concatenate([np.full(c, i) for i, (_, c) in enumerate(blocks)])
    col_blk = np.concatenate([np.full(r, i) for i, (r, _) in enumerate(blocks)])
    return row_blk, col_blk


def _scaled(M, x, row_blk, col_blk):
    """D_l M D_r⁻¹ for log-scales x (…, nb); works batched over the leading axis."""
    return M * np.exp(x[..., row_blk])[..., :, None] * np.exp(-x[..., col_blk])[..., None, :]


def mu_upper_bound(M, blocks, d0=None) -> tuple[np.ndarray, np.ndarray]:
    """D-scaling upper bound of the structured singular value, frequency by frequency.

    Parameters
    ----------
    M : array (nω, p, q), complex
        The matrix (e.g. a closed-loop frequency response) at each of nω frequencies.
    blocks : list of (rows, cols)
        Full complex uncertainty blocks Δ_i of shape rows × cols (non-square allowed); they must
        satisfy Σ cols = p and Σ rows = q.
    d0 : array (nω, nb), optional
        Starting scales (e.g. the previous D-K iterate's optimal ones) for three or more blocks;
        used at a frequency when they beat the usual starts there. The result does not depend on
        it beyond the optimiser's tolerance (the problem is convex in log d).

    Returns
    -------
    mu : array (nω,)
        The upper bound min_d σ̄(D_l M D_r⁻¹) at each frequency.
    d : array (nω, nb)
        The optimal scales d_i > 0, normalised so that the last block's scale is 1. The scaled
        matrix is D_l M D_r⁻¹ with D_l = diag(d_i I_cols_i), D_r = diag(d_i I_rows_i).
    """
    M = np.asarray(M)
    if M.ndim != 3:
        raise ValueError(f"M must have shape (n_freq, p, q), got an array of shape {M.shape}")
    nw, p, q = M.shape
    if nw == 0:
        raise ValueError("M holds no frequencies (its first axis is empty)")
    if p == 0 or q == 0:
        raise ValueError(f"M must have p, q ≥ 1, got shape {M.shape}")
    M = M.astype(complex)
    if not np.all(np.isfinite(M)):
        raise ValueError("M contains non-finite entries (NaN or inf)")
    blocks = check_blocks(blocks, p, q)
    nb = len(blocks)
    if nb == 1:
        mu = np.linalg.norm(M, ord=2, axis=(1, 2))
        return mu, np.ones((nw, 1))
    row_blk, col_blk = _index_maps(blocks)
    if nb == 2:
        x = _golden_two_blocks(M, row_blk, col_blk)
    else:
        # neighbouring frequencies have nearby optimal scales: warm-start from the previous one
        x = np.zeros((nw, nb))
        prev = None
        x0 = None
        if d0 is not None:
            d0 = np.asarray(d0, dtype=float)
            if d0.shape != (nw, nb) or not np.all(np.isfinite(d0)) or np.any(d0 <= 0):
                raise ValueError(f"d0 must hold positive finite scales of shape {(nw, nb)}")
            x0 = np.log(d0)
        for k in range(nw):
            warm = prev if x0 is None else x0[k]
            x[k] = prev = _minimise_general(M[k], row_blk, col_blk, nb, warm)
    x = np.clip(x - x[:, -1:], -_XMAX, _XMAX)
    mu = np.linalg.norm(_scaled(M, x, row_blk, col_blk), ord=2, axis=(1, 2))
    return mu, np.exp(x)


def _frobenius_start(M, row_blk, col_blk, nb):
    """Osborne-type start: minimise ‖D_l M D_r⁻¹‖_F² = Σ_ij a_ij e^{2(x_i − x_j)} (convex)."""
    A = np.zeros((nb, nb))
    np.add.at(A, (row_blk[:, None], col_blk[None, :]), np.abs(M) ** 2)
    np.fill_diagonal(A, 0.0)
    x = np.zeros(nb)
    # Osborne's balancing sweeps: x_i ← x_i + ¼ log(col sum / row sum) (exact per coordinate)
    for _ in range(50):
        step = 0.0
        for i in range(nb):
            e = np.exp(2 * (x - x[i]))
            out_i = A[i, :] @ (1.0 / e)  # terms a_ij e^{2(x_i - x_j)}
            in_i = A[:, i] @ e  # terms a_ji e^{2(x_j - x_i)}
            if out_i > 0 and in_i > 0:
                dx = 0.25 * np.log(in_i / out_i)
                x[i] += dx
                step = max(step, abs(dx))
        if step < 1e-6:
            break
    return np.clip(x - x[-1], -_XMAX, _XMAX)


def _minimise_general(Mk, row_blk, col_blk, nb, warm=None):
    """Minimise log σ̄(D_l M D_r⁻¹) over x[:-1] (x[-1] = 0) for one frequency.

    Starts from the Frobenius minimiser, or from ``warm`` (a neighbouring frequency's optimum)
    when that is better; the warm start skips the coarsest smoothing stage.
    """
    if not np.any(Mk):
        return np.zeros(nb)
    scale = np.linalg.norm(Mk, 2)
    Mk = Mk / scale  # keep logs near 0
    ohe_r = np.eye(nb)[row_blk]  # (p, nb): block membership of each row
    ohe_c = np.eye(nb)[col_blk]

    def schatten(xf, t):
        # clipped: a BFGS line search can probe log-scales far beyond ±_XMAX, where e^x
        # overflows and the SVD does not converge (identified two_modes_disturbed, 20 Hz
        # design, structure polish: LinAlgError); beyond the clip a block is decoupled anyway
        x = np.clip(np.append(xf, 0.0), -_XMAX, _XMAX)
        A = _scaled(Mk, x, row_blk, col_blk)
        U, s, Vh = np.linalg.svd(A)
        k = min(A.shape)
        if t is None:  # exact σ̄
            w = np.zeros(k)
            w[0] = 1.0
            f = np.log(s[0]) if s[0] > 0 else -700.0
        else:
            ls = np.log(np.maximum(s, 1e-300))
            z = t * (ls - ls[0])
            e = np.exp(z)
            f = ls[0] + np.log(e.sum()) / t
            w = e / e.sum()
        # ∂ log σ_j / ∂x_k = ‖u_j,k‖² − ‖v_j,k‖²
        gu = (np.abs(U[:, :k]) ** 2).T @ ohe_r
        gv = (np.abs(Vh[:k, :].conj().T) ** 2).T @ ohe_c
        g = w @ (gu - gv)
        return f, g[:-1]

    x = _frobenius_start(Mk, row_blk, col_blk, nb)[:-1]
    best_x, best_f = x, schatten(x, None)[0]
    stages = (8.0, 32.0, 128.0, None)
    if warm is not None:
        xw = np.asarray(warm[:-1]) - warm[-1]
        fw = schatten(xw, None)[0]
        if fw < best_f:
            x, best_x, best_f = xw, xw, fw
            stages = (128.0, None)
    for t in stages:
        res = minimize(
            schatten, x, args=(t,), jac=True, method="BFGS", options={"maxiter": 200, "gtol": 1e-8}
        )
        x = np.clip(res.x, -_XMAX, _XMAX)
        f = schatten(x, None)[0]
        if f < best_f:
            best_x, best_f = x, f
    return np.append(best_x, 0.0)


def _golden_two_blocks(M, row_blk, col_blk):
    """Two blocks: golden-section search on x_0 (x_1 = 0), all frequencies at once."""
    nw = M.shape[0]
    # Frobenius minimiser as the bracket centre: a e^{2x} + b e^{-2x} is least at ¼ log(b/a)
    a = np.sum(np.abs(M[:, row_blk == 0][:, :, col_blk == 1]) ** 2, axis=(1, 2))
    b = np.sum(np.abs(M[:, row_blk == 1][:, :, col_blk == 0]) ** 2, axis=(1, 2))
    tiny = 1e-300
    c = np.clip(0.25 * np.log((b + tiny) / (a + tiny)), -_XMAX / 2, _XMAX / 2)
    width = _XMAX  # σ̄ is convex in x, so a wide bracket costs only a few extra iterations

    def f(x0):
        x = np.stack([x0, np.zeros(nw)], axis=1)
        return np.linalg.norm(_scaled(M, x, row_blk, col_blk), ord=2, axis=(1, 2))

    lo, hi = c - width, c + width
    x1 = hi - _GOLDEN * (hi - lo)
    x2 = lo + _GOLDEN * (hi - lo)
    f1, f2 = f(x1), f(x2)
    for _ in range(75):
        left = f1 <= f2  # the minimum is in [lo, x2]
        hi = np.where(left, x2, hi)
        lo = np.where(left, lo, x1)
        nx1 = hi - _GOLDEN * (hi - lo)
        nx2 = lo + _GOLDEN * (hi - lo)
        # reuse the surviving interior point
        new1 = np.where(left, nx1, x2)
        new2 = np.where(left, x1, nx2)
        fnew = f(np.where(left, new1, new2))
        f1, f2 = np.where(left, fnew, f2), np.where(left, f1, fnew)
        x1, x2 = new1, new2
    xbest = np.where(f1 <= f2, x1, x2)
    return np.stack([xbest, np.zeros(nw)], axis=1)
