"""``reproduce()`` on short runs with a fast design: the report's structure, the ordering of the
controllers, the files it writes, and the ``pms reproduce`` command."""

from __future__ import annotations

import json

import numpy as np
import pms
import pytest
from pms import paper as X
from pms.paper.reproduce import LEARNING_TRIALS

FS = 20000.0


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    """One short reproduce (runs at 60 % length, one H∞ solve per weight set), written to disk."""
    out = tmp_path_factory.mktemp("reproduce")
    messages: list[str] = []
    report = X.reproduce(
        fs=FS,
        seed=3,
        out=out,
        method="mixsyn",
        identify=False,
        duration_scale=0.6,
        progress=messages.append,
    )
    return report, out, messages


def test_rows_have_every_scenario_and_controller(quick):
    report, _, _ = quick
    keys = {(r["scenario"], r["controller"]) for r in report.rows}
    assert keys == {(s, c) for s in X.SCENARIOS for c in X.CONTROLLERS}
    for r in report.rows:
        assert set(r) >= {
            "scenario",
            "controller",
            "rms_um",
            "rms_r_true_um",
            "rms_r_meas_um",
            "rms_fr_true_um",
            "rms_fr_meas_um",
            "peak_um",
            "paper_metric_um",
            "amplitude_um",
        }
        assert np.isfinite(r["rms_um"]) and r["rms_um"] > 0
        assert r["peak_um"] >= r["rms_um"]
        # the scored error is the paper's: r − y for the sine, F r − y for the square
        key = "rms_r_true_um" if r["scenario"] == "sine600" else "rms_fr_true_um"
        assert r["rms_um"] == r[key]
        meas = "rms_r_meas_um" if r["scenario"] == "sine600" else "rms_fr_meas_um"
        assert r["paper_metric_um"] == r[meas]
        assert not r["fault"]
        # u never leaves the amplifier range
        assert report.bench["u_min_V"] <= r["u_min_V"] <= r["u_max_V"] <= report.bench["u_max_V"]
    assert report.row("square20", "feedforward")["amplitude_um"] == pytest.approx(20.0, rel=0.05)
    assert report.row("sine600", "feedforward")["amplitude_um"] == pytest.approx(10.0, rel=0.06)


def test_measured_error_includes_the_lvdt_noise(quick):
    """measured² ≈ true² + noise² (0.01 µm RMS, independent of the error)."""
    report, _, _ = quick
    for r in report.rows:
        for a, b in (("rms_r_true_um", "rms_r_meas_um"), ("rms_fr_true_um", "rms_fr_meas_um")):
            expect = np.hypot(r[a], 0.01)
            assert r[b] == pytest.approx(expect, rel=0.25, abs=0.003), (r["controller"], a)


def test_sentences_follow_the_numbers(quick):
    """Every verdict sentence says 'better' only when the rows say so."""
    from pms.paper.reproduce import verdicts

    report, _, _ = quick
    lines = verdicts(report.rows)
    assert lines
    for sc in X.SCENARIOS:
        for comp in ("composite", "composite_ref"):
            c = report.row(sc, comp)["rms_um"]
            label = "paper's architecture" if comp == "composite" else "reference-aware"
            line = next(x for x in lines if x.startswith(sc) and label in x)
            for single in ("feedforward", "feedback"):
                s = report.row(sc, single)["rms_um"]
                better = (
                    f"better than {single} alone" in line
                    and f"NOT better than {single}" not in line
                )
                assert better == (c < s), line


def test_composite_ref_beats_single_paths(quick):
    """On the nominal design (no identification), the reference-aware composite beats both
    single paths on both scenarios; the table says so for whichever is true."""
    report, _, _ = quick
    for sc in X.SCENARIOS:
        c = report.row(sc, "composite_ref")["rms_um"]
        assert c < report.row(sc, "feedback")["rms_um"]
        assert c < report.row(sc, "pid_notch")["rms_um"]


def test_reference_aware_design_fixes_600hz(quick):
    report, _, _ = quick
    paper = report.designs["sine600/composite"]
    ref = report.designs["sine600/composite_ref"]
    assert paper["S_600Hz"] > 1.2  # the paper's weights amplify the FF error at 600 Hz
    # no longer amplifying the feed-forward error at the reference (the synthesis asks for
    # |S| ≤ 1/5 there and keeps robust stability), and stable over the hysteresis sector as run
    assert ref["S_600Hz"] < 0.5
    assert ref["discrete_stable_over_sector"]
    assert ref["F_gain_at_scenario"] == pytest.approx(1.0, abs=1e-3)  # exact at 600 Hz
    assert (
        report.row("sine600", "composite_ref")["rms_um"]
        < report.row("sine600", "composite")["rms_um"]
    )


def test_files_written(quick):
    report, out, messages = quick
    data = json.loads((out / "report.json").read_text())
    assert data["rows"] == report.rows
    md = (out / "report.md").read_text()
    for needle in (
        "0.19",
        "0.78",
        "S(600 Hz)",
        "eq. (27)",
        "square20",
        "sine600",
        "RMS r − y, measured",
        "RMS F r − y, true",
        "the paper's architecture",
    ):
        assert needle in md
    for name in (
        "fig15_square20_tracking",
        "fig16_square20_voltage",
        "fig17_sine600_tracking",
        "fig18_sine600_voltage",
    ):
        p = out / f"{name}.png"
        assert p.exists() and p.stat().st_size > 10_000
        assert report.figures[name] == str(p)
    assert any("running" in m for m in messages)


def test_bench_is_not_the_design_model():
    bench = X.default_bench()
    model = pms.PMSModel.paper()
    assert bench.tau != model.tau and bench.mech_wn != model.mech_wn
    assert not np.allclose(
        np.asarray(bench.hysteresis.weights), np.asarray(model.hysteresis.weights)
    )


def test_scenarios():
    sq = X.SCENARIOS["square20"].reference(FS)
    assert set(np.unique(sq)) == {20.0, 60.0}
    sn = X.SCENARIOS["sine600"].reference(FS)
    tail = sn[sn.size // 2 :]
    assert tail.max() == pytest.approx(50.0, abs=0.01) and tail.min() == pytest.approx(
        30.0, abs=0.01
    )
    with pytest.raises(ValueError):
        X.SCENARIOS["sine600"].reference(FS, duration_s=0.0)


def test_cli_reproduce_parser():
    import argparse

    from pms.cli import reproduce as reproduce_cli

    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers(dest="command")
    reproduce_cli.add_parser(sub)
    args = parser.parse_args(["reproduce", "--out", "x", "--method", "mixsyn", "--nominal"])
    assert args.out == "x" and args.method == "mixsyn" and args.nominal
    assert not args.model_error
    assert parser.parse_args(["reproduce", "--model-error"]).model_error


def test_cli_reproduce_runs(tmp_path, capsys):
    import argparse

    from pms.cli import reproduce as reproduce_cli

    parser = argparse.ArgumentParser()
    reproduce_cli.add_parser(parser.add_subparsers(dest="command"))
    out = tmp_path / "rep"
    args = parser.parse_args(
        [
            "reproduce",
            "--out",
            str(out),
            "--method",
            "mixsyn",
            "--nominal",
            "--no-figures",
            "--duration-scale",
            "0.3",
            "--quick",
        ]
    )
    assert reproduce_cli.run(args) == 0
    captured = capsys.readouterr()
    assert "0.19" in captured.out and "0.78" in captured.out
    assert "best composite" not in captured.out and "summary" in captured.out
    assert "paper's architecture" in captured.out
    assert "running sine600" in captured.err  # progress goes to stderr
    doc = json.loads((out / "report.json").read_text())
    rows = doc["benches"]["paper_like"]["rows"]
    assert len(rows) == len(X.SCENARIOS) * len(X.CONTROLLERS)
    assert {r["bench"] for r in doc["summary"]} == {"paper_like"}
    assert doc["excluded"] == {}  # every named member identifies (none left out)
    assert (out / "report.md").exists() and (out / "paper_like" / "report.md").exists()


def test_cli_rejects_bad_rate(tmp_path, capsys):
    import argparse

    from pms.cli import reproduce as reproduce_cli

    parser = argparse.ArgumentParser()
    reproduce_cli.add_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["reproduce", "--out", str(tmp_path), "--fs", "-5", "--nominal"])
    assert reproduce_cli.run(args) == 2
    assert "fs" in capsys.readouterr().err


def test_learning_rows(quick):
    """The learning rows: both scenarios and the raster, each validated in a fresh trial on
    the true y, u inside the range, the report's section and figures. On this bench (nominal
    design model, 60 % runs, seed 3; the inner composite_inner_ref as the base, trials of at
    least 0.5 s) learning takes square20 0.032 → 0.0096 µm (0.30×), the raster 0.100 → 0.0045
    (0.045×) and the sine 0.022 → 0.0024 (0.11×); asserted with about 1.7× as margin (a
    learned command's RMS still moves by up to 11 % between reruns): ≤ 0.5×, ≤ 0.08×, ≤ 0.2×."""
    report, out, _ = quick
    rows = {r["scenario"]: r for r in report.learning}
    assert set(rows) == {"square20", "sine600", "raster"}
    for name, r in rows.items():
        assert len(r["rms_um"]) == LEARNING_TRIALS
        assert r["u_in_range"], name
        assert np.isfinite(r["validated_rms_um"]) and r["validated_rms_um"] > 0
    assert rows["square20"]["validated_rms_um"] < 0.5 * rows["square20"]["first_true_rms_um"]
    assert rows["raster"]["validated_rms_um"] < 0.08 * rows["raster"]["first_true_rms_um"]
    assert rows["sine600"]["validated_rms_um"] < 0.2 * rows["sine600"]["first_true_rms_um"]
    md = (out / "report.md").read_text()
    assert "## Learning control" in md
    assert (out / "learning_convergence.png").exists() and (out / "learning_errors.png").exists()
    doc = json.loads((out / "report.json").read_text())
    assert len(doc["learning"]) == 3
