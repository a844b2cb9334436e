"""Frequency responses and loop margins.

:func:`freqresp_hz` evaluates a continuous python-control system at frequencies in Hz;
:func:`margins_from_response` reads the margins off a loop response sampled on a dense grid
(fast enough for a grid search); :func:`loop_margins` computes them exactly from the systems
(python-control's ``stability_margins``); :func:`filter_statespace` gives the (A, B, C, D) of a
discrete pms filter so that a sampled loop can be checked for stability.
"""

from __future__ import annotations

from typing import Any

import control
import numpy as np

__all__ = ["filter_statespace", "freqresp_hz", "loop_margins", "margins_from_response"]


def freqresp_hz(sys: Any, f_hz: np.ndarray) -> np.ndarray:
    """Complex frequency response of a continuous python-control system at f_hz (Hz)."""
    s = 2j * np.pi * np.asarray(f_hz, dtype=float)
    return np.asarray(sys(s), dtype=complex).reshape(s.shape)


def margins_from_response(L: np.ndarray, w: np.ndarray) -> tuple[float, float, float, float]:
    """(gain margin, phase margin °, peak |S|, crossover Hz) of a loop sampled densely on w."""
    S = 1.0 / (1.0 + L)
    ms = float(np.abs(S).max())
    ph = np.unwrap(np.angle(L))
    mag = np.abs(L)
    # phase crossings of −180° (mod 360°)
    k = np.floor((ph + np.pi) / (2 * np.pi))
    cross = np.nonzero(np.diff(k) != 0)[0]
    gm = min((1.0 / mag[i] for i in cross), default=np.inf)
    gc = np.nonzero(np.diff(np.sign(mag - 1.0)) != 0)[0]
    pm = min((np.degrees(np.mod(ph[i] + np.pi, 2 * np.pi)) for i in gc), default=180.0)
    fc = float(w[gc[0]] / (2 * np.pi)) if len(gc) else 0.0
    return float(gm), float(pm), ms, fc


def filter_statespace(f: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """(A, B (m×1), C (1×m), D) of a discrete SOS or state-space filter: SOS sections in series."""
    if hasattr(f, "A"):
        A, B, C = (np.atleast_2d(np.asarray(m, dtype=float)) for m in (f.A, f.B, f.C))
        return A, B.reshape(-1, 1), C.reshape(1, -1), float(np.asarray(f.D).reshape(-1)[0])
    import scipy.signal as sg

    A = np.zeros((0, 0))
    B = np.zeros((0, 1))
    C = np.zeros((1, 0))
    D = 1.0
    for row in np.asarray(f.sos, dtype=float):
        a, b, c, d = sg.tf2ss(row[:3], row[3:])
        a, b, c = np.atleast_2d(a), np.atleast_2d(b).reshape(-1, 1), np.atleast_2d(c).reshape(1, -1)
        d = float(np.asarray(d).reshape(-1)[0])
        # series: previous (A, B, C, D) feeds this section
        n, m = A.shape[0], a.shape[0]
        A2 = np.zeros((n + m, n + m))
        A2[:n, :n] = A
        A2[n:, :n] = b @ C
        A2[n:, n:] = a
        B = np.vstack([B, b * D])
        C = np.hstack([d * C, c])
        A = A2
        D = d * D
    return A, B, C, D


def loop_margins(G, K, k: float = 1.0) -> dict:
    """Margins of the negative-feedback loop L = k·G·K (u = K (r − y)).

    Returns stable (closed loop), gm (gain margin, ratio), pm (deg), crossover_hz,
    S_20hz = |S(j2π·20)|, S_600hz = |S(j2π·600)|, L_20hz = |L(j2π·20)|.
    """
    L = control.ss(k * control.ss(G) * control.ss(K))
    cl = control.feedback(L, 1)
    stable = bool(np.all(np.linalg.eigvals(np.asarray(cl.A)).real < 0)) if cl.nstates else True
    try:
        with np.errstate(over="ignore", invalid="ignore"):  # its polynomial step on high orders
            gm, pm, _, _, wc, _ = control.stability_margins(L, returnall=False)
    except np.linalg.LinAlgError:
        # python-control finds the crossings as roots of L's polynomials, which overflow for
        # high orders (a 30-state K on a 16-state G: "Array must not contain infs or NaNs");
        # then on a dense grid (0.001 Hz – 1 MHz, 0.1 % spacing) from the state space
        f = np.logspace(-3, 6, 20001)
        gm, pm, _, fc = margins_from_response(freqresp_hz(L, f), 2 * np.pi * f)
        wc = 2 * np.pi * fc if fc > 0 else np.nan

    def absS(f):
        Lj = complex(freqresp_hz(L, np.array([f]))[0])
        return abs(1.0 / (1.0 + Lj)), abs(Lj)

    s20, l20 = absS(20.0)
    s600, _ = absS(600.0)
    return {
        "stable": stable,
        "gm": float(gm),
        "pm": float(pm),
        "crossover_hz": float(wc / (2 * np.pi)) if np.isfinite(wc) else float("nan"),
        "S_20hz": s20,
        "S_600hz": s600,
        "L_20hz": l20,
    }
