"""The learning rows of ``pms reproduce``: trial-domain ILC (:func:`pms.learn`) on each scenario.

    rows, figures = learning_rows(bench, {"sine600": d1, "square20": d2}, 20000.0,
                                  trials=20, seed=0, model_error=W_m, out_dir="out")

For each scenario given (a key of :data:`pms.paper.scenarios.SCENARIOS` and its composite
design) and the 100 Hz raster (:data:`RASTER`: a triangle between 10 and 70 µm with rounded
turnarounds; its design is derived from one of the given ones, sharing its feedback), the
bench runs ``trials`` trials from rest (``pms.closed_loop_trial``: the loop steps in Rust, fresh
LVDT noise each trial), learning after each; then one more trial with new noise validates the
learned command, scored on the TRUE y over the settled half of the run.

Each trial lasts at least ``min_duration_s`` (0.5 s: the sine's 0.1 s and the raster's 0.2 s
are continued to 0.5 s, the square's is 0.5 s). At the noise floor the measured RMS of a trial
is mostly the LVDT noise and what the loop makes of it: the feedback passes it to u, and the
stage's hysteresis turns that dither into a true-y error several times the linear loop's
response to it (seed 101, raster: 0.009 µm RMS fresh each trial, 50-800 Hz, against 0.0028
for T·n), so one fixed command measures a spread of RMS that shrinks only with the length
scored: 3-19 % over 5 reruns with 1000-2000 scored samples, against a 10 % monotonicity rule.

- target: r for a smooth reference (the sine), F r for the others (a square's edge cannot be
  followed; the raster's turnarounds through F), as the tracking rows score them;
- the learning is periodic (``period`` = the fewest samples holding whole periods of the
  reference, e.g. 100 = three 600 Hz periods at 20 kHz), on the reference's own harmonics;
- the learning model is the design's own (identified) model and ``model_error`` its W_m
  (the identification's, a ``control.TransferFunction``; default the bound of
  :func:`pms.learn.default_model_error`).

Each row: ``scenario``, ``target`` ("r" / "F r"), ``rms_um`` (RMS of target − y_measured per
trial, trial 1 unlearned), ``first_true_rms_um`` (trial 1 on the true y),
``validated_rms_um`` (true y, fresh noise), ``best_rms_um``,
``monotone`` (after the third trial no trial > 10 % above the best so far), ``rms_sigma_um``
(each trial's RMS standard error from its own scored half, :func:`pms.learn.rms_spread`),
``monotone_noise`` (the same rule, a trial failing it only by more than 3 standard errors of
the difference: at the LVDT floor the 10 % rule fails on the noise of the measured RMS alone,
see :func:`pms.learn.is_monotone`), ``converged``,
``u_min_V``/``u_max_V`` over the validation's settled half (as the tracking rows), ``u_run_V``
its range over the run (start-up included, the tail past the run where the preview holds the
last sample not), ``u_at_limit_samples`` / ``u_at_limit_until_s`` the run's samples on an
amplifier limit and where the last one ends (the sine's lead-in from rest: Γ̂⁻¹ asked for less
than its lower edge gives u_min for the first ~1 ms), ``u_in_range`` (the whole trial), ``repeat_rms_um`` (with
``repeat``: the learned command run again, measured: the trial-to-trial spread), ``rho`` (the convergence
condition reached, < 1), ``period``, ``elapsed_s`` (wall) and ``cpu_s`` (this process). Figures (with ``out_dir``):
``learning_convergence.png`` (RMS per trial, log scale, one line per scenario) and
``learning_errors.png`` (target − y before learning and after, per scenario).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import scipy.signal as sg

from pms.errors import InvalidArgument
from pms.learn import closed_loop_trial, command_limits, is_monotone, learn
from pms.paper.scenarios import REFERENCE_TAIL, SCENARIOS, Scenario

__all__ = ["RASTER", "learning_rows", "raster", "raster_design", "scenario_period"]


def raster(t: Any, f_hz: float = 100.0, lo: float = 10.0, hi: float = 70.0) -> np.ndarray:
    """A triangle lo ↔ hi (µm) at f_hz with rounded turnarounds, after a 10 ms rise to lo.

    The velocity is ±v with raised-cosine reversals over 10 % of each sweep, integrated and
    scaled so that each sweep spans lo → hi exactly; the rise is a raised cosine 0 → lo.
    """
    t = np.asarray(t, dtype=float)
    t0, w = 0.010, 0.1  # the rise (s); the fraction of a sweep spent turning
    rise = lo * (0.5 - 0.5 * np.cos(np.pi * np.clip(t / t0, 0, 1)))
    half = 0.5 / f_hz
    ph = (np.clip(t - t0, 0, None) % (2 * half)) / half  # 0..2: up in [0, 1), down in [1, 2)
    x = np.where(ph < 1, ph, ph - 1)
    g = np.linspace(0, 1, 4001)
    vg = 0.5 - 0.5 * np.cos(np.pi * np.minimum(1.0, np.minimum(g, 1 - g) / w))
    cg = np.concatenate([[0], np.cumsum(0.5 * (vg[1:] + vg[:-1]) * np.diff(g))])
    sweep = np.interp(x, g, cg / cg[-1])
    pos = np.where(ph < 1, lo + (hi - lo) * sweep, hi - (hi - lo) * sweep)
    return np.where(t < t0, rise, pos)


RASTER = Scenario(
    name="raster",
    reference_hz=100.0,
    duration_s=0.2,
    prefilter_hz=None,
    amplitude_um=30.0,
    description="100 Hz triangle raster between 10 and 70 µm, turnarounds rounded over 10 % "
    "of each sweep, after a 10 ms rise",
    signal=raster,
    title="100 Hz raster, 10–70 µm",
    smooth=False,
)


def scenario_period(fs: float, reference_hz: float, max_periods: int = 12) -> int:
    """The fewest samples that hold a whole number of reference periods at fs (e.g. 100 for
    600 Hz at 20 kHz: three periods)."""
    for m in range(1, max_periods + 1):
        n = m * fs / reference_hz
        if abs(n - round(n)) < 1e-9 * n:
            return round(n)
    raise InvalidArgument(
        f"{reference_hz:g} Hz has no whole number of samples at {fs:g} Hz within "
        f"{max_periods} periods"
    )


def raster_design(design: Any, fs: float) -> Any:
    """The raster's composite design: ``design``'s model, feedback and rejected tones, a
    feed-forward (F a smoothing pre-filter keeping ≥ 0.95 at 100 Hz) of its own."""
    from pms.design.composite import design_composite

    if design.feedback_design is None:
        raise InvalidArgument(f"design {design.name!r} has no H∞ feedback to share")
    d = design_composite(
        design.model,
        fs,
        reference_hz=RASTER.reference_hz,
        variant=design.variant,
        feedback_design=design.feedback_design,
        smooth_reference=False,
        reject_tones_hz=design.info.get("tones_rejected_hz"),
        name="composite_raster",
    )
    return d


def _target(design: Any, r: np.ndarray, smooth: bool) -> np.ndarray:
    """r (smooth) or F r as the loop forms it (F on r read ``preview`` samples ahead)."""
    if smooth:
        return r.copy()
    p = int(design.preview)
    r_adv = r[np.minimum(np.arange(r.size) + p, r.size - 1)]
    return sg.sosfilt(np.asarray(design.prefilter.sos), r_adv)


def _one(
    bench: Any,
    design: Any,
    sc: Scenario,
    fs: float,
    trials: int,
    seed: int,
    model: Any,
    model_error: Any,
    options: Mapping[str, Any],
    repeat: int,
    min_duration_s: float = 0.0,
) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    t0, c0 = time.perf_counter(), time.process_time()
    n_run = round(max(sc.duration_s, float(min_duration_s)) * fs)
    r = np.asarray(sc.signal(np.arange(n_run + REFERENCE_TAIL) / fs), dtype=float)
    # the loop clamps a reference outside the design's travel, rest (0 µm) counted as inside:
    # learn and score what it can follow. (Clipping the sine's lead-in from rest to an
    # identified lower edge of a few nm made a step at k = 0 that the sine's exact F turned
    # into a rail-to-rail start: u [-20, 120] V in every sine row.)
    lim = command_limits(design)
    r = np.clip(r, *lim)
    target = np.clip(_target(design, r, sc.smooth), *lim)
    period = scenario_period(fs, sc.reference_hz)
    if 2 * period > n_run // 2:  # too few periods for the periodic form: learn the trial
        period = None
    trial = closed_loop_trial(bench, design, seed=seed)
    first: dict[str, Any] = {}

    def run(cmd: np.ndarray) -> np.ndarray:
        y = trial(cmd)
        if not first:
            first["e"] = (target - trial.last.y)[:n_run]
        return y

    opts = {
        "model": model,
        "scored": slice(n_run // 2, n_run),
        "learn_window": (0.1 * n_run, 0.25 * n_run, n_run - 20, n_run),
        "period": period,
        "harmonic_hz": sc.reference_hz if period is not None else None,
        **dict(options),
    }
    res = learn(run, design, r, target=target, iterations=trials, model_error=model_error, **opts)
    trial(res.command)  # validation: a fresh trial, new noise, scored on the true y
    v = trial.last
    k = slice(n_run // 2, n_run)
    e_after = (target - v.y)[:n_run]
    # the same command again (fresh noise each): how much a trial's measured RMS spreads when
    # nothing is learned, the yardstick for the 10 % monotonicity criterion
    again = []
    for _ in range(int(repeat)):
        y = trial(res.command)
        again.append(float(np.sqrt(np.mean((target - y)[k] ** 2))))
    # u as the tracking rows report it (pms.paper.scenarios.score): its range over the settled
    # half, and the samples of the run (start-up included, the tail past it not: there the
    # preview runs out of reference and holds its last sample) where u sat on a limit
    u_run = v.u[:n_run]
    at_limit = np.flatnonzero((u_run <= design.u_min + 1e-9) | (u_run >= design.u_max - 1e-9))
    u_lo, u_hi = float(u_run[k].min()), float(u_run[k].max())
    row = {
        "scenario": sc.name,
        "controller": design.name,
        "target": "r" if sc.smooth else "F r",
        "trials": res.trials,
        "rms_um": [float(x) for x in res.rms],
        "first_true_rms_um": float(np.sqrt(np.mean(first["e"][k] ** 2))),
        "validated_rms_um": float(np.sqrt(np.mean((target - v.y)[k] ** 2))),
        "best_rms_um": float(min(res.rms)),
        "monotone": bool(is_monotone(res.rms)),
        "rms_sigma_um": [float(x) for x in res.rms_sigma],
        "monotone_noise": bool(is_monotone(res.rms, sigma=res.rms_sigma)),
        "converged": bool(res.converged),
        "u_min_V": u_lo,
        "u_max_V": u_hi,
        "u_in_range": bool(design.u_min <= v.u.min() and v.u.max() <= design.u_max),
        "u_run_V": (float(u_run.min()), float(u_run.max())),
        "u_at_limit_samples": int(at_limit.size),
        "u_at_limit_until_s": float((at_limit[-1] + 1) / fs) if at_limit.size else None,
        "rho": float(res.filter.rho),
        "repeat_rms_um": again,
        "period": period,
        "elapsed_s": time.perf_counter() - t0,
        "cpu_s": time.process_time() - c0,
    }
    traces = {"t": np.arange(n_run) / fs, "before": first["e"], "after": e_after}
    return row, traces


def learning_rows(
    bench: Any,
    design_by_scenario: Mapping[str, Any],
    fs: float,
    *,
    trials: int = 20,
    seed: int = 0,
    model: Any = None,
    model_error: Any = None,
    raster: bool = True,
    out_dir: str | Path | None = None,
    say: Callable[[str], None] = print,
    learn_options: Mapping[str, Any] | None = None,
    repeat: int = 0,
    min_duration_s: float = 0.5,
) -> tuple[list[dict[str, Any]], list[Path]]:
    """ILC rows for each scenario in ``design_by_scenario`` (name → ``CompositeDesign``) and,
    with ``raster``, the 100 Hz raster (see the module doc). ``bench``: a ``PMSModel`` or a
    ``pms.benches.Bench`` (the trials' truth); ``model``: the learning model (default each
    design's own); ``model_error``: its W_m; ``repeat``: run the learned command that many more
    times (``repeat_rms_um``, measured); ``min_duration_s``: each trial lasts at least this long
    (the scenario's reference continued; see the module doc). Returns the rows and the figures
    written."""
    if not hasattr(bench, "discrete_plant"):
        raise InvalidArgument(
            f"bench must be a PMSModel or a pms.benches.Bench, got {type(bench).__name__}"
        )
    if not isinstance(design_by_scenario, Mapping) or not design_by_scenario:
        raise InvalidArgument("design_by_scenario must be a non-empty dict name → design")
    for name, d in design_by_scenario.items():
        if name not in SCENARIOS and name != RASTER.name:
            raise InvalidArgument(
                f"unknown scenario {name!r}: expected one of {[*SCENARIOS, RASTER.name]}"
            )
        if not hasattr(d, "core") or abs(float(d.fs) - float(fs)) > 1e-9 * float(fs):
            raise InvalidArgument(f"design for {name!r} must be a CompositeDesign at {fs:g} Hz")
    if int(trials) < 1:
        raise InvalidArgument(f"trials must be ≥ 1, got {trials}")
    if int(repeat) < 0:
        raise InvalidArgument(f"repeat must be ≥ 0, got {repeat}")
    if not (np.isfinite(min_duration_s) and 0 <= min_duration_s <= 10):
        raise InvalidArgument(f"min_duration_s must lie in [0, 10] s, got {min_duration_s}")
    todo = [(SCENARIOS.get(n, RASTER), d) for n, d in design_by_scenario.items()]
    if raster and RASTER.name not in design_by_scenario:
        base = design_by_scenario.get("square20", next(iter(design_by_scenario.values())))
        todo.append((RASTER, raster_design(base, fs)))
    rows: list[dict[str, Any]] = []
    traces: dict[str, dict[str, np.ndarray]] = {}
    for i, (sc, d) in enumerate(todo):
        say(f"learning {sc.name} ({int(trials)} trials, {d.name}) ...")
        row, tr = _one(
            bench,
            d,
            sc,
            fs,
            int(trials),
            seed + 7919 * (i + 1),
            model,
            model_error,
            learn_options or {},
            int(repeat),
            float(min_duration_s),
        )
        rows.append(row)
        traces[sc.name] = tr
        say(
            f"  {sc.name}: trial 1 {row['rms_um'][0]:.4f} µm → validated "
            f"{row['validated_rms_um']:.4f} µm (target {row['target']}), monotone "
            f"{row['monotone']}, u [{row['u_min_V']:.1f}, {row['u_max_V']:.1f}] V settled"
            + (
                f" ({row['u_at_limit_samples']} samples at a limit, all before "
                f"{1e3 * row['u_at_limit_until_s']:.1f} ms)"
                if row["u_at_limit_samples"]
                else ""
            )
            + f", {row['elapsed_s']:.1f} s"
        )
    figures: list[Path] = []
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        figures = _figures(rows, traces, out)
    return rows, figures


def _figures(
    rows: list[dict[str, Any]], traces: dict[str, dict[str, np.ndarray]], out: Path
) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    paths = [out / "learning_convergence.png", out / "learning_errors.png"]
    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    for row in rows:
        k = np.arange(1, len(row["rms_um"]) + 1)
        (line,) = ax.semilogy(k, row["rms_um"], "o-", ms=3, label=f"{row['scenario']} (measured)")
        ax.semilogy(
            [k[-1] + 1],
            [row["validated_rms_um"]],
            "*",
            ms=10,
            color=line.get_color(),
            label=f"{row['scenario']} validated, true y: {row['validated_rms_um']:.3g} µm",
        )
    ax.set_xlabel("trial")
    ax.xaxis.set_major_locator(matplotlib.ticker.MaxNLocator(integer=True))
    ax.set_ylabel("RMS(target − y), settled half (µm)")
    ax.set_title("Iterative learning: RMS per trial")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(paths[0], dpi=120)
    plt.close(fig)

    n = len(rows)
    fig, axes = plt.subplots(n, 1, figsize=(8, 2.4 * n), squeeze=False)
    for ax, row in zip(axes[:, 0], rows):
        tr = traces[row["scenario"]]
        t_ms = 1e3 * tr["t"]
        half = t_ms.size // 2
        ax.plot(t_ms[half:], tr["before"][half:], lw=0.7, label="before learning (trial 1)")
        ax.plot(t_ms[half:], tr["after"][half:], lw=0.7, label="after (validation trial)")
        ax.set_ylabel(f"{row['target']} − y (µm)")
        ax.set_title(
            f"{row['scenario']}: {row['first_true_rms_um']:.3g} → {row['validated_rms_um']:.3g} µm "
            "RMS (true y)",
            fontsize=9,
        )
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="upper right")
    axes[-1, 0].set_xlabel("t (ms), settled half (true y)")
    fig.tight_layout()
    fig.savefig(paths[1], dpi=120)
    plt.close(fig)
    return paths
