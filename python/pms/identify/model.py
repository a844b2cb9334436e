"""The whole PMS model from a bench: experiments in order, then the fits (paper §5.1, issue 12).

:func:`identify_model` plays one input on ``run`` — a callable that plays an array of volts at
``fs`` and returns the measured µm (a simulated bench, a rig's driver, or recorded data) — made of
nine experiments back to back (see :func:`identification_plan`; ≈ 480 s of bench time by
default, ≤ 10 min in any case):

1. a long up-step and a down-step (creep; the down-step is its held-out check), after a rest
   at u_min in which an output step is looked for,
2. a periodic multisine about mid-range, 2 Hz - 6 kHz with more power at the top (the modes),
   two phase realisations (fit / held out),
3. first-order reversal curves (Preisach weights, quasi-static),
4. decaying triangles (held-out check of the hysteresis),
5. the first period of the operating-kind record below played 20× slower (25 s): the same
   minor loops, measured quasi-statically, so that Γ̂ learns the operating kind's small-loop
   slope without leaning on Ĝ at high frequency,
6. an operating-kind record: a 1-1500 Hz multisine riding on a 2 Hz triangle of ±40 V (for
   the default range), periodic; the linear part is fitted on it through Γ̂,
7. another realisation of it, held out (per-band errors and W_m),
8. a high-frequency record: 300 lines from 300 Hz to 6 kHz (crest factor lowered, ±35 V
   peak, amplitudes rising with frequency) riding on a 2 Hz triangle of ±30 V, 100 periods
   of 1 s: where |G| is 1e-4-1e-5 (the family's modes, 1.5-5 kHz) the lines stand above the
   LVDT noise only after that much averaging,
9. another realisation of it (60 periods), held out: the mode search's check and W_m's lines
   above 300 Hz.

The fits, in order (``Identification.reasons`` says what was chosen and why):

* the output disturbance (:mod:`pms.identify.disturbance`: a step in the first rest, tones in
  the creep hold) is estimated and subtracted from the whole record;
* a first linear fit from u (biased by the minor loops; only a start), then the creep with
  2-6 pairs, the fewest whose held-out down-step error e_k is within 1.05× of the best in
  quadrature with the check's own noise part e_n (e_k² ≤ (1.05 e_best)² + e_n²);
* alternation (:mod:`pms.identify.joint`): Γ̂ on a fine grid (200 cells, 0.7 V for the
  default range) through a low-dimensional density (:mod:`pms.identify.density`: ≈ 370
  hat functions, fine in relay width near the diagonal, coarse away), by NNLS on the reversal
  curves read a group delay later and on the slowed operating record deconvolved by Ĝ below
  500 Hz (smoothness chosen on the held-out triangles and operating record), then G's
  structured parameters (τ, amplifier,
  mechanics, delay, extra modes; gain fixed to 1 so that Γ̂ carries it and a wrong local slope
  of Γ̂ is left as a residual) by weighted least squares on the lines of the periodic records
  through x = G_c Γ̂(u) (the operating record to 1 kHz, the small-signal multisine above,
  the high-frequency record from 300 Hz); the delay from a phase grid of 0-4 samples refined
  jointly, the modes (ζ ≤ 0.2, inside the lines' band) added one at a time, started on the
  highest peaks of |Y/(Ĝ X)| (each pinned to its peak while the rest settles, then freed) and
  kept while the held-out cost falls by more than 10 % *and* the mode stands on a peak of the
  data over the model without it (10 % and 4 standard errors), the delay grid run again after
  each; repeated while the held-out cost falls;
* the whole model is validated on the held-out triangles and the held-out operating record
  (NRMSE and the error's part below/above 50 Hz), and W_m(s) is built from the held-out
  relative error of the linear part (:func:`pms.identify.joint.uncertainty_weight`) at the
  lines from 1 Hz up, in windows of ±ζ of the identified mechanics; below the lowest line
  nothing measures it, and it is held at its value there down to 1 mHz.

The identified model has k_ev = 1 and Γ̂ carrying the static gain (the paper's convention).
One run is played, not one per experiment, so that the creep — whose slowest time constant is
about a minute — is divided out with the whole history known from the rest state at the first
sample (a rig should rest at ``u_min`` before the run).

Structures identified: input-side Preisach hysteresis followed by linear dynamics (creep pairs,
lag, amplifier, mechanics, up to two extra modes, a pure delay) and an additive output
disturbance (step, tones). Not identified: hysteresis in a feedback path (Bouc-Wen-like
structures), rate-dependent hysteresis, non-minimum-phase or non-unit-DC extra dynamics.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.optimize
import scipy.signal

from pms import _checks
from pms.errors import IdentificationError
from pms.identify import density as density_mod
from pms.identify import disturbance as disturbance_mod
from pms.identify import joint, signals
from pms.identify import preisach as preisach_mod
from pms.identify.creep import CreepFit, creep
from pms.identify.disturbance import OutputDisturbance
from pms.identify.linear import LinearFit, linear
from pms.identify.preisach import PreisachFit, nrmse, quasi_static_output
from pms.plant import PMSModel

__all__ = [
    "MAX_BENCH_TIME",
    "BandErrors",
    "Identification",
    "Plan",
    "band_errors",
    "identification_plan",
    "identify",
    "identify_model",
]

MAX_BENCH_TIME = 600.0  # s
#: Cells of the fine uniform grid the density basis lives on (0.7 V for a 140 V range).
DEFAULT_CELLS = 200
_SMOOTHNESS_GRID = (1e-4, 1e-3, 1e-2)
_OPERATING_WEIGHT = 6.0  # the operating kind weighs more than the reversal curves
#: The slow copy of the operating record plays this many times slower (≤ 75 Hz for 1.5 kHz).
SLOW_FACTOR = 20
#: Creep pairs: the fewest whose held-out error e_k is within this factor of the best (a pair
#: too few leaves a slow drift that biases Γ̂'s offset by 0.2 µm on two_modes_disturbed), in
#: quadrature with the part e_n of the held-out error that the measured sensor noise makes by
#: itself: e_k² ≤ (slack · e_best)² + e_n². The held-out error's parts (misfit, noise) add in
#: quadrature, so a pair more is needed when it removes more misfit than the check's noise
#: can hide. (It was "within 1.05× of the best + 0.002 %": an absolute floor added linearly,
#: unrelated to the record's noise, let 2 pairs through on held-out seed 113, whose stage has 3:
#: 0.0256 % against 0.0232 % then, under a floor of the held-out check's own bias.)
_CREEP_SLACK = 1.05
_FAST_ROWS = False
_WM_MARGIN = 1.5
#: W_m's windows hold this many held-out lines at least: below ~30 Hz a ±30 % window holds one
#: to three odd-Hz lines, whose complex mean is Γ̂'s error at each (its intermodulation of the
#: triangle and the multisine), not G's, which is smooth there (paper_like: 4.6 % at 10 Hz
#: for a true 0.013 %)
_WM_LINES = 15
#: ... over ±ζ_m in frequency, the identified mechanics' damping (on 60 points to 2 kHz), at
#: most ±15 %: the error's bump at a misfit resonance is as wide as the resonance, ±ζ_m
#: (±30 %: held-out seed 100, noise seed 1, W_m 0.28 % at 920 Hz under a true 0.30 %; ±15 %:
#: tuning seed 1, ζ_m 0.069, W_m 0.317 % at 815 Hz under a true 0.329 %); where the
#: high-frequency record's lines are 1 % apart a window still holds 14 or more
_WM_WINDOW = 1.15
#: W_m is held flat from here (Hz) up to its lowest held-out line (1 Hz), not extrapolated
#: by its rational: held-out seed 101's W_m fell 2.5× under the true creep error at 1 mHz.
_WM_F_MIN = 1e-3
#: The operating records' lines up to here, the small-signal multisine's above (its lines
#: stand higher above the noise where |G| falls).
_SPLIT_HZ = 1000.0  # Γ̂ also on the fast operating record deconvolved by Ĝ
_ORDER = (
    "creep",
    "multisine",
    "forc",
    "triangles",
    "operating_slow",
    "operating",
    "operating_check",
    "hf",
    "hf_check",
)
#: The high-frequency records (``hf``/``hf_check``): a low-crest multisine of 300 log-spaced
#: lines from _HF_LO to _HF_HI Hz riding on a 2 Hz triangle, many periods (the lines at 1-6 kHz
#: stand above the LVDT noise only after averaging: |G| is ~1e-5 at 4 kHz above a 1.8 kHz mode).
_HF_LO, _HF_HI = 300.0, 6000.0
#: Which periodic records the linear part is fitted on and held out on, and in which band:
#: the operating record to _SPLIT_HZ, the small-signal multisine above it, the
#: high-frequency records from _HF_LO to their top.
_FIT_PARTS = (
    ("operating", "fit", 0.0, _SPLIT_HZ),
    ("multisine", "fit", _SPLIT_HZ, 6e3),
    ("hf", "fit", _HF_LO, 1.05 * _HF_HI),
)
_VAL_PARTS = (
    ("operating_check", "fit", 0.0, _SPLIT_HZ),
    ("multisine", "validate", _SPLIT_HZ, 6e3),
    ("hf_check", "fit", _HF_LO, 1.05 * _HF_HI),
)


@dataclass(frozen=True)
class Plan:
    """The concatenated input and where each experiment sits in it (sample offsets)."""

    u: np.ndarray
    fs: float
    u_min: float
    u_max: float
    experiments: dict[str, signals.Experiment]
    offsets: dict[str, int]

    @property
    def duration(self) -> float:
        return self.u.size / self.fs

    def part(self, name: str, x: np.ndarray, which: str = "all") -> np.ndarray:
        """The samples of experiment ``name`` in a record x aligned with ``u``; ``which`` is
        'all', 'fit' or 'validate'."""
        e, o = self.experiments[name], self.offsets[name]
        if which == "all":
            return x[o : o + e.u.size]
        s = getattr(e, which)
        return x[o + s.start : o + s.stop]


def _link(a: float, b: float, fs: float, speed: float) -> np.ndarray:
    n = max(2, int(np.ceil(np.pi * abs(b - a) / (2 * speed) * fs)))
    return signals._cosine_move(a, b, n)


def identification_plan(
    fs: float,
    *,
    u_min: float,
    u_max: float,
    creep_hold: float = 120.0,
    creep_back: float = 50.0,
    multisine_periods: int = 12,
    multisine_amplitude: float | None = None,
    forc: int = 40,
    speed: float | None = None,
    operating_periods: int = 8,
    check_periods: int = 4,
    hf_periods: int = 100,
    hf_check_periods: int = 60,
) -> Plan:
    """The experiment sequence of :func:`identify_model` for a rig with range [u_min, u_max].

    ``creep_hold``/``creep_back``: step holds (s); ``multisine_periods`` of 1 s (2 Hz – 6 kHz,
    line amplitudes rising above 300 Hz, peak ``multisine_amplitude`` V, default 10 % of the
    range, about mid-range); ``forc`` reversal curves; quasi-static peak slew ``speed`` V/s
    (default: the range per second); ``operating_periods`` s of the operating-kind signal
    (:func:`signals.operating`: ±40 % of the half-range triangle at 2 Hz plus a 1-1500 Hz
    multisine) that the linear part and Γ̂ are fitted on jointly, and ``check_periods`` s of
    another realisation that is only validated on; ``hf_periods`` and ``hf_check_periods`` s of
    the high-frequency records (300 lines from 300 Hz to 6 kHz, crest factor lowered, peak
    25 % of the range, on a ±21 % triangle at 2 Hz; fitted / held out): the modes of the
    family (1.5-5 kHz) and W_m's lines above 1 kHz. Raises ValueError over 10 minutes.
    """
    signals.check_range(u_min, u_max)
    fs = _checks.positive("fs", fs)
    span = u_max - u_min
    speed = span if speed is None else _checks.positive("speed", speed)
    amp = 0.1 * span if multisine_amplitude is None else multisine_amplitude
    ex = {}
    ex["creep"] = signals.creep_step(
        fs, u_min=u_min, u_max=u_max, hold=creep_hold, hold_back=creep_back
    )
    ex["multisine"] = signals.multisine(
        fs,
        u_min=u_min,
        u_max=u_max,
        amplitude=amp,
        periods=multisine_periods,
        u_start=u_min,
        f_max=min(6000.0, 0.45 * fs),
        tilt=1.0,
    )
    ex["forc"] = signals.reversal_sequence(
        fs,
        signals.forc_levels(u_min, u_max, forc),
        u_min=u_min,
        u_max=u_max,
        speed=speed,
        name="forc",
    )
    ex["triangles"] = signals.reversal_sequence(
        fs,
        signals.decaying_levels(u_min, u_max),
        u_min=u_min,
        u_max=u_max,
        speed=speed,
        name="triangles",
    )
    op = {"triangle": 0.2857 * span, "amplitude": 0.0571 * span}
    ex["operating"] = signals.operating(
        fs, u_min=u_min, u_max=u_max, periods=operating_periods, seed=10, **op
    )
    ex["operating_check"] = signals.operating(
        fs, u_min=u_min, u_max=u_max, periods=check_periods, seed=11, **op
    )
    hf = {
        "triangle": 0.2143 * span,
        "amplitude": 0.25 * span,
        "f_min": _HF_LO,
        "f_max": _HF_HI,
        "lines": 300,
        "tilt": 1.0,
        "crest": 100,
    }
    ex["hf"] = signals.operating(fs, u_min=u_min, u_max=u_max, periods=hf_periods, seed=12, **hf)
    ex["hf_check"] = signals.operating(
        fs, u_min=u_min, u_max=u_max, periods=hf_check_periods, seed=13, **hf
    )
    # the fitted operating record's move and first (transient) period, SLOW_FACTOR times slower: the same
    # minor loops, measured quasi-statically (Γ̂ without leaning on Ĝ at high frequency)
    fast = ex["operating"]
    head = dataclasses.replace(fast, u=fast.u[: fast.info["start"]])
    ex["operating_slow"] = signals.stretched(head, SLOW_FACTOR, name="operating_slow")
    parts, offsets, pos = [], {}, 0
    last = u_min
    for name in _ORDER:
        e = ex[name]
        if e.u[0] != last:
            link = _link(last, e.u[0], fs, speed)
            parts.append(link)
            pos += link.size
        offsets[name] = pos
        parts.append(e.u)
        pos += e.u.size
        last = e.u[-1]
    u = np.concatenate(parts)
    plan = Plan(u, fs, float(u_min), float(u_max), ex, offsets)
    if plan.duration > MAX_BENCH_TIME:
        raise ValueError(
            f"the plan takes {plan.duration:.0f} s of bench time, over "
            f"{MAX_BENCH_TIME:.0f} s; shorten the creep holds"
        )
    return plan


@dataclass(frozen=True)
class BandErrors:
    """Errors of the whole model on a held-out operating-kind record (its steady periods).

    ``nrmse``: RMS(y_model − y) / span of y; ``low``/``high``: RMS of the error's part below /
    above ``f_split`` Hz over the RMS of y's part there (relative, not of the span)."""

    nrmse: float
    low: float
    high: float
    f_split: float = 50.0


@dataclass(frozen=True)
class Identification:
    """Everything :func:`identify` found: the model, each fit, the data, the errors.

    ``W_m``: a stable minimum-phase ``control.TransferFunction`` bounding the relative error
    of the linear part |Ĝ/G − 1| (envelope × margin of the held-out residuals), with
    ``W_m_grid``/``W_m_envelope`` the frequencies (Hz, from 1 mHz) and the envelope it was
    fitted to (below the lowest held-out line, ``error_lines[0].min()``, held, not measured)
    and ``error_lines`` the held-out lines (f Hz, relative error, its noise part).
    ``operating`` the per-band errors on the held-out operating-kind record; ``reasons`` why
    each order (delay, modes, creep pairs, cells, smoothness) was chosen.
    """

    model: object  # pms.PMSModel
    linear: LinearFit
    linear_from_u: LinearFit
    creep: CreepFit
    preisach: PreisachFit
    plan: Plan
    y: np.ndarray
    noise_rms: float
    model_error: float  # end-to-end NRMSE on the held-out triangles
    y_model: np.ndarray
    compute_time: float
    fast: joint.FastFit | None = None
    W_m: object = None  # control.TransferFunction
    W_m_grid: np.ndarray | None = None
    W_m_envelope: np.ndarray | None = None
    error_lines: tuple | None = None
    operating: BandErrors | None = None
    disturbance: OutputDisturbance | None = None
    reasons: tuple[str, ...] = ()
    iterations: tuple[float, ...] = ()

    def W_m_at(self, f) -> np.ndarray:
        """|W_m(j2πf)| at f Hz."""
        f = np.atleast_1d(np.asarray(f, float))
        return np.abs(np.array([complex(self.W_m(2j * np.pi * v)) for v in f]))

    def summary(self) -> str:
        m, cf, pf = self.model, self.creep, self.preisach
        hz = 1 / (2 * np.pi)
        fs = self.plan.fs
        lines = [
            (
                f"bench time {self.plan.duration:.1f} s at {fs:g} Hz, "
                f"compute {self.compute_time:.1f} s"
            ),
            (
                f"delay:      {m.delay * 1e6:.1f} µs = {m.delay * fs:.2f} samples "
                f"(fitted jointly with G on the operating-kind and small-signal lines)"
            ),
            (
                f"electric:   tau = {m.tau * 1e3:.4f} ms, amplifier {m.amp_wn * hz:.2f} Hz "
                f"(zeta {m.amp_zeta:.4f})"
            ),
            f"mechanical: {m.mech_wn * hz:.2f} Hz (zeta {m.mech_zeta:.4f})",
            "extra modes: "
            + (
                ", ".join(f"{w * hz:.1f} Hz (zeta {z:.4f})" for w, z in m.extra_modes)
                if m.extra_modes
                else "none"
            ),
            "creep zeros " + ", ".join(f"{z:.4g}" for z in m.creep_zeros) + " rad/s",
            "creep poles "
            + ", ".join(f"{p:.4g}" for p in m.creep_poles)
            + f" rad/s ({len(m.creep_poles)} pairs, DC gain {cf.dc_gain:.4f})",
            (
                f"  step response error: fit {100 * cf.fit_error:.3f} %, held out "
                f"{100 * cf.validation_error:.3f} % of the step"
            ),
            (
                f"hysteresis: {m.hysteresis.n} cells over [{m.u_min:g}, {m.u_max:g}] V, output "
                f"{m.hysteresis.output_range[0]:.3f} … {m.hysteresis.output_range[1]:.3f} µm, "
                f"smoothness {pf.smoothness:g}"
            ),
            f"  NRMSE: fit {100 * pf.fit_error:.3f} %, held out {100 * pf.validation_error:.3f} %",
            f"whole model on held-out triangles: NRMSE {100 * self.model_error:.3f} %",
        ]
        if self.operating is not None:
            o = self.operating
            lines.append(
                f"whole model on the held-out operating-kind record: NRMSE {100 * o.nrmse:.3f} % "
                f"of the span; error below {o.f_split:g} Hz {100 * o.low:.2f} %, above "
                f"{100 * o.high:.2f} % of y's RMS there"
            )
        if self.W_m is not None:
            fq = np.array([10.0, 100.0, 500.0, 1000.0, 2000.0])
            lines.append(
                "W_m (bound on |Ĝ/G − 1|): "
                + ", ".join(f"{100 * v:.2f} % at {f:g} Hz" for f, v in zip(fq, self.W_m_at(fq)))
            )
        if self.disturbance is not None:
            lines.append(f"output disturbance: {self.disturbance.describe()} (removed)")
        lines.append(f"sensor noise {self.noise_rms:.4g} µm RMS")
        if self.reasons:
            lines.append("why:")
            lines += [f"  {r}" for r in self.reasons]
        return "\n".join(lines)


def _noise_rms(y_hold: np.ndarray, fs: float) -> float:
    """Sensor noise from a held (static) output: the mean PSD well above the creep and the
    dynamics' transients (Welch, median average against stray lines), as white noise."""
    nper = min(4096, y_hold.size // 8)
    if nper < 64:
        return float("nan")
    f, P = scipy.signal.welch(y_hold, fs, nperseg=nper, average="median")
    band = (f >= 0.05 * fs) & (f <= 0.45 * fs)
    return float(np.sqrt(np.mean(P[band]) * fs / 2))


def identify(
    run: Callable[[np.ndarray], np.ndarray],
    fs: float,
    *,
    u_min: float,
    u_max: float,
    n: int | None = None,
    pairs: int | None = None,
    smoothness: float | None = None,
    plan: Plan | None = None,
) -> Identification:
    """Play the identification plan on ``run`` and fit the whole model (see module docs).

    ``n`` cells of Γ̂'s uniform grid (default 200), ``pairs`` creep pairs (default: chosen 2-6 on the
    held-out down-step), ``smoothness`` of the density (default: chosen by held-out error).
    ``plan`` defaults to :func:`identification_plan` (fs, u_min, u_max).
    """
    fs = _checks.positive("fs", fs)
    signals.check_range(u_min, u_max)
    if plan is None:
        plan = identification_plan(fs, u_min=u_min, u_max=u_max)
    elif plan.fs != fs or plan.u_min != u_min or plan.u_max != u_max:
        raise ValueError("the plan was made for another fs or input range")
    y = run(plan.u.copy())
    y = _checks.as_signal("measured y from run", y, min_len=1)
    if y.size != plan.u.size:
        raise ValueError(f"run returned {y.size} samples for an input of {plan.u.size}")
    return fit_recording(plan, y, n=n, pairs=pairs, smoothness=smoothness, model_cls=PMSModel)


def _period_info(plan: Plan, name: str, which: str):
    """(start sample, samples per period, steady periods) of a periodic experiment part."""
    e, o = plan.experiments[name], plan.offsets[name]
    n_per = round(e.info["period"] * plan.fs)
    s = getattr(e, which)
    periods = (s.stop - s.start) // n_per
    return o + s.start, n_per, periods


def _excited(plan: Plan):
    return lambda name: plan.experiments[name].info["freqs"]


def _as_linear_fit(p: dict, template: LinearFit) -> LinearFit:
    return dataclasses.replace(
        template,
        tau=p["tau"],
        amp_wn=p["amp_wn"],
        amp_zeta=p["amp_zeta"],
        mech_wn=p["mech_wn"],
        mech_zeta=p["mech_zeta"],
        gain=1.0,
    )


def _delay_td(p: dict, fs: float) -> float:
    """Group delay at low frequency of G_f (s), half a sample of the ZOH included."""
    td = p["tau"] + 2 * p["amp_zeta"] / p["amp_wn"] + 2 * p["mech_zeta"] / p["mech_wn"]
    td += sum(2 * z / w for w, z in p.get("modes", ()))
    return float(np.clip(td + p.get("delay", 0.0), 0.0, 5e-3)) + 0.5 / fs


def _deconvolved(plan, y_c, x_g, name, which, p, f_deconv):
    """The Γ output over one steady period of a periodic experiment: Y/G_f at the strong lines
    below f_deconv, Γ̂'s own spectrum elsewhere (period mean of the record)."""
    fs = plan.fs
    a, n_per, periods = _period_info(plan, name, which)
    ys = y_c[a : a + periods * n_per].reshape(periods, n_per).mean(axis=0)
    xs = x_g[a : a + periods * n_per].reshape(periods, n_per).mean(axis=0)
    Y, X = np.fft.rfft(ys), np.fft.rfft(xs)
    f = np.fft.rfftfreq(n_per, 1 / fs)
    strong = np.abs(X) > 1e-3 * np.abs(X[1:]).max()
    use = strong & (f <= f_deconv) & (f > 0)
    G = joint.fast_response(p, f[use], fs)
    ok = np.abs(G) > 0.02  # noise amplified at most 50×
    use[np.flatnonzero(use)[~ok]] = False
    G = G[ok]
    V = X.copy()
    V[use] = Y[use] / G
    V[0] = Y[0]
    return a, n_per, np.fft.irfft(V, n_per)


@dataclass
class _Rows:
    """Regression rows of one experiment for Γ̂: the sample indices (absolute), the columns
    [Γ_k(u), 1] of the density basis and the offset there (fresh operator from the experiment's
    start) and their Gram matrix, all computed once; the target is set per alternation."""

    idx: np.ndarray
    cols: np.ndarray
    gram: np.ndarray
    weight: float = 1.0


def _deconvolved_record(y_c, a, b, p, fs, f_max=500.0, pad=4000):
    """y_c[a:b] deconvolved by G_f (FFT division up to ``f_max``, nothing kept above) over a
    segment padded by ``pad`` neighbouring samples each side (the circular wrap stays in the
    pads). The straight line through the segment's ends is taken out first and put back read
    the DC group delay later (the exact inverse of G_f on a ramp).

    For the slow copy of the operating record (lines ≤ 75 Hz): 500 Hz keeps the corners of
    Γ's output at the reversals (target error 7 nm RMS noise-free on narrow_density) without
    amplifying the sensor noise where |G_f| falls (to 2 kHz the noise reaches 1 µm RMS)."""
    lo, hi = max(0, a - pad), min(y_c.size, b + pad)
    seg = np.asarray(y_c[lo:hi], float)
    t = np.arange(seg.size)
    slope = (seg[-1] - seg[0]) / (seg.size - 1)
    line = seg[0] + slope * t
    F = np.fft.rfft(seg - line)
    f = np.fft.rfftfreq(seg.size, 1.0 / fs)
    use = f <= f_max
    V = np.zeros_like(F)
    V[use] = F[use] / joint.fast_response(p, f[use], fs)
    v = np.fft.irfft(V, seg.size) + line + slope * _delay_td(p, fs) * fs
    return v[a - lo : b - lo]


def _rows(basis, u, start, stop, per_cell, keep_from=None, weight=1.0) -> _Rows:
    """Rows of a fresh operator on u[start:stop]: turning points plus ``per_cell`` samples per
    grid cell crossed (exact for a rate-independent operator); those before the absolute
    sample ``keep_from`` only set the memory."""
    uu = u[start:stop]
    idx = preisach_mod.select_rows(uu, basis.n, basis.u_min, basis.u_max, per_cell)
    cols = basis.columns(uu[idx])
    idx = idx + start
    if keep_from is not None:
        ok = idx >= keep_from
        idx, cols = idx[ok], cols[ok]
    cols = np.hstack([cols, np.ones((idx.size, 1))])
    return _Rows(idx, cols, weight**2 * (cols.T @ cols), weight)


def _solve_weights(blocks, basis, smoothness, LtL, scale):
    """NNLS of [C, ±1; λL] θ = [v; 0] over stacked row blocks ((rows, target) pairs) through
    the Gram matrix and its Cholesky factor, so the solve is K × K however many rows
    (λ = ``smoothness`` × ``scale``, the RMS column norm). Returns (Γ̂, θ, offset)."""
    m = basis.size
    G = sum(r.gram for r, _ in blocks)
    g = sum(r.weight**2 * (r.cols.T @ t) for r, t in blocks)
    # the offset as the difference of two non-negative columns
    Gm = np.zeros((m + 2, m + 2))
    Gm[: m + 1, : m + 1] = G
    Gm[m + 1, :m] = Gm[:m, m + 1] = -G[m, :m]
    Gm[m + 1, m + 1] = G[m, m]
    Gm[m, m + 1] = Gm[m + 1, m] = -G[m, m]
    Gm[:m, :m] += (smoothness * scale) ** 2 * LtL
    gv = np.r_[g, -g[m]]
    Gm[np.diag_indices_from(Gm)] += 1e-10 * np.trace(Gm) / Gm.shape[0]
    R = scipy.linalg.cholesky(Gm)
    rhs = scipy.linalg.solve_triangular(R, gv, trans="T")
    sol, _ = scipy.optimize.nnls(R, rhs, maxiter=50 * (m + 2))
    theta, offset = sol[:m], float(sol[m] - sol[m + 1])
    return basis.operator(theta, offset), theta, offset


def fit_recording(
    plan: Plan,
    y: np.ndarray,
    *,
    n: int | None = None,
    pairs: int | None = None,
    smoothness: float | None = None,
    model_cls=None,
    iterations: int = 4,
) -> Identification:
    """The fits of :func:`identify` on a record ``y`` of the plan's input (see module docs)."""
    if model_cls is None:
        model_cls = PMSModel
    t0 = time.perf_counter()
    fs, u = plan.fs, plan.u
    y = _checks.as_signal("y", y, min_len=u.size)
    if y.size != u.size:
        raise ValueError(f"y has {y.size} samples, the plan's input {u.size}")
    n = DEFAULT_CELLS if n is None else int(n)
    if n < 8:
        raise ValueError(f"n must be at least 8 cells, got {n}")
    reasons: list[str] = []
    u_min, u_max = plan.u_min, plan.u_max

    # Sensor noise and output disturbance from the still parts of the creep experiment.
    hold = plan.part("creep", y, "fit")
    noise = _noise_rms(hold[2 * hold.size // 3 :], fs)
    ce, co = plan.experiments["creep"], plan.offsets["creep"]
    dist = disturbance_mod.estimate(
        y,
        fs,
        rest=slice(co + round(0.004 * fs), co + ce.info["pre"] - round(0.002 * fs)),
        hold=slice(co + ce.info["pre"] + round(2 * fs), co + ce.fit.stop),
        noise_rms=noise if np.isfinite(noise) else 0.01,
    )
    y_raw = y
    y = y - dist.signal(y.size, fs)
    reasons.append(f"output disturbance: {dist.describe()}")

    ms = plan.experiments["multisine"]
    per, lines = ms.info["period"], ms.info["freqs"]

    def lin(x, creep_fit):
        c = None if creep_fit is None else (creep_fit.zeros, creep_fit.poles)
        return linear(
            plan.part("multisine", x, "fit"),
            plan.part("multisine", y, "fit"),
            fs,
            period=per,
            lines=lines,
            creep=c,
            f_max=2000.0,
            validation=(
                plan.part("multisine", x, "validate"),
                plan.part("multisine", y, "validate"),
            ),
        )

    def cr(dyn, k):
        return creep(
            plan.part("creep", u),
            plan.part("creep", y),
            fs,
            pairs=k,
            dynamics=dyn,
            noise_rms=noise if np.isfinite(noise) else None,
        )

    _fq = _excited(plan)

    def spectra(parts, x):
        """The averaged line spectra of x (model input) and y on each part, with its band."""
        return [
            (
                joint.periodic_spectra(
                    x, y, *_period_info(plan, nm, wh), f_max=hi, fs=fs, lines=_fq(nm)
                ),
                lo,
                hi,
            )
            for nm, wh, lo, hi in parts
        ]

    # 1. a start: the linear part from u (biased by the minor loops), creep pairs by order
    lin0 = lin(u, None)
    if pairs is None:
        tried = []
        for k in range(2, 7):
            try:
                tried.append((k, cr(lin0, k)))
            except IdentificationError:
                continue
        if not tried:
            c1 = cr(lin0, 3)  # raises the reason
        best = min(v.validation_error for _, v in tried)
        e_n = max((v.validation_noise for _, v in tried), default=0.0)
        e_n = e_n if np.isfinite(e_n) else 0.0
        limit = float(np.hypot(_CREEP_SLACK * best, e_n))
        k1, c1 = next((k, v) for k, v in tried if v.validation_error <= limit)
        reasons.append(
            f"creep: {k1} pairs, the fewest whose held-out down-step error "
            f"({100 * c1.validation_error:.4f} %) is within {_CREEP_SLACK:g}× of the best in "
            f"quadrature with the check's noise part {100 * e_n:.4f} % (≤ {100 * limit:.4f} %; "
            + ", ".join(f"{k}: {100 * v.validation_error:.4f} %" for k, v in tried)
            + ")"
        )
    else:
        c1 = cr(lin0, int(pairs))
        reasons.append(f"creep: {int(pairs)} pairs (given)")
    creep_zp = (c1.zeros, c1.poles)
    y_c, _ = quasi_static_output(y, fs, creep=c1)  # y with the creep divided out, from rest

    o_f, o_t = plan.offsets["forc"], plan.offsets["triangles"]
    n_f, n_t = plan.experiments["forc"].u.size, plan.experiments["triangles"].u.size
    idx_all = np.arange(u.size)
    basis = density_mod.DensityBasis.make(n, u_min, u_max)
    L = basis.penalty()
    LtL = L.T @ L
    # The rows and their basis columns depend on u only: computed once. Quasi-static reversal
    # curves (fit) and decaying triangles (held out); one steady period of each operating
    # record, its memory set by the record from its start (weighted up: the operating kind).
    qs_fit = _rows(basis, u, o_f, o_f + n_f, 2)
    qs_val = _rows(basis, u, o_t, o_t + n_t, 2)
    per_rows = {}
    for name in ("operating", "operating_check"):
        a0, n_per, _ = _period_info(plan, name, "fit")
        per_rows[name] = _rows(
            basis, u, plan.offsets[name], a0 + n_per, 1, keep_from=a0, weight=_OPERATING_WEIGHT
        )

    o_s, n_s = plan.offsets["operating_slow"], plan.experiments["operating_slow"].u.size
    slow_rows = _rows(basis, u, o_s, o_s + n_s, 1, weight=_OPERATING_WEIGHT)

    def slow_target(p):
        v = _deconvolved_record(y_c, o_s, o_s + n_s, p, fs)
        return v[slow_rows.idx - o_s]

    # λ relative to the RMS column norm of the reversal-curve rows (dimensionless smoothness)
    col_scale = float(np.sqrt(np.mean(np.diag(qs_fit.gram)[:-1])))

    def qs_target(r, p):
        return np.interp(r.idx + _delay_td(p, fs) * fs, idx_all, y_c)

    def periodic_target(name, p, x_g):
        a0, _, v = _deconvolved(plan, y_c, x_g, name, "fit", p, 1000.0)
        return v[per_rows[name].idx - a0]

    def gamma(H):
        H = H.copy()
        H.reset()
        return H.apply(u)

    p = {
        "tau": lin0.tau,
        "amp_wn": lin0.amp_wn,
        "amp_zeta": lin0.amp_zeta,
        "mech_wn": lin0.mech_wn,
        "mech_zeta": lin0.mech_zeta,
        "modes": (),
        "delay": 0.0,
    }
    lam_grid = _SMOOTHNESS_GRID if smoothness is None else (float(smoothness),)
    H = None
    ff = None
    history = []
    H_prev = best_prev = None
    for it in range(iterations + 1):
        # Γ̂ with G_f fixed: quasi-static reversal curves (+ deconvolved periodic records)
        fit_blocks = [(qs_fit, qs_target(qs_fit, p))]
        val_blocks = [(qs_val, qs_target(qs_val, p))]
        if H is not None:  # Ĝ from the joint fit now (the first, from u, is only a start)
            fit_blocks.append((slow_rows, slow_target(p)))
            xg = gamma(H)
            if _FAST_ROWS:
                fit_blocks.append((per_rows["operating"], periodic_target("operating", p, xg)))
            r = per_rows["operating_check"]
            val_blocks.append((r, periodic_target("operating_check", p, xg)))
        best = None
        for lam in lam_grid if (it == 0 or it == iterations) else (best_lam,):  # noqa: F821
            Hc, theta, off = _solve_weights(fit_blocks, basis, lam, LtL, col_scale)
            th = np.r_[theta, off]
            ve = np.sqrt(
                np.mean(
                    np.concatenate([(r.weight * (r.cols @ th - t)) ** 2 for r, t in val_blocks])
                )
            )
            if best is None or ve < best[0]:
                best = (ve, lam, Hc)
        _, best_lam, H = best
        # G_f with Γ̂ fixed: both periodic experiments, through Γ̂ and the creep
        x = joint.creep_filter(gamma(H), *creep_zp, fs)
        # the operating record to its band's top, the small-signal multisine above it
        specs = spectra(_FIT_PARTS, x)
        vspecs = spectra(_VAL_PARTS, x)
        paper = PMSModel.paper()
        starts = [
            {k: getattr(paper, k) for k in ("tau", "amp_wn", "amp_zeta", "mech_wn", "mech_zeta")}
        ]
        ff_new, why = joint.fit_fast(
            specs, vspecs, fs, p, select=(it == 0), extra_starts=starts if it == 0 else ()
        )
        if it == 0:
            reasons += why
        elif ff_new.validation_cost >= history[-1]:
            # the alternation stopped improving on held-out data: keep the previous pair
            H, best = H_prev, best_prev
            best_lam = best[1]
            reasons.append(f"alternation stopped after {it} rounds (held-out cost rose)")
            break
        ff = ff_new
        p = ff.params
        history.append(ff.validation_cost)
        H_prev, best_prev = H, best
    p, renamed = joint.canonical_sections(p)
    if renamed:
        ff = dataclasses.replace(ff, params=p)
        hz = 1 / (2 * np.pi)
        reasons.append(
            "second-order sections renamed (the same G): amplifier the most damped "
            f"({p['amp_wn'] * hz:.0f} Hz, zeta {p['amp_zeta']:.3f}), mechanics the lowest of "
            f"the rest ({p['mech_wn'] * hz:.0f} Hz), extra modes "
            + (", ".join(f"{w * hz:.0f} Hz" for w, _ in p["modes"]) or "none")
        )
    reasons.append(
        f"smoothness {best_lam:g}: the least held-out error of {lam_grid} (triangles and the "
        "held-out operating record, deconvolved)"
    )
    reasons.append(
        f"cells: {n} over the range ({(u_max - u_min) / n:.2f} V each), linear inside a cell"
    )
    reasons.append(
        "joint fit: held-out weighted cost per alternation "
        + " → ".join(f"{v:.3g}" for v in history)
    )

    model = model_cls(
        tau=p["tau"],
        amp_wn=p["amp_wn"],
        amp_zeta=p["amp_zeta"],
        mech_wn=p["mech_wn"],
        mech_zeta=p["mech_zeta"],
        gain=1.0,
        creep_zeros=tuple(c1.zeros),
        creep_poles=tuple(c1.poles),
        hysteresis=H,
        u_min=u_min,
        u_max=u_max,
        noise_rms=noise if np.isfinite(noise) else 0.0,
        delay=max(0.0, p["delay"]),
        extra_modes=tuple(p["modes"]),
    )
    y_model = model.simulate(u, fs)
    err = nrmse(y_model[o_t : o_t + n_t], y[o_t : o_t + n_t])
    # Held-out operating-kind record: per band
    a, n_per, periods = _period_info(plan, "operating_check", "fit")
    seg = slice(a, a + periods * n_per)
    band = band_errors(y_model[seg], y[seg], fs)
    # W_m from the held-out lines (the operating check and the second multisine realisation)
    x = joint.creep_filter(gamma(H), *creep_zp, fs)
    vspecs = spectra(_VAL_PARTS, x)
    fl, ec, sl = joint.relative_error_lines(vspecs, p, fs, f_hi=2500.0, complex_error=True)
    wm_window = 1.0 + float(np.clip(p["mech_zeta"], 0.03, _WM_WINDOW - 1.0))
    el = np.abs(ec)
    W, grid, env = joint.uncertainty_weight(
        fl,
        ec,
        sl,
        margin=_WM_MARGIN,
        window=wm_window,
        spread=2.0,
        grid_top=1.0,
        min_lines=_WM_LINES,
        points=60,
        f_min=_WM_F_MIN,
    )
    reasons.append(
        f"W_m: {_WM_MARGIN:g} × (|complex mean| + 2 standard errors) over "
        f"±{100 * (wm_window - 1):.1f} % in frequency (ζ of the mechanics) "
        f"(≥ {_WM_LINES} lines) of the held-out relative error Y/(Ĝ X̂) − 1, ≥ 0.2 %, held at "
        f"its value at the lowest line ({fl.min():.3g} Hz) down to {_WM_F_MIN:g} Hz (not "
        "measured there), fitted by a stable minimum-phase "
        f"lead/lag of order {len(W.den[0][0]) - 1} and scaled to bound every grid point to 2 kHz"
    )
    pf = PreisachFit(H, float("nan"), float(best[0] / np.ptp(y[o_t : o_t + n_t])), best_lam, 0)
    pf = dataclasses.replace(pf, fit_error=err)
    # the linear fit's own error account: RMS relative error at the lines up to 1 kHz
    fit_specs = spectra(_FIT_PARTS, x)
    _, efit, _ = joint.relative_error_lines(fit_specs, p, fs, f_hi=1000.0)
    lin_final = dataclasses.replace(
        _as_linear_fit(p, lin0),
        fit_error=float(np.sqrt(np.mean(efit**2))),
        validation_error=float(np.sqrt(np.mean(el[fl <= 1000.0] ** 2))),
    )
    return Identification(
        model,
        lin_final,
        lin0,
        c1,
        pf,
        plan,
        y_raw,
        noise,
        err,
        y_model,
        time.perf_counter() - t0,
        fast=ff,
        W_m=W,
        W_m_grid=grid,
        W_m_envelope=env,
        error_lines=(fl, el, sl),
        operating=band,
        disturbance=dist,
        reasons=tuple(reasons),
        iterations=tuple(history),
    )


def band_errors(y_model, y, fs: float, f_split: float = 50.0) -> BandErrors:
    """NRMSE of y_model against y and the relative error below/above ``f_split`` Hz."""
    y_model, y = np.asarray(y_model, float), np.asarray(y, float)
    e = y_model - y
    E, Yf = np.fft.rfft(e), np.fft.rfft(y - y.mean())
    f = np.fft.rfftfreq(y.size, 1 / fs)
    lo, hi = (f > 0) & (f < f_split), f >= f_split

    def rel(m):
        return float(np.sqrt(np.sum(np.abs(E[m]) ** 2) / np.sum(np.abs(Yf[m]) ** 2)))

    return BandErrors(nrmse(y_model, y), rel(lo), rel(hi), f_split)


def identify_model(
    run: Callable[[np.ndarray], np.ndarray], fs: float, *, u_min: float, u_max: float, **kw
):
    """The identified ``pms.PMSModel`` of the bench behind ``run`` (see :func:`identify`)."""
    return identify(run, fs, u_min=u_min, u_max=u_max, **kw).model
