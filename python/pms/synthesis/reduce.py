"""Controller order reduction: fast-mode stripping, then balanced truncation.

H∞ / µ controllers built near γ_opt carry modes far beyond the loop's bandwidth (and beyond the
Nyquist rate of the firmware); those are removed first by singular perturbation (residualisation,
which keeps the DC gain). Unstable and near-integrator modes (w1 = 350π/(s + 1e-4) puts a pole at
−1e-4 rad/s in K) cannot go through balanced truncation (their Gramians are infinite or
ill-conditioned), so they are split off by an ordered Schur decomposition and kept exactly. The
rest is balanced-truncated (SLICOT AB09AD via python-control; 'matchdc' when the DC gain must be
kept).
"""

from __future__ import annotations

import control
import numpy as np
from scipy.linalg import schur, solve_continuous_lyapunov, solve_sylvester

from .hinf import as_statespace
from .slicot import balanced_truncation

__all__ = ["reduce", "reduce_weighted"]


def _split(A, B, C, first):
    """Block-diagonalise A with the eigenvalues selected by ``first`` in the first block.

    Returns ((A1, B1, C1), (A2, B2, C2)) with the system equal to the sum of the two parts.
    """
    n = A.shape[0]
    T, Z, k = schur(A, output="real", sort=lambda re, im: bool(first(complex(re, im))))
    if k in (0, n):
        part = (T, Z.T @ B, C @ Z)
        empty = (np.zeros((0, 0)), np.zeros((0, B.shape[1])), np.zeros((C.shape[0], 0)))
        return (part, empty) if k == n else (empty, part)
    A11, A12, A22 = T[:k, :k], T[:k, k:], T[k:, k:]
    # [I X; 0 I]⁻¹ T [I X; 0 I] is block diagonal when A11 X − X A22 + A12 = 0
    X = solve_sylvester(A11, -A22, -A12)
    Bt, Ct = Z.T @ B, C @ Z
    B1 = Bt[:k] - X @ Bt[k:]
    C2 = Ct[:, k:] + Ct[:, :k] @ X
    return (A11, B1, Ct[:, :k]), (A22, Bt[k:], C2)


def _residualise(A, B, C, D):
    """Singular perturbation of all states (a fast stable part): its DC gain as a feedthrough."""
    if A.shape[0] == 0:
        return D
    return D - C @ np.linalg.solve(A, B)


def reduce(
    K, order: int, *, keep_dc: bool = True, fast_hz: float | None = None, slow_tol: float = 1e-6
) -> control.StateSpace:
    """Reduce a continuous-time controller to at most ``order`` states.

    Parameters
    ----------
    K : StateSpace or TransferFunction
        Continuous-time controller (any number of inputs/outputs).
    order : int ≥ 0
        Target number of states.
    keep_dc : bool
        Keep the DC gain of the stable part exactly (balanced residualisation, 'matchdc');
        otherwise plain balanced truncation (which keeps the high-frequency gain).
    fast_hz : float, optional
        First remove (by residualisation) every mode faster than this (|λ| > 2π·fast_hz), e.g.
        the Nyquist frequency of the controller's sample rate.
    slow_tol : float
        Modes with Re λ > −slow_tol·max|λ| (unstable, marginal or near-integrator) are kept
        exactly; if they alone exceed ``order``, ValueError.
    """
    K = as_statespace(K, "K")
    if not isinstance(order, (int, np.integer)) or order < 0:
        raise ValueError(f"order must be a non-negative integer, got {order!r}")
    if fast_hz is not None and not (np.isfinite(fast_hz) and fast_hz > 0):
        raise ValueError(f"fast_hz must be a positive frequency in Hz, got {fast_hz!r}")
    A, B, C, D = (np.asarray(x, float) for x in (K.A, K.B, K.C, K.D))
    if A.shape[0] <= order:
        return control.ss(A, B, C, D)
    if fast_hz is not None:
        wf = 2 * np.pi * fast_hz
        (A, B, C), (Af, Bf, Cf) = _split(A, B, C, lambda x: abs(x) <= wf)
        D = _residualise(Af, Bf, Cf, D)
        if A.shape[0] <= order:
            return control.ss(A, B, C, D)
    rho = max(np.max(np.abs(np.linalg.eigvals(A))), 1e-300)
    (As, Bs, Cs), (Ar, Br, Cr) = _split(A, B, C, lambda x: x.real > -slow_tol * rho)
    ns = As.shape[0]
    if ns > order:
        raise ValueError(f"K has {ns} unstable or near-integrator modes, more than order = {order}")
    nr = order - ns
    rest = control.ss(Ar, Br, Cr, np.zeros_like(D))
    if nr == 0:
        Dr = _residualise(Ar, Br, Cr, np.zeros_like(D)) if keep_dc else np.zeros_like(D)
        red = control.ss(np.zeros((0, 0)), np.zeros((0, B.shape[1])), np.zeros((C.shape[0], 0)), Dr)
    else:
        red = balanced_truncation(rest, nr, keep_dc=keep_dc)
    slow = control.ss(As, Bs, Cs, D)
    out = control.parallel(slow, red)
    return control.ss(out.A, out.B, out.C, out.D)


def _psd_factor(X):
    """R with R Rᵀ = X for a symmetric positive semi-definite X (eigenvalues clipped at 0)."""
    lam, U = np.linalg.eigh(0.5 * (X + X.T))
    return U * np.sqrt(np.maximum(lam, 0.0))


def reduce_weighted(
    K, order: int, V, *, keep_dc: bool = False, slow_tol: float = 1e-6
) -> control.StateSpace:
    """Frequency-weighted balanced reduction (Enns) of a SISO controller to ``order`` states.

    Minimises, in the balanced-truncation sense, ‖V (K − K_r)‖∞ for a stable SISO weight V:
    with V = k_h G S (S = 1/(1 + k_h G K) of the full loop) the reduced loop stays stable while
    ‖V (K − K_r)‖∞ < 1 (small gain on u = (K − K_r) e), which is what plain balanced truncation
    does not look at. The controllability Gramian is K's own, the observability Gramian the
    K-block of the cascade V·K's; both are balanced by the square-root method and the weakest
    states truncated (or residualised with ``keep_dc``). Unstable, marginal and near-integrator
    modes (Re λ > −slow_tol·max|λ|) are split off and kept exactly, as in :func:`reduce`.
    """
    K = as_statespace(K, "K")
    V = as_statespace(V, "V")
    if K.ninputs != 1 or K.noutputs != 1 or V.ninputs != 1 or V.noutputs != 1:
        raise ValueError("reduce_weighted handles SISO controllers and weights")
    if not isinstance(order, (int, np.integer)) or order < 0:
        raise ValueError(f"order must be a non-negative integer, got {order!r}")
    Av, Bv, Cv, Dv = (np.asarray(x, float) for x in (V.A, V.B, V.C, V.D))
    if Av.size and np.max(np.linalg.eigvals(Av).real) >= 0:
        raise ValueError("the weight V must be stable")
    A, B, C, D = (np.asarray(x, float) for x in (K.A, K.B, K.C, K.D))
    if A.shape[0] <= order:
        return control.ss(A, B, C, D)
    rho = max(np.max(np.abs(np.linalg.eigvals(A))), 1e-300)
    (As, Bs, Cs), (Ar, Br, Cr) = _split(A, B, C, lambda x: x.real > -slow_tol * rho)
    ns, n = As.shape[0], Ar.shape[0]
    if ns > order:
        raise ValueError(f"K has {ns} unstable or near-integrator modes, more than order = {order}")
    nr = order - ns
    # a time scale that keeps the Lyapunov equations O(1)
    w0 = float(
        np.sqrt(np.max(np.abs(np.linalg.eigvals(Ar))) * np.min(np.abs(np.linalg.eigvals(Ar))))
    )
    P = solve_continuous_lyapunov(Ar / w0, -Br @ Br.T / w0)
    nv = Av.shape[0]
    Ac = np.block([[Ar, np.zeros((n, nv))], [Bv @ Cr, Av]])
    Cc = np.hstack([Dv @ Cr, Cv])
    Q = solve_continuous_lyapunov((Ac / w0).T, -Cc.T @ Cc / w0)[:n, :n]
    R, L = _psd_factor(P), _psd_factor(Q)
    U, sv, Wt = np.linalg.svd(L.T @ R)
    if nr and sv[nr - 1] <= 1e-14 * sv[0]:
        raise ValueError("the weighted Gramians are singular at the requested order")
    k = int(np.sum(sv > 1e-14 * sv[0]))
    sk = sv[:k] ** -0.5
    T = R @ Wt[:k].T * sk  # balancing: Ti A T with Ti T = I on the k nonsingular states
    Ti = (sk[:, None] * U[:, :k].T) @ L.T
    Ab, Bb, Cb = Ti @ Ar @ T, Ti @ Br, Cr @ T
    Dr = np.zeros_like(D)
    if keep_dc and nr < k:
        A11, A12, A21, A22 = Ab[:nr, :nr], Ab[:nr, nr:], Ab[nr:, :nr], Ab[nr:, nr:]
        X = np.linalg.solve(A22, np.hstack([A21, Bb[nr:]]))
        Ab1 = A11 - A12 @ X[:, :nr]
        Bb1 = Bb[:nr] - A12 @ X[:, nr:]
        Cb1 = Cb[:, :nr] - Cb[:, nr:] @ X[:, :nr]
        Dr = -Cb[:, nr:] @ X[:, nr:]
        red = control.ss(Ab1, Bb1, Cb1, Dr) if nr else control.ss([], [], [], Dr)
    elif nr:
        red = control.ss(Ab[:nr, :nr], Bb[:nr], Cb[:, :nr], Dr)
    else:
        red = control.ss([], [], [], Dr)
    slow = control.ss(As, Bs, Cs, D) if ns else control.ss([], [], [], D)
    out = control.parallel(slow, red)
    return control.ss(out.A, out.B, out.C, out.D)
