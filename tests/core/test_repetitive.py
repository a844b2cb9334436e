"""pms.RepetitiveController (Rust) and the repetitive loop: construction, stepping, properties,
pms.save, and learning in the composite loop."""

from __future__ import annotations

import numpy as np
import pms
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pms import RepetitiveController
from pms.paper.scenarios import default_bench, sine_with_lead_in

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
    n_lead, periods = 400, 40
    n = n_lead + int(np.ceil(periods * FS / 600)) + 256
    r = sine_with_lead_in(np.arange(n) / FS, 600.0, 10.0, 40.0)
    res = pms.simulate_repetitive(bench, design600, rc, r, seed=5, learn_from=n_lead)
    per = res.rms_per_period(1 / 600.0, n=n - 256)
    k0 = int(np.ceil(n_lead / (FS / 600)))
    per = per[k0 : k0 + periods]
    assert per.size == periods
    # unlearned first period: measured 0.099 µm (0.25 before closed_loop's lead-in removed
    # the start-up step of Ĝ⁻¹F); the last ten learned ones below RC_TOL
    assert per[0] > 0.06
    assert np.mean(per[-10:]) < RC_TOL
    assert design600.u_min <= res.u.min() and res.u.max() <= design600.u_max
    assert np.all(np.isfinite(rc.table))
    assert rc.guard == 3.0 and rc.trips == 0  # converging: the guard never tripped
    with pytest.raises(ValueError, match="ahead"):
        pms.closed_loop_repetitive(
            bench.discrete_plant(FS), design600.core, rc, r, preview=design600.preview + 1
        )


# measured on this bench and seed: 0.0084 µm over periods 31-40 (0.027 without the
# command-gain cap, max_command_gain=None)
RC_TOL = 0.012


@pytest.mark.slow  # 22 s: the design with two resonant terms
def test_learns_on_a_loop_with_resonant_tone_terms_through_an_output_step():
    """two_modes_disturbed (its true stage, the inner loop with the 120 / 73 Hz resonant terms):
    the output step at 60 ms trips the guard. Before, the guard's ramp back and the learning's
    restart stepped the command by one period's increment (0.09 µm: ±250 V through Ĝ⁻¹F), u
    saturated and table and resonators diverged together: periods 31-40 at 2.84 µm, u at both
    limits, |Δc| up to 0.93 µm per sample. Measured now (with closed_loop's lead-in): 0.0155 µm,
    u in [−10.0, 91.3] V, off the rails, |Δc| ≤ 0.018 µm (what is left is the resonators'
    unconverged tones and the step's transient)."""
    bench = pms.benches.named()["two_modes_disturbed"]
    model = bench.stage
    design = pms.design_composite(
        model, FS, reference_hz=600.0, variant="inner", reject_tones_hz=[120.0, 73.0]
    )
    assert design.info["tones_rejected_hz"]
    rc = pms.design_repetitive(
        design, 100, harmonic_hz=600.0, model=model, model_error_hz=5000.0, rho_max=0.9
    )
    n_lead, periods = 400, 40
    n = n_lead + int(np.ceil(periods * FS / 600)) + 256
    r = sine_with_lead_in(np.arange(n) / FS, 600.0, 10.0, 40.0)
    res = pms.simulate_repetitive(bench, design, rc, r, seed=5, learn_from=n_lead)
    per = res.rms_per_period(1 / 600.0, n=n - 256)
    k0 = int(np.ceil(n_lead / (FS / 600)))
    per = per[k0 : k0 + periods]
    assert per.size == periods
    assert rc.trips >= 1  # the step tripped the guard (measured 1)
    assert np.mean(per[30:40]) < 0.03
    u = res.u[n_lead : n - 256]
    assert bench.u_min < u.min() and u.max() < bench.u_max  # off the rails (it diverged there)
    assert np.max(np.abs(np.diff(res.c[n_lead : n - 256]))) < 0.03
