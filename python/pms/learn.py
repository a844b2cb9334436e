"""Iterative learning control (ILC) on the reference of a composite design.

    result = pms.learn(trial, design, r, *, target=None, iterations=20, model_error=None)

``trial(r_cmd) -> y_measured`` runs the design from rest on the command r_cmd (µm, as long as r,
read with the design's preview) and returns what the sensor measured. After each trial the
correction c (µm, the next command is r + c) is updated, in the frequency domain over the whole
trial (zero-padded, so the filters are non-causal with the trial as preview):

    c_{j+1} = (1 − a_j)·c_j + a_j·Q·( c_j + γ₀·L·e_j ),     e_j = target − y_j

- **L** = T̂⁻¹: the inverse of the design's closed loop r_cmd → y on its own model, linearised
  with Γ∘Γ̂⁻¹ = 1 (outer feedback at the hysteresis gain k_h):

      T̂(z) = z^p · (P·FF + L₀·F) / (1 + L₀),   L₀ = k_h·P·K   (P the ZOH model, FF = Ĝ⁻¹F,
                                                               F the prefilter, p the preview)

  (= z^p·F when P·FF = F, as the feed-forward design makes it; an outer design's inner
  feedback R, its tone terms into Γ̂⁻¹'s target, adds P·R to L₀). Where |T̂| is small (beyond F's
  band) L is capped: |Q·L| ≤ ``max_inverse_gain`` (3): nothing there to follow, and a
  command with content there costs volts through Ĝ⁻¹.
- **Convergence condition** (monotone in the 2-norm of the correction error, for every
  closed loop in the uncertainty set): the true loop is T = T̂·(1 + Δ_cl) with

      |Δ_cl| ≤ W_cl = max |T/T̂ − 1| over G = Ĝ(1 + Δ_m), |Δ_m| ≤ |W_m|,
                       Γ∘Γ̂⁻¹ = 1 + Δ_h, |Δ_h| ≤ δ_h, and the loop gain k in the sector

  (:func:`closed_loop_uncertainty`: outer variant T = z^p [P(1+Δ_m)(1+Δ_h)·FF +
  L_k(1+Δ_m)·F] / (1 + L_k(1+Δ_m)), so δ_h acts on the feed-forward path only and the loop's
  gain uncertainty is the sector; with P·FF = F the sector alone gives Δ_cl = 0, and
  Δ_cl = [(1+Δ_m)(1+Δ_h) − 1]·S_true). W_m is the multiplicative error of the linear part,
  δ_h the hysteresis-inverse mismatch (``hysteresis_error``, 0.3). Then Q(1 − γ₀LT) = Q(1 −
  γ₀(1 + Δ_cl)) and we check

      ρ = sup_ω |Q(ω)| · (|1 − γ₀| + γ₀·W_cl(ω)) ≤ rho_max (0.5) < 1.

  (Before, δ_h was put into the loop as well, 1 − |T₀|·W in the denominator: that made W_cl
  10-17 where |S| peaks, 300-700 Hz, and forced Q = 0 there.)
- **Q**: zero-phase, applied as a real spectral weight: the largest |Q| ≤ 1 meeting the
  condition at every frequency, Q = min(1, rho_max / (|1 − γ₀| + γ₀ W_cl)), smoothed by a
  running minimum then a running mean over ``smooth_hz`` (5 Hz; both keep it under the bound),
  times an 8th-order low-pass magnitude at ``lowpass_hz`` (2.5 kHz), the L cap and the
  command cap: Q ≤ ``max_command_gain`` (30) / |Ĝ⁻¹F| where a µm of command costs more than
  that at Γ̂⁻¹'s input (the feed-forward inverts the mechanics' roll-off: |Ĝ⁻¹F| is 36 at
  1.2 kHz and 370 at 1.8 kHz for the 600 Hz design on the paper model). There nm of learned
  noise were volts, dithering the hysteresis (trials measured 10-20 % above the unlearned one
  on the paper bench) and, on held-out seed 100, saturating u into a limit cycle (trials at
  1-7 µm; the sine was validated at 0.053 µm, 0.016 with the cap). Where W_cl
  grows with frequency it is a low-pass; it is also 0 where the feedback's |S| peaks (there
  the loop is not robust to the model error and nothing may be learned). ``q_hz`` forces a
  plain low-pass instead. ``LearningFilter.rho`` is the value reached.
- **Learning window**: the error is tapered in over 10 → 25 % of the trial (the start-up from
  rest: Γ̂⁻¹ leaving its reset memory, u saturating) and out over the last max(4·preview, 3 %)
  (where the preview runs out of reference); ``learn_window`` sets it.
- **Gain**: γ₀ (default 1) scales L; a_j = 1 for the first ``warmup`` (8) trials, then
  warmup/(j + 1) (j from 0): a stochastic-approximation average, so that after the warm-up the
  correction is an average over trials and the LVDT noise in it falls like 1/√j instead of
  being learned anew in every trial. The relaxation form keeps the fixed point Q(c + γ₀Le) = c
  whatever a_j is (a decreasing gain inside a leaky Q would let c decay), and the error of c
  contracts by |1 − a_j + a_j Q(1 − γ₀LT)| ≤ 1 − a_j(1 − ρ) per trial.
- **Periodic references** (``period`` = N samples, ``harmonic_hz``): the error is averaged over
  the whole periods of the learning window, one period of c is learned on the N-point grid of
  the period's harmonics (circular, exact for the periodic steady state; only the reference's
  own harmonics when ``harmonic_hz`` is given) and repeated over the trial. There L may follow
  F r where F rolls off: |Q·L| ≤ 10 (``max_inverse_gain``; 3 in the trial form).
- **Measured response** (periodic, ``measured=True``): the trials measure the trial-to-trial
  response H at each of the period's bins, ΔE = −H·ΔC between consecutive trials (E the
  period-averaged error spectrum, its variance v from the spread over the window's periods).
  Ĥ is the weighted least-squares estimate with the model as prior (T̂, weight
  1/(|T̂|·W_cl)²), brought back to the model's set |Ĥ/T̂ − 1| ≤ W_cl where it leaves it (the
  response is not linear there, e.g. u saturating). Then L = 1/Ĥ and the condition checked at
  every bin is

      |Q|·(|1 − γ₀| + γ₀·δ) ≤ rho_max,   δ = min(W_cl, confidence·σ_H/|Ĥ|)   (confidence 3)

  with σ_H the estimate's standard error: the model's bound until the trials measure H better.
  A bin never excited gets Q ≥ ``probe`` (0.25) once, to be measured. **Guard** on the
  measured error: a trial more than ``guard`` (1.3) × the best so far returns to the best
  command and halves the gain (after the first trial).
- **Trial residual** (periodic, ``trial_residual=True``): what repeats from trial to trial but
  not from period to period (an output disturbance, the start-up) is learned in the trial form
  on e minus its period average, with a running mean over the trials (a = 1/(j + 1)) since no
  period averages its noise.
- ``learn`` returns the command of the trial that measured the lowest RMS (to be validated in
  a fresh trial).

Default model error (``model_error=None``): the bench family's worst case, written as a
first-order multiplicative bound |W_m(jω)| = |(s/ω_c + 0.1)/(s/(2ω_c) + 1)|, 10 % at low
frequency, 1 at ``model_error_hz`` (default 1 kHz: two samples of delay at 20 kHz already
differ by 0.6 there, and further modes sit at 1.5–5 kHz), 2 at high frequency. Pass the
identification's W_m (a control.TransferFunction, stable, minimum-phase) instead when it exists.

The command is clipped to the design's travel (r + c inside it; rest, y = 0, counts as inside:
:func:`command_limits`), and the composite saturates u,
so u stays in [u_min, u_max]. Bad input raises :class:`pms.errors.InvalidArgument` naming what
is wrong, before any state changes.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pms.errors import InvalidArgument
from pms.lti.analysis import filter_statespace
from pms.lti.sos import sos_frequency_response

__all__ = [
    "IterativeLearning",
    "LearningFilter",
    "LearningResult",
    "closed_loop_trial",
    "command_limits",
    "default_model_error",
    "learn",
    "learning_filter",
    "plot_learning",
    "rms_spread",
]


# --------------------------------------------------------------------------- frequency responses


def _ss_response(A, B, C, D, z: np.ndarray) -> np.ndarray:
    """C (zI − A)⁻¹ B + D at the points z (batched solve)."""
    A = np.atleast_2d(np.asarray(A, float))
    n = A.shape[0]
    B = np.asarray(B, float).reshape(n, 1)
    C = np.asarray(C, float).reshape(1, n)
    D = float(np.asarray(D, float).reshape(-1)[0])
    if n == 0:
        return np.full(z.shape, D, dtype=complex)
    M = z[:, None, None] * np.eye(n)[None] - A[None]
    x = np.linalg.solve(M, np.broadcast_to(B.astype(complex), (z.size, n, 1)))
    return (C[None] @ x)[:, 0, 0] + D


def _filter_response(filt: Any, f_hz: np.ndarray, fs: float) -> np.ndarray:
    if hasattr(filt, "sos"):
        return sos_frequency_response(filt, f_hz, fs)
    A, B, C, D = filter_statespace(filt)
    return _ss_response(A, B, C, D, np.exp(2j * np.pi * f_hz / fs))


def _loop_parts(design: Any, f: np.ndarray, model: Any = None) -> dict[str, Any]:
    """The pieces of the design's loop at f: P (ZOH model), F, FF (what Γ̂⁻¹ is fed per µm of
    r_cmd), L0 (the loop at the design's gain: k_h·P·K, or P·K in the inner variant, plus P·R
    for an outer design's inner feedback R), z^p."""
    fs = float(design.fs)
    z = np.exp(2j * np.pi * f / fs)
    model = design.model if model is None else model
    if not hasattr(model, "zoh_matrices"):
        raise InvalidArgument(f"model must be a PMSModel, got {type(model).__name__}")
    P = _ss_response(*model.zoh_matrices(fs), z)
    F = _filter_response(design.prefilter, f, fs)
    if design.inverse is not None:
        FF = _filter_response(design.inverse, f, fs)
    elif design.hysteresis_inverse is not None:
        FF = F  # Γ̂⁻¹ alone gets r_f
    else:
        FF = np.zeros_like(F)
    if design.feedback is not None:
        K = _filter_response(design.feedback, f, fs)
        # inner: K (µm) passes Γ̂⁻¹ then Γ (gain 1); outer / feedback only: K (V) meets Γ (k_h)
        L0 = P * K if design.variant == "inner" else float(design.k_h) * P * K
    else:
        L0 = np.zeros_like(F)
    R = getattr(design, "inner_feedback", None)
    if R is not None:
        # the outer variant's inner feedback (its resonant tone terms, µm/µm) adds into Γ̂⁻¹'s
        # target, so it reaches y through Γ∘Γ̂⁻¹ = 1: u = Γ̂⁻¹(FF r + R e) + K e. Across the
        # hysteresis sector it meets k/k_h like K's k (the loop scales of closed_loop_uncertainty,
        # as design_composite checks its loop)
        L0 = L0 + P * _filter_response(R, f, fs)
    return {"P": P, "F": F, "FF": FF, "L0": L0, "zp": z ** int(design.preview)}


def design_loop_response(
    design: Any, f_hz: Any, model: Any = None, loop_scale: float = 1.0
) -> dict[str, np.ndarray]:
    """T̂ (r_cmd → y, preview included), S and T₀ of ``design``'s controller on ``model`` (a
    ``PMSModel``, default the design's own) at f_hz, linearised with Γ∘Γ̂⁻¹ = 1."""
    f = np.atleast_1d(np.asarray(f_hz, dtype=float))
    p = _loop_parts(design, f, model)
    L0 = loop_scale * p["L0"]
    S = 1.0 / (1.0 + L0)
    T = p["zp"] * (p["P"] * p["FF"] + L0 * p["F"]) * S
    return {"f": f, "T": T, "S": S, "T0": 1.0 - S}


def closed_loop_uncertainty(
    design: Any,
    f_hz: Any,
    w_m: np.ndarray,
    *,
    model: Any = None,
    hysteresis_error: float = 0.3,
    phases: int = 16,
) -> dict[str, np.ndarray]:
    """W_cl(f) = max |T/T̂ − 1| over the uncertainty set, and the parts it comes from.

    The true loop (r_cmd → y) with G = Ĝ(1 + Δ_m), |Δ_m| ≤ |W_m|, and Γ∘Γ̂⁻¹ = 1 + Δ_h,
    |Δ_h| ≤ δ_h (both complex discs: the hysteresis lags), the feedback meeting Γ's local
    slope k in the design's sector (outer variant) or passing Γ̂⁻¹ and Γ (inner):

        outer:  T = z^p [P(1+Δ_m)(1+Δ_h)·FF + L_k(1+Δ_m)·F] / (1 + L_k(1+Δ_m)),  L_k = k P K
        inner:  T = z^p (1+Δ_m)(1+Δ_h)[P·FF + L0·F] / (1 + L0(1+Δ_m)(1+Δ_h))

    δ_h acts on the feed-forward path (and, in the inner variant, on the loop), not on the outer
    loop, whose gain uncertainty is the sector. T/T̂ − 1 is a linear-fractional map of each Δ,
    so its largest modulus over a disc is on the disc's rim (evaluated on ``phases`` points);
    where a loop 1 + L(1+Δ) can reach 0 inside the set, W_cl = inf (no robust stability, Q = 0).
    Returns ``W_cl`` and, for the diagnosis, ``sector`` (Δ = 0: the sector alone), ``hyst``
    (δ_h alone, the design's gain) and ``model`` (W_m alone, over the sector).
    """
    f = np.atleast_1d(np.asarray(f_hz, dtype=float))
    w_m = np.broadcast_to(np.asarray(w_m, dtype=float), f.shape)
    p = _loop_parts(design, f, model)
    P, F, FF, L0, zp = p["P"], p["F"], p["FF"], p["L0"], p["zp"]
    T_hat = zp * (P * FF + L0 * F) / (1.0 + L0)
    Tsafe = np.where(np.abs(T_hat) > 1e-300, T_hat, 1.0)
    ring = np.exp(2j * np.pi * np.arange(phases) / phases)
    inner = design.variant == "inner" and design.feedback is not None
    scales = np.array([1.0]) if inner else _loop_scales(design, hysteresis_error)
    dm = np.concatenate([[0.0], ring])[None, :, None] * w_m[:, None, None]  # (f, m, 1)
    dh = np.concatenate([[0.0], ring])[None, None, :] * float(hysteresis_error)  # (1, 1, h)
    worst = np.zeros(f.size)
    parts = {"sector": np.zeros(f.size), "hyst": np.zeros(f.size), "model": np.zeros(f.size)}
    unstable = np.zeros(f.size, dtype=bool)
    for k in scales:
        Lk = (k * L0)[:, None, None]
        Pf, Ff, FFf = P[:, None, None], F[:, None, None], FF[:, None, None]
        if inner:
            g = (1 + dm) * (1 + dh)
            den = 1 + Lk * g
            num = g * (Pf * FFf + Lk * Ff)
        else:
            den = 1 + Lk * (1 + dm)
            num = Pf * (1 + dm) * (1 + dh) * FFf + Lk * (1 + dm) * Ff
        with np.errstate(divide="ignore", invalid="ignore"):
            d = np.abs(zp[:, None, None] * num / den / Tsafe[:, None, None] - 1)
        # robust stability of the loop: the rim of 1 + L(1 + Δ) must not wind round 0, i.e.
        # |1 + L| > |L|·|W| (outer; for the inner loop with the product of both discs)
        if design.feedback is not None:
            rad = w_m if not inner else (1 + w_m) * (1 + hysteresis_error) - 1
            Lk1 = k * L0
            unstable |= np.abs(1 + Lk1) <= np.abs(Lk1) * rad * (1 + 1e-9)
        d = np.where(np.isfinite(d), d, np.inf)
        worst = np.maximum(worst, d.reshape(f.size, -1).max(axis=1))
        parts["sector"] = np.maximum(parts["sector"], d[:, 0, 0])
        parts["model"] = np.maximum(parts["model"], d[:, :, 0].max(axis=1))
        if k == 1.0 or inner:
            parts["hyst"] = np.maximum(parts["hyst"], d[:, 0, :].max(axis=1))
    worst = np.where(unstable, np.inf, worst)
    return {"f": f, "W_cl": worst, "T": T_hat, **parts}


def default_model_error(f_hz: Any, *, at_one_hz: float = 1000.0) -> np.ndarray:
    """|W_m(j2πf)| of the default bound: 0.1 at low frequency, 1 at ``at_one_hz``, 2 at high."""
    f = np.asarray(f_hz, dtype=float)
    w0, winf = 0.1, 2.0
    x1 = np.sqrt((1 - w0**2) / (1 - 1 / winf**2))
    wc = 2 * np.pi * at_one_hz / x1
    s = 2j * np.pi * f
    return np.abs((s / wc + w0) / (s / (wc * winf) + 1))


def _model_error_mag(model_error: Any, f: np.ndarray, at_one_hz: float) -> np.ndarray:
    if model_error is None:
        return default_model_error(f, at_one_hz=at_one_hz)
    if callable(model_error) and not hasattr(model_error, "num"):
        w = np.abs(np.asarray(model_error(f), dtype=complex))
    else:
        try:
            w = np.abs(np.asarray(model_error(2j * np.pi * f), dtype=complex)).reshape(-1)
        except Exception as exc:
            raise InvalidArgument(
                "model_error must be a control.TransferFunction, a callable f_hz -> |W_m|, or "
                f"None; evaluating it failed: {exc}"
            ) from exc
    if w.shape != f.shape or not np.all(np.isfinite(w)):
        raise InvalidArgument("model_error must give a finite |W_m| at every frequency")
    return w


# --------------------------------------------------------------------------- the learning filter


@dataclass(frozen=True)
class LearningFilter:
    """L and Q on the rfft grid of ``n_fft`` points (n samples zero-padded), and the check."""

    n: int
    n_fft: int
    fs: float
    f: np.ndarray
    L: np.ndarray
    Q: np.ndarray
    T: np.ndarray
    W_cl: np.ndarray
    q_hz: float
    gain: float
    rho: float
    rho_max: float
    period: int | None = None
    shape: np.ndarray | None = None  # harmonics × low-pass × L cap: Q apart from the condition

    def condition(self) -> str:
        return (
            f"sup_f |Q|(|1-γ0| + γ0·W_cl) = {self.rho:.3f} ≤ {self.rho_max} "
            f"(γ0 = {self.gain}, f_Q = {self.q_hz:.0f} Hz)"
        )

    def apply(self, c: np.ndarray, e: np.ndarray, gain: float) -> np.ndarray:
        """Q·(c + gain·L·e) over the trial (zero-padded, non-causal)."""
        C = np.fft.rfft(c, self.n_fft)
        E = np.fft.rfft(e, self.n_fft)
        return np.fft.irfft(self.Q * (C + gain * self.L * E), self.n_fft)[: self.n]

    def apply_period(self, c: np.ndarray, e: np.ndarray, gain: float) -> np.ndarray:
        """Q·(c + gain·L·e) over one period (circular: the periodic steady state)."""
        P = int(self.n_fft)
        C, E = np.fft.rfft(c, P), np.fft.rfft(e, P)
        return np.fft.irfft(self.Q * (C + gain * self.L * E), P)


def learning_filter(
    design: Any,
    n: int,
    *,
    model: Any = None,
    model_error: Any = None,
    model_error_hz: float = 1000.0,
    hysteresis_error: float = 0.3,
    gain: float = 1.0,
    rho_max: float = 0.5,
    q_hz: float | None = None,
    max_inverse_gain: float | None = None,
    smooth_hz: float = 5.0,
    lowpass_hz: float | None = 2500.0,
    period: float | None = None,
    harmonic_hz: float | None = None,
    pad: int | None = None,
    max_command_gain: float | None = 30.0,
) -> LearningFilter:
    """L, Q for a trial of n samples of ``design`` (see the module doc); q_hz forces Q's corner
    (the condition is still evaluated and reported in ``rho``)."""
    fs = float(design.fs)
    if period is not None:
        if not (float(period) == int(period) and 2 <= int(period) <= n // 2):
            raise InvalidArgument(
                f"period must be a whole number of samples in [2, n/2 = {n // 2}], got {period}"
            )
        n_fft = int(period)  # the periodic steady state: one period, circular
    else:
        pad = max(1024, min(int(n), 8192)) if pad is None else int(pad)
        n_fft = 1 << int(np.ceil(np.log2(n + pad)))
    f = np.fft.rfftfreq(n_fft, 1.0 / fs)
    unc = closed_loop_uncertainty(
        design,
        f,
        _model_error_mag(model_error, f, model_error_hz),
        model=model,
        hysteresis_error=hysteresis_error,
    )
    T, W_cl = unc["T"], unc["W_cl"]
    if max_inverse_gain is None:
        # periodic: the target's own harmonics, so follow F r where F rolls off (≤ 10× |T̂|);
        # trial form: the whole band, where |T̂| is small there is mostly noise to learn
        max_inverse_gain = 10.0 if period is not None else 3.0
    Tmag = np.abs(T)
    L = np.where(Tmag > 1e-12, 1.0 / np.where(Tmag > 1e-12, T, 1.0), 0.0)
    # cap |L| where T̂ is small: beyond the loop's band there is nothing to follow
    cap = np.minimum(1.0, max_inverse_gain * Tmag)
    if max_command_gain is not None:
        if not (np.isfinite(max_command_gain) and max_command_gain > 0):
            raise InvalidArgument(f"max_command_gain must be > 0 or None, got {max_command_gain}")
        # and where a µm of command costs more than max_command_gain µm at Γ̂⁻¹'s input (the
        # feed-forward Ĝ⁻¹F inverts the mechanics' roll-off): nm of learned noise there would
        # be volts, minor loops of the hysteresis and saturation
        ff = np.abs(_loop_parts(design, f, model)["FF"])
        with np.errstate(divide="ignore"):
            cap = cap * np.minimum(1.0, float(max_command_gain) / ff)

    def rho_of(Q: np.ndarray) -> float:
        on = Q > 0  # Q = 0 where W_cl = inf (no robust stability there): nothing learned
        return float(np.max(Q[on] * (abs(1 - gain) + gain * W_cl[on]), initial=0.0))

    if q_hz is None:
        # the largest zero-phase |Q| meeting the condition at every frequency, smoothed by a
        # running minimum then a running mean of the same width (which stays below the bound)
        bound = np.minimum(1.0, rho_max / (abs(1 - gain) + gain * W_cl))
        if period is None:
            w = max(1, round(smooth_hz * n_fft / fs))
            Q = _running_mean(_running_min(bound, w), w)
            Q = np.where(Q > 1e-9, Q, 0.0) * cap  # the mean's round-off where the bound is 0
        else:  # one condition per harmonic of the period: nothing in between to smooth
            Q = bound * cap
            if harmonic_hz is not None:
                # learn only at the reference's own harmonics: other bins of the period carry
                # no reference content, and a command there changes the reversals of Γ̂⁻¹
                h = f / float(harmonic_hz)
                Q = Q * (np.abs(h - np.round(h)) < 1e-6)
        shape = cap.copy()
        if period is not None and harmonic_hz is not None:
            h = f / float(harmonic_hz)
            shape = shape * (np.abs(h - np.round(h)) < 1e-6)
        if lowpass_hz is not None:
            lp = 1.0 / np.sqrt(1.0 + (f / float(lowpass_hz)) ** 8)
            Q, shape = Q * lp, shape * lp
        q_hz = float(f[np.argmax(Q < 0.5)]) if np.any(Q < 0.5) else float(f[-1])
    else:
        Q = cap / np.sqrt(1.0 + (f / float(q_hz)) ** 8)
        shape = Q.copy()
    return LearningFilter(
        n=int(n),
        n_fft=n_fft,
        fs=fs,
        f=f,
        L=L,
        Q=Q,
        T=T,
        W_cl=W_cl,
        q_hz=float(q_hz),
        gain=float(gain),
        rho=rho_of(Q),
        rho_max=float(rho_max),
        period=None if period is None else int(period),
        shape=shape,
    )


def _loop_scales(design: Any, hysteresis_error: float) -> np.ndarray:
    """Where the feedback's loop gain can sit, relative to the design's: outer feedback meets
    Γ's local slope (the design's hysteresis sector [k_min, k_max] about k_h); inner feedback
    meets Γ∘Γ̂⁻¹ (1 ± the hysteresis mismatch)."""
    if design.feedback is None:
        return np.array([1.0])
    if design.variant == "inner" or design.inverse is None and design.hysteresis_inverse is None:
        lo, hi = 1 / (1 + hysteresis_error), 1 + hysteresis_error
        if design.variant != "inner":
            k_lo, k_hi = design.sector()
            lo, hi = k_lo / design.k_h, k_hi / design.k_h
    else:
        k_lo, k_hi = design.sector()
        lo, hi = k_lo / design.k_h, k_hi / design.k_h
    return np.unique(np.r_[np.linspace(min(lo, 1.0), max(hi, 1.0), 7), 1.0])


def _running_min(x: np.ndarray, w: int) -> np.ndarray:
    from scipy.ndimage import minimum_filter1d

    return minimum_filter1d(x, 2 * w + 1, mode="nearest")


def _running_mean(x: np.ndarray, w: int) -> np.ndarray:
    from scipy.ndimage import uniform_filter1d

    return uniform_filter1d(x, 2 * w + 1, mode="nearest")


# --------------------------------------------------------------------------- the learner


def command_limits(design: Any) -> tuple[float, float]:
    """The range a learned command r + c is clipped to: the design's travel with the stage's
    rest position y = 0 counted as inside, as :func:`pms.simulate_closed_loop` counts it.

    A reference that leaves rest (the sine's lead-in from 0 µm) lies below an identified
    travel starting at a few nm; clipped to that edge it steps at k = 0, and the sine's exact
    F turns the step into a rail-to-rail start (|Ĝ⁻¹F| reaches 10⁴–10⁵ between the harmonics
    on stages with two extra modes)."""
    lo, hi = (float(v) for v in design.travel)
    return min(lo, 0.0), hi


def _signal(x: Any, name: str, n: int | None = None) -> np.ndarray:
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidArgument(f"{name} must be an array of numbers: {exc}") from exc
    if a.ndim != 1 or a.size == 0:
        raise InvalidArgument(f"{name} must be a non-empty 1-D array, got shape {a.shape}")
    if n is not None and a.size != n:
        raise InvalidArgument(f"{name} has {a.size} samples, expected {n} (the length of r)")
    bad = int(np.count_nonzero(~np.isfinite(a)))
    if bad:
        raise InvalidArgument(f"{name} contains {bad} NaN/inf samples")
    return a


@dataclass(frozen=True)
class TrialRecord:
    """One trial: the command it ran, what was measured, its error and RMS (scored part)."""

    command: np.ndarray
    y: np.ndarray
    e: np.ndarray
    rms: float
    gain: float


class IterativeLearning:
    """The learning state: the correction and the trials so far. ``update(y)`` learns one
    trial; bad input raises InvalidArgument and leaves the state as it was."""

    def __init__(
        self,
        design: Any,
        r: Any,
        *,
        target: Any = None,
        model_error: Any = None,
        gain: float = 1.0,
        warmup: int = 8,
        scored: slice | None = None,
        learn_window: tuple[float, float, float, float] | None = None,
        keep_history: bool = True,
        measured: bool = True,
        probe: float = 0.25,
        confidence: float = 3.0,
        guard: float = 1.3,
        trial_residual: bool = True,
        **filter_options: Any,
    ) -> None:
        self.r = _signal(r, "r")
        n = self.r.size
        self.target = self.r.copy() if target is None else _signal(target, "target", n)
        if not (np.isfinite(gain) and 0 < gain <= 1):
            raise InvalidArgument(f"gain must lie in (0, 1], got {gain}")
        if int(warmup) < 1:
            raise InvalidArgument(f"warmup must be ≥ 1 trial, got {warmup}")
        self.design = design
        self.warmup = int(warmup)
        self.scored = slice(n // 2, n) if scored is None else scored
        if not isinstance(self.scored, slice) or self.r[self.scored].size == 0:
            raise InvalidArgument(f"scored must be a non-empty slice of r, got {scored!r}")
        lo, hi = command_limits(design)
        self.travel = (lo, hi)
        if self.target.min() < lo or self.target.max() > hi:
            raise InvalidArgument(
                f"target [{self.target.min():.3g}, {self.target.max():.3g}] µm leaves the "
                f"travel [{lo:.3g}, {hi:.3g}] µm"
            )
        self.filter = learning_filter(
            design, n, model_error=model_error, gain=gain, **filter_options
        )
        # learn from the run proper: the error is tapered in from 0 (before window[0]) to 1
        # (after window[1]) and out again (1 before window[2], 0 after window[3]) so that the
        # start-up from rest (Γ̂⁻¹ leaving its reset memory, u saturating) and the end (where the
        # preview runs out of reference) are not learned; default 10 % → 25 % of the trial in,
        # the last max(4·preview, 3 %) out
        tail = max(4 * int(design.preview), int(0.03 * n), 1)
        win = (0.10 * n, 0.25 * n, n - tail, n) if learn_window is None else learn_window
        try:
            a, b, c, d = (float(v) for v in win)
        except (TypeError, ValueError) as exc:
            raise InvalidArgument(f"learn_window must be 4 sample indices, got {win!r}") from exc
        if not (0 <= a <= b < c <= d <= n):
            raise InvalidArgument(f"learn_window must be 0 ≤ a ≤ b < c ≤ d ≤ {n}, got {win!r}")
        k = np.arange(n)
        x_in = np.clip((k - a) / max(b - a, 1e-9), 0.0, 1.0)
        x_out = np.clip((d - k) / max(d - c, 1e-9), 0.0, 1.0)
        self.ramp_in = 0.5 - 0.5 * np.cos(np.pi * x_in)
        self.window = self.ramp_in * (0.5 - 0.5 * np.cos(np.pi * x_out))
        P = self.filter.period
        if P is not None:
            k0, k1 = int(np.ceil(b / P)) * P, int(np.floor(c / P)) * P
            if k1 - k0 < P:
                raise InvalidArgument(
                    f"the learning window [{b:.0f}, {c:.0f}) holds no whole period of {P} samples"
                )
            self._periods = slice(k0, k1)
            self._c_period = np.zeros(P)
            nb = P // 2 + 1
            self._est = {"Sxy": np.zeros(nb, complex), "Sxx": np.zeros(nb), "prev": None}
            if (k1 - k0) // P < 2:
                measured = False  # one period: no spread to weigh the estimates with
        for name, v, lo_, hi_ in (
            ("probe", probe, 0.0, 1.0),
            ("confidence", confidence, 1.0, 100.0),
            ("guard", guard, 1.0, 10.0),
        ):
            if not (np.isfinite(v) and lo_ <= v <= hi_):
                raise InvalidArgument(f"{name} must lie in [{lo_}, {hi_}], got {v}")
        self.measured = bool(measured) and P is not None
        self.probe, self.confidence, self.guard = float(probe), float(confidence), float(guard)
        self._scale = 1.0  # the guard halves the learning gain when a trial gets worse
        self._best: tuple[float, np.ndarray, np.ndarray] | None = None
        self.estimate: np.ndarray | None = None  # Ĥ at the period's bins (measured form)
        # what repeats from trial to trial but not from period to period (an output
        # disturbance, the start-up): learned in the trial form on the rest of the error
        self._trial_filter = None
        self._c_trial = np.zeros(n)
        if P is not None and trial_residual:
            opts = {k: v for k, v in filter_options.items() if k not in ("period", "harmonic_hz")}
            self._trial_filter = learning_filter(
                design, n, model_error=model_error, gain=gain, **opts
            )
        self.q_used: np.ndarray | None = None
        self.correction = np.zeros(n)
        self.history: list[TrialRecord] = []
        self.rms: list[float] = []
        self.rms_sigma: list[float] = []  # standard error of each trial's RMS (rms_spread)
        self.keep_history = keep_history

    @property
    def trials(self) -> int:
        return len(self.rms)

    @property
    def command(self) -> np.ndarray:
        """The next command r + correction (inside the travel, rest included)."""
        return np.clip(self.r + self.correction, *self.travel)

    def gain_at(self, j: int) -> float:
        """a_j, the averaging weight of trial j: 1 for the warm-up trials, then warmup/(j + 1)."""
        return 1.0 if j < self.warmup else self.warmup / (j + 1)

    def score(self, y: Any) -> float:
        """RMS of target − y over the scored part."""
        y = _signal(y, "y", self.r.size)
        return float(np.sqrt(np.mean((self.target - y)[self.scored] ** 2)))

    def _measured_step(self, e: np.ndarray, rms: float, j: int, g: float, c_trial: np.ndarray):
        """One periodic update with the trial-to-trial response measured at the period's bins.

        E (the period-averaged error spectrum) and its variance v (the spread over the window's
        periods / their number) per bin; between consecutive trials ΔE = −H·ΔC, so the weighted
        least-squares estimate with the model as prior (weight 1/(|T̂|·W_cl)²) is

            Ĥ = (Σ conj(ΔC)(−ΔE)/v_Δ + w_p·T̂) / (Σ |ΔC|²/v_Δ + w_p),  σ_H² = 1/(Σ|ΔC|²/v_Δ + w_p)

        L = 1/Ĥ, and the condition checked per bin is |Q|(|1 − γ₀| + γ₀·δ) ≤ rho_max with
        δ = min(W_cl, confidence·σ_H/|Ĥ|): the model's bound until the trials measure H better.
        A bin never excited gets Q ≥ ``probe`` (one cautious step, then measured). Guard: a
        trial more than ``guard`` × the best so far (after the third) returns to the best
        command and halves the gain. Returns the new period, the estimator state and the rest.
        """
        lf, P = self.filter, int(self.filter.period)
        per = e[self._periods].reshape(-1, P)
        E_all = np.fft.rfft(per, axis=1)
        E = E_all.mean(axis=0)
        v = np.maximum(E_all.var(axis=0, ddof=1).real / per.shape[0], 1e-30)
        C = np.fft.rfft(self._c_period)
        st = self._est
        Sxy, Sxx = st["Sxy"].copy(), st["Sxx"].copy()
        if st["prev"] is not None:
            C0, E0, v0 = st["prev"]
            dC, dE = C - C0, E - E0
            Sxy += np.conj(dC) * (-dE) / (v + v0)
            Sxx += np.abs(dC) ** 2 / (v + v0)
        T = lf.T
        with np.errstate(divide="ignore", invalid="ignore"):
            w_p = np.where(np.isfinite(lf.W_cl), 1.0 / (np.abs(T) * lf.W_cl) ** 2, 0.0)
        w_p = np.minimum(np.nan_to_num(w_p, nan=0.0, posinf=1e30), 1e30)
        den = Sxx + w_p
        H = np.where(den > 0, (Sxy + w_p * T) / np.where(den > 0, den, 1.0), T)
        # an estimate outside the model's set |H/T̂ − 1| ≤ W_cl (the response is not linear
        # there, e.g. u saturating) is brought back to the set's edge
        with np.errstate(divide="ignore", invalid="ignore"):
            dev = H / np.where(np.abs(T) > 1e-12, T, 1.0) - 1
            shrink = np.minimum(1.0, lf.W_cl / np.abs(dev))
        H = np.where(np.isfinite(shrink) & (np.abs(T) > 1e-12), T * (1 + dev * shrink), H)
        with np.errstate(divide="ignore", invalid="ignore"):
            rel = self.confidence / np.sqrt(den) / np.abs(H)
        delta = np.minimum(lf.W_cl, np.where(np.isfinite(rel), rel, np.inf))
        g0 = lf.gain * self._scale
        with np.errstate(divide="ignore"):
            Qb = np.minimum(1.0, lf.rho_max / (abs(1 - g0) + g0 * delta))
        shape = lf.shape if lf.shape is not None else np.ones_like(Qb)
        Q = Qb * shape
        fresh = (Sxx == 0) & (shape > 0)
        Q = np.where(fresh, np.maximum(Q, self.probe * shape), Q)
        Hs = np.where(np.abs(H) > 1e-12, H, 1.0)
        L = np.where(np.abs(H) > 1e-12, 1.0 / Hs, 0.0)
        scale, best = self._scale, self._best
        base = self._c_period
        g0 = lf.gain * scale
        if best is None or rms < best[0]:
            best = (rms, self._c_period.copy(), c_trial.copy())
        elif j >= 1 and rms > self.guard * best[0]:
            # the last step made it worse: back to the best command, half the gain (this
            # trial's measurement still goes into the estimate)
            scale = 0.5 * scale
            est = {"Sxy": Sxy, "Sxx": Sxx, "prev": (C, E, v)}
            return best[1].copy(), est, (H, Q, scale, best, True)
        c_period = (1 - g) * base + g * np.fft.irfft(Q * (C + g0 * L * E), P)
        est = {"Sxy": Sxy, "Sxx": Sxx, "prev": (C, E, v)}
        return c_period, est, (H, Q, scale, best, False)

    def update(self, y_measured: Any) -> float:
        """Learn from the trial that ran ``self.command`` and measured y; returns its RMS."""
        y = _signal(y_measured, "the trial's output", self.r.size)
        e = self.target - y
        rms = float(np.sqrt(np.mean(e[self.scored] ** 2)))
        j = self.trials
        g = self.gain_at(j)
        cmd = self.command
        P = self.filter.period
        c_period = None
        g0 = self.filter.gain
        c_old = cmd - self.r
        if P is None:
            c_new = (1 - g) * c_old + g * self.filter.apply(c_old, self.window * e, g0)
        else:
            # average the error over the whole periods of the learning window (the LVDT noise
            # averages out), learn one period, repeat it over the trial (tapered in at the start)
            e_avg = e[self._periods].reshape(-1, P).mean(axis=0)
            reverted, c_trial = False, self._c_trial
            if not self.measured:
                c_period = (1 - g) * self._c_period + g * self.filter.apply_period(
                    self._c_period, e_avg, g0
                )
            else:
                c_period, est, extra = self._measured_step(e, rms, j, g, self._c_trial)
                reverted = extra[4]
            c_new = self.ramp_in * np.resize(c_period, self.r.size)
            if self._trial_filter is not None:
                if reverted:
                    c_trial = extra[3][2].copy()
                else:
                    e_res = self.window * (e - self.ramp_in * np.resize(e_avg, self.r.size))
                    g1 = g0 * (self._scale if self.measured else 1.0)
                    # no period to average the noise over: a running mean over the trials
                    # from the first (a = 1/(j + 1)), so the noise is never learned in full
                    a = 1.0 / (j + 1)
                    c_trial = (1 - a) * self._c_trial + a * self._trial_filter.apply(
                        self._c_trial, e_res, g1
                    )
                c_new = c_new + c_trial
        c_new = np.clip(self.r + c_new, *self.travel) - self.r
        if not np.all(np.isfinite(c_new)):  # pragma: no cover - guarded by the checks above
            raise InvalidArgument("the update produced non-finite values")
        # commit (nothing above changed the state)
        self.correction = c_new
        if c_period is not None:
            self._c_period = c_period
        if P is not None:
            self._c_trial = c_trial
        if self.measured:
            self._est = est
            self.estimate, self.q_used, self._scale, self._best = extra[:4]
        self.rms.append(rms)
        self.rms_sigma.append(rms_spread(e[self.scored], P))
        if self.keep_history:
            self.history.append(TrialRecord(cmd, y, e, rms, g))
        return rms


@dataclass
class LearningResult:
    """What :func:`learn` found: the correction (µm, r + correction is the learned command:
    the command of the trial that measured the lowest RMS), RMS of target − y_measured per
    trial (the first unlearned), the filter and history; ``learner.command`` is the next
    command the learner would try."""

    correction: np.ndarray
    command: np.ndarray
    rms: list[float]
    trials: int
    converged: bool
    filter: LearningFilter
    history: list[TrialRecord] = field(repr=False)
    learner: IterativeLearning = field(repr=False)
    #: the standard error of each trial's RMS (:func:`rms_spread`), µm
    rms_sigma: list[float] = field(default_factory=list)

    def summary(self) -> dict[str, Any]:
        return {
            "trials": self.trials,
            "rms_um": list(self.rms),
            "converged": self.converged,
            "q_hz": self.filter.q_hz,
            "rho": self.filter.rho,
            "condition": self.filter.condition(),
        }


def rms_spread(e: Any, period: int | None = None, blocks: int = 5) -> float:
    """The standard error (µm) of RMS(e) as an estimate of the trial's RMS: what reruns of one
    command with fresh noise spread by.

    e is cut into ``blocks`` (5) blocks of whole reference periods (``period`` samples; the
    blocks then hold the same deterministic error and differ by the noise only); from the
    spread s of their mean squares, σ_RMS = s/√B / (2·RMS). Blocks of 1000 samples (50 ms)
    and more are longer than the noise's memory in the loop (the LVDT noise passes the feedback
    to u, and the stage's hysteresis turns the dither into a true-y error with memory): on the
    bench family's 0.5 s trials (scored half 5000 samples) the estimate was 0.8-1.6× the
    standard deviation measured over 30 reruns of one command (two_modes_disturbed's raster
    0.00023 / 0.00022 µm, paper sine600 0.00011 / 0.00010), shorter blocks overestimated it
    (25 blocks of 200: 0.00032). Returns NaN when e holds fewer than 2 such blocks."""
    e = np.asarray(e, dtype=float).reshape(-1)
    p = 1 if period is None else max(1, int(period))
    length = p * max(1, (e.size // int(blocks)) // p)
    B = e.size // length
    if B < 2:
        return float("nan")
    ms = np.mean(e[: B * length].reshape(B, length) ** 2, axis=1)
    rms = float(np.sqrt(np.mean(ms)))
    if rms == 0.0:
        return 0.0
    return float(np.std(ms, ddof=1) / np.sqrt(B) / (2.0 * rms))


def is_monotone(
    rms: list[float],
    *,
    after: int = 3,
    slack: float = 0.10,
    sigma: list[float] | None = None,
    k: float = 3.0,
) -> bool:
    """After the first ``after`` trials, no trial more than ``slack`` above the best so far.

    With ``sigma`` (the standard error of each trial's RMS, :func:`rms_spread`) the check is
    the noise-aware form: no trial more than ``slack`` above the best so far by more than
    ``k`` standard errors of the difference, v_j − (1 + slack)·best > k·√(σ_j² + σ_best²), σ
    pooled over the trials (σ_i = s·v_i, s the RMS of σ_i/v_i). At the LVDT floor a trial's
    RMS is mostly the noise and one command's reruns spread by ±2-5 %; the best so far is the
    least of many such draws, so the plain 10 % rule then fails on noise alone
    (two_modes_disturbed's raster, one command rerun 20 times: best-so-far ratio up to 1.096)."""
    if sigma is not None:
        v = np.asarray(rms, dtype=float)
        sg = np.asarray(sigma, dtype=float)
        if sg.shape != v.shape:
            raise InvalidArgument(f"sigma has {sg.size} values for {v.size} trials")
        ok = np.isfinite(sg) & (v > 0)
        s = float(np.sqrt(np.mean((sg[ok] / v[ok]) ** 2))) if np.any(ok) else 0.0
    best = np.inf
    for j, x in enumerate(rms):
        if j >= after:
            allow = (1 + slack) * best
            if sigma is not None:
                allow += k * s * np.hypot(x, best)
            if x > allow:
                return False
        best = min(best, x)
    return True


def learn(
    trial: Callable[[np.ndarray], Any],
    design: Any,
    r: Any,
    *,
    target: Any = None,
    iterations: int = 20,
    model_error: Any = None,
    tol: float | None = None,
    **options: Any,
) -> LearningResult:
    """Learn the command for a repeated reference r (µm) on ``design`` (see the module doc).

    Runs ``iterations`` trials (the first with r itself) and returns the correction learned from
    all of them; stops early once a trial's RMS is ≤ tol (µm) when tol is given. ``options``:
    gain (γ₀, 1), warmup (8), scored (slice of r, default the second half), model_error_hz,
    hysteresis_error, rho_max, q_hz, max_inverse_gain (see :func:`learning_filter`).
    converged: the last two trials within 5 % (or tol reached).
    """
    if not callable(trial):
        raise InvalidArgument(f"trial must be callable r_cmd -> y, got {type(trial).__name__}")
    iterations = int(iterations)
    if iterations < 1:
        raise InvalidArgument(f"iterations must be ≥ 1, got {iterations}")
    ilc = IterativeLearning(design, r, target=target, model_error=model_error, **options)
    converged = False
    best_rms, best_cmd = np.inf, ilc.command.copy()
    for j in range(iterations):
        cmd = ilc.command.copy()
        y = trial(cmd.copy())
        try:
            rms = ilc.update(y)
        except InvalidArgument as exc:
            raise InvalidArgument(f"trial {j + 1}: {exc}") from exc
        if rms < best_rms:  # the result is the command of the best measured trial
            best_rms, best_cmd = rms, cmd
        if tol is not None and rms <= tol:
            converged = True
            break
    if not converged and ilc.trials >= 2:
        converged = abs(ilc.rms[-1] - ilc.rms[-2]) <= 0.05 * ilc.rms[-2]
    return LearningResult(
        correction=best_cmd - ilc.r,
        command=best_cmd,
        rms=list(ilc.rms),
        trials=ilc.trials,
        converged=bool(converged),
        filter=ilc.filter,
        history=ilc.history,
        learner=ilc,
        rms_sigma=list(ilc.rms_sigma),
    )


# --------------------------------------------------------------------------- simulated trials


class _Trial:
    """``closed_loop_trial`` result: callable r_cmd -> y_measured; ``.last`` the last run."""

    def __init__(self, bench: Any, design: Any, noise: bool, seed: int | None) -> None:
        self.bench = bench
        self.design = design
        self.noise = noise
        self.seeds = np.random.SeedSequence(seed)
        self.last: Any = None
        self.calls = 0

    def __call__(self, r_cmd: Any) -> np.ndarray:
        from pms.simulate import simulate_closed_loop

        r_cmd = _signal(r_cmd, "r_cmd")
        child = self.seeds.spawn(1)[0]
        seed = int(child.generate_state(1)[0])
        res = simulate_closed_loop(
            self.bench, self.design, r_cmd, self.design.fs, noise=self.noise, seed=seed
        )
        self.last = res
        self.calls += 1
        n = np.zeros_like(res.y)
        if self.noise and float(self.bench.noise_rms) > 0:
            n = np.random.default_rng(seed).normal(0.0, float(self.bench.noise_rms), res.y.size)
        return res.y + n  # what the LVDT read (the disturbance is already in y)


def closed_loop_trial(
    bench: Any, design: Any, *, noise: bool = True, seed: int | None = None
) -> Callable[[np.ndarray], np.ndarray]:
    """A trial for :func:`learn` on a simulated bench (a ``PMSModel`` or ``pms.benches.Bench``):
    each call runs ``pms.simulate_closed_loop`` from rest with fresh LVDT noise (a
    ``SeedSequence(seed)`` child per call) and returns the measured y. ``.last`` holds the last
    ``ClosedLoopResult`` (with the true y)."""
    if not hasattr(bench, "discrete_plant"):
        raise InvalidArgument(
            f"bench must be a PMSModel or a pms.benches.Bench, got {type(bench).__name__}"
        )
    return _Trial(bench, design, bool(noise), seed)


# --------------------------------------------------------------------------- figures


def plot_learning(result: LearningResult, path: Any, *, fs: float | None = None, title: str = ""):
    """Convergence (RMS per trial, log scale) and before/after error traces, saved as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fs = float(result.filter.fs if fs is None else fs)
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4))
    trials = np.arange(1, result.trials + 1)
    a1.semilogy(trials, result.rms, "o-")
    a1.set_xlabel("trial")
    a1.set_ylabel("RMS(target − y_meas), settled half (µm)")
    a1.set_title(f"convergence {title}".strip())
    a1.grid(True, which="both", alpha=0.3)
    h = result.history
    if h:
        t = np.arange(h[0].e.size) / fs * 1e3
        a2.plot(t, h[0].e, lw=0.7, label=f"trial 1 (RMS {h[0].rms:.3g} µm)")
        a2.plot(t, h[-1].e, lw=0.7, label=f"trial {len(h)} (RMS {h[-1].rms:.3g} µm)")
        a2.set_xlabel("t (ms)")
        a2.set_ylabel("target − y_meas (µm)")
        a2.legend(loc="upper right")
        a2.set_title("error before / after learning")
        a2.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
