"""Hand-off of a continuous controller to the Rust core: discretisation at the control rate.

Tustin (bilinear) maps the jω axis onto the unit circle, so stability is preserved and a stable
minimum-phase K stays so; frequencies are warped as ω_c = (2 fs) tan(ω_d / 2 fs), which
``prewarp_hz`` cancels exactly at one frequency. The result is a second-order-section cascade
(``pms.SosFilter``, the default) with poles and zeros paired nearest-first (which keeps the
near-integrator pole of K, z ≈ 1 − 5e-9 at 20 kHz, in a section with its nearest zero), or a
``pms.StateSpaceFilter``.
"""

from __future__ import annotations

import control
import numpy as np
from scipy import signal

from pms._checks import check_fs
from pms._core import SosFilter, StateSpaceFilter

from .hinf import as_statespace

__all__ = ["to_discrete"]


def to_discrete(
    K, fs: float, method: str = "tustin", prewarp_hz: float | None = None, *, form: str = "sos"
):
    """Discretise a continuous SISO controller at ``fs`` Hz into a Rust-backed filter.

    Parameters
    ----------
    K : StateSpace or TransferFunction, continuous time, SISO
    fs : float
        Sample rate in Hz.
    method : "tustin" (default), "zoh" or "matched"
    prewarp_hz : float, optional
        Frequency (Hz, < fs/2) at which the Tustin map is exact.
    form : "sos" → ``pms.SosFilter`` (scipy's (n, 6) rows), "ss" → ``pms.StateSpaceFilter``.
    """
    K = as_statespace(K, "K")
    if K.ninputs != 1 or K.noutputs != 1:
        raise ValueError(f"K must be SISO, has {K.ninputs} inputs and {K.noutputs} outputs")
    fs = check_fs(fs)
    if method not in ("tustin", "zoh", "matched"):
        raise ValueError(f"method must be 'tustin', 'zoh' or 'matched', got {method!r}")
    if form not in ("sos", "ss"):
        raise ValueError(f"form must be 'sos' or 'ss', got {form!r}")
    kw = {}
    if prewarp_hz is not None:
        if method != "tustin":
            raise ValueError("prewarp_hz only applies to method='tustin'")
        if not (np.isfinite(prewarp_hz) and 0 < prewarp_hz < fs / 2):
            raise ValueError(
                f"prewarp_hz must be in (0, fs/2) = (0, {fs / 2:g}), got {prewarp_hz!r}"
            )
        kw["prewarp_frequency"] = 2 * np.pi * prewarp_hz
    Kd = control.sample_system(K, 1.0 / fs, method=method, **kw)
    if form == "ss":
        return StateSpaceFilter(
            np.asarray(Kd.A, float),
            np.asarray(Kd.B, float),
            np.asarray(Kd.C, float),
            np.asarray(Kd.D, float),
        )
    z, p, k = signal.ss2zpk(np.asarray(Kd.A), np.asarray(Kd.B), np.asarray(Kd.C), np.asarray(Kd.D))
    z = z[np.isfinite(z)]
    eig = np.linalg.eigvals(np.asarray(Kd.A, float))
    if len(p) == len(eig) and np.max(np.abs(p), initial=0) > 1 >= np.max(np.abs(eig), initial=0):
        # ss2zpk's poles are the roots of a polynomial: near z = 1 they lose digits (a 7-state
        # K with poles at 0.99999995 and 0.99669 came out with one at 1.0000015). When that
        # pushes one across the unit circle, take them from A's eigenvalues (unchanged
        # otherwise, so every working design keeps its coefficients bit for bit).
        p = eig
    if len(p) == 0:
        sos = np.array([[float(k), 0.0, 0.0, 1.0, 0.0, 0.0]])
    else:
        sos = signal.zpk2sos(z, p, float(np.real(k)), pairing="nearest")
    return SosFilter(sos)
