"""pms.paper.learning: the learning rows of ``pms reproduce`` (ILC per scenario + the raster)."""

from __future__ import annotations

import numpy as np
import pms
import pytest
from pms.errors import InvalidArgument
from pms.paper.learning import RASTER, learning_rows, raster, scenario_period
from pms.paper.scenarios import default_bench

FS = 20000.0


@pytest.fixture(scope="module")
def design600():
    return pms.design_composite(
        pms.PMSModel.paper(), FS, reference_hz=600.0, feedback_options={"method": "mixsyn"}
    )


@pytest.fixture(scope="module")
def run(design600, tmp_path_factory):
    out = tmp_path_factory.mktemp("learning")
    said: list[str] = []
    rows, figures = learning_rows(
        default_bench(),
        {"sine600": design600},
        FS,
        trials=8,
        seed=3,
        out_dir=out,
        say=said.append,
        repeat=2,
    )
    return rows, figures, said


def test_rows_learn_the_sine_and_the_raster(run):
    rows, _, said = run
    assert [r["scenario"] for r in rows] == ["sine600", "raster"]
    assert any("raster" in s for s in said)
    sine, ras = rows
    for r in rows:
        assert r["trials"] == len(r["rms_um"]) == 8
        assert r["u_in_range"] and r["u_min_V"] >= -20.0 and r["u_max_V"] <= 120.0
        assert 0 < r["rho"] < 1
        assert r["validated_rms_um"] < r["first_true_rms_um"]
        assert len(r["repeat_rms_um"]) == 2 and min(r["repeat_rms_um"]) > 0
    assert (sine["target"], ras["target"]) == ("r", "F r")
    assert (sine["period"], ras["period"]) == (100, 200)
    # measured (seed 3, 0.5 s trials): sine600 0.017 → 0.0041 µm, raster 0.14 → 0.0035 µm,
    # true y, fresh noise; both monotone (with the scenario's own 0.1 s the sine measured
    # 0.0057 µm and was not: trials 0.0114-0.0127 µm after 0.0114)
    assert sine["validated_rms_um"] < 0.005
    assert ras["first_true_rms_um"] > 0.1
    assert ras["validated_rms_um"] < 0.0045
    assert sine["monotone"] and ras["monotone"]


def test_figures_are_written(run):
    _, figures, _ = run
    assert [p.name for p in figures] == ["learning_convergence.png", "learning_errors.png"]
    for p in figures:
        data = p.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000


def test_bad_input(design600):
    bench = default_bench()
    with pytest.raises(InvalidArgument, match="unknown scenario"):
        learning_rows(bench, {"sine601": design600}, FS, say=lambda m: None)
    with pytest.raises(InvalidArgument, match="10000 Hz"):
        learning_rows(bench, {"sine600": design600}, 10000.0, say=lambda m: None)
    with pytest.raises(InvalidArgument, match="trials"):
        learning_rows(bench, {"sine600": design600}, FS, trials=0, say=lambda m: None)
    with pytest.raises(InvalidArgument, match="repeat"):
        learning_rows(bench, {"sine600": design600}, FS, repeat=-1, say=lambda m: None)
    with pytest.raises(InvalidArgument, match="bench"):
        learning_rows(object(), {"sine600": design600}, FS, say=lambda m: None)
    with pytest.raises(InvalidArgument, match="non-empty"):
        learning_rows(bench, {}, FS, say=lambda m: None)
    with pytest.raises(InvalidArgument, match="min_duration_s"):
        learning_rows(bench, {"sine600": design600}, FS, min_duration_s=-1, say=lambda m: None)


def test_raster_and_period():
    t = np.arange(round(0.2 * FS)) / FS
    x = raster(t)
    assert x[0] == 0.0
    after = x[t >= 0.010]
    assert after.min() == pytest.approx(10.0, abs=1e-9)
    assert after.max() == pytest.approx(70.0, abs=1e-3)
    # periodic after the rise: one 100 Hz period is 200 samples
    k = np.arange(400, 3000)
    assert np.allclose(x[k], x[k + 200], atol=1e-9)
    assert RASTER.reference_hz == 100.0 and not RASTER.smooth
    assert scenario_period(FS, 600.0) == 100
    assert scenario_period(FS, 20.0) == 1000
    with pytest.raises(InvalidArgument, match="whole number"):
        scenario_period(FS, np.sqrt(2.0))
