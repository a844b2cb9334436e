"""H∞ synthesis through SLICOT's SB10AD, with our own γ search.

python-control's ``hinfsyn`` calls SB10AD once with γ = 1e100 and SLICOT's own bisection; here the
search is explicit: an upper bound is found by growing γ geometrically from a scale-aware start
(so an infeasible problem ends with a clear error instead of a long scan), then γ_opt is bracketed
by bisection in log γ with SB10AD's "suboptimal controller only" mode (JOB = 4), and the returned
controller is the suboptimal one at ``gamma_rel``·γ_opt: the optimal controller has poles that run
off to infinity as γ → γ_opt, the suboptimal one does not. A γ counts as feasible only when the
controller SB10AD returns for it passes the check: F_l(P, K), closed here, is stable and its
‖·‖∞ (SLICOT AB13DD) is at most γ·(1 + 1e-3). SB10AD can report success with a controller that
meets neither on a badly scaled plant (eigenvalues over 11 decades: a sub-sample delay's Padé
at 1.8e7 rad/s with an integral weight's pole at 1e-4 rad/s gave "γ = 2.03" for ‖·‖∞ = 330).

Convention: P has inputs [w; u] and outputs [z; y] with the last ``ncon`` inputs and ``nmeas``
outputs the control channels, and the loop is closed with u = K y (positive feedback, the LFT
convention, as in python-control's ``hinfsyn``).
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from pms.errors import DesignInfeasible

from .slicot import SlycotError, hinf_norm, sb10ad

__all__ = ["HinfResult", "as_statespace", "controller_statespace", "hinf", "lft_lower"]

# SB10AD info codes → what they mean for the user's plant
_STRUCTURAL = {
    1: "[A − jωI, B2; C1, D12] loses column rank on the jω axis (P12 has a zero on the imaginary "
    "axis: e.g. a weight with a pole at s = 0; move it slightly into the left half plane)",
    2: "[A − jωI, B1; C2, D21] loses row rank on the jω axis (P21 has a zero on the imaginary "
    "axis: e.g. a weight with a pole at s = 0; move it slightly into the left half plane)",
    3: "D12 does not have full column rank (the control input must reach the performance "
    "outputs directly: add a control weight with a nonzero high-frequency gain)",
    4: "D21 does not have full row rank (every measurement needs direct exogenous noise: add a "
    "noise weight with a nonzero high-frequency gain)",
    5: "an SVD inside SB10AD did not converge",
    9: "det(I + Tu·D11hat·Ty·D22) is zero",
    10: "numerical problems estimating the singular values of the D11 partitions",
    11: "I − D22·Dk is singular to working precision",
}
_INFEASIBLE = {6, 7, 8, 12}  # γ too small (Riccati has no stabilising solution etc.)


@dataclass(frozen=True)
class HinfResult:
    """Result of :func:`hinf`.

    K : controller (u = K y), CL : closed loop w → z, gamma : ‖CL‖∞ bound the controller was built
    for (gamma_rel·gamma_opt), gamma_opt : the bracketed optimum, rcond : SB10AD's reciprocal
    condition numbers (control/measurement transformations, X and Y Riccati equations), norm :
    ‖CL‖∞ that K achieves (AB13DD, the check below: ≤ gamma·(1 + 1e-3); far below gamma when
    controllers failing the check pushed the γ search up).
    """

    K: control.StateSpace
    CL: control.StateSpace
    gamma: float
    gamma_opt: float
    rcond: np.ndarray
    norm: float = float("nan")


def as_statespace(sys, name: str = "P") -> control.StateSpace:
    """A continuous-time, finite python-control StateSpace, or ValueError saying why not."""
    if isinstance(sys, control.TransferFunction):
        sys = control.ss(sys)
    if not isinstance(sys, control.StateSpace):
        raise ValueError(  # noqa: TRY004 (the package contract: bad input is a ValueError)
            f"{name} must be a python-control StateSpace or TransferFunction, "
            f"got {type(sys).__name__}"
        )
    if control.isdtime(sys, strict=True):
        raise ValueError(
            f"{name} is discrete-time (dt = {sys.dt}); a continuous-time system is required"
        )
    for m, lbl in ((sys.A, "A"), (sys.B, "B"), (sys.C, "C"), (sys.D, "D")):
        if not np.all(np.isfinite(np.asarray(m, dtype=float))):
            raise ValueError(f"{name}.{lbl} contains non-finite entries (NaN or inf)")
    return sys


def _check_partition(P, nmeas, ncon):
    n, m, p = P.nstates, P.ninputs, P.noutputs
    for v, lbl in ((nmeas, "nmeas"), (ncon, "ncon")):
        if not isinstance(v, (int, np.integer)) or v < 1:
            raise ValueError(f"{lbl} must be a positive integer, got {v!r}")
    if ncon >= m:
        raise ValueError(f"ncon = {ncon} leaves no exogenous input (P has {m} inputs)")
    if nmeas >= p:
        raise ValueError(f"nmeas = {nmeas} leaves no performance output (P has {p} outputs)")
    if m - ncon < nmeas:
        raise ValueError(
            f"P has {m - ncon} exogenous inputs, fewer than nmeas = {nmeas} (D21 "
            "cannot have full row rank)"
        )
    if p - nmeas < ncon:
        raise ValueError(
            f"P has {p - nmeas} performance outputs, fewer than ncon = {ncon} (D12 "
            "cannot have full column rank)"
        )
    if n == 0:
        raise ValueError("P has no states; SB10AD needs a dynamic plant")


def _try(P, nmeas, ncon, gamma):
    """SB10AD in suboptimal mode at one γ: (K, CL, rcond, ‖CL‖∞) or None when γ is infeasible."""
    n, m, p = P.nstates, P.ninputs, P.noutputs
    try:
        out = sb10ad(n, m, p, ncon, nmeas, gamma, P.A, P.B, P.C, P.D, job=4)
    except SlycotError as err:
        if err.info in _INFEASIBLE:
            return None
        msg = _STRUCTURAL.get(err.info, str(err))
        raise ValueError(f"H∞ synthesis failed (SB10AD info {err.info}): {msg}") from None
    _, Ak, Bk, Ck, Dk, Ac, _, _, _, rcond = out
    if Ac.size and np.max(np.linalg.eigvals(Ac).real) >= 0:
        return None  # SB10AD's admissibility passed but the loop is not stable: treat as too small
    K = control.ss(Ak, Bk, Ck, Dk)
    # the check of what SB10AD claims: F_l(P, K), closed here, stable with ‖·‖∞ ≤ γ. On badly
    # scaled plants (a weight pole at −1e-4 rad/s next to modes at 1e4 rad/s) its Riccati
    # solutions can be wrong while it reports success: on the identified paper bench with W_m a
    # "γ = 1.46" controller had a pole at +0.017 rad/s and ‖F_l(P, K)‖∞ = 173 below 0.01 Hz
    try:
        CL = lft_lower(P, K, nmeas, ncon)
    except ValueError:  # ill-posed loop
        return None
    Acl = np.asarray(CL.A, float)
    if Acl.size and np.max(np.linalg.eigvals(Acl).real) >= 0:
        return None
    norm = hinf_norm(Acl, CL.B, CL.C, CL.D)
    if norm > gamma * (1.0 + _NORM_TOL):
        return None  # not a γ controller: treat γ as too small
    return (K, CL, rcond, norm)


#: relative slack of the ‖F_l(P, K)‖∞ ≤ γ check of every SB10AD controller
_NORM_TOL = 1e-3


def hinf(
    P,
    nmeas: int,
    ncon: int,
    *,
    gamma_rel: float = 1.05,
    gamma_max: float = 1e8,
    rtol: float = 1e-3,
    gamma_hint: float | None = None,
) -> HinfResult:
    """Suboptimal H∞ controller for the generalised plant P.

    Parameters
    ----------
    P : StateSpace (or TransferFunction), continuous time
        Inputs [w; u], outputs [z; y]; the last ``ncon`` inputs are u, the last ``nmeas``
        outputs are y. Assumptions (SB10AD): (A, B2) stabilisable, (C2, A) detectable, D12 full
        column rank, D21 full row rank, no invariant zeros of P12 or P21 on the jω axis.
    nmeas, ncon : int
        Number of measurements (controller inputs) and controls (controller outputs).
    gamma_rel : float ≥ 1
        The controller is built for γ = gamma_rel·γ_opt.
    gamma_max : float
        Give up (ValueError) when no controller achieves ‖CL‖∞ < gamma_max.
    rtol : float
        Relative width of the bracket on γ_opt.
    gamma_hint : float, optional
        A guess of γ_opt (e.g. the previous D-K iterate's): the bracket is grown from it by
        factors of 1.1, which saves most of the bisection when the guess is close. The result
        is the same bracket-to-``rtol`` optimum either way.
    """
    P = as_statespace(P)
    _check_partition(P, nmeas, ncon)
    if not (np.isfinite(gamma_rel) and gamma_rel >= 1.0):
        raise ValueError(f"gamma_rel must be ≥ 1, got {gamma_rel}")
    if not (np.isfinite(rtol) and 0 < rtol < 1):
        raise ValueError(f"rtol must be in (0, 1), got {rtol}")
    # γ is bounded below by the direct feedthrough that no controller can touch; start above it
    p, m = P.noutputs, P.ninputs
    Dm = np.asarray(P.D, float)
    D11 = Dm[: p - nmeas, : m - ncon]
    # SB10AD does not always report a rank-deficient D12 / D21 as such (it can end in "no
    # stabilising controller"), so check them here, with its tolerance √eps
    tol = np.sqrt(np.finfo(float).eps) * max(1.0, np.linalg.norm(Dm, 2))
    if np.linalg.matrix_rank(Dm[: p - nmeas, m - ncon :], tol) < ncon:
        raise ValueError(f"H∞ synthesis: {_STRUCTURAL[3]}")
    if np.linalg.matrix_rank(Dm[p - nmeas :, : m - ncon], tol) < nmeas:
        raise ValueError(f"H∞ synthesis: {_STRUCTURAL[4]}")
    floor = float(np.linalg.norm(D11, 2)) if D11.size else 0.0
    if gamma_hint is not None and np.isfinite(gamma_hint) and gamma_hint > floor:
        lo, hi = _bracket_from(P, nmeas, ncon, float(gamma_hint), floor, gamma_max)
    else:
        lo, hi = _bracket(P, nmeas, ncon, D11, gamma_max)
    while hi / lo > 1.0 + rtol:
        mid = np.sqrt(lo * hi)
        if _try(P, nmeas, ncon, mid) is None:
            lo = mid
        else:
            hi = mid
    gamma_opt = hi
    gamma = gamma_rel * gamma_opt
    sol = _try(P, nmeas, ncon, gamma)
    if sol is None:  # cannot happen for gamma ≥ hi unless SB10AD is numerically marginal
        gamma = hi
        sol = _try(P, nmeas, ncon, gamma)
    K, CL, rcond, norm = sol
    return HinfResult(
        K=K,
        CL=CL,
        gamma=float(gamma),
        gamma_opt=float(gamma_opt),
        rcond=np.asarray(rcond),
        norm=float(norm),
    )


def _bracket_from(P, nmeas, ncon, hint, floor, gamma_max, step=1.1):
    """(lo, hi) with lo infeasible, hi feasible, grown geometrically from the guess."""
    if _try(P, nmeas, ncon, hint) is None:
        lo, hi = hint, hint * step
        while _try(P, nmeas, ncon, hi) is None:
            lo, hi = hi, hi * step
            if hi > gamma_max:
                raise DesignInfeasible(
                    f"no stabilising H∞ controller with γ ≤ gamma_max = {gamma_max:g}"
                )
        return lo, hi
    hi, lo = hint, hint / step
    while lo > max(floor, 1e-12) and _try(P, nmeas, ncon, lo) is not None:
        hi, lo = lo, lo / step
    return max(lo, floor, 1e-12), hi


def _bracket(P, nmeas, ncon, D11, gamma_max):
    """(lo, hi) with lo infeasible (or a floor), hi feasible, from a scale-aware start."""
    lo = 0.0
    hi = max(1.0, 2.0 * np.linalg.norm(D11, 2)) if D11.size else 1.0
    sol = _try(P, nmeas, ncon, hi)
    while sol is None:
        lo = hi
        hi *= 10.0
        if hi > gamma_max:
            raise DesignInfeasible(
                f"no stabilising H∞ controller with γ ≤ gamma_max = {gamma_max:g}"
            )
        sol = _try(P, nmeas, ncon, hi)
    if lo == 0.0:
        lo = hi / 1e4  # γ ≥ 0: a finite floor for the log bisection (checked below)
        while _try(P, nmeas, ncon, lo) is not None and lo > 1e-12:
            hi, lo = lo, lo / 1e4
    return lo, hi


def controller_statespace(K, nmeas: int, ncon: int) -> control.StateSpace:
    """K as a StateSpace with nmeas inputs and ncon outputs (ValueError naming the shapes)."""
    K = as_statespace(K, "K")
    if K.ninputs != nmeas or K.noutputs != ncon:
        raise ValueError(
            f"K must have {nmeas} inputs and {ncon} outputs, has {K.ninputs} and {K.noutputs}"
        )
    return K


def lft_lower(P, K, nmeas: int, ncon: int) -> control.StateSpace:
    """F_l(P, K): close the last nmeas outputs / ncon inputs of P with u = K y."""
    P = as_statespace(P)
    K = controller_statespace(K, nmeas, ncon)
    nw, nz = P.ninputs - ncon, P.noutputs - nmeas
    A, B, C, D = (np.asarray(x, float) for x in (P.A, P.B, P.C, P.D))
    B1, B2 = B[:, :nw], B[:, nw:]
    C1, C2 = C[:nz], C[nz:]
    D11, D12, D21, D22 = D[:nz, :nw], D[:nz, nw:], D[nz:, :nw], D[nz:, nw:]
    Ak, Bk, Ck, Dk = (np.asarray(x, float) for x in (K.A, K.B, K.C, K.D))
    # u = Ck xk + Dk y,  y = C2 x + D21 w + D22 u  ⇒  (I − Dk D22) u = Ck xk + Dk C2 x + Dk D21 w
    E = np.eye(ncon) - Dk @ D22
    if np.linalg.cond(E) > 1e12:
        raise ValueError("the loop is ill-posed: I − Dk·D22 is singular")
    Ei = np.linalg.inv(E)
    Ux = Ei @ Dk @ C2
    Uk = Ei @ Ck
    Uw = Ei @ Dk @ D21
    # y = C2 x + D21 w + D22 u
    Yx = C2 + D22 @ Ux
    Yk = D22 @ Uk
    Yw = D21 + D22 @ Uw
    Acl = np.block([[A + B2 @ Ux, B2 @ Uk], [Bk @ Yx, Ak + Bk @ Yk]])
    Bcl = np.vstack([B1 + B2 @ Uw, Bk @ Yw])
    Ccl = np.hstack([C1 + D12 @ Ux, D12 @ Uk])
    Dcl = D11 + D12 @ Uw
    return control.ss(Acl, Bcl, Ccl, Dcl)
