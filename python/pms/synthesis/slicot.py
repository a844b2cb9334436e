"""Every call pms makes into SLICOT, in one module.

SLICOT is reached through slycot (GPL-2.0; see the README's Licence section). Keeping the calls
here keeps the choice open: a non-GPL backend that provides these two functions replaces
slycot for all of pms.

* :func:`sb10ad` — SB10AD, the γ-optimal H∞ controller from the two Riccati equations
  (used by :mod:`pms.synthesis.hinf`).
* :func:`balanced_truncation` — python-control's ``balred``, which runs SLICOT's AB09 routines
  (used by :mod:`pms.synthesis.reduce`).
* :func:`hinf_norm` — AB13DD, the H∞ (L∞) norm of a stable continuous-time system (used by
  :mod:`pms.synthesis.hinf` to check every controller SB10AD returns against its γ).
"""

from __future__ import annotations

import control
import numpy as np
from slycot import ab13dd, sb10ad
from slycot.exceptions import SlycotError

__all__ = ["SlycotError", "balanced_truncation", "hinf_norm", "sb10ad"]


def balanced_truncation(sys: control.StateSpace, order: int, *, keep_dc: bool):
    """Balanced truncation of a stable system to ``order`` states (DC gain kept with keep_dc)."""
    return control.balred(sys, order, method="matchdc" if keep_dc else "truncate")


def hinf_norm(A, B, C, D, tol: float = 1e-8) -> float:
    """‖C (sI − A)⁻¹ B + D‖∞ of a continuous-time system (SLICOT AB13DD, with equilibration);
    inf when AB13DD fails (e.g. a pole on the imaginary axis)."""
    A, B, C, D = (np.asarray(x, float) for x in (A, B, C, D))
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    if n == 0:
        return float(np.linalg.norm(D, 2)) if D.size else 0.0
    try:
        gpeak, _ = ab13dd("C", "I", "S", "D", n, m, p, A, np.eye(n), B, C, D, tol)
    except (SlycotError, ValueError, ArithmeticError):
        return float("inf")
    return float(gpeak)
