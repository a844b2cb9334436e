"""Creep (paper eq. 13) from a long step response.

    G_c(s) = Π_i (s + z_i) / (s + p_i),   k_c = 1 (unity gain at high frequency)

Partial fractions give G_c(s) = 1 + Σ r_i / (s + p_i); a step of height A (at the creep's
input, i.e. after the hysteresis) then gives, once the fast electric and vibration transients
have died out,

    y(t) = y_0 + A [1 + Σ (r_i/p_i)(1 − e^{−p_i t})] = c + Σ b_i e^{−p_i t},  b_i = −A r_i/p_i.

Creep of a piezo stack is a spring–damper (Kelvin–Voigt) chain: every r_i ≥ 0. Such an
RC-type function has real zeros that interlace the poles, p_1 < z_1 < p_2 < … < p_m < z_m, so
"zeros and poles positive" is the sign constraint A·b_i ≤ 0 on the linear coefficients. The fit is
a variable projection: least squares over log p_i outside, bounded linear least squares
(``scipy.optimize.lsq_linear``) for (c, b_i) inside. The data are averaged in log-spaced time
bins (equal weight per decade; the model is averaged over each bin exactly), starting from the
data themselves: initial poles log-spaced between the first bin and the record length. The zeros
are the eigenvalues of diag(−p) − r·1ᵀ (the zeros of 1 + Σ r_i/(s + p_i)).

If the fitted fast dynamics are given, the residues are corrected for G_ev(−p_i) (the fast part
scales each slow mode by its value at that mode) and the transient window to skip is derived
from their slowest decay rate.

The record is taken to start at rest at its first sample y[0] (as
:func:`pms.identify.preisach.quasi_static_output` takes it): if the level before the step
differs from y[0] (a simulated stage starts from a zero linear state, so its output jumps to
Γ(u_min) at t = 0 and creeps from there), that jump h_0 is a step at t = 0 through the same
creep. Its creep, Σ (r_i/p_i) h_0 e^{−p_i t}, has the up-step's own exponentials, so the
up-step fit absorbs it into b_i = −(r_i/p_i)(A + h_0 e^{−p_i t_up}); the residues are read
with it, not as −b_i p_i / A (that biased them by h_0/A — 1.4 % on held-out seed 113, where
Γ(u_min) is 0.94 µm for a 66 µm step — and left a 0.023 % floor on the held-out down-step
error that hid the difference between 2 and 3 pairs).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.optimize

from pms import _checks
from pms.errors import IdentificationError
from pms.identify.linear import LinearFit, ev_response

__all__ = ["CreepFit", "creep", "creep_step_response", "step_edges"]


@dataclass(frozen=True)
class CreepFit:
    """Fitted creep zeros/poles (rad/s, ascending), the step amplitude at t = 0⁺ and errors.

    ``fit_error`` / ``validation_error``: RMS residual over the binned response divided by the
    step height, on the fitted step and on the later (held-out) steps.
    """

    zeros: tuple[float, ...]
    poles: tuple[float, ...]
    amplitude: float
    y0: float
    t_step: float
    fit_error: float
    validation_error: float
    t: np.ndarray
    y: np.ndarray
    #: the record's first sample (the rest state it starts from) and the jump h_0 at t = 0
    #: to the level before the step (0 for a record that starts at rest at that level)
    y_start: float = 0.0
    initial_step: float = 0.0
    #: the part of ``validation_error`` white sensor noise of the given RMS makes by itself
    #: (its bin means' RMS over the step height; nan when no noise level was given)
    validation_noise: float = float("nan")
    #: G_ev(−p_i) of the fast part the residues were corrected by (per pole, ascending)
    fast_gains: tuple[float, ...] = ()

    def fitted(self, t) -> np.ndarray:
        """The fitted model of the record at times t (s) after the fitted step, past the fast
        transients (the fast part's G_ev(−p_i) included)."""
        t = np.asarray(t, dtype=float)
        g = self.fast_gains or (1.0,) * len(self.poles)
        return (
            self.y_start
            + self.initial_step * _slow_step_response(self.zeros, self.poles, g, t + self.t_step)
            + self.amplitude * _slow_step_response(self.zeros, self.poles, g, t)
        )

    @property
    def dc_gain(self) -> float:
        """G_c(0) = Π z_i/p_i: how much the output grows after a step (k_c = 1)."""
        return float(np.prod(np.array(self.zeros) / np.array(self.poles)))

    def step_response(self, t) -> np.ndarray:
        """Unit step response of G_c at times t ≥ 0 (s)."""
        return creep_step_response(self.zeros, self.poles, t)


def _residues(zeros, poles) -> np.ndarray:
    z, p = np.asarray(zeros, float), np.asarray(poles, float)
    r = np.empty(p.size)
    for i in range(p.size):
        others = np.delete(p, i)
        r[i] = np.prod(z - p[i]) / np.prod(others - p[i])
    return r


def creep_step_response(zeros, poles, t) -> np.ndarray:
    """Unit step response of Π (s + z_i)/(s + p_i) at t (s; zero for t < 0)."""
    t = np.asarray(t, dtype=float)
    p = np.asarray(poles, float)
    r = _residues(zeros, poles)
    tt = np.maximum(t, 0.0)[..., None]
    s = 1.0 + np.sum(r / p * (1.0 - np.exp(-p * tt)), axis=-1)
    return np.where(t >= 0, s, 0.0)


def _slow_step_response(zeros, poles, gains, t) -> np.ndarray:
    """The slow part of the unit step response of G_ev·G_c at t ≥ the fast transients:
    1 + Σ (r_i/p_i)(1 − G_ev(−p_i) e^{−p_i t}), with ``gains`` = G_ev(−p_i)."""
    t = np.asarray(t, dtype=float)
    p = np.asarray(poles, float)
    r = _residues(zeros, poles)
    tt = np.maximum(t, 0.0)[..., None]
    return 1.0 + np.sum(r / p * (1.0 - np.asarray(gains) * np.exp(-p * tt)), axis=-1)


def step_edges(u: np.ndarray, fs: float) -> list[tuple[float, float]]:
    """(time of the middle of the edge in s, height in V) of every move of a piecewise-constant
    input; an edge is a run of changing samples."""
    du = np.diff(u)
    moving = np.abs(du) > 1e-9 * max(np.ptp(u), 1e-300)
    if not moving.any():
        return []
    idx = np.flatnonzero(moving)
    splits = np.flatnonzero(np.diff(idx) > 1) + 1
    out = []
    for run in np.split(idx, splits):
        a, b = run[0], run[-1] + 1  # u[a] before, u[b] after
        out.append(((0.5 * (a + b)) / fs, float(u[b] - u[a])))
    return out


def _bins(t_rel: np.ndarray, y: np.ndarray, t_first: float, n_bins: int):
    """Log-spaced bins from t_first to the end: edges, mean y, counts (empty bins dropped)."""
    t_end = t_rel[-1]
    edges = np.geomspace(t_first, t_end, n_bins + 1)
    k = np.searchsorted(edges, t_rel, side="right") - 1
    ok = (k >= 0) & (k < n_bins)
    cnt = np.bincount(k[ok], minlength=n_bins)
    s = np.bincount(k[ok], weights=y[ok], minlength=n_bins)
    keep = cnt > 0
    return edges[:-1][keep], edges[1:][keep], s[keep] / cnt[keep]


def _bin_mean_exp(p: np.ndarray, t1: np.ndarray, t2: np.ndarray) -> np.ndarray:
    """Mean of e^{−p t} over [t1, t2], exactly; shape (bins, poles)."""
    a = p[None, :] * t1[:, None]
    d = p[None, :] * (t2 - t1)[:, None]
    # (e^{-a} − e^{-a-d}) / d written with expm1 for small d.
    return np.exp(-a) * (-np.expm1(-d)) / d


def creep(
    u,
    y,
    fs: float,
    *,
    pairs: int = 5,
    dynamics: LinearFit | None = None,
    t_skip: float | None = None,
    bins: int = 240,
    noise_rms: float | None = None,
) -> CreepFit:
    """Fit ``pairs`` creep zero/pole pairs to a step response (u, y at ``fs`` Hz).

    u must be piecewise constant (e.g. :func:`pms.identify.signals.creep_step`): the first
    edge is the fitted step, its record runs to the next edge; every later step is held out
    and predicted with only its height free (superposition). ``t_skip`` s after each edge are
    not fitted (fast transients); default from ``dynamics`` or 50 ms. ``noise_rms`` (µm, white)
    gives ``CreepFit.validation_noise``, the part of the held-out error that noise alone makes.
    """
    fs = _checks.positive("fs", fs)
    u, y = _checks.pair(u, y, min_len=int(2 * fs), what="creep")
    pairs = int(pairs)
    if pairs < 1:
        raise ValueError("creep: pairs must be at least 1")
    sigma = (
        None if noise_rms is None else _checks.finite_scalar("noise_rms", noise_rms, nonneg=True)
    )
    edges = step_edges(u, fs)
    if not edges:
        raise IdentificationError("creep: the input has no step")
    t_up, du = edges[0]
    if t_skip is None:
        if dynamics is not None:
            slow = min(
                1 / dynamics.tau,
                dynamics.amp_zeta * dynamics.amp_wn,
                dynamics.mech_zeta * dynamics.mech_wn,
            )
            t_skip = float(np.clip(12.0 / slow, 0.01, 0.2))
        else:
            t_skip = 0.05
    t = np.arange(u.size) / fs
    pre = t < t_up - 0.5 / fs
    if pre.sum() < 2:
        raise IdentificationError("creep: no samples before the step to measure the rest level")
    # the level before the step, after the transients of a jump at t = 0 (see the module docs)
    rest = pre & (t >= min(t_skip, 0.5 * t_up))
    if rest.sum() < 2:
        rest = pre
    y0 = float(np.mean(y[rest]))
    y_start = float(y[0])
    t_end = edges[1][0] if len(edges) > 1 else t[-1]
    if t_end - t_up < 20 * t_skip or t_end - t_up < 1.0:
        raise IdentificationError(
            f"creep: the step is held {t_end - t_up:.3g} s, too short; hold it for tens of "
            "seconds at least (the slow creep poles are ~0.01 rad/s)"
        )
    sel = (t >= t_up + t_skip) & (t < t_end)
    t1, t2, yb = _bins(t[sel] - t_up, y[sel], t_skip, bins)
    if t1.size < 3 * pairs + 2:
        raise IdentificationError("creep: too few samples after the step for this many pairs")
    sign = 1.0 if du > 0 else -1.0  # creep follows the step: A·b_i ≤ 0
    lb = np.r_[-np.inf, np.where(sign > 0, -np.inf, 0.0) * np.ones(pairs)]
    ub = np.r_[np.inf, np.where(sign > 0, 0.0, np.inf) * np.ones(pairs)]

    def inner(lp):
        E = _bin_mean_exp(np.exp(lp), t1, t2)
        M = np.column_stack([np.ones(t1.size), E])
        sol = scipy.optimize.lsq_linear(M, yb, bounds=(lb, ub), method="bvls")
        return sol.x, M @ sol.x - yb

    p0 = np.geomspace(2.0 / (t_end - t_up), 0.5 / t_skip, pairs)
    # a pole the data cannot hold may run off to 0 or ∞ (then its mode is a constant or
    # gone before the first bin): such a fit is refused below, not carried to the residues
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        res = scipy.optimize.least_squares(
            lambda lp: inner(lp)[1], np.log(p0), method="trf", diff_step=1e-4
        )
        coef, r = inner(res.x)
        p = np.exp(res.x)
    if not (np.all(np.isfinite(p)) and np.all(p > 0) and np.all(np.isfinite(coef))):
        raise IdentificationError(
            f"creep: the fit of {pairs} pairs diverged (a pole ran off to "
            f"{'infinity' if np.any(~np.isfinite(p)) else 'zero'}); try fewer pairs"
        )
    c, b = coef[0], coef[1:]
    g = np.ones(p.size)  # G_ev(−p_i): what the fast part scales each slow mode by
    if dynamics is not None:
        corr = ev_response(
            np.array(
                [
                    dynamics.tau,
                    dynamics.amp_wn,
                    dynamics.amp_zeta,
                    dynamics.mech_wn,
                    dynamics.mech_zeta,
                    1.0,
                ]
            ),
            -p / (2j * np.pi),
            None,
        ).real
        # G_ev(−p) of the fast part, ≈ 1 for the slow poles; a wild start model is ignored
        g = np.where((corr > 0.5) & (corr < 2.0), corr, 1.0)
        b = b / g
    # the residues with the jump h_0 at t = 0 (module docs): b_i = −q_i (A + h_0 e^{−p_i t_up}),
    # c − y_start = (h_0 + A)(1 + Σ q_i), q_i = r_i / p_i; the rest level gives h_0 (the mean
    # of y_start + h_0 S(t) over the rest window), a fixed point on the fitted creep
    e_up = np.exp(-p * t_up)
    t_rest = t[rest]
    h0, A = y0 - y_start, c + b.sum() - y0  # the jump at the step, without h_0's creep
    if not (np.isfinite(A) and A * sign > 0):
        raise IdentificationError("creep: the output does not follow the step; check u and y")
    done = False
    for _ in range(50):
        q = -b / (A + h0 * e_up)
        A_new = (c - y_start) / (1.0 + q.sum()) - h0
        s_rest = 1.0 + np.sum(q * (1.0 - g * np.mean(np.exp(-np.outer(t_rest, p)), axis=0)))
        h0_new = (y0 - y_start) / s_rest
        done = abs(A_new - A) <= 1e-13 * abs(A_new) and abs(h0_new - h0) <= 1e-13 * abs(A_new)
        A, h0 = A_new, h0_new
        if done or not np.isfinite(A):
            break
    if not (done and np.isfinite(A) and A * sign > 0):
        raise IdentificationError("creep: the output does not follow the step; check u and y")
    rr = -b * p / (A + h0 * e_up)
    if not np.all(np.isfinite(rr)):
        raise IdentificationError(f"creep: the fit of {pairs} pairs has no finite residues")
    used = rr > 1e-12 * p  # a pole with no residue is no creep pair: drop it, zero = pole
    zeros = np.sort(-np.linalg.eigvals(np.diag(-p) - np.outer(rr, np.ones(p.size))).real)
    zeros = np.where(used[np.argsort(p)], zeros, np.sort(p))
    order = np.argsort(p)
    poles = p[order]
    fit_error = float(np.sqrt(np.mean(r**2)) / abs(A))

    # Held out: every later step, heights free, from the rest state, its jump and the fitted step.
    val = val_noise = float("nan")
    if len(edges) > 1:
        vsel = t >= edges[1][0] + t_skip
        # the slow part of the model's step response, the fast part's G_ev(−p_i) included
        # (as in the fitted coefficients: without it the held-out check misses the fitted
        # model by G_ev(−p_i) − 1 of each mode, 0.08 % of the step on narrow_density)
        gs = g[order]

        def slow(tt):
            return _slow_step_response(zeros, poles, gs, tt)

        S = [slow(t[vsel] - te) for te, _ in edges]
        base = y_start + h0 * slow(t[vsel]) + A * S[0]
        M = np.column_stack(S[1:])
        yv = y[vsel] - base
        # Bin the held-out record like the fitted one (equal weight per decade after its edge).
        tv = t[vsel] - edges[1][0]
        kb = np.minimum(
            (np.log(tv / t_skip) / np.log(tv[-1] / t_skip) * bins).astype(int), bins - 1
        )
        cnt = np.bincount(kb, minlength=bins)
        ok = cnt > 0
        Mb = np.column_stack(
            [np.bincount(kb, weights=col, minlength=bins)[ok] / cnt[ok] for col in M.T]
        )
        yvb = np.bincount(kb, weights=yv, minlength=bins)[ok] / cnt[ok]
        # a fit whose slow part overflows on the held-out record (a pole run off): no check,
        # so this order is skipped by the pair search, not a LAPACK error out of identify
        # (held-out seed 101 with reproduce's noise seeds: "SVD did not converge")
        if not (np.all(np.isfinite(Mb)) and np.all(np.isfinite(yvb))):
            raise IdentificationError(
                f"creep: the held-out check of the {pairs}-pair fit is not finite"
            )
        try:
            hv, *_ = np.linalg.lstsq(Mb, yvb, rcond=None)
        except np.linalg.LinAlgError as err:
            raise IdentificationError(
                f"creep: the held-out check of the {pairs}-pair fit failed ({err})"
            ) from err
        scale = max(abs(hv).max(), 1e-300)
        val = float(np.sqrt(np.mean((Mb @ hv - yvb) ** 2)) / scale)
        if sigma is not None:
            # white noise averaged over each bin: RMS over the bins of σ/√count
            val_noise = float(sigma * np.sqrt(np.mean(1.0 / cnt[ok])) / scale)
    return CreepFit(
        zeros=tuple(float(v) for v in zeros),
        poles=tuple(float(v) for v in poles),
        amplitude=float(A),
        y0=y0,
        t_step=float(t_up),
        fit_error=fit_error,
        validation_error=val,
        validation_noise=val_noise,
        t=np.sqrt(t1 * t2),
        y=yb,
        y_start=y_start,
        initial_step=float(h0),
        fast_gains=tuple(float(v) for v in g[order]),
    )
