"""Output disturbances seen in an identification record: a step during the first rest, tones.

A bench's output may carry a step (a bump, a thermal jump) and floor vibration (tones at
50-150 Hz) on top of the stage's response. Both would bias the fits (the step moves the
hysteresis offset; a tone that is not on a multisine line leaks into the neighbouring lines
and into the quasi-static rows), so they are measured where the stage itself is still and
removed from the whole record:

* tones: in the second half of the long creep hold the stage creeps by a smooth drift only;
  after a cubic detrend the largest spectral lines between 20 and 400 Hz whose power stands
  out of the median PSD by 30× are tones, their frequency refined to a fraction of a mHz by
  least squares over the whole hold (so their phase stays coherent across the run);
* the step: in the rest before the first creep step, with the tones taken out, the output
  follows a smooth trend (the creep of the level it starts at); a jump in it larger than 6
  standard errors of what is left (the noise, or more where the rest holds something else) is
  a step (time by the least squares). The tones come first: left in, two tones of 0.15 and
  0.10 µm made a false 0.19 µm step at the end of the rest on tuning seed 1 (its true step is
  6 nm), moving Γ̂'s offset and the whole-signal NRMSE to 0.36 %.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.optimize
import scipy.signal

__all__ = ["OutputDisturbance", "estimate"]


@dataclass(frozen=True)
class OutputDisturbance:
    """What was found: a step (µm at s, 0 if none) and tones (Hz, amplitude µm, phase rad)."""

    step_um: float
    step_time: float
    tones: tuple[tuple[float, float, float], ...]

    def signal(self, n: int, fs: float) -> np.ndarray:
        """The disturbance at the n samples of a record at fs from t = 0."""
        return self.signal_at(np.arange(n) / fs)

    def signal_at(self, t) -> np.ndarray:
        """The disturbance at times t (s from the record's start)."""
        t = np.asarray(t, float)
        n = t.size
        d = np.where(t >= self.step_time, self.step_um, 0.0) if self.step_um else np.zeros(n)
        for f, a, ph in self.tones:
            d = d + a * np.sin(2 * np.pi * f * t + ph)
        return d

    def describe(self) -> str:
        parts = []
        if self.step_um:
            parts.append(f"output step {self.step_um:+.3f} µm at {1e3 * self.step_time:.0f} ms")
        for f, a, _ in self.tones:
            parts.append(f"tone {a:.3f} µm at {f:.2f} Hz")
        return ", ".join(parts) if parts else "none found"


def _tones(y: np.ndarray, t0: float, fs: float, max_tones: int = 3):
    n = y.size
    t = t0 + np.arange(n) / fs
    tt = (t - t.mean()) / np.ptp(t)
    r = y - np.polyval(np.polyfit(tt, y, 3), tt)
    out = []
    for _ in range(max_tones):
        nper = min(n, int(8 * fs))
        f, P = scipy.signal.welch(r, fs, nperseg=nper)
        band = (f >= 20) & (f <= 400)
        if not band.any():
            break
        k = np.flatnonzero(band)[np.argmax(P[band])]
        if P[k] < 30 * np.median(P[band]):
            break
        f0 = f[k]

        def res(v, r=r):
            fr, a, b = v
            return r - a * np.sin(2 * np.pi * fr * t) - b * np.cos(2 * np.pi * fr * t)

        # amplitude at f0 by linear least squares, then all three refined
        S, C = np.sin(2 * np.pi * f0 * t), np.cos(2 * np.pi * f0 * t)
        ab, *_ = np.linalg.lstsq(np.column_stack([S, C]), r, rcond=None)
        # a coarse frequency search inside the Welch bin first (the phase wraps quickly)
        best = None
        for df in np.linspace(-fs / nper, fs / nper, 41):
            fr = f0 + df
            M = np.column_stack([np.sin(2 * np.pi * fr * t), np.cos(2 * np.pi * fr * t)])
            c, *_ = np.linalg.lstsq(M, r, rcond=None)
            ss = float(np.sum((r - M @ c) ** 2))
            if best is None or ss < best[0]:
                best = (ss, fr, c)
        _, fr, ab = best
        sol = scipy.optimize.least_squares(res, [fr, *ab], x_scale=[1e-3, 0.01, 0.01])
        fr, a, b = sol.x
        amp = float(np.hypot(a, b))
        out.append((float(fr), amp, float(np.arctan2(b, a))))
        r = res(sol.x, r)
    return out


def estimate(y: np.ndarray, fs: float, rest: slice, hold: slice, noise_rms: float):
    """Find the disturbance in a record: ``rest`` a stretch where the stage is at rest (the
    first samples), ``hold`` a long static hold (the creep's). Returns an OutputDisturbance."""
    y = np.asarray(y, float)
    tones = []
    yh = y[hold]
    if yh.size > 4 * fs:
        half = yh[yh.size // 2 :]
        t0 = ((hold.start or 0) + yh.size // 2) / fs
        tones = _tones(half, t0, fs)
    step, t_step = 0.0, 0.0
    yr = y[rest]
    if tones:
        t_rest = ((rest.start or 0) + np.arange(yr.size)) / fs
        yr = yr - OutputDisturbance(0.0, 0.0, tuple(tones)).signal_at(t_rest)
    if yr.size >= 200:
        # Quadratic trend (the creep's response to the rest level) plus a step, scanned over
        # candidate instants (1 ms grid); a step is kept when it explains 6 standard errors.
        sigma = max(noise_rms, 1e-12)
        tt = np.arange(yr.size) / yr.size
        base = np.column_stack([np.ones(yr.size), tt, tt**2])
        best = None
        for k in range(20, yr.size - 20, max(1, round(0.001 * fs))):
            M = np.column_stack([base, (np.arange(yr.size) >= k).astype(float)])
            c, *_ = np.linalg.lstsq(M, yr, rcond=None)
            ss = float(np.sum((yr - M @ c) ** 2))
            if best is None or ss < best[0]:
                best = (ss, k, c[3])
        ss, k, h = best
        # the scatter left about trend + step: the noise, or what else the rest holds
        sigma = max(sigma, float(np.sqrt(ss / (yr.size - 5))))
        se = sigma * np.sqrt(1.0 / k + 1.0 / (yr.size - k)) * 2.0  # trend terms correlate
        if abs(h) > 6.0 * se:
            step, t_step = float(h), float((rest.start or 0) + k) / fs
    return OutputDisturbance(step, t_step, tuple(tones))
