"""The model error as the synthesis sees it: a multiplicative weight W_m(jω) on G.

Identification reports the relative error of the identified linear part, |G_true/G_model − 1|,
on a frequency grid; :func:`model_error_bound` turns such an envelope into the weight the
µ-synthesis needs, a stable, minimum-phase, low-order ``control.TransferFunction`` W_m with
|W_m(jω)| ≥ margin · rel_err(ω) at every point of the grid, so that

    y = G (1 + W_m Δ_m) Γ(u),   |Δ_m(jω)| ≤ 1,

covers every G_true whose error lies under the envelope (DESIGN.md, "Model error, as the
synthesis sees it"). :func:`standin_model_error` is the development stand-in for what
identification will give: the envelope of an identified-like error (a few per cent, a delay
mis-estimated by a fraction of a sample, every mode's frequency a per cent off).
"""

from __future__ import annotations

import control
import numpy as np
from scipy.linalg import matrix_balance
from scipy.optimize import least_squares

from .dk import ScaleFit, _bounds, _logmag, fit_scale, freqresp
from .hinf import as_statespace

__all__ = [
    "delay_pade",
    "design_G",
    "design_model_error",
    "fast_pade",
    "model_error_bound",
    "standin_model_error",
]


def model_error_bound(
    f_hz,
    rel_err,
    *,
    order: int = 2,
    margin: float = 1.2,
    floor: float = 1e-3,
) -> control.TransferFunction:
    """A stable minimum-phase weight W_m(s) of at most ``order`` poles bounding ``rel_err``.

    Parameters
    ----------
    f_hz : 1-D array of frequencies (Hz, positive, increasing), the grid of the envelope.
    rel_err : 1-D array, |G_true/G_model − 1| (or any bound of it) at ``f_hz``; ≥ 0.
    order : number of (real) poles and zeros of W_m (biproper: W_m is flat beyond the fitted
        band, so the bound extends to all higher frequencies at its last level).
    margin : |W_m| ≥ margin · rel_err on the grid (the fit is shifted up until it holds).
    floor : the envelope is raised to at least ``floor`` (a zero error is never claimed).

    The log-magnitude of the (floored, margin-scaled) envelope is fitted with real poles and
    zeros in the left half plane (:func:`pms.synthesis.fit_scale`, the D-scale fitter: stable
    and minimum phase by construction), weighted towards the peaks, and the gain is then raised
    so that the bound holds at every grid point. Returns the TransferFunction; raises
    ValueError on a bad grid or envelope.
    """
    f = np.asarray(f_hz, float)
    e = np.asarray(rel_err, float)
    if f.ndim != 1 or f.size < 2 or f.shape != e.shape:
        raise ValueError("f_hz and rel_err must be 1-D arrays of the same length (≥ 2)")
    if not (np.all(np.isfinite(f)) and np.all(f > 0) and np.all(np.diff(f) > 0)):
        raise ValueError("f_hz must be positive, finite and increasing")
    if not (np.all(np.isfinite(e)) and np.all(e >= 0)):
        raise ValueError("rel_err must be finite and ≥ 0")
    if not (isinstance(order, (int, np.integer)) and order >= 0):
        raise ValueError(f"order must be a non-negative integer, got {order!r}")
    if not (np.isfinite(margin) and margin >= 1):
        raise ValueError(f"margin must be ≥ 1, got {margin!r}")
    w = 2 * np.pi * f
    target = margin * np.maximum(e, floor)
    # start: the D-scale fitter (least squares on log|·|), then an upper-envelope refinement:
    # the same parameters, undershoot penalised 30× more than overshoot, so the final upward
    # shift (which makes the bound hold everywhere) adds little
    fit = fit_scale(w, target, max_order=int(order), weight=None, tol=0.0)
    n = fit.order
    lt = np.log(target)
    lo, hi = np.log(w.min() / 100.0), np.log(w.max() * 100.0)
    lb, ub = _bounds(n, lo, hi)

    def resid(th):
        r = _logmag(th, w, n) - lt
        return np.where(r < 0, 30.0 * r, r)

    th0 = np.clip(fit.theta, lb + 1e-9, ub - 1e-9)
    th = least_squares(resid, th0, bounds=(lb, ub), max_nfev=400 * (n + 1)).x
    if np.max(lt - _logmag(th, w, n)) > np.max(lt - _logmag(th0, w, n)) + 0.5:
        th = th0
    th = th.copy()
    th[0] += max(float(np.max(lt - _logmag(th, w, n))), 0.0) + 1e-9
    sf = ScaleFit.from_theta(th, n)
    return control.tf(sf.num, sf.den)


def design_G(
    model, pade_order: int = 2, *, creep: bool = False, delay: bool = True
) -> control.StateSpace:
    """The rational G the synthesis designs on when a model error is given: G_e · G_v · G_m
    times a Padé approximant of the model's delay; with ``creep`` also the creep G_c in front
    (G_c · G_e · G_v · G_m · Padé, ``model.G()`` with the Padé), else none (a slow
    unity-high-frequency gain change that the integral action removes and W_m must cover).

    With ``creep`` it is built as a series connection of well-scaled sections (each creep pair
    (s + z)/(s + p) = 1 + (z − p)/(s + p), the RC pole and every second-order mode in the
    scaled form ẋ₁ = ω x₂, ẋ₂ = −ω x₁ − 2ζω x₂ + ω u, the Padé balanced), not from the product
    polynomial, whose companion form spans the poles' 8–9 decades (‖B‖ 1e-6 against ‖C‖ 1e5):
    SB10AD's Riccati solutions on the D-scaled plant failed on that (identified
    two_modes_disturbed, 5 creep pairs: γ 11 for a scaling whose bound was 1.19).
    ``delay=False`` leaves the Padé out (the synthesis plant of a sub-sample delay,
    :func:`fast_pade`)."""
    has_delay = bool(delay and getattr(model, "delay", 0.0))
    if not (creep and getattr(model, "creep_zeros", ())):
        g = model.G_ev() * model.G_m()
        if has_delay:
            g = g * delay_pade(model.delay, pade_order)
        return as_statespace(g, "design G")
    parts = [
        control.ss([[-p]], [[1.0]], [[z - p]], [[1.0]])
        for z, p in zip(model.creep_zeros, model.creep_poles)
    ]
    if getattr(model, "tau", 0.0):
        parts.append(control.ss([[-1.0 / model.tau]], [[1.0 / model.tau]], [[1.0]], [[0.0]]))
    modes = [(model.amp_wn, model.amp_zeta, 1.0), (model.mech_wn, model.mech_zeta, model.gain)]
    modes += [(wn, z, 1.0) for wn, z in model.extra_modes]
    for wn, z, k in modes:
        parts.append(
            control.ss([[0.0, wn], [-wn, -2.0 * z * wn]], [[0.0], [wn]], [[k, 0.0]], [[0.0]])
        )
    if has_delay:
        pd = control.ss(delay_pade(model.delay, pade_order))
        _, (sc, _) = matrix_balance(np.asarray(pd.A, float), permute=False, separate=True)
        parts.append(
            control.ss(
                np.asarray(pd.A) * sc[None, :] / sc[:, None],
                np.asarray(pd.B) / sc[:, None],
                np.asarray(pd.C) * sc[None, :],
                pd.D,
            )
        )
    g = parts[0]
    for q in parts[1:]:
        g = control.series(g, q)
    return as_statespace(g, "design G")


def design_model_error(
    model, W_m, *, order: int = 6, f_hz=None, pade_order: int = 2, creep: bool = False
):
    """A W_m relative to :func:`design_G` from one relative to the whole model.

    Identification's W_m bounds |Ĝ/G − 1| with Ĝ = ``model.G()``·e^{−s·delay}: the creep and
    the exact delay are in the model it is relative to, while the synthesis designs on
    G_d = :func:`design_G` (a Padé for the delay; the creep only with ``creep``). The stage is
    then G_d · r · (1 + W_m Δ), r = G_c·e^{−s·delay}/Padé (r = e^{−s·delay}/Padé with
    ``creep``: only the Padé's error, all-pass, |r| = 1), i.e. G_d (1 + δ) with
    |δ| ≤ |r − 1| + |r|·|W_m| on every frequency; that envelope (0.001 Hz – 10 MHz, 600 points,
    the proof grid's range and beyond) is bounded by :func:`model_error_bound` (margin 1).
    With ``creep``: W_m itself without a delay; else r is taken from the Padé's polynomials
    (not a ratio of two realisations' responses, which loses every digit above ~100 kHz),
    |r − 1| as its running maximum and as 2 from ωτ = π on (where it oscillates faster than any
    grid), and the tightest fit of 1 … ``order`` poles is kept (one of the full order alone can
    end far above a smooth envelope). Without ``creep`` (one fit of ``order``, as before) the
    creep's whole slow gain change (8–17 % below 1 Hz on the bench family, against an
    identified error of ≤ 0.25 % there) is counted as model error. Returns the
    TransferFunction."""
    f = np.logspace(-3, 7, 600) if f_hz is None else np.asarray(f_hz, float)
    W = as_statespace(W_m, "W_m")
    if W.ninputs != 1 or W.noutputs != 1:
        raise ValueError("W_m must be a SISO weight")
    delay = float(getattr(model, "delay", 0.0) or 0.0)
    if not creep:
        # the conversion of the creep-free plant as it was (the designs it gave are candidates
        # of design_feedback's synthesis_creep=(True, False), reproduced exactly)
        w = 2 * np.pi * f
        g_d = freqresp(design_G(model, pade_order), w)[:, 0, 0]
        g_t = freqresp(as_statespace(model.G(), "model.G()"), w)[:, 0, 0]
        r = g_t * np.exp(-1j * w * delay) / g_d
        env = np.abs(r - 1.0) + np.abs(r) * np.abs(freqresp(W, w)[:, 0, 0])
        return model_error_bound(f, env, order=order, margin=1.0)
    if not delay:
        return control.tf(W)  # G_d is model.G() itself: nothing to add
    w = 2 * np.pi * f
    # r from the factors themselves (the ratio of two realisations' responses loses every
    # digit above ~100 kHz, where G is ~1e-20)
    s = 1j * w
    r = np.exp(-s * delay)
    if delay:
        num, den = control.pade(delay, int(pade_order))
        r = r * np.polyval(den, s) / np.polyval(num, s)
    err = np.maximum.accumulate(np.abs(r - 1.0))  # the Padé's error: rising until ωτ = π
    # above ωτ = π, |r − 1| oscillates between 0 and |r| + 1 (the Padé tends to 1, e^{−jωτ}
    # does not), faster than any log grid samples it: take that bound there
    fast = w * delay >= np.pi
    err[fast] = np.abs(r[fast]) + 1.0
    env = err + np.abs(r) * np.abs(freqresp(W, w)[:, 0, 0])
    # the tightest of the fits of 1 … ``order`` poles (mean log-excess over the envelope; each
    # bounds it on the grid): one of the full order alone can end far above a smooth envelope
    # (W_m of the identified narrow_density with the creep in G_d: 6.2 % where it is 0.55 %)
    best, best_excess = None, np.inf
    for n in range(1, int(order) + 1):
        Wn = model_error_bound(f, env, order=n, margin=1.0)
        excess = float(np.mean(np.log(np.abs(freqresp(as_statespace(Wn), w)[:, 0, 0]) / env)))
        if excess < best_excess - 1e-3:
            best, best_excess = Wn, excess
    return best


def delay_pade(delay: float, pade_order: int = 2) -> control.TransferFunction:
    """The Padé approximant of e^{−s·delay} that :func:`design_G` uses (all-pass)."""
    num, den = control.pade(float(delay), int(pade_order))
    return control.tf(num, den)


def fast_pade(model, ratio: float = 100.0, pade_order: int = 2) -> bool:
    """True when the Padé of ``model``'s delay in :func:`design_G` has poles more than ``ratio``
    times faster than every pole of the rest of G (G_e·G_v·G_m).

    Such a delay is far below a sample (identification reports e.g. 0.19 µs where the stage has
    none) and its Padé poles (≈ 3.5/delay rad/s) are the fastest dynamics of the plant by
    decades: they spread the eigenvalues of the generalised plant over 11 decades with the
    integral weight's pole at −1e-4 rad/s, and SB10AD then returns controllers that violate the
    γ it was asked for. The synthesis leaves such a Padé out and puts its error |Padé − 1| into
    the model-error cover instead (:func:`pms.synthesis.design_feedback`)."""
    d = float(getattr(model, "delay", 0.0) or 0.0)
    if d <= 0:
        return False
    rest = as_statespace(model.G_ev() * model.G_m(), "G_e G_v G_m")
    w_rest = float(np.max(np.abs(np.linalg.eigvals(np.asarray(rest.A))))) if rest.nstates else 1.0
    pade = control.ss(delay_pade(d, pade_order))
    w_pade = float(np.min(np.abs(np.linalg.eigvals(np.asarray(pade.A)))))
    return w_pade > ratio * w_rest


def standin_model_error(
    model,
    *,
    fs: float = 20_000.0,
    level: float = 0.03,
    delay_samples: float = 0.25,
    mode_error: float = 0.01,
    f_hz=None,
    G_design=None,
):
    """An identified-like relative error envelope of ``model``'s G (development stand-in).

    What identification of a stage like ``model`` would get wrong, as a bound on
    |G_true/G_design − 1| over ``f_hz`` (default 0.01 Hz – 100 kHz, 400 points):

    * ``level`` (3 %) everywhere: gain and shape errors of the fit;
    * the creep (G_design has none; |G_c − 1| is its slow, ≤ 20 % gain error);
    * the delay mis-estimated by ±``delay_samples`` samples at ``fs`` (|e^{−jωΔ} − 1|) and the
      Padé approximant's own error when the model has a delay;
    * every second-order mode (amplifier, mechanics, ``extra_modes``) with its natural
      frequency ±``mode_error`` off (|G_mode(ω(1 ± ε))/G_mode − 1|, the worse sign).

    The terms are added (a bound of the combined error to first order). Returns
    (f_hz, rel_err); fit it with :func:`model_error_bound`.
    """
    f = np.logspace(-2, 5, 400) if f_hz is None else np.asarray(f_hz, float)
    w = 2 * np.pi * f
    s = 1j * w
    Gd = design_G(model) if G_design is None else as_statespace(G_design)
    g_design = freqresp(Gd, w)[:, 0, 0]
    g_true = freqresp(as_statespace(model.G()), w)[:, 0, 0] * np.exp(-s * model.delay)
    err = np.abs(g_true / g_design - 1.0) + level
    err += np.abs(np.exp(-s * delay_samples / fs) - 1.0)
    modes = [(model.amp_wn, model.amp_zeta), (model.mech_wn, model.mech_zeta)]
    modes += list(model.extra_modes)

    def so(wn, z):
        return wn**2 / (s * s + 2 * z * wn * s + wn**2)

    for wn, z in modes:
        base = so(wn, z)
        err += np.maximum(
            np.abs(so(wn * (1 + mode_error), z) / base - 1.0),
            np.abs(so(wn * (1 - mode_error), z) / base - 1.0),
        )
    return f, err
