"""The paper's experiments (§5.3) and the bench they run on.

Scenarios (reference r in µm; scored over the settled second half of the run, with the bench's
LVDT noise on the measurement):

- ``square20``: a 20 Hz square between 20 and 60 µm (through F), starting on the low level;
- ``sine600``: a 600 Hz sine of 10 µm amplitude about 40 µm. The run starts from rest with a
  smooth lead-in (the offset rises to 40 µm along a Gaussian edge in 12 ms, then the sine
  fades in along another in 12 ms, :func:`smooth_edge`) so that the start-up asks the
  feed-forward for nothing above ~2 kHz, where its inverse has gains of 10⁴ and more; the
  scored second half is the pure sine.

The bench is not the design model: ``default_bench()`` is the paper's plant with a few per cent
moved on every part (documented there) and its own noise seed. A new scenario is one entry of
:data:`SCENARIOS` (its reference in :meth:`Scenario.reference`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from typing import Any

import numpy as np
from scipy.special import ndtr

from pms.hysteresis import Preisach
from pms.plant import PMSModel
from pms.simulate import ClosedLoopResult

__all__ = [
    "BENCH_PERTURBATION",
    "CONTROLLERS",
    "PAPER_RMS_UM",
    "REFERENCE_TAIL",
    "Scenario",
    "default_bench",
    "score",
]

#: The paper's reported RMS errors for its composite controller (µm).
PAPER_RMS_UM = {"square20": 0.19, "sine600": 0.78}


#: Samples of reference generated past the end of each run (for the preview).
REFERENCE_TAIL = 256


#: Controllers compared, in table order.
CONTROLLERS = (
    "feedforward",
    "feedback",
    "pid_notch",
    "composite",
    "composite_inner",
    "composite_ref",
    "composite_inner_ref",
)


#: Width σ (s) of the Gaussian edges of the sine's lead-in (each takes 12 σ = 12 ms).
LEAD_IN_SIGMA_S = 1.0e-3


def smooth_edge(t: np.ndarray, t0: float, sigma: float = LEAD_IN_SIGMA_S) -> np.ndarray:
    """0 before t0, 1 after t0 + 12 σ: a Gaussian CDF centred at t0 + 6 σ, shifted and scaled
    so that it leaves 0 exactly at t0 (the 10⁻⁹ it lacks there is scaled back in).

    Band-limited, unlike a raised cosine or a polynomial step: its spectrum falls as
    exp(−(2π f σ)²/2): 3·10⁻⁹ at 1 kHz, 10⁻⁴⁹ at 2.4 kHz. It matters because the sine's feed-forward
    Ĝ⁻¹F must be exact at f_ref and three harmonics on stages of relative degree up to 9 (two
    extra modes): its gain between the harmonics reaches 10⁴–10⁵ V/µm-equivalent, so the
    raised cosine's jump in r'' drove u rail to rail for the first milliseconds (held-out
    seed 100: v ~ 1.8·10⁴ µm-equivalent at the first samples), and the tone terms rang into the
    scored window from that."""
    lo = ndtr(-6.0)
    x = (ndtr((np.asarray(t, dtype=float) - t0 - 6.0 * sigma) / sigma) - lo) / (1.0 - lo)
    return np.clip(x, 0.0, 1.0)


def square_wave(t: np.ndarray, f_hz: float, low: float, high: float) -> np.ndarray:
    """A square wave at f_hz between low and high (µm), low for the first half period."""
    phase = np.floor(2 * f_hz * t).astype(int) % 2
    return np.where(phase == 0, low, high)


def sine_with_lead_in(t: np.ndarray, f_hz: float, amplitude: float, offset: float) -> np.ndarray:
    """A sine about ``offset`` (µm) reached smoothly from rest (r = 0 at t = 0): the offset rises
    along a Gaussian edge in 12 ms, then the sine fades in along another in 12 ms
    (:func:`smooth_edge`), so the start-up asks for no content above ~2 kHz."""
    rise = offset * smooth_edge(t, 0.0)
    fade = smooth_edge(t, 12 * LEAD_IN_SIGMA_S)
    return rise + amplitude * fade * np.sin(2 * np.pi * f_hz * t)


@dataclass(frozen=True)
class Scenario:
    """A reference experiment: its signal, length, pre-filter, scoring and figures.

    ``signal(t)`` gives r (µm) at the times t (s). A new scenario is one entry of
    :data:`SCENARIOS`; the report, its tables and figures follow from these fields.
    """

    name: str
    reference_hz: float
    duration_s: float
    prefilter_hz: float | None  # None: the lowest corner that keeps ≥ 0.95 at reference_hz
    amplitude_um: float
    description: str
    signal: Callable[[np.ndarray], np.ndarray] = field(repr=False, compare=False)
    title: str = ""  # short label for figures, e.g. "20 Hz square, 20–60 µm"
    plot_periods: float = 2.0  # periods of the reference shown in the tracking figures
    paper_figures: tuple[int, int] | None = None  # the paper's tracking / voltage figure numbers
    # A smooth periodic reference (a sine) is scored against r itself and gets an F exact at
    # f_ref and its harmonics; a square (not smooth) is scored against F r, F a smoothing
    # pre-filter (the paper, §5.3).
    smooth: bool = False
    harmonics: int = 3

    @property
    def scored_against(self) -> str:
        """ "r" (a smooth reference: the paper's e = r − y) or "F r" (a square through F)."""
        return "r" if self.smooth else "F r"

    def reference(self, fs: float, duration_s: float | None = None) -> np.ndarray:
        """The reference r (µm) sampled at fs over the run (or ``duration_s``)."""
        T = self.duration_s if duration_s is None else float(duration_s)
        if not (T > 0 and np.isfinite(T)):
            raise ValueError(f"duration must be positive, got {T}")
        return np.asarray(self.signal(np.arange(round(T * fs)) / fs), dtype=float)

    def figure_names(self) -> tuple[str, str]:
        """File stems of the tracking and the voltage figure (the paper's numbers when known)."""
        if self.paper_figures is None:
            return f"{self.name}_tracking", f"{self.name}_voltage"
        ft, fv = self.paper_figures
        return f"fig{ft}_{self.name}_tracking", f"fig{fv}_{self.name}_voltage"

    def figure_captions(self) -> dict[str, str]:
        """Captions of the two figures, keyed by their names."""
        track, volt = self.figure_names()
        label = self.title or self.description
        fig = "" if self.paper_figures is None else "Fig. {} — "
        ft, fv = self.paper_figures or (None, None)
        return {
            track: f"{fig.format(ft)}{label}: tracking and error",
            volt: f"{fig.format(fv)}{label}: control voltage",
        }


SCENARIOS: dict[str, Scenario] = {
    "square20": Scenario(
        name="square20",
        reference_hz=20.0,
        duration_s=0.5,
        # The slowest Bessel corner (10 Hz steps) inside the spec of DESIGN.md (90 % of an edge
        # within 1 ms, within 1 % from 1.5 ms): 0.90 / 1.45 ms at 200 Hz, 0.70 / 1.15 at
        # 250 Hz. A slower edge has less content where the model is least accurate: on a
        # member with the design model a few per cent off (τ +5 %, ω_a −3 %, ω_m +1 %) the
        # feed-forward's RMS(F r − y) is 0.086 µm at 200 Hz against 0.114 at 250 Hz.
        prefilter_hz=200.0,
        amplitude_um=20.0,
        description="20 Hz square between 20 and 60 µm through F (200 Hz pre-filter)",
        signal=partial(square_wave, f_hz=20.0, low=20.0, high=60.0),
        title="20 Hz square, 20–60 µm",
        plot_periods=2.0,
        paper_figures=(15, 16),
    ),
    "sine600": Scenario(
        name="sine600",
        reference_hz=600.0,
        duration_s=0.1,
        prefilter_hz=None,
        amplitude_um=10.0,
        description=(
            "600 Hz sine, 10 µm about 40 µm (smooth 24 ms lead-in from rest), F exact at 600 Hz and its "
            "first three harmonics"
        ),
        signal=partial(sine_with_lead_in, f_hz=600.0, amplitude=10.0, offset=40.0),
        title="600 Hz sine, 10 µm about 40 µm",
        plot_periods=3.0,
        paper_figures=(17, 18),
        smooth=True,
    ),
}

#: How ``default_bench`` moves the paper's plant away from the design model (relative changes).
BENCH_PERTURBATION = {
    "tau": +0.04,  # electrical time constant +4 %
    "amp_wn": +0.03,  # amplifier natural frequency +3 %
    "mech_wn": -0.02,  # mechanical resonance −2 % (789 → 773 Hz)
    "mech_zeta": +0.10,  # its damping +10 %
    "creep_poles": +0.05,  # creep poles +5 % ...
    "creep_gap": +0.10,  # ... and each zero−pole gap +10 % (≈ 1 % more creep)
    "density_tilt": 0.03,  # Preisach weights × (1 + 0.03 x), x ∈ [−1, 1] along the diagonal
}


def _tilted(hysteresis: Any, tilt: float) -> Any:
    """A Preisach model whose density is tilted by ±tilt along the diagonal (α+β)/2."""
    w = np.array(hysteresis.weights, dtype=float)
    n = w.shape[0]
    i, j = np.indices(w.shape)
    x = (i + j + 1) / (2 * n - 1) * 2 - 1  # −1 at the bottom of the grid, +1 at the top
    w = np.tril(w * (1 + tilt * x))
    return Preisach(
        w,
        hysteresis.u_min,
        hysteresis.u_max,
        offset=hysteresis.offset,
        interpolation=hysteresis.interpolation,
    )


def default_bench(base: Any | None = None) -> Any:
    """The simulated bench: the paper's plant (or ``base``) moved by ``BENCH_PERTURBATION``."""
    m = PMSModel.paper() if base is None else base
    p = BENCH_PERTURBATION
    zeros = np.asarray(m.creep_zeros, dtype=float)
    poles = np.asarray(m.creep_poles, dtype=float)
    new_poles = poles * (1 + p["creep_poles"])
    new_zeros = new_poles + (zeros - poles) * (1 + p["creep_gap"])
    return dataclasses.replace(
        m,
        tau=m.tau * (1 + p["tau"]),
        amp_wn=m.amp_wn * (1 + p["amp_wn"]),
        mech_wn=m.mech_wn * (1 + p["mech_wn"]),
        mech_zeta=m.mech_zeta * (1 + p["mech_zeta"]),
        creep_zeros=type(m.creep_zeros)(float(z) for z in new_zeros)
        if isinstance(m.creep_zeros, tuple)
        else new_zeros,
        creep_poles=type(m.creep_poles)(float(q) for q in new_poles)
        if isinstance(m.creep_poles, tuple)
        else new_poles,
        hysteresis=_tilted(m.hysteresis, p["density_tilt"]),
    )


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.asarray(x, dtype=float) ** 2)))


def result_limits(result: ClosedLoopResult) -> tuple[float, float]:
    """The amplifier range of the run (u's own extremes when the result does not carry it)."""
    lim = getattr(result, "u_limits", None)
    if lim is None:
        return (-np.inf, np.inf)
    return (float(lim[0]) + 1e-9, float(lim[1]) - 1e-9)


def score(result: ClosedLoopResult, scenario: str) -> dict[str, Any]:
    """A table row over the settled second half of the run.

    RMS of r − y and of F r − y, each for the true displacement (``_true``) and for what the
    LVDT read (``_meas``, its noise and the output disturbance included), their peaks, the
    amplitude of F r and the range of u. ``rms_um`` is the scenario's score on the true y: r − y
    for a smooth reference (the sine), F r − y for a square; ``paper_metric_um`` is the same on
    the measured y, which is what the paper's LVDT reported. ``u_min_V``/``u_max_V`` span u
    over the settled half; ``u_at_limit_samples`` counts samples of the whole run (start-up
    included) where u sat on an amplifier limit.
    """
    k = result.settled()
    err = {key: v[k] for key, v in result.errors().items()}
    rf = result.r_f[k]
    smooth = SCENARIOS[scenario].smooth if scenario in SCENARIOS else False
    row = {
        "scenario": scenario,
        "controller": result.controller,
        "rms_r_true_um": _rms(err["r_true"]),
        "rms_r_meas_um": _rms(err["r_meas"]),
        "rms_fr_true_um": _rms(err["fr_true"]),
        "rms_fr_meas_um": _rms(err["fr_meas"]),
        "peak_r_true_um": float(np.max(np.abs(err["r_true"]))),
        "peak_fr_true_um": float(np.max(np.abs(err["fr_true"]))),
        "amplitude_um": float(0.5 * (rf.max() - rf.min())),
        "u_min_V": float(result.u[k].min()),
        "u_max_V": float(result.u[k].max()),
        # samples anywhere in the run (start-up included) where u sat on an amplifier limit
        "u_at_limit_samples": int(
            np.count_nonzero(
                (result.u <= result_limits(result)[0]) | (result.u >= result_limits(result)[1])
            )
        ),
        "fault": bool(result.fault),
        "scored_against": "r" if smooth else "F r",
    }
    key = "r" if smooth else "fr"
    row["rms_um"] = row[f"rms_{key}_true_um"]
    row["peak_um"] = row[f"peak_{key}_true_um"]
    row["paper_metric_um"] = row[f"rms_{key}_meas_um"]
    return row
