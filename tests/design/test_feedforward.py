"""feedforward_filters: ZPETC inverse of the sampled plant times F, and the true pre-filter."""

import math

import control
import numpy as np
import pms
import pytest
import scipy.signal
from pms.design.feedforward import feedforward_design, feedforward_filters
from pms.lti import group_delay_samples, sos_frequency_response


def _scipy_zoh_response(G, fs, f):
    """Independent ZOH of G: scipy on python-control's realisation of the transfer function."""
    S = control.ss(G)
    Ad, Bd, Cd, Dd, _ = scipy.signal.cont2discrete((S.A, S.B, S.C, S.D), 1 / fs, "zoh")
    n = Ad.shape[0]
    return np.array(
        [
            (Cd @ np.linalg.solve(np.exp(2j * np.pi * x / fs) * np.eye(n) - Ad, Bd) + Dd)[0, 0]
            for x in f
        ]
    )


@pytest.mark.parametrize(("fs", "corner"), [(20e3, 2400.0), (20e3, 1000.0), (10e3, 1800.0)])
def test_sampled_plant_times_inverse_is_prefilter(paper, fs, corner):
    inverse, prefilter = feedforward_filters(paper.G(), fs, prefilter_hz=corner)
    assert isinstance(inverse, pms.SosFilter) and isinstance(prefilter, pms.SosFilter)
    f = np.concatenate([np.geomspace(1e-3, corner, 60), [corner]])
    lhs = _scipy_zoh_response(paper.G(), fs, f) * sos_frequency_response(inverse.sos, f, fs)
    rhs = sos_frequency_response(prefilter.sos, f, fs)
    assert np.max(np.abs(lhs / rhs - 1)) < 0.02
    # in fact it is exact up to rounding
    assert np.max(np.abs(lhs / rhs - 1)) < 1e-6
    # unit DC gain: the static map is inverted exactly
    assert abs(sos_frequency_response(prefilter.sos, [0.0], fs)[0] - 1) < 1e-9


def test_time_domain_through_rust_filters(paper):
    fs = 20e3
    inverse, prefilter = feedforward_filters(paper, fs, prefilter_hz=(4.0 * 600))
    t = np.arange(8000) / fs
    r = 40 + 10 * np.sin(2 * np.pi * 600 * t)
    v = inverse.apply(r)
    y = paper.discrete_linear(fs).apply(v)
    yp = prefilter.apply(r)
    assert np.max(np.abs(y - yp)) < 1e-7 * 40
    # settled: the prefilter output is a delayed copy of r with >= 95 % of its amplitude
    assert np.ptp(yp[-2000:]) / 2 > 0.95 * 10


def test_default_corner_keeps_95_percent(paper):
    for fs in (10e3, 20e3, 50e3):
        for ref in (20.0, 200.0, 600.0):
            _, pre = feedforward_filters(paper, fs, prefilter_hz=(4.0 * ref))
            gain = abs(sos_frequency_response(pre.sos, [ref], fs)[0])
            assert 0.95 <= gain <= 1.0 + 1e-9, (fs, ref, gain)


def test_zpetc_structure_at_20khz(paper):
    d = feedforward_design(paper, 20e3, prefilter_hz=2400.0)
    np.testing.assert_allclose(np.sort(np.abs(d.uncancelled_zeros)), [2.19, 21.9], rtol=2e-3)
    assert d.preview_samples == 3  # relative degree 1 + two uncancelled zeros
    # both filters are stable; the inverse's slow poles are the creep zeros (first-order)
    for sos in (d.inverse_sos, d.prefilter_sos):
        for row in sos:
            assert np.all(np.abs(np.roots(row[3:])) < 1)
    slow = sorted(-row[4] for row in d.inverse_sos if row[5] == 0 and -row[4] > 0.99)
    np.testing.assert_allclose(
        slow, np.sort(np.exp(-np.array(paper.creep_zeros) / 20e3)), rtol=1e-12
    )


def test_group_delay_is_the_preview(paper):
    fs, ref = 20e3, 600.0
    _, pre = feedforward_filters(paper, fs, prefilter_hz=(4.0 * ref))
    d = group_delay_samples(pre, fs, ref)
    # against the numerical slope of the unwrapped phase
    f = ref + np.array([-0.5, 0.5])
    ph = np.unwrap(np.angle(sos_frequency_response(pre.sos, f, fs)))
    slope = -(ph[1] - ph[0]) / (2 * np.pi * (f[1] - f[0])) * fs
    assert d == pytest.approx(slope, rel=1e-4)
    # Bessel F + ZPETC: nearly linear phase, so advancing r by d cancels the lag at ref
    phase = np.angle(
        sos_frequency_response(pre.sos, [ref], fs)[0] * np.exp(2j * np.pi * ref * d / fs)
    )
    assert abs(phase) < 0.01
    assert 3 < d < 12
    assert group_delay_samples(pre.sos, fs) == pytest.approx(group_delay_samples(pre, fs, 0.0))


def test_bad_input(paper):
    G = paper.G()
    with pytest.raises(ValueError, match="fs"):
        feedforward_filters(G, 0.0, prefilter_hz=1e3)
    with pytest.raises(ValueError, match="prefilter_hz"):
        feedforward_filters(G, 20e3, prefilter_hz=10e3)
    with pytest.raises(ValueError, match="prefilter_hz"):
        feedforward_filters(G, 20e3, prefilter_hz=math.nan)
    with pytest.raises(ValueError, match="relative degree"):
        feedforward_filters(G, 20e3, prefilter_hz=2e3, order=3)
    with pytest.raises(ValueError, match="order"):
        feedforward_filters(G, 20e3, prefilter_hz=2e3, order=5.5)
    s = control.tf("s")
    with pytest.raises(ValueError, match="unstable"):
        feedforward_filters(1e6 / ((s - 10) * (s + 1e3)), 20e3, prefilter_hz=2e3)
    with pytest.raises(ValueError, match="at_hz"):
        group_delay_samples(np.array([[1.0, 0, 0, 1, 0, 0]]), 20e3, 15e3)


# --- issue 11: F exact at a known smooth periodic reference; a square keeps a smoothing F --------


@pytest.mark.parametrize("ref", [600.0, 300.0, 200.0])
def test_exact_at_reference_and_three_harmonics(paper, ref):
    """|F·z^P − 1| ≤ 1e-3 and |arg| ≤ 1 mrad at f_ref … 4 f_ref (achieved: ≤ 1e-12)."""
    from pms.design.composite import design_composite

    fs = 20e3
    ctrl = design_composite(paper, fs, reference_hz=ref, feedback=None)
    assert ctrl.feedforward_design.reference_preview == ctrl.preview
    err = ctrl.prefilter_error(ref, harmonics=3)
    assert err["abs_error"] <= 1e-3 and err["phase_rad"] <= 1e-3
    assert err["abs_error"] < 1e-9 and err["phase_rad"] < 1e-9  # in fact exact to rounding
    for x in ctrl.feedforward_design.exactness():
        assert x["abs_error"] < 1e-9
    # the plant's sampled model times the inverse is still the pre-filter (e = F r − y is true)
    f = np.array([ref, 2 * ref, 1000.0])
    inv, pre = ctrl.feedforward_design.filters()
    lhs = _scipy_zoh_response(paper.G(), fs, f) * sos_frequency_response(inv.sos, f, fs)
    assert np.max(np.abs(lhs / sos_frequency_response(pre.sos, f, fs) - 1)) < 1e-6
    # F stays a bounded low-pass: no gain above 2.5 anywhere, small at Nyquist
    fg = np.linspace(0, fs / 2, 2001)
    g = np.abs(sos_frequency_response(pre.sos, fg, fs))
    assert g.max() < 2.5 and g[-1] < 0.05


def test_without_correction_f_costs_the_sine(paper):
    """What the correction removes: the plain F loses ≈ 4.5 % and a fraction of a sample."""
    from pms.design.composite import design_composite

    ctrl = design_composite(paper, 20e3, reference_hz=600.0, feedback=None, smooth_reference=False)
    assert ctrl.prefilter_error(600.0, harmonics=0)["abs_error"] > 0.03


def test_exact_sine_keeps_u_in_range_once_started(paper):
    """On the paper bench the feed-forward's u for the 600 Hz sine stays inside the amplifier
    range over the whole run once r is 1 µm off the bottom of the travel (it starts at rest there)."""
    from pms.design.composite import design_composite
    from pms.paper.scenarios import REFERENCE_TAIL, SCENARIOS, default_bench

    fs = 20e3
    sc = SCENARIOS["sine600"]
    ctrl = design_composite(paper, fs, reference_hz=600.0, feedback=None)
    r = sc.reference(fs, (2000 + REFERENCE_TAIL) / fs)
    res = pms.simulate_closed_loop(default_bench(), ctrl, r, fs).head(2000)
    # r leaves rest at the bottom of the travel, where Γ̂⁻¹ asks u_min; from 1 µm up u keeps
    # 5 V off both limits (measured [−10.9, 81.3] V)
    u = res.u[int(np.argmax(res.r > 1.0)) :]
    assert paper.u_min + 5 < u.min() and u.max() < paper.u_max - 5
    # F r as the loop ran it (preview included) is r itself over the settled half: F costs the
    # sine nothing (what is left of r − y is model error, here the nominal model's)
    assert np.sqrt(np.mean((res.r - res.r_f)[1000:] ** 2)) < 1e-3 * 10.0


def test_square_prefilter_edge_timing(paper):
    """A square keeps the smoothing F, no slower than the spec: F r (preview included) reaches
    90 % of an edge ≤ 1 ms after r's edge and stays within 1 % from 1.5 ms on (achieved: 0.70
    and 1.15 ms at 250 Hz; 0.90 and 1.45 ms at the reproduce scenario's 200 Hz, the slowest
    corner in 10 Hz steps inside the spec: 190 Hz takes 1.55 ms to settle)."""
    from pms.design.composite import design_composite
    from pms.paper.reproduce import edge_timing
    from pms.paper.scenarios import SCENARIOS

    def timing(corner):
        ctrl = design_composite(
            paper,
            20e3,
            reference_hz=20.0,
            smooth_reference=False,
            prefilter_hz=corner,
            feedback=None,
        )
        assert ctrl.feedforward_design.correction is None
        return edge_timing(ctrl)

    t = timing(250.0)
    assert t["edge_90_ms"] <= 0.75 and t["edge_1pct_ms"] <= 1.2
    t = timing(SCENARIOS["square20"].prefilter_hz)
    assert t["edge_90_ms"] <= 1.0 and t["edge_1pct_ms"] <= 1.5
    assert timing(190.0)["edge_1pct_ms"] > 1.5


@pytest.mark.parametrize("delay_samples", [1.0, 1.5, 2.8])
def test_feedforward_compensates_the_model_delay(paper, delay_samples):
    """On a plant with a delay (and a 2.3 kHz mode) that the design model has too, the
    feed-forward alone tracks: a 600 Hz sine to RMS(r − y) ≤ 0.012 µm (achieved 0.0076-0.0090;
    the hysteresis inverse's start-up is what is left) and F r on a square to ≤ 1e-8 µm
    (achieved ≤ 3.3e-9). Without the delay in the inverse the sine's error is the delay's:
    2 sin(π·600·d/fs)·7.07 µm = 1.3 µm for one sample."""
    import dataclasses

    from pms.design.composite import design_composite
    from pms.design.feedforward import design_feedforward
    from pms.paper.scenarios import SCENARIOS
    from pms.simulate import simulate_closed_loop

    fs = 20e3
    m = dataclasses.replace(
        paper, delay=delay_samples / fs, extra_modes=((2 * math.pi * 2300.0, 0.02),)
    )
    for name, limit in (("sine600", 0.012), ("square20", 1e-8)):
        sc = SCENARIOS[name]
        n = round(sc.duration_s * fs)
        r = sc.reference(fs, (n + 200) / fs)
        if sc.smooth:
            ffd = design_feedforward(m, fs, reference_hz=sc.reference_hz, harmonics=sc.harmonics)
        else:
            ffd = design_feedforward(m, fs, prefilter_hz=sc.prefilter_hz, reference_hz=20.0)
        ctrl = design_composite(
            m, fs, feedback=None, prefilter_hz=ffd.prefilter_hz, feedforward_design=ffd
        )
        res = simulate_closed_loop(m, ctrl, r, fs, noise=False, seed=0).head(n)
        e = ((res.r if sc.smooth else res.r_f) - res.y)[n // 2 :]
        assert np.sqrt(np.mean(e**2)) <= limit, name
        assert m.u_min < res.u[n // 2 :].min() and res.u[n // 2 :].max() < m.u_max
