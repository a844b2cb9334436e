"""The composite controller (paper §3–4, Fig. 10): design in Python, stepping in Rust.

    u = sat[u_min, u_max]( Γ̂⁻¹(Ĝ⁻¹ F r + R e) + K_FB e ),  e = F r − y     variant="outer"
    u = Γ̂⁻¹( Ĝ⁻¹ F r + K_in e ),  K_in = k_h · (K_FB + R_FB)                variant="inner"

F is the pre-filter that makes Ĝ⁻¹F proper and that the feedback compares y with; Ĝ⁻¹ is the
sampled-plant inverse of :mod:`pms.design.feedforward` (ZPETC-like, a few samples of delay,
which F carries, so e = F r − y measures the truth). K_FB comes from
``pms.synthesis.design_feedback`` (V/µm, designed on k_h·G) or the PID + notch baseline of
:mod:`pms.design.pid`. In the inner variant the feedback adds to the µm-valued target of Γ̂⁻¹,
so the plant it sees is Γ∘Γ̂⁻¹∘G ≈ G and its gain is scaled by k_h to keep the designed loop
k_h·G·K_FB.

R is the resonant tone terms of ``reject_tones_hz`` (:mod:`pms.design.tones`), R = k_h·R_FB
in µm/µm. In the inner variant they are part of K; in the outer (the paper's architecture) K
stays in volts and R runs as a second feedback into Γ̂⁻¹'s target
(``CompositeController(inner_feedback=)``): a tone's cancelling signal must reach y through Γ,
and only through Γ̂⁻¹ does it meet Γ's local slope undone (a voltage added after Γ̂⁻¹ is
modulated by the scan and leaves sidebands at f ± 2 f_scan). The sampled loop the design is
checked on is G·(k K_FB + (k/k_h) R) over the hysteresis sector k ∈ [k_min, k_max].

Everything is designed here and handed to ``pms._core.CompositeController``; the loop with a
bench's own plant steps in Rust (:mod:`pms.simulate`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import control
import numpy as np
import scipy.linalg

from pms import _core, synthesis
from pms._checks import check_fs
from pms.design.antiwindup import with_tracking
from pms.design.feedforward import FeedforwardDesign, check_prefilter_gain, design_feedforward
from pms.design.observer import ObserverDesign, channel_robustness, design_observer
from pms.design.pid import PidNotch, design_pid_notch
from pms.design.tones import ToneRejection, tone_rejection
from pms.errors import DesignInfeasible, InvalidArgument
from pms.hysteresis import nominal_slope, travel
from pms.lti.analysis import filter_statespace, freqresp_hz
from pms.lti.sos import group_delay_samples, sos_frequency_response
from pms.synthesis import FeedbackDesign
from pms.synthesis.hinf import as_statespace

__all__ = ["CompositeDesign", "design_composite"]


@dataclass
class CompositeDesign:
    """A designed controller: the Rust ``CompositeController`` plus the designs behind it.

    ``feedback_tf`` is the continuous feedback K (V/µm, u = K (F r − y)) that the design
    assumed, resonant tone terms included, or None; ``k_h`` the nominal hysteresis gain (µm/V)
    the loop was designed at. ``feedback`` is the discrete K as it runs and
    ``inner_feedback`` the discrete tone terms R (µm/µm, into Γ̂⁻¹'s target) when the outer
    variant rejects tones, else None.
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
    feedforward_design: FeedforwardDesign | None = None
    inner_feedback: Any | None = None
    observer: ObserverDesign | None = None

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
        """|S(j2πf)| = |1/(1 + k_h G e^{−sτ} K)| of the design loop, the model's delay τ
        included (1 where there is no feedback)."""
        f = np.atleast_1d(np.asarray(f_hz, dtype=float))
        if self.feedback_tf is None:
            return np.ones_like(f)
        delay = np.exp(-2j * np.pi * f * getattr(self.model, "delay", 0.0))
        L = self.k_h * freqresp_hz(self.model.G(), f) * delay * freqresp_hz(self.feedback_tf, f)
        return np.abs(1.0 / (1.0 + L))

    def prefilter_gain(self, f_hz: Any) -> np.ndarray:
        """|F(e^{jωT})| of the discrete pre-filter."""
        f = np.atleast_1d(np.asarray(f_hz, dtype=float))
        return np.abs(sos_frequency_response(self.prefilter, f, self.fs))

    def prefilter_error(self, f_hz: float, harmonics: int = 3) -> dict[str, float]:
        """Worst |F·z^preview − 1| and |arg(F·z^preview)| (rad) over f_hz and its harmonics:
        what F costs a known periodic reference at that frequency, the preview included."""
        f = float(f_hz) * np.arange(1, harmonics + 2)
        f = f[f < 0.45 * self.fs]
        h = sos_frequency_response(self.prefilter, f, self.fs)
        h = h * np.exp(2j * np.pi * f / self.fs * self.preview)
        return {
            "abs_error": float(np.max(np.abs(h - 1))),
            "phase_rad": float(np.max(np.abs(np.angle(h)))),
        }

    def sector(self) -> tuple[float, float]:
        """The hysteresis gain sector [k_min, k_max] (µm/V) the feedback must be stable over."""
        return _sector(self.feedback_design, self.k_h)

    def discrete_loop_radius(self, gain: float) -> float:
        """Spectral radius of the sampled loop: ZOH of gain·G with the discrete feedback as run
        (< 1: stable). In the inner variant the feedback's k_h is divided out again, as it is
        from the inner feedback R's: the loop is G·(gain·K + (gain/k_h)·R)."""
        if self.feedback is None:
            raise ValueError(f"{self.name} has no feedback")
        return _loop_radius(
            self.model, self.fs, self.feedback, self.k_h, self.variant, gain, self.inner_feedback
        )

    def summary(self) -> dict[str, Any]:
        """JSON-friendly description of the design (for the report)."""
        out: dict[str, Any] = {
            "name": self.name,
            "variant": self.variant,
            "fs_hz": self.fs,
            "feedforward": self.has_feedforward,
            "feedback": self.feedback_tf is not None,
            "inner_feedback": self.inner_feedback is not None,
            "observer": self.observer is not None,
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
            out["F_error_at_reference"] = self.prefilter_error(self.reference_hz)
        if self.feedback is not None:
            k_lo, k_hi = self.sector()
            radii = [self.discrete_loop_radius(k) for k in np.linspace(k_lo, k_hi, 7)]
            out["sector_um_per_V"] = [k_lo, k_hi]
            out["discrete_stable_over_sector"] = bool(max(radii) < 1.0)
            out["discrete_max_pole_radius"] = float(max(radii))
        out.update(self.info)
        return out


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
    feedback_design: FeedbackDesign | PidNotch | None = None,
    feedforward_design: FeedforwardDesign | None = None,
    feedback_options: Mapping[str, Any] | None = None,
    anti_windup: bool | Literal["conditional", "tracking"] = True,
    name: str | None = None,
    harmonics: int = 3,
    smooth_reference: bool = True,
    reject_tones_hz: Sequence[float] | None = None,
    tone_bandwidth_hz: float | Sequence[float] | None = None,
    observer: bool | Mapping[str, Any] | ObserverDesign = False,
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
    feedback: "hinf" (``pms.synthesis.design_feedback``), "pid_notch" (``design_pid_notch``)
        or None (feed-forward only).
    feedback_design / feedforward_design: results to reuse (a ``design_feedback`` or
        ``design_pid_notch`` result, a ``design_feedforward`` result), so that variants share
        one synthesis.
    feedback_options: keyword arguments for ``design_feedback`` (e.g. ``{"method": "mixsyn"}``,
        ``{"order": 6}``); ``reference_hz`` is passed for you.

    harmonics / smooth_reference: a known *smooth* periodic reference (a sine scan) at
        ``reference_hz`` gets a feed-forward exact there: F·z^preview = 1 at DC, f_ref and
        ``harmonics`` harmonics (``pms.design.feedforward.exact_at_reference``; the preview
        grows by the FIR's half-length). ``smooth_reference=False`` (a square: r is not smooth)
        keeps F a smoothing pre-filter (as does ``reference_hz=None``).

    reject_tones_hz: output tones (Hz) to reject, e.g. the floor vibration that
        ``pms.identify`` found (``[f for f, _, _ in ident.disturbance.tones]``): a resonant
        term per tone in parallel with K (:mod:`pms.design.tones`), convergence bandwidth
        ``tone_bandwidth_hz`` (default f/6, ≤ 25 Hz). Needs a feedback. In the inner variant
        they are part of K; in the outer they run as the inner feedback R into Γ̂⁻¹'s target
        while K stays in volts (module doc).

    anti_windup: True / "conditional": conditional integration of K while u is clipped (any
        K, either variant); "tracking": observer-form anti-windup (outer variant; K runs in
        state space with a Riccati tracking gain, :mod:`pms.design.antiwindup`), which keeps an
        oscillating reference-aware K from locking at a limit (conditional integration froze
        one mid-swing: 40.5 µm RMS against 0.026 tracked, tests/design/test_antiwindup.py).
        Not the default: on held-out seed 100 (mixsyn 600 Hz K with tone terms, outer loop)
        it scored 0.026 µm RMS(r − y) against 0.010 with conditional integration. False: none.

    observer: the internal-model channel (:mod:`pms.design.observer`): ŷ = Ĝ Γ̂(u) on the
        applied u, d̂ = y − ŷ through Q ≈ Ĝ⁻¹F_d, subtracted beside Ĝ⁻¹F r inside Γ̂⁻¹, so an
        output disturbance leaves S_K·(1 − Ĝ Q). True: ``design_observer(model, fs)``; a dict:
        its keyword arguments (``corner_hz``, ``order``); or a ``design_observer`` result.
        Needs the feed-forward. Default off.

    Every feedback, H∞ or PID, is discretised the same way: prewarped Tustin
    (``pms.synthesis.to_discrete``) at the reference frequency, or at the loop crossover.
    """
    fs = check_fs(fs)
    if variant not in ("outer", "inner"):
        raise InvalidArgument(f"variant must be 'outer' or 'inner', got {variant!r}")
    if feedback not in ("hinf", "pid_notch", None):
        raise InvalidArgument(f"feedback must be 'hinf', 'pid_notch' or None, got {feedback!r}")
    if not feedforward and feedback is None:
        raise InvalidArgument("a controller needs a feed-forward or a feedback path")
    if variant == "inner" and not feedforward:
        raise InvalidArgument(
            "variant='inner' puts the feedback inside Γ̂⁻¹: it needs the feed-forward"
        )
    if reference_hz is not None and not (0 < reference_hz < fs / 2):
        raise InvalidArgument(f"reference_hz must lie in (0, fs/2), got {reference_hz}")
    if prefilter_hz is not None and not (0 < prefilter_hz < fs / 2):
        raise InvalidArgument(f"prefilter_hz must lie in (0, fs/2), got {prefilter_hz}")
    tones = (
        () if reject_tones_hz is None else tuple(np.atleast_1d(np.asarray(reject_tones_hz, float)))
    )
    if anti_windup not in (True, False, "conditional", "tracking"):
        raise InvalidArgument(
            f"anti_windup must be True, False, 'conditional' or 'tracking', got {anti_windup!r}"
        )
    if anti_windup == "tracking" and variant != "outer":
        raise InvalidArgument(
            "anti_windup='tracking' needs variant='outer' (K's output and the clip both in volts)"
        )
    if tones and feedback is None:
        raise InvalidArgument(
            "reject_tones_hz needs a feedback path (feedback='hinf' or 'pid_notch')"
        )
    if observer is not False and not isinstance(observer, (bool, Mapping, ObserverDesign)):
        raise InvalidArgument(
            "observer must be True / False, a dict of design_observer options or a "
            f"design_observer() result, got {type(observer).__name__}"
        )
    if observer is not False and not feedforward:
        raise InvalidArgument(
            "observer: the internal-model channel's correction enters beside the feed-forward "
            "(inside Γ̂⁻¹); it needs feedforward=True"
        )
    if feedforward_design is not None and not isinstance(feedforward_design, FeedforwardDesign):
        raise InvalidArgument(
            "feedforward_design must be a design_feedforward() result, got "
            f"{type(feedforward_design).__name__}"
        )

    # --- feed-forward: Ĝ⁻¹F and F from the sampled plant
    ff = feedforward_design
    exact = reference_hz is not None and smooth_reference
    if ff is None:
        ff = design_feedforward(
            model,
            fs,
            prefilter_hz=prefilter_hz,
            reference_hz=reference_hz,
            harmonics=int(harmonics) if exact else None,
        )
    elif reference_hz is not None:
        check_prefilter_gain(ff.prefilter_sos, fs, reference_hz, ff.prefilter_hz)
    inverse, prefilter = ff.filters()

    # --- feedback: one design object, whose summary() goes into info
    fb_design: FeedbackDesign | None = None
    pid: PidNotch | None = None
    K = None
    k_h = nominal_slope(model.hysteresis)
    if feedback == "hinf":
        fb_design = feedback_design if isinstance(feedback_design, FeedbackDesign) else None
        if fb_design is None:
            opts = dict(feedback_options or {})
            fb_design = synthesis.design_feedback(model, reference_hz=reference_hz, **opts)
        K = fb_design.K
        k_h = float(fb_design.k_h)
    elif feedback == "pid_notch":
        pid = feedback_design if isinstance(feedback_design, PidNotch) else None
        if pid is None:
            pid = design_pid_notch(model, fs)
        K = pid.tf()

    fb_filter = None
    r_filter = None
    rejection: ToneRejection | None = None
    if K is not None:
        prewarp = reference_hz if reference_hz is not None else _crossover_hz(model, K, k_h)
        sector = _sector(fb_design, k_h)
        # outer variant with a feed-forward: the tones run into Γ̂⁻¹'s target (R), K in volts
        split = variant == "outer" and feedforward
        # a tracking gain needs A, B, C; and a K of more than 10 states (full_order_fallback's
        # K_full) stays in state space: its SOS from polynomial roots made a proven 25-state
        # loop unstable when sampled (pole radius 1.067 on identified two_modes_disturbed)
        k_form = "ss" if anti_windup == "tracking" or _states(K) > 10 else "sos"
        if tones:
            # resonant terms at the tones; in auto mode their bandwidth is halved until the
            # sampled loop holds over the sector too
            K_plain = _discrete_feedback(K, k_h, variant, fs, prewarp, k_form) if split else None
            last: dict[str, Any] = {}  # the filters of the K checked last: the ones accepted

            def filters(K_aug: Any, R: Any) -> tuple[Any, Any]:
                if split:
                    return K_plain, _discrete_feedback(R, k_h, "inner", fs, prewarp, "ss")
                return _discrete_feedback(K_aug, k_h, variant, fs, prewarp, "ss"), None

            def sampled_loop_holds(K_aug: Any, R: Any) -> bool:
                last["K"] = K_aug
                last["f"] = k_f, r_f = filters(K_aug, R)
                radii = _sector_radii(model, fs, k_f, k_h, variant, sector, r_f)
                return bool(np.max(radii) < 1.0)

            rejection = tone_rejection(
                k_h * model.G(),
                K,
                tones,
                fs=fs,
                prewarp_hz=prewarp,
                delay_s=float(getattr(model, "delay", 0.0)),
                bandwidth_hz=tone_bandwidth_hz,
                accept=sampled_loop_holds,
            )
            K = rejection.K
            fb_filter, r_filter = (
                last["f"] if last.get("K") is K else filters(rejection.K, rejection.R)
            )
        else:
            fb_filter = _discrete_feedback(K, k_h, variant, fs, prewarp, k_form)
        if anti_windup == "tracking":
            fb_filter = with_tracking(fb_filter)

    hyst_inv = model.hysteresis.inverse() if feedforward else None
    inv = inverse if feedforward else None

    # --- preview: F's group delay at the reference (or at low frequency)
    f_gd = reference_hz if reference_hz is not None else min(20.0, ff.prefilter_hz / 10)
    gd = group_delay_samples(prefilter, fs, f_gd)
    if preview is True:
        # exact-at-reference F: the preview it was solved for (its FIR's centre included)
        n_preview = ff.reference_preview if ff.reference_preview is not None else max(round(gd), 0)
    elif preview is False:
        n_preview = 0
    else:
        n_preview = int(preview)
        if n_preview < 0:
            raise InvalidArgument(f"preview must be ≥ 0 samples, got {preview}")

    obs: ObserverDesign | None = None
    if isinstance(observer, ObserverDesign):
        if observer.fs != fs:
            raise InvalidArgument(f"observer was designed at {observer.fs:g} Hz, not at fs={fs:g}")
        obs = observer
    elif observer is True:
        obs = design_observer(model, fs)
    elif isinstance(observer, Mapping):
        obs = design_observer(model, fs, **dict(observer))

    core = _core.CompositeController(
        prefilter=prefilter,
        inverse_filter=inv,
        hysteresis_inverse=hyst_inv,
        feedback=fb_filter,
        u_min=float(model.u_min),
        u_max=float(model.u_max),
        inner=variant == "inner",
        anti_windup=anti_windup is not False,
        inner_feedback=r_filter,
        observer_model=None if obs is None else obs.model,
        observer_filter=None if obs is None else obs.filter,
    )
    if name is None:
        name = _default_name(feedforward, feedback, variant, reference_hz)
    info: dict[str, Any] = {}
    if fb_design is not None:
        info.update(fb_design.summary())
    if pid is not None:
        info.update(pid.summary())
    if rejection is not None:
        info.update(rejection.summary())
    if obs is not None:
        info.update(obs.summary())
    design = CompositeDesign(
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
        prefilter_hz=ff.prefilter_hz,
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
        feedforward_design=ff,
        inner_feedback=r_filter,
        observer=obs,
    )
    if fb_filter is not None:
        # What runs is the sampled loop: it must be stable at every hysteresis gain of the
        # sector the feedback was designed for (a continuous proof does not cover the Tustin
        # map, the ZOH and the resonant terms added after the synthesis).
        k_lo, k_hi = design.sector()
        gains = np.linspace(k_lo, k_hi, 7)
        radii = _sector_radii(model, fs, fb_filter, k_h, variant, (k_lo, k_hi), r_filter)
        if np.max(radii) >= 1.0:
            bad = gains[radii >= 1.0] / k_h
            what = (
                f"with the resonant terms at {', '.join(f'{f:g}' for f in rejection.tones_hz)} Hz "
                if rejection is not None
                else ""
            )
            raise DesignInfeasible(
                f"{what}the sampled loop (ZOH plant, Tustin feedback at {fs:g} Hz) is unstable "
                f"at {', '.join(f'{g:.2f}' for g in bad)} × k_h inside the hysteresis sector "
                f"[{k_lo / k_h:.2f}, {k_hi / k_h:.2f}] × k_h (pole radius {np.max(radii):.6f})"
                + (": give a smaller tone_bandwidth_hz" if rejection is not None else "")
            )
    if obs is not None:
        # The channel closes a loop through the model's error: checked as it runs, with its Γ̂
        # moving with Γ across the sector and held at k_h while Γ moves (pms.design.observer)
        sec = design.sector()
        rob = channel_robustness(
            model,
            fs,
            k_h=k_h,
            variant=variant,
            sector=sec,
            observer=obs,
            feedback=fb_filter,
            inner_feedback=r_filter,
        )
        design.info.update({f"observer_{k}": v for k, v in rob.items()})
        worst = max(rob["radius_exact"], rob["radius_frozen"])
        if worst >= 1.0:
            raise DesignInfeasible(
                f"observer: the sampled loop with the internal-model channel (F_d "
                f"{obs.corner_hz:g} Hz, order {obs.order}) is unstable inside the hysteresis "
                f"sector [{sec[0] / k_h:.2f}, {sec[1] / k_h:.2f}] × k_h (pole radius {worst:.6f}): "
                "the channel and K interact there; choose another corner_hz or order"
            )
    return design


def _default_name(feedforward: bool, feedback: str | None, variant: str, ref: float | None) -> str:
    if feedback is None:
        return "feedforward"
    if not feedforward:
        return "pid_notch" if feedback == "pid_notch" else "feedback"
    base = "composite_inner" if variant == "inner" else "composite"
    return f"{base}_ref" if ref is not None else base


def _rhp_poles(K: Any) -> np.ndarray:
    """The poles of a continuous K with a positive real part (empty for a stable K; an
    integrator's pole at 0, rounded to ±1e-17, is not one)."""
    p = np.asarray(as_statespace(K, "K").poles(), complex)
    return p[p.real > 1e-9]


def _crossover_hz(model: Any, K: Any, k_h: float) -> float:
    """Loop crossover (Hz) of k_h G K: the frequency to prewarp the Tustin map at."""
    f = np.logspace(-1, 4, 2000)
    L = np.abs(k_h * freqresp_hz(model.G(), f) * freqresp_hz(K, f))
    i = np.nonzero(np.diff(np.sign(L - 1.0)) != 0)[0]
    return float(f[i[0]]) if len(i) else 100.0


def _discrete_feedback(K: Any, k_h: float, variant: str, fs: float, prewarp: float, form: str):
    """The Rust filter of K as it runs: k_h K in the inner variant (its output is a µm target
    for Γ̂⁻¹), prewarped Tustin; a K with a right-half-plane pole is refused by name."""
    K_used = K * k_h if variant == "inner" else K
    unstable = _rhp_poles(K_used)
    if unstable.size:
        raise DesignInfeasible(
            "the feedback controller K has pole(s) in the right half-plane at "
            + ", ".join(
                f"{q.real:.6g}" if q.imag == 0 else f"{q.real:.6g}{q.imag:+.6g}j" for q in unstable
            )
            + " rad/s: pms's filters run stable controllers only (a loop that needs an "
            "unstable K fails as soon as it saturates)"
        )
    # Resonant terms put poles at |z| = 1 − 4e-5, where the polynomial roots of an SOS
    # conversion lose them (one came out at |z| = 1 + 4e-4): such a K stays in state space.
    return synthesis.to_discrete(K_used, fs, method="tustin", prewarp_hz=prewarp, form=form)


def _states(K: Any) -> int:
    """Number of states of a python-control system (its order for a transfer function)."""
    return int(control.ss(K).nstates)


def _sector(fb_design: FeedbackDesign | None, k_h: float) -> tuple[float, float]:
    """The hysteresis gain sector [k_min, k_max] (µm/V) the feedback must be stable over."""
    if fb_design is not None:
        return float(fb_design.hysteresis.k_min), float(fb_design.hysteresis.k_max)
    # the PID baseline is tuned for a gain margin of 2.5 about k_h, not on a derived sector
    return 0.7 * k_h, 1.3 * k_h


def _sector_radii(model, fs, feedback, k_h, variant, sector, inner_feedback=None, n: int = 7):
    """Spectral radius of the sampled loop at n gains across the sector."""
    return np.array(
        [
            _loop_radius(model, fs, feedback, k_h, variant, g, inner_feedback)
            for g in np.linspace(*sector, n)
        ]
    )


def _loop_radius(model, fs, feedback, k_h, variant, gain, inner_feedback=None) -> float:
    """Spectral radius of the sampled loop: ZOH of gain·G with the discrete feedback as run
    (< 1: stable). In the inner variant the feedback's k_h is divided out again; the inner
    feedback R (µm, through Γ̂⁻¹ and Γ) meets gain/k_h in either variant."""
    Ap, Bp, Cp, _ = (np.asarray(m, dtype=float) for m in model.zoh_matrices(fs))
    g_k = gain / k_h if variant == "inner" else gain
    Ak, Bk, Ck, Dk = filter_statespace(feedback)
    Ck, Dk = g_k * Ck, g_k * Dk
    if inner_feedback is not None:
        # both filters see the same e: one block-diagonal filter whose outputs add (in volts)
        Ar, Br, Cr, Dr = filter_statespace(inner_feedback)
        g_r = gain / k_h
        Ak, Bk = scipy.linalg.block_diag(Ak, Ar), np.vstack([Bk, Br])
        Ck, Dk = np.hstack([Ck, g_r * Cr]), Dk + g_r * Dr
    Bp = Bp.reshape(-1, 1)
    Cp = Cp.reshape(1, -1)
    n, m = Ap.shape[0], Ak.shape[0]
    # u = Ck xk + Dk e, e = −Cp xp (y is read before u: no algebraic loop)
    A = np.zeros((n + m, n + m))
    A[:n, :n] = Ap - Bp @ (Dk * Cp)
    A[:n, n:] = Bp @ Ck
    A[n:, :n] = -Bk @ Cp
    A[n:, n:] = Ak
    return float(np.max(np.abs(np.linalg.eigvals(A))))
