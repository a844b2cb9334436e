"""pms.benches: the seeded family of stages unlike the model, and its named members."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pms
import pytest
from pms import benches
from pms.benches import RANGES, Bench, Disturbance

FS = 20_000.0
SEEDS = range(30)  # tuning 0-9 and beyond: the ranges must hold on every draw
DEFAULT_CELL_V = 140.0 / 50  # the design grid's cell


def _within(x: float, key: str, tol: float = 1e-12) -> bool:
    lo, hi = RANGES[key]
    return lo - tol <= x <= hi + tol


def _command(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    t = np.arange(n) / FS
    steps = np.repeat(rng.uniform(-10.0, 10.0, n // 25 + 1), 25)[:n]
    return 50.0 + 65.0 * np.sin(2 * np.pi * 9.0 * t) + steps  # clamps at both ends


def _same_stage(a: pms.PMSModel, b: pms.PMSModel) -> bool:
    for f in dataclasses.fields(a):
        if not f.init or f.name == "hysteresis":
            continue
        if getattr(a, f.name) != getattr(b, f.name):
            return False
    ha, hb = a.hysteresis, b.hysteresis
    return np.array_equal(ha.weights, hb.weights) and (ha.u_min, ha.u_max, ha.offset) == (
        hb.u_min,
        hb.u_max,
        hb.offset,
    )


@pytest.fixture(scope="module")
def draws():
    return {s: benches.draw(s) for s in SEEDS}


@pytest.fixture(scope="module")
def members():
    return benches.named()


# ------------------------------------------------------------------------------ the family
def test_draw_is_deterministic_by_seed(draws):
    for s in (0, 7, 101):
        a, b = benches.draw(s), benches.draw(s)
        assert _same_stage(a.stage, b.stage)
        assert a.disturbance == b.disturbance and a.seed == b.seed == s
        assert a.info == b.info
    assert not _same_stage(draws[0].stage, draws[1].stage)
    assert draws[5].name == "draw_5"


def test_seed_split_is_documented_and_disjoint():
    assert benches.TUNING_SEEDS == tuple(range(10))
    assert benches.HELD_OUT_SEEDS == tuple(range(100, 120))
    assert not set(benches.TUNING_SEEDS) & set(benches.HELD_OUT_SEEDS)
    doc = benches.__doc__
    assert "tuning" in doc and "held out" in doc and "100-119" in doc and "0-9" in doc
    assert benches.draw(100).info["held_out"] and not benches.draw(3).info["held_out"]


def test_every_draw_is_within_the_documented_ranges(draws):
    paper = pms.PMSModel.paper()
    n_delay0 = n_dist0 = 0
    mode_counts = set()
    for s, b in draws.items():
        st = b.stage
        # linear part: ±15 % of the paper's values, gain 1
        for name in ("tau", "amp_wn", "amp_zeta", "mech_wn", "mech_zeta"):
            assert _within(getattr(st, name) / getattr(paper, name), "parameter_factor"), (s, name)
        assert st.gain == 1.0 and (st.u_min, st.u_max) == (-20.0, 120.0)
        # creep: 2-6 pairs, z > p > 0 in the band, DC gain 1.05-1.2
        zs, ps = np.array(st.creep_zeros), np.array(st.creep_poles)
        assert _within(len(ps), "creep_pairs")
        assert np.all(ps > 0) and np.all(zs > ps)
        assert np.all(ps >= RANGES["creep_band_rad_s"][0])
        assert np.all(ps <= RANGES["creep_band_rad_s"][1])
        assert _within(st.creep_dc_gain, "creep_dc_gain", 1e-9), s
        # delay: 0 or 1-2 samples at 20 kHz
        d = st.delay_samples(FS)
        n_delay0 += d == 0
        assert d == 0 or _within(d, "delay_samples_20k", 1e-9), (s, d)
        # extra modes: 0-2, 1.5-5 kHz, ζ 0.01-0.05, ≥ 15 % apart
        mode_counts.add(len(st.extra_modes))
        assert _within(len(st.extra_modes), "extra_modes")
        fs_hz = [w / (2 * math.pi) for w, _ in st.extra_modes]
        for (_w, zeta), f in zip(st.extra_modes, fs_hz):
            assert _within(f, "mode_hz", 1e-9) and _within(zeta, "mode_zeta")
        if len(fs_hz) == 2:
            assert fs_hz[1] / fs_hz[0] >= 1.15 - 1e-12
        # density: fine grid, span, offset, width, narrow near-diagonal mass
        H = st.hysteresis
        assert _within(H.n, "cells") and H.n > 50
        lo, hi = H.output_range
        assert _within(lo, "offset_um") and _within(hi - lo, "span_um")
        assert _within(benches.hysteresis_width(H), "hysteresis_width", 1e-4), s
        w = np.asarray(H.weights)
        i, j = np.tril_indices(H.n)
        width = (i - j + 1) * 140.0 / H.n
        assert np.all(w >= 0) and np.all(np.triu(w, 1) == 0)
        # the narrow + reversible components put mass in relays narrower than a design cell
        assert w[i, j][width <= DEFAULT_CELL_V].sum() >= 0.05 * (hi - lo), s
        # disturbance and noise
        dist = b.disturbance
        n_dist0 += dist is None
        if dist is not None:
            assert _within(dist.step_um, "step_um") and _within(dist.step_time_s, "step_time_s")
            assert _within(dist.vibration_um, "vibration_um")
            assert _within(dist.vibration_hz, "vibration_hz")
            assert _within(dist.vibration2_um, "vibration2_um")
            assert _within(dist.vibration2_hz, "vibration_hz")
        assert b.noise_rms == 0.01 and st.noise_rms == 0.01
    # the family has every feature, and members without each
    assert 0 < n_delay0 < len(draws)
    assert 0 < n_dist0 < len(draws)
    assert mode_counts == {0, 1, 2}


def test_densities_are_not_gaussian_ridges(draws):
    """Asymmetric along the diagonal and not a single-width ridge (two components)."""
    skews = [draws[s].info["density_skew"] for s in SEEDS]
    assert max(np.abs(skews)) > 0.5
    b = draws[0]
    w = np.asarray(b.hysteresis.weights)
    n = b.hysteresis.n
    # mass as a function of relay width: the narrow component makes it fall much faster near
    # the diagonal than a Gaussian of the broad width would
    per_width = np.array([np.trace(w, -k) for k in range(n)])
    h = 140.0 / n
    sigma_n = b.info["density_narrow_sigma"]
    near = per_width[: max(1, int(sigma_n / h))].sum() / per_width.sum()
    assert near > 0.05
    # asymmetry: the two halves of the diagonal carry different mass
    i, j = np.tril_indices(n)
    mid = (i + j) / 2
    lower, upper = w[i, j][mid < n / 2].sum(), w[i, j][mid >= n / 2].sum()
    assert abs(lower - upper) > 0.02 * (lower + upper)


# ------------------------------------------------------------------------------ simulation
@pytest.mark.parametrize("which", ["draw_1", "draw_4", "draw_6", *benches.NAMES])
def test_bench_simulates_like_its_stage_plus_disturbance(draws, members, which):
    b = members[which] if which in members else draws[int(which.split("_")[1])]
    u = _command(4000)
    y = b.simulate(u, FS, noise=False)
    d = b.disturbance_signal(u.size, FS)
    assert np.all(np.isfinite(y))
    y_stage = b.stage.simulate(u, FS)
    assert np.array_equal(y, y_stage + d)
    assert np.array_equal(np.asarray(b.discrete_plant(FS).apply(u)) + d, y)
    lo, hi = b.hysteresis.output_range
    peak = max(1.0, b.stage.creep_dc_gain) * hi
    margin = 0.5 + 0.05 * (hi - lo)  # resonant overshoot of the fast command's steps
    assert lo - margin <= y.min() and y.max() <= peak + margin
    assert np.ptp(y) > 0.7 * (hi - lo)
    # noise: the bench's own seed by default, drawn as PMSModel.simulate draws it
    yn = b.simulate(u, FS)
    ref = y + b.noise_rms * np.random.default_rng(b.seed).standard_normal(u.size)
    assert np.array_equal(yn, ref)
    assert np.array_equal(
        b.simulate(u, FS, seed=9), y + 0.01 * np.random.default_rng(9).standard_normal(u.size)
    )


def test_disturbance_signal():
    d = Disturbance(step_um=0.4, step_time_s=0.01, vibration_um=0.2, vibration_hz=100.0)
    s = d.signal(400, FS)
    t = np.arange(400) / FS
    np.testing.assert_allclose(
        s, 0.4 * (t >= 0.01) + 0.2 * np.sin(2 * np.pi * 100 * t), rtol=0, atol=1e-15
    )
    d2 = dataclasses.replace(d, vibration2_um=0.05, vibration2_hz=60.0, vibration2_phase=0.3)
    np.testing.assert_allclose(
        d2.signal(400, FS) - s, 0.05 * np.sin(2 * np.pi * 60 * t + 0.3), rtol=0, atol=1e-15
    )
    b = Bench("quiet", pms.PMSModel.paper())
    assert np.array_equal(b.disturbance_signal(10, FS), np.zeros(10))
    for kw, field in [
        ({"vibration_um": -0.1}, "vibration_um"),
        ({"vibration_hz": 0.0}, "vibration_hz"),
        ({"step_time_s": -1.0}, "step_time_s"),
        ({"step_um": float("nan")}, "step_um"),
    ]:
        with pytest.raises(ValueError, match=field):
            Disturbance(**kw)
    with pytest.raises(ValueError, match="n must"):
        d.signal(-1, FS)


def test_bench_validation():
    m = pms.PMSModel.paper()
    for kw, field in [
        ({"name": ""}, "name"),
        ({"stage": "paper"}, "stage"),
        ({"disturbance": 0.5}, "disturbance"),
        ({"noise_rms": -0.01}, "noise_rms"),
        ({"seed": 1.5}, "seed"),
    ]:
        args = {"name": "b", "stage": m, **kw}
        with pytest.raises(ValueError, match=field):
            Bench(**args)
    for bad in (-1, 1.0, "3", True):
        with pytest.raises(ValueError, match="seed"):
            benches.draw(bad)


# ---------------------------------------------------------------------------------- named
def test_named_members_cover_each_feature(members):
    from pms.paper.scenarios import default_bench

    assert tuple(members) == benches.NAMES
    pl = members["paper_like"]
    assert _same_stage(pl.stage, default_bench())
    assert pl.disturbance is None and pl.stage.delay == 0 and pl.stage.extra_modes == ()
    nd = members["narrow_density"].stage
    assert nd.delay == 0 and nd.extra_modes == () and len(nd.creep_poles) == 3
    assert nd.hysteresis.n == 160 and nd.hysteresis.offset == 0.8
    assert nd.tau == pytest.approx(1.12 * pms.PMSModel.paper().tau)
    assert benches.hysteresis_width(nd.hysteresis) == pytest.approx(0.12, abs=1e-4)
    d1 = members["delay_1"].stage
    assert d1.delay_samples(FS) == pytest.approx(1.0) and d1.extra_modes == ()
    d2 = members["delay_2_mode"].stage
    assert d2.delay_samples(FS) == pytest.approx(2.0) and len(d2.extra_modes) == 1
    tm = members["two_modes_disturbed"]
    assert len(tm.stage.extra_modes) == 2 and tm.stage.delay_samples(FS) == pytest.approx(1.5)
    assert tm.disturbance.step_um == 0.5 and tm.disturbance.vibration_um == 0.2
    assert len(tm.stage.creep_poles) == 5 and _within(tm.stage.creep_dc_gain, "creep_dc_gain")
    for b in members.values():
        assert b.noise_rms == 0.01
        if b.name != "paper_like":
            assert _within(benches.hysteresis_width(b.hysteresis), "hysteresis_width", 1e-4)


def test_save_round_trip(members, tmp_path):
    for b in (members["two_modes_disturbed"], benches.draw(4)):
        pms.save(b.stage, tmp_path / "stage.json")
        st = pms.load(tmp_path / "stage.json")
        assert _same_stage(st, b.stage)
        u = _command(1000)
        assert np.array_equal(st.simulate(u, FS), b.stage.simulate(u, FS))
        # the whole bench too (a pms dataclass: field by field)
        pms.save(b, tmp_path / "bench.json")
        b2 = pms.load(tmp_path / "bench.json")
        assert isinstance(b2, Bench) and _same_stage(b2.stage, b.stage)
        assert (b2.disturbance, b2.seed, b2.noise_rms, b2.info) == (
            b.disturbance,
            b.seed,
            b.noise_rms,
            b.info,
        )


def test_import_pms_does_not_load_the_paper_harness():
    import subprocess
    import sys

    code = "import sys, pms; pms.benches.draw(0); assert 'pms.paper' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)
    assert "benches" in pms.__all__ and pms.benches is benches


# ------------------------------------------------------------------------------ closed loop
@pytest.fixture(scope="module")
def design600():
    return pms.design_composite(pms.PMSModel.paper(), reference_hz=600)


def _sine600(n: int) -> np.ndarray:
    t = np.arange(n) / FS
    ramp = np.clip(t / 0.01, 0, 1)
    return 40.0 * (0.5 - 0.5 * np.cos(np.pi * ramp)) + 10.0 * np.clip(
        (t - 0.01) / 0.01, 0, 1
    ) * np.sin(2 * np.pi * 600.0 * t)


@pytest.mark.parametrize("which", ["paper_like", "delay_2_mode", "two_modes_disturbed", "draw_1"])
def test_closed_loop_runs_on_benches(design600, members, which):
    b = members[which] if which in members else benches.draw(int(which.split("_")[1]))
    r = _sine600(2000)
    res = pms.simulate_closed_loop(b, design600, r, FS)
    assert not res.fault
    assert np.all(np.isfinite(res.y)) and np.all(np.isfinite(res.u))
    assert b.u_min <= res.u.min() and res.u.max() <= b.u_max
    # y is the true displacement: the plant's response to the applied u, plus the disturbance
    # (without preview, so that no lead-in moves the plant before k = 0)
    d = b.disturbance_signal(r.size, FS)
    res0 = pms.simulate_closed_loop(b, dataclasses.replace(design600, preview=0), r, FS)
    y_plant = np.asarray(b.discrete_plant(FS).apply(res0.u))
    np.testing.assert_allclose(res0.y, y_plant + d, rtol=0, atol=1e-12)
    if which in ("paper_like", "delay_2_mode"):
        # these members track with a design for the paper model (a smoke test, not a target)
        assert res.rms < 1.0
    # two_modes_disturbed (modes at 1.8 and 4.2 kHz) and draw_1 (modes at 1.8 and 2.5 kHz, ζ ≈ 0.01-0.05: resonant peaks of 10-50× on top of G,
    # 1.95 samples of delay) destabilises this paper-model design: the loop saturates, but the
    # simulation stays finite and u stays in range, which is what is checked here.


def test_closed_loop_sees_the_disturbance(design600, members):
    """The disturbance enters the loop: the feedback acts on it (u differs), and y carries it.
    On paper_like (where this paper-model design is stable; on two_modes_disturbed itself it
    saturates, see above) with two_modes_disturbed's disturbance."""
    b = dataclasses.replace(
        members["paper_like"], disturbance=members["two_modes_disturbed"].disturbance
    )
    quiet = dataclasses.replace(b, disturbance=None)
    r = _sine600(2000)
    loud = pms.simulate_closed_loop(b, design600, r, FS, noise=False)
    calm = pms.simulate_closed_loop(quiet, design600, r, FS, noise=False)
    assert not np.array_equal(loud.u, calm.u)
    # the step at 60 ms is rejected, not ignored: 0.5 µm becomes 0.02 after 30 ms
    k = int(0.09 * FS)
    shift = np.mean((loud.y - calm.y)[k:])
    assert abs(shift) < 0.03, shift  # achieved 0.019 µm of the 0.5 µm step
    # and a PMSModel (no hook) runs exactly as before
    plain = pms.simulate_closed_loop(quiet.stage, design600, r, FS, noise=False)
    assert np.array_equal(plain.y, calm.y)
