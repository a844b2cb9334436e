"""pms.learn / pms.closed_loop_trial: trial-domain learning control on the composite design."""

from __future__ import annotations

import numpy as np
import pms
import pytest
from pms.errors import InvalidArgument
from pms.learn import (
    IterativeLearning,
    closed_loop_uncertainty,
    default_model_error,
    is_monotone,
    learning_filter,
)
from pms.paper.scenarios import default_bench, sine_with_lead_in

FS = 20000.0
N_RUN = 2000
TAIL = 256


@pytest.fixture(scope="module")
def design600():
    return pms.design_composite(pms.PMSModel.paper(), FS, reference_hz=600.0)


@pytest.fixture(scope="module")
def r600():
    return sine_with_lead_in(np.arange(N_RUN + TAIL) / FS, 600.0, 10.0, 40.0)


def _opts(stage):
    return {
        "model": stage,
        "model_error_hz": 5000.0,
        "scored": slice(N_RUN // 2, N_RUN),
        "learn_window": (0.1 * N_RUN, 0.25 * N_RUN, N_RUN - 20, N_RUN),
        "period": 100,
        "harmonic_hz": 600.0,
    }


def test_learns_sine600_on_the_paper_bench(design600, r600):
    bench = default_bench()
    trial = pms.closed_loop_trial(bench, design600, seed=7)
    res = pms.learn(trial, design600, r600, iterations=6, **_opts(bench))
    assert res.trials == 6 and len(res.rms) == 6 and len(res.history) == 6
    assert res.filter.rho <= res.filter.rho_max < 1
    # F is exact at 600 Hz and its harmonics (design_composite's default for a sine), so the
    # unlearned trial is already near the noise floor: measured 0.017 µm (LVDT noise 0.01 µm
    # included); the trials spread 0.016-0.034 (the guard returns to the best command)
    assert res.rms[0] < 0.03
    assert max(res.rms[1:]) < 0.05
    assert min(res.rms) < 0.02
    # a fresh validation trial, true y: measured 0.0134 µm, unlearned 0.0156 (0.009 with the
    # first, raised-cosine lead-in, whose rail-to-rail start wiped Γ's and Γ̂'s memories alike)
    trial(res.command)
    v = trial.last
    k = slice(N_RUN // 2, N_RUN)
    assert np.sqrt(np.mean((r600 - v.y)[k] ** 2)) < 0.016
    assert design600.u_min <= v.u.min() and v.u.max() <= design600.u_max
    assert np.allclose(res.command, r600 + res.correction)
    # the result is the command of the best measured trial
    best = int(np.argmin(res.rms))
    assert np.array_equal(res.command, res.history[best].command)


def test_condition_and_filter_shape(design600):
    lf = learning_filter(design600, 2256, period=100, harmonic_hz=600.0)
    assert lf.rho <= lf.rho_max
    assert np.all((lf.Q >= 0) & (lf.Q <= 1))
    off = np.abs(lf.f / 600.0 - np.round(lf.f / 600.0)) > 1e-6
    assert np.all(lf.Q[off] == 0)
    # the design's own loop: T̂ = z^p F, ≈ 0.955 at 600 Hz (F keeps ≥ 95 %)
    k600 = int(np.argmin(np.abs(lf.f - 600.0)))
    assert 0.9 < abs(lf.T[k600]) < 1.01
    # the conservative default W_m (1 at 1 kHz) learns 600 Hz only in part; a tighter bound
    # (1 at 5 kHz, as an identification would give) learns it fully
    assert 0.3 < lf.Q[k600] < 1
    tight = learning_filter(design600, 2256, period=100, harmonic_hz=600.0, model_error_hz=5e3)
    assert tight.Q[k600] == pytest.approx(1.0, abs=1e-4)
    # the trial form (padded FFT) reports the same kind of check
    lf2 = learning_filter(design600, 2256)
    assert lf2.rho <= lf2.rho_max and lf2.n_fft >= 2256 + 1024


def test_command_gain_cap(design600):
    """Q ≤ max_command_gain / |Ĝ⁻¹F| where a µm of command costs more than that at Γ̂⁻¹'s
    input (the 600 Hz design inverts the mechanics: |FF| ≈ 36 at 1.2 kHz, 370 at 1.8 kHz)."""
    from pms.learn import _loop_parts

    kw = {"period": 100, "harmonic_hz": 600.0, "model_error_hz": 5e3}
    free = learning_filter(design600, 2256, max_command_gain=None, **kw)
    capped = learning_filter(design600, 2256, **kw)  # default 30
    ff = np.abs(_loop_parts(design600, capped.f)["FF"])
    assert np.all(capped.Q <= np.minimum(free.Q, 30.0 / ff) + 1e-12)
    k1800 = int(np.argmin(np.abs(capped.f - 1800.0)))
    assert ff[k1800] > 100 and free.Q[k1800] > 0.5  # learned without the cap
    assert capped.Q[k1800] * ff[k1800] <= 30.0 + 1e-9
    k600 = int(np.argmin(np.abs(capped.f - 600.0)))
    assert ff[k600] < 30 and capped.Q[k600] == free.Q[k600]
    for bad in (0.0, -1.0, np.nan):
        with pytest.raises(InvalidArgument, match="max_command_gain"):
            learning_filter(design600, 2256, max_command_gain=bad, **kw)


def test_bad_input_names_the_problem_and_keeps_the_state(design600, r600):
    n = r600.size
    with pytest.raises(InvalidArgument, match="target has"):
        IterativeLearning(design600, r600, target=r600[:-1])
    bad = r600.copy()
    bad[10] = np.nan
    with pytest.raises(InvalidArgument, match="NaN"):
        IterativeLearning(design600, bad)
    with pytest.raises(ValueError, match="iterations"):
        pms.learn(lambda c: c, design600, r600, iterations=0)
    with pytest.raises(InvalidArgument, match="period"):
        IterativeLearning(design600, r600, period=33.3)
    il = IterativeLearning(design600, r600, period=100, harmonic_hz=600.0)
    il.update(r600 - 0.1 * np.sin(np.arange(n)))  # one good trial
    c0, trials0 = il.correction.copy(), il.trials
    for y, what in [
        (np.zeros(n - 1), "expected"),
        (np.zeros((n, 2)), "1-D"),
        (np.full(n, np.nan), "NaN"),
        ("abc", "numbers"),
    ]:
        with pytest.raises(InvalidArgument, match=what):
            il.update(y)
        assert il.trials == trials0 and np.array_equal(il.correction, c0)
    with pytest.raises(InvalidArgument, match="trial 1"):
        pms.learn(lambda c: np.full(c.size, np.nan), design600, r600, iterations=3)
    with pytest.raises(InvalidArgument, match="trial 1"):
        pms.learn(lambda c: c[:-3], design600, r600, iterations=3)


def test_command_stays_in_the_travel(design600, r600):
    lo, hi = design600.travel
    il = IterativeLearning(design600, r600, period=100, harmonic_hz=600.0)
    for _ in range(5):  # a "stage" that never moves: the learner asks for ever more
        il.update(np.zeros(r600.size))
        cmd = il.command
        assert cmd.min() >= lo and cmd.max() <= hi


def test_command_leaves_rest_below_the_lower_edge(design600, r600):
    """Rest (0 µm) counts as inside the travel, as simulate_closed_loop counts it: a reference
    leaving rest below an identified lower edge (a few nm) is not clipped into a step at k = 0
    (through the sine's exact Ĝ⁻¹F, a rail-to-rail start)."""
    import dataclasses

    from pms.learn import command_limits

    d = dataclasses.replace(design600, travel=(0.005, 80.0))
    assert command_limits(d) == (0.0, 80.0)
    assert command_limits(dataclasses.replace(design600, travel=(-1.0, 80.0))) == (-1.0, 80.0)
    il = IterativeLearning(d, r600, period=100, harmonic_hz=600.0)
    assert il.command[0] == 0.0 and np.array_equal(il.command, r600)
    for _ in range(3):
        il.update(np.zeros(r600.size))
        assert il.command.min() >= 0.0 and il.command.max() <= 80.0
    with pytest.raises(InvalidArgument, match="leaves the travel"):
        IterativeLearning(d, r600 - 0.01)


def test_closed_loop_trial_fresh_noise(design600, r600):
    bench = default_bench()
    trial = pms.closed_loop_trial(bench, design600, seed=3)
    y1 = trial(r600)
    y2 = trial(r600)
    assert y1.shape == r600.shape
    assert not np.allclose(y1, y2)  # new noise each call
    again = pms.closed_loop_trial(bench, design600, seed=3)
    assert np.array_equal(again(r600), y1)  # reproducible from the seed
    quiet = pms.closed_loop_trial(bench, design600, noise=False)
    assert np.array_equal(quiet(r600), quiet.last.y)
    with pytest.raises(InvalidArgument, match="bench"):
        pms.closed_loop_trial(object(), design600)


def test_is_monotone():
    assert is_monotone([1.0, 0.1, 0.5, 0.05, 0.054, 0.05])
    assert not is_monotone([1.0, 0.1, 0.05, 0.04, 0.05])
    # noise-aware: 15 % above the best passes when the RMS estimates spread by 2 % (allowed
    # 10 % + 3·0.02·√(v² + best²) ≈ 19 %), 30 % does not; with no spread it is the 10 % rule
    rms = [1.0, 0.1, 0.05, 0.05, 0.0575]
    assert not is_monotone(rms)
    assert is_monotone(rms, sigma=[0.02 * v for v in rms])
    assert not is_monotone(rms, sigma=[0.0] * 5)
    assert not is_monotone([*rms[:4], 0.065], sigma=[0.02 * v for v in rms])
    with pytest.raises(InvalidArgument, match="sigma"):
        is_monotone(rms, sigma=[0.01])


def test_rms_spread_is_the_standard_error_of_the_rms():
    """White noise of σ over N samples: RMS(e) has standard error σ/√(2N); the 5-block
    estimate (4 degrees of freedom, biased low by c4 = 0.94) averages to it (measured 0.95 ×)."""
    from pms.learn import rms_spread

    rng = np.random.default_rng(0)
    N, sig = 5000, 0.01
    est = [rms_spread(rng.normal(0, sig, N), 100) for _ in range(400)]
    assert np.mean(est) == pytest.approx(0.94 * sig / np.sqrt(2 * N), rel=0.08)
    # with a periodic error the noise's projection on it spreads the RMS too (Monte Carlo);
    # blocks of whole periods (300 samples: 5 of 900) see only that, blocks that cut the
    # period (5 of 1000) count the error's own shape as spread
    s300 = 0.05 * np.sin(2 * np.pi * np.arange(N) / 300)
    draws = [s300 + rng.normal(0, sig, N) for _ in range(400)]
    mc = np.std([np.sqrt(np.mean(e**2)) for e in draws[:400]], ddof=1)
    est = np.mean([rms_spread(e, 300) for e in draws])
    assert est == pytest.approx(mc, rel=0.12)  # measured 1.00 ×
    assert np.mean([rms_spread(e) for e in draws[:50]]) > 1.5 * est  # measured 2.1 ×
    assert np.isnan(rms_spread(np.ones(150), 100))  # fewer than 2 whole-period blocks


def test_rms_spread_predicts_the_rerun_spread(design600, r600):
    """On the paper bench (LVDT noise 0.01 µm, hysteresis dithered by it) the trial's own
    estimate is near the spread of reruns of one command (measured over 12 reruns: estimate
    0.9-1.3× the standard deviation)."""
    from pms.learn import rms_spread

    trial = pms.closed_loop_trial(default_bench(), design600, seed=21)
    k = slice(N_RUN // 2, N_RUN)
    rms, est = [], []
    for _ in range(12):
        e = (r600 - trial(r600))[k]
        rms.append(np.sqrt(np.mean(e**2)))
        est.append(rms_spread(e, 100))
    ratio = np.mean(est) / np.std(rms, ddof=1)
    assert 0.5 < ratio < 2.0


def test_uncertainty_is_the_worst_case_over_the_set(design600):
    """W_cl is the largest |T/T̂ − 1| over the set: no random member exceeds it, the sector
    alone gives 0 (P·FF = F), and δ_h = 0.3 alone stays below 1 where |S| peaks (it used to
    enter the loop too, which forced Q = 0 there)."""
    f = np.array([60.0, 300.0, 500.0, 600.0, 1200.0])
    wm = default_model_error(f, at_one_hz=5000.0)
    u = closed_loop_uncertainty(design600, f, wm, hysteresis_error=0.3)
    assert np.max(u["sector"]) < 1e-9
    # measured 0.11 / 0.60 / 0.76 / 0.008 / 0.30 with the default 600 Hz design
    assert np.all(u["hyst"] < 0.85) and np.all(u["W_cl"] >= u["hyst"] - 1e-12)
    from pms.learn import _loop_parts, _loop_scales

    p = _loop_parts(design600, f)
    rng = np.random.default_rng(0)
    worst = np.zeros(f.size)
    for k in _loop_scales(design600, 0.3):
        for _ in range(300):
            dm = wm * np.sqrt(rng.uniform()) * np.exp(2j * np.pi * rng.uniform())
            dh = 0.3 * np.sqrt(rng.uniform()) * np.exp(2j * np.pi * rng.uniform())
            Lk = k * p["L0"]
            T = p["zp"] * (p["P"] * (1 + dm) * (1 + dh) * p["FF"] + Lk * (1 + dm) * p["F"])
            T = T / (1 + Lk * (1 + dm))
            worst = np.maximum(worst, np.abs(T / u["T"] - 1))
    assert np.all(worst <= u["W_cl"] * (1 + 1e-9))
    assert np.all(worst >= 0.6 * u["W_cl"])  # the rim search is not loose either


def test_measured_response_and_guard(design600):
    """The periodic learner measures the trial-to-trial response at the reference's harmonics
    (close to T̂ on a bench like its model) and returns to the best command when a trial
    gets much worse."""
    from pms.paper.learning import raster, raster_design

    n = 4000
    r = raster(np.arange(n + TAIL) / FS)
    d = raster_design(design600, FS)
    bench = default_bench()
    trial = pms.closed_loop_trial(bench, d, seed=11)
    il = IterativeLearning(
        d,
        r,
        scored=slice(n // 2, n),
        learn_window=(400, 1000, n - 20, n),
        period=200,
        harmonic_hz=100.0,
    )
    for _ in range(5):
        il.update(trial(il.command))
    k100 = int(np.argmin(np.abs(il.filter.f - 100.0)))
    ratio = il.estimate[k100] / il.filter.T[k100]
    assert abs(ratio - 1) < 0.1  # measured 1.00
    assert il.rms[-1] < 0.15 * il.rms[0]  # target r: measured 1.10 → 0.076 µm
    best_cmd = il.history[int(np.argmin(il.rms))].command
    scale = il._scale
    il.update(il.target - 1.0)  # a trial far worse than the best (1 µm everywhere)
    assert il._scale == pytest.approx(0.5 * scale)
    assert np.allclose(il.command, best_cmd)


def test_outer_design_with_inner_feedback_is_modelled_with_it():
    """An outer design that rejects a tone runs its resonant terms R as a second feedback into
    Γ̂⁻¹'s target (design.inner_feedback). The learning's loop model includes it: its S
    agrees with the design's own |S| (continuous K with the tone terms, the model's delay)
    within 6 % (measured ≤ 2 %) where |S| > 0.1, and is notched at the tone (measured 0.011;
    0.68 with R left out, as before)."""
    from pms.learn import design_loop_response

    d = pms.design_composite(
        pms.PMSModel.paper(),
        FS,
        reference_hz=600.0,
        variant="outer",
        reject_tones_hz=[120.0],
        feedback_options={"method": "mixsyn"},
    )
    assert d.variant == "outer" and d.inner_feedback is not None
    f = np.array([30.0, 60.0, 110.0, 120.0, 130.0, 300.0, 600.0, 1000.0])
    S = np.abs(design_loop_response(d, f)["S"])
    ref = d.sensitivity(f)
    big = ref > 0.1
    np.testing.assert_allclose(S[big], ref[big], rtol=0.06)
    assert S[3] < 0.05 and ref[3] < 0.05
    # and the learning filter built on it meets its condition
    lf = learning_filter(d, 2000, period=100, harmonic_hz=600.0)
    assert lf.rho <= lf.rho_max + 1e-9 and np.max(lf.Q) > 0.5
