"""Observer-form anti-windup: a tracking gain L for a discrete state-space feedback K.

While the amplifier clips u, K's state is driven as x⁺ = A x + B e + L (u_applied − u_wanted),
so during saturation it evolves with A − L C against the voltage actually applied
(Åström & Rundqwist 1989, "Integrator windup and how to avoid it"). For a PI this is
back-calculation; for a K with a lightly damped mode at the reference (a reference-aware
H∞ design) it keeps that mode turning, where conditional integration freezes it mid-swing
and can lock the loop at a limit.

L is the steady-state Kalman gain of K's own realisation: K seen as a system driven by e
(process noise through B) whose output is read with noise of the feedthrough's size. The
Riccati solution makes A − L C stable for any observable K and needs no per-controller
tuning. ``ridge`` regularises both covariances (relative to ‖B‖² and D² + ‖C‖²), so a K with
D = 0 or a pole on the unit circle (an integrator) still gives a well-posed equation.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from pms._core import StateSpaceFilter
from pms.errors import DesignInfeasible

#: relative regularisation of the Riccati covariances
RIDGE = 1e-3


def tracking_gain(A, B, C, D, *, ridge: float = RIDGE) -> np.ndarray:
    """The anti-windup gain L (n,) of x⁺ = A x + B e, y = C x + D e; A − L C is Schur.

    Raises DesignInfeasible if the Riccati equation has no stabilising solution (K not
    detectable from its output).
    """
    A = np.atleast_2d(np.asarray(A, dtype=float))
    n = A.shape[0]
    B = np.asarray(B, dtype=float).reshape(n, 1)
    C = np.asarray(C, dtype=float).reshape(1, n)
    D = float(np.asarray(D, dtype=float).reshape(-1)[0])
    if n == 0:
        return np.zeros(0)
    b2 = float((B.T @ B)[0, 0])
    r0 = D * D + float((C @ C.T)[0, 0])
    Q = B @ B.T + ridge * max(b2, 1e-300) * np.eye(n)
    R = np.array([[D * D + ridge * max(r0, 1e-300)]])
    try:
        P = scipy.linalg.solve_discrete_are(A.T, C.T, Q, R)
    except (np.linalg.LinAlgError, ValueError) as err:
        raise DesignInfeasible(f"anti-windup tracking gain: no Riccati solution ({err})") from err
    L = (A @ P @ C.T @ np.linalg.inv(C @ P @ C.T + R)).ravel()
    radius = float(np.max(np.abs(np.linalg.eigvals(A - np.outer(L, C)))))
    if not np.all(np.isfinite(L)) or radius >= 1.0:
        raise DesignInfeasible(
            f"anti-windup tracking gain: A − L C has spectral radius {radius:.6g} ≥ 1"
        )
    return L


def with_tracking(f: StateSpaceFilter, *, ridge: float = RIDGE) -> StateSpaceFilter:
    """The same state-space filter (at rest) carrying its tracking gain."""
    L = tracking_gain(f.A, f.B, f.C, f.D, ridge=ridge)
    return StateSpaceFilter(f.A, f.B, f.C, f.D, tracking=L)
