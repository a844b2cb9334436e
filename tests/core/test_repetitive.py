"""pms.RepetitiveController (Rust) and the repetitive loop: construction, stepping, properties,
pms.save, and learning in the composite loop."""

from __future__ import annotations

import numpy as np
import pms
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pms import RepetitiveController
from pms.paper.scenarios import LEAD_IN_SIGMA_S, default_bench, sine_with_lead_in

FS = 20000.0


def test_rejects_bad_construction():
    with pytest.raises(ValueError, match="ahead"):
        RepetitiveController(8, [0.5, 0.25], lead=3, ahead=4)  # 4 + 1 + 3 + 1 > 8
    with pytest.raises(ValueError, match="table"):
        RepetitiveController(8, [1.0], table=np.zeros(7))
    with pytest.raises(ValueError, match="finite"):
        RepetitiveController(8, [np.nan])
    with pytest.raises(ValueError, match="gain"):
        RepetitiveController(8, [1.0], gain=np.inf)
    with pytest.raises(ValueError, match="period"):
        RepetitiveController(0, [1.0])
    for guard in (0.5, np.nan):
        with pytest.raises(ValueError, match="guard"):
            RepetitiveController(8, [1.0], guard=guard)


def test_learns_each_phase_of_an_identity_plant():
    d = np.array([1.0, -2.0, 0.5, 3.0, 0.0, -1.0, 2.5, 0.25])
    rc = RepetitiveController(8, [1.0], gain=0.5)
    c = float(rc.table[0])
    for k in range(8 * 40):
        c = rc.step(d[k % 8] - c)  # y = c: e = d − c
    np.testing.assert_allclose(rc.table, d, atol=1e-9)
    assert rc.samples == 320


def _run_identity(rc: RepetitiveController, d: np.ndarray, sign: float, periods: int):
    """y = sign·c on an 8-phase table; returns the largest |e| seen."""
    c, worst = float(rc.table[0]), 0.0
    for k in range(d.size * periods):
        e = d[k % d.size] - sign * c
        worst = max(worst, abs(e))
        c = rc.step(e)
    return worst


def test_guard_stops_a_diverging_learning():
    # y = −c: every step of the learning makes the error 1 + gain times larger
    d = np.array([1.0, -2.0, 0.5, 3.0, 0.0, -1.0, 2.5, 0.25])
    free = RepetitiveController(8, [1.0], gain=0.5, c_max=100.0)
    assert _run_identity(free, d, -1.0, 60) > 50.0
    assert free.trips == 0 and free.guard == np.inf
    rc = RepetitiveController(8, [1.0], gain=0.5, c_max=100.0, guard=1.3)
    worst = _run_identity(rc, d, -1.0, 60)
    # a period is at most guard × the best RMS before the trip, the next one step more
    assert worst <= np.max(np.abs(d)) * 1.3 * 1.5 + 1e-9
    assert rc.trips >= 3 and rc.weight <= 0.125
    assert rc.best_rms == pytest.approx(np.sqrt(np.mean(d**2)), rel=1e-12)
    rc.reset()
    assert rc.trips == 0 and rc.weight == 1.0 and rc.best_rms == np.inf


def test_guard_leaves_a_converging_learning_alone():
    d = np.array([1.0, -2.0, 0.5, 3.0, 0.0, -1.0, 2.5, 0.25])
    rc = RepetitiveController(8, [1.0], gain=0.5, guard=1.3)
    _run_identity(rc, d, 1.0, 40)
    np.testing.assert_allclose(rc.table, d, atol=1e-9)
    assert rc.trips == 0 and rc.weight == 1.0 and rc.best_rms < 1e-9


@settings(max_examples=60, deadline=None)
@given(
    table=st.lists(st.floats(-5, 5), min_size=12, max_size=12),
    periods=st.integers(1, 5),
)
def test_zero_error_leaves_the_table(table, periods):
    rc = RepetitiveController(12, [1.0], table=np.array(table))
    for _ in range(12 * periods):
        rc.step(0.0)
    np.testing.assert_array_equal(rc.table, table)


@settings(max_examples=60, deadline=None)
@given(
    errs=st.lists(st.one_of(st.floats(-1e3, 1e3), st.just(float("nan"))), min_size=1, max_size=300),
    gain=st.floats(0.0, 2.0),
)
def test_bounded_for_any_error(errs, gain):
    rc = RepetitiveController(17, [0.4, 0.2, 0.1], gain=gain, lead=2, ahead=5, c_max=3.0)
    for e in errs:
        c = rc.step(e)
        assert np.isfinite(c) and abs(c) <= 3.0
    assert np.all(np.abs(rc.table) <= 3.0)


def test_save_load_keeps_the_learned_table(tmp_path):
    rc = RepetitiveController(10, [0.5, 0.25], gain=0.7, lead=1, ahead=3, c_max=5.0, guard=1.7)
    for k in range(57):
        rc.step(np.sin(0.3 * k))
    path = tmp_path / "rc.json"
    pms.save(rc, path)
    back = pms.load(path)
    assert isinstance(back, RepetitiveController)
    for name in ("period", "gain", "lead", "ahead", "c_max", "guard"):
        assert getattr(back, name) == getattr(rc, name)
    np.testing.assert_array_equal(back.table, rc.table)
    np.testing.assert_array_equal(back.taps, rc.taps)
    assert back.samples == 0  # loads reset


def _from_rest(bench, design, rc, periods):
    """The 600 Hz sine from rest (the 24 ms lead-in, learning from its end) with ``rc`` in the
    loop: the run, the RMS of each of the ``periods`` whole periods after the lead-in, the
    run's length n (its 256-sample tail included) and the reference."""
    k0 = int(np.ceil(N_LEAD / (FS / 600)))
    n = int(np.ceil((k0 + periods) * FS / 600)) + 256
    r = sine_with_lead_in(np.arange(n) / FS, 600.0, 10.0, 40.0)
    res = pms.simulate_repetitive(bench, design, rc, r, seed=5, learn_from=N_LEAD)
    per = res.rms_per_period(1 / 600.0, n=n - 256)[k0 : k0 + periods]
    assert per.size == periods
    return res, per, n, r


@pytest.fixture(scope="module")
def design600():
    return pms.design_composite(pms.PMSModel.paper(), FS, reference_hz=600.0)


def test_repetitive_loop_learns_sine600(design600):
    bench = default_bench()
    rc = pms.design_repetitive(
        design600, 100, harmonic_hz=600.0, model=bench, model_error_hz=5000.0, rho_max=0.9
    )
    assert rc.ahead == design600.preview and rc.period == 100
    rho = pms.repetitive.rc_check(design600, rc, model=bench, model_error_hz=5000.0)
    assert rho <= 0.9 + 1e-9
    res, per, _, r = _from_rest(bench, design600, rc, 40)
    # unlearned first period after the lead-in: measured 0.051 µm (the default D-K design
    # since its K steps are checked against their bound; 0.279 before); the last ten learned
    # ones measured 0.0053, below RC_TOL and a fifth of the unlearned period
    assert per[0] > 0.04
    assert np.mean(per[-10:]) < min(RC_TOL, per[0] / 5)
    assert design600.u_min <= res.u.min() and res.u.max() <= design600.u_max
    assert np.all(np.isfinite(rc.table))
    assert rc.guard == 3.0 and rc.trips == 0  # converging: the guard never tripped
    with pytest.raises(ValueError, match="ahead"):
        pms.closed_loop_repetitive(
            bench.discrete_plant(FS), design600.core, rc, r, preview=design600.preview + 1
        )


def test_band_limited_taps_keep_the_harmonics_and_pass_less_elsewhere(design600):
    """The table is the LTI recursion c = z^−N Q(c + γ e) along time, so Q acts on e off the
    period's grid too: the band-limited taps keep Q at the learned harmonics (600 / 1200 /
    1800 Hz), leave DC to the feedback and pass less of the rest through Ĝ⁻¹F (measured on the
    paper design: max |Ĝ⁻¹F·Q| above 2 kHz 8.6 against 29.5 for the grid-exact taps)."""
    from pms.learn import _loop_parts
    from pms.repetitive import _dense_grid, _fir_response

    bench = default_bench()
    kw = {"harmonic_hz": 600.0, "model": bench, "model_error_hz": 5000.0, "rho_max": 0.9}
    bl = pms.design_repetitive(design600, 100, **kw)
    grid = pms.design_repetitive(design600, 100, band_limited=False, **kw)
    dc = pms.design_repetitive(design600, 100, learn_dc=True, **kw)
    f = np.array([0.0, 200.0, 400.0, 600.0, 1200.0, 1800.0])
    q_bl, q_grid, q_dc = (_fir_response(np.asarray(x.taps), f, FS) for x in (bl, grid, dc))
    np.testing.assert_allclose(q_bl[3:], q_grid[3:], atol=1e-9)  # the learned harmonics
    assert q_bl[3] > 0.9 and q_grid[0] == pytest.approx(0.0, abs=1e-9)
    assert q_bl[0] == pytest.approx(0.0, abs=1e-9)  # DC is the feedback's
    assert np.all(np.abs(q_bl[1:3]) < 0.05)  # 200 / 400 Hz: not learned (measured ≤ 0.03)
    assert q_dc[0] == pytest.approx(1.0, abs=1e-6)  # learn_dc: DC learned as designed
    fd = _dense_grid(FS)
    ff = np.abs(_loop_parts(design600, fd, bench)["FF"])
    hi = fd > 2000.0

    def cost(x):
        return float(np.max(ff[hi] * np.abs(_fir_response(np.asarray(x.taps), fd[hi], FS))))

    assert cost(bl) < 0.5 * cost(grid)  # measured 8.6 / 29.5
    for x in (bl, grid):
        assert pms.repetitive.rc_check(design600, x, model=bench, model_error_hz=5000.0) <= 0.9
        # nominal (no model error, no hysteresis error): stable on the dense grid (measured
        # 0.50); the robust bound exceeds 1 near 700 Hz, where the feedback's |S| peaks and
        # 101 taps cannot fall from Q(600 Hz) = 1 fast enough
        nominal = pms.repetitive.rc_check(
            design600,
            x,
            model=bench,
            dense=True,
            model_error=lambda f: np.zeros_like(f),
            hysteresis_error=0.0,
        )
        assert nominal < 0.6


# measured on this bench and seed: 0.0073 µm over periods 31-40 after the 24 ms lead-in
# (0.0070 with the grid-exact taps; 0.027 without the command-gain cap, before the lead-in)
RC_TOL = 0.012
N_LEAD = round(24 * LEAD_IN_SIGMA_S * FS)  # the sine's lead-in from rest (480 samples)


@pytest.mark.slow  # 22 s: the design with two resonant terms
def test_learns_on_a_loop_with_resonant_tone_terms_through_an_output_step():
    """two_modes_disturbed (its true stage, the inner loop with the 120 / 73 Hz resonant terms):
    the output step at 60 ms trips the guard. Before, the guard's ramp back and the learning's
    restart stepped the command by one period's increment (0.09 µm: ±250 V through Ĝ⁻¹F), u
    saturated and table and resonators diverged together: periods 31-40 at 2.84 µm, u at both
    limits, |Δc| up to 0.93 µm per sample. Measured now (24 ms lead-in from rest, band-limited
    taps, DC not learned): 0.0164 µm, u in [20.1, 72.1] V after the lead-in, |Δc| ≤ 0.016 µm;
    learning DC as well: 0.0186 µm and u in [−10.9, 91.9] V (the table learned the step's
    offset against the feedback). What is left is the resonators' unconverged tones and the
    step's transient."""
    bench = pms.benches.named()["two_modes_disturbed"]
    model = bench.stage
    design = pms.design_composite(
        model, FS, reference_hz=600.0, variant="inner", reject_tones_hz=[120.0, 73.0]
    )
    assert design.info["tones_rejected_hz"]
    rc = pms.design_repetitive(
        design, 100, harmonic_hz=600.0, model=model, model_error_hz=5000.0, rho_max=0.9
    )
    n_lead = N_LEAD
    res, per, n, _ = _from_rest(bench, design, rc, 40)
    assert rc.trips >= 1  # the step tripped the guard (measured 1)
    assert np.mean(per[30:40]) < 0.02
    u = res.u[n_lead : n - 256]
    assert 10.0 < u.min() and u.max() < 80.0  # far off the rails (it diverged there)
    assert np.max(np.abs(np.diff(res.c[n_lead : n - 256]))) < 0.025


def test_internal_model_channel_removes_what_the_table_cannot():
    """RC learns what repeats; an output step and the tones the resonant terms have not yet
    converged on do not. The internal-model channel (``observer=True``) removes those through
    the model, so the periods after the step fall below what the table alone leaves. Measured
    on two_modes_disturbed's true stage (periods 31-40 from rest, 9 s): 0.0160 µm without the
    channel, 0.0087 with it (bounds 1.4× and the ratio 0.7 against the measured 0.54)."""
    bench = pms.benches.named()["two_modes_disturbed"]
    model = bench.stage
    kw = {"reference_hz": 600.0, "variant": "inner", "reject_tones_hz": [120.0, 73.0]}
    plain = pms.design_composite(model, FS, **kw)
    channel = pms.design_composite(
        model, FS, feedback_design=plain.feedback_design, observer=True, **kw
    )
    assert channel.observer is not None and plain.observer is None
    means = {}
    for lab, design in (("plain", plain), ("channel", channel)):
        rc = pms.design_repetitive(
            design, 100, harmonic_hz=600.0, model=model, model_error_hz=5000.0, rho_max=0.9
        )
        res, per, _, _ = _from_rest(bench, design, rc, 40)
        means[lab] = float(np.mean(per[30:40]))
        assert design.u_min <= res.u.min() and res.u.max() <= design.u_max
        assert np.all(np.isfinite(res.u)) and np.all(np.isfinite(rc.table))
    assert means["channel"] < 0.012  # measured 0.0087
    assert means["channel"] < 0.7 * means["plain"]  # measured 0.0087 against 0.0160
