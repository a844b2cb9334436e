"""The composite controller (paper §3–4, Fig. 10): design in Python, stepping in Rust.

    u = sat[u_min, u_max]( Γ̂⁻¹(Ĝ⁻¹ F r) + K_FB (F r − y) )        variant="outer" (the paper)
    u = Γ̂⁻¹( Ĝ⁻¹ F r + K_in (F r − y) ),  K_in = k_h · K_FB         variant="inner"

F is the pre-filter that makes Ĝ⁻¹F proper and that the feedback compares y with; Ĝ⁻¹ is the
sampled-plant inverse of ``feedforward_filters`` (ZPETC-like, a few samples of delay, which F
carries, so e = F r − y measures the truth). K_FB comes from ``synthesis.design_feedback``
(V/µm, designed on k_h·G). In the inner variant the feedback adds to the µm-valued target of
Γ̂⁻¹, so the plant it sees is Γ∘Γ̂⁻¹∘G ≈ G and its gain is scaled by k_h to keep the designed
loop k_h·G·K_FB.

Everything is designed here and handed to ``pms._core.CompositeController``; the loop with the
bench's own plant steps in Rust (``pms._core.closed_loop``).
"""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass, field
from typing import Any, Literal

import control as ct
import numpy as np

from pms import _core

__all__ = [
    "ClosedLoopResult",
    "CompositeDesign",
    "PidNotch",
    "choose_prefilter_hz",
    "design_composite",
    "design_feedforward",
    "design_pid_notch",
    "nominal_slope",
    "simulate_closed_loop",
    "travel",
]

#: Prefilter corner used when neither ``prefilter_hz`` nor ``reference_hz`` is given: fast
#: enough for a 20 Hz square to settle within a few ms, slow enough that a full-travel step
#: through Ĝ⁻¹F stays inside the amplifier range.
DEFAULT_PREFILTER_HZ = 250.0
#: F must pass the reference: |F(j2π f_ref)| ≥ this.
MIN_PREFILTER_GAIN = 0.95


# --------------------------------------------------------------------------------------------
# small helpers on the design model


def travel(hysteresis: Any) -> tuple[float, float]:
    """Output range of Γ (µm): its value with all relays down and all relays up."""
    lo, hi = hysteresis.output_range
    return float(lo), float(hi)


def nominal_slope(hysteresis: Any) -> float:
    """Chord slope of Γ's major ascending branch (µm/V): the nominal static gain."""
    lo, hi = travel(hysteresis)
    return (hi - lo) / (hysteresis.u_max - hysteresis.u_min)


def _freqresp(sys: Any, f_hz: np.ndarray) -> np.ndarray:
    """Complex frequency response of a continuous python-control system at f_hz (Hz)."""
    s = 2j * np.pi * np.asarray(f_hz, dtype=float)
    return np.asarray(sys(s), dtype=complex).reshape(s.shape)


def _sos_of(filt: Any) -> np.ndarray | None:
    sos = getattr(filt, "sos", None)
    return None if sos is None else np.asarray(sos, dtype=float)


def _discrete_gain(filt: Any, f_hz: np.ndarray, fs: float) -> np.ndarray:
    """Complex response of a discrete SOS filter at f_hz."""
    import scipy.signal as sg

    sos = _sos_of(filt)
    if sos is None:
        raise TypeError(f"{type(filt).__name__} exposes no .sos; cannot evaluate its response")
    _, h = sg.sosfreqz(sos, worN=np.atleast_1d(np.asarray(f_hz, dtype=float)), fs=fs)
    return h


def choose_prefilter_hz(reference_hz: float | None) -> float:
    """Where the search for F's corner starts: 1.5 f_ref, never below the default.

    ``design_feedforward`` raises it in 10 % steps until the F it really builds (a Bessel
    low-pass times the ZPETC's zero-phase roll-off) keeps ≥ 0.95 of the reference.
    """
    if reference_hz is None:
        return DEFAULT_PREFILTER_HZ
    return max(DEFAULT_PREFILTER_HZ, 1.5 * float(reference_hz))


# --------------------------------------------------------------------------------------------
# PID + notch baseline


@dataclass(frozen=True)
class PidNotch:
    """u = N(s) (kp + ki/s + kd s/(1 + s/ω_d)) e, N a notch on the mechanical resonance (V/µm)."""

    kp: float
    ki: float
    kd: float
    derivative_hz: float
    notch_hz: float
    notch_depth_zeta: float
    notch_width_zeta: float
    gain_margin: float
    phase_margin_deg: float
    peak_sensitivity: float
    crossover_hz: float

    def tf(self) -> ct.TransferFunction:
        s = ct.tf("s")
        wd = 2 * np.pi * self.derivative_hz
        wn = 2 * np.pi * self.notch_hz
        pid = self.kp + self.ki / s + self.kd * s / (1 + s / wd)
        notch = (s**2 + 2 * self.notch_depth_zeta * wn * s + wn**2) / (
            s**2 + 2 * self.notch_width_zeta * wn * s + wn**2
        )
        return ct.minreal(pid * notch, verbose=False)


def _loop_margins(L: np.ndarray, w: np.ndarray) -> tuple[float, float, float, float]:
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


def design_pid_notch(
    model: Any,
    fs: float = 20000.0,
    *,
    k_h: float | None = None,
    gain_margin: float = 2.5,
    phase_margin_deg: float = 45.0,
    max_sensitivity: float = 1.6,
) -> PidNotch:
    """A classical baseline tuned on the design model, not a straw man.

    Notch on the mechanical resonance (depth ζ 0.02, width ζ 0.3), derivative filtered at
    3 kHz, and (kp, ki, kd) chosen on a grid to minimise |S(j2π·20 Hz)| subject to a gain
    margin ≥ ``gain_margin`` (8 dB by default: room for the hysteresis slope varying about k_h),
    a phase margin ≥ ``phase_margin_deg`` and a peak sensitivity ≤ ``max_sensitivity``.
    The loop includes the ZOH's half sample and one sample of computation delay.
    """
    if fs <= 0 or not np.isfinite(fs):
        raise ValueError(f"fs must be positive and finite, got {fs}")
    if k_h is None:
        k_h = nominal_slope(model.hysteresis)
    w = np.logspace(0, np.log10(np.pi * fs), 2500)
    delay = np.exp(-1j * w * 1.5 / fs)
    P = k_h * _freqresp(model.G(), w / (2 * np.pi)) * delay
    notch_hz = float(model.mech_wn) / (2 * np.pi)
    wn = float(model.mech_wn)
    depth, width, fd = 0.02, 0.3, 3000.0
    jw = 1j * w
    N = (jw**2 + 2 * depth * wn * jw + wn**2) / (jw**2 + 2 * width * wn * jw + wn**2)
    D = jw / (1 + jw / (2 * np.pi * fd))
    i20 = int(np.argmin(np.abs(w - 2 * np.pi * 20.0)))
    # The grid is in loop units (gain × plant DC gain g0): integral crossover ki·g0 in rad/s,
    # proportional loop gain kp·g0, derivative time kd·g0 in s; so it fits any identified model.
    g0 = float(np.abs(P[0]))
    best: tuple[float, float, float, float, tuple[float, float, float, float]] | None = None
    for ki_n in np.linspace(100.0, 2500.0, 25):
        for kp_n in np.linspace(0.0, 1.8, 19):
            for kd_n in (0.0, 1e-4, 2e-4, 3e-4):
                kp, ki, kd = kp_n / g0, ki_n / g0, kd_n / g0
                L = P * N * (kp + ki / jw + kd * D)
                gm, pm, ms, fc = _loop_margins(L, w)
                if gm < gain_margin or pm < phase_margin_deg or ms > max_sensitivity:
                    continue
                s20 = float(np.abs(1.0 / (1.0 + L[i20])))
                if best is None or s20 < best[0]:
                    best = (s20, kp, ki, kd, (gm, pm, ms, fc))
    if best is None:
        raise ValueError("no PID + notch on the grid meets the margins for this model")
    _, kp, ki, kd, (gm, pm, ms, fc) = best
    return PidNotch(
        kp=float(kp),
        ki=float(ki),
        kd=float(kd),
        derivative_hz=fd,
        notch_hz=notch_hz,
        notch_depth_zeta=depth,
        notch_width_zeta=width,
        gain_margin=gm,
        phase_margin_deg=pm,
        peak_sensitivity=ms,
        crossover_hz=fc,
    )


# --------------------------------------------------------------------------------------------
# the controller object


@dataclass
class CompositeDesign:
    """A designed controller: the Rust ``CompositeController`` plus the designs behind it.

    ``feedback_tf`` is the continuous feedback K (V/µm, u = K (F r − y)) that the design
    assumed, or None; ``k_h`` the nominal hysteresis gain (µm/V) the loop was designed at.
    ``preview`` is the number of samples r is advanced by (F's group delay) when the
    reference is known in advance.
    """

    name: str
    fs: float
    variant: str
    core: Any
    model: Any
    k_h: float
    u_min: float
    u_max: float
    travel: tuple[float, float]
    prefilter: Any
    prefilter_hz: float
    inverse: Any | None
    hysteresis_inverse: Any | None
    feedback: Any | None
    feedback_tf: Any | None
    feedback_design: Any | None
    pid: PidNotch | None
    reference_hz: float | None
    group_delay_s: float
    preview: int
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def has_feedforward(self) -> bool:
        return self.inverse is not None

    def reset(self) -> None:
        """Controller back to rest (filters, Γ̂⁻¹ memory, fault flag)."""
        self.core.reset()

    def step(self, r: float, y: float) -> float:
        """One sample on hardware: reference r (µm, advanced by ``preview`` samples when it is
        known ahead) and measurement y (µm) → u (V), always within [u_min, u_max]."""
        return float(self.core.step(float(r), float(y)))

    @property
    def fault(self) -> bool:
        return bool(self.core.fault)

    def sensitivity(self, f_hz: Any) -> np.ndarray:
        """|S(j2πf)| = |1/(1 + k_h G K)| of the design loop (1 where there is no feedback)."""
        f = np.atleast_1d(np.asarray(f_hz, dtype=float))
        if self.feedback_tf is None:
            return np.ones_like(f)
        L = self.k_h * _freqresp(self.model.G(), f) * _freqresp(self.feedback_tf, f)
        return np.abs(1.0 / (1.0 + L))

    def prefilter_gain(self, f_hz: Any) -> np.ndarray:
        """|F(e^{jωT})| of the discrete pre-filter."""
        f = np.atleast_1d(np.asarray(f_hz, dtype=float))
        return np.abs(_discrete_gain(self.prefilter, f, self.fs))

    def sector(self) -> tuple[float, float]:
        """The hysteresis gain sector [k_min, k_max] (µm/V) the feedback must be stable over."""
        hg = getattr(self.feedback_design, "hysteresis", None)
        if hg is not None and hasattr(hg, "k_min"):
            return float(hg.k_min), float(hg.k_max)
        return 0.7 * self.k_h, 1.3 * self.k_h

    def discrete_loop_radius(self, gain: float) -> float:
        """Spectral radius of the sampled loop: ZOH of gain·G with the discrete feedback as run
        (< 1: stable). In the inner variant the feedback's k_h is divided out again."""
        if self.feedback is None:
            raise ValueError(f"{self.name} has no feedback")
        Ap, Bp, Cp, _ = (np.asarray(m, dtype=float) for m in self.model.zoh_matrices(self.fs))
        Ak, Bk, Ck, Dk = _filter_ss(self.feedback)
        g = gain / self.k_h if self.variant == "inner" else gain
        Bp = Bp.reshape(-1, 1) * g
        Cp = Cp.reshape(1, -1)
        n, m = Ap.shape[0], Ak.shape[0]
        # u = Ck xk + Dk e, e = −Cp xp (y is read before u: no algebraic loop)
        A = np.zeros((n + m, n + m))
        A[:n, :n] = Ap - Bp @ (Dk * Cp)
        A[:n, n:] = Bp @ Ck
        A[n:, :n] = -Bk @ Cp
        A[n:, n:] = Ak
        return float(np.max(np.abs(np.linalg.eigvals(A))))

    def summary(self) -> dict[str, Any]:
        """JSON-friendly description of the design (for the report)."""
        out: dict[str, Any] = {
            "name": self.name,
            "variant": self.variant,
            "fs_hz": self.fs,
            "feedforward": self.has_feedforward,
            "feedback": self.feedback_tf is not None,
            "prefilter_hz": self.prefilter_hz,
            "reference_hz": self.reference_hz,
            "k_h_um_per_V": self.k_h,
            "group_delay_ms": 1e3 * self.group_delay_s,
            "preview_samples": self.preview,
            "S_20Hz": float(self.sensitivity(20.0)[0]),
            "S_600Hz": float(self.sensitivity(600.0)[0]),
        }
        if self.reference_hz is not None:
            out["F_gain_at_reference"] = float(self.prefilter_gain(self.reference_hz)[0])
        if self.feedback is not None:
            k_lo, k_hi = self.sector()
            radii = [self.discrete_loop_radius(k) for k in np.linspace(k_lo, k_hi, 7)]
            out["sector_um_per_V"] = [k_lo, k_hi]
            out["discrete_stable_over_sector"] = bool(max(radii) < 1.0)
            out["discrete_max_pole_radius"] = float(max(radii))
        out.update(self.info)
        return out


def _filter_ss(f: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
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


def _check_prefilter_gain(prefilter: Any, fs: float, reference_hz: float, corner: float) -> float:
    g = float(np.abs(_discrete_gain(prefilter, np.array([reference_hz]), fs))[0])
    if g < MIN_PREFILTER_GAIN:
        raise ValueError(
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
) -> tuple[float, Any, Any]:
    """(corner Hz, Ĝ⁻¹F, F) from ``feedforward_filters`` on the sampled model.

    With ``prefilter_hz`` given it is used as it is (and checked against ``reference_hz``);
    otherwise the corner starts at ``choose_prefilter_hz(reference_hz)`` and rises by 10 %
    steps until the F really built keeps ≥ 0.95 of the reference.
    """
    from pms.discretize import feedforward_filters

    fs = _check_fs(fs)
    if prefilter_hz is not None:
        corner = float(prefilter_hz)
        inverse, prefilter = feedforward_filters(model.G(), fs, prefilter_hz=corner)
        if reference_hz is not None:
            _check_prefilter_gain(prefilter, fs, reference_hz, corner)
        return corner, inverse, prefilter
    corner = choose_prefilter_hz(reference_hz)
    while True:
        inverse, prefilter = feedforward_filters(model.G(), fs, prefilter_hz=corner)
        if reference_hz is None:
            return corner, inverse, prefilter
        g = float(np.abs(_discrete_gain(prefilter, np.array([reference_hz]), fs))[0])
        if g >= MIN_PREFILTER_GAIN:
            return corner, inverse, prefilter
        if corner * 1.1 >= fs / 4:
            _check_prefilter_gain(prefilter, fs, reference_hz, corner)
        corner *= 1.1


def _feedback_design(model: Any, fs: float, reference_hz: float | None, options: dict) -> Any:
    from pms import synthesis

    return synthesis.design_feedback(model, reference_hz=reference_hz, **options)


def design_composite(
    model: Any,
    fs: float = 20000.0,
    *,
    reference_hz: float | None = None,
    variant: Literal["outer", "inner"] = "outer",
    preview: bool | int = True,
    prefilter_hz: float | None = None,
    feedforward: bool = True,
    feedback: Literal["hinf", "pid_notch"] | None = "hinf",
    feedback_design: Any | None = None,
    feedforward_design: tuple[Any, Any] | None = None,
    method: str = "dk",
    order: int = 4,
    anti_windup: bool = True,
    name: str | None = None,
    **synthesis_options: Any,
) -> CompositeDesign:
    """Design the composite controller of ``model`` (a ``PMSModel``) at ``fs`` Hz.

    reference_hz: the frequency the reference lives at, when known. The H∞ feedback is then
        designed reference-aware (``design_feedback(..., reference_hz=)``: a resonant term in
        the sensitivity weight, the internal-model principle) and F is checked to keep
        ≥ 0.95 of the reference.
    variant: "outer" (the paper, feedback added to the voltage) or "inner" (feedback inside
        the hysteresis inverse).
    preview: advance r by F's group delay (samples, rounded) when the reference is known
        ahead; an int gives the samples directly, False none.
    prefilter_hz: F's corner (default: ``choose_prefilter_hz(reference_hz)``).
    feedforward: False for a feedback-only controller (F still shapes the reference).
    feedback: "hinf" (``synthesis.design_feedback``), "pid_notch" (``design_pid_notch``) or
        None (feed-forward only).
    feedback_design / feedforward_design: results to reuse (a ``design_feedback`` result, an
        ``(inverse, prefilter)`` pair), so that variants share one synthesis.
    method, order, **synthesis_options: passed to ``design_feedback``.
    """
    from pms.discretize import discretize, group_delay_samples

    fs = _check_fs(fs)
    if variant not in ("outer", "inner"):
        raise ValueError(f"variant must be 'outer' or 'inner', got {variant!r}")
    if feedback not in ("hinf", "pid_notch", None):
        raise ValueError(f"feedback must be 'hinf', 'pid_notch' or None, got {feedback!r}")
    if not feedforward and feedback is None:
        raise ValueError("a controller needs a feed-forward or a feedback path")
    if variant == "inner" and not feedforward:
        raise ValueError("variant='inner' puts the feedback inside Γ̂⁻¹: it needs the feed-forward")
    if reference_hz is not None and not (0 < reference_hz < fs / 2):
        raise ValueError(f"reference_hz must lie in (0, fs/2), got {reference_hz}")
    if prefilter_hz is not None and not (0 < prefilter_hz < fs / 2):
        raise ValueError(f"prefilter_hz must lie in (0, fs/2), got {prefilter_hz}")

    # --- feed-forward: Ĝ⁻¹F and F from the sampled plant
    if feedforward_design is None:
        corner, inverse, prefilter = design_feedforward(
            model, fs, prefilter_hz=prefilter_hz, reference_hz=reference_hz
        )
    else:
        inverse, prefilter = feedforward_design
        corner = float(prefilter_hz) if prefilter_hz is not None else float("nan")
        if reference_hz is not None:
            _check_prefilter_gain(prefilter, fs, reference_hz, corner)

    # --- feedback
    fb_design = None
    pid = None
    K = None
    k_h = None
    if feedback == "hinf":
        fb_design = feedback_design
        if fb_design is None:
            opts = {"method": method, "order": order, **synthesis_options}
            fb_design = _feedback_design(model, fs, reference_hz, opts)
        K = fb_design.K
        k_h = float(fb_design.k_h)
    elif feedback == "pid_notch":
        pid = (
            feedback_design
            if isinstance(feedback_design, PidNotch)
            else design_pid_notch(model, fs)
        )
        K = pid.tf()
    if k_h is None:
        k_h = nominal_slope(model.hysteresis)

    fb_filter = None
    if K is not None:
        # In the inner variant the feedback output is a µm target for Γ̂⁻¹ (see module doc).
        K_used = K * k_h if variant == "inner" else K
        prewarp = reference_hz if reference_hz is not None else _crossover_hz(model, K, k_h)
        if fb_design is not None:
            from pms import synthesis

            fb_filter = synthesis.to_discrete(K_used, fs, method="tustin", prewarp_hz=prewarp)
        else:
            fb_filter = discretize(K_used, fs, method="tustin", prewarp_hz=prewarp)

    hyst_inv = model.hysteresis.inverse() if feedforward else None
    inv = inverse if feedforward else None

    # --- preview: F's group delay at the reference (or at low frequency)
    f_gd = reference_hz if reference_hz is not None else min(20.0, corner / 10)
    gd = group_delay_samples(prefilter, fs, f_gd)
    if preview is True:
        n_preview = max(round(gd), 0)
    elif preview is False:
        n_preview = 0
    else:
        n_preview = int(preview)
        if n_preview < 0:
            raise ValueError(f"preview must be ≥ 0 samples, got {preview}")

    core = _core.CompositeController(
        prefilter=prefilter,
        inverse_filter=inv if inv is not None else None,
        hysteresis_inverse=hyst_inv if hyst_inv is not None else None,
        feedback=fb_filter if fb_filter is not None else None,
        u_min=float(model.u_min),
        u_max=float(model.u_max),
        inner=variant == "inner",
        anti_windup=anti_windup,
    )
    if name is None:
        name = _default_name(feedforward, feedback, variant, reference_hz)
    info: dict[str, Any] = {}
    if fb_design is not None:
        for key in ("gamma", "mu_peak"):
            val = getattr(fb_design, key, None)
            if val is not None:
                info[key] = float(val)
        info["method"] = getattr(fb_design, "method", method)
        margins = getattr(fb_design, "margins", None) or {}
        for key in ("gm", "pm", "crossover_hz"):
            if key in margins:
                info[f"design_{key}"] = float(margins[key])
        rs = getattr(fb_design, "robust_stability", None)
        if isinstance(rs, dict) and "all_stable" in rs:
            info["robustly_stable"] = bool(rs["all_stable"])
    if pid is not None:
        info.update(
            kp=pid.kp,
            ki=pid.ki,
            kd=pid.kd,
            notch_hz=pid.notch_hz,
            gain_margin=pid.gain_margin,
            phase_margin_deg=pid.phase_margin_deg,
        )
    return CompositeDesign(
        name=name,
        fs=fs,
        variant=variant,
        core=core,
        model=model,
        k_h=k_h,
        u_min=float(model.u_min),
        u_max=float(model.u_max),
        travel=travel(model.hysteresis),
        prefilter=prefilter,
        prefilter_hz=corner,
        inverse=inv,
        hysteresis_inverse=hyst_inv,
        feedback=fb_filter,
        feedback_tf=K,
        feedback_design=fb_design,
        pid=pid,
        reference_hz=reference_hz,
        group_delay_s=gd / fs,
        preview=n_preview,
        info=info,
    )


def _default_name(feedforward: bool, feedback: str | None, variant: str, ref: float | None) -> str:
    if feedback is None:
        return "feedforward"
    if not feedforward:
        return "pid_notch" if feedback == "pid_notch" else "feedback"
    base = "composite_inner" if variant == "inner" else "composite"
    return f"{base}_ref" if ref is not None else base


def _crossover_hz(model: Any, K: Any, k_h: float) -> float:
    """Loop crossover (Hz) of k_h G K: the frequency to prewarp the Tustin map at."""
    f = np.logspace(-1, 4, 2000)
    L = np.abs(k_h * _freqresp(model.G(), f) * _freqresp(K, f))
    i = np.nonzero(np.diff(np.sign(L - 1.0)) != 0)[0]
    return float(f[i[0]]) if len(i) else 100.0


# --------------------------------------------------------------------------------------------
# closed loop


@dataclass(frozen=True)
class ClosedLoopResult:
    """One closed-loop run: arrays over t (s); r, r_f, y, e in µm, u in V."""

    t: np.ndarray
    r: np.ndarray
    r_f: np.ndarray
    y: np.ndarray
    u: np.ndarray
    e: np.ndarray
    fs: float
    controller: str
    fault: bool

    @property
    def rms(self) -> float:
        """RMS of e over the settled second half of the run (µm)."""
        return rms_settled(self.e)

    def settled(self) -> slice:
        """Index range of the settled second half."""
        return slice(len(self.e) // 2, len(self.e))

    def head(self, n: int) -> ClosedLoopResult:
        """The first n samples (e.g. the run proper, without the reference's known future)."""
        k = slice(0, int(n))
        return dataclasses.replace(
            self, t=self.t[k], r=self.r[k], r_f=self.r_f[k], y=self.y[k], u=self.u[k], e=self.e[k]
        )


def rms_settled(e: np.ndarray) -> float:
    """RMS (µm) of the second half of e: the part after the start-up transients."""
    e = np.asarray(e, dtype=float)
    if e.size == 0:
        raise ValueError("empty error signal")
    tail = e[e.size // 2 :]
    return float(np.sqrt(np.mean(tail**2)))


def _check_fs(fs: Any) -> float:
    try:
        fs = float(fs)
    except (TypeError, ValueError):
        raise ValueError(f"fs must be a number, got {fs!r}") from None
    if not np.isfinite(fs) or fs <= 0:
        raise ValueError(f"fs must be positive and finite, got {fs}")
    return fs


def bench_plant(bench: Any, fs: float) -> Any:
    """The Rust ``Plant`` (at rest) that simulates ``bench`` (a ``PMSModel``) at fs."""
    plant = bench.discrete_plant(fs)
    if not isinstance(plant, _core.Plant):
        raise ValueError(  # noqa: TRY004 - the library reports all bad input as ValueError
            f"bench.discrete_plant() must give a pms.Plant, got {type(plant).__name__}"
        )
    return plant


def simulate_closed_loop(
    bench: Any,
    controller: CompositeDesign,
    r: Any,
    fs: float,
    *,
    noise: bool = True,
    seed: int | None = 0,
) -> ClosedLoopResult:
    """Run ``controller`` on ``bench`` (a ``PMSModel``, not the design model) for reference r.

    The loop steps in Rust with the bench's own plant, starting from rest (controller reset).
    noise: add the bench's LVDT noise (white, ``bench.noise_rms`` µm RMS, from ``seed``) to
    the measurement the controller sees; y is the true displacement.
    A reference outside the controller's travel is clamped to it with a warning.
    """
    fs = _check_fs(fs)
    if abs(fs - controller.fs) > 1e-9 * controller.fs:
        raise ValueError(f"fs = {fs} Hz differs from the controller's {controller.fs} Hz")
    r = np.asarray(r, dtype=float)
    if r.ndim != 1 or r.size == 0:
        raise ValueError(f"reference must be a non-empty 1-D array, got shape {r.shape}")
    if not np.all(np.isfinite(r)):
        bad = int(np.count_nonzero(~np.isfinite(r)))
        raise ValueError(f"reference contains {bad} NaN/inf samples")
    lo, hi = controller.travel
    if r.min() < lo or r.max() > hi:
        warnings.warn(
            f"reference [{r.min():.3g}, {r.max():.3g}] µm leaves the travel "
            f"[{lo:.3g}, {hi:.3g}] µm; clamped",
            RuntimeWarning,
            stacklevel=2,
        )
        r = np.clip(r, lo, hi)
    r = np.ascontiguousarray(r)
    if noise and float(bench.noise_rms) > 0:
        n = np.random.default_rng(seed).normal(0.0, float(bench.noise_rms), r.size)
    else:
        n = np.zeros(r.size)
    plant = bench_plant(bench, fs)
    controller.reset()
    y, u, r_f = _core.closed_loop(plant, controller.core, r, n, preview=controller.preview)
    y = np.asarray(y)
    u = np.asarray(u)
    r_f = np.asarray(r_f)
    return ClosedLoopResult(
        t=np.arange(r.size) / fs,
        r=r,
        r_f=r_f,
        y=y,
        u=u,
        e=r_f - y,
        fs=fs,
        controller=controller.name,
        fault=bool(controller.core.fault),
    )
