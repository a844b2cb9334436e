"""``reproduce()``: the paper's §5 on a simulated bench, identification included.

``reproduce()`` identifies the bench (``pms.identify.identify_model``), or with
``identify=False`` designs on the nominal paper model; either way the design never sees the
bench's true parameters. It designs every controller of :data:`CONTROLLERS`, runs every
scenario, and (with ``out=``) writes the report and figures.
"""

from __future__ import annotations

import dataclasses
import os
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pms import identify as _identify
from pms import synthesis
from pms._checks import check_fs
from pms.design.composite import CompositeDesign, design_composite
from pms.design.feedforward import FeedforwardDesign, design_feedforward
from pms.design.pid import design_pid_notch
from pms.errors import DesignInfeasible
from pms.paper.eq27 import paper_eq27_check
from pms.paper.figures import write_figures
from pms.paper.learning import learning_rows
from pms.paper.report import to_jsonable, write_report
from pms.paper.scenarios import (
    BENCH_PERTURBATION,
    CONTROLLERS,
    PAPER_RMS_UM,
    REFERENCE_TAIL,
    SCENARIOS,
    Scenario,
    default_bench,
    score,
)
from pms.plant import PMSModel
from pms.simulate import ClosedLoopResult, simulate_closed_loop

__all__ = [
    "DEFAULT_FAMILY",
    "EXCLUDED",
    "FamilyReport",
    "Report",
    "edge_timing",
    "reproduce",
    "reproduce_family",
    "verdicts",
]


@dataclass
class Report:
    """What ``reproduce`` returns (and ``pms.paper.report.write_report`` writes)."""

    rows: list[dict[str, Any]]
    designs: dict[str, dict[str, Any]]
    bench: dict[str, Any]
    design_model: str
    fs: float
    seed: int
    method: str
    paper_rms_um: dict[str, float]
    eq27: Any = None
    identification: dict[str, Any] | None = None
    feedback_designs: dict[str, dict[str, Any]] = field(default_factory=dict)
    prefilters: dict[str, dict[str, Any]] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    figures: dict[str, str] = field(default_factory=dict)
    elapsed_s: float = 0.0
    learning: list[dict[str, Any]] = field(default_factory=list)
    #: per scenario, when the bench's output step lands in the scored half: the least RMS any
    #: causal controller leaves from the step alone (:func:`step_floor`)
    floors: dict[str, dict[str, Any]] = field(default_factory=dict)
    results: dict[tuple[str, str], ClosedLoopResult] = field(default_factory=dict, repr=False)

    def row(self, scenario: str, controller: str) -> dict[str, Any]:
        for r in self.rows:
            if r["scenario"] == scenario and r["controller"] == controller:
                return r
        raise KeyError((scenario, controller))

    @property
    def name(self) -> str:
        return str(self.bench.get("name", "bench"))


#: Trials of the learning rows (the issue's budget: ≤ 20).
LEARNING_TRIALS = 20


def _design_model(
    bench: Any, fs: float, seed: int, identify: bool | None, say: Callable[[str], None]
) -> tuple[Any, str, dict[str, Any] | None, Any]:
    """The model the controllers are designed on: identified from the bench, or nominal; and
    the identification (None without one)."""
    if identify is False:
        return PMSModel.paper(), "nominal paper model (identification switched off)", None, None
    calls = [0]

    def run(u: np.ndarray) -> np.ndarray:
        # Each experiment sees fresh sensor noise, as on a real bench.
        calls[0] += 1
        return bench.simulate(
            np.asarray(u, dtype=float), fs, noise=True, seed=seed + 1000 + calls[0]
        )

    say("identifying the bench (pms.identify) ...")
    lo, hi = float(bench.u_min), float(bench.u_max)
    if hasattr(_identify, "identify"):
        ident = _identify.identify(run, fs, u_min=lo, u_max=hi)
        info = {"summary": ident.summary(), "model_error_nrmse": float(ident.model_error)}
        return ident.model, "identified from the bench (pms.identify)", info, ident
    model = _identify.identify_model(run, fs, u_min=lo, u_max=hi)
    return model, "identified from the bench (pms.identify.identify_model)", None, None


def _bench_summary(bench: Any, perturbed: bool) -> dict[str, Any]:
    """The bench's true parameters (a ``pms.benches.Bench`` has them under ``bench.stage``)."""
    stage = getattr(bench, "stage", bench)
    out: dict[str, Any] = {
        "name": str(getattr(bench, "name", "paper_like" if perturbed else "bench")),
        "tau_s": float(stage.tau),
        "amp_wn_rad_s": float(stage.amp_wn),
        "amp_zeta": float(stage.amp_zeta),
        "mech_wn_rad_s": float(stage.mech_wn),
        "mech_zeta": float(stage.mech_zeta),
        "gain": float(stage.gain),
        "creep_zeros": [float(z) for z in stage.creep_zeros],
        "creep_poles": [float(p) for p in stage.creep_poles],
        "u_min_V": float(bench.u_min),
        "u_max_V": float(bench.u_max),
        "noise_rms_um": float(bench.noise_rms),
        "delay_s": float(getattr(stage, "delay", 0.0) or 0.0),
        "extra_modes_hz_zeta": [
            [float(w) / (2 * np.pi), float(z)] for w, z in (getattr(stage, "extra_modes", ()) or ())
        ],
        "preisach_cells": int(np.asarray(stage.hysteresis.weights).shape[0]),
    }
    dist = getattr(bench, "disturbance", None)
    if dist is not None:
        out["disturbance"] = {
            k: float(v) for k, v in dataclasses.asdict(dist).items() if "phase" not in k
        }
    if perturbed:
        out["perturbation"] = dict(BENCH_PERTURBATION)
    return out


def reproduce(
    bench: Any | None = None,
    *,
    fs: float = 20000.0,
    seed: int = 0,
    out: str | Path | None = None,
    method: str = "dk",
    identify: bool | None = None,
    duration_scale: float = 1.0,
    figures: bool = True,
    progress: Callable[[str], None] | None = None,
    synthesis_options: dict[str, Any] | None = None,
    model_error: bool = False,
    learning: bool = True,
    reject_tones: bool = True,
) -> Report:
    """Run the paper's experiments on ``bench`` (default: ``default_bench()``).

    learning: after the tracking rows, iterative learning control (:func:`pms.learn`, 20
        trials, :func:`pms.paper.learning.learning_rows`) on each scenario's reference-aware
        inner composite (``composite_inner_ref``) and on a 100 Hz raster, validated in a
        fresh trial.
    reject_tones: the composites also reject the output tones the identification found
        (floor vibration: a resonant term per tone, ``design_composite(reject_tones_hz=)``; in
        the paper's outer loop they run into Γ̂⁻¹'s target beside K in volts; why not the
        feedback-only rows: ``_make_controller``); a loop that cannot take them (``DesignInfeasible``) runs without, and the run says so.
    model_error: design every H∞ feedback against the identification's own error bound W_m
        as a multiplicative uncertainty block besides the hysteresis sector, with the settings
        that prove µ < 1 with it (``synthesis.robust_design_options``); the designs table says
        whether robust performance is proven. A design that is infeasible with W_m
        (``DesignInfeasible``, γ and µ in the message) is made without it, and the table says
        so. Each such design takes ~0.5–2 min here (``pms reproduce --model-error``). Their
        K with a lightly damped mode at the reference runs in the outer loop with observer-form
        anti-windup: conditional integration froze the 8-state 600 Hz K mid-rotation after the
        sine's start-up saturation and locked it at the amplifier limit (42.8 µm RMS).
    identify: True or None (default) — design on ``identify_model`` of the bench; False —
        design on the nominal paper model.
    method: the feedback synthesis ("dk" = D-K iteration, the paper; "mixsyn" = one H∞
        mixed-sensitivity solve, faster; "rank_one" = one H∞ solve whose µ is at most √2 γ,
        see ``design_feedback``).
    duration_scale: shortens (or lengthens) every run, e.g. for a quick check.
    out: a directory to write report.json, report.md and the figures into.
    progress: called with a short message at each stage (the CLI prints them).
    """
    t_start = time.perf_counter()
    fs = check_fs(fs)
    say = progress if progress is not None else (lambda msg: None)
    if not (duration_scale > 0 and np.isfinite(duration_scale)):
        raise ValueError(f"duration_scale must be positive, got {duration_scale}")
    perturbed = bench is None or getattr(bench, "name", None) == "paper_like"
    if bench is None:
        bench = default_bench()
    model, model_note, ident_info, ident = _design_model(bench, fs, seed, identify, say)
    syn_opts = dict(synthesis_options or {})
    if model_error and ident is not None and getattr(ident, "W_m", None) is not None:
        # the identification's bound on its own error (relative to G·e^{−s·delay}, creep
        # included: model_error_base="model") goes into the structure, with the settings that
        # prove µ < 1 with it (synthesis.robust_design_options: orders 4 / 5 / 8, the polish
        # on the three-block structure)
        syn_opts.setdefault("model_error", ident.W_m)
        syn_opts.setdefault("model_error_base", "model")
    robust_notes: dict[float | None, str] = {}

    dist = getattr(ident, "disturbance", None)
    tones = tuple(f for f, _, _ in dist.tones) if (reject_tones and dist is not None) else ()

    # One synthesis per distinct weight set, shared by every controller that uses it.
    feedback_cache: dict[float | None, Any] = {}
    ff_cache: dict[str, FeedforwardDesign] = {}

    def hinf(reference_hz: float | None) -> Any:
        if reference_hz not in feedback_cache:
            what = (
                "paper weights" if reference_hz is None else f"reference-aware, {reference_hz:g} Hz"
            )
            say(f"designing the H∞ feedback ({method}, {what}) ...")
            opts = dict(syn_opts)
            if "model_error" in opts:
                robust = synthesis.robust_design_options(reference_hz)
                robust.pop("reference_hz", None)
                opts = {**robust, **opts}
            try:
                feedback_cache[reference_hz] = synthesis.design_feedback(
                    model, method=method, reference_hz=reference_hz, **opts
                )
            except DesignInfeasible as exc:
                if "model_error" not in opts:
                    raise
                # said, and in the designs table: this feedback is designed without W_m
                robust_notes[reference_hz] = f"with W_m: {exc}"
                say(f"  note: {what} infeasible with the model error ({exc}); designed without")
                plain = {k: v for k, v in syn_opts.items() if not k.startswith("model_error")}
                feedback_cache[reference_hz] = synthesis.design_feedback(
                    model, method=method, reference_hz=reference_hz, **plain
                )
        return feedback_cache[reference_hz]

    def ff(sc: Scenario) -> FeedforwardDesign:
        if sc.name not in ff_cache:
            ff_cache[sc.name] = design_feedforward(
                model,
                fs,
                prefilter_hz=sc.prefilter_hz,
                reference_hz=sc.reference_hz,
                harmonics=sc.harmonics if sc.smooth else None,
            )
        return ff_cache[sc.name]

    say("tuning the PID + notch baseline ...")
    pid = design_pid_notch(model, fs)

    rows: list[dict[str, Any]] = []
    designs: dict[str, dict[str, Any]] = {}
    results: dict[tuple[str, str], ClosedLoopResult] = {}
    sens: dict[str, CompositeDesign] = {}  # one controller per distinct feedback design
    prefilters: dict[str, dict[str, Any]] = {}
    learn_designs: dict[str, CompositeDesign] = {}
    floors: dict[str, dict[str, Any]] = {}
    for sc in SCENARIOS.values():
        feedforward = ff(sc)
        corner = feedforward.prefilter_hz
        # The reference is known beyond the run (as a planned trajectory is), so the preview
        # never reads past its end; only the run itself is scored.
        n_run = round(sc.duration_s * duration_scale * fs)
        r = sc.reference(fs, (n_run + REFERENCE_TAIL) / fs)
        common = {"prefilter_hz": corner, "feedforward_design": feedforward}
        # the model-error designs' 5-8-state K with a lightly damped mode at the reference can
        # lock at a limit under conditional integration (tests/design/test_antiwindup.py): the
        # paper's outer loop tracks their state instead (pms.design.antiwindup)
        outer_aw = "tracking" if "model_error" in syn_opts else True
        for name in CONTROLLERS:
            try:
                ctrl = _make_controller(name, model, fs, sc, common, hinf, pid, tones, outer_aw)
            except DesignInfeasible as exc:
                if not tones or not name.startswith("composite"):
                    raise
                say(f"  note: {name} without tone rejection ({exc})")
                ctrl = _make_controller(name, model, fs, sc, common, hinf, pid, (), outer_aw)
            say(f"running {sc.name} with {name} ...")
            if ctrl.preview > REFERENCE_TAIL:
                raise ValueError(f"preview {ctrl.preview} exceeds the reference tail")
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                res = simulate_closed_loop(bench, ctrl, r, fs, noise=True, seed=seed)
            res = res.head(n_run)
            for w in caught:  # e.g. the sine's lead-in starting below the identified travel
                say(f"  note: {w.message}")
            if res.fault:
                say(f"  note: {name} on {sc.name} ended in the controller's fault state")
            results[(sc.name, name)] = res
            rows.append(score(res, sc.name))
            summary = ctrl.summary()
            summary["F_gain_at_scenario"] = float(ctrl.prefilter_gain(sc.reference_hz)[0])
            if ctrl.feedback_design is not None and ctrl.reference_hz in robust_notes:
                summary["model_error_refused"] = robust_notes[ctrl.reference_hz]
            designs[f"{sc.name}/{name}"] = summary
            if name in ("composite", "pid_notch") and sc.name == "sine600":
                sens["H∞, paper weights" if name == "composite" else "PID + notch"] = ctrl
            if name == "composite_ref":
                sens[f"H∞, reference-aware {sc.reference_hz:g} Hz"] = ctrl
            if name == "composite_inner_ref":
                # The learning runs on the inner loop: Γ̂⁻¹ linearises what the learned command
                # and the feedback add (validated, 20 trials, µm: paper bench square 0.0146 →
                # 0.0040, narrow_density 0.0105 → 0.0038, two_modes_disturbed 0.0375 → 0.020
                # against the outer composite_ref; every cell equal or better)
                learn_designs[sc.name] = ctrl
            if name == "feedforward":
                err = ctrl.prefilter_error(sc.reference_hz, sc.harmonics)
                prefilters[sc.name] = {
                    "corner_hz": corner,
                    "gain_at_reference": summary["F_gain_at_scenario"],
                    "reference_hz": sc.reference_hz,
                    "preview_samples": ctrl.preview,
                    "group_delay_ms": 1e3 * ctrl.group_delay_s,
                    "exact_at_reference": sc.smooth,
                    "harmonics": sc.harmonics,
                    "max_abs_error": err["abs_error"],
                    "max_phase_mrad": 1e3 * err["phase_rad"],
                }
                if not sc.smooth:
                    prefilters[sc.name].update(edge_timing(ctrl))
        floor = step_floor(bench, results[(sc.name, "composite_ref")], fs)
        if floor is not None:
            floors[sc.name] = floor
            say(
                f"  note: the output step lands in {sc.name}'s scored half: no causal "
                f"controller leaves less than {floor['floor_rms_um']:.4f} µm RMS from it alone"
            )

    learning_table: list[dict[str, Any]] = []
    learning_figures: list[Path] = []
    if learning and learn_designs:
        learning_table, learning_figures = learning_rows(
            bench,
            learn_designs,
            fs,
            trials=LEARNING_TRIALS,
            seed=seed,
            model_error=None if ident is None else getattr(ident, "W_m", None),
            out_dir=None if (out is None or not figures) else Path(out),
            say=say,
        )

    say("checking the paper's printed controller (eq. 27) ...")
    eq27 = to_jsonable(paper_eq27_check(model))

    report = Report(
        rows=rows,
        designs=designs,
        bench=_bench_summary(bench, perturbed),
        design_model=model_note,
        fs=float(fs),
        seed=int(seed),
        method=method,
        paper_rms_um=dict(PAPER_RMS_UM),
        eq27=eq27,
        identification=ident_info,
        feedback_designs=(fbd := {label: _feedback_summary(c) for label, c in sens.items()}),
        prefilters=prefilters,
        notes=_notes(designs, fbd, rows),
        results=results,
        learning=learning_table,
        floors=floors,
    )
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        if figures:
            say("drawing the figures ...")
            report.figures = write_figures(report, model, out, sens)
            report.figures.update({p.stem: str(p) for p in learning_figures})
        report.elapsed_s = time.perf_counter() - t_start
        write_report(report, out)
    report.elapsed_s = time.perf_counter() - t_start
    return report


def _make_controller(
    name: str,
    model: Any,
    fs: float,
    sc: Scenario,
    common: dict[str, Any],
    hinf: Callable[[float | None], Any],
    pid: Any,
    tones: tuple[float, ...] = (),
    outer_anti_windup: bool | str = True,
) -> CompositeDesign:
    """The controller ``name`` of the comparison, from the shared designs; the composites
    reject ``tones`` (Hz); the paper's outer composites run ``outer_anti_windup``.

    Only the composites: a resonant term's cancelling signal must reach y through Γ̂⁻¹, which
    undoes Γ's local slope. Added as a voltage after Γ̂⁻¹ it meets that slope, which the scan
    itself modulates (low after each reversal), so the tone comes back as sidebands at
    f ± 2 f_scan: the feedback-only rows (no Γ̂⁻¹) run without (measured, mixsyn: feedback
    alone 4.38 → 5.45 µm on two_modes_disturbed's square with them), and the paper's outer
    composites run them as their inner feedback path R (``design_composite``), K in volts.
    Measured when the outer composites had them in K (volts): square 0.155 → 0.310 µm on
    held-out seed 101."""
    if name.startswith("composite"):
        common = {**common, "reject_tones_hz": tones or None}
    # The internal-model channel (pms.design.observer, F_d 1000 Hz order 6) where the
    # identification found an output disturbance (its tones), on the square, for the paper's
    # outer composites. Measured (mixsyn, RMS(F r − y) µm, off → on) on two_modes_disturbed
    # and held-out seeds 100-102: composite 0.035 → 0.018, 0.038 → 0.012, 0.021 → 0.013,
    # 0.013 → 0.009; composite_ref 0.043 → 0.014, 0.035 → 0.010, 0.023 → 0.009, 0.014 →
    # 0.006 (pms reproduce: composite 0.036 → 0.019, composite_ref 0.045 → 0.023). Not
    # composite_inner (0.006 → 0.007 on seed 102); not composite_inner_ref (0.017 → 0.014, but
    # the learning rows run on it, and their 10 % monotonicity rule then failed on a curve flat
    # within noise: trial 6 13.6 % above the best of 0.0151 µm); not the sine, where the
    # channel's |1 − Ĝ Q| ≈ 1.3–1.8 at the harmonics amplifies the model's error
    # (composite_ref 0.089 → 0.089 on two_modes_disturbed, 0.010 → 0.020 on seed 100;
    # composite_inner 0.079 → 0.099). A channel whose loop fails with this K inside the sector
    # is left out, and the design says so (info["observer_refused"]).
    channel = bool(tones) and not sc.smooth and name in ("composite", "composite_ref")
    refused: str | None = None
    if channel:
        try:
            return _make_controller_with(
                name, model, fs, sc, {**common, "observer": True}, hinf, pid, outer_anti_windup
            )
        except DesignInfeasible as exc:
            if not str(exc).startswith("observer:"):
                raise
            refused = str(exc)
    ctrl = _make_controller_with(name, model, fs, sc, common, hinf, pid, outer_anti_windup)
    if refused is not None:
        ctrl.info["observer_refused"] = refused
    return ctrl


def _make_controller_with(
    name: str,
    model: Any,
    fs: float,
    sc: Scenario,
    common: dict[str, Any],
    hinf: Callable[[float | None], Any],
    pid: Any,
    outer_anti_windup: bool | str,
) -> CompositeDesign:
    """:func:`_make_controller`'s designs, with ``common`` as given."""
    if name == "feedforward":
        ctrl = design_composite(model, fs, feedback=None, **common)
    elif name == "feedback":
        ctrl = design_composite(model, fs, feedforward=False, feedback_design=hinf(None), **common)
    elif name == "pid_notch":
        ctrl = design_composite(
            model, fs, feedforward=False, feedback="pid_notch", feedback_design=pid, **common
        )
    elif name == "composite":
        ctrl = design_composite(
            model, fs, feedback_design=hinf(None), anti_windup=outer_anti_windup, **common
        )
    elif name == "composite_inner":
        ctrl = design_composite(model, fs, variant="inner", feedback_design=hinf(None), **common)
    elif name == "composite_ref":
        ctrl = design_composite(
            model,
            fs,
            reference_hz=sc.reference_hz,
            feedback_design=hinf(sc.reference_hz),
            anti_windup=outer_anti_windup,
            **common,
        )
    elif name == "composite_inner_ref":
        ctrl = design_composite(
            model,
            fs,
            variant="inner",
            reference_hz=sc.reference_hz,
            feedback_design=hinf(sc.reference_hz),
            **common,
        )
    else:
        raise ValueError(f"unknown controller {name!r}")
    ctrl.name = name
    return ctrl


def _feedback_summary(ctrl: CompositeDesign) -> dict[str, Any]:
    """|S| at the scenario frequencies and the design's own figures, for the report."""
    out = {
        "S_20Hz": float(ctrl.sensitivity(20.0)[0]),
        "S_600Hz": float(ctrl.sensitivity(600.0)[0]),
        "k_h_um_per_V": ctrl.k_h,
    }
    summary = ctrl.summary()
    for key in ("sector_um_per_V", "discrete_stable_over_sector", "discrete_max_pole_radius"):
        out[key] = summary[key]
    for key in (
        "gamma",
        "mu_peak",
        "design_gm",
        "design_pm",
        "design_crossover_hz",
        "robustly_stable",
        "method",
        "kp",
        "ki",
        "kd",
        "gain_margin",
        "phase_margin_deg",
        "mu_check",
        "robust_performance_proven",
        "controller_states",
        "model_error",
        "proof_notes",
    ):
        if key in ctrl.info:
            out[key] = ctrl.info[key]
    return out


def edge_timing(ctrl: CompositeDesign, step_um: float = 40.0) -> dict[str, float]:
    """When F r (with the controller's preview) reaches 90 % of an edge of r and when it stays
    within 1 % of it, in ms after r's edge (negative: before it)."""
    fs = ctrl.fs
    n0 = 2000
    r = np.concatenate([np.zeros(n0), np.full(n0, step_um)])
    pre = ctrl.prefilter
    from pms._core import SosFilter

    F = SosFilter(np.asarray(pre.sos))
    p = int(ctrl.preview)
    rf = F.apply(np.concatenate([r[p:], np.full(p, step_um)]))
    x = rf / step_um
    k90 = int(np.argmax(x >= 0.9))
    outside = np.nonzero(np.abs(x - 1) > 0.01)[0]
    k1 = int(outside[-1]) + 1 if len(outside) else 0
    return {"edge_90_ms": 1e3 * (k90 - n0) / fs, "edge_1pct_ms": 1e3 * (k1 - n0) / fs}


def _fmt_um(x: float) -> str:
    return f"{x:.3f} µm"


def verdicts(rows: list[dict[str, Any]], bench: str = "") -> list[str]:
    """Sentences computed from the rows only: does each composite beat each single path?"""
    out = []
    where = f"{bench}, " if bench else ""
    by = {(r["scenario"], r["controller"]): r for r in rows}
    for sc in dict.fromkeys(r["scenario"] for r in rows):
        metric = by.get((sc, "feedforward"), {}).get("scored_against", "F r")
        for comp, label in (
            ("composite", "the paper's architecture (composite)"),
            ("composite_ref", "the reference-aware composite"),
        ):
            c = by.get((sc, comp))
            if c is None:
                continue
            parts = []
            for single in ("feedforward", "feedback"):
                s = by.get((sc, single))
                if s is None:
                    continue
                ratio = s["rms_um"] / c["rms_um"]
                if c["rms_um"] < s["rms_um"]:
                    parts.append(f"better than {single} alone ({ratio:.2f}× lower)")
                else:
                    parts.append(
                        f"NOT better than {single} alone ({_fmt_um(s['rms_um'])}, "
                        f"{1 / ratio:.2f}× its error)"
                    )
            out.append(
                f"{where}{sc}: {label} scores RMS({metric} − y) = {_fmt_um(c['rms_um'])} "
                f"(true y): " + "; ".join(parts) + "."
            )
    return out


def _notes(
    designs: dict[str, dict[str, Any]],
    feedback: dict[str, dict[str, Any]],
    rows: list[dict[str, Any]] | None = None,
) -> list[str]:
    """What the table means (sentences computed from the rows), and the paper's slips."""
    notes: list[str] = []
    s600_paper = designs.get("sine600/composite", {}).get("S_600Hz")
    s600_ref = designs.get("sine600/composite_ref", {}).get("S_600Hz")
    if s600_paper is not None and s600_ref is not None:
        notes.append(
            f"With the paper's weights (eqs. 25–26) |S(j2π·600 Hz)| = {s600_paper:.2f} > 1: at the "
            "600 Hz reference that feedback amplifies whatever the feed-forward gets wrong. The "
            "reference-aware weight (a lightly damped resonant term at the reference frequency, "
            f"the internal-model principle) gives |S(j2π·600 Hz)| = {s600_ref:.3f}."
        )
    for label, d in feedback.items():
        mu = d.get("mu_peak")
        if mu is None:
            continue
        stable = d.get("discrete_stable_over_sector")
        notes.append(
            f"{label}: robust-performance µ = {mu:.2f} "
            + ("(< 1: met)" if mu < 1 else "(> 1: robust performance not proven)")
            + "; the sampled loop is "
            + ("stable" if stable else "NOT stable")
            + " for every hysteresis gain in the sector."
        )
    notes += [
        "Eq. (2): ξ_n1 = (1/(2R_V))·√(L_V/C_V); the paper prints √(L_V C_V).",
        (
            "Eqs. (11)–(12): ω_n2 = √((K_f + K_p/N²)/M) and 2ξ_n2ω_n2 = (C_f + C_p/N²)/M; the paper "
            "swaps stiffness and damping."
        ),
        (
            "Eq. (27) is not a usable controller for this plant with y in µm (the loop is unstable); "
            "read with y in metres it is stable but with a gain margin near 1.1 and almost no gain "
            "at 20 Hz. We design our own K with the paper's weights instead."
        ),
        (
            "The exact discrete inverse of the sampled plant is unstable (sampling zeros outside the "
            "unit circle); the feed-forward uses a ZPETC-like inverse, and F is what the sampled "
            "plant in series with that inverse really produces, so e = F r − y measures the truth."
        ),
        "The bench is not the design model: see the bench section for what differs.",
    ]
    return notes


#: The benches ``pms reproduce`` runs by default: the paper bench first, then named members of
#: ``pms.benches`` (each identified from its own recording).
DEFAULT_FAMILY = ("paper_like", "narrow_density", "delay_1", "delay_2_mode", "two_modes_disturbed")

#: Named members left out of the default set, and why (a failed identification is a bug, not a
#: skipped row: a member is named here, with the reason, until it is fixed). None today.
EXCLUDED: dict[str, str] = {}


@dataclass
class FamilyReport:
    """``reproduce_family``'s result: one :class:`Report` per bench, in run order."""

    reports: dict[str, Report]
    excluded: dict[str, str]
    fs: float
    seed: int
    method: str
    elapsed_s: float = 0.0
    paper_rms_um: dict[str, float] = field(default_factory=lambda: dict(PAPER_RMS_UM))

    def summary_rows(self) -> list[dict[str, Any]]:
        """Per bench and scenario: every controller's score and the issue-11 targets."""
        out = []
        for name, rep in self.reports.items():
            for sc in SCENARIOS:
                rows = {r["controller"]: r for r in rep.rows if r["scenario"] == sc}
                if not rows:
                    continue
                row: dict[str, Any] = {"bench": name, "scenario": sc}
                row["scored_against"] = next(iter(rows.values()))["scored_against"]
                for c, r in rows.items():
                    row[c] = r["rms_um"]
                row.update(targets(rows, sc, rep.floors.get(sc)))
                out.append(row)
        return out


#: Longest horizon of :func:`step_floor`'s least squares (samples): the bound's error has
#: decayed long before (the best correction settles within ~1 ms), and it keeps the solve small.
FLOOR_HORIZON = 1000


def step_floor(bench: Any, res: ClosedLoopResult, fs: float) -> dict[str, Any] | None:
    """The least RMS of the scored error that any causal controller leaves from the bench's
    output step alone, when the step lands inside the scored (second) half of ``res``'s run;
    None otherwise.

    The controller learns of the step from its first sample in y on; the bound is
    :func:`pms.design.observer.step_rejection_bound` on the bench's own stage (its true G with
    the delay and the extra modes, the hysteresis' nominal slope), from the run's own u as the
    base and within the amplifier's range, over the rest of the window (at most
    :data:`FLOOR_HORIZON` samples). Its Σ e²/fs spread over the scored half is a floor: what
    the step alone costs even with the rest of the error zero. The vibration and the noise add
    to it."""
    from pms.design.observer import step_rejection_bound
    from pms.hysteresis import nominal_slope

    dist = getattr(bench, "disturbance", None)
    stage = getattr(bench, "stage", None)
    if dist is None or stage is None or not dist.step_um:
        return None
    n = len(res.e)
    s = res.settled()
    k0 = int(np.ceil(dist.step_time_s * fs - 1e-9))
    if not s.start <= k0 < n - 1:
        return None
    h = min(n - k0, FLOOR_HORIZON)
    slope = float(nominal_slope(stage.hysteresis))
    lo, hi = res.u_limits if res.u_limits is not None else (None, None)
    b = step_rejection_bound(
        stage,
        fs,
        step_um=float(dist.step_um),
        u_base=res.u[k0 : k0 + h],
        slope=slope,
        u_min=lo,
        u_max=hi,
    )
    window_s = (n - s.start) / fs
    return {
        "step_um": float(dist.step_um),
        "step_time_s": float(dist.step_time_s),
        "window_s": window_s,
        "horizon_samples": int(h),
        "slope_um_per_V": slope,
        "ise_um2_s": b["ise_um2_s"],
        "ise_unit_ms": b["ise_unit_ms"],
        "peak_V": b["peak_V"],
        "floor_rms_um": float(np.sqrt(b["ise_um2_s"] / window_s)),
    }


#: Issue 11's targets (µm, true y).
TARGETS_UM = {"sine600": 0.05, "square20": 0.10}


def targets(
    rows: dict[str, dict[str, Any]], scenario: str, floor: dict[str, Any] | None = None
) -> dict[str, Any]:
    """Which of issue 11's targets the rows of one bench and scenario meet.

    ``floor``: :func:`step_floor` of the scenario, when the bench's output step lands in the
    scored half; ``floor_um`` is then its RMS and ``target_feasible`` whether it leaves room
    for the target at all (a target below what any causal controller can reach is reported
    as infeasible, with the number, not as met or quietly dropped).

    ``target_met``: sine600 — composite_ref RMS(r − y) ≤ 0.05 µm; square20 — composite RMS(F r − y)
    ≤ 0.10 µm; ``inner_ref_target_met``: composite_inner_ref within the same bound. ``composite_beats_single``: the paper's composite below feed-forward alone and
    feedback alone. ``u_in_range``: no controller's u left the amplifier range (u is clamped by
    construction; this checks the clamp) and no fault.
    """
    lim = TARGETS_UM.get(scenario)
    comp = "composite_ref" if scenario == "sine600" else "composite"
    out: dict[str, Any] = {"target_controller": comp, "target_um": lim}
    if lim is not None and comp in rows:
        out["target_met"] = bool(rows[comp]["rms_um"] <= lim)
    if floor is not None:
        out["floor_um"] = floor["floor_rms_um"]
        if lim is not None:
            out["target_feasible"] = bool(floor["floor_rms_um"] <= lim)
    c = rows.get("composite")
    singles = [rows[s]["rms_um"] for s in ("feedforward", "feedback") if s in rows]
    if c is not None and singles:
        out["composite_beats_single"] = bool(c["rms_um"] < min(singles))
    cr = rows.get("composite_ref")
    if cr is not None and singles:
        out["composite_ref_beats_single"] = bool(cr["rms_um"] < min(singles))
    # the same bounds for the reference-aware inner composite, which rejects the identified
    # output tones (the variant for a disturbed stage: README, output disturbances)
    ci = rows.get("composite_inner_ref")
    if ci is not None:
        if lim is not None:
            out["inner_ref_target_met"] = bool(ci["rms_um"] <= lim)
        if singles:
            out["inner_ref_beats_single"] = bool(ci["rms_um"] < min(singles))
    out["no_fault"] = not any(r["fault"] for r in rows.values())
    return out


def reproduce_family(
    names: tuple[str, ...] | list[str] | None = None,
    *,
    fs: float = 20000.0,
    seed: int = 0,
    out: str | Path | None = None,
    method: str = "auto",
    identify: bool | None = None,
    duration_scale: float = 1.0,
    figures: bool = True,
    progress: Callable[[str], None] | None = None,
    synthesis_options: dict[str, Any] | None = None,
    jobs: int = 1,
    model_error: bool = False,
    learning: bool = True,
) -> FamilyReport:
    """:func:`reproduce` on each named bench of ``pms.benches.named()`` (default
    :data:`DEFAULT_FAMILY`), identification from each bench's own recording included.

    With ``out``: ``out/report.md`` and ``out/report.json`` (a summary table, then one table per
    bench) and each bench's own report in ``out/<name>/`` (figures for the first bench only,
    with ``figures``). Raises whatever a bench's identification or design raises.

    method: the feedback synthesis, "dk", "mixsyn" or "rank_one" for every bench, or "auto"
    (default): D-K iteration (the paper's) on the paper bench and one H∞ mixed-sensitivity
    solve on the family members, which keeps the whole run within about three minutes on two
    cores (each bench's report says which it used).
    model_error: as for :func:`reproduce` (each bench's identified W_m in its designs).
    jobs: benches run in that many worker processes at once (1: in this process). With
    jobs > 1 the workers print their progress to stderr themselves (``progress`` is called
    when each bench is done).
    """
    from pms import benches as _benches
    from pms.paper.report import write_family_report

    t0 = time.perf_counter()
    say = progress if progress is not None else (lambda msg: None)
    named = _benches.named()
    names = tuple(DEFAULT_FAMILY if names is None else names)
    unknown = [n for n in names if n not in named]
    if unknown:
        raise ValueError(f"unknown bench(es) {unknown}; the named members are {list(named)}")

    def kwargs(i: int, name: str) -> dict[str, Any]:
        return {
            "fs": fs,
            "seed": seed,
            "out": None if out is None else Path(out) / name,
            "method": (
                ("dk" if name == "paper_like" else "mixsyn") if method == "auto" else method
            ),
            "identify": identify,
            "duration_scale": duration_scale,
            "figures": figures and i == 0,
            "synthesis_options": synthesis_options,
            "model_error": model_error,
            "learning": learning,
        }

    reports: dict[str, Report] = {}
    if jobs > 1 and len(names) > 1:
        import concurrent.futures as cf
        import multiprocessing as mp

        say(f"running {len(names)} benches in {min(jobs, len(names))} worker processes ...")
        # One BLAS thread per worker (read when a spawned worker imports numpy): the workers
        # already use the cores, and threaded BLAS on small matrices fought over them (a fit
        # took twice as long with it on this two-core machine).
        os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
        os.environ.setdefault("OMP_NUM_THREADS", "1")
        ctx = mp.get_context("spawn")
        with cf.ProcessPoolExecutor(max_workers=min(jobs, len(names)), mp_context=ctx) as pool:
            futures = {
                name: pool.submit(_run_named, name, kwargs(i, name), progress is not None)
                for i, name in enumerate(names)
            }
            for name in names:
                reports[name] = futures[name].result()
                say(f"== {name} done ==")
    else:
        for i, name in enumerate(names):
            say(f"== bench {i + 1}/{len(names)}: {name} ==")
            reports[name] = reproduce(
                named[name],
                progress=lambda msg, name=name: say(f"[{name}] {msg}"),
                **kwargs(i, name),
            )
    excluded = {k: v for k, v in EXCLUDED.items() if k not in names}
    fam = FamilyReport(reports, excluded, float(fs), int(seed), method)
    fam.elapsed_s = time.perf_counter() - t0
    if out is not None:
        write_family_report(fam, out)
    return fam


def _run_named(name: str, kw: dict[str, Any], verbose: bool) -> Report:
    """A worker process's job: :func:`reproduce` on ``pms.benches.named()[name]``."""
    import sys

    from pms import benches as _benches

    t0 = time.perf_counter()

    def say(msg: str) -> None:
        print(f"[{time.perf_counter() - t0:6.1f} s] [{name}] {msg}", file=sys.stderr, flush=True)

    return reproduce(_benches.named()[name], progress=say if verbose else None, **kw)
