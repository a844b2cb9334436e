"""Experiment signals to play on a rig for identification (paper §5.1).

Every generator returns an :class:`Experiment`: the input array ``u`` (V) at ``fs`` (Hz), its
duration, and the sample ranges the fits use. All signals start at ``u_start`` (default
``u_min``), which on a Preisach plant wipes the hysteresis memory (every relay down), so a fit
knows the memory state at the first sample; all values stay inside ``[u_min, u_max]``.

Three experiments, in the order :func:`pms.identify.identify_model` plays them:

* :func:`creep_step` — a long up-step followed by a shorter down-step (creep, eq. 13). Default
  150 s + 60 s. The second step is the held-out validation of the creep fit.
* :func:`multisine` — a periodic, random-phase, log-spaced multisine of small amplitude around an
  operating point (electric and vibration dynamics, eqs. 2, 7, 12). Default: lines from 2 Hz to
  4 kHz, 1 s period, peak amplitude 5 % of the range.
* :func:`reversal_sequence` built by :func:`forc_levels` (first-order reversal curves, the fit
  data) and :func:`decaying_levels` (decaying triangles, the validation data) for the Preisach
  weights. The segments between reversal points are raised-cosine shaped, so that the input
  velocity is zero at every reversal: the plant is then quasi-static exactly where the branch
  values matter most.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np

from pms import _checks

__all__ = [
    "Experiment",
    "check_range",
    "chirp",
    "creep_step",
    "crest_factor",
    "decaying_levels",
    "forc_levels",
    "multisine",
    "operating",
    "random_levels",
    "reversal_sequence",
    "stretched",
]


@dataclass(frozen=True)
class Experiment:
    """An input to play at ``fs`` and what the fits need to know about it.

    ``fit`` and ``validate`` are ``slice`` objects into ``u`` (and into the measured ``y``);
    ``info`` holds generator-specific facts (step times, multisine period, reversal indices).
    """

    name: str
    u: np.ndarray
    fs: float
    fit: slice
    validate: slice
    info: dict = field(default_factory=dict)

    @property
    def duration(self) -> float:
        """Bench time in seconds."""
        return self.u.size / self.fs


def check_range(u_min: float, u_max: float) -> None:
    """Raise ValueError unless ``u_min < u_max`` are finite numbers."""
    if not (np.isfinite(u_min) and np.isfinite(u_max)):
        raise ValueError(f"u_min and u_max must be finite, got {u_min!r}, {u_max!r}")
    if not u_max > u_min:
        raise ValueError(f"u_max must exceed u_min, got u_min={u_min!r}, u_max={u_max!r}")


def _check_level(name: str, v: float, u_min: float, u_max: float) -> float:
    v = float(v)
    if not (np.isfinite(v) and u_min <= v <= u_max):
        raise ValueError(f"{name}={v!r} is outside the input range [{u_min}, {u_max}] V")
    return v


def _cosine_move(a: float, b: float, n: int) -> np.ndarray:
    """n samples from a (exclusive) to b (inclusive) along a raised cosine (zero end slopes)."""
    s = np.arange(1, n + 1) / n
    x = a + (b - a) * 0.5 * (1.0 - np.cos(np.pi * s))
    x[-1] = b  # exactly, and never past either end by a rounding error
    return np.clip(x, min(a, b), max(a, b))


def creep_step(
    fs: float,
    *,
    u_min: float,
    u_max: float,
    u_low: float | None = None,
    u_high: float | None = None,
    u_back: float | None = None,
    settle: float = 0.5,
    hold: float = 150.0,
    hold_back: float = 60.0,
    edge: float = 0.005,
) -> Experiment:
    """Long step for the creep: ``u_low`` for ``settle`` s, up to ``u_high`` for ``hold`` s,
    then down to ``u_back`` for ``hold_back`` s.

    Defaults: ``u_low = u_min``, ``u_high`` at 80 % and ``u_back`` at 50 % of the range. The
    edges are raised-cosine ramps of ``edge`` s (a real amplifier cannot step; the hysteresis is
    rate independent, so only the edge's mid-time matters to the slow creep). The up-step
    (``fit``) is fitted; the down-step (``validate``) checks the fit with only its amplitude
    free. ``hold`` should cover the slowest creep time constant two or three times (the paper's
    slowest pole, 0.0142 rad/s, is 70 s). Bench time ``settle + hold + hold_back``.
    """
    fs = _checks.check_fs(fs)
    check_range(u_min, u_max)
    span = u_max - u_min
    u_low = _check_level("u_low", u_min if u_low is None else u_low, u_min, u_max)
    u_high = _check_level("u_high", u_min + 0.8 * span if u_high is None else u_high, u_min, u_max)
    u_back = _check_level("u_back", u_min + 0.5 * span if u_back is None else u_back, u_min, u_max)
    if not (u_high > u_low and u_back < u_high):
        raise ValueError("creep_step needs u_low < u_high and u_back < u_high")
    if min(settle, hold, hold_back) <= 0 or edge < 0:
        raise ValueError("settle, hold and hold_back must be positive, edge non-negative")
    n0, n1, n2 = (round(t * fs) for t in (settle, hold, hold_back))
    ne = max(1, round(edge * fs))
    if ne >= min(n1, n2):
        raise ValueError("edge must be shorter than the holds")
    u = np.empty(n0 + n1 + n2)
    u[:n0] = u_low
    u[n0 : n0 + ne] = _cosine_move(u_low, u_high, ne)
    u[n0 + ne : n0 + n1] = u_high
    u[n0 + n1 : n0 + n1 + ne] = _cosine_move(u_high, u_back, ne)
    u[n0 + n1 + ne :] = u_back
    # Effective step instants: the middle of each symmetric edge (in seconds from sample 0).
    t_up = (n0 + 0.5 * (ne + 1) - 1) / fs
    t_down = (n0 + n1 + 0.5 * (ne + 1) - 1) / fs
    return Experiment(
        "creep_step",
        u,
        fs,
        fit=slice(0, n0 + n1),
        validate=slice(n0 + n1, u.size),
        info={"t_up": t_up, "t_down": t_down, "u_levels": (u_low, u_high, u_back), "pre": n0},
    )


def multisine(
    fs: float,
    *,
    u_min: float,
    u_max: float,
    u_op: float | None = None,
    amplitude: float | None = None,
    f_min: float = 2.0,
    f_max: float = 4000.0,
    period: float = 1.0,
    periods: int = 10,
    lines: int = 300,
    seed: int = 0,
    ramp: float = 0.5,
    u_start: float | None = None,
    tilt: float = 0.0,
) -> Experiment:
    """Periodic random-phase multisine around ``u_op`` (small signal, for the linear dynamics).

    Lines lie on the period's frequency grid ``k/period`` between ``f_min`` and ``f_max``, about
    ``lines`` of them log-spaced (every grid line at the low end), with equal amplitudes and
    random phases (``seed``); the whole is scaled to a peak of ``amplitude`` V about ``u_op``.
    Defaults: ``u_op`` mid-range, ``amplitude`` 5 % of the range. The signal ramps from
    ``u_start`` (default ``u_min``) to ``u_op`` in ``ramp`` s, then plays ``periods + 1``
    periods; the first is a transient and is not used. ``fit`` covers the first half of the
    steady periods, ``validate`` the second half, which plays a different phase realisation
    (``seed + 1``): a fit on one is checked on the other. Bench time ``ramp + (periods + 2) *
    period`` s.
    """
    fs = _checks.check_fs(fs)
    check_range(u_min, u_max)
    span = u_max - u_min
    u_op = _check_level("u_op", u_min + 0.5 * span if u_op is None else u_op, u_min, u_max)
    amplitude = 0.05 * span if amplitude is None else float(amplitude)
    if not (amplitude > 0 and u_min <= u_op - amplitude and u_op + amplitude <= u_max):
        raise ValueError(
            f"multisine u_op ± amplitude = {u_op} ± {amplitude} V leaves [{u_min}, {u_max}] V"
        )
    u_start = _check_level("u_start", u_min if u_start is None else u_start, u_min, u_max)
    n_per = round(period * fs)
    k_min = max(1, int(np.ceil(f_min * period)))
    k_max = int(np.floor(min(f_max, 0.45 * fs) * period))
    if k_max <= k_min or periods < 2:
        raise ValueError("multisine needs f_min < f_max < 0.45 fs, and at least 2 periods")
    k = np.unique(np.round(np.geomspace(k_min, k_max, lines)).astype(int))
    half = periods // 2
    blocks = []
    for s in (seed, seed + 1):
        phase = np.random.default_rng(s).uniform(0.0, 2.0 * np.pi, k.size)
        t = np.arange(n_per) / fs
        amp = np.maximum(1.0, k / period / 300.0) ** tilt
        x = (amp * np.cos(2.0 * np.pi * np.outer(t, k / period) + phase)).sum(axis=1)
        x *= amplitude / np.max(np.abs(x))
        blocks.append(x)
    n_ramp = max(1, round(ramp * fs))
    u = np.concatenate(
        [
            [u_start],
            _cosine_move(u_start, u_op, n_ramp - 1) if n_ramp > 1 else [],
            u_op + np.tile(blocks[0], half + 1),
            u_op + np.tile(blocks[1], periods - half + 1),
        ]
    )
    a = n_ramp + n_per  # after the transient period of the first realisation
    b = n_ramp + (half + 1) * n_per
    return Experiment(
        "multisine",
        u,
        fs,
        fit=slice(a, b),
        validate=slice(b + n_per, u.size),
        info={"period": n_per / fs, "freqs": k / period, "u_op": u_op, "amplitude": amplitude},
    )


def chirp(
    fs: float,
    *,
    u_min: float,
    u_max: float,
    u_op: float | None = None,
    amplitude: float | None = None,
    f0: float = 5.0,
    f1: float = 3000.0,
    sweep: float = 4.0,
    repeats: int = 6,
    ramp: float = 0.5,
    u_start: float | None = None,
) -> Experiment:
    """Repeated logarithmic sine sweeps f0 → f1 Hz of ``sweep`` s about ``u_op`` (the
    non-periodic alternative to :func:`multisine`; fit with Welch segments, see
    :func:`pms.identify.linear`). Defaults as for :func:`multisine`; the sweeps are back to
    back, so the record is stationary enough for Welch averaging. ``fit`` is the first half
    of the sweeps, ``validate`` the second. Bench time ``ramp + repeats · sweep`` s.
    """
    import scipy.signal

    fs = _checks.check_fs(fs)
    check_range(u_min, u_max)
    span = u_max - u_min
    u_op = _check_level("u_op", u_min + 0.5 * span if u_op is None else u_op, u_min, u_max)
    amplitude = 0.05 * span if amplitude is None else float(amplitude)
    if not (amplitude > 0 and u_min <= u_op - amplitude and u_op + amplitude <= u_max):
        raise ValueError(
            f"chirp u_op ± amplitude = {u_op} ± {amplitude} V leaves [{u_min}, {u_max}] V"
        )
    if not (0 < f0 < f1 < 0.5 * fs) or repeats < 2 or sweep <= 0:
        raise ValueError("chirp needs 0 < f0 < f1 < fs/2, a positive sweep and 2+ repeats")
    u_start = _check_level("u_start", u_min if u_start is None else u_start, u_min, u_max)
    n_sw = round(sweep * fs)
    t = np.arange(n_sw) / fs
    one = amplitude * scipy.signal.chirp(t, f0, sweep, f1, method="logarithmic", phi=-90.0)
    n_ramp = max(1, round(ramp * fs))
    u = np.concatenate(
        [
            [u_start],
            _cosine_move(u_start, u_op, n_ramp - 1) if n_ramp > 1 else [],
            u_op + np.tile(one, repeats),
        ]
    )
    mid = n_ramp + (repeats // 2) * n_sw
    return Experiment(
        "chirp",
        u,
        fs,
        fit=slice(n_ramp, mid),
        validate=slice(mid, u.size),
        info={"f0": f0, "f1": f1, "sweep": sweep, "u_op": u_op, "amplitude": amplitude},
    )


def forc_levels(u_min: float, u_max: float, n: int) -> np.ndarray:
    """Reversal levels of ``n`` first-order reversal curves on the grid of ``n`` cells.

    From ``u_min`` up to ``u_max``, then for each grid edge β = u_max − h, …, u_min down to β and
    back up to ``u_max``: every (α, β) cell of the Preisach triangle is crossed.
    """
    check_range(u_min, u_max)
    edges = np.linspace(u_min, u_max, n + 1)
    levels = [u_min, u_max]
    for beta in edges[-2::-1]:
        levels += [beta, u_max]
    return np.clip(np.asarray(levels), u_min, u_max)


def decaying_levels(u_min: float, u_max: float, cycles: int = 12) -> np.ndarray:
    """Decaying triangle: u_min, u_max, then alternating reversals shrinking to mid-range."""
    check_range(u_min, u_max)
    c, a = 0.5 * (u_min + u_max), 0.5 * (u_max - u_min)
    amp = a * np.linspace(1.0, 0.05, cycles)
    levels = [u_min]
    for x in amp:
        levels += [c + x, c - x]
    return np.clip(np.asarray(levels), u_min, u_max)  # c ± a may round past the ends


def random_levels(u_min: float, u_max: float, count: int = 40, seed: int = 0) -> np.ndarray:
    """Random reversal levels (alternating up/down moves of random size) inside the range."""
    check_range(u_min, u_max)
    rng = np.random.default_rng(seed)
    levels = [u_min]
    up = True
    for _ in range(count):
        x = levels[-1]
        lo, hi = (x, u_max) if up else (u_min, x)
        levels.append(
            lo + (hi - lo) * rng.uniform(0.2, 1.0) if up else hi - (hi - lo) * rng.uniform(0.2, 1.0)
        )
        up = not up
    return np.clip(np.asarray(levels), u_min, u_max)


def reversal_sequence(
    fs: float,
    levels: np.ndarray,
    *,
    u_min: float,
    u_max: float,
    speed: float | None = None,
    dwell: float = 0.0,
    name: str = "quasi_static",
) -> Experiment:
    """Quasi-static input through the given reversal ``levels`` (V).

    Raised-cosine moves between consecutive levels with peak slew ``speed`` V/s (default: the
    range in 1 s), each followed by ``dwell`` s at the level. Each reversal is a single sample at
    exactly its level; ``info["turns"]`` lists those sample indices. The whole signal is the
    ``fit`` range (there is no split: play a second sequence to validate). Bench time:
    ``sum(π |Δ| / (2 speed)) + dwell · len(levels)``.
    """
    fs = _checks.check_fs(fs)
    check_range(u_min, u_max)
    lv = np.asarray(levels, dtype=float)
    if lv.ndim != 1 or lv.size < 2 or not np.all(np.isfinite(lv)):
        raise ValueError("levels must be a finite 1-D array of at least two reversal levels")
    if lv.min() < u_min or lv.max() > u_max:
        raise ValueError(f"levels leave the input range [{u_min}, {u_max}] V")
    speed = (u_max - u_min) if speed is None else float(speed)
    if not speed > 0:
        raise ValueError("speed must be positive (V/s)")
    parts = [np.array([lv[0]])]
    turns = [0]
    n_dwell = round(dwell * fs)
    pos = 1
    for a, b in itertools.pairwise(lv):
        if n_dwell:
            parts.append(np.full(n_dwell, a))
            pos += n_dwell
        n = max(2, int(np.ceil(np.pi * abs(b - a) / (2.0 * speed) * fs)))
        parts.append(_cosine_move(a, b, n))
        pos += n
        turns.append(pos - 1)
    if n_dwell:
        parts.append(np.full(n_dwell, lv[-1]))
    u = np.concatenate(parts)
    return Experiment(
        name,
        u,
        fs,
        fit=slice(0, u.size),
        validate=slice(0, 0),
        info={"turns": np.asarray(turns), "levels": lv},
    )


def operating(
    fs: float,
    *,
    u_min: float,
    u_max: float,
    center: float | None = None,
    triangle: float = 40.0,
    f_triangle: float = 2.0,
    amplitude: float = 8.0,
    f_min: float = 1.0,
    f_max: float = 1500.0,
    lines: int = 250,
    periods: int = 4,
    seed: int = 10,
    tilt: float = 0.0,
    u_start: float | None = None,
    crest: int = 0,
) -> Experiment:
    """Operating-kind input: a random-phase multisine riding on a slow triangle (a scan).

    A triangle of ±``triangle`` V at ``f_triangle`` Hz about ``center`` (default mid-range)
    plus a multisine of peak ``amplitude`` V with about ``lines`` log-spaced lines between
    ``f_min`` and ``f_max`` on the odd multiples of 1 Hz (the triangle's harmonics are the
    odd multiples of ``f_triangle``: with the default 2 Hz they fall on even lines, so the two
    never share a line), random phases (``seed``), line amplitudes ∝ (f/300 Hz)^tilt above 300 Hz;
    ``crest`` > 0 iterations of clipping and restoring the line amplitudes (the phases change)
    lower the multisine's crest factor (peak/RMS) from ≈ 3.9 to ≈ 2.8, so that the same peak
    puts about 1.4× the amplitude on every line. Period 1 s; the signal moves from ``u_start`` (default ``u_min``, which wipes the
    memory) to the start, then plays ``periods + 1`` periods, the first a transient. ``fit``
    and ``validate`` both cover the steady periods (play another ``seed`` to hold out).
    """
    fs = _checks.check_fs(fs)
    check_range(u_min, u_max)
    span = u_max - u_min
    center = u_min + 0.5 * span if center is None else float(center)
    if not (u_min <= center - triangle - amplitude and center + triangle + amplitude <= u_max):
        raise ValueError(
            f"operating signal {center} ± ({triangle} + {amplitude}) V leaves [{u_min}, {u_max}] V"
        )
    if periods < 2:
        raise ValueError("operating needs at least 2 steady periods")
    u_start = _check_level("u_start", u_min if u_start is None else u_start, u_min, u_max)
    n_per = round(fs)
    k_max = int(min(f_max, 0.45 * fs))
    k = np.unique(np.round(np.geomspace(max(1.0, f_min), k_max, lines)).astype(int))
    k = np.unique(np.where(k % 2 == 0, k + 1, k))
    k = k[k <= k_max]
    t = np.arange(n_per) / fs
    phase = np.random.default_rng(seed).uniform(0.0, 2.0 * np.pi, k.size)
    amp = np.maximum(1.0, k / 300.0) ** tilt
    x = _low_crest(amp, k, phase, n_per, int(crest))
    x *= amplitude / np.max(np.abs(x))
    # triangle starting at its bottom: −1 at t = 0, +1 at half a triangle period
    ph = (t * f_triangle) % 1.0
    tri = np.where(ph < 0.5, -1.0 + 4.0 * ph, 3.0 - 4.0 * ph)
    one = np.clip(center + triangle * tri + x, u_min, u_max)
    n_move = max(2, round(0.25 * fs))
    move = _cosine_move(u_start, one[0], n_move)
    u = np.concatenate([[u_start], move, np.tile(one, periods + 1)])
    a = 1 + n_move + n_per
    return Experiment(
        "operating",
        u,
        fs,
        fit=slice(a, u.size),
        validate=slice(a, u.size),
        info={"period": 1.0, "freqs": k.astype(float), "periods": periods, "start": a},
    )


def crest_factor(x: np.ndarray) -> float:
    """Peak over RMS of x about its mean."""
    x = np.asarray(x, float) - np.mean(x)
    return float(np.max(np.abs(x)) / np.sqrt(np.mean(x**2)))


def _low_crest(amp, k, phase, n_per: int, iterations: int) -> np.ndarray:
    """One period (n_per samples) of Σ amp_i cos(2π k_i t + φ_i) over a 1 s period (k_i whole
    Hz); with ``iterations`` > 0 the phases are changed by clipping at 1.6 × the RMS and
    projecting back onto the line amplitudes (Van der Ouderaa, Schoukens & Renneboog, 1988),
    keeping the lowest crest factor met (2.8 from 3.9 for 300 log-spaced lines to 6 kHz)."""
    k = np.asarray(k, int)
    spec = np.zeros(n_per // 2 + 1, complex)
    spec[k] = amp * np.exp(1j * phase)
    x = np.fft.irfft(spec, n_per)
    best, best_cf = x, crest_factor(x)
    for _ in range(iterations):
        level = 1.6 * np.sqrt(np.mean(x**2))
        X = np.fft.rfft(np.clip(x, -level, level))
        spec = np.zeros_like(spec)
        spec[k] = amp * np.exp(1j * np.angle(X[k]))
        x = np.fft.irfft(spec, n_per)
        cf = crest_factor(x)
        if cf < best_cf:
            best, best_cf = x, cf
    return best


def stretched(e: Experiment, factor: int, *, name: str | None = None) -> Experiment:
    """``e`` played ``factor`` times slower: u linearly interpolated between its samples.

    The sequence of input extrema is e's own (linear interpolation is monotone between
    samples), so a rate-independent hysteresis produces the same outputs at the original
    samples (every ``factor``-th sample); the dynamics, at ``factor`` times lower
    frequencies, then matter little. Used to measure Γ on the operating kind's minor loops
    quasi-statically. ``fit``/``validate`` cover the whole record.
    """
    factor = int(factor)
    if factor < 1:
        raise ValueError(f"stretch factor must be a positive integer, got {factor}")
    k = np.arange((e.u.size - 1) * factor + 1) / factor
    u = np.interp(k, np.arange(e.u.size), e.u)
    whole = slice(0, u.size)
    return Experiment(
        name or f"{e.name}_slow",
        u,
        e.fs,
        fit=whole,
        validate=whole,
        info={"factor": factor, "source": e.name},
    )
