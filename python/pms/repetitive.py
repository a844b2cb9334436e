"""Repetitive control: the learning of :mod:`pms.learn` done once per period inside the Rust loop.

    rc = pms.design_repetitive(design, period=100, harmonic_hz=600.0)   # N samples per period
    res = pms.simulate_repetitive(bench, design, rc, r, target=None)      # steps in Rust

The Rust ``RepetitiveController`` keeps a correction table c indexed by the phase j mod N and
refreshes every entry once per period (``pms_core::repetitive``):

    c[j] = Σ_{m=−M..M} q[|m|] · (c + γ·e[· + ℓ])[j − N + m],   r_cmd = clip(r + c, travel)

- Q (the symmetric FIR q) is the periodic robustness filter of :func:`pms.learn.learning_filter`
  on the N-point grid of the period's harmonics, realised exactly as a zero-phase FIR of
  M = N/2 taps (on a periodic signal a circular filter of N points is a FIR of half-length N/2):
  it passes the reference's harmonics (``harmonic_hz``) where the convergence condition holds
  and blocks the other harmonics of the period.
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
  step's transient; the feedback rejects those. Off the grid Q's FIR is not 0: the DC bin's
  lobe passes 0.5-0.9 at 50-120 Hz, so a tone residue there is learned and played back a table
  period later (held-out seed 100, periods 31-40 after the 20 ms lead-in: 0.0212 µm with the
  table, 0.0153 with it held at 0; switched on at 0.25 s, the loop settled: 0.0053).

N must be a whole number of samples: at 20 kHz a 600 Hz sine has 33⅓ samples per period, so the
table covers three periods (N = 100) and Q blocks the 200 / 400 Hz bins in between.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Any

import numpy as np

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


def rc_check(design: Any, rc: Any, *, model: Any = None, model_error: Any = None, **kw: Any):
    """ρ = max_k |Q_k|(|1 − γ z^ℓ T̂_k| + γ|T̂_k| W_cl,k) over the period's harmonics."""
    N = int(rc.period)
    lf = learning_filter(design, 2 * N, model=model, model_error=model_error, period=N, **kw)
    Qk = _fir_response(np.asarray(rc.taps), lf.f, lf.fs)
    z = np.exp(2j * np.pi * lf.f / lf.fs)
    g = float(rc.gain)
    return float(
        np.max(np.abs(Qk) * (np.abs(1 - g * z ** int(rc.lead) * lf.T) + g * np.abs(lf.T) * lf.W_cl))
    )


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
    **filter_options: Any,
) -> Any:
    """A ``RepetitiveController`` for ``design`` and a reference of ``period`` samples (see the
    module doc). ``model`` / ``model_error``: the identified model and its W_m, as for
    :func:`pms.learn`. c_max defaults to the travel's span; ``guard`` (≥ 1, ``inf`` off; 3: one
    period's score is noisier than a trial's, the start-up transient is not monotone and an
    output step of the bench grows the error without the learning being at fault: 1.3 tripped
    on the paper bench's transient and slowed it from 0.0056 to 0.0090 µm, 2 tripped on
    two_modes_disturbed's step and the ramp back kicked its loop into saturation, 0.17 → 4.1
    µm, measured while the ramp back still stepped the command) and ``max_command_gain`` (None: off) as in the module doc. Raises InvalidArgument when
    no lead gives ρ < 1."""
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
    q = _taps_from_grid(Qk, N)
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
