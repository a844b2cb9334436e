"""The feed-forward of the composite controller: the sampled-plant inverse Ĝ⁻¹F and the pre-filter F.

:func:`feedforward_filters` builds the zero-phase-error tracking inverse (Tomizuka's ZPETC) of
the *sampled* plant times a low-pass pre-filter, and the pre-filter that the sampled plant in
series with that inverse really produces; :func:`design_feedforward` chooses F's corner for a
reference.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import control
import numpy as np
import scipy.linalg
import scipy.signal

from pms._checks import check_fs, check_hz
from pms._core import MAX_SECTIONS, SosFilter
from pms.errors import DesignInfeasible
from pms.lti.discretize import discrete_zpk
from pms.lti.sos import group_delay_samples, sos_frequency_response, zpk_to_sos
from pms.lti.zpk import check_proper_stable, siso_zpk

__all__ = [
    "DEFAULT_PREFILTER_HZ",
    "MIN_PREFILTER_GAIN",
    "FeedforwardDesign",
    "bessel_prefilter",
    "check_prefilter_gain",
    "choose_prefilter_hz",
    "design_feedforward",
    "exact_at_reference",
    "feedforward_design",
    "feedforward_filters",
]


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

    With an exact-at-reference correction (:func:`exact_at_reference`): ``correction`` the FIR
    taps c_0 … c_{N-1} of C(z) = Σ c_k z^-k folded into both filters, so that
    F·C·z^``reference_preview`` = 1 at DC, ``reference_hz`` and its first ``harmonics``
    harmonics; ``reference_preview`` is the whole number of samples the known reference must
    be advanced by (F's own delay plus the FIR's centre).
    """

    fs: float
    plant_zpk: tuple
    inverse_zpk: tuple
    prefilter_zpk: tuple
    uncancelled_zeros: np.ndarray
    preview_samples: int
    prefilter_continuous: control.TransferFunction
    prefilter_hz: float
    reference_hz: float | None = None
    harmonics: int = 0
    correction: np.ndarray | None = None
    reference_preview: int | None = None

    def filters(self) -> tuple[SosFilter, SosFilter]:
        """``(inverse, prefilter)`` as Rust ``SosFilter``s at rest: Ĝ⁻¹F and F."""
        return SosFilter(self.inverse_sos), SosFilter(self.prefilter_sos)

    @property
    def inverse_sos(self) -> np.ndarray:
        return zpk_to_sos(*self.inverse_zpk)

    @property
    def prefilter_sos(self) -> np.ndarray:
        return zpk_to_sos(*self.prefilter_zpk)

    def group_delay_samples(self, at_hz: float = 0.0) -> float:
        """Group delay of the returned pre-filter at at_hz, in samples (the preview to apply)."""
        return group_delay_samples(self.prefilter_sos, self.fs, at_hz)

    def exactness(self, preview: int | None = None) -> list[dict[str, float]]:
        """|F − 1| and arg F (rad) of F·z^preview at the reference and its harmonics.

        ``preview`` defaults to ``reference_preview`` (or the rounded group delay at the
        reference). One dict per frequency: ``f_hz``, ``abs_error``, ``phase_rad``, ``gain``.
        """
        if self.reference_hz is None:
            raise ValueError("the design has no reference frequency")
        if preview is None:
            preview = self.reference_preview
        if preview is None:
            preview = round(self.group_delay_samples(self.reference_hz))
        f = _harmonic_grid(self.reference_hz, max(self.harmonics, 3), self.fs)
        h = sos_frequency_response(self.prefilter_sos, f, self.fs)
        h = h * np.exp(2j * np.pi * f / self.fs * preview)
        return [
            {
                "f_hz": float(fi),
                "abs_error": float(abs(hi - 1)),
                "phase_rad": float(np.angle(hi)),
                "gain": float(abs(hi)),
            }
            for fi, hi in zip(f, h, strict=True)
        ]


def _uncancellable(zd: np.ndarray) -> np.ndarray:
    """Zeros an inverse must not cancel: on/outside the unit circle, or inside but so close
    to z = -1 (|z| > 0.8 with Re z < 0) that cancelling them would ring at Nyquist."""
    mag = np.abs(zd)
    return (mag >= 1.0 - 1e-9) | ((zd.real < 0) & (mag > 0.8))


def feedforward_design(
    G, fs: float, *, prefilter_hz: float, order: int | None = None, delay: float = 0.0
):
    """ZPETC inverse of the ZOH model of G·e^{−s·delay} times a Bessel pre-filter; see
    feedforward_filters. The delay's whole samples become preview (the inverse advances the
    reference by them), its fraction is in the sampled plant (one more zero, inverted or
    ZPETC-compensated as any other)."""
    fs = check_fs(fs)
    prefilter_hz = check_hz("prefilter_hz", prefilter_hz, fs)
    zc, pc, kc = siso_zpk(G)
    check_proper_stable(zc, pc, "plant")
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

    zd, pd, kd = discrete_zpk(G, fs, "zoh", delay=delay)
    bad = _uncancellable(zd)
    za, zu = zd[~bad], zd[bad]
    r = len(pd) - len(zd)  # relative degree of the sampled plant (1 generically)
    m_u = len(zu)
    # ZPETC: 1/(z - c) -> (1 - c z)/(z (1 - c)^2) for each uncancelled zero c, so that
    # G_d * G_zpetc = prod (z - c)(z^-1 - c)/(1 - c)^2: zero phase, unit DC gain. Then
    # z^-(r + m_u) makes it causal (that many samples of preview).
    preview = r + m_u
    norm = np.prod(-zu / (1.0 - zu) ** 2) if m_u else 1.0
    # The delay's poles at the origin would become zeros at the origin of the inverse, against
    # as many of its preview poles there: a pure advance, which the preview already counts.
    at_origin = pd == 0
    n_origin = int(np.count_nonzero(at_origin))
    inv_z = np.concatenate([pd[~at_origin], 1.0 / zu, zF])
    inv_p = np.concatenate([za, np.zeros(preview + m_u - n_origin), pF])
    inv_k = float(np.real(norm)) / kd * kF
    # prefilter = G_d * inverse = F_d z^-(r + 2 m_u) prod (z - c)(1 - c z)/(1 - c)^2
    pre_z = np.concatenate([zu, 1.0 / zu, zF])
    pre_p = np.concatenate([np.zeros(r + 2 * m_u), pF])
    pre_k = float(np.real(norm)) * kF
    return FeedforwardDesign(
        fs, (zd, pd, kd), (inv_z, inv_p, inv_k), (pre_z, pre_p, pre_k), zu, preview, F, prefilter_hz
    )


def feedforward_filters(G, fs: float, *, prefilter_hz: float, order: int | None = None):
    """Feed-forward filters ``(inverse, prefilter)`` for the plant G sampled with a ZOH at fs.

    ``inverse`` approximates Ĝ⁻¹·F (eq. 22) for the *sampled* plant: the ZOH model of G has
    sampling zeros outside the unit circle (about -2.19 and -21.9 at 20 kHz for the paper's
    plant), so its exact inverse is unstable; those zeros are handled by Tomizuka's ZPETC,
    which costs ``r + m_u`` samples of delay (r the sampled relative degree, m_u the number of
    uncancelled zeros; 3 at 20 kHz). F is a Bessel low-pass of ``order`` (default: the
    relative degree of G, so that Ĝ⁻¹F is proper in continuous time) with its -3 dB corner at
    ``prefilter_hz`` (see :func:`choose_prefilter_hz`), discretised by prewarped Tustin.

    ``prefilter`` is what the sampled plant in series with ``inverse`` really produces:
    F_d · z^-(r + m_u) · (the ZPETC's zero-phase roll-off), so that e = prefilter(r) - y is the
    true tracking error of the linear part. Its group delay (:func:`group_delay_samples`) is
    the preview a known reference can be advanced by. Both are ``pms.SosFilter``.
    """
    return feedforward_design(G, fs, prefilter_hz=prefilter_hz, order=order).filters()


def _harmonic_grid(reference_hz: float, harmonics: int, fs: float) -> np.ndarray:
    """reference_hz · (1 … harmonics + 1) below 0.45 fs."""
    f = float(reference_hz) * np.arange(1, int(harmonics) + 2)
    return f[f < 0.45 * fs]


#: Longest half-length of the numerator extension of :func:`exact_at_reference`.
CORRECTION_HALF_TAPS = 8

#: The order up to which :func:`exact_at_reference` lengthens F (its search room), below what
#: the Rust SOS filters can hold (2 · ``pms._core.MAX_SECTIONS`` = 48): longer corrections
#: need more preview and lengthen the start-up transient (the 600 Hz sine's u then dips to
#: −15.8 V after 1.5 ms instead of staying 5 V inside the range).
MAX_FILTER_ORDER = min(32, 2 * MAX_SECTIONS)


def _zpk_order(zpk: tuple) -> int:
    return max(len(zpk[0]), len(zpk[1]))


def exact_at_reference(
    d: FeedforwardDesign,
    reference_hz: float,
    *,
    harmonics: int = 3,
    half_taps: int | None = None,
) -> FeedforwardDesign:
    """``d`` with F made exact at a known periodic reference: F·z^P = 1 at DC, f_ref and its
    first ``harmonics`` harmonics.

    F (the Bessel pre-filter times the ZPETC's zero-phase roll-off) costs a sine a few per cent
    of gain and a fraction of a sample of phase (the preview is a whole number of samples). A
    known smooth periodic reference only has content at DC, f_ref and its harmonics, so it is
    enough that F is exact there. The Bessel's Tustin numerator kF·(1 + z⁻¹)^n is replaced by
    an FIR numerator N(z⁻¹) of n + 2M taps: the one closest (least squares on the taps, i.e.
    by Parseval on N − kF(1 + z⁻¹)^n z⁻ᴹ over the whole band) to that numerator delayed by M
    samples, among those meeting the 1 + 2·(harmonics + 1) real equations. The same numerator
    goes into both filters (the feed-forward Ĝ⁻¹F and the feedback's F, so e = F r − y still
    measures the truth); its non-causal half is paid for by M more samples of preview, which a
    known reference gives for free: P = round(group delay of F at f_ref) + M. M (≤
    :data:`CORRECTION_HALF_TAPS`, within what the Rust filters can hold) is the one whose F
    peaks least over the band. The correction is a linear-phase-like FIR, not an inverse: it cannot be unstable, and
    it changes F only where it must. Harmonics at or above 0.45 fs are skipped.
    """
    if not (0 < reference_hz < 0.45 * d.fs):
        raise DesignInfeasible(f"reference_hz {reference_hz} must lie in (0, 0.45 fs)")
    if int(harmonics) != harmonics or harmonics < 0:
        raise ValueError(f"harmonics must be a non-negative integer, got {harmonics!r}")
    f = np.concatenate([[0.0], _harmonic_grid(reference_hz, int(harmonics), d.fs)])
    n_eq = 2 * len(f) - 1
    zF = np.asarray(
        discrete_zpk(d.prefilter_continuous, d.fs, "tustin", prewarp_hz=d.prefilter_hz)[0]
    )
    nF = len(zF)
    room = MAX_FILTER_ORDER - max(_zpk_order(d.prefilter_zpk), _zpk_order(d.inverse_zpk))
    m_min = max(0, -(-(n_eq - nF - 1) // 2))  # the fewest extra taps that meet the equations
    if half_taps is not None:
        return _exact(d, f, int(half_taps), nF, harmonics)
    # Among the lengths M and the number of Bessel zeros at -1 kept fixed that fit the Rust
    # filters (≤ MAX_SECTIONS sections; slow real poles take one each), the one whose feed-forward Ĝ⁻¹F
    # has the lowest peak gain (u per µm of reference content off the harmonics), F's own peak
    # ≤ MAX_EXACT_PEAK when one does.
    grid = np.linspace(0.0, 0.5 * d.fs, 1001)
    best = None
    for M in range(min(CORRECTION_HALF_TAPS, room // 2), m_min - 1, -1):
        for keep in range(nF, -1, -1):
            if nF - keep + 2 * M + 1 < n_eq:
                continue
            out = _exact(d, f, M, nF, harmonics, keep)
            try:
                out.filters()
            except ValueError:
                continue
            f_peak = float(np.max(np.abs(sos_frequency_response(out.prefilter_sos, grid, d.fs))))
            u_peak = float(np.max(np.abs(sos_frequency_response(out.inverse_sos, grid, d.fs))))
            key = (f_peak > MAX_EXACT_PEAK, u_peak)
            if best is None or key < best[0]:
                best = (key, out)
    if best is not None:
        return best[1]
    raise DesignInfeasible(
        f"F cannot be made exact at {reference_hz} Hz and {harmonics} harmonics: the Rust "
        f"filters have no room for the {2 * m_min} more zeros needed"
    )


def _exact(d: FeedforwardDesign, f: np.ndarray, M: int, nF: int, harmonics: int, keep: int = 0):
    """exact_at_reference with the half-length M given (f: DC and the harmonics, Hz); ``keep``
    of the Bessel's nF zeros at -1 stay fixed (they keep the inverse's gain low near Nyquist),
    the rest of the numerator is solved for."""
    n_eq = 2 * len(f) - 1
    n_taps = nF - keep + 2 * M + 1
    if M < 0 or n_taps < n_eq:
        raise DesignInfeasible(f"{n_taps} taps cannot meet {n_eq} equations")
    reference_hz = float(f[1])
    pz, pp, pk = d.prefilter_zpk
    iz, ip, ik = d.inverse_zpk
    P0 = round(d.group_delay_samples(reference_hz))
    P = P0 + M
    w = 2 * np.pi * f / d.fs
    zi = np.exp(-1j * w)
    num0 = np.poly1d(np.ones(1))
    for _ in range(nF - keep):
        num0 = num0 * np.poly1d([1.0, 1.0])
    base = np.zeros(n_taps)
    base[M : M + nF - keep + 1] = num0.coeffs  # (1 + z^-1)^(nF-keep) z^-M, powers of z^-1
    # the rest of F: the full prefilter over the free part of its Bessel numerator
    h = sos_frequency_response(d.prefilter_sos, f, d.fs) / (1 + zi) ** (nF - keep)
    target = np.exp(-1j * w * P) / h  # what the new numerator must be at each frequency
    E = zi[:, None] ** np.arange(n_taps)[None, :]
    A = np.vstack([E.real, E.imag[1:]])  # DC has no imaginary equation
    b = np.concatenate([target.real, target.imag[1:]])
    c = base + np.linalg.lstsq(A, b - A @ base, rcond=None)[0]
    lead = int(np.argmax(np.abs(c) > 1e-12 * np.max(np.abs(c))))
    zc = np.roots(c[lead:]).astype(complex)
    pc = np.zeros(n_taps - 1 - (nF - keep))  # the numerator's extra delay

    def swap(zeros: np.ndarray) -> np.ndarray:
        """The zeros without the free nF - keep of the Bessel's Tustin zeros at -1."""
        zeros = np.asarray(zeros, complex)
        k = np.argsort(np.abs(zeros + 1.0))[: nF - keep]
        return np.delete(zeros, k)

    # gains: the Bessel numerator's (1 + z^-1)^nF had leading coefficient 1; N's is c[lead]
    # (the first `lead` taps are zero: a pure delay, which the extra poles at 0 carry)
    return dataclasses.replace(
        d,
        inverse_zpk=(np.concatenate([swap(iz), zc]), np.concatenate([ip, pc]), ik * c[lead]),
        prefilter_zpk=(np.concatenate([swap(pz), zc]), np.concatenate([pp, pc]), pk * c[lead]),
        reference_hz=float(reference_hz),
        harmonics=int(harmonics),
        correction=c,
        reference_preview=int(P),
    )


#: Prefilter corner used when neither ``prefilter_hz`` nor ``reference_hz`` is given: fast
#: enough for a 20 Hz square to settle within a few ms, slow enough that a full-travel step
#: through Ĝ⁻¹F stays inside the amplifier range.
DEFAULT_PREFILTER_HZ = 250.0


#: F must pass the reference: |F(j2π f_ref)| ≥ this.
MIN_PREFILTER_GAIN = 0.95


def choose_prefilter_hz(reference_hz: float | None) -> float:
    """Where the search for F's corner starts: 1.5 f_ref, never below the default.

    ``design_feedforward`` raises it in 10 % steps until the F it really builds (a Bessel
    low-pass times the ZPETC's zero-phase roll-off) keeps ≥ 0.95 of the reference.
    """
    if reference_hz is None:
        return DEFAULT_PREFILTER_HZ
    return max(DEFAULT_PREFILTER_HZ, 1.5 * float(reference_hz))


def check_prefilter_gain(prefilter: Any, fs: float, reference_hz: float, corner: float) -> float:
    """|F| at the reference, or DesignInfeasible when F keeps less than MIN_PREFILTER_GAIN."""
    g = float(np.abs(sos_frequency_response(prefilter, np.array([reference_hz]), fs))[0])
    if g < MIN_PREFILTER_GAIN:
        raise DesignInfeasible(
            f"the pre-filter ({corner:.0f} Hz) keeps only {g:.3f} of the reference at "
            f"{reference_hz} Hz (< {MIN_PREFILTER_GAIN}); raise prefilter_hz"
        )
    return g


def design_feedforward(
    model: Any,
    fs: float,
    *,
    prefilter_hz: float | None = None,
    reference_hz: float | None = None,
    harmonics: int | None = None,
) -> FeedforwardDesign:
    """The feed-forward of ``model`` (a ``PMSModel``) at fs: :func:`feedforward_design` of its G.

    With ``prefilter_hz`` given it is used as it is (and checked against ``reference_hz``);
    otherwise the corner starts at :func:`choose_prefilter_hz` and rises by 10 % steps until
    the F really built keeps ≥ ``MIN_PREFILTER_GAIN`` of the reference (DesignInfeasible when
    no corner below fs/4 does).

    harmonics: with ``reference_hz``, make F exact there and at that many harmonics
    (:func:`exact_at_reference`; for a known smooth periodic reference). None: F as built.
    """
    fs = check_fs(fs)
    if harmonics is not None and reference_hz is None:
        raise ValueError("harmonics needs reference_hz")
    d = _design_feedforward(model, fs, prefilter_hz, reference_hz)
    if harmonics is None:
        return d
    e = exact_at_reference(d, float(reference_hz), harmonics=harmonics)
    if prefilter_hz is not None:
        return e
    # A corner close to the top harmonic leaves the FIR too much to correct there (a large
    # out-of-band gain): raise it in 10 % steps until the exact F peaks ≤ MAX_EXACT_PEAK.
    grid = np.linspace(0.0, 0.5 * fs, 1001)
    corner = d.prefilter_hz
    while np.max(np.abs(sos_frequency_response(e.prefilter_sos, grid, fs))) > MAX_EXACT_PEAK:
        corner *= 1.1
        if corner >= fs / 4:
            raise DesignInfeasible(
                f"no pre-filter corner below fs/4 gives an F exact at {reference_hz} Hz and "
                f"{harmonics} harmonics with a gain ≤ {MAX_EXACT_PEAK} elsewhere"
            )
        d = _model_feedforward(model, fs, corner)
        e = exact_at_reference(d, float(reference_hz), harmonics=harmonics)
    return e


#: The largest |F| anywhere that :func:`design_feedforward` accepts for an exact-at-reference F.
MAX_EXACT_PEAK = 1.5


def _model_feedforward(model, fs: float, corner: float) -> FeedforwardDesign:
    """:func:`feedforward_design` of a model's G with its delay, F's corner at ``corner``."""
    return feedforward_design(
        model.G(), fs, prefilter_hz=corner, delay=getattr(model, "delay", 0.0)
    )


def _design_feedforward(model, fs, prefilter_hz, reference_hz) -> FeedforwardDesign:
    if prefilter_hz is not None:
        d = _model_feedforward(model, fs, float(prefilter_hz))
        if reference_hz is not None:
            check_prefilter_gain(d.prefilter_sos, fs, reference_hz, d.prefilter_hz)
        return d
    corner = choose_prefilter_hz(reference_hz)
    while True:
        d = _model_feedforward(model, fs, corner)
        if reference_hz is None:
            return d
        g = float(np.abs(sos_frequency_response(d.prefilter_sos, np.array([reference_hz]), fs))[0])
        if g >= MIN_PREFILTER_GAIN:
            return d
        if corner * 1.1 >= fs / 4:
            check_prefilter_gain(d.prefilter_sos, fs, reference_hz, corner)
        corner *= 1.1
