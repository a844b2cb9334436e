"""pms.identify: the experiment signals and each fit against independent references.

The whole-model round trips on pms.PMSModel benches are in test_identify_model.py.
"""

from __future__ import annotations

import numpy as np
import pms
import pytest
import scipy.signal
from hypothesis import given, settings
from hypothesis import strategies as st
from pms.errors import IdentificationError
from pms.identify import creep, linear, preisach, signals
from pms.identify.creep import creep_step_response
from pms.identify.linear import ev_response
from pms.identify.model import MAX_BENCH_TIME, identification_plan
from pms.identify.preisach import nrmse

FS = 20000.0
U_MIN, U_MAX = -20.0, 120.0


# ----------------------------------------------------------------------------- signals
@settings(max_examples=25, deadline=None)
@given(
    lo=st.floats(-200, 100),
    width=st.floats(1.0, 300.0),
    seed=st.integers(0, 10_000),
)
def test_signals_stay_in_range_and_start_at_u_min(lo, width, seed):
    hi = lo + width
    fs = 2000.0
    exps = [
        signals.creep_step(fs, u_min=lo, u_max=hi, hold=2.0, hold_back=1.0),
        signals.multisine(fs, u_min=lo, u_max=hi, f_max=500.0, periods=2, seed=seed),
        signals.chirp(fs, u_min=lo, u_max=hi, f1=500.0, sweep=0.5, repeats=2),
        signals.reversal_sequence(fs, signals.forc_levels(lo, hi, 5), u_min=lo, u_max=hi),
        signals.reversal_sequence(fs, signals.random_levels(lo, hi, 8, seed), u_min=lo, u_max=hi),
        signals.reversal_sequence(fs, signals.decaying_levels(lo, hi, 4), u_min=lo, u_max=hi),
    ]
    tol = 1e-12 * max(1.0, abs(lo), abs(hi))
    for e in exps:
        assert e.u.min() >= lo - tol and e.u.max() <= hi + tol, e.name
        assert e.u[0] == pytest.approx(lo), e.name
        assert e.duration == pytest.approx(e.u.size / fs)


def test_reversal_sequence_hits_every_level_with_zero_slope():
    lv = signals.forc_levels(U_MIN, U_MAX, 10)
    e = signals.reversal_sequence(FS, lv, u_min=U_MIN, u_max=U_MAX)
    turns = e.info["turns"]
    np.testing.assert_allclose(e.u[turns], lv, rtol=0, atol=1e-12)
    # Zero velocity at a reversal: the neighbouring steps are tiny against the mean slew.
    inner = turns[1:-1]
    step_at_turn = np.abs(e.u[inner + 1] - e.u[inner])
    assert np.max(step_at_turn) < 1e-4 * (U_MAX - U_MIN)


def test_default_plan_fits_the_bench_budget():
    plan = identification_plan(FS, u_min=U_MIN, u_max=U_MAX)
    assert plan.duration <= MAX_BENCH_TIME
    assert plan.u.min() >= U_MIN and plan.u.max() <= U_MAX
    assert plan.duration == pytest.approx(478.7, abs=0.5)  # 160 s of it high-frequency records
    # The experiments come in the documented order: creep, multisine, FORCs, triangles, the
    # operating records, the high-frequency records last.
    o = plan.offsets
    assert o["creep"] < o["multisine"] < o["forc"] < o["triangles"]
    assert o["operating_check"] < o["hf"] < o["hf_check"]
    for name, periods in (("hf", 100), ("hf_check", 60)):
        e = plan.experiments[name]
        assert e.info["periods"] == periods
        assert e.info["freqs"].min() >= 300.0 and 5900.0 < e.info["freqs"].max() <= 6000.0
        assert e.info["freqs"].size > 250  # ~1 % apart: a mode of ζ 0.01 spans two lines
    with pytest.raises(ValueError, match="bench time"):
        identification_plan(FS, u_min=U_MIN, u_max=U_MAX, creep_hold=500.0)


def test_signals_reject_bad_ranges():
    with pytest.raises(ValueError, match="u_max must exceed u_min"):
        signals.creep_step(FS, u_min=1.0, u_max=1.0)
    with pytest.raises(ValueError, match="outside the input range"):
        signals.multisine(FS, u_min=0.0, u_max=10.0, u_op=20.0)
    with pytest.raises(ValueError, match="leaves"):
        signals.multisine(FS, u_min=0.0, u_max=10.0, u_op=9.0, amplitude=2.0)
    with pytest.raises(ValueError, match="levels leave"):
        signals.reversal_sequence(FS, [0.0, 11.0], u_min=0.0, u_max=10.0)


# ------------------------------------------------------------------------------ linear
TRUE_EV = {
    "tau": 3.1e-4,
    "amp_wn": 2 * np.pi * 620.0,
    "amp_zeta": 0.52,
    "mech_wn": 2 * np.pi * 905.0,
    "mech_zeta": 0.045,
    "gain": 0.83,
}


def _scipy_ev_output(u, fs, p):
    """Independent reference: scipy's ZOH of the continuous cascade, run with lfilter."""
    num = [p["gain"] * p["amp_wn"] ** 2 * p["mech_wn"] ** 2]
    den = np.polymul(
        np.polymul([p["tau"], 1.0], [1.0, 2 * p["amp_zeta"] * p["amp_wn"], p["amp_wn"] ** 2]),
        [1.0, 2 * p["mech_zeta"] * p["mech_wn"], p["mech_wn"] ** 2],
    )
    bd, ad, _ = scipy.signal.cont2discrete((num, den), 1.0 / fs, "zoh")
    return scipy.signal.lfilter(np.ravel(bd), ad, u)


@pytest.fixture(scope="module")
def lti_record():
    e = signals.multisine(FS, u_min=U_MIN, u_max=U_MAX, periods=8)
    rng = np.random.default_rng(7)
    y = _scipy_ev_output(e.u, FS, TRUE_EV) + 0.01 * rng.standard_normal(e.u.size)
    return e, y


def test_linear_recovers_a_known_lti_system(lti_record):
    e, y = lti_record
    fit = linear(
        e.u[e.fit],
        y[e.fit],
        FS,
        period=e.info["period"],
        validation=(e.u[e.validate], y[e.validate]),
    )
    for k, v in TRUE_EV.items():
        assert getattr(fit, k) == pytest.approx(v, rel=5e-3), k
    assert fit.mech_wn == pytest.approx(TRUE_EV["mech_wn"], rel=1e-3)
    assert fit.validation_error < 0.01
    # The model's sampled response against scipy's freqz of the same ZOH system.
    f = np.geomspace(20.0, 1000.0, 50)
    x = np.array(
        [TRUE_EV[k] for k in ("tau", "amp_wn", "amp_zeta", "mech_wn", "mech_zeta", "gain")]
    )
    np.testing.assert_allclose(fit.response(f), ev_response(x, f, FS), rtol=0.01)


def test_linear_from_a_chirp_with_welch_segments():
    e = signals.chirp(FS, u_min=U_MIN, u_max=U_MAX, f0=5.0, f1=3000.0, sweep=2.0, repeats=8)
    y = _scipy_ev_output(e.u, FS, TRUE_EV) + 0.01 * np.random.default_rng(4).standard_normal(
        e.u.size
    )
    fit = linear(
        e.u[e.fit],
        y[e.fit],
        FS,
        nperseg=8192,
        f_min=20.0,
        f_max=2000.0,
        validation=(e.u[e.validate], y[e.validate]),
    )
    assert fit.mech_wn == pytest.approx(TRUE_EV["mech_wn"], rel=0.01)
    assert fit.tau == pytest.approx(TRUE_EV["tau"], rel=0.03)
    assert fit.validation_error < 0.03


def test_ev_response_matches_scipy_freqz():
    x = np.array(
        [TRUE_EV[k] for k in ("tau", "amp_wn", "amp_zeta", "mech_wn", "mech_zeta", "gain")]
    )
    u = np.zeros(4096)
    u[0] = 1.0
    h = _scipy_ev_output(u, FS, TRUE_EV)
    f = np.array([5.0, 300.0, 900.0, 3000.0])
    _, ref = scipy.signal.freqz(h, worN=f, fs=FS)
    np.testing.assert_allclose(ev_response(x, f, FS), ref, rtol=1e-6)


def test_linear_rejects_degenerate_records(lti_record):
    e, y = lti_record
    u = e.u[e.fit]
    yy = y[e.fit]
    with pytest.raises(ValueError, match="too short"):
        linear(u[:1000], yy[:1000], FS, period=1.0)
    with pytest.raises(ValueError, match="constant"):
        linear(np.full(u.size, 3.0), yy, FS, period=1.0)
    bad = yy.copy()
    bad[123] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        linear(u, bad, FS, period=1.0)
    with pytest.raises(ValueError, match="differ in length"):
        linear(u, yy[:-1], FS, period=1.0)
    with pytest.raises(ValueError, match="fs"):
        linear(u, yy, -1.0, period=1.0)


# ------------------------------------------------------------------------------- creep
TRUE_CREEP = ((0.021, 0.33, 4.4), (0.020, 0.31, 4.1))


def _creep_record(fs, amplitudes=(38.0, -17.0), noise=0.01, seed=3):
    """y for a two-step input through the creep, from scipy's exact step response."""
    e = signals.creep_step(fs, u_min=U_MIN, u_max=U_MAX, hold=120.0, hold_back=50.0)
    t = np.arange(e.u.size) / fs
    sysc = scipy.signal.lti([-z for z in TRUE_CREEP[0]], [-p for p in TRUE_CREEP[1]], 1.0)
    y = np.zeros(t.size)
    for t0, a in zip((e.info["t_up"], e.info["t_down"]), amplitudes):
        m = t >= t0
        _, s = sysc.step(T=t[m] - t0)
        y[m] += a * s
    rng = np.random.default_rng(seed)
    return e, 1.5 + y + noise * rng.standard_normal(t.size)


def test_creep_recovers_known_pairs_and_predicts_the_held_out_step():
    fs = 1000.0
    e, y = _creep_record(fs)
    fit = creep(e.u, y, fs, pairs=3)
    f = np.geomspace(1e-3, 10.0, 200)
    s = 2j * np.pi * f
    ref = np.prod([(s + z) / (s + p) for z, p in zip(*TRUE_CREEP)], axis=0)
    got = np.prod([(s + z) / (s + p) for z, p in zip(fit.zeros, fit.poles)], axis=0)
    assert np.max(np.abs(got / ref - 1)) < 2e-3
    assert fit.amplitude == pytest.approx(38.0, rel=1e-3)
    assert fit.dc_gain == pytest.approx(np.prod(np.divide(*TRUE_CREEP)), rel=1e-3)
    assert fit.validation_error < 1e-3
    # Interlacing p1 < z1 < p2 < ... (a spring-damper chain).
    inter = np.ravel(np.column_stack([fit.poles, fit.zeros]))
    assert np.all(np.diff(inter) > 0)
    np.testing.assert_allclose(
        creep_step_response(fit.zeros, fit.poles, [0.0, 1e6]), [1.0, fit.dc_gain], rtol=1e-9
    )


def test_creep_reads_a_zero_state_start_into_the_residues():
    """A record that starts from a zero linear state (as a simulated stage does: Γ(u_min) is
    a jump at t = 0 that creeps through the whole record) is fitted as well as one that starts
    at rest. Read as a constant rest level, its jump's creep biased the residues by ~h_0/A:
    G_c 2.3 % off and the held-out step 0.70 % (37× its noise part) before; now G_c 0.009 %
    and the held-out step 0.016 %, within its noise part 0.019 %."""
    fs = 1000.0
    e, y = _creep_record(fs, noise=0.0)
    t = np.arange(e.u.size) / fs
    sysc = scipy.signal.lti([-z for z in TRUE_CREEP[0]], [-p for p in TRUE_CREEP[1]], 1.0)
    _, s0 = sysc.step(T=t)
    rng = np.random.default_rng(4)
    y = y - 1.5 + 9.0 * s0 + 0.01 * rng.standard_normal(t.size)  # a 9 µm jump at t = 0 ...
    y[0] = 0.0  # ... from a zero state, which a strictly proper stage reads at its first sample
    fit = creep(e.u, y, fs, pairs=3, noise_rms=0.01)
    f = np.geomspace(1e-3, 10.0, 200)
    s = 2j * np.pi * f
    ref = np.prod([(s + z) / (s + p) for z, p in zip(*TRUE_CREEP)], axis=0)
    got = np.prod([(s + z) / (s + p) for z, p in zip(fit.zeros, fit.poles)], axis=0)
    assert np.max(np.abs(got / ref - 1)) < 1e-3
    assert fit.initial_step == pytest.approx(9.0, rel=2e-3)
    assert fit.amplitude == pytest.approx(38.0, rel=1e-3)
    assert fit.validation_error < 1.5 * fit.validation_noise
    assert fit.validation_noise == pytest.approx(1.9e-4, rel=0.05)  # 0.01 µm over the bins
    # fitted() is the model the fit scored (its RMS residual over the binned step)
    rms = np.sqrt(np.mean((fit.fitted(fit.t) - fit.y) ** 2)) / fit.amplitude
    assert rms == pytest.approx(fit.fit_error, rel=0.02)
    with pytest.raises(ValueError, match="noise_rms"):
        creep(e.u, y, fs, pairs=3, noise_rms=-1.0)


def test_creep_refuses_a_fit_whose_pole_ran_off(monkeypatch):
    """Held-out seed 106 (noise seed 1), 5 pairs: a pole ran off to e^{>709} and the residues
    came out NaN, which numpy's eigvals met as a LinAlgError out of identify (before and after
    the zero-state change). Such a fit is an IdentificationError, which the pair search skips."""
    import importlib

    creep_mod = importlib.import_module("pms.identify.creep")  # the module, not the function
    fs = 1000.0
    e, y = _creep_record(fs)
    real = creep_mod.scipy.optimize.least_squares

    def runaway(fun, x0, **kw):
        sol = real(fun, x0, **kw)
        sol.x = np.r_[sol.x[:-1], 800.0]  # the fastest pole at e^800 = inf
        return sol

    monkeypatch.setattr(creep_mod.scipy.optimize, "least_squares", runaway)
    with pytest.raises(IdentificationError, match="diverged"):
        creep(e.u, y, fs, pairs=3)


def test_creep_rejects_degenerate_records():
    fs = 1000.0
    e, y = _creep_record(fs)
    with pytest.raises(ValueError, match="constant"):
        creep(np.zeros(5000), y[:5000], fs)
    with pytest.raises(ValueError, match="too short"):
        creep(e.u[:100], y[:100], fs)
    short = signals.creep_step(fs, u_min=0.0, u_max=1.0, hold=0.5, hold_back=0.5)
    with pytest.raises(ValueError, match="too short"):
        creep(short.u, np.ones(short.u.size), fs)
    bad = y.copy()
    bad[-1] = np.inf
    with pytest.raises(ValueError, match="non-finite"):
        creep(e.u, bad, fs)


# ---------------------------------------------------------------------------- preisach
@pytest.fixture(scope="module")
def hysteresis_records():
    true = pms.Preisach.gaussian(40, U_MIN, U_MAX, output_span=70.0, width=16.0, offset=2.0)
    fs = 2000.0
    fit_e = signals.reversal_sequence(
        fs, signals.forc_levels(U_MIN, U_MAX, 30), u_min=U_MIN, u_max=U_MAX
    )
    val_e = signals.reversal_sequence(
        fs, signals.random_levels(U_MIN, U_MAX, 30, seed=5), u_min=U_MIN, u_max=U_MAX
    )
    rng = np.random.default_rng(11)
    out = []
    for e in (fit_e, val_e):
        H = true.copy()
        H.reset()
        out.append((e.u, H.apply(e.u) + 0.01 * rng.standard_normal(e.u.size)))
    return true, out


def test_preisach_recovers_a_known_operator_on_held_out_reversals(hysteresis_records):
    true, ((u, y), (uv, yv)) = hysteresis_records
    fit = preisach(u, y, n=30, u_min=U_MIN, u_max=U_MAX, validation=(uv, yv))
    H = fit.hysteresis
    assert isinstance(H, pms.Preisach)
    assert np.all(np.asarray(H.weights) >= 0)
    assert fit.validation_error < 2e-3
    # Independent check on the operator itself (no noise): another random sequence.
    lv = signals.random_levels(U_MIN, U_MAX, 25, seed=99)
    e = signals.reversal_sequence(500.0, lv, u_min=U_MIN, u_max=U_MAX)
    T = true.copy()
    T.reset()
    H.reset()
    assert nrmse(H.apply(e.u), T.apply(e.u)) < 2e-3


def test_preisach_smoothness_smooths_the_density(hysteresis_records):
    _, ((u, y), _) = hysteresis_records
    rough = preisach(u, y, n=20, u_min=U_MIN, u_max=U_MAX, smoothness=0.0)
    smooth = preisach(u, y, n=20, u_min=U_MIN, u_max=U_MAX, smoothness=0.5)

    def roughness(H):
        w = np.asarray(H.weights)
        return float(np.sum(np.diff(w, axis=0)[np.tril_indices(w.shape[0] - 1)] ** 2))

    assert roughness(smooth.hysteresis) < roughness(rough.hysteresis)


def test_preisach_rejects_degenerate_records(hysteresis_records):
    _, ((u, y), _) = hysteresis_records
    with pytest.raises(ValueError, match="outside the input range"):
        preisach(u + 50.0, y, n=10, u_min=U_MIN, u_max=U_MAX)
    with pytest.raises(ValueError, match="constant"):
        preisach(np.full(u.size, 10.0), y, n=10, u_min=U_MIN, u_max=U_MAX)
    with pytest.raises(ValueError, match="less than half"):
        preisach(np.linspace(0, 10, 1000), np.linspace(0, 1, 1000), n=10, u_min=U_MIN, u_max=U_MAX)
    bad = y.copy()
    bad[7] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        preisach(u, bad, n=10, u_min=U_MIN, u_max=U_MAX)
    with pytest.raises(ValueError, match="fs is needed"):
        preisach(u, y, n=10, u_min=U_MIN, u_max=U_MAX, creep=((1.0,), (0.9,)))


def test_linear_rejects_an_output_that_does_not_respond(lti_record):
    e, _ = lti_record
    u = e.u[e.fit]
    noise = np.random.default_rng(1).standard_normal(u.size)
    with pytest.raises(ValueError, match="hardly responds"):
        linear(u, noise, FS, period=1.0, validation=(u, noise[::-1].copy()))
    with pytest.raises(ValueError, match="output y is constant"):
        linear(u, np.zeros(u.size), FS, period=1.0)
