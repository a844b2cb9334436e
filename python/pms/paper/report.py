"""Writing the reproduction report: ``report.json`` (the rows and designs) and ``report.md``."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np

from pms.paper.scenarios import SCENARIOS

__all__ = [
    "CONTROLLER_LABELS",
    "format_family_table",
    "format_table",
    "report_dict",
    "report_markdown",
    "write_family_report",
    "write_report",
]


def to_jsonable(obj: Any) -> Any:
    """Plain JSON values for the report (dataclasses as dicts, arrays as lists, others as repr).

    The report is for reading, not for loading back: model files go through ``pms.save``.
    """
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {k: to_jsonable(v) for k, v in dataclasses.asdict(obj).items()}
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, float | int | str | bool) or obj is None:
        return obj
    return repr(obj)


_CAPTIONS = {
    **{k: v for sc in SCENARIOS.values() for k, v in sc.figure_captions().items()},
    "sensitivity": "Sensitivity |S| of the feedback designs",
    "hysteresis": "Hysteresis loops of the design model's Preisach operator (cf. Fig. 7)",
    "preisach_density": "Preisach density of the design model (cf. Fig. 14)",
    "bode": "Bode plot of the design model's linear dynamics G",
    "learning_convergence": "Iterative learning control: RMS of target − y per trial (log scale)",
    "learning_errors": "Iterative learning control: target − y before learning and after",
}

#: Learning targets of the issue (µm, validated RMS on the true y).
LEARNING_TARGETS_UM = {"sine600": 0.02, "square20": 0.03, "raster": 0.03}


def learning_table_rows(rows: list[dict[str, Any]]) -> list[list[str]]:
    """One markdown row per learning row: what it learned, before, after, checks."""
    out = []
    for r in rows:
        tgt = LEARNING_TARGETS_UM.get(r["scenario"])
        v = r.get("validated_rms_um")
        out.append(
            [
                r["scenario"],
                f"{r['target']} − y",
                _fmt(r.get("first_true_rms_um")),
                _fmt(min(r["rms_um"]) if r.get("rms_um") else None),
                _fmt(v),
                "—"
                if tgt is None or v is None
                else ("met" if v <= tgt else "**missed**") + f" (≤ {tgt:g})",
                _fmt(len(r.get("rms_um", ()))),
                _fmt(r.get("monotone")),
                _fmt(r.get("monotone_noise")),
                _fmt(r.get("u_in_range")),
                _fmt(r.get("rho")),
            ]
        )
    return out


LEARNING_HEADER = [
    "scenario",
    "scored",
    "trial 1, true y (µm)",
    "best trial, measured (µm)",
    "validated, true y (µm)",
    "target",
    "trials",
    "monotone (10 %)",
    "monotone (10 %, beyond 3σ of noise)",
    "u in range",
    "ρ",
]


def _fmt(x: Any, nd: int = 3) -> str:
    if x is None:
        return "—"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, float):
        if x != 0 and (abs(x) < 1e-3 or abs(x) >= 1e5):
            return f"{x:.3g}"
        return f"{x:.{nd}f}"
    return str(x)


_COLUMNS = (
    ("rms_r_true_um", "r−y true"),
    ("rms_r_meas_um", "r−y meas"),
    ("rms_fr_true_um", "Fr−y true"),
    ("rms_fr_meas_um", "Fr−y meas"),
    ("peak_um", "peak"),
)

#: What each controller is, for the tables (the paper's architecture named as such).
CONTROLLER_LABELS = {
    "feedforward": "feed-forward only, Γ̂⁻¹(Ĝ⁻¹F r)",
    "feedback": "H∞ feedback only (paper weights)",
    "pid_notch": "PID + notch feedback only",
    "composite": "the paper's architecture: outer loop, paper weights",
    "composite_inner": "feedback inside Γ̂⁻¹, paper weights",
    "composite_ref": "outer loop, reference-aware weights",
    "composite_inner_ref": "feedback inside Γ̂⁻¹, reference-aware weights",
}


def _paper_cell(report: Any, r: dict[str, Any]) -> str:
    if r["controller"] != "composite":
        return ""
    paper = report.paper_rms_um.get(r["scenario"])
    return "" if paper is None else f"{paper:.2f}"


def format_table(report: Any) -> str:
    """One bench's table as fixed-width text (what the CLI prints), every controller, the
    paper's numbers beside the paper's architecture (compare with "Fr−y meas" for the square
    and "r−y meas" for the sine: what the paper's LVDT read)."""
    head = f"{'scenario':<9} {'controller':<20}" + "".join(f" {h:>10}" for _, h in _COLUMNS)
    head += f" {'u (V)':>13} {'paper':>6}"
    title = f"bench {report.name} ({report.method}): RMS (µm) over the settled half, LVDT noise on"
    lines = [title, head, "-" * len(head)]
    for r in report.rows:
        cells = "".join(f" {r[k]:>10.3f}" for k, _ in _COLUMNS)
        u = f"{r['u_min_V']:.1f}…{r['u_max_V']:.1f}"
        flag = " FAULT" if r["fault"] else ""
        lines.append(
            f"{r['scenario']:<9} {r['controller']:<20}{cells} {u:>13} "
            f"{_paper_cell(report, r):>6}{flag}"
        )
    for r in getattr(report, "learning", []):
        lines.append(
            f"learning {r['scenario']:<9} ({r['target']} − y): trial 1 {r['first_true_rms_um']:.4f}"
            f" → validated {r['validated_rms_um']:.4f} µm (true y) after {len(r['rms_um'])} trials"
        )
    lines.append(
        "peak: of the scored error (sine: r − y; square: F r − y), true y. paper: the paper's "
        "RMS beside its architecture (composite); it measured r − y (sine) and F r − y (square) "
        "with its LVDT, i.e. the 'meas' columns."
    )
    return "\n".join(lines)


def format_family_table(fam: Any) -> str:
    """The summary table of a family run (scored error per bench, scenario and controller)."""
    rows = fam.summary_rows()
    ctrls = [c for c in CONTROLLER_LABELS if any(c in r for r in rows)]
    short = {
        "feedforward": "ff",
        "feedback": "fb",
        "pid_notch": "pid",
        "composite": "comp*",
        "composite_inner": "inner",
        "composite_ref": "comp_ref",
        "composite_inner_ref": "inner_ref",
    }
    head = f"{'bench':<15} {'scenario':<9} {'scored':<6}" + "".join(
        f" {short[c]:>9}" for c in ctrls
    )
    head += "  target  comp*<ff,fb  ref<ff,fb  inner_ref: bound <ff,fb"
    lines = ["summary: RMS of the scored error (µm, true y)", head, "-" * len(head)]
    for r in rows:
        cells = "".join(f" {r[c]:>9.3f}" if c in r else f" {'':>9}" for c in ctrls)
        tgt = _target_cell(r, md=False)
        lines.append(
            f"{r['bench']:<15} {r['scenario']:<9} {r['scored_against']:<6}{cells}  "
            f"{tgt:<7} {_yn(r.get('composite_beats_single')):<11} "
            f"{_yn(r.get('composite_ref_beats_single')):<10} "
            f"{_met(r.get('inner_ref_target_met')):<6} {_yn(r.get('inner_ref_beats_single'))}"
        )
    lines.append(
        "comp* = the paper's architecture (outer loop, paper weights). target: sine600 "
        "composite_ref ≤ 0.05 µm RMS(r − y); square20 composite ≤ 0.10 µm RMS(F r − y). "
        "inner_ref: the same bound for composite_inner_ref (feedback inside Γ̂⁻¹). Every "
        "composite rejects the identified output tones (outer loop: through Γ̂⁻¹, beside K)."
    )
    for name, why in fam.excluded.items():
        lines.append(f"not run: {name} — {why}")
    return "\n".join(lines)


def _target_cell(r: dict[str, Any], md: bool) -> str:
    """The target verdict of a summary row, with the floor where the target is infeasible."""
    tm = r.get("target_met")
    if tm is None:
        return "—"
    if tm:
        return "met"
    miss = "**missed**" if md else "MISSED"
    if r.get("target_feasible") is False:
        return f"{miss} (infeasible: floor {r['floor_um']:.4f})"
    return miss


def _yn(x: Any) -> str:
    return "—" if x is None else ("yes" if x else "NO")


def _met(x: Any) -> str:
    return "—" if x is None else ("met" if x else "MISSED")


def report_dict(report: Any) -> dict[str, Any]:
    """The JSON document: rows first, then everything needed to read them."""
    return to_jsonable(
        {
            "rows": report.rows,
            "paper_rms_um": report.paper_rms_um,
            "controllers": CONTROLLER_LABELS,
            "fs_hz": report.fs,
            "seed": report.seed,
            "method": report.method,
            "design_model": report.design_model,
            "bench": report.bench,
            "feedback_designs": report.feedback_designs,
            "prefilters": report.prefilters,
            "identification": report.identification,
            "designs": report.designs,
            "eq27": report.eq27,
            "notes": report.notes,
            "figures": report.figures,
            "elapsed_s": report.elapsed_s,
            "learning": getattr(report, "learning", []),
            "floors": getattr(report, "floors", {}),
        }
    )


def _md_table(header: list[str], rows: list[list[str]]) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return out


def _eq27_lines(eq27: Any) -> list[str]:
    if eq27 is None:
        return ["(the eq. 27 cross-check is not available in this build)"]
    if not isinstance(eq27, dict):
        return [f"    {eq27}"]
    lines = []
    units = {"um": "y in µm", "m": "y in metres"}
    loops = {k: v for k, v in eq27.items() if isinstance(v, dict)}
    if loops:
        keys = ["stable", "gm", "pm", "crossover_hz", "S_20hz", "S_600hz", "L_20hz"]
        rows = [[units.get(k, k)] + [_fmt(v.get(c)) for c in keys] for k, v in loops.items()]
        lines += _md_table(
            [
                "K27 closed around",
                "stable",
                "gain margin",
                "phase margin (°)",
                "crossover (Hz)",
                "abs S(20 Hz)",
                "abs S(600 Hz)",
                "abs L(20 Hz)",
            ],
            rows,
        )
    lines.append("")
    for k, v in eq27.items():
        if not isinstance(v, dict):
            lines.append(f"- {k}: {_fmt(v)}")
    lines += [
        "",
        (
            "The paper's printed K (eq. 27) is a cross-check, not a target: with y in µm the loop is "
            "unstable; with y in metres it is stable but its gain margin is near 1.1 and it has "
            "almost no gain at 20 Hz, so it cannot deliver the reported tracking."
        ),
    ]
    return lines


def bench_table_md(report: Any) -> list[str]:
    """One bench's table (every controller, both errors, true and measured) and its sentences."""
    rows = []
    for r in report.rows:
        rows.append(
            [
                r["scenario"],
                f"`{r['controller']}`" + (" (FAULT)" if r["fault"] else ""),
                CONTROLLER_LABELS.get(r["controller"], ""),
                *(_fmt(r[k]) for k, _ in _COLUMNS),
                f"{r['u_min_V']:.1f} … {r['u_max_V']:.1f}"
                + (
                    f" ({r['u_at_limit_samples']} at a limit)"
                    if r.get("u_at_limit_samples")
                    else ""
                ),
                _paper_cell(report, r),
            ]
        )
    L = _md_table(
        [
            "scenario",
            "controller",
            "what it is",
            "RMS r − y, true (µm)",
            "RMS r − y, measured (µm)",
            "RMS F r − y, true (µm)",
            "RMS F r − y, measured (µm)",
            "peak of the scored error (µm)",
            "u over the settled half (V; samples of the run at a limit)",
            "paper (µm)",
        ],
        rows,
    )
    pf = getattr(report, "prefilters", {}) or {}
    sq = pf.get("square20", {})
    L += [
        "",
        (
            "Scored error: sine600 against r itself (the paper's e = r − y; F is exact at 600 Hz "
            "and its first three harmonics), square20 against F r (F a smoothing pre-filter"
            + (
                f", {sq['corner_hz']:.0f} Hz Bessel corner: F r reaches 90 % of an edge "
                f"{sq['edge_90_ms']:.2f} ms after r's edge and stays within 1 % from "
                f"{sq['edge_1pct_ms']:.2f} ms"
                if "edge_90_ms" in sq
                else ""
            )
            + "). 'measured' includes the LVDT noise, as the paper's numbers do: compare the "
            "paper's 0.78 µm with r − y measured (sine) and its 0.19 µm with F r − y measured "
            "(square), on the row of its architecture, `composite`."
        ),
        "",
    ]
    from pms.paper.reproduce import verdicts

    L += [f"- {v}" for v in verdicts(report.rows)]
    L += [f"- {v}" for v in paper_comparison(report)]
    L.append("")
    return L


def paper_comparison(report: Any) -> list[str]:
    """The paper's architecture against the paper's numbers, on what the paper measured."""
    out = []
    for sc, paper in report.paper_rms_um.items():
        try:
            r = report.row(sc, "composite")
        except KeyError:
            continue
        what = "r − y" if r["scored_against"] == "r" else "F r − y"
        x = r["paper_metric_um"]
        rel = "lower than" if x < paper else "not lower than"
        out.append(
            f"{sc}: the paper's architecture (`composite`) gives RMS({what}) = {x:.3f} µm on the "
            f"measured y, {rel} the paper's {paper:.2f} µm ({paper / x:.1f}× ratio paper/ours)."
        )
    return out


def _proven(d: dict[str, Any]) -> str:
    """'proven' / 'not proven (µ …)' / '—' for a feedback design's robust performance."""
    p = d.get("robust_performance_proven")
    if p is None:
        return "—"
    what = " (with W_m)" if d.get("model_error") else " (sector only)"
    return ("proven" if p else "not proven") + what


def report_markdown(report: Any) -> str:
    """report.md: the table, the designs' |S|, the eq. 27 check, the bench and the notes."""
    L: list[str] = ["# pms reproduce — paper §5.3 on a simulated bench", ""]
    L += [
        (
            f"Control rate {report.fs:g} Hz, seed {report.seed}, feedback synthesis `{report.method}`. "
            f"Design model: {report.design_model}. Run time {report.elapsed_s:.1f} s."
        ),
        "",
        "## Tracking error (RMS over the settled second half, LVDT noise on)",
        "",
    ]
    L += bench_table_md(report)
    L += ["", "## Feedback designs: sensitivity at the reference frequencies", ""]
    frows = []
    order = sorted(report.feedback_designs, key=lambda k: ("PID" in k, "reference" in k, k))
    for label in order:
        d = report.feedback_designs[label]
        rs = d.get("discrete_stable_over_sector")
        frows.append(
            [
                label,
                _fmt(d.get("S_20Hz")),
                _fmt(d.get("S_600Hz")),
                _fmt(d.get("gamma")),
                _fmt(d.get("mu_check", d.get("mu_peak"))),
                _proven(d),
                _fmt(d.get("controller_states")),
                _fmt(d.get("design_gm", d.get("gain_margin"))),
                _fmt(d.get("design_pm", d.get("phase_margin_deg")), 1),
                "—" if rs is None else _fmt(bool(rs)),
            ]
        )
    L += _md_table(
        [
            "feedback",
            "abs S(20 Hz)",
            "abs S(600 Hz)",
            "γ",
            "µ (independent grid)",
            "robust performance",
            "K states",
            "gain margin",
            "phase margin (°)",
            "sampled loop stable over the hysteresis sector",
        ],
        frows,
    )
    L += [
        "",
        (
            "|S| = |1/(1 + k_h G K)| on the design model. With the paper's weights |S| exceeds 1 near "
            "600 Hz, so that feedback amplifies the feed-forward error there; the reference-aware "
            "design (`composite_ref`) adds a resonant term at the reference frequency to the "
            "sensitivity weight. µ is the robust-performance bound of the design's structure "
            "(hysteresis sector, the identification's model error W_m when it is in the design, "
            "performance) on a dense grid independent of the design grid: 'proven' when µ < 1 "
            "there and the sampled loop is stable over the sector; margins are the synthesis' own; the "
            "last column checks the loop as it runs (ZOH plant, discretised K) for every static "
            "hysteresis gain in the sector [k_min, k_max] derived from the Preisach model."
        ),
        "",
        "## Pre-filters F",
        "",
    ]
    prow = [
        [
            sc,
            "exact at f_ref + harmonics" if d.get("exact_at_reference") else "smoothing",
            _fmt(d["corner_hz"], 0),
            _fmt(d["reference_hz"], 0),
            f"{d['max_abs_error']:.2e}" if "max_abs_error" in d else "—",
            f"{d['max_phase_mrad']:.2e}" if "max_phase_mrad" in d else "—",
            str(d["preview_samples"]),
            _fmt(d.get("edge_90_ms"), 2) if "edge_90_ms" in d else "—",
            _fmt(d.get("edge_1pct_ms"), 2) if "edge_1pct_ms" in d else "—",
        ]
        for sc, d in report.prefilters.items()
    ]
    L += _md_table(
        [
            "scenario",
            "F",
            "Bessel corner (Hz)",
            "reference (Hz)",
            "max abs(F − 1), f_ref … 4 f_ref",
            "max abs(arg F) (mrad)",
            "preview (samples)",
            "edge: 90 % at (ms)",
            "edge: within 1 % from (ms)",
        ],
        prow,
    )
    L += [
        "",
        (
            "F is the whole reference path as the loop runs it, preview included: F·z^preview. For "
            "the sine it carries a short FIR correction C(z), solved so that F·C·z^preview = 1 at "
            "DC, f_ref and three harmonics (`pms.design.feedforward.exact_at_reference`); for the "
            "square it is the Bessel smoothing pre-filter (edge times after r's edge)."
        ),
        "",
    ]
    if getattr(report, "learning", None):
        L += [
            "## Learning control (ILC on the reference-aware inner composite)",
            "",
            (
                "`pms.learn` on each scenario's `composite_inner_ref` (Γ̂⁻¹ linearises what the "
                "learned command adds) and on a 100 Hz raster "
                "(10–70 µm, rounded turnarounds), trials from rest with fresh LVDT noise, the "
                "learning model the identified one with its W_m; 'validated' is one more trial "
                "with new noise on the learned command, scored on the true y over the settled half."
            ),
            "",
        ]
        L += _md_table(LEARNING_HEADER, learning_table_rows(report.learning))
        L += [""]
    L += [
        "## The paper's printed controller, eq. (27)",
        "",
    ]
    L += _eq27_lines(report.eq27)
    L += ["", "## The bench", ""]
    L.append(
        "The controllers never see these parameters (they are designed on the model identified "
        "from the bench's own recording), and its LVDT noise is drawn from its own seed."
    )
    L.append("")
    for k, v in report.bench.items():
        if isinstance(v, list):
            v = ", ".join(str(x) if isinstance(x, list) else f"{x:.4g}" for x in v) or "none"
        elif isinstance(v, dict) and k == "perturbation":
            v = ", ".join(f"{a} {b:+.0%}" for a, b in v.items())
        elif isinstance(v, dict):
            v = ", ".join(f"{a} {b:.4g}" for a, b in v.items())
        elif isinstance(v, float):
            v = f"{v:.6g}"
        L.append(f"- {k}: {v}")
    if report.identification:
        L += ["", "## Identification of the bench", "", "```"]
        L += str(report.identification.get("summary", "")).splitlines()
        L += ["```"]
    L += ["", "## Notes, and what we corrected in the paper", ""]
    L += [f"- {n}" for n in report.notes]
    if report.figures:
        L += ["", "## Figures", ""]
        for name, path in report.figures.items():
            caption = _CAPTIONS.get(name, name)
            L += [f"### {caption}", "", f"![{name}]({Path(path).name})", ""]
    return "\n".join(L) + "\n"


def write_report(report: Any, out: str | Path) -> dict[str, Path]:
    """Write report.json and report.md into ``out``; return their paths."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    pj = out / "report.json"
    pm = out / "report.md"
    pj.write_text(json.dumps(report_dict(report), indent=2, ensure_ascii=False) + "\n")
    pm.write_text(report_markdown(report))
    return {"json": pj, "md": pm}


def family_markdown(fam: Any) -> str:
    """The family report: the summary table, then one table per bench."""
    L = ["# pms reproduce — paper §5.3 on the paper bench and members of `pms.benches`", ""]
    L += [
        (
            f"Control rate {fam.fs:g} Hz, noise seed {fam.seed}, feedback synthesis `{fam.method}`. "
            f"Every bench identified from its own recording (`pms.identify.identify`). "
            f"Wall time {fam.elapsed_s:.1f} s."
        ),
        "",
        "## Summary: RMS of the scored error (µm, true y)",
        "",
    ]
    rows = fam.summary_rows()
    ctrls = [c for c in CONTROLLER_LABELS if any(c in r for r in rows)]
    table = []
    for r in rows:
        table.append(
            [r["bench"], r["scenario"], f"{r['scored_against']} − y"]
            + [_fmt(r.get(c)) for c in ctrls]
            + [
                _target_cell(r, md=True),
                _yn(r.get("composite_beats_single")),
                _yn(r.get("composite_ref_beats_single")),
                _met(r.get("inner_ref_target_met")),
                _yn(r.get("inner_ref_beats_single")),
            ]
        )
    L += _md_table(
        ["bench", "scenario", "scored"]
        + [f"`{c}`" for c in ctrls]
        + [
            "target (sine: composite_ref ≤ 0.05; square: composite ≤ 0.10)",
            "composite < ff and fb",
            "composite_ref < ff and fb",
            "composite_inner_ref within the same bound",
            "composite_inner_ref < ff and fb",
        ],
        table,
    )
    L += [
        "",
        "`composite` is the paper's architecture (outer loop, paper weights).",
        "",
    ]
    n_t = sum(1 for r in rows if r.get("target_met") is not None)
    n_met = sum(1 for r in rows if r.get("target_met"))
    n_b = sum(1 for r in rows if r.get("composite_beats_single") is not None)
    n_bm = sum(1 for r in rows if r.get("composite_beats_single"))
    infeasible = [r for r in rows if r.get("target_feasible") is False]
    L.append(
        f"Computed from the table: the target holds on {n_met} of {n_t} bench × scenario cells; "
        f"the paper's composite beats both feed-forward alone and feedback alone on {n_bm} of "
        f"{n_b}."
    )
    if infeasible:
        L.append("")
        L.append(
            "Infeasible cells: "
            + "; ".join(
                f"{r['bench']} {r['scenario']} (its output step lands in the scored half: the "
                f"least RMS any causal controller leaves from the step alone is "
                f"{r['floor_um']:.4f} µm, not below the {r['target_um']:g} µm target)"
                for r in infeasible
            )
            + ". The floor is the bounded least-squares correction on the bench's own stage "
            "from the step's first sample on (`pms.paper.reproduce.step_floor`)."
        )
    learn = [(n, r) for n, rep in fam.reports.items() for r in getattr(rep, "learning", [])]
    if learn:
        L += ["", "## Learning control (validated RMS on the true y, µm)", ""]
        L += _md_table(
            ["bench", *LEARNING_HEADER],
            [[n, *row] for (n, _), row in zip(learn, learning_table_rows([r for _, r in learn]))],
        )
    if fam.excluded:
        L += ["", "## Benches not run", ""]
        L += [f"- `{k}`: {v}" for k, v in fam.excluded.items()]
    for name, rep in fam.reports.items():
        L += ["", f"## Bench `{name}`", ""]
        L.append(
            f"Design model: {rep.design_model}. Details: [{name}/report.md]({name}/report.md)."
        )
        L.append("")
        L += bench_table_md(rep)
    return "\n".join(L) + "\n"


def write_family_report(fam: Any, out: str | Path) -> dict[str, Path]:
    """Write the family's report.json and report.md into ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    doc = to_jsonable(
        {
            "summary": fam.summary_rows(),
            "excluded": fam.excluded,
            "paper_rms_um": fam.paper_rms_um,
            "fs_hz": fam.fs,
            "seed": fam.seed,
            "method": fam.method,
            "elapsed_s": fam.elapsed_s,
            "benches": {n: report_dict(r) for n, r in fam.reports.items()},
        }
    )
    pj = out / "report.json"
    pm = out / "report.md"
    pj.write_text(json.dumps(doc, indent=2, ensure_ascii=False) + "\n")
    pm.write_text(family_markdown(fam))
    return {"json": pj, "md": pm}
