"""Repetitive control: the learning of :mod:`pms.learn` done once per period inside the Rust loop.

    rc = pms.design_repetitive(design, period=100, harmonic_hz=600.0)   # N samples per period
    res = pms.simulate_repetitive(bench, design, rc, r, target=None)      # steps in Rust

The Rust ``RepetitiveController`` keeps a correction table c indexed by the phase j mod N and
refreshes every entry once per period (``pms_core::repetitive``):

    c[j] = Σ_{m=−M..M} q[|m|] · (c + γ·e[· + ℓ])[j − N + m],   r_cmd = clip(r + c, travel)

- Q (the symmetric FIR q, M = N/2) is the periodic robustness filter of
  :func:`pms.learn.learning_filter` on the N-point grid of the period's harmonics: it passes
  the reference's harmonics (``harmonic_hz``) where the convergence condition holds and blocks
  the other bins of the period, DC included (``learn_dc``: the feedback rejects a constant
  error). The taps equal Q_k exactly at the learned bins and are least-squares small elsewhere,
  between the bins weighted by |Ĝ⁻¹F| (``band_limited``): the table is the recursion
  c = z^−N Q(c + γ e) along time, so what does not repeat in e (an output step, unconverged
  tones, the LVDT noise) reaches the command at Q's response off the grid, and the
  grid-exact FIR's sidelobes (1-10 %) there were volts where |Ĝ⁻¹F| is 10³-10⁵ (held-out
  seed 100: max |Ĝ⁻¹F·Q| above 2 kHz 1830 → 28, u in periods 1-40 [7, 115] → [19, 81] V).
- L = γ·z^ℓ: the phase lead ℓ (samples) is chosen on the grid; as L has no magnitude of its
  own, Q is lowered further at each harmonic to Q_k ≤ ρ_max / (|1 − γ e^{jω_k ℓ} T̂_k| +
  γ|T̂_k|·W_cl,k), and ℓ is the lead that keeps the most of Q.
- Convergence (the same uncertainty as the trial-domain learning: T = T̂(1 + Δ_cl), |Δ_cl| ≤
  W_cl): ρ = max_k |Q_k|·(|1 − γ e^{jω_k ℓ} T̂_k| + γ|T̂_k|·W_cl,k) over the period's
  harmonics ω_k, which must be < 1. ``rc_check`` gives ρ.
- the LVDT noise: the table integrates e over periods with gain γ < 1 (the default 0.5 averages
  over ~2/γ − 1 periods).
- **Command cost**: where the feed-forward's gain |FF| = |Ĝ⁻¹F| (what Γ̂⁻¹ is fed per µm of
  command) exceeds ``max_command_gain`` (30), Q_k is lowered to max_command_gain / |FF_k|: a
  correction of a few nm at 2-3 kHz would otherwise cost tens of volts through the inverse of
  the mechanics and drive u into saturation (on held-out seed 100 the loop then fell into a
  saturation limit cycle: 2.3 µm; with the cap 0.059 µm, periods 31-40).
- **Guard** (as :func:`pms.learn`'s, ``guard`` = 3): each period of commands is scored by the
  mean square of its N errors; the table of the best period so far is kept (no allocation: a
  2N buffer fixed at construction). A period whose error RMS is more than ``guard`` × the best
  puts the best table back, halves the relaxation weight a of the update c ← (1 − a)·c +
  a·Q(c + γ·e) (the fixed point does not move, as in :func:`pms.learn`) and plays that table
  unchanged for one period before learning resumes from its errors (``rc.trips``,
  ``rc.weight``, ``rc.best_rms``).
  Where the loop is not what the model says (a saturation limit cycle of the design, a model
  error beyond W_m) the learning then stops at the best table instead of diverging.
  Neither switch steps the command: the ramp back starts from the correction being played and
  the learning's weight fades in over the period after a hold. (Before, both jumped by one
  period's increment γ·Q·e: on two_modes_disturbed, whose output step trips the guard once the
  tone-rejecting loop has learned down to a few nm, a 0.09 µm step in the command was ±250 V
  through Ĝ⁻¹F, u saturated, and table and resonant tone terms diverged together, 0.03 → 2.3
  µm; which is why loops with ``reject_tones_hz`` were refused until then.)
- **Loops with resonant tone terms** (``design_composite(reject_tones_hz=...)``) are supported:
  their K (resonators included) is in T̂, so the filters are computed on the loop that runs.
  What the table cannot learn is what does not repeat in N samples: the tones the resonators
  have not converged on yet (bandwidths of 3-9 Hz: 20-50 ms time constants) and an output
  step's transient; the feedback rejects those (bench_learn, periods 31-40 after the 24 ms
  lead-in from rest: two_modes_disturbed 0.0212 µm with the table, 0.0214 with it held at 0,
  its 120 Hz tone unconverged and its 0.5 µm output step 15 ms before; seed 102 0.0210 /
  0.0207, its output step inside those periods, 0.0024 without it). Learning DC as well (the
  grid-exact FIR: its DC lobe passed 0.5-0.9 at 50-120 Hz) learned the step's offset and the
  tone residue and played them back a table period later: 0.0246 µm on two_modes_disturbed,
  u [−18, 99] V.

N must be a whole number of samples: at 20 kHz a 600 Hz sine has 33⅓ samples per period, so the
table covers three periods (N = 100) and Q blocks the 200 / 400 Hz bins in between.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg

from pms import _core
from pms.errors import InvalidArgument
from pms.learn import learning_filter

__all__ = [
    "RepetitiveController",
    "RepetitiveResult",
    "closed_loop_repetitive",
    "design_repetitive",
    "rc_check",
    "simulate_repetitive",
]

RepetitiveController = _core.RepetitiveController
closed_loop_repetitive = _core.closed_loop_repetitive


def _taps_from_grid(Qk: np.ndarray, N: int) -> np.ndarray:
    """Half taps q[0..=M] of the symmetric FIR that equals the real response Qk on the N-point
    harmonic grid for N-periodic signals (M = N // 2)."""
    h = np.fft.irfft(Qk, N)  # circular impulse response, h[m] = h[N − m]
    M = N // 2
    q = h[: M + 1].copy()
    if N % 2 == 0:
        q[M] = 0.5 * h[M]  # lag ±N/2 is one circular lag
    return q


def _fir_response(q: np.ndarray, f: np.ndarray, fs: float) -> np.ndarray:
    w = 2 * np.pi * f / fs
    m = np.arange(1, q.size)
    return q[0] + 2 * (np.cos(np.outer(w, m)) @ q[1:])


def _cos_basis(f: np.ndarray, fs: float, M: int) -> np.ndarray:
    """Rows: Q(f) = q[0] + 2 Σ_m q[m] cos(ω m) as a linear map of q[0..=M]."""
    B = np.ones((f.size, M + 1))
    B[:, 1:] = 2 * np.cos(np.outer(2 * np.pi * f / fs, np.arange(1, M + 1)))
    return B


def _taps_band_limited(
    Qk: np.ndarray, learned: np.ndarray, N: int, fs: float, f_dense: np.ndarray, w_dense: np.ndarray
) -> np.ndarray:
    """Half taps q[0..=M] equal to Qk at the learned bins, as small as least squares makes them
    elsewhere: at the period's other bins (weight 100) and between the bins (weight
    ``w_dense``, beyond half a bin from a learned one).

    The table is an LTI recursion along time, c = z^−N Q (c + γ e) (every entry is refreshed
    from the errors a period earlier), so Q acts on whatever e holds at every frequency, not
    only at the period's bins: an output step, the tones the feedback has not rejected yet and
    the LVDT noise pass into the command at |Q(f)| off the grid. The grid-exact FIR
    (:func:`_taps_from_grid`, the Dirichlet interpolation of Qk) has sidelobes there of 1-10 %,
    and where |Ĝ⁻¹F| is 10³-10⁵ (above 2 kHz on stages with extra modes) that is volts."""
    M = N // 2
    f = np.fft.rfftfreq(N, 1.0 / fs)
    h = np.flatnonzero(learned)
    A, b = _cos_basis(f[h], fs, M), Qk[h]
    others = np.setdiff1d(np.arange(f.size), h)
    far = np.min(np.abs(f_dense[:, None] - f[h][None, :]), axis=1) > 0.5 * fs / N
    H = np.vstack(
        [
            100.0 * _cos_basis(f[others], fs, M),
            (w_dense * far)[:, None] * _cos_basis(f_dense, fs, M),
        ]
    )
    # equality-constrained least squares by the null space of A (exact at the fixed bins)
    q_p = np.linalg.lstsq(A, b, rcond=None)[0]
    Z = scipy.linalg.null_space(A)
    if Z.shape[1] == 0:
        return q_p
    y = np.linalg.lstsq(H @ Z, -(H @ q_p), rcond=None)[0]
    return q_p + Z @ y


def _loop_bound(
    design: Any,
    f: np.ndarray,
    gain: float,
    lead: int,
    *,
    model: Any = None,
    model_error: Any = None,
    model_error_hz: float = 1000.0,
    hysteresis_error: float = 0.3,
    **_: Any,
) -> np.ndarray:
    """|1 − γ z^ℓ T̂| + γ|T̂| W_cl at any frequencies f (Hz), as learning_filter forms it."""
    from pms.learn import _model_error_mag, closed_loop_uncertainty

    unc = closed_loop_uncertainty(
        design,
        f,
        _model_error_mag(model_error, f, model_error_hz),
        model=model,
        hysteresis_error=hysteresis_error,
    )
    z = np.exp(2j * np.pi * f / float(design.fs))
    T = unc["T"]
    return np.abs(1 - gain * z**lead * T) + gain * np.abs(T) * unc["W_cl"]


def _dense_grid(fs: float) -> np.ndarray:
    return np.linspace(0.0, 0.5 * fs, 4001)


def rc_check(
    design: Any,
    rc: Any,
    *,
    model: Any = None,
    model_error: Any = None,
    dense: bool = False,
    **kw: Any,
):
    """ρ = max_k |Q_k|(|1 − γ z^ℓ T̂_k| + γ|T̂_k| W_cl,k) over the period's harmonics; with
    ``dense``, over a dense grid of 0 … fs/2 (4001 points) instead: the table acts on e at every
    frequency (c = z^−N Q(c + γ e)), so ρ < 1 there is the classical sufficient condition for
    the repetitive loop's stability for every loop in the uncertainty set."""
    N = int(rc.period)
    g, lead = float(rc.gain), int(rc.lead)
    if dense:
        f = _dense_grid(float(design.fs))
        Q = _fir_response(np.asarray(rc.taps), f, float(design.fs))
        loop = _loop_bound(design, f, g, lead, model=model, model_error=model_error, **kw)
        return float(np.max(np.abs(Q) * loop))
    lf = learning_filter(design, 2 * N, model=model, model_error=model_error, period=N, **kw)
    Qk = _fir_response(np.asarray(rc.taps), lf.f, lf.fs)
    z = np.exp(2j * np.pi * lf.f / lf.fs)
    return float(np.max(np.abs(Qk) * (np.abs(1 - g * z**lead * lf.T) + g * np.abs(lf.T) * lf.W_cl)))


def design_repetitive(
    design: Any,
    period: int,
    *,
    harmonic_hz: float | None = None,
    gain: float = 0.5,
    model: Any = None,
    model_error: Any = None,
    max_lead: int = 8,
    c_max: float | None = None,
    table: Any = None,
    guard: float = 3.0,
    max_command_gain: float | None = 30.0,
    learn_dc: bool = False,
    band_limited: bool = True,
    **filter_options: Any,
) -> Any:
    """A ``RepetitiveController`` for ``design`` and a reference of ``period`` samples (see the
    module doc). ``model`` / ``model_error``: the identified model and its W_m, as for
    :func:`pms.learn`. c_max defaults to the travel's span; ``guard`` (≥ 1, ``inf`` off; 3: one
    period's score is noisier than a trial's, the start-up transient is not monotone and an
    output step of the bench grows the error without the learning being at fault: 1.3 tripped
    on the paper bench's transient and slowed it from 0.0056 to 0.0090 µm, 2 tripped on
    two_modes_disturbed's step and the ramp back kicked its loop into saturation, 0.17 → 4.1
    µm, measured while the ramp back still stepped the command) and ``max_command_gain`` (None:
    off) as in the module doc. ``band_limited`` (default): the taps keep Q_k at the learned
    bins and are as small as least squares makes them elsewhere, between the bins weighted by
    |Ĝ⁻¹F|/max_command_gain (:func:`_taps_band_limited`; False: the grid-exact FIR, whose
    sidelobes pass what does not repeat into the command). ``learn_dc`` (default False): the
    DC bin is not learned: the feedback rejects a constant error, and a table learning an
    output step's offset period by period against it swung u to [−11, 92] V on
    two_modes_disturbed after its 0.5 µm step. Raises InvalidArgument when no lead gives ρ < 1."""
    N = int(period)
    if N != period or N < 4:
        raise InvalidArgument(f"period must be a whole number of samples ≥ 4, got {period}")
    if not (np.isfinite(gain) and 0 < gain <= 1):
        raise InvalidArgument(f"gain must lie in (0, 1], got {gain}")
    if not (float(guard) >= 1.0):
        raise InvalidArgument(f"guard must be ≥ 1 (inf: off), got {guard}")
    if max_command_gain is not None and not (
        np.isfinite(max_command_gain) and max_command_gain > 0
    ):
        raise InvalidArgument(f"max_command_gain must be > 0 or None, got {max_command_gain}")
    lf = learning_filter(
        design,
        2 * N,
        model=model,
        model_error=model_error,
        period=N,
        harmonic_hz=harmonic_hz,
        gain=gain,
        **filter_options,
    )
    ahead = int(design.preview)
    M = N // 2
    z = np.exp(2j * np.pi * lf.f / lf.fs)
    volts_cap = np.ones_like(lf.f)
    if max_command_gain is not None:
        from pms.learn import _loop_parts

        ff = np.abs(_loop_parts(design, lf.f, model)["FF"])
        with np.errstate(divide="ignore"):
            volts_cap = np.minimum(1.0, float(max_command_gain) / ff)
    rho_max = float(lf.rho_max)
    best = None
    for lead in range(max_lead + 1):
        if ahead + M + lead + 1 > N:
            break
        # L = γ z^ℓ has no magnitude of its own: lower Q where |1 − γ z^ℓ T̂| is not small
        # enough, so that the check holds at every harmonic of the period
        loop = np.abs(1 - gain * z**lead * lf.T) + gain * np.abs(lf.T) * lf.W_cl
        Qk = np.minimum(lf.Q, rho_max / np.maximum(loop, 1e-12)) * volts_cap
        score = float(np.sum(Qk))  # how much of the reference's harmonics is learned
        if best is None or score > best[0] + 1e-9:
            best = (score, lead, Qk, float(np.max(Qk * loop)))
    if best is None or best[0] <= 0:
        raise InvalidArgument(
            f"no phase lead in [0, {max_lead}] lets the repetitive controller learn any "
            "harmonic of the reference under the convergence condition"
        )
    _, lead, Qk, _ = best
    Qk = Qk.copy()
    if harmonic_hz is not None:
        h = lf.f / float(harmonic_hz)
        learned = np.abs(h - np.round(h)) < 1e-6
    else:
        learned = np.ones(lf.f.size, dtype=bool)
    if not learn_dc:
        learned[0] = False
        Qk[0] = 0.0
    if not np.any(Qk[learned] > 0):
        raise InvalidArgument(
            "the repetitive controller would learn no harmonic of the reference "
            "(only DC passes the convergence condition; learn_dc=True learns it)"
        )
    q = _taps_from_grid(Qk, N)
    if band_limited and not np.all(learned):
        loop = np.abs(1 - gain * z**lead * lf.T) + gain * np.abs(lf.T) * lf.W_cl
        # bins where the condition allows little (or nothing: W_cl = inf) are held at 0 exactly
        pinned = learned | ~(loop * 0.05 < rho_max)
        pinned[0] = True  # DC: Q_0 as designed (0 unless learn_dc)
        fd = _dense_grid(lf.fs)
        wd = np.ones_like(fd)
        if max_command_gain is not None:
            from pms.learn import _loop_parts

            ffd = np.abs(_loop_parts(design, fd, model)["FF"])
            wd = np.sqrt(1.0 + (ffd / float(max_command_gain)) ** 2)
        q_bl = _taps_band_limited(np.where(learned, Qk, 0.0), pinned, N, lf.fs, fd, wd)
        grid = _fir_response(q_bl, lf.f, lf.fs)
        with np.errstate(invalid="ignore"):
            rho_bl = float(np.max(np.where(np.abs(grid) > 1e-12, np.abs(grid) * loop, 0.0)))
        if np.all(np.isfinite(q_bl)) and rho_bl <= rho_max * (1 + 1e-9):
            q = q_bl
    lo, hi = (float(v) for v in design.travel)
    c_max = (hi - lo) if c_max is None else float(c_max)
    return _core.RepetitiveController(
        N, q, gain=gain, lead=lead, ahead=ahead, c_max=c_max, table=table, guard=float(guard)
    )


@dataclass(frozen=True)
class RepetitiveResult:
    """A run with repetitive control: t (s), r, r_f (filtered command), y (true), u, c (applied
    correction), e = target − y (true), in µm / V."""

    t: np.ndarray
    r: np.ndarray
    target: np.ndarray
    r_f: np.ndarray
    y: np.ndarray
    u: np.ndarray
    c: np.ndarray
    e: np.ndarray
    fs: float
    period: int
    fault: bool

    def rms_per_period(self, period_s: float, n: int | None = None) -> np.ndarray:
        """RMS of e (true y) over consecutive windows of ``period_s`` (e.g. one 600 Hz period),
        over the first n samples (default all)."""
        e = self.e if n is None else self.e[:n]
        w = period_s * self.fs
        k = int(np.floor(e.size / w))
        edges = np.round(np.arange(k + 1) * w).astype(int)
        return np.array([np.sqrt(np.mean(e[a:b] ** 2)) for a, b in itertools.pairwise(edges)])


def simulate_repetitive(
    bench: Any,
    design: Any,
    rc: Any,
    r: Any,
    *,
    target: Any = None,
    noise: bool = True,
    seed: int | None = 0,
    learn_from: int = 0,
) -> RepetitiveResult:
    """Run ``design`` with the repetitive controller ``rc`` on ``bench`` (a ``PMSModel`` or
    ``pms.benches.Bench``) from rest, in Rust (``pms._core.closed_loop_repetitive``); the
    controller learns in place (its table is what it learned by the end). Like
    :func:`pms.simulate_closed_loop`: the bench's LVDT noise on the measurement, its output
    disturbance on both. Errors before ``learn_from`` (samples) are not learned (a lead-in)."""
    from pms.learn import _signal, command_limits
    from pms.simulate import bench_plant

    r = np.ascontiguousarray(_signal(r, "r"))
    tgt = r if target is None else np.ascontiguousarray(_signal(target, "target", r.size))
    if not isinstance(rc, _core.RepetitiveController):
        raise InvalidArgument(f"rc must be a RepetitiveController, got {type(rc).__name__}")
    if int(rc.ahead) != int(design.preview):
        raise InvalidArgument(
            f"rc.ahead = {rc.ahead} must equal the design's preview ({design.preview})"
        )
    fs = float(design.fs)
    n = np.zeros(r.size)
    if noise and float(bench.noise_rms) > 0:
        n = np.random.default_rng(seed).normal(0.0, float(bench.noise_rms), r.size)
    hook = getattr(bench, "disturbance_signal", None)
    d = np.asarray(hook(r.size, fs), dtype=float) if callable(hook) else None
    if d is not None:
        n = n + d
    plant = bench_plant(bench, fs)
    design.reset()
    y, u, r_f, c = _core.closed_loop_repetitive(
        plant,
        design.core,
        rc,
        r,
        target=tgt,
        noise=np.ascontiguousarray(n),
        preview=int(design.preview),
        limits=command_limits(design),
        learn_from=int(learn_from),
    )
    y = np.asarray(y) if d is None else np.asarray(y) + d
    return RepetitiveResult(
        t=np.arange(r.size) / fs,
        r=r,
        target=tgt,
        r_f=np.asarray(r_f),
        y=y,
        u=np.asarray(u),
        c=np.asarray(c),
        e=tgt - y,
        fs=fs,
        period=int(rc.period),
        fault=bool(design.core.fault),
    )
