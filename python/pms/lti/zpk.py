"""Zeros, poles and gain of SISO systems, found without forming high-order polynomials.

Conventions: continuous roots in rad/s (s-plane), discrete roots in the z-plane in positive
powers of z (``H(z) = k * prod(z - z_i) / prod(z - p_i)``).
"""

from __future__ import annotations

import control
import numpy as np
import scipy.linalg
import scipy.signal

__all__ = ["siso_zpk"]

# Two roots closer than this (relative to their size) are one conjugate pair / one real root.
_IMAG_TOL = 1e-10


def split_conjugates(x: np.ndarray, what: str) -> tuple[np.ndarray, np.ndarray]:
    """Split roots into (complex upper-half representatives, reals); check conjugate pairing."""
    x = np.asarray(x, dtype=complex).ravel()
    scale = np.maximum(np.abs(x), 1.0)
    is_real = np.abs(x.imag) <= _IMAG_TOL * scale
    reals = np.sort(x[is_real].real)
    upper = x[(~is_real) & (x.imag > 0)]
    lower = x[(~is_real) & (x.imag < 0)]
    if len(upper) != len(lower):
        raise ValueError(f"complex {what} must come in conjugate pairs")
    upper = upper[np.argsort(upper.real, kind="stable")]
    for c in upper:
        j = int(np.argmin(np.abs(lower - c.conj())))
        if abs(lower[j] - c.conj()) > 1e-6 * max(abs(c), 1.0):
            raise ValueError(f"complex {what} must come in conjugate pairs (no partner for {c})")
        lower = np.delete(lower, j)
    return upper, reals


# ------------------------------------------------------------------ continuous zpk of a system
def siso_zpk(sys) -> tuple[np.ndarray, np.ndarray, float]:
    """(zeros, poles, gain) in rad/s of a continuous SISO python-control system.

    Objects with their own exact ``zpk()`` (e.g. :class:`pms.PMSModel`) are asked for it, so
    that the creep dipoles are not recomputed as roots of a degree-10 polynomial.
    """
    if hasattr(sys, "zpk") and callable(sys.zpk) and not isinstance(sys, control.LTI):
        z, p, k = sys.zpk()
        return np.asarray(z, complex), np.asarray(p, complex), float(k)
    if not isinstance(sys, control.LTI):
        raise ValueError(  # noqa: TRY004 - the library reports all bad input as ValueError
            f"expected a python-control TransferFunction or StateSpace, got {type(sys).__name__}"
        )
    if sys.ninputs != 1 or sys.noutputs != 1:
        raise ValueError(f"expected a SISO system, got {sys.noutputs}x{sys.ninputs}")
    if sys.dt not in (0, None):
        raise ValueError(f"expected a continuous-time system (dt = 0), got dt = {sys.dt}")
    if isinstance(sys, control.TransferFunction):
        num = np.atleast_1d(np.asarray(sys.num[0][0], dtype=float))
        den = np.atleast_1d(np.asarray(sys.den[0][0], dtype=float))
        if not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))):
            raise ValueError("transfer function has non-finite coefficients")
        num = np.trim_zeros(num, "f")
        den = np.trim_zeros(den, "f")
        if len(den) == 0:
            raise ValueError("transfer function has a zero denominator")
        if len(num) == 0:
            return np.array([], complex), np.roots(den).astype(complex), 0.0
        if len(num) > len(den):
            raise ValueError(
                f"improper system (numerator degree {len(num) - 1} > denominator degree "
                f"{len(den) - 1}): it cannot be realised or discretised causally"
            )
        return (
            np.roots(num).astype(complex),
            np.roots(den).astype(complex),
            float(num[0] / den[0]),
        )
    # State space: always proper.
    A, B, C, D = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
    for name, m in zip("ABCD", (A, B, C, D)):
        if not np.all(np.isfinite(m)):
            raise ValueError(f"state-space matrix {name} has non-finite entries")
    poles = np.linalg.eigvals(A).astype(complex) if A.size else np.array([], complex)
    zeros = ss_zeros(A, B, C, D)
    k = match_gain(zeros, poles, lambda s: ss_eval(A, B, C, D, s), probe_points_s(poles, zeros))
    return zeros, poles, k


# ------------------------------------------------------------------------ state-space helpers
def ss_eval(A, B, C, D, x: complex) -> complex:
    """C (x I - A)^-1 B + D for a SISO system."""
    n = A.shape[0]
    if n == 0:
        return complex(D[0, 0])
    v = np.linalg.solve(x * np.eye(n) - A, B[:, 0].astype(complex))
    return complex(C[0] @ v + D[0, 0])


def ss_zeros(
    A, B, C, D, *, relative_degree_one: bool = False, count: int | None = None
) -> np.ndarray:
    """Finite transmission zeros of a SISO (A, B, C, D): generalised eigenvalues of the
    system pencil ([A B; C D], diag(I, 0)) by QZ.

    With ``relative_degree_one`` (D = 0, C B != 0 however small, as for the delta-operator
    ZOH model) there are exactly n - 1 finite zeros and the n - 1 smallest eigenvalues are
    taken; rank-revealing reductions (slycot's AB08ND) drop the large sampling zeros there
    because C B shrinks like T^(r-1). ``count``: the number of finite zeros when it is known
    (n for D != 0 however small); the ``count`` smallest eigenvalues are taken. Otherwise
    eigenvalues with |beta| ~ 0 are infinite.
    """
    n = A.shape[0]
    if n == 0:
        return np.array([], complex)
    L = np.block([[A, B], [C, D]])
    M = np.zeros_like(L)
    M[:n, :n] = np.eye(n)
    alpha, beta = scipy.linalg.eig(L, M, right=False, homogeneous_eigvals=True)
    with np.errstate(over="ignore", divide="ignore"):  # infinite eigenvalues have beta ~ 0
        mag = np.abs(alpha) / np.abs(beta)
    if count is not None:
        keep = np.argsort(mag)[: int(count)]
    elif relative_degree_one and D[0, 0] == 0 and (C @ B)[0, 0] != 0:
        keep = np.argsort(mag)[: n - 1]
    else:
        keep = np.flatnonzero(np.abs(beta) * 1e10 * (1.0 + np.linalg.norm(L, 1)) > np.abs(alpha))
    with np.errstate(divide="ignore", invalid="ignore"):  # count may include an infinite one
        return (alpha[keep] / beta[keep]).astype(complex)


def zpk_eval(z, p, x: complex) -> complex:
    return complex(np.prod(x - np.asarray(z)) / np.prod(x - np.asarray(p)))


def probe_points_s(p, z) -> list[complex]:
    roots = np.concatenate([np.abs(p), np.abs(z), [1.0]])
    roots = roots[roots > 0]
    ws = np.geomspace(roots.min() * 0.37, roots.max() * 2.9, 7)
    return [1j * w for w in ws]


def probe_points_z() -> list[complex]:
    return [np.exp(1j * th) for th in (0.0113, 0.0391, 0.137, 0.411, 1.03, 2.07)]


def match_gain(z, p, evaluate, points) -> float:
    """The real gain k with evaluate(x) = k * zpk(x), taken where the zpk is best conditioned."""
    best, best_score = None, -np.inf
    for x in points:
        dist = np.concatenate([np.abs(x - np.asarray(z)), np.abs(x - np.asarray(p)), [np.inf]])
        score = dist.min() / max(abs(x), 1.0)
        if score > best_score:
            best, best_score = x, score
    ratio = evaluate(best) / zpk_eval(z, p, best)
    return float(ratio.real)


# ------------------------------------------------------------------------ discretisation
def check_proper_stable(z, p, what="system"):
    if len(z) > len(p):
        raise ValueError(
            f"improper {what} ({len(z)} zeros > {len(p)} poles): it cannot be discretised causally"
        )
    if not (np.all(np.isfinite(z)) and np.all(np.isfinite(p))):
        raise ValueError(f"{what} has non-finite poles or zeros")
    bad = p[p.real > 1e-12 * np.maximum(1.0, np.abs(p))]
    if len(bad):
        raise ValueError(f"unstable {what}: pole(s) in the right half-plane at {bad} rad/s")
