"""µ-synthesis by D-K iteration.

Each iteration: (K) an H∞ controller for the D-scaled plant D_l P D_r⁻¹; (µ) the D-scaling upper
bound of the unscaled closed loop F_l(P, K) over the frequency grid; (D) each block's optimal
scale d_i(ω) fitted in log magnitude by a stable, minimum-phase, biproper real-rational function
(real poles and zeros, k·Π (s + z_j)/(s + p_j), all z_j, p_j > 0 by construction) whose order is
raised until the fit is good enough, then absorbed into the plant for the next K step. D-K is not
monotone, so the best iterate is kept.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import control
import numpy as np
from scipy.optimize import least_squares

from pms.errors import DesignInfeasible

from .hinf import HinfResult, _try, as_statespace, hinf, lft_lower
from .mu import _index_maps, _scaled, check_blocks, mu_upper_bound

__all__ = [
    "DKResult",
    "check_omega",
    "closed_loop_mu",
    "dk_iteration",
    "fit_scale",
    "freqresp",
    "stall_stop",
]


def check_omega(omega) -> np.ndarray:
    """A 1-D, finite, positive, non-empty frequency grid in rad/s, or ValueError."""
    w = np.asarray(omega, dtype=float)
    if w.ndim != 1:
        raise ValueError(f"omega must be a 1-D frequency grid (rad/s), got shape {w.shape}")
    if w.size == 0:
        raise ValueError("omega is an empty frequency grid")
    if not np.all(np.isfinite(w)) or np.any(w <= 0):
        raise ValueError("omega must hold finite, positive frequencies (rad/s)")
    return w


def freqresp(sys, omega) -> np.ndarray:
    """Frequency response of a continuous-time system, shape (nω, noutputs, ninputs)."""
    sys = as_statespace(sys, "sys")
    w = check_omega(omega)
    A, B, C, D = (np.asarray(x, float) for x in (sys.A, sys.B, sys.C, sys.D))
    n = A.shape[0]
    if n == 0:
        return np.broadcast_to(D.astype(complex), (w.size,) + D.shape).copy()
    # Hessenberg form keeps the batched solves well conditioned and cheap
    from scipy.linalg import hessenberg

    H, Q = hessenberg(A, calc_q=True)
    Bh, Ch = Q.T @ B, C @ Q
    lhs = 1j * w[:, None, None] * np.eye(n) - H
    X = np.linalg.solve(lhs, np.broadcast_to(Bh.astype(complex), (w.size,) + Bh.shape))
    return Ch @ X + D


def closed_loop_mu(
    P,
    K,
    blocks,
    omega,
    *,
    nmeas: int | None = None,
    ncon: int | None = None,
    check_stability: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """µ upper bound of F_l(P, K) over ``omega`` (rad/s): returns (mu, D-scales).

    ``nmeas``/``ncon`` default to K's input/output counts. µ on the jω axis only certifies a
    stable loop, so an unstable F_l(P, K) is a ValueError unless ``check_stability=False``.
    """
    K = as_statespace(K, "K")
    nmeas = K.ninputs if nmeas is None else nmeas
    ncon = K.noutputs if ncon is None else ncon
    CL = lft_lower(P, K, nmeas, ncon)
    if check_stability and CL.nstates:
        worst = float(np.max(np.linalg.eigvals(np.asarray(CL.A)).real))
        if worst >= 0:
            raise ValueError(f"the closed loop F_l(P, K) is unstable (a pole at Re s = {worst:g})")
    return mu_upper_bound(freqresp(CL, omega), blocks)


@dataclass
class ScaleFit:
    """A fitted D-scale d(s) = num(s)/den(s) (biproper, stable, minimum phase).

    ``rms_log_error`` is the weighted RMS error of log|d| over the grid it was fitted on.
    """

    num: np.ndarray
    den: np.ndarray
    rms_log_error: float
    theta: np.ndarray | None = None  # the parameters below (None: not from fit_scale)

    @classmethod
    def constant(cls, k: float = 1.0) -> ScaleFit:
        return cls(np.array([float(k)]), np.array([1.0]), 0.0, np.array([np.log(float(k))]))

    @classmethod
    def from_theta(cls, theta, order: int, rms_log_error: float = float("nan")) -> ScaleFit:
        num, den = _polys(theta, order)
        return cls(num, den, rms_log_error, np.asarray(theta, float).copy())

    @property
    def order(self) -> int:
        return len(self.den) - 1

    @property
    def zeros(self) -> np.ndarray:
        return np.roots(self.num)

    @property
    def poles(self) -> np.ndarray:
        return np.roots(self.den)

    def ss(self, inverse: bool = False) -> control.StateSpace:
        num, den = (self.den, self.num) if inverse else (self.num, self.den)
        return control.ss(control.tf(num, den))

    def magnitude(self, omega) -> np.ndarray:
        s = 1j * np.asarray(omega, dtype=float)
        return np.abs(np.polyval(self.num, s) / np.polyval(self.den, s))


# Parametrisation: θ = [log k, (log z, log p) if the order is odd, then per second-order section
# (log b1, log b0, log a1, log a0)] for d(s) = k (s+z)/(s+p) Π (s²+b1 s+b0)/(s²+a1 s+a0). Positive
# coefficients of a first- or second-order polynomial put its roots in the open left half plane,
# so every θ is a stable, minimum-phase, biproper scale, and complex pairs are allowed.


def _n_first(order):
    return order % 2


def _logmag(theta, w, order):
    w2 = w**2
    out = np.full_like(w, theta[0])
    i = 1
    if _n_first(order):
        z, p = np.exp(theta[1:3])
        out += 0.5 * (np.log(w2 + z * z) - np.log(w2 + p * p))
        i = 3
    for _ in range(order // 2):
        b1, b0, a1, a0 = np.exp(theta[i : i + 4])
        out += 0.5 * (
            np.log((b0 - w2) ** 2 + (b1 * w) ** 2) - np.log((a0 - w2) ** 2 + (a1 * w) ** 2)
        )
        i += 4
    return out


def _logmag_jac(theta, w, order):
    """∂ log|d(jω)| / ∂θ for :func:`_logmag`, shape (nω, len θ)."""
    w2 = w**2
    J = np.empty((w.size, len(theta)))
    J[:, 0] = 1.0
    i = 1
    if _n_first(order):
        z2, p2 = np.exp(2 * np.asarray(theta[1:3]))
        J[:, 1] = z2 / (w2 + z2)
        J[:, 2] = -p2 / (w2 + p2)
        i = 3
    for _ in range(order // 2):
        b1, b0, a1, a0 = np.exp(theta[i : i + 4])
        qn = (b0 - w2) ** 2 + (b1 * w) ** 2
        qd = (a0 - w2) ** 2 + (a1 * w) ** 2
        J[:, i] = (b1 * w) ** 2 / qn
        J[:, i + 1] = (b0 - w2) * b0 / qn
        J[:, i + 2] = -((a1 * w) ** 2) / qd
        J[:, i + 3] = -(a0 - w2) * a0 / qd
        i += 4
    return J


def _polys(theta, order):
    num, den = np.array([np.exp(theta[0])]), np.array([1.0])
    i = 1
    if _n_first(order):
        z, p = np.exp(theta[1:3])
        num, den = np.polymul(num, [1.0, z]), np.polymul(den, [1.0, p])
        i = 3
    for _ in range(order // 2):
        b1, b0, a1, a0 = np.exp(theta[i : i + 4])
        num, den = np.polymul(num, [1.0, b1, b0]), np.polymul(den, [1.0, a1, a0])
        i += 4
    return num, den


def _grow(theta, order, ws, split):
    """θ for order + 1 from θ of ``order``: add a pole-zero pair at log-frequency ws.

    An odd order gains a first-order section; an even one merges the existing first-order
    section with the new pair into a second-order section (exactly the same function at the
    start), so the fit can move the pair off the real axis.
    """
    lk = theta[:1]
    if not _n_first(order):
        return np.concatenate([lk, [ws + split, ws], theta[1:]])
    z1, p1 = np.exp(theta[1:3])
    z2, p2 = np.exp(ws + split), np.exp(ws)
    quad = np.log([z1 + z2, z1 * z2, p1 + p2, p1 * p2])
    return np.concatenate([lk, theta[3:], quad])


def _bounds(order, lo, hi):
    lb, ub = [-np.inf], [np.inf]
    if _n_first(order):
        lb += [lo, lo]
        ub += [hi, hi]
    for _ in range(order // 2):
        lb += [lo - 5.0, 2 * lo, lo - 5.0, 2 * lo]  # b1 = 2ζω0 down to ζ ≈ 0.003
        ub += [hi + np.log(2.0), 2 * hi, hi + np.log(2.0), 2 * hi]
    return np.array(lb), np.array(ub)


def fit_scale(omega, d, *, max_order: int = 4, weight=None, tol: float = 0.05) -> ScaleFit:
    """Fit |d(jω)| ≈ d (positive data) by a stable minimum-phase biproper rational function.

    The order is raised from 0 until the weighted RMS error of log|d| is below ``tol`` (0.05 ≈
    5 %) or ``max_order`` is reached; each order starts from the previous fit plus a pole-zero
    pair at the worst-fitted frequency, so the error never increases with the order. Poles and
    zeros stay within two decades of the grid.
    """
    w = check_omega(omega)
    d = np.asarray(d, dtype=float)
    if d.shape != w.shape or not np.all(np.isfinite(d)) or np.any(d <= 0):
        raise ValueError("d must be finite, positive and of the same shape as omega")
    wt = np.ones_like(w) if weight is None else np.asarray(weight, float)
    wt = wt / np.sqrt(np.mean(wt**2))
    target = np.log(d)
    lo, hi = np.log(w.min() / 100.0), np.log(w.max() * 100.0)

    def resid(theta, n):
        return wt * (_logmag(theta, w, n) - target)

    def jac(theta, n):
        return wt[:, None] * _logmag_jac(theta, w, n)

    def rms(theta, n):
        return float(np.sqrt(np.mean(resid(theta, n) ** 2)))

    theta = np.array([np.average(target, weights=wt**2)])
    n = 0
    best, best_err = (theta, 0), rms(theta, 0)
    while best_err > tol and n < max_order:
        r = resid(theta, n)
        ws = np.log(w[np.argmax(np.abs(r))])
        cand = []
        lb, ub = _bounds(n + 1, lo, hi)
        for split in (1.0, -1.0, 0.2, -0.2):  # zero above / below the pole, far or near
            t0 = np.clip(_grow(theta, n, ws, split), lb + 1e-9, ub - 1e-9)
            sol = least_squares(
                resid, t0, jac=jac, args=(n + 1,), bounds=(lb, ub), max_nfev=100 * (n + 2)
            )
            cand.append(sol.x)
        n += 1
        theta = min(cand, key=lambda t: rms(t, n))
        err = rms(theta, n)
        if err < best_err:
            best, best_err = (theta, n), err
    theta, n = best
    return ScaleFit.from_theta(theta, n, best_err)


def _fit_weight(mu, power: float = 2.0):
    """Fit weight: (µ/µ_peak)^power, floored at 0.1: the fit is held tightest where µ peaks,
    which are the frequencies the next K step must push down."""
    peak = mu.max()
    return np.maximum((mu / peak) ** power, 0.1) if peak > 0 else None


def _scale_plant(P, fits, blocks, nmeas, ncon):
    """D_l P D_r⁻¹ with D_l = diag(d_i I_cols_i, I_nmeas), D_r⁻¹ = diag(I_rows_i/d_i, I_ncon)."""
    left, right = [], []
    for fit, (r, c) in zip(fits, blocks):
        d, di = fit.ss(), fit.ss(inverse=True)
        left += [d] * c
        right += [di] * r
    left += [control.ss([], [], [], [[1.0]])] * nmeas
    right += [control.ss([], [], [], [[1.0]])] * ncon
    Dl = control.append(*left)
    Dr = control.append(*right)
    return control.series(Dr, P, Dl)


def _log_scales(fits, w):
    """log|d_i(jω)| of each block's fitted scale, shape (nω, nb)."""
    return np.stack([np.log(f.magnitude(w)) for f in fits], axis=1)


def _scaled_sigma(M, x, blocks):
    """σ̄(D M D⁻¹) on the grid for log-scales x (nω, nb), with its top singular vectors."""
    row_blk, col_blk = _index_maps(blocks)
    A = _scaled(M, x, row_blk, col_blk)
    U, s, Vh = np.linalg.svd(A)
    return s[:, 0], U[:, :, 0], Vh[:, 0, :]


def _envelope_gradient(M, fits, blocks, w, sharpness=40.0):
    """Gradient of the scaled bound's smooth peak with respect to every free scale's θ.

    With K fixed at the H∞ controller of the current scaling (the envelope theorem: at its
    optimum K, γ_opt(θ) moves with θ as ‖D_θ F_l(P, K) D_θ⁻¹‖∞ does), the peak over the grid is
    smoothed as (Σ σ̄^p)^(1/p) and ∂ log σ̄ / ∂ log d_k = ‖u_k‖² − ‖v_k‖² (u, v the top singular
    vectors split by block). Returns one array per free scale (all but the last, d = 1).
    """
    row_blk, col_blk = _index_maps(blocks)
    x = _log_scales(fits, w)
    sig, u, v = _scaled_sigma(M, x, blocks)
    ls = np.log(sig)
    wt = np.exp(sharpness * (ls - ls.max()))
    wt /= wt.sum()
    grads = []
    for k, f in enumerate(fits[:-1]):
        gx = np.sum(np.abs(u[:, row_blk == k]) ** 2, 1) - np.sum(np.abs(v[:, col_blk == k]) ** 2, 1)
        grads.append((wt * gx) @ _logmag_jac(f.theta, w, f.order))
    return grads


def _refit_same_order(w, d, weight, fit):
    """The fit of the scale data d at the order of ``fit``, started from its θ (a D-K step in
    the parameter space of the current scaling, so that it can be extrapolated)."""
    lo, hi = np.log(w.min() / 100.0), np.log(w.max() * 100.0)
    lb, ub = _bounds(fit.order, lo, hi)
    wt = np.ones_like(w) if weight is None else weight / np.sqrt(np.mean(weight**2))
    target = np.log(d)
    t0 = np.clip(fit.theta, lb + 1e-9, ub - 1e-9)
    sol = least_squares(
        lambda t: wt * (_logmag(t, w, fit.order) - target),
        t0,
        jac=lambda t: wt[:, None] * _logmag_jac(t, w, fit.order),
        bounds=(lb, ub),
        max_nfev=50 * (fit.order + 2),
    )
    return sol.x, (lb, ub)


@dataclass
class DKResult:
    """Result of :func:`dk_iteration`: the best controller (u = K y) and the iteration log."""

    K: control.StateSpace
    mu_peak: float
    gamma: float
    mu: np.ndarray
    d_scales: np.ndarray
    fits: list
    history: list = field(default_factory=list)
    converged: bool = False
    iterations: int = 0
    seconds: float = 0.0
    stop_reason: str = ""
    #: every D-K iterate's (µ peak, K), in order (a reduction may do better from a near-best one)
    iterates: list = field(default_factory=list, repr=False)


def stall_stop(best_mu, *, stall_tol: float, patience: int) -> bool:
    """The stall rule: True once the best µ so far has improved by less than ``stall_tol``
    (relative) in each of the last ``patience`` iterations; ``best_mu`` is the best-so-far µ
    after each iteration (non-increasing)."""
    b = np.asarray(best_mu, dtype=float)
    if b.size <= patience:
        return False
    prev, cur = b[-patience - 1 : -1], b[-patience:]
    with np.errstate(invalid="ignore"):
        gain = np.where(np.isfinite(prev), (prev - cur) / prev, np.inf)
    return bool(np.all(gain < stall_tol))


def dk_iteration(
    P,
    *,
    nmeas: int,
    ncon: int,
    blocks,
    omega,
    max_iter: int = 10,
    d_order: int = 4,
    fit_tol: float = 0.02,
    gamma_rel: float = 1.002,
    stall_tol: float = 0.001,
    patience: int = 2,
    progress: bool = True,
    post=None,
    gamma_tol: float = 1e-3,
    search: bool = True,
    max_seconds: float | None = None,
    polish: bool = False,
    polish_rounds: int = 1,
    reject_tol: float = 0.02,
) -> DKResult:
    """µ-synthesis by D-K iteration.

    Parameters
    ----------
    P : StateSpace, continuous time
        Generalised plant with inputs [w; u] and outputs [z; y], where w and z are the channels of
        the uncertainty blocks in order (the performance block, if any, is one of them, usually the
        last); y is the last ``nmeas`` outputs, u the last ``ncon`` inputs.
    blocks : list of (rows, cols)
        Full complex blocks Δ_i (rows × cols) closing w = Δ z; Σ cols = #z, Σ rows = #w.
    omega : 1-D array, rad/s
        Grid for the µ analysis and the D-scale fits (log-spaced, covering the loop's bandwidth).
    d_order : int
        Largest order of each fitted D-scale (the cap; each scale gets the smallest order that
        meets ``fit_tol``).
    fit_tol : float
        Target µ-weighted RMS error of log|d| for a fit; the order is raised until it is met.
    gamma_rel, gamma_tol :
        Each K step brackets γ_opt of the scaled plant to a relative width ``gamma_tol`` and
        builds the controller at γ = gamma_rel·γ_opt (µ of the loop is at most γ).
    stall_tol, patience :
        Stop when the best µ so far has improved by less than ``stall_tol`` (relative) in each of
        ``patience`` successive iterations (:func:`stall_stop`); also after ``max_iter``
        iterations or ``max_seconds`` seconds.
    search : bool
        Choose each iteration's scaling by a line search on γ_opt of the scaled plant (see
        below) instead of taking the plain D-K fit.
    progress : bool
        Print one line per iteration.
    polish, polish_rounds :
        After the iterations, polish the best controller (order kept) by
        :func:`~pms.synthesis.polish.polish_statespace`: K's poles and B, C, D with the D-scales
        free at every frequency of a grid twice as dense as ``omega`` over the same range, in
        ``polish_rounds`` SLSQP rounds. It is kept only if the loop stays stable and µ on
        ``omega`` falls; the history then ends with an entry whose ``step`` is "polish"
        (``gamma`` NaN: the polished K is no H∞ controller of a scaling).
    post : callable, optional
        Applied to each synthesised controller before the µ analysis (e.g. order reduction):
        the D-scales are then those of the post-processed loop, and the best post-processed
        controller is returned. A post-processed controller that does not stabilise the loop
        counts as µ = inf (and its K step is rejected, below).
    reject_tol : float ≥ 0
        No K step is accepted that is worse than the bound it was computed for. The bound of a
        candidate scaling D is max σ̄(D M D⁻¹) over the grid of the current loop M: the current
        K is a controller with that scaled peak, so γ_opt of the scaled plant is at most about
        that. A K step whose scaled closed loop has ‖D F_l(P, K) D⁻¹‖∞ (AB13DD) above
        bound·(1 + reject_tol) has failed numerically (on the identified delay_2_mode member
        SB10AD's controllers for a scaling with lightly damped zeros failed the norm check
        down to γ = 440 where the bound was 1.70, and the γ-440 controller's scaled norm was
        11.0) and is rejected; so is a K whose µ over the grid (after ``post``) exceeds the
        bound of its step. When every candidate of a D step is rejected (or infeasible), the D
        step falls back on fits of lower order, down to constant scales; when those fail too,
        the rejected step whose loop has the lowest µ over the grid is taken if that µ is
        below the current K's (named "… (failed its bound; µ a < b)"), else the iteration
        stops with the last accepted K. The history says which step was
        rejected and why (``rejected``, ``k_rejected``).

    Each iteration: the K step (above); µ of F_l(P, K) and its optimal scales d_i(ω); the D fit
    (log-magnitude, weighted by (µ/µ_peak)², each scale's order the smallest that meets
    ``fit_tol``, up to ``d_order``). The fit is checked by what it is for, the bound γ of the
    next K step (µ of that loop is at most γ): if the fitted scaling does not lower γ below the
    current K's, it is refitted at the cap order; if no candidate lowers γ the iteration falls
    back on the best iterate so far (it is what is returned) and the stall rule counts the
    iteration as no gain. ``bound_after`` in the history is the grid bound max σ̄(D M D⁻¹) of
    the current loop with the fitted D, against ``bound_before`` with the D that K was built
    for. Plain D-K creeps (≈ 0.1–0.2 % per iteration on the distillation case) because each K
    step re-flattens σ̄ for the scaling it was given; with ``search`` the next scaling is the
    best (smallest γ_opt) of: the fit; the D-K step taken in the current scaling's parameters
    θ and extrapolated (θ + a·(θ_fit − θ), a = 1, 2, 4, while it keeps improving); and a step
    along the envelope gradient of γ_opt with respect to θ (with K fixed at its optimum, γ_opt
    moves with the scaled closed loop's peak; the step length adapts, ×2 on success, ÷2 on
    failure). A candidate infeasible at the incumbent's γ_opt costs one SB10AD call. The chosen
    candidate's H∞ controller is the next K.

    Returns
    -------
    DKResult with ``K`` (best controller, u = K y), ``mu_peak`` (its µ peak over the grid),
    ``gamma`` (the H∞ level of its scaled problem), ``mu``/``d_scales`` on the grid, ``fits``
    (the scaling K was built for), ``iterations``, ``seconds``, ``stop_reason`` and
    ``history``: one dict per iteration with ``iteration``, ``gamma``, ``gamma_opt``,
    ``mu_peak`` (µ of this iteration's K), ``bound_before`` (max σ̄(D M D⁻¹) with the scaling
    K was built for), ``bound_after`` (with the new fitted D: before − after is what the D fit
    gained, after − mu_peak what the rational fit loses against the optimal scales),
    ``fit_fallback``, ``order`` (controller states), ``d_orders`` (of the next scaling),
    ``step`` (how the next scaling was chosen: "fit", "fit x2", "gradient", …),
    ``next_gamma`` (γ of the next K step), ``norm`` / ``next_norm`` (the scaled closed
    loop's ‖·‖∞ of this / the next K step: γ is the level of the bisection, which controllers
    failing SB10AD's check push above the norm), ``next_bound`` (the bound the next K step
    met), ``rejected`` (one dict per rejected candidate: ``step``, ``gamma``, ``norm``,
    ``bound``, ``d_orders``, and ``mu`` when the last resort evaluated it), ``k_rejected`` (None, or why this iteration's K was rejected by
    the µ check; the D step then starts again from the last accepted K, at a lower D order),
    ``best_mu``, ``seconds`` and ``elapsed``. The fallback steps are named "fallback: D order
    ≤ k" and "fallback: constant D".
    """
    t_start = time.perf_counter()
    P = as_statespace(P)
    w = check_omega(omega)
    if not isinstance(max_iter, (int, np.integer)) or max_iter < 1:
        raise ValueError(f"max_iter must be a positive integer, got {max_iter!r}")
    if not isinstance(d_order, (int, np.integer)) or d_order < 0:
        raise ValueError(f"d_order must be a non-negative integer, got {d_order!r}")
    if not isinstance(patience, (int, np.integer)) or patience < 1:
        raise ValueError(f"patience must be a positive integer, got {patience!r}")
    for v, nm in ((stall_tol, "stall_tol"), (fit_tol, "fit_tol"), (reject_tol, "reject_tol")):
        if not (np.isfinite(v) and v >= 0):
            raise ValueError(f"{nm} must be a finite number ≥ 0, got {v!r}")
    if not (np.isfinite(gamma_tol) and 0 < gamma_tol < 1):
        raise ValueError(f"gamma_tol must be in (0, 1), got {gamma_tol!r}")
    if not isinstance(polish_rounds, (int, np.integer)) or polish_rounds < 1:
        raise ValueError(f"polish_rounds must be a positive integer, got {polish_rounds!r}")
    if max_seconds is not None and not (max_seconds > 0):
        raise ValueError(f"max_seconds must be positive, got {max_seconds!r}")
    nz, nw = P.noutputs - nmeas, P.ninputs - ncon
    if nz < 1 or nw < 1:
        raise ValueError(f"P with nmeas = {nmeas}, ncon = {ncon} has no exogenous channels")
    blocks = check_blocks(blocks, nz, nw)
    nb = len(blocks)
    ks = _KStep(P, blocks, nmeas, ncon, gamma_rel, gamma_tol, w, reject_tol)
    state = {"alpha": 0.1}  # gradient step length in θ (log-frequency / log-gain units), adapted

    def d_step(base, cap, it):
        """The D step from the analysis ``base`` of an accepted K, every D-scale's order ≤ cap:
        (the next K step as a _Cand or None, the fitted scaling's bound, the rejected steps)."""
        M, mu, d, fits, res = base["M"], base["mu"], base["d"], base["fits"], base["res"]
        ks.rejected, ks.failed = [], []
        weight = _fit_weight(mu)
        fitted = _fit_all(w, d, weight, cap, fit_tol)
        bound_after = _bound(M, fitted, blocks, w)
        tried = {tuple(f.order for f in fitted[:-1])}
        cand = ks.consider(None, "fit", fitted, M)
        # the check: the fitted scaling must lower the bound γ the current K was built for;
        # if not, refit at the cap order (no tolerance), else fall back (below)
        if (cand is None or cand.res.gamma >= res.gamma) and any(
            f.order < cap for f in fitted[:-1]
        ):
            capped = _fit_all(w, d, weight, cap, 0.0)
            tried.add(tuple(f.order for f in capped[:-1]))
            cand = ks.consider(cand, "fit (order cap)", capped, M)
        if (
            search
            and it > 1
            and all(f.theta is not None for f in fits)
            and all(f.order <= cap for f in fits)
        ):
            # the D-K step in the current scaling's parameters θ, extrapolated while it helps
            steps = [_refit_same_order(w, d[:, i], weight, fits[i]) for i in range(nb - 1)]
            for a in (1.0, 2.0, 4.0):
                fs = [
                    ScaleFit.from_theta(np.clip(f.theta + a * (t - f.theta), lb, ub), f.order)
                    for f, (t, (lb, ub)) in zip(fits[:-1], steps)
                ]
                name = "fit (same order)" if a == 1 else f"fit x{a:g}"
                new_cand = ks.consider(cand, name, fs + [fits[-1]], M)
                improved = new_cand is not cand
                cand = new_cand
                if a > 1 and not improved:
                    break
            # a step down the envelope gradient of γ_opt in θ
            grads = _envelope_gradient(M, fits, blocks, w)
            gnorm = np.sqrt(sum(float(g @ g) for g in grads))
            if gnorm > 0:
                fs = []
                for f, g in zip(fits[:-1], grads):
                    lb, ub = _bounds(f.order, np.log(w.min() / 100), np.log(w.max() * 100))
                    th = np.clip(f.theta - state["alpha"] * g / gnorm, lb, ub)
                    fs.append(ScaleFit.from_theta(th, f.order))
                new_cand = ks.consider(cand, "gradient", fs + [fits[-1]], M)
                state["alpha"] *= 2.0 if new_cand is not cand else 0.5
                cand = new_cand
        # no acceptable K step (each rejected or infeasible): fall back on lower D-scale
        # orders, down to constant scales
        for k in range(cap - 1, -1, -1):
            if cand is not None:
                break
            lower = _fit_all(w, d, weight, k, fit_tol)
            key = tuple(f.order for f in lower[:-1])
            if key in tried:
                continue
            tried.add(key)
            name = "fallback: constant D" if k == 0 else f"fallback: D order ≤ {k}"
            cand = ks.consider(None, name, lower, M)
        if cand is None and ks.failed:
            # every K step failed its bound: the last resort is the failed step whose loop
            # has the lowest µ on the grid, taken only if that µ is below the current K's
            # (SB10AD on the 600 Hz reference weight's plants: no γ below ≈ 10 passes the
            # check, yet those controllers lower µ)
            mu_now = float(mu.max())
            for c, r in zip(ks.failed, ks.rejected):
                r["mu"] = _loop_mu(P, c.res.K, blocks, w, nmeas, ncon)
            i = int(np.argmin([r["mu"] for r in ks.rejected]))
            if ks.rejected[i]["mu"] < mu_now:
                c = ks.failed[i]
                name = f"{c.name} (failed its bound; µ {ks.rejected[i]['mu']:.4g} < {mu_now:.4g})"
                cand = _Cand(name, c.fits, c.res, c.bound)
        return cand, bound_after, list(ks.rejected)

    history: list[dict] = []
    best: DKResult | None = None
    best_mu: list[float] = []
    fits = [ScaleFit.constant(1.0) for _ in range(nb)]
    res = hinf(P, nmeas, ncon, gamma_rel=gamma_rel, rtol=gamma_tol)
    d_prev = None
    accepted = None  # the analysis of the last accepted K (the base of a fallback)
    cur = None  # the _Cand whose K step gave this iteration's K (None: the unscaled first)
    stop_reason = "max_iter"
    final = False  # the stall rule fired with a better K pending: evaluate it, then stop
    for it in range(1, max_iter + 1):
        t0 = time.perf_counter()
        K = res.K if post is None else as_statespace(post(res.K), "post(K)")
        cl = lft_lower(P, K, nmeas, ncon)
        M = freqresp(cl, w)
        mu, d = mu_upper_bound(M, blocks, d0=d_prev if nb > 2 else None)
        peak = float(mu.max())
        if cl.nstates and np.max(np.linalg.eigvals(np.asarray(cl.A)).real) >= 0:
            if best is None:
                raise DesignInfeasible("post(K) does not stabilise the loop in the first iteration")
            peak = np.inf
        # the µ check of the K step: µ of its loop is at most the scaled norm it achieved, so
        # only a post-processed (or unstable) K can exceed the bound of its scaling; a K with
        # a µ above that bound or above the last accepted K's is not accepted, and the D step
        # falls back from the last accepted K's analysis
        limit = np.inf
        if cur is not None:
            limit = min(cur.bound, float(accepted["mu"].max())) * (1 + reject_tol)
        rejected_k = not peak <= limit
        if not rejected_k:
            d_prev = d
            if best is None or peak < best.mu_peak:
                best = DKResult(
                    K=K,
                    mu_peak=peak,
                    gamma=res.gamma,
                    mu=mu,
                    d_scales=d,
                    fits=fits,
                    history=history,
                    iterates=best.iterates if best is not None else [],
                )
            best.iterates.append((peak, K, res.gamma))
        entry = {
            "iteration": it,
            "gamma": res.gamma,
            "gamma_opt": res.gamma_opt,
            "norm": res.norm,
            "mu_peak": peak,
            "order": K.nstates,
            "bound_before": _bound(M, fits, blocks, w),
            "bound_after": np.nan,
            "fit_fallback": False,
            "d_orders": [f.order for f in fits[:-1]],
            "step": "none",
            "next_gamma": np.nan,
            "next_norm": np.nan,
            "next_bound": np.nan,
            "rejected": [],
            "k_rejected": None,
        }
        if rejected_k:
            prev_mu = float(accepted["mu"].max())
            entry["k_rejected"] = f"µ {peak:.4g} of the K step '{cur.name}' exceeds " + (
                f"the bound {cur.bound:.4g} of its scaling"
                if cur.bound <= prev_mu
                else f"the last accepted K's µ {prev_mu:.4g}"
            )
            base, cap = accepted, max(f.order for f in cur.fits[:-1]) - 1
        else:
            base, cap = {"M": M, "mu": mu, "d": d, "fits": fits, "res": res}, d_order
        new = None
        if final:
            entry["step"] = "final"
        elif nb > 1 and np.isfinite(base["mu"].max()) and cap >= 0:
            new, entry["bound_after"], entry["rejected"] = d_step(base, cap, it)
            if new is not None:
                entry.update(
                    d_orders=[f.order for f in new.fits[:-1]],
                    step=new.name,
                    next_gamma=new.res.gamma,
                    next_norm=new.res.norm,
                    next_bound=new.bound,
                    fit_fallback=new.res.gamma >= base["res"].gamma,
                )
            else:
                entry["step"] = "failed"
        elif rejected_k:
            entry["step"] = "failed"
        if not rejected_k:
            accepted = base
        # the stall rule sees the next K step's γ too: µ of that loop is at most γ
        prospective = min(best.mu_peak, entry["next_gamma"]) if new is not None else best.mu_peak
        best_mu.append(prospective)
        seconds = time.perf_counter() - t0
        entry.update(best_mu=best.mu_peak, seconds=seconds, elapsed=time.perf_counter() - t_start)
        history.append(entry)
        if progress:
            why = "".join(
                f"; rejected {r['step']} (‖DF_lD⁻¹‖∞ {r['norm']:.4g} > bound {r['bound']:.4g},"
                f" γ {r['gamma']:.4g})"
                for r in entry["rejected"]
            )
            if entry["k_rejected"]:
                why = f"; K rejected: {entry['k_rejected']}" + why
            print(
                f"D-K {it:2d}: gamma = {res.gamma:.4f}  mu_peak = {peak:.4f}  "
                f"K order = {K.nstates:2d}  bound with fitted D {entry['bound_after']:.4f}  "
                f"next: {entry['step']}, D orders {entry['d_orders']}, "
                f"gamma {entry['next_gamma']:.4f}{why}  ({seconds:.2f} s)",
                flush=True,
            )
        if final:
            break
        if nb == 1:
            if it > 1:
                stop_reason = "single block: µ = σ̄, there is no scaling to improve"
                break
            new = _Cand("none", fits, ks.step(fits, res.gamma_opt), np.inf)
        if stall_stop(best_mu, stall_tol=stall_tol, patience=patience):
            stop_reason = f"stall: best µ gained < {stall_tol:g} in {patience} iterations"
            if new is None or new.res.gamma >= best.mu_peak or it == max_iter:
                break
            final = True  # its µ is at most its γ < the best µ: worth one more analysis
        if new is None:
            stop_reason = (
                "every K step was rejected (its scaled norm or µ above the bound of its "
                "scaling) or infeasible, down to constant D: the last accepted K is kept"
                if entry["rejected"] or rejected_k
                else "no candidate scaling gave an H∞ controller"
            )
            break
        if (
            it < max_iter
            and max_seconds is not None
            and time.perf_counter() - t_start > max_seconds
        ):
            stop_reason = f"time limit {max_seconds:g} s"
            break
        fits, res, cur = new.fits, new.res, new
    best.iterations = len(history)  # D-K iterations (the polish entry is not one)
    if polish and np.isfinite(best.mu_peak) and best.K.nstates:
        _polish_best(best, P, blocks, w, nmeas, ncon, polish_rounds, t_start, progress)
    best.converged = best.mu_peak < 1.0
    best.seconds = time.perf_counter() - t_start
    best.stop_reason = stop_reason
    return best


@dataclass(frozen=True)
class _Cand:
    """A candidate K step: its name, the scaling, its HinfResult and the bound it must meet
    (max σ̄(D M D⁻¹) over the grid of the incumbent K's loop in that scaling: the incumbent is
    a controller with that scaled peak, so an H∞ step that does worse has failed)."""

    name: str
    fits: list
    res: HinfResult
    bound: float


class _KStep:
    """The K step (H∞ on the scaled plant) and the comparison of candidate scalings by γ."""

    def __init__(self, P, blocks, nmeas, ncon, gamma_rel, gamma_tol, w, reject_tol):
        self.P, self.blocks, self.nmeas, self.ncon = P, blocks, nmeas, ncon
        self.gamma_rel, self.gamma_tol = gamma_rel, gamma_tol
        self.w, self.reject_tol = w, reject_tol
        self.rejected: list[dict] = []
        self.failed: list[_Cand] = []  # the rejected steps, in the order of ``rejected``

    def step(self, fits, hint=None):
        Pd = _scale_plant(self.P, fits, self.blocks, self.nmeas, self.ncon)
        return hinf(
            Pd,
            self.nmeas,
            self.ncon,
            gamma_rel=self.gamma_rel,
            rtol=self.gamma_tol,
            gamma_hint=hint,
        )

    def consider(self, cand, name, fits, M):
        """The better (smaller γ) of ``cand`` and the K step of this scaling; a scaling that is
        infeasible at the incumbent's γ_opt is dismissed with one SB10AD call, and a K step
        whose scaled closed loop ‖D F_l(P, K) D⁻¹‖∞ exceeds the bound of the scaling (the
        current loop M in it) by more than ``reject_tol`` is rejected and logged."""
        bound = _bound(M, fits, self.blocks, self.w)
        try:
            if cand is not None:
                Pd = _scale_plant(self.P, fits, self.blocks, self.nmeas, self.ncon)
                if _try(Pd, self.nmeas, self.ncon, cand.res.gamma_opt) is None:
                    return cand
            r = self.step(fits, None if cand is None else cand.res.gamma_opt)
        except ValueError:
            return cand
        if not r.norm <= bound * (1.0 + self.reject_tol):
            self.rejected.append(
                {
                    "step": name,
                    "gamma": r.gamma,
                    "norm": r.norm,
                    "bound": bound,
                    "d_orders": [f.order for f in fits[:-1]],
                }
            )
            self.failed.append(_Cand(name, fits, r, bound))
            return cand
        if cand is None or r.gamma < cand.res.gamma:
            return _Cand(name, fits, r, bound)
        return cand


def _loop_mu(P, K, blocks, w, nmeas, ncon):
    """µ peak of F_l(P, K) over the grid (inf for an unstable loop)."""
    cl = lft_lower(P, K, nmeas, ncon)
    if cl.nstates and np.max(np.linalg.eigvals(np.asarray(cl.A)).real) >= 0:
        return float("inf")
    return float(mu_upper_bound(freqresp(cl, w), blocks)[0].max())


def _fit_all(w, d, weight, d_order, tol):
    """Fits of every block's scale but the last (the reference, d = 1)."""
    nb = d.shape[1]
    out = [fit_scale(w, d[:, i], max_order=d_order, weight=weight, tol=tol) for i in range(nb - 1)]
    return out + [ScaleFit.constant(1.0)]


def _bound(M, fits, blocks, w):
    """max over the grid of σ̄(D M D⁻¹) with the rational scaling ``fits``."""
    return float(_scaled_sigma(M, _log_scales(fits, w), blocks)[0].max())


def _polish_best(best, P, blocks, w, nmeas, ncon, rounds, t_start, progress):
    """The final joint K–D polish of :func:`dk_iteration` (``polish=True``), in place."""
    from .polish import polish_statespace

    t0 = time.perf_counter()
    wp = np.logspace(np.log10(w.min()), np.log10(w.max()), 2 * w.size)
    try:
        K, _ = polish_statespace(P, best.K, blocks, wp, nmeas=nmeas, ncon=ncon, rounds=rounds)
    except ValueError:  # e.g. a defective controller A: keep the D-K controller
        K = best.K
    mu, d = closed_loop_mu(P, K, blocks, w, nmeas=nmeas, ncon=ncon)
    peak = float(mu.max())
    gained = peak < best.mu_peak
    if gained:
        best.K, best.mu_peak, best.mu, best.d_scales = K, peak, mu, d
    entry = {
        "iteration": len(best.history) + 1,
        "gamma": np.nan,
        "gamma_opt": np.nan,
        "mu_peak": peak,
        "order": K.nstates,
        "bound_before": np.nan,
        "bound_after": np.nan,
        "fit_fallback": False,
        "d_orders": [],
        "step": "polish" if gained else "polish (no gain)",
        "next_gamma": np.nan,
        "best_mu": best.mu_peak,
        "seconds": time.perf_counter() - t0,
        "elapsed": time.perf_counter() - t_start,
    }
    best.history.append(entry)
    if progress:
        print(
            f"D-K polish: mu_peak = {peak:.4f}  K order = {K.nstates:2d}  "
            f"({'kept' if gained else 'not kept'}, {entry['seconds']:.2f} s)",
            flush=True,
        )
