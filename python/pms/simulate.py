"""Closed-loop simulation: a designed controller on a bench plant, stepped in Rust.

``simulate_closed_loop(bench, design, r, fs)`` runs ``pms._core.closed_loop`` with the bench's
own plant (``bench.discrete_plant(fs)``), from rest, with the bench's LVDT noise on the
measurement the controller sees, and returns every signal as a :class:`ClosedLoopResult`.
"""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from pms import _core
from pms._checks import check_fs

if TYPE_CHECKING:
    from pms.design.composite import CompositeDesign

__all__ = ["ClosedLoopResult", "bench_plant", "rms_settled", "simulate_closed_loop"]


@dataclass(frozen=True)
class ClosedLoopResult:
    """One closed-loop run: arrays over t (s); r, r_f, y, e, y_meas in µm, u in V.

    ``y`` is the true displacement (the output disturbance included), ``y_meas`` what the
    sensor read and the controller saw (y plus the LVDT noise); ``e`` = r_f − y (true).
    ``r_f`` is F applied to the reference as the controller saw it (advanced by its preview).
    """

    t: np.ndarray
    r: np.ndarray
    r_f: np.ndarray
    y: np.ndarray
    u: np.ndarray
    e: np.ndarray
    fs: float
    controller: str
    fault: bool
    y_meas: np.ndarray | None = None
    u_limits: tuple[float, float] | None = None

    def errors(self) -> dict[str, np.ndarray]:
        """The four tracking errors: r − y and F r − y, for the true and the measured y."""
        ym = self.y if self.y_meas is None else self.y_meas
        return {
            "r_true": self.r - self.y,
            "r_meas": self.r - ym,
            "fr_true": self.r_f - self.y,
            "fr_meas": self.r_f - ym,
        }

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
            self,
            t=self.t[k],
            r=self.r[k],
            r_f=self.r_f[k],
            y=self.y[k],
            u=self.u[k],
            e=self.e[k],
            y_meas=None if self.y_meas is None else self.y_meas[k],
        )


def rms_settled(e: np.ndarray) -> float:
    """RMS (µm) of the second half of e: the part after the start-up transients."""
    e = np.asarray(e, dtype=float)
    if e.size == 0:
        raise ValueError("empty error signal")
    tail = e[e.size // 2 :]
    return float(np.sqrt(np.mean(tail**2)))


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

    The loop steps in Rust with the bench's own plant, starting from rest (controller reset)
    with a lead-in: the controller reads r[k + preview], so r[0:preview] goes in ``preview``
    samples before k = 0 (``pms._core.closed_loop``), as a loop that knows its reference starts.
    noise: add the bench's LVDT noise (white, ``bench.noise_rms`` µm RMS, from ``seed``) to
    the measurement the controller sees; y is the true displacement. A bench with an output
    disturbance (``bench.disturbance_signal(n, fs)``, e.g. a ``pms.benches.Bench``) has it in
    both the measurement and y.
    A reference outside the controller's travel is clamped to it with a warning; the stage's
    rest position y = 0 counts as inside (a reference that leaves rest below Γ̂'s lower edge is
    not clamped into a step at k = 0, which Ĝ⁻¹F would turn into a rail-to-rail start).
    """
    fs = check_fs(fs)
    if abs(fs - controller.fs) > 1e-9 * controller.fs:
        raise ValueError(f"fs = {fs} Hz differs from the controller's {controller.fs} Hz")
    r = np.asarray(r, dtype=float)
    if r.ndim != 1 or r.size == 0:
        raise ValueError(f"reference must be a non-empty 1-D array, got shape {r.shape}")
    if not np.all(np.isfinite(r)):
        bad = int(np.count_nonzero(~np.isfinite(r)))
        raise ValueError(f"reference contains {bad} NaN/inf samples")
    lo, hi = controller.travel
    # the stage starts from rest at y = 0, which is reachable as a target whatever Γ̂'s lower
    # edge: a reference leaving rest is not clamped into a step at k = 0
    lo = min(lo, 0.0)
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
    # An output disturbance (a pms.benches.Bench has one): it acts on the true displacement, but
    # the Rust loop adds its `noise` to the measurement only. So it rides on the measurement with
    # the noise (what the controller sees) and is added to the returned y below (the truth).
    hook = getattr(bench, "disturbance_signal", None)
    d = np.asarray(hook(r.size, fs), dtype=float) if callable(hook) else None
    if d is not None:
        if d.shape != r.shape:
            raise ValueError(f"bench.disturbance_signal gave shape {d.shape}, not {r.shape}")
        n = n + d
    plant = bench_plant(bench, fs)
    controller.reset()
    y, u, r_f = _core.closed_loop(plant, controller.core, r, n, preview=controller.preview)
    y_plant = np.asarray(y)
    y_meas = y_plant + n  # what the sensor read: noise and disturbance
    y = y_plant if d is None else y_plant + d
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
        y_meas=y_meas,
        u_limits=(float(controller.u_min), float(controller.u_max)),
    )
