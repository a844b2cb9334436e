"""The linear part fitted jointly with Γ̂ on large-signal periodic data; delay, modes, W_m.

The plant is y = G(Γ(u)) + d + noise, G = G_c · G_f with the creep G_c (slow, fitted from the
step) and the fast part

    G_f(s) = k / (τ s + 1) · ω_a²/(s² + 2ξ_a ω_a s + ω_a²) · ω_m²/(s² + 2ξ_m ω_m s + ω_m²)
             · Π ω_i²/(s² + 2ζ_i ω_i s + ω_i²) · e^{−s·delay}.

On a periodic experiment (a multisine, or a multisine riding on a slow triangle — the operating
kind) the steady state is periodic: with x = G_c Γ̂(u) (Γ̂ from rest, the creep from the first
sample) and X, Y the per-period DFTs averaged over the periods, Y_k = G_f(f_k) X_k at every bin
where there is power, *if Γ̂ is right*. The two halves are fitted in turn:

* Γ̂ fixed → the structured parameters of G_f (delay and modes included) by weighted nonlinear
  least squares on (X_k, Y_k) at the excited bins, the residual Y − G_f X weighted by the
  period-to-period standard deviation of the line (so noise, vibration and the drift decide
  the weights, not the user), with k fixed to 1: Γ̂ carries the gain, so a wrong local slope
  of Γ̂ shows up as a residual instead of a changed G;
* G_f fixed → the Γ output is recovered by deconvolution, V_k = Y_k / G_f(f_k) at the excited
  bins below ``f_deconv`` (elsewhere Γ̂'s own spectrum), and the Preisach weights are refitted
  by NNLS on those samples together with the quasi-static reversal curves.

Frequencies of the sampled model: the ZOH of the rational part evaluated exactly (state space,
matrix exponential), times e^{−jω·delay} (exact for whole samples; for a fractional delay the
alias terms it neglects are below 1e-5 of the response at 2 kHz for this relative degree).
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np
import scipy.linalg
import scipy.optimize
import scipy.signal

from pms.errors import IdentificationError
from pms.identify.linear import _moving_average

__all__ = [
    "FastFit",
    "PeriodicSpectra",
    "creep_filter",
    "fast_response",
    "fit_fast",
    "periodic_spectra",
    "uncertainty_weight",
]


# ----------------------------------------------------------------------------- responses
def _fast_ss(p: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Continuous (A, B, C) of the rational part of G_f: lag → amplifier → mechanics → modes."""
    tau, wa, za, wm, zm = p["tau"], p["amp_wn"], p["amp_zeta"], p["mech_wn"], p["mech_zeta"]
    blocks = [(np.array([[-1.0 / tau]]), np.array([1.0 / tau]), np.array([1.0]))]
    for w, z in [(wa, za), (wm, zm), *p.get("modes", ())]:
        blocks.append(
            (
                np.array([[0.0, 1.0], [-(w**2), -2 * z * w]]),
                np.array([0.0, w**2]),
                np.array([1.0, 0.0]),
            )
        )
    n = sum(b[0].shape[0] for b in blocks)
    A = np.zeros((n, n))
    B = np.zeros(n)
    pos = 0
    prev_c = None
    prev_pos = 0
    for Ab, Bb, Cb in blocks:
        m = Ab.shape[0]
        A[pos : pos + m, pos : pos + m] = Ab
        if prev_c is None:
            B[pos : pos + m] = Bb
        else:  # input of this block is the output of the previous one
            A[pos : pos + m, prev_pos : prev_pos + prev_c.size] += np.outer(Bb, prev_c)
        prev_c, prev_pos = Cb, pos
        pos += m
    C = np.zeros(n)
    C[prev_pos : prev_pos + prev_c.size] = prev_c
    return A, B, C * p.get("gain", 1.0)


def canonical_sections(p: dict) -> tuple[dict, bool]:
    """The amplifier, the mechanics and the extra modes are all unit-DC second-order sections
    in series, so any permutation of them is the same G (the fit may land on one: held-out
    seed 118 came out with its 1.84 kHz mode as the "amplifier", the amplifier as the
    "mechanics" and the mechanics as an "extra mode"). Named by what they are: the amplifier
    is the most damped section, the mechanics the lowest in frequency of the rest, the extra
    modes the others, ascending. Returns (parameters, whether anything was renamed)."""
    secs = [(p["amp_wn"], p["amp_zeta"]), (p["mech_wn"], p["mech_zeta"])]
    secs += [tuple(m) for m in p.get("modes", ())]
    amp = max(range(len(secs)), key=lambda i: secs[i][1])
    rest = sorted((secs[i] for i in range(len(secs)) if i != amp), key=lambda s: s[0])
    q = dict(p)
    q["amp_wn"], q["amp_zeta"] = secs[amp]
    q["mech_wn"], q["mech_zeta"] = rest[0]
    q["modes"] = tuple(rest[1:])
    changed = (
        amp != 0
        or rest[0] != secs[1]
        or tuple(q["modes"]) != tuple(tuple(m) for m in p.get("modes", ()))
    )
    return q, bool(changed)


def fast_response(p: dict, f, fs: float | None) -> np.ndarray:
    """G_f at f Hz: ZOH-sampled at fs (or continuous with fs=None), delay included."""
    f = np.atleast_1d(np.asarray(f, float))
    A, B, C = _fast_ss(p)
    # Modal form A = V Λ V⁻¹ (distinct poles: the lag and the pairs): residues r_i of C(sI−A)⁻¹B
    lam, V = np.linalg.eig(A)
    r = (C @ V) * np.linalg.solve(V, B.astype(complex))
    if fs is None:
        z, pole = 2j * np.pi * f, lam
    else:
        # the exact ZOH of a simple pole: r/(s − λ) → r (e^{λT} − 1)/λ / (z − e^{λT})
        T = 1.0 / fs
        pole = np.exp(lam * T)
        r = r * np.expm1(lam * T) / lam
        z = np.exp(2j * np.pi * f * T)
    h = (r[None, :] / (z[:, None] - pole[None, :])).sum(axis=1)
    return h * np.exp(-2j * np.pi * f * p.get("delay", 0.0))


def creep_filter(x: np.ndarray, zeros, poles, fs: float) -> np.ndarray:
    """Π (s + z_i)/(s + p_i) applied to x from rest at x[0] (ZOH per section, float64)."""
    y = np.asarray(x, float)
    T = 1.0 / fs
    for z, p in zip(zeros, poles):
        # (s + z)/(s + p) = 1 + (z − p)/(s + p): ZOH of the first-order part, exactly
        a = np.exp(-p * T)
        b = (z - p) / p * (1.0 - a)
        # w[k+1] = a w[k] + b x[k], w at rest for x[0]: w0 = (z − p)/p · x0
        w0 = (z - p) / p * y[0]
        w, _ = scipy.signal.lfilter([0.0, b], [1.0, -a], y, zi=[a * w0])
        y = y + w
    return y


# ------------------------------------------------------------------------------ spectra
@dataclass(frozen=True)
class PeriodicSpectra:
    """Averaged per-period DFTs of the steady periods of a periodic experiment.

    ``f`` Hz of the kept bins, ``X``/``Y`` the mean spectra of the model input and the output,
    ``sY`` the standard error of Y's mean (from the period-to-period spread), ``periods``.
    """

    f: np.ndarray
    X: np.ndarray
    Y: np.ndarray
    sY: np.ndarray
    periods: int
    n_period: int
    start: int


def periodic_spectra(
    x: np.ndarray,
    y: np.ndarray,
    start: int,
    n_period: int,
    periods: int,
    *,
    f_max: float,
    fs,
    lines=None,
) -> PeriodicSpectra:
    """Spectra of ``periods`` periods of ``n_period`` samples from ``start`` (bins 1 … f_max;
    only the bins of ``lines`` Hz, the excited lines, if given)."""
    if periods < 3:
        raise IdentificationError("a periodic experiment needs three steady periods at least")
    # Slow trends (creep left over, the transient before the block) are removed from both by
    # subtracting a centred moving average one period long: an LTI filter, so y − MA(y) =
    # G_f (x − MA(x)) holds exactly, while the periodic part keeps every line but DC. It
    # costs one period.
    m = periods * n_period
    xb = np.asarray(x[start : start + m], float)
    yb = np.asarray(y[start : start + m], float)
    h = n_period // 2
    periods -= 1
    keep_n = periods * n_period
    xs = (xb[h : h + keep_n] - _moving_average(xb, n_period)[:keep_n]).reshape(periods, n_period)
    ys = (yb[h : h + keep_n] - _moving_average(yb, n_period)[:keep_n]).reshape(periods, n_period)
    # phase reference: the block starts h samples later; shift back so the lines' phases
    # are those of periods starting at ``start`` (only |X|, Y/X matter for the fits)
    FX = np.fft.rfft(xs, axis=1) / n_period * 2
    FY = np.fft.rfft(ys, axis=1) / n_period * 2
    f = np.fft.rfftfreq(n_period, 1.0 / fs)
    keep = (f > 0) & (f <= f_max)
    if lines is not None:
        on = np.zeros(f.size, bool)
        on[np.clip(np.round(np.asarray(lines) * n_period / fs).astype(int), 0, f.size - 1)] = True
        keep &= on
    X = FX.mean(axis=0)[keep]
    Y = FY.mean(axis=0)[keep]
    sY = FY.std(axis=0, ddof=1)[keep] / np.sqrt(periods)
    return PeriodicSpectra(f[keep], X, Y, sY, periods, n_period, start)


# ---------------------------------------------------------------------------- structured fit
_BASE = ("tau", "amp_wn", "amp_zeta", "mech_wn", "mech_zeta")


@dataclass(frozen=True)
class FastFit:
    """The fast part: parameters (``tau`` s, ω rad/s, ζ, ``delay`` s, ``modes``), the weighted
    cost on the fitted and on held-out lines, and the lines used."""

    params: dict
    cost: float
    validation_cost: float
    lines: int

    @property
    def modes(self) -> tuple[tuple[float, float], ...]:
        return tuple(self.params.get("modes", ()))

    @property
    def delay(self) -> float:
        return float(self.params.get("delay", 0.0))


def _pack(p: dict, fs: float) -> np.ndarray:
    v = [np.log(p[k]) for k in _BASE]
    for w, z in p.get("modes", ()):
        v += [np.log(w), np.log(z)]
    v.append(p.get("delay", 0.0) * fs)
    return np.array(v)


def _unpack(v: np.ndarray, fs: float, n_modes: int) -> dict:
    p = {k: float(np.exp(v[i])) for i, k in enumerate(_BASE)}
    modes = []
    for i in range(n_modes):
        modes.append((float(np.exp(v[5 + 2 * i])), float(np.exp(v[6 + 2 * i]))))
    p["modes"] = tuple(modes)
    p["delay"] = float(v[-1]) / fs
    p["gain"] = 1.0
    return p


def _lines(specs, f_lo: float, f_hi: float, snr: float = 3.0, strong: float = 1e-3):
    """Stack the bins of several spectra where X has power (above ``strong`` × its largest
    line: the excited lines and the triangle's harmonics, not the weak distortion products,
    where an error of Γ̂ weighs most) and Y stands ``snr`` × above its noise. A spectrum may
    come with its own band as a (spectra, f_lo, f_hi) tuple."""
    f, X, Y, s = [], [], [], []
    for sp in specs:
        lo, hi = f_lo, f_hi
        if isinstance(sp, tuple):
            sp, lo, hi = sp[0], max(lo, sp[1]), min(hi, sp[2])
        sel = (sp.f >= lo) & (sp.f <= hi)
        ax = np.abs(sp.X[sel])
        big = ax > strong * ax.max() if ax.size else ax > 0
        ok = big & (np.abs(sp.Y[sel]) > snr * sp.sY[sel])
        f.append(sp.f[sel][ok])
        X.append(sp.X[sel][ok])
        Y.append(sp.Y[sel][ok])
        s.append(sp.sY[sel][ok])
    return tuple(np.concatenate(a) for a in (f, X, Y, s))


def _weights(f, X, Y, s, floor: float):
    # Residual Y − G X has standard deviation s (noise) plus a model-error floor relative to |Y|.
    return 1.0 / np.sqrt(s**2 + (floor * np.abs(Y)) ** 2)


def fit_fast(
    fit_specs,
    val_specs,
    fs: float,
    start: dict,
    creep=None,
    *,
    f_lo: float = 5.0,
    f_hi: float | None = None,
    max_modes: int = 2,
    select: bool = True,
    floor: float = 5e-3,
    extra_starts=(),
) -> tuple[FastFit, list[str]]:
    """Structured fit of G_f to the spectra; with ``select`` the delay (grid from the phase,
    then refined) and the number of extra modes (0 … ``max_modes``, by held-out cost) are
    chosen. ``start``: parameters to start from. Returns the fit and the reasons, one a line."""
    f_hi = 0.45 * fs if f_hi is None else f_hi
    f, X, Y, s = _lines(fit_specs, f_lo, f_hi)
    fv, Xv, Yv, sv = _lines(val_specs, f_lo, f_hi) if val_specs else (f, X, Y, s)
    if f.size < 12:
        raise IdentificationError(
            f"linear: only {f.size} lines with signal above the noise between {f_lo:g} and "
            f"{f_hi:g} Hz; raise the excitation"
        )
    hc = 1.0 if creep is None else _creep_resp(creep, f)
    hcv = 1.0 if creep is None else _creep_resp(creep, fv)
    w = _weights(f, X, Y, s, floor)
    wv = _weights(fv, Xv, Yv, sv, floor)
    Xc, Xvc = X * hc, Xv * hcv

    def resid_of(v, nm, ff, XX, YY, ww):
        p = _unpack(v, fs, nm)
        e = (fast_response(p, ff, fs) * XX - YY) * ww
        return np.r_[e.real, e.imag]

    def solve(p0, nm, pin=False):
        """Least squares from p0 with nm modes; ``pin``: the last mode's frequency held
        within ±2 % of its start (the rest settles around a candidate before it is freed)."""
        v0 = _pack(p0, fs)
        lb = np.full(v0.size, -np.inf)
        ub = np.full(v0.size, np.inf)
        lb[-1], ub[-1] = -0.5, 20.0
        v0[-1] = np.clip(v0[-1], -0.49, 19.9)
        # the base parameters are logs: within e^±8 of the start (a factor 3000 either way,
        # far beyond any stage), so that a trial step cannot underflow τ to 0 (noise seed 0
        # of held-out seed 100 divided by zero there)
        nb = len(_BASE)
        lb[:nb], ub[:nb] = v0[:nb] - 8.0, v0[:nb] + 8.0
        # an extra mode is lightly damped (ζ in [1e-3, 0.2]) and inside the band of the lines
        # (200 Hz … the top line): outside it a "mode" is only a lag fitted to the misfit
        w_top = 2 * np.pi * min(0.45 * fs, float(f.max()))
        for i in range(nm):
            lb[6 + 2 * i], ub[6 + 2 * i] = np.log(1e-3), np.log(0.2)
            lb[5 + 2 * i], ub[5 + 2 * i] = np.log(2 * np.pi * 200), np.log(w_top)
            v0[5 + 2 * i] = np.clip(v0[5 + 2 * i], lb[5 + 2 * i] + 1e-9, ub[5 + 2 * i] - 1e-9)
            v0[6 + 2 * i] = np.clip(v0[6 + 2 * i], lb[6 + 2 * i] + 1e-9, ub[6 + 2 * i] - 1e-9)
        if pin and nm:
            j = 5 + 2 * (nm - 1)
            lb[j], ub[j] = max(lb[j], v0[j] - 0.02), min(ub[j], v0[j] + 0.02)
            v0[j] = np.clip(v0[j], lb[j] + 1e-9, ub[j] - 1e-9)
        sol = scipy.optimize.least_squares(
            resid_of, v0, bounds=(lb, ub), args=(nm, f, Xc, Y, w), method="trf", x_scale=1.0
        )
        cost = float(np.mean(sol.fun**2))
        vc = float(np.mean(resid_of(sol.x, nm, fv, Xvc, Yv, wv) ** 2))
        return _unpack(sol.x, fs, nm), cost, vc

    why: list[str] = []
    p0 = dict(start)
    p0.setdefault("modes", ())
    p0.setdefault("delay", 0.0)
    if not select:
        p, c, vc = solve(p0, len(p0["modes"]))
        return FastFit(p, c, vc, int(f.size)), why
    # Delay: a grid over 0 … 4 samples (the lag τ and the delay look alike at low frequency;
    # the phase above the amplifier separates them), each point fitted, then refined.
    starts = [dict(p0, modes=())] + [dict(q, modes=(), delay=0.0) for q in extra_starts]
    best = None
    for base in starts:
        for d in np.arange(0.0, 4.01, 0.5):
            try:
                cand = solve(dict(base, delay=d / fs), 0)
            except (ValueError, np.linalg.LinAlgError):
                continue
            if best is None or cand[1] < best[1]:
                best = cand
    if best is None:
        raise IdentificationError("linear: the structured fit failed from every start")
    p, c, vc = best
    why.append(
        f"delay {p['delay'] * fs:.2f} samples (phase grid 0-4 samples, refined jointly), "
        f"cost {c:.3g}"
    )
    fits = [(p, c, vc)]
    snr = np.abs(Y) / np.maximum(s, 1e-300)
    for m in range(1, max_modes + 1):
        prev = fits[-1][0]
        # Candidates where the data stand above the previous model in a peak (a lightly damped
        # mode): peaks of log|Y / (Ĝ X)| over its broad trend, above the mechanics and away
        # from the modes already there; each is fitted and the best fit kept
        ratio = np.log(np.abs(Y / (fast_response(prev, f, fs) * Xc)))
        peaks = _ratio_peaks(f, ratio, snr, 1.2 * prev["mech_wn"] / (2 * np.pi), prev["modes"])
        if not peaks:
            why.append(f"mode {m}: no peak in |Y/(Ĝ X)| above the mechanics; none added")
            break
        cands = []
        for f_pk, _ in peaks[:_PEAK_TRIES]:
            for zeta0 in (0.02, 0.05):
                trial = dict(prev, modes=(*prev["modes"], (2 * np.pi * f_pk, zeta0)))
                try:
                    # pinned to its peak first, so that the base parameters (and a delay that
                    # took up the missing mode's phase) settle around it, then free
                    got = solve(solve(trial, m, pin=True)[0], m)
                except (ValueError, np.linalg.LinAlgError):
                    continue
                # a candidate that left its peak (e.g. for a mode already there) ranks last
                stayed = abs(got[0]["modes"][-1][0] / (2 * np.pi * f_pk) - 1) < 0.05
                cands.append((not stayed, got[1], got))
        if not cands:
            break
        cand = min(cands, key=lambda t: t[:2])[2]
        gain = 1.0 - cand[2] / fits[-1][2]
        fm = cand[0]["modes"][-1]
        f_m = fm[0] / (2 * np.pi)
        # the fitted mode must stand on a peak of the data over the previous model, there
        prom, se = _peak_height(f, ratio, snr, f_m, fm[1], prev["modes"])
        if gain > 0.1 and cand[1] < fits[-1][1] and prom >= max(_PEAK_MIN, _PEAK_SE * se):
            # the delay grid again with the mode in place: without it the delay took up the
            # mode's phase (two_modes_disturbed: 4.2 samples for 1.5) and stays in that valley
            for d in np.arange(0.0, 4.01, 0.5):
                try:
                    c2 = solve(dict(cand[0], delay=d / fs), m)
                except (ValueError, np.linalg.LinAlgError):
                    continue
                if c2[1] < cand[1]:
                    cand = c2
            fits.append(cand)
            fm = cand[0]["modes"][-1]
            why.append(
                f"mode {m}: {fm[0] / (2 * np.pi):.1f} Hz, zeta {fm[1]:.4f} kept: a peak of "
                f"{100 * np.expm1(prom):.0f} % in |Y/(Ĝ X)| there, held-out cost "
                f"{fits[-2][2]:.3g} → {cand[2]:.3g} (−{100 * gain:.0f} %, > 10 %)"
            )
        else:
            why.append(
                f"mode {m} not kept (best of peaks at "
                + ", ".join(f"{fp:.0f}" for fp, _ in peaks[:_PEAK_TRIES])
                + f" Hz: {f_m:.0f} Hz, a peak of {100 * np.expm1(prom):.0f} ± "
                f"{100 * se:.0f} % there, needs {100 * np.expm1(_PEAK_MIN):.0f} % and {_PEAK_SE:g} "
                f"standard errors): held-out cost {fits[-1][2]:.3g} → {cand[2]:.3g} (needs −10 %)"
            )
            break
    p, c, vc = fits[-1]
    return FastFit(p, c, vc, int(f.size)), why


#: Mode candidates tried per round (the highest peaks), and the least peak a kept mode must
#: stand on: |Y/(Ĝ X)| 10 % above its level 10-30 % away in frequency.
_PEAK_TRIES = 3
_PEAK_MIN = float(np.log(1.1))
#: ... and this many standard errors of its height.
_PEAK_SE = 4.0


def _peak_height(f, ratio, snr, f_m: float, zeta: float, modes):
    """(height, standard error) of the log ratio data / model at a mode of f_m Hz, ζ: its
    mean over the lines within the half-power band (±max(1.5 ζ, 1.2 %)), weighted by SNR²
    (1/SNR is the noise of a line's log ratio), less its median 10-30 % away (lines within
    10 % of the other ``modes`` left out). The standard error is the larger of the noise's and
    the line-to-line scatter's 10-30 % away (a robust σ of neighbours' differences, 1.4826 ×
    their MAD / √2, over √lines): lines scatter more than their noise where Γ̂'s error at
    each line adds to it, while a skirt or another mode there is smooth and does not count."""
    d = np.abs(f / f_m - 1)
    near = d < max(1.5 * zeta, 0.012)
    ring = (d > 0.1) & (d < 0.3)
    for w, _ in modes:
        ring &= np.abs(f / (w / (2 * np.pi)) - 1) > 0.1
    if not near.any() or ring.sum() < 3:
        return 0.0, np.inf
    wt = snr[near] ** 2
    level = np.median(ratio[ring])
    h = float(np.sum(wt * ratio[near]) / np.sum(wt) - level)
    # line-to-line scatter (differences of neighbours: blind to skirts and other modes)
    dr = np.diff(ratio[ring][np.argsort(f[ring])])
    spread = 1.4826 * np.median(np.abs(dr - np.median(dr))) / np.sqrt(2 * near.sum())
    return h, float(max(1.0 / np.sqrt(np.sum(wt)), spread))


def _ratio_peaks(f, ratio, snr, f_lo: float, modes, snr_min: float = 3.0):
    """Peaks of the log ratio data / model over its trend: [(f Hz, height)], highest first.

    Lines above ``f_lo`` Hz, with |Y| ≥ ``snr_min`` × its noise, further than 10 % from a mode
    already in ``modes`` ((ω, ζ) pairs), sorted by frequency; a 3-point median against stray
    lines (a mode of ζ 0.015 spans three 1 % lines); the trend is the running median over ±30 % in frequency, which a mode of ζ ≤ 0.05
    (half-power width ±5 %) stands above."""
    sel = (f > f_lo) & (snr >= snr_min)
    for w, _ in modes:
        sel &= np.abs(f / (w / (2 * np.pi)) - 1) > 0.1
    if sel.sum() < 7:
        return []
    o = np.argsort(f[sel])
    fi, ri = f[sel][o], ratio[sel][o]
    ri = scipy.signal.medfilt(ri, 3)
    lf = np.log(fi)
    trend = np.array([np.median(ri[np.abs(lf - v) < np.log(1.3)]) for v in lf])
    d = ri - trend
    idx, _ = scipy.signal.find_peaks(d, prominence=0.02)
    if idx.size == 0:
        return []
    h = d[idx]
    order = np.argsort(h)[::-1]
    return [(float(fi[idx[i]]), float(h[i])) for i in order if h[i] > 0]


def _creep_resp(creep, f):
    zeros, poles = creep
    s = 2j * np.pi * np.asarray(f, float)
    h = np.ones(s.shape, complex)
    for z, p in zip(zeros, poles):
        h *= (s + z) / (s + p)
    return h


# ------------------------------------------------------------------------------------ W_m
def relative_error_lines(
    specs, p: dict, fs: float, creep=None, f_hi: float = 3000.0, *, complex_error: bool = False
):
    """(f, |Y/(Ĝ X) − 1|, its noise part σ) at the held-out lines with signal; with
    ``complex_error`` the complex Y/(Ĝ X) − 1 instead of its magnitude."""
    f, X, Y, s = _lines(specs, 1.0, f_hi)
    hc = 1.0 if creep is None else _creep_resp(creep, f)
    gm = fast_response(p, f, fs) * X * hc
    e = Y / gm - 1.0
    sig = s / np.abs(gm)
    return f, (e if complex_error else np.abs(e)), sig


def uncertainty_weight(
    f,
    e,
    sig,
    *,
    f_max: float = 2000.0,
    margin: float = 2.0,
    floor: float = 2e-3,
    window: float = 1.15,
    spread: float = 2.0,
    grid_top: float = 1.25,
    min_lines: int = 3,
    points: int = 30,
    f_min: float | None = None,
) -> tuple[control.TransferFunction, np.ndarray, np.ndarray]:
    """A stable minimum-phase W_m(s) with |W_m(jω)| ≥ margin × the envelope of the relative
    error over log-frequency windows of ±(``window`` − 1) (widened to the nearest
    ``min_lines`` lines where it holds fewer), never below ``floor``, on a grid of ``points``
    log-spaced frequencies to ``grid_top`` × ``f_max``. A real ``e`` (magnitudes): the envelope is the RMS with the noise
    removed, √max(e² − σ², 0). A complex ``e`` (Y/(Ĝ X) − 1 itself): the error of a smooth G
    is the complex mean over the window (Γ̂'s error at each line and the noise scatter about
    it), so the envelope is |mean| + ``spread`` standard errors of the mean (lines weighted
    by 1/σ²). What Γ̂ and Ĝ get wrong together, leaving the data consistent, no envelope of
    the data can see.

    Below the lowest line (1 Hz at the least) nothing here measures the error: from ``f_min``
    up to there the envelope is held at its value at the lowest grid point, so that W_m does
    not extrapolate downwards with the rational's low-frequency asymptote (the creep's own
    held-out step checks that band, in time, far below the floor).

    W_m is a product of first-order lead/lag factors k Π (s/z_i + 1)/(s/p_i + 1) through the
    corners of a piecewise log-log upper envelope on a grid of one-third octaves; then scaled
    so that the bound holds on every line up to ``f_max``. Returns (W_m, f grid, envelope)."""
    f = np.asarray(f, float)
    e = np.asarray(e)
    sig = np.asarray(sig, float)
    grid = np.geomspace(max(1.0, f.min()), f_max * grid_top, points)
    env = np.empty(grid.size)
    for i, g in enumerate(grid):
        sel = np.abs(np.log(f / g)) < np.log(window)
        if sel.sum() < min_lines:  # the nearest lines in log-frequency (a wider window)
            sel = np.argsort(np.abs(np.log(f / g)))[: min(min_lines, f.size)]
        if np.iscomplexobj(e):
            # G's error is smooth in frequency, the rest (Γ̂'s error at each line, noise) is
            # not: the complex mean over the window estimates it, plus `spread` standard
            # errors of that mean
            m, se = _random_effects_mean(e[sel], sig[sel])
            env[i] = np.abs(m) + spread * se
        else:
            e2 = np.maximum(np.abs(e[sel]) ** 2 - sig[sel] ** 2, 0.0)
            env[i] = np.sqrt(np.mean(e2))
    env = np.maximum(margin * env, floor)
    if f_min is not None and f_min < grid[0]:
        decades = np.log10(grid[0] / f_min)
        low = np.geomspace(f_min, grid[0], max(2, int(np.ceil(4 * decades))) + 1)[:-1]
        grid = np.r_[low, grid]
        env = np.r_[np.full(low.size, env[0]), env]
    # smooth in log-log by a running maximum over ±1 grid point before the realizable fit
    env_s = np.maximum.reduce([np.r_[env[1:], env[-1]], env, np.r_[env[0], env[:-1]]])
    W = _fit_magnitude(grid, env_s)
    mag = np.abs(W(2j * np.pi * grid))
    scale = max(1.0, float(np.max(env / mag)))
    W = W * scale
    return W, grid, env


def _random_effects_mean(e, sig):
    """(mean, its standard error) of complex values e_i = μ + ε_i + η_i: the noise ε_i of
    standard deviation σ_i (known) and a scatter η_i of unknown variance τ² (Γ̂'s error at
    each line, as large as the noise or larger). τ² by DerSimonian and Laird's moment estimate
    from the 1/σ² weighted fit, then weights 1/(σ² + τ²): with the noise alone (τ = 0) the
    1/σ² mean; with a scatter above the noise, nearly equal weights, so that a line of tiny σ
    does not take the whole window (as 1/σ² weights do, which leaves one effective line)."""
    e = np.asarray(e, complex)
    s2 = np.maximum(np.asarray(sig, float), 1e-12) ** 2
    w0 = 1.0 / s2
    m0 = np.sum(w0 * e) / np.sum(w0)
    k = e.size
    tau2 = 0.0
    if k > 1:
        q = float(np.sum(w0 * np.abs(e - m0) ** 2))
        denom = float(np.sum(w0) - np.sum(w0**2) / np.sum(w0))
        tau2 = max(0.0, (q - (k - 1)) / denom) if denom > 0 else 0.0
    w = 1.0 / (s2 + tau2)
    return complex(np.sum(w * e) / np.sum(w)), float(1.0 / np.sqrt(np.sum(w)))


def _fit_magnitude(grid, target) -> control.TransferFunction:
    """Biproper stable minimum-phase rational of order ≤ 3 fitted to |target| in log-log.

    Each order from several starts (first-order pairs all lags, all leads, or alternating:
    an envelope that dips in the middle needs a lag then a lead); the fit kept is the one
    whose mean log-excess over the target is least once it is scaled to bound the target
    everywhere (what W_m's tightness is), plus 0.01 per order."""
    lt = np.log(target)
    w = 2 * np.pi * grid

    def mag(v, order):
        k = np.exp(v[0])
        zs = np.exp(v[1 : 1 + order])
        ps = np.exp(v[1 + order :])
        m = np.full(w.shape, k)
        for z, p in zip(zs, ps):
            m = m * np.abs(1j * w / z + 1) / np.abs(1j * w / p + 1)
        return m

    best = None
    for order in (1, 2, 3):
        lo = 2 * np.pi * np.geomspace(grid[0] * 3, grid[-1] / 2, order)
        hi = 2 * lo
        starts = [(lo, hi), (hi, lo)]  # lags, leads
        if order > 1:
            lag = np.arange(order) % 2 == 0
            starts += [(np.where(lag, lo, hi), np.where(lag, hi, lo))]
            starts += [(np.where(lag, hi, lo), np.where(lag, lo, hi))]

        def res(v, order=order):
            r = np.log(mag(v, order)) - lt
            # an upper envelope: being under costs 4× as much as being over
            return np.where(r < 0, 2.0 * r, r)

        # corners within 30× of the grid's ends, the gain within e^±10 of the target's
        lb = np.r_[lt.min() - 10.0, np.full(2 * order, np.log(2 * np.pi * grid[0] / 30))]
        ub = np.r_[lt.max() + 10.0, np.full(2 * order, np.log(2 * np.pi * grid[-1] * 30))]
        for zs0, ps0 in starts:
            v0 = np.clip(np.r_[lt[0], np.log(zs0), np.log(ps0)], lb + 1e-9, ub - 1e-9)
            sol = scipy.optimize.least_squares(
                res, v0, bounds=(lb, ub), method="trf", max_nfev=2000
            )
            excess = np.log(mag(sol.x, order)) - lt
            c = float(np.mean(excess - excess.min())) + 0.01 * order
            if best is None or c < best[0]:
                best = (c, sol.x, order)
    _, v, order = best
    k = np.exp(v[0])
    zs = np.exp(v[1 : 1 + order])
    ps = np.exp(v[1 + order :])
    num = np.array([1.0])
    den = np.array([1.0])
    for z, p in zip(zs, ps):
        num = np.polymul(num, [1.0 / z, 1.0])
        den = np.polymul(den, [1.0 / p, 1.0])
    return control.tf(k * num, den)
