"""Rejection of known output tones (floor vibration) by resonant terms added to the feedback.

An output disturbance d = a sin(ω_d t + φ) (a stage's floor vibration, found by
``pms.identify`` in the still parts of its recording) reaches the sensor through the loop's
sensitivity S = 1/(1 + G_h K), G_h = k_h G e^{−sτ}. A feedback synthesised for the tracking
weights has |S(jω_d)| ≈ 0.4–1 at 50–150 Hz; the internal-model principle says that a pole pair
of the controller at ±jω_d makes S(jω_d) = 0. Each tone gets a phase-compensated resonant
term in parallel with K (Chen & Tomizuka's add-on, Teo & Fleming's resonant control):

    R(s) = k (s cos θ + ω sin θ) / (s² + 2ζ ω s + ω²),   S' = S / (1 + S G_h R)

Near s = jω, R ≈ k e^{−jθ} / (2 (s − jω)), so with θ = arg(S G_h)(jω) the added loop S G_h R
is an integrator in the slow time of the tone's envelope: a first-order convergence at rate
β = k |S G_h(jω)| / 2 (rad/s), stable for every positive gain (hence over the hysteresis
sector), leaving S elsewhere nearly untouched. ζ = 1e-3 keeps the poles off the imaginary
axis (|S'(jω)| ≈ ζω/β, 1/100 and better) while a mistuned tone δ away is still attenuated by
≈ |δ|/β. The tones are designed one after the other, each on the loop the previous ones left.

The Tustin map moves a continuous frequency ω to (2/T) atan(ωT/2 · c) with the prewarp factor
c; the resonance is predistorted so that the *sampled* controller's pole pair lands on the
tone exactly.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import control
import numpy as np

from pms.errors import DesignInfeasible, InvalidArgument
from pms.lti.analysis import freqresp_hz
from pms.synthesis.hinf import as_statespace

__all__ = ["ToneRejection", "tone_rejection"]

#: resonator damping: |S'| at the tone ≈ ζω/β (≈ 0.006 at 120 Hz with β = 2π·20 Hz)
RESONATOR_ZETA = 1e-3


@dataclass(frozen=True)
class ToneRejection:
    """The feedback with its resonant terms: ``K`` (continuous, V/µm: the given K in
    parallel with ``R``, the resonant terms alone) and per tone its frequency (Hz),
    convergence bandwidth β/2π (Hz) and |S| at the tone before and after; ``S_peak`` the peak
    of |S| before and after."""

    K: control.StateSpace
    R: control.StateSpace
    tones_hz: tuple[float, ...]
    bandwidth_hz: tuple[float, ...]
    S_before: tuple[float, ...]
    S_after: tuple[float, ...]
    S_peak: tuple[float, float]

    def summary(self) -> dict[str, object]:
        return {
            "tones_rejected_hz": list(self.tones_hz),
            "tone_bandwidth_hz": list(self.bandwidth_hz),
            "S_at_tones_before": list(self.S_before),
            "S_at_tones_after": list(self.S_after),
            "S_peak_before_after": list(self.S_peak),
        }


def tone_rejection(
    loop_plant: control.StateSpace | control.TransferFunction,
    K: control.StateSpace | control.TransferFunction,
    tones_hz: Sequence[float],
    *,
    fs: float,
    prewarp_hz: float,
    delay_s: float = 0.0,
    bandwidth_hz: float | Sequence[float] | None = None,
    max_peak_growth: float = 1.25,
    accept: Callable[[control.StateSpace, control.StateSpace], bool] | None = None,
) -> ToneRejection:
    """K with one resonant term per tone (see the module doc).

    loop_plant: G_h = k_h G (µm/V) without the delay, which is ``delay_s`` (s).
    tones_hz: the tones' frequencies (Hz, 0 < f < fs/2, further apart than their bandwidths).
    bandwidth_hz: each tone's convergence rate β/2π (Hz). Default: f/6 (at most 25 Hz; the
        tone gone within 1/β ≈ 6–20 ms), halved until the peak of |S| has grown by no more
        than ``max_peak_growth`` (the resonances cost phase margin next to them: on a loop
        whose |S| peaks at 2.3, 20 Hz at 120 Hz raised it to 3.7 and the sampled loop went
        unstable at 1.4 k_h) and ``accept`` (if given) takes the augmented K.
    accept: a further test ``accept(K_aug, R)`` of the augmented K and of its resonant terms
        R alone (``design_composite``: the sampled loop stable over the hysteresis sector,
        with R where it runs); only in the default-bandwidth mode.
    fs / prewarp_hz: the sampled controller's rate and Tustin prewarp (to predistort).
    """
    if not (np.isfinite(max_peak_growth) and max_peak_growth > 0):
        raise InvalidArgument(f"max_peak_growth must be a positive ratio, got {max_peak_growth}")
    tones = [float(f) for f in np.atleast_1d(np.asarray(tones_hz, dtype=float))]
    if not tones:
        raise InvalidArgument("tones_hz is empty: give at least one tone to reject")
    for f in tones:
        if not (np.isfinite(f) and 0 < f < fs / 2):
            raise InvalidArgument(f"every tone must lie in (0, fs/2) = (0, {fs / 2:g}) Hz, got {f}")
    if bandwidth_hz is None:
        widths = [min(f / 6.0, 25.0) for f in tones]
    else:
        widths = [float(b) for b in np.broadcast_to(np.asarray(bandwidth_hz, float), len(tones))]
    for f, b in zip(tones, widths, strict=True):
        if not (np.isfinite(b) and 0 < b < f / 2):
            raise InvalidArgument(
                f"the bandwidth of the {f:g} Hz tone must lie in (0, f/2), got {b}"
            )
    order = np.argsort(tones)
    for a, b in itertools.pairwise(order):
        if tones[b] - tones[a] < widths[a] + widths[b]:
            raise InvalidArgument(
                f"tones {tones[a]:g} and {tones[b]:g} Hz are closer than their bandwidths: "
                "reject one of them (or give narrower bandwidth_hz)"
            )

    K0 = as_statespace(K, "K")
    grid = np.geomspace(1.0, 0.45 * fs, 4000)
    peak0 = float(np.max(_sensitivity(loop_plant, K0, grid, delay_s)))
    scales = [1.0] if bandwidth_hz is not None else [2.0**-i for i in range(8)]
    for scale in scales:
        K_aug, R = _with_resonators(
            loop_plant, K0, tones, [scale * b for b in widths], fs, prewarp_hz, delay_s
        )
        peak = float(np.max(_sensitivity(loop_plant, K_aug, grid, delay_s)))
        if peak <= max_peak_growth * peak0 and (
            bandwidth_hz is not None or accept is None or accept(K_aug, R)
        ):
            break
    else:
        raise DesignInfeasible(
            f"rejecting the tones {', '.join(f'{f:g}' for f in tones)} Hz raises the peak of "
            f"|S| from {peak0:.2f} to {peak:.2f}, or fails the design's own check (the sampled "
            f"loop over the sector), even at bandwidth {scales[-1]:g}× the default: "
            "the feedback has no phase margin to spare next to them"
        )
    widths = [scale * b for b in widths]
    before = [float(_sensitivity(loop_plant, K0, [f], delay_s)[0]) for f in tones]
    after = [float(_sensitivity(loop_plant, K_aug, [f], delay_s)[0]) for f in tones]
    return ToneRejection(
        K=K_aug,
        R=R,
        tones_hz=tuple(tones),
        bandwidth_hz=tuple(widths),
        S_before=tuple(before),
        S_after=tuple(after),
        S_peak=(peak0, peak),
    )


def _with_resonators(
    G_h, K, tones, widths, fs, prewarp_hz, delay_s
) -> tuple[control.StateSpace, control.StateSpace]:
    """(K plus one resonant term per tone, each designed on the loop the previous ones left;
    the resonant terms alone)."""
    w_p = 2 * np.pi * prewarp_hz
    R_all = None
    c = w_p / np.tan(w_p / (2 * fs))  # Tustin with prewarp: s = c (z − 1)/(z + 1)
    for f, b in zip(tones, widths, strict=True):
        Ph = _process_sensitivity(G_h, K, f, delay_s)
        theta = float(np.angle(Ph))
        k = 2 * (2 * np.pi * b) / float(np.abs(Ph))
        w = c * np.tan(np.pi * f / fs)  # the continuous resonance whose Tustin image is f
        R = control.ss(
            [[0.0, 1.0], [-(w**2), -2 * RESONATOR_ZETA * w]],
            [[0.0], [1.0]],
            [[k * w * np.sin(theta), k * np.cos(theta)]],
            [[0.0]],
        )
        K = control.parallel(K, R)
        R_all = R if R_all is None else control.parallel(R_all, R)
    return K, R_all


def _plant(G_h, f, delay_s: float) -> np.ndarray:
    """G_h e^{−sτ} at f (Hz)."""
    f = np.atleast_1d(np.asarray(f, dtype=float))
    return freqresp_hz(G_h, f) * np.exp(-2j * np.pi * f * delay_s)


def _sensitivity(G_h, K, f, delay_s: float) -> np.ndarray:
    g = _plant(G_h, f, delay_s)
    return np.abs(1.0 / (1.0 + g * freqresp_hz(K, np.atleast_1d(f))))


def _process_sensitivity(G_h, K, f: float, delay_s: float) -> complex:
    """S G_h at f (delay included): what a resonant term in parallel with K sees."""
    g = _plant(G_h, [f], delay_s)[0]
    return complex(g / (1.0 + g * freqresp_hz(K, [f])[0]))
