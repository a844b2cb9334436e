"""Joint identification on the bench family (issue 12): the pieces exactly, the whole on members.

Fast tests check each piece against an exact answer (the structured response against the plant's
own ZOH, the periodic spectra on noise-free data through the true Γ, W_m against its envelope,
the disturbance finder on a synthetic record). The slow sweep runs ``identify`` on named members
and held-out seeds with two noise seeds each and checks what it achieves, with the tolerances
stated next to the measured numbers (benches/bench_identify.py prints the full table).
"""

from __future__ import annotations

import numpy as np
import pytest
from pms import benches
from pms.identify import disturbance, identify, joint, signals
from pms.identify.model import _period_info, identification_plan

FS = 20000.0


def _params(st):
    return {
        "tau": st.tau,
        "amp_wn": st.amp_wn,
        "amp_zeta": st.amp_zeta,
        "mech_wn": st.mech_wn,
        "mech_zeta": st.mech_zeta,
        "modes": st.extra_modes,
        "delay": st.delay,
    }


def test_operating_signal_in_range_and_lines_apart_from_triangle():
    e = signals.operating(FS, u_min=-20.0, u_max=120.0, periods=3, seed=7)
    assert e.u.min() >= -20.0 and e.u.max() <= 120.0
    assert np.all(e.info["freqs"] % 2 == 1)  # odd Hz; the 2 Hz triangle's harmonics are even
    assert e.info["freqs"].max() <= 1500.0
    n = round(FS)
    steady = e.u[e.fit]
    assert np.allclose(steady[:n], steady[n : 2 * n])


@pytest.mark.parametrize("name", ["delay_2_mode", "two_modes_disturbed"])
def test_fast_response_is_the_plants_zoh(name):
    st = benches.named()[name].stage
    A, B, C, D = (np.array(m) for m in st.zoh_matrices(FS))
    f = np.array([10.0, 300.0, 1000.0, 2000.0, 3000.0])
    z = np.exp(2j * np.pi * f / FS)
    h = np.array([(C @ np.linalg.solve(v * np.eye(A.shape[0]) - A, B) + D).item() for v in z])
    g = joint.fast_response(_params(st), f, FS) * joint._creep_resp(
        (st.creep_zeros, st.creep_poles), f
    )
    # whole samples exactly; the fractional part's alias terms are far below 1e-6 to 3 kHz
    assert np.max(np.abs(g / h - 1)) < 1e-6


def test_periodic_spectra_exact_through_true_gamma():
    st = benches.named()["delay_2_mode"].stage
    plan = identification_plan(FS, u_min=st.u_min, u_max=st.u_max)
    y = st.simulate(plan.u, FS)
    H = st.hysteresis.copy()
    H.reset()
    x = joint.creep_filter(H.apply(plan.u), st.creep_zeros, st.creep_poles, FS)
    info = _period_info(plan, "operating", "fit")
    sp = joint.periodic_spectra(
        x, y, *info, f_max=1600.0, fs=FS, lines=plan.experiments["operating"].info["freqs"]
    )
    e = np.abs(sp.Y / (joint.fast_response(_params(st), sp.f, FS) * sp.X) - 1)
    assert np.median(e) < 1e-4 and e.max() < 2e-3  # measured 2.6e-5, 2.4e-4


def test_uncertainty_weight_bounds_its_envelope():
    f = np.geomspace(2.0, 2500.0, 400)
    e = 0.004 + 0.03 * (f / 1000.0) ** 2
    W, grid, env = joint.uncertainty_weight(f, e, 0 * e)
    mag = np.abs(np.array([complex(W(2j * np.pi * v)) for v in grid]))
    assert np.all(mag >= env * (1 - 1e-9))
    assert np.all(np.real(W.poles()) < 0) and np.all(np.real(W.zeros()) < 0)
    # margin 2 and the ±1-point running maximum: at most 3.5× the error where it exceeds 1 %
    # (measured 3.32×; the 3× is missed by the smoothing on a steep envelope)
    big = np.interp(grid, f, e) > 0.01
    assert np.max(mag[big] / np.interp(grid[big], f, e)) < 3.5


def test_disturbance_step_and_tone_are_found():
    rng = np.random.default_rng(0)
    n = int(40 * FS)
    t = np.arange(n) / FS
    d = np.where(t >= 0.05, 0.3, 0.0) + 0.1 * np.sin(2 * np.pi * 87.3 * t + 0.4)
    y = 5.0 + d + 0.01 * rng.standard_normal(n)
    got = disturbance.estimate(y, FS, slice(80, 9960), slice(int(2 * FS), n), 0.01)
    assert got.step_um == pytest.approx(0.3, abs=0.01)
    assert got.step_time == pytest.approx(0.05, abs=0.002)
    (f0, a0, _), *_ = got.tones
    assert f0 == pytest.approx(87.3, abs=1e-3) and a0 == pytest.approx(0.1, rel=0.02)
    resid = y - got.signal(n, FS) - 5.0
    assert np.std(resid[int(FS) :]) < 0.0105


def test_tones_in_the_rest_make_no_false_step():
    """Tuning seed 1's disturbance: a 6 nm step at 26 ms under tones of 0.15 and 0.10 µm at
    137 and 57 Hz. Searched with the tones left in (and the noise as its yardstick) the rest
    gave a 0.19 µm step at 496 ms; with the tones taken out first, no step above 6 nm."""
    rng = np.random.default_rng(1)
    n = int(40 * FS)
    t = np.arange(n) / FS
    tones = 0.146 * np.sin(2 * np.pi * 137.0 * t + 0.4) + 0.099 * np.sin(2 * np.pi * 57.03 * t + 5)
    y = 5.0 + np.where(t >= 0.026, 0.006, 0.0) + tones + 0.01 * rng.standard_normal(n)
    got = disturbance.estimate(y, FS, slice(80, 9960), slice(int(2 * FS), n), 0.01)
    assert abs(got.step_um - 0.006 * (got.step_um != 0)) < 0.002  # none, or the true one
    assert sorted(round(f, 1) for f, _, _ in got.tones) == [57.0, 137.0]


def test_w_m_is_held_flat_below_its_lowest_line():
    """Below the lowest line W_m is not measured: from f_min it keeps the envelope's value at
    that line (the rational's own extrapolation went 2.5× under the true creep error at 1 mHz
    on held-out seed 101)."""
    f = np.geomspace(1.0, 2500.0, 300)
    e = 0.004 * (1 + (f / 300.0) ** 2) / (1 + (3.0 / f))  # falls towards the lowest line
    W, grid, env = joint.uncertainty_weight(f, e, 0 * e, f_min=1e-3, min_lines=15)
    low = grid < f.min()
    assert grid[0] == pytest.approx(1e-3) and low.sum() >= 12
    np.testing.assert_allclose(env[low], env[~low][0])
    mag = np.abs(np.array([complex(W(2j * np.pi * v)) for v in grid]))
    assert np.all(mag >= env * (1 - 1e-9))
    assert np.all(np.real(W.poles()) < 0) and np.all(np.real(W.zeros()) < 0)


def test_sections_are_named_by_what_they_are():
    """Held-out seed 118 came out of the fit with its sections permuted (a 1.84 kHz mode as
    the amplifier, the amplifier as the mechanics, the mechanics as an extra mode): the same
    G, the wrong names. Renamed: amplifier the most damped, mechanics the lowest of the rest."""
    st = benches.draw(118).stage
    p = _params(st)
    (w1, z1), (w2, z2) = st.extra_modes
    perm = dict(p, amp_wn=w1, amp_zeta=z1, mech_wn=p["amp_wn"], mech_zeta=p["amp_zeta"])
    perm["modes"] = ((st.mech_wn, st.mech_zeta), (w2, z2))
    q, renamed = joint.canonical_sections(perm)
    assert renamed
    for k in ("amp_wn", "amp_zeta", "mech_wn", "mech_zeta"):
        assert q[k] == p[k]
    assert q["modes"] == tuple(st.extra_modes)
    f = np.geomspace(1.0, 6000.0, 200)
    np.testing.assert_allclose(joint.fast_response(q, f, FS), joint.fast_response(perm, f, FS))
    assert joint.canonical_sections(p) == (dict(p, modes=tuple(st.extra_modes)), False)


_SWEEP = [("named", nm) for nm in benches.NAMES] + [("seed", 100), ("seed", 101)]


@pytest.mark.slow
@pytest.mark.parametrize("kind,which", _SWEEP)
@pytest.mark.parametrize("noise_seed", [1, 2])
def test_family_member_never_fails_and_reports(kind, which, noise_seed):
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benches"))
    import bench_identify

    b = benches.named()[which] if kind == "named" else benches.draw(which)
    ident = identify(lambda u: b.simulate(u, FS, seed=noise_seed), FS, u_min=b.u_min, u_max=b.u_max)
    r = bench_identify.score(b, ident)
    assert ident.compute_time < 300.0 and ident.plan.duration <= 600.0
    assert ident.W_m is not None and "why:" in ident.summary()
    # Measured on this sweep (benches/bench_identify.py, 2026-12-15, with the zero-state creep
    # start read, tones out of the rest before the step search, W_m windows ±ζ_m): |delay
    # error| ≤ 0.006 samples, every mode found and none spurious, within 0.12 % (target 1 %),
    # G ≤ 0.39 % to 1 kHz, > 50 Hz ≤ 1.20 %, NRMSE ≤ 0.040 % (≤ 0.086 % before the creep
    # and disturbance changes), W_m above the true error everywhere to 2 kHz (the error at most
    # 0.66 of it) and, the true error staying under 1 %, never 3× loose where it exceeds 1 %.
    # Before the high-frequency records and the peak-started modes: the 4.2 kHz
    # mode of two_modes_disturbed was not found (G 2.2 %, W_m 10.7× loose), held-out seed 100
    # with noise seed 2 found no mode (G 49 %), W_m was 5-25× loose on 8 of 14 runs.
    assert abs(r["delay"]) < 0.05
    n_true, n_found, mode_errors = r["modes"]
    assert n_found == n_true
    assert all(abs(v) < 0.5 for v in mode_errors)
    assert r["G"] < 0.8
    assert r["high"] < 1.6
    assert r["nrmse"] < 0.08
    ok, under, _ = r["wm"]
    assert ok and under < 0.95


@pytest.mark.slow
def test_held_out_seed_113_keeps_its_three_creep_pairs():
    """Held-out seed 113 (noise seed 1): creep poles at 0.080, 0.32 and 15.8 rad/s. The rule
    "within 1.05× of the best + 0.002 %" with the held-out check's floor of 0.023 % (the
    zero-state start read as a rest level) kept 2 pairs: > 50 Hz 2.08 %, NRMSE 0.38 %, W_m
    2.24× under the true error. Measured now: 3 pairs, > 50 Hz 0.75 %, NRMSE 0.034 %."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benches"))
    import bench_identify

    b = benches.draw(113)
    ident = identify(lambda u: b.simulate(u, FS, seed=1), FS, u_min=b.u_min, u_max=b.u_max)
    assert len(ident.model.creep_poles) == 3
    assert ident.creep.validation_error < 2 * ident.creep.validation_noise
    r = bench_identify.score(b, ident)
    assert r["high"] < 1.0 and r["nrmse"] < 0.06
    assert r["ok"], r


@pytest.mark.slow
def test_held_out_seed_101_as_reproduce_records_it():
    """Held-out seed 101 identified as ``pms reproduce`` records it (fresh noise per
    experiment, seeds 1001, 1002, ...): the 5-pair creep fit's slow part overflowed on the
    held-out record and the check's least squares raised LinAlgError ("SVD did not converge")
    out of identify. Now that order is skipped like any failed fit, and every target holds."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benches"))
    import bench_identify

    b = benches.draw(101)
    calls = [0]

    def run(u):
        calls[0] += 1
        return b.simulate(u, FS, noise=True, seed=1000 + calls[0])

    ident = identify(run, FS, u_min=b.u_min, u_max=b.u_max)
    r = bench_identify.score(b, ident)
    assert r["ok"], r


def test_one_member_fast_delay_mode_and_error_account():
    """delay_2_mode (named member; one alternation to stay fast): the delay and
    the extra mode are found, nothing raises, and the account is there."""
    from pms.identify.model import fit_recording

    b = benches.named()["delay_2_mode"]
    plan = identification_plan(FS, u_min=b.u_min, u_max=b.u_max)
    ident = fit_recording(plan, b.simulate(plan.u, FS, seed=1), iterations=1)
    m = ident.model
    assert abs(m.delay - b.stage.delay) * FS < 0.5  # full run: 0.003 samples
    assert len(m.extra_modes) == 1
    assert m.extra_modes[0][0] == pytest.approx(b.stage.extra_modes[0][0], rel=0.01)
    assert ident.operating.nrmse < 0.005  # full run: 0.067 %
    assert ident.W_m_at([100.0, 1000.0]).min() > 0
    text = ident.summary()
    assert "extra modes" in text and "delay" in text and "W_m" in text


def test_low_crest_multisine_keeps_its_lines():
    """The high-frequency record's crest-factor reduction changes only the phases: the same
    lines with the same amplitudes, nothing elsewhere, a lower peak for the same RMS."""
    kw = {
        "u_min": -20.0,
        "u_max": 120.0,
        "triangle": 0.0,
        "amplitude": 30.0,
        "f_min": 300.0,
        "f_max": 6000.0,
        "lines": 300,
        "periods": 2,
        "seed": 12,
        "tilt": 1.0,
    }
    plain = signals.operating(FS, **kw)
    low = signals.operating(FS, crest=100, **kw)
    n = round(FS)
    a, b = plain.u[plain.fit][:n], low.u[low.fit][:n]
    assert np.allclose(a, plain.u[plain.fit][n : 2 * n])  # still periodic
    assert np.allclose(b, low.u[low.fit][n : 2 * n])
    assert signals.crest_factor(b) < 0.75 * signals.crest_factor(a)  # measured 2.78 against 3.93
    assert np.max(np.abs(b - 50.0)) == pytest.approx(30.0)
    A, B = np.abs(np.fft.rfft(a - a.mean())), np.abs(np.fft.rfft(b - b.mean()))
    k = low.info["freqs"].astype(int)
    np.testing.assert_allclose(B[k] / B[k].max(), A[k] / A[k].max(), rtol=1e-9)
    other = np.ones(B.size, bool)
    other[k] = False
    assert B[other].max() < 1e-9 * B[k].max()


def _mode_ratio(f, w_hz, zeta):
    r = f / w_hz
    return -np.log(np.abs(1 - r**2 + 2j * zeta * r))


def test_ratio_peaks_find_a_light_mode_over_a_trend_and_measure_its_height():
    """A 4.2 kHz mode of ζ 0.015 on a sloping misfit with line noise of 1/SNR: the peak finder
    puts it first, its height is log(1/2ζ) less the level beside it; without the mode no
    candidate passes the rule a kept mode must (10 % and 4 standard errors high)."""
    rng = np.random.default_rng(3)
    f = np.unique(np.round(np.geomspace(1000.0, 6000.0, 180)))
    snr = np.where(f < 3000, 200.0, 8.0)
    trend = 0.4 * np.log(f / 1000.0)
    noise = rng.standard_normal(f.size) / snr
    ratio = trend + _mode_ratio(f, 4200.0, 0.015) + noise
    peaks = joint._ratio_peaks(f, ratio, snr, 900.0, ())
    # within a line (1 %) or two: the 3-point median may move the top by a line; it is a start
    assert peaks and peaks[0][0] == pytest.approx(4200.0, rel=0.025)
    h, se = joint._peak_height(f, ratio, snr, 4200.0, 0.015, ())
    # measured 2.40 ± 0.19: log(1/2ζ) = 3.5 at the top, less over the half-power band and
    # less the mode's own skirt 10-30 % away (which also makes the scatter there, the error)
    assert 2.0 < h < 3.5 and se < 0.25
    assert h > max(joint._PEAK_MIN, joint._PEAK_SE * se)  # the rule a kept mode must pass
    flat = trend + noise
    for fp, _ in joint._ratio_peaks(f, flat, snr, 900.0, ()):
        h, se = joint._peak_height(f, flat, snr, fp, 0.02, ())
        assert h < max(joint._PEAK_MIN, joint._PEAK_SE * se)


@pytest.mark.parametrize("which", ["two_modes_disturbed", 100])
def test_fit_fast_finds_two_modes_from_a_start_without_them(which):
    """Lines as the high-frequency record gives them (X 0.5 µm, the noise of 100 periods,
    1.8e-5 µm): from a start 8 % off without modes and without the delay, both modes and the
    delay are found. two_modes_disturbed: the 4.2 kHz mode stands only 2-7× above the noise.
    Held-out seed 100 (modes at 1.6 and 2.4 kHz): the delay grid without modes ends at 7.3
    samples, and the search that took the largest |log Y/(Ĝ X)| went to the misfit above the
    modes (3.1 kHz) and found none (the bench's noise seed 2: G 49 % off); the peaks of the
    ratio, each pinned while the rest settles, find both."""
    st = (benches.named()[which] if isinstance(which, str) else benches.draw(which)).stage
    true = _params(st)
    rng = np.random.default_rng(5)
    f = np.unique(np.r_[np.arange(5, 300, 2), np.round(np.geomspace(300, 6000, 300))])
    X = 0.5 * np.exp(2j * np.pi * rng.uniform(size=f.size))
    s = np.full(f.size, 1.8e-5)

    def spectra():
        noise = s / np.sqrt(2) * (rng.standard_normal(f.size) + 1j * rng.standard_normal(f.size))
        Y = joint.fast_response(true, f, FS) * X + noise
        return [(joint.PeriodicSpectra(f, X, Y, s, 100, 20000, 0), 0.0, 7000.0)]

    start = {k: 1.08 * v for k, v in true.items() if k not in ("modes", "delay")}
    ff, why = joint.fit_fast(spectra(), spectra(), FS, start)
    got = sorted(ff.modes)
    assert len(got) == 2, why
    for (w, z), (wt, zt) in zip(got, sorted(st.extra_modes)):
        assert w == pytest.approx(wt, rel=0.003)  # measured within 0.1 %
    assert ff.delay * FS == pytest.approx(st.delay * FS, abs=0.05)


def _w_m_case(seed=0):
    rng = np.random.default_rng(seed)
    f = np.geomspace(300.0, 2000.0, 200)
    mu = 0.002 * np.exp(0.3j)
    tau = 0.005  # Γ̂'s error at each line: a scatter well above most lines' noise
    sig = np.where(np.arange(f.size) % 10 == 0, 1e-4, 3e-3)

    def cn(n):
        return (rng.standard_normal(n) + 1j * rng.standard_normal(n)) / np.sqrt(2)

    e = mu + tau * cn(f.size) + sig * cn(f.size)
    return f, e, sig, mu, tau


def test_random_effects_mean_weighs_lines_by_noise_plus_scatter():
    f, e, sig, mu, tau = _w_m_case()
    m, se = joint._random_effects_mean(e, sig)
    # nearly equal weights: the standard error of a mean of 200 lines of scatter √(τ² + σ²)
    assert se == pytest.approx(np.sqrt(tau**2 + np.mean(sig**2)) / np.sqrt(f.size), rel=0.2)
    assert abs(m - mu) < 3 * se
    # no scatter beyond the noise (here half of σ): the 1/σ² mean and its standard error
    e0 = mu + 0.5 * sig * (e - np.mean(e)) / np.abs(e - np.mean(e))
    m0, se0 = joint._random_effects_mean(e0, sig)
    w = 1 / sig**2
    assert m0 == pytest.approx(np.sum(w * e0) / np.sum(w), rel=1e-9)
    assert se0 == pytest.approx(1 / np.sqrt(np.sum(w)), rel=1e-9)


def test_w_m_envelope_is_not_one_quiet_line_where_the_scatter_dominates():
    """Every 10th line has 30× less noise than the rest, all share a scatter of 0.5 %: with
    1/σ² weights those few lines take each window (about six effective lines): the envelope
    reached 1.5 × (|μ| + 9-10 τ/√lines) on four seeds; weighted by noise plus scatter, at most
    1.5 × (|μ| + 4.0 τ/√lines)."""
    f, e, sig, mu, tau = _w_m_case()
    W, grid, env = joint.uncertainty_weight(
        f, e, sig, f_max=2000.0, margin=1.5, window=1.3, grid_top=1.0, min_lines=15
    )
    inner = (grid > 400) & (grid < 1500)  # full windows
    n_win = np.array([np.sum(np.abs(np.log(f / g)) < np.log(1.3)) for g in grid[inner]])
    bound = 1.5 * (abs(mu) + 5 * tau / np.sqrt(n_win))
    assert np.all(env[inner] >= 1.5 * abs(mu) * 0.7)
    assert np.all(env[inner] < bound)
    mag = np.abs(np.array([complex(W(2j * np.pi * v)) for v in grid]))
    assert np.all(mag >= env * (1 - 1e-9))
    assert np.all(np.real(W.poles()) < 0) and np.all(np.real(W.zeros()) < 0)
