"""Discretisation of continuous SISO systems: ZOH for plants, prewarped Tustin for controllers."""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg
import scipy.signal

from pms._checks import check_fs, check_hz
from pms._core import SosFilter
from pms.lti.realization import cascade_realization
from pms.lti.sos import zpk_to_sos
from pms.lti.zoh import delay_split, phi1_times_t, zoh_delta
from pms.lti.zpk import (
    check_proper_stable,
    match_gain,
    probe_points_z,
    siso_zpk,
    ss_eval,
    ss_zeros,
    zpk_eval,
)

__all__ = ["discrete_zpk", "discretize"]


# Largest accepted mismatch between a computed ZOH zpk and its state-space model.
_ZPK_TOL = 1e-6


def discrete_zpk(
    sys, fs: float, method: str = "zoh", prewarp_hz: float | None = None, *, delay: float = 0.0
):
    """(zeros, poles, gain) in the z-plane of a continuous SISO system sampled at fs (Hz).

    ``method="zoh"``: poles exp(p T) exactly; zeros (including the sampling zeros) are the
    transmission zeros of the ZOH of the cascade realisation; the gain is matched to that
    realisation's frequency response. ``delay`` (s, ZOH only): the exact ZOH of
    G(s)·e^{−s·delay}; with delay = (m + θ)·T the sampled system is z^{−m} times the modified
    z-transform of G at θ (:func:`pms.lti.zoh.zoh_with_delay`): m + 1 more poles at the origin
    and one more zero when θ > 0 (that zero lies outside the unit circle for θ near 1), m more
    poles when θ = 0. ``method="tustin"``: bilinear map, prewarped at ``prewarp_hz`` if given
    (the response is then exact at that frequency).
    """
    fs = check_fs(fs)
    z, p, k = siso_zpk(sys)
    check_proper_stable(z, p)
    T = 1.0 / fs
    if method == "zoh":
        if prewarp_hz is not None:
            raise ValueError("prewarp_hz applies to method='tustin' only")
        return _zoh_zpk(z, p, k, T, fs, delay)
    if delay != 0.0:
        raise ValueError("delay applies to method='zoh' only")
    if method == "tustin":
        fs_eff = fs
        if prewarp_hz is not None:
            w0 = 2 * np.pi * check_hz("prewarp_hz", prewarp_hz, fs)
            fs_eff = w0 / (2 * math.tan(w0 * T / 2))
        zd, pd, kd = scipy.signal.bilinear_zpk(z, p, k, fs_eff)
        return np.asarray(zd, complex), np.asarray(pd, complex), float(np.real(kd))
    raise ValueError(f"method must be 'zoh' or 'tustin', got {method!r}")


def _zoh_zpk(z, p, k, T: float, fs: float, delay: float):
    """The ZOH branch of :func:`discrete_zpk` (with its delay)."""
    m, theta = delay_split(delay, T)
    A, B, C, D = cascade_realization(z, p, k)
    # Zeros from the delta-operator form: in z the first Markov parameter C·B_d shrinks
    # like T^r and falls below the rank tolerance of the zero computation at high rates;
    # in δ = (z - 1)/T the model stays scaled like the continuous one.
    if theta == 0.0:
        Ae, Be, Ce, De = zoh_delta(A, B, C, D, T)
        zeta = ss_zeros(Ae, Be, Ce, De, relative_degree_one=True)
        n_expected = len(p) - 1 if De[0, 0] == 0 else len(p)
        extra_poles = m
    else:
        # y[k] = C x[k] + D u[k-m-1], x[k+1] = Φ x[k] + Γ₁ u[k-m] + Γ₂ u[k-m-1]: with
        # v[k] = u[k-m], H(z) = z^{-m-1}·(C Γ₁ + D + C (zI − Φ)^{-1} (Φ Γ₁ + Γ₂)), whose
        # bracket in δ is the system (A_δ, (Φ Γ₁ + Γ₂)/T, C, C Γ₁ + D): n zeros, no
        # relative degree (C Γ₁ ~ ((1 − θ) T)^r is small but not zero).
        A = np.asarray(A, float)
        n = A.shape[0]
        S1 = phi1_times_t(A, (1.0 - theta) * T)
        G1 = S1 @ B
        G2 = (np.eye(n) + A @ S1) @ (phi1_times_t(A, theta * T) @ B)
        Ae = A @ phi1_times_t(A, T) / T
        Phi = np.eye(n) + T * Ae
        Be = (Phi @ G1 + G2) / T
        Ce = np.asarray(C, float)
        De = Ce @ G1 + np.asarray(D, float)
        zeta = ss_zeros(Ae, Be, Ce, De, count=n if De[0, 0] != 0 else None)
        # θ → 1: the extra zero runs off to infinity (C Γ₁ → 0); past what the pencil
        # resolves it is dropped, and the check against the state space below decides.
        zeta = zeta[np.isfinite(zeta)]
        n_expected = len(zeta) if len(zeta) >= len(p) - 1 else len(p)
        extra_poles = m + 1
    if len(zeta) != n_expected and abs(Ce @ Be)[0, 0] > 0:
        raise ValueError(
            f"ZOH zeros lost at fs = {fs} Hz ({len(zeta)} found, {n_expected} expected): "
            "the sample rate is too high for this system's dynamic range"
        )
    zd = 1.0 + T * zeta
    pd = np.concatenate([np.exp(p * T), np.zeros(extra_poles)]).astype(complex)

    def H(x):
        return ss_eval(Ae, Be, Ce, De, (x - 1.0) / T) / x**extra_poles

    kd = match_gain(zd, pd, H, probe_points_z())
    # The zeros come from an orthogonal reduction that is accurate norm-wise only; when
    # the dynamics sit decades below fs the sampling zeros lose digits. Check the zpk
    # against the state-space model and refuse rather than return a wrong filter.
    probes = [x for x in probe_points_z() if np.min(np.abs(x - pd), initial=1.0) > 1e-3]
    ref = np.array([H(x) for x in probes])
    got = np.array([kd * zpk_eval(zd, pd, x) for x in probes])
    err = np.max(np.abs(got - ref)) / max(np.max(np.abs(ref)), 1e-300)
    if err > _ZPK_TOL:
        raise ValueError(
            f"ZOH zeros inaccurate at fs = {fs} Hz (zpk vs state space {err:.1e}): the "
            "dynamics are too slow for this rate in zpk/SOS form; use zoh() and a "
            "StateSpaceFilter instead"
        )
    return zd, pd, kd


def discretize(sys, fs: float, method: str = "zoh", prewarp_hz: float | None = None):
    """Discretise a continuous SISO python-control system at fs (Hz) into a ``pms.SosFilter``.

    ZOH for plants (exact at the samples for a held input), Tustin for controllers
    (``prewarp_hz`` to make it exact at one frequency). Improper or unstable systems and
    non-finite coefficients raise ValueError.
    """
    return SosFilter(zpk_to_sos(*discrete_zpk(sys, fs, method, prewarp_hz)))
