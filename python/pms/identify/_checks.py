"""Input checks shared by the fits: every rejection is a ValueError that says what is missing."""

from __future__ import annotations

import numpy as np


def as_signal(name: str, x, *, min_len: int = 1) -> np.ndarray:
    """A finite 1-D float64 array of at least ``min_len`` samples, or ValueError."""
    a = np.asarray(x, dtype=float)
    if a.ndim != 1:
        raise ValueError(f"{name} must be a 1-D array, got shape {a.shape}")
    if a.size < min_len:
        raise ValueError(f"{name} is too short: {a.size} samples, need at least {min_len}")
    bad = ~np.isfinite(a)
    if bad.any():
        raise ValueError(
            f"{name} contains {int(bad.sum())} non-finite values (NaN/inf), first at index "
            f"{int(np.argmax(bad))}"
        )
    return a


def pair(u, y, *, min_len: int, what: str) -> tuple[np.ndarray, np.ndarray]:
    """Check u, y as a recorded input/output pair for ``what`` (named in the messages)."""
    u = as_signal(f"{what}: u", u, min_len=min_len)
    y = as_signal(f"{what}: y", y, min_len=min_len)
    if u.size != y.size:
        raise ValueError(f"{what}: u and y differ in length ({u.size} vs {y.size} samples)")
    if np.ptp(u) == 0.0:
        raise ValueError(f"{what}: the input u is constant, it excites nothing")
    if np.ptp(y) == 0.0:
        raise ValueError(f"{what}: the output y is constant, the sensor records nothing")
    return u, y


def positive(name: str, v) -> float:
    v = float(v)
    if not (np.isfinite(v) and v > 0):
        raise ValueError(f"{name} must be a positive finite number, got {v!r}")
    return v


def in_range(name: str, u: np.ndarray, u_min: float, u_max: float) -> None:
    lo, hi = float(np.min(u)), float(np.max(u))
    # A hair of tolerance for float round-off of a signal that is meant to touch the limits.
    tol = 1e-9 * (u_max - u_min)
    if lo < u_min - tol or hi > u_max + tol:
        raise ValueError(
            f"{name} spans [{lo:g}, {hi:g}] V, outside the input range [{u_min:g}, {u_max:g}] V"
        )
