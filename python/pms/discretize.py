"""Discretisation of linear systems and the sampled-plant feed-forward filters.

Three jobs, in the order they build on each other:

* A well-conditioned real realisation of a continuous zero/pole/gain system
  (:func:`cascade_realization`): a cascade of scaled first- and second-order sections whose
  state matrix is block lower-triangular. Creep dipoles (a zero next to a pole, both near
  the origin) get a first-order section ``1 + (p - z)/(s - p)`` of their own, so that their
  tiny difference is carried explicitly instead of cancelling inside a polynomial.
* ZOH of the whole realisation via the matrix exponential of the augmented matrix
  (:func:`zoh`), exact at the samples for a held input, and the conversion of the discrete
  system to second-order sections (:func:`discretize`, :func:`zpk_to_sos`) that keeps slow
  real poles in first-order sections (a biquad holding two poles at 1 - 7e-7 loses five
  significant digits of its DC gain in float64; a first-order section loses none).
* The feed-forward pair (:func:`feedforward_filters`): the zero-phase-error tracking inverse
  (Tomizuka's ZPETC) of the *sampled* plant times a low-pass pre-filter, and the pre-filter
  that the sampled plant in series with that inverse really produces.

Conventions: continuous zeros/poles in rad/s (s-plane), discrete zeros/poles in the z-plane
in positive powers of z (``H(z) = k * prod(z - z_i) / prod(z - p_i)``), SOS rows in scipy's
``[b0, b1, b2, a0, a1, a2]`` layout in powers of z^-1 with a0 = 1. Frequencies at the API in Hz.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control
import numpy as np
import scipy.linalg
import scipy.signal

__all__ = [
    "FeedforwardDesign",
    "bessel_prefilter",
    "cascade_realization",
    "default_prefilter_hz",
    "discrete_zpk",
    "discretize",
    "feedforward_design",
    "feedforward_filters",
    "group_delay_samples",
    "sos_frequency_response",
    "zoh",
    "zoh_delta",
    "zpk_to_sos",
]

# Two roots closer than this (relative to their size) are one conjugate pair / one real root.
_IMAG_TOL = 1e-10
# Real z-plane poles closer than this to z = 1 get first-order sections of their own.
_SLOW = 0.05
# Largest accepted mismatch between a computed ZOH zpk and its state-space model.
_ZPK_TOL = 1e-6


# ----------------------------------------------------------------------------- validation
def check_fs(fs: float) -> float:
    """Return fs as a float, or raise ValueError if it is not a finite positive rate in Hz."""
    try:
        fs = float(fs)
    except (TypeError, ValueError):
        raise ValueError(f"fs must be a number in Hz, got {fs!r}") from None
    if not math.isfinite(fs) or fs <= 0.0:
        raise ValueError(f"fs must be finite and > 0 Hz, got {fs!r}")
    return fs


def _check_hz(name: str, f: float, fs: float) -> float:
    try:
        f = float(f)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number in Hz, got {f!r}") from None
    if not math.isfinite(f) or f <= 0.0:
        raise ValueError(f"{name} must be finite and > 0 Hz, got {f!r}")
    if f >= fs / 2:
        raise ValueError(f"{name} = {f} Hz must be below the Nyquist frequency fs/2 = {fs / 2} Hz")
    return f


def _split_cplx(x: np.ndarray, what: str) -> tuple[np.ndarray, np.ndarray]:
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
def _siso_zpk(sys) -> tuple[np.ndarray, np.ndarray, float]:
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
    zeros = _ss_zeros(A, B, C, D)
    k = _match_gain(zeros, poles, lambda s: _ss_eval(A, B, C, D, s), _probe_points_s(poles, zeros))
    return zeros, poles, k


# ------------------------------------------------------------------------ state-space helpers
def _ss_eval(A, B, C, D, x: complex) -> complex:
    """C (x I - A)^-1 B + D for a SISO system."""
    n = A.shape[0]
    if n == 0:
        return complex(D[0, 0])
    v = np.linalg.solve(x * np.eye(n) - A, B[:, 0].astype(complex))
    return complex(C[0] @ v + D[0, 0])


def _ss_zeros(A, B, C, D, *, relative_degree_one: bool = False) -> np.ndarray:
    """Finite transmission zeros of a SISO (A, B, C, D): generalised eigenvalues of the
    system pencil ([A B; C D], diag(I, 0)) by QZ.

    With ``relative_degree_one`` (D = 0, C B != 0 however small, as for the delta-operator
    ZOH model) there are exactly n - 1 finite zeros and the n - 1 smallest eigenvalues are
    taken; rank-revealing reductions (slycot's AB08ND) drop the large sampling zeros there
    because C B shrinks like T^(r-1). Otherwise eigenvalues with |beta| ~ 0 are infinite.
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
    if relative_degree_one and D[0, 0] == 0 and (C @ B)[0, 0] != 0:
        keep = np.argsort(mag)[: n - 1]
    else:
        keep = np.flatnonzero(np.abs(beta) * 1e10 * (1.0 + np.linalg.norm(L, 1)) > np.abs(alpha))
    return (alpha[keep] / beta[keep]).astype(complex)


def _zpk_eval(z, p, x: complex) -> complex:
    return complex(np.prod(x - np.asarray(z)) / np.prod(x - np.asarray(p)))


def _probe_points_s(p, z) -> list[complex]:
    roots = np.concatenate([np.abs(p), np.abs(z), [1.0]])
    roots = roots[roots > 0]
    ws = np.geomspace(roots.min() * 0.37, roots.max() * 2.9, 7)
    return [1j * w for w in ws]


def _probe_points_z() -> list[complex]:
    return [np.exp(1j * th) for th in (0.0113, 0.0391, 0.137, 0.411, 1.03, 2.07)]


def _match_gain(z, p, evaluate, points) -> float:
    """The real gain k with evaluate(x) = k * zpk(x), taken where the zpk is best conditioned."""
    best, best_score = None, -np.inf
    for x in points:
        dist = np.concatenate([np.abs(x - np.asarray(z)), np.abs(x - np.asarray(p)), [np.inf]])
        score = dist.min() / max(abs(x), 1.0)
        if score > best_score:
            best, best_score = x, score
    ratio = evaluate(best) / _zpk_eval(z, p, best)
    return float(ratio.real)


# ---------------------------------------------------------------------------- pairing
def _pair_sections(z, p, domain: str) -> list[tuple[list[complex], list[complex]]]:
    """Group zeros and poles into sections of at most two poles, closed under conjugation.

    Every section gets no more zeros than poles. Real zeros go greedily to the nearest pole
    (global nearest-first, so the creep dipoles pair up before anything else); complex zero
    pairs go to complex pole pairs, or to two merged real poles when there are not enough.
    Distances are |p - z| in the z-plane and |p - z| / max(|p|, |z|) in the s-plane.
    """
    zc, zr = _split_cplx(z, "zeros")
    pc, pr = _split_cplx(p, "poles")
    if 2 * len(zc) + len(zr) > 2 * len(pc) + len(pr):
        raise ValueError("improper system: more zeros than poles")

    def dist(a: complex, b: complex) -> float:
        d = abs(a - b)
        if domain == "s":
            d /= max(abs(a), abs(b), 1e-300)
        return d

    # Each group: {"poles": [...], "zeros": [...], "cap": free zero slots, "rep": pole}
    groups = [{"poles": [c, c.conjugate()], "zeros": [], "cap": 2, "rep": c} for c in pc]
    singles = [complex(r) for r in pr]
    if domain == "z":
        # Slow real poles (within _SLOW of z = 1) keep a first-order section each; the other
        # real poles share biquads with their neighbours (fewer sections, no precision lost).
        slow = [r for r in singles if abs(1.0 - r) < _SLOW]
        fast = sorted((r for r in singles if abs(1.0 - r) >= _SLOW), key=lambda r: r.real)
        singles = slow
        while len(fast) >= 2:
            a, b = fast.pop(), fast.pop()
            groups.append({"poles": [a, b], "zeros": [], "cap": 2, "rep": a})
        singles += fast
    groups += [{"poles": [r], "zeros": [], "cap": 1, "rep": r} for r in singles]

    for c in sorted(zc, key=lambda c: -abs(c)):
        cand = [g for g in groups if g["cap"] == 2 and len(g["poles"]) == 2]
        if not cand:
            lone = [g for g in groups if len(g["poles"]) == 1 and g["cap"] == 1]
            lone.sort(key=lambda g: dist(g["rep"], c))
            a, b = lone[0], lone[1]
            groups.remove(b)
            a["poles"] += b["poles"]
            a["cap"] = 2
            cand = [a]
        g = min(cand, key=lambda g: dist(g["rep"], c))
        g["zeros"] += [c, c.conjugate()]
        g["cap"] -= 2

    remaining = [complex(r) for r in zr]
    while remaining:
        best = None
        for i, r in enumerate(remaining):
            for g in groups:
                if g["cap"] > 0:
                    d = min(dist(pp, r) for pp in g["poles"])
                    if best is None or d < best[0]:
                        best = (d, i, g)
        _, i, g = best
        g["zeros"].append(remaining.pop(i))
        g["cap"] -= 1
    return [(g["zeros"], g["poles"]) for g in groups]


# ------------------------------------------------------------- continuous cascade realisation
def _real_poly(roots) -> np.ndarray:
    return np.real(np.poly(np.asarray(roots, complex))) if len(roots) else np.array([1.0])


def _section_ss(zs, ps) -> tuple[np.ndarray, ...]:
    """Scaled real realisation of one section prod(s - z)/prod(s - p) (monic)."""
    if len(ps) == 1:
        a = -ps[0].real  # s + a
        beta = abs(a) if a != 0 else 1.0
        if zs:  # (s + c)/(s + a) = 1 + (c - a)/(s + a): the dipole form
            c = -zs[0].real
            return (
                np.array([[-a]]),
                np.array([[beta]]),
                np.array([[(c - a) / beta]]),
                np.array([[1.0]]),
            )
        return np.array([[-a]]), np.array([[beta]]), np.array([[1.0 / beta]]), np.array([[0.0]])
    num = _real_poly(zs)
    num = np.concatenate([np.zeros(3 - len(num)), num])  # n2 s^2 + n1 s + n0
    d = num[0]
    if abs(ps[0].imag) > 0:  # complex pair: s^2 + 2 zeta w s + w^2, states (x, x'/w)
        den = _real_poly(ps)
        w = math.sqrt(den[2])
        r1, r0 = num[1] - d * den[1], num[2] - d * den[2]
        A = np.array([[0.0, w], [-w, -den[1]]])
        B = np.array([[0.0], [w]])
        C = np.array([[r0 / w**2, r1 / w]])
        return A, B, C, np.array([[d]])
    # two real poles (merged to carry a complex zero pair): cascade with output combination
    a1, a2 = -ps[0].real, -ps[1].real
    b1, b2 = (abs(a1) or 1.0), (abs(a2) or 1.0)
    den = np.array([1.0, a1 + a2, a1 * a2])
    r1, r0 = num[1] - d * den[1], num[2] - d * den[2]
    A = np.array([[-a1, 0.0], [b2, -a2]])
    B = np.array([[b1], [0.0]])
    C = np.array([[r1 / b1, (r0 - r1 * a2) / (b1 * b2)]])
    return A, B, C, np.array([[d]])


def _series(first, second):
    """first then second, states stacked [first; second] (block lower-triangular A)."""
    A1, B1, C1, D1 = first
    A2, B2, C2, D2 = second
    n1, n2 = A1.shape[0], A2.shape[0]
    A = np.block([[A1, np.zeros((n1, n2))], [B2 @ C1, A2]])
    B = np.vstack([B1, B2 @ D1])
    C = np.hstack([D2 @ C1, C2])
    return A, B, C, D2 @ D1


def cascade_realization(zeros, poles, gain) -> tuple[np.ndarray, ...]:
    """A well-conditioned real (A, B, C, D) of ``gain * prod(s - z) / prod(s - p)`` (rad/s).

    A cascade of scaled sections, block lower-triangular: first-order sections
    ``x' = -a x + |a| u`` (and the dipole form ``y = u + (c - a)/|a| x`` when a zero is paired
    with the pole), second-order sections in the scaled form ``(x, x'/w)``. Strictly proper
    sections are scaled to a unit peak of |H| over DC and their natural frequency, biproper
    ones keep unit high-frequency gain, and the remaining gain scales the output. Fast sections come first, slow (creep) sections last.
    """
    z = np.asarray(zeros, complex).ravel()
    p = np.asarray(poles, complex).ravel()
    if not (np.all(np.isfinite(z)) and np.all(np.isfinite(p)) and math.isfinite(gain)):
        raise ValueError("zeros, poles and gain must be finite")
    if len(z) > len(p):
        raise ValueError(
            f"improper system ({len(z)} zeros > {len(p)} poles): it has no state-space realisation"
        )
    sections = _pair_sections(z, p, "s")
    # fast first: the sections with the largest pole magnitude lead
    sections.sort(key=lambda zp: -max(abs(x) for x in zp[1]))
    sys = (np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.array([[1.0]]))
    k = float(gain)
    for zs, ps in sections:
        A, B, C, D = _section_ss(zs, ps)
        if len(zs) < len(ps):
            # strictly proper: scale to unit peak of |H| over DC and the natural frequency
            # (robust to integrators and to zeros at the origin)
            wn = max(abs(x) for x in ps) or 1.0
            pts = [1j * wn] + ([0.0] if np.all(np.abs(ps) > 0) else [])
            g = max(abs(_ss_eval(A, B, C, D, x)) for x in pts)
            C = C / g
            D = D / g
            k *= g
        sys = _series(sys, (A, B, C, D))
    A, B, C, D = sys
    return A, B, C * k, D * k


def _phi1_times_t(A: np.ndarray, T: float) -> np.ndarray:
    """T·φ1(A T) = ∫_0^T e^{A t} dt, from expm([[A T, T I], [0, 0]]) (no I - e^{AT} cancellation)."""
    n = A.shape[0]
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = A * T
    M[:n, n:] = np.eye(n) * T
    return scipy.linalg.expm(M)[:n, n:]


def zoh(A, B, C, D, T: float) -> tuple[np.ndarray, ...]:
    """Zero-order-hold discretisation (A_d, B_d, C, D), float64.

    A_d = I + A·Γ and B_d = Γ·B with Γ = ∫_0^T e^{A t} dt from the matrix exponential of an
    augmented matrix: exact at the samples for a held input, and A_d - I keeps full relative
    precision for slow poles (it is a product, not the difference of two numbers near 1).
    """
    A = np.asarray(A, float)
    B = np.asarray(B, float)
    n = A.shape[0]
    G1 = _phi1_times_t(A, T)
    return np.eye(n) + A @ G1, G1 @ B, np.asarray(C, float), np.asarray(D, float)


def zoh_delta(A, B, C, D, T: float) -> tuple[np.ndarray, ...]:
    """The ZOH model in delta-operator form (A_δ, B_δ, C, D): δx = (x[k+1] - x[k])/T.

    A_δ = (A_d - I)/T and B_δ = B_d/T, computed without the cancellation; A_δ → A as T → 0,
    which is what firmware with slow poles should step (see docs/numerics.md).
    """
    A = np.asarray(A, float)
    G1 = _phi1_times_t(A, T)
    return A @ G1 / T, G1 @ np.asarray(B, float) / T, np.asarray(C, float), np.asarray(D, float)


# --------------------------------------------------------------------------- zpk -> sos
def _section_sos(zs, ps) -> np.ndarray:
    """One SOS row of prod(z - zs)/prod(z - ps), |zs| <= |ps| <= 2, in powers of z^-1."""
    num = _real_poly(zs)
    den = _real_poly(ps)
    nd = len(den) - 1
    b = np.zeros(3)
    a = np.zeros(3)
    a[: nd + 1] = den
    # relative degree r of the section: its numerator is delayed by r samples
    r = len(ps) - len(zs)
    b[r : r + len(num)] = num
    return np.concatenate([b, a])


def zpk_to_sos(zeros, poles, gain) -> np.ndarray:
    """Second-order sections of a discrete ``gain * prod(z - z_i) / prod(z - p_i)``.

    Complex pole pairs make biquads; every slow real pole (|1 - p| < 0.05) gets a first-order
    section (b2 = a2 = 0) with its nearest zero, so poles near z = 1 keep their distance from 1
    to full float64 precision; the other real poles share biquads. A section with fewer zeros
    than poles carries the corresponding pure delay in its numerator (no zeros are added at
    the origin). Each section is scaled to a unit peak of |H| over DC, its pole angle and
    Nyquist; the overall gain goes into the first section.
    """
    z = np.asarray(zeros, complex).ravel()
    p = np.asarray(poles, complex).ravel()
    if len(z) > len(p):
        raise ValueError(f"non-causal discrete system ({len(z)} zeros > {len(p)} poles)")
    if len(p) == 0:
        return np.array([[float(gain), 0.0, 0.0, 1.0, 0.0, 0.0]])
    sections = _pair_sections(z, p, "z")
    # poles farthest from the unit circle first, as scipy orders them
    sections.sort(key=lambda zp: -min(1.0 - abs(x) for x in zp[1]))
    rows = []
    k = float(gain)
    for zs, ps in sections:
        row = _section_sos(zs, ps)
        # scale to unit peak of |H| over DC, the pole angle and Nyquist (never ~0)
        th = max(abs(np.angle(x)) for x in ps)
        zi = np.exp(-1j * np.array([0.0, th, np.pi]))
        b, a = row[:3], row[3:]
        with np.errstate(divide="ignore", invalid="ignore"):
            h = np.abs(np.polyval(b[::-1], zi) / np.polyval(a[::-1], zi))
        g = float(np.max(h[np.isfinite(h)]))
        row[:3] /= g
        k *= g
        rows.append(row)
    sos = np.array(rows)
    sos[0, :3] *= k
    return sos


def sos_frequency_response(sos, f_hz, fs: float) -> np.ndarray:
    """Complex response of an (n, 6) SOS array at frequencies f_hz (Hz) for sample rate fs."""
    sos = np.asarray(sos, float)
    zi = np.exp(-2j * np.pi * np.asarray(f_hz, float) / fs)  # z^-1
    h = np.ones_like(zi)
    for b0, b1, b2, a0, a1, a2 in sos:
        h = h * (b0 + b1 * zi + b2 * zi**2) / (a0 + a1 * zi + a2 * zi**2)
    return h


def _sos_of(filt) -> np.ndarray:
    """The (n, 6) array of a SosFilter, or of an array-like."""
    sos = getattr(filt, "sos", filt)
    sos = np.asarray(sos, float)
    if sos.ndim != 2 or sos.shape[1] != 6:
        raise ValueError(f"expected an (n, 6) SOS array or a SosFilter, got shape {sos.shape}")
    return sos


def group_delay_samples(filt, fs: float, at_hz: float = 0.0) -> float:
    """Group delay, in samples, of a SosFilter (or (n, 6) array) at ``at_hz`` (Hz).

    This is what the composite controller's preview advances the reference by, so that
    ``prefilter`` applied to the advanced reference lines up with the reference itself.
    """
    fs = check_fs(fs)
    at_hz = float(at_hz)
    if not math.isfinite(at_hz) or at_hz < 0 or at_hz >= fs / 2:
        raise ValueError(f"at_hz must be in [0, fs/2), got {at_hz}")
    w = 2 * np.pi * at_hz / fs
    total = 0.0
    for row in _sos_of(filt):
        for poly, sign in ((row[:3], 1.0), (row[3:], -1.0)):
            # group delay of a polynomial in z^-1: Re( sum k c_k e^{-jwk} / sum c_k e^{-jwk} )
            k = np.arange(3)
            e = np.exp(-1j * w * k)
            val = np.sum(poly * e)
            if abs(val) < 1e-300:
                raise ValueError(f"group delay undefined at {at_hz} Hz (a zero on the unit circle)")
            total += sign * float(np.real(np.sum(k * poly * e) / val))
    return total


# ------------------------------------------------------------------------ discretisation
def _check_proper_stable(z, p, what="system"):
    if len(z) > len(p):
        raise ValueError(
            f"improper {what} ({len(z)} zeros > {len(p)} poles): it cannot be discretised causally"
        )
    if not (np.all(np.isfinite(z)) and np.all(np.isfinite(p))):
        raise ValueError(f"{what} has non-finite poles or zeros")
    bad = p[p.real > 1e-12 * np.maximum(1.0, np.abs(p))]
    if len(bad):
        raise ValueError(f"unstable {what}: pole(s) in the right half-plane at {bad} rad/s")


def discrete_zpk(sys, fs: float, method: str = "zoh", prewarp_hz: float | None = None):
    """(zeros, poles, gain) in the z-plane of a continuous SISO system sampled at fs (Hz).

    ``method="zoh"``: poles exp(p T) exactly; zeros (including the sampling zeros) are the
    transmission zeros of the ZOH of the cascade realisation; the gain is matched to that
    realisation's frequency response. ``method="tustin"``: bilinear map, prewarped at
    ``prewarp_hz`` if given (the response is then exact at that frequency).
    """
    fs = check_fs(fs)
    z, p, k = _siso_zpk(sys)
    _check_proper_stable(z, p)
    T = 1.0 / fs
    if method == "zoh":
        if prewarp_hz is not None:
            raise ValueError("prewarp_hz applies to method='tustin' only")
        A, B, C, D = cascade_realization(z, p, k)
        # Zeros from the delta-operator form: in z the first Markov parameter C·B_d shrinks
        # like T^r and falls below the rank tolerance of the zero computation at high rates;
        # in δ = (z - 1)/T the model stays scaled like the continuous one.
        Ae, Be, Ce, De = zoh_delta(A, B, C, D, T)
        zeta = _ss_zeros(Ae, Be, Ce, De, relative_degree_one=True)
        n_expected = len(p) - 1 if De[0, 0] == 0 else len(p)
        if len(zeta) != n_expected and abs(Ce @ Be)[0, 0] > 0:
            raise ValueError(
                f"ZOH zeros lost at fs = {fs} Hz ({len(zeta)} found, {n_expected} expected): "
                "the sample rate is too high for this system's dynamic range"
            )
        zd = 1.0 + T * zeta
        pd = np.exp(p * T)
        H = lambda x: _ss_eval(Ae, Be, Ce, De, (x - 1.0) / T)
        kd = _match_gain(zd, pd, H, _probe_points_z())
        # The zeros come from an orthogonal reduction that is accurate norm-wise only; when
        # the dynamics sit decades below fs the sampling zeros lose digits. Check the zpk
        # against the state-space model and refuse rather than return a wrong filter.
        probes = [x for x in _probe_points_z() if np.min(np.abs(x - pd), initial=1.0) > 1e-3]
        ref = np.array([H(x) for x in probes])
        got = np.array([kd * _zpk_eval(zd, pd, x) for x in probes])
        err = np.max(np.abs(got - ref)) / max(np.max(np.abs(ref)), 1e-300)
        if err > _ZPK_TOL:
            raise ValueError(
                f"ZOH zeros inaccurate at fs = {fs} Hz (zpk vs state space {err:.1e}): the "
                "dynamics are too slow for this rate in zpk/SOS form; use zoh() and a "
                "StateSpaceFilter instead"
            )
        return zd, pd, kd
    if method == "tustin":
        fs_eff = fs
        if prewarp_hz is not None:
            w0 = 2 * np.pi * _check_hz("prewarp_hz", prewarp_hz, fs)
            fs_eff = w0 / (2 * math.tan(w0 * T / 2))
        zd, pd, kd = scipy.signal.bilinear_zpk(z, p, k, fs_eff)
        return np.asarray(zd, complex), np.asarray(pd, complex), float(np.real(kd))
    raise ValueError(f"method must be 'zoh' or 'tustin', got {method!r}")


def discretize(sys, fs: float, method: str = "zoh", prewarp_hz: float | None = None):
    """Discretise a continuous SISO python-control system at fs (Hz) into a ``pms.SosFilter``.

    ZOH for plants (exact at the samples for a held input), Tustin for controllers
    (``prewarp_hz`` to make it exact at one frequency). Improper or unstable systems and
    non-finite coefficients raise ValueError.
    """
    from pms._core import SosFilter

    return SosFilter(zpk_to_sos(*discrete_zpk(sys, fs, method, prewarp_hz)))


# ----------------------------------------------------------------------- feed-forward
def default_prefilter_hz(reference_hz: float) -> float:
    """The pre-filter corner for a reference at ``reference_hz``: 4x the reference.

    With the default 5th-order Bessel pre-filter this keeps >= 95 % of the amplitude at the
    reference frequency (including the ZPETC's own roll-off at 20 kHz); the phase lag is a
    near-pure delay that the composite controller's preview removes.
    """
    reference_hz = float(reference_hz)
    if not math.isfinite(reference_hz) or reference_hz <= 0:
        raise ValueError(f"reference_hz must be finite and > 0, got {reference_hz}")
    return 4.0 * reference_hz


def bessel_prefilter(order: int, prefilter_hz: float) -> control.TransferFunction:
    """Continuous Bessel low-pass F(s) of the given order, -3 dB at prefilter_hz, unit DC gain."""
    z, p, k = scipy.signal.bessel(
        order, 2 * np.pi * prefilter_hz, analog=True, output="zpk", norm="mag"
    )
    return control.zpk(z, p, k)


@dataclass(frozen=True)
class FeedforwardDesign:
    """The sampled-plant feed-forward design behind :func:`feedforward_filters`.

    z-plane, positive powers of z: ``plant_zpk`` the ZOH model of G, ``inverse_zpk`` and
    ``prefilter_zpk`` as (zeros, poles, gain); ``uncancelled_zeros`` the sampling zeros that
    ZPETC does not invert; ``preview_samples`` the pure delay that makes the inverse causal;
    ``prefilter_continuous`` the designed F(s); ``fs`` in Hz.
    """

    fs: float
    plant_zpk: tuple
    inverse_zpk: tuple
    prefilter_zpk: tuple
    uncancelled_zeros: np.ndarray
    preview_samples: int
    prefilter_continuous: control.TransferFunction

    @property
    def inverse_sos(self) -> np.ndarray:
        return zpk_to_sos(*self.inverse_zpk)

    @property
    def prefilter_sos(self) -> np.ndarray:
        return zpk_to_sos(*self.prefilter_zpk)

    def group_delay_samples(self, at_hz: float = 0.0) -> float:
        """Group delay of the returned pre-filter at at_hz, in samples (the preview to apply)."""
        return group_delay_samples(self.prefilter_sos, self.fs, at_hz)


def _uncancellable(zd: np.ndarray) -> np.ndarray:
    """Zeros an inverse must not cancel: on/outside the unit circle, or inside but so close
    to z = -1 (|z| > 0.8 with Re z < 0) that cancelling them would ring at Nyquist."""
    mag = np.abs(zd)
    return (mag >= 1.0 - 1e-9) | ((zd.real < 0) & (mag > 0.8))


def feedforward_design(G, fs: float, *, prefilter_hz: float, order: int | None = None):
    """ZPETC inverse of the ZOH model of G times a Bessel pre-filter; see feedforward_filters."""
    fs = check_fs(fs)
    prefilter_hz = _check_hz("prefilter_hz", prefilter_hz, fs)
    zc, pc, kc = _siso_zpk(G)
    _check_proper_stable(zc, pc, "plant")
    if kc == 0:
        raise ValueError("plant has zero gain: it has no inverse")
    rel_deg = len(pc) - len(zc)
    if order is None:
        order = max(rel_deg, 1)
    if int(order) != order or order < 1:
        raise ValueError(f"order must be a positive integer, got {order!r}")
    order = int(order)
    if order < rel_deg:
        raise ValueError(
            f"pre-filter order {order} < relative degree {rel_deg} of G: G^-1 F would be improper"
        )
    F = bessel_prefilter(order, prefilter_hz)
    zF, pF, kF = discrete_zpk(F, fs, "tustin", prewarp_hz=prefilter_hz)

    zd, pd, kd = discrete_zpk(G, fs, "zoh")
    bad = _uncancellable(zd)
    za, zu = zd[~bad], zd[bad]
    r = len(pd) - len(zd)  # relative degree of the sampled plant (1 generically)
    m_u = len(zu)
    # ZPETC: 1/(z - c) -> (1 - c z)/(z (1 - c)^2) for each uncancelled zero c, so that
    # G_d * G_zpetc = prod (z - c)(z^-1 - c)/(1 - c)^2: zero phase, unit DC gain. Then
    # z^-(r + m_u) makes it causal (that many samples of preview).
    preview = r + m_u
    norm = np.prod(-zu / (1.0 - zu) ** 2) if m_u else 1.0
    inv_z = np.concatenate([pd, 1.0 / zu, zF])
    inv_p = np.concatenate([za, np.zeros(preview + m_u), pF])
    inv_k = float(np.real(norm)) / kd * kF
    # prefilter = G_d * inverse = F_d z^-(r + 2 m_u) prod (z - c)(1 - c z)/(1 - c)^2
    pre_z = np.concatenate([zu, 1.0 / zu, zF])
    pre_p = np.concatenate([np.zeros(r + 2 * m_u), pF])
    pre_k = float(np.real(norm)) * kF
    return FeedforwardDesign(
        fs, (zd, pd, kd), (inv_z, inv_p, inv_k), (pre_z, pre_p, pre_k), zu, preview, F
    )


def feedforward_filters(G, fs: float, *, prefilter_hz: float, order: int | None = None):
    """Feed-forward filters ``(inverse, prefilter)`` for the plant G sampled with a ZOH at fs.

    ``inverse`` approximates Ĝ⁻¹·F (eq. 22) for the *sampled* plant: the ZOH model of G has
    sampling zeros outside the unit circle (about -2.19 and -21.9 at 20 kHz for the paper's
    plant), so its exact inverse is unstable; those zeros are handled by Tomizuka's ZPETC,
    which costs ``r + m_u`` samples of delay (r the sampled relative degree, m_u the number of
    uncancelled zeros; 3 at 20 kHz). F is a Bessel low-pass of ``order`` (default: the
    relative degree of G, so that Ĝ⁻¹F is proper in continuous time) with its -3 dB corner at
    ``prefilter_hz`` (see :func:`default_prefilter_hz`), discretised by prewarped Tustin.

    ``prefilter`` is what the sampled plant in series with ``inverse`` really produces:
    F_d · z^-(r + m_u) · (the ZPETC's zero-phase roll-off), so that e = prefilter(r) - y is the
    true tracking error of the linear part. Its group delay (:func:`group_delay_samples`) is
    the preview a known reference can be advanced by. Both are ``pms.SosFilter``.
    """
    from pms._core import SosFilter

    d = feedforward_design(G, fs, prefilter_hz=prefilter_hz, order=order)
    return SosFilter(d.inverse_sos), SosFilter(d.prefilter_sos)
