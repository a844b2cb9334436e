"""discretize(): ZOH and Tustin into SOS, against independent references; bad input."""

import dataclasses
import math

import control
import numpy as np
import pms
import pytest
import scipy.signal
from hypothesis import given, settings
from hypothesis import strategies as st
from pms.lti import (
    cascade_realization,
    discrete_zpk,
    discretize,
    sos_frequency_response,
    zoh,
    zoh_delta,
    zpk_to_sos,
)


def zpk_eval(z, p, k, x):
    return k * np.prod(x - np.asarray(z)) / np.prod(x - np.asarray(p))


def _zoh_poisson(z, p, k, f, fs, terms=400):
    """ZOH-equivalent response by the sampling (Poisson) sum, independent of any realisation:
    H_d(e^{jωT}) = Σ_k G(jω_k) e^{-jω_k T/2} sinc(ω_k T/2), ω_k = ω + k ω_s."""
    T = 1 / fs
    out = []
    for fi in np.atleast_1d(f):
        wk = 2 * np.pi * (fi + fs * np.arange(-terms, terms + 1))
        ker = np.exp(-0.5j * wk * T) * np.sinc(wk * T / (2 * np.pi))
        g = np.array([zpk_eval(z, p, k, 1j * w) for w in wk])
        out.append(np.sum(g * ker))
    return np.array(out)


@pytest.mark.parametrize("fs", [10e3, 20e3, 1e6])
def test_zoh_of_plant_matches_sampling_sum(paper, fs):
    f = np.array([0.003, 0.3, 30.0, 600.0, fs / 20, fs / 4])
    ref = _zoh_poisson(*paper.zpk(), f, fs)
    sos = discretize(paper.G(), fs).sos
    got = sos_frequency_response(sos, f, fs)
    # SOS coefficients near z = 1 carry ~1e-16 absolute error: 1e-7 relative at 1 MHz
    tol = 1e-9 if fs <= 20e3 else 1e-6
    np.testing.assert_allclose(got, ref, rtol=tol)
    # and the model's own exact zpk (no polynomial roots) gives the same filter
    np.testing.assert_allclose(
        sos_frequency_response(discretize(paper, fs).sos, f, fs), ref, rtol=tol
    )


def test_zoh_matches_continuous_below_quarter_rate(paper):
    # Below fs/4 the sampled plant is the continuous one behind the ZOH's half-sample delay,
    # up to the hold's droop and aliasing (which grow like (f/fs)^2).
    fs = 20e3
    f = np.geomspace(1e-3, fs / 4, 40)
    h = sos_frequency_response(discretize(paper.G(), fs).sos, f, fs)
    g = np.array([complex(paper.G()(2j * np.pi * x)) for x in f])
    err = np.abs(h / (g * np.exp(-1j * np.pi * f / fs)) - 1)
    assert np.all(err[f <= fs / 20] < 5e-3)
    assert np.all(err < 0.1)


def test_sampling_zeros_at_20khz(paper):
    zd, pd, kd = discrete_zpk(paper, 20e3)
    outside = np.sort(np.abs(zd[np.abs(zd) > 1]))
    np.testing.assert_allclose(outside, [2.19, 21.9], rtol=2e-3)
    np.testing.assert_allclose(
        np.sort(pd.real[np.abs(pd.imag) == 0])[-5:],
        np.sort(np.exp(-np.array(paper.creep_poles) / 20e3)),
    )
    assert abs(zpk_eval(zd, pd, kd, 1.0) - paper.creep_dc_gain) < 1e-9


def test_creep_keeps_first_order_sections(paper):
    sos = discretize(paper, 20e3).sos
    first = sos[(sos[:, 5] == 0) & (sos[:, 2] == 0)]
    slow = -first[:, 4]
    np.testing.assert_allclose(
        np.sort(slow)[-5:], np.sort(np.exp(-np.array(paper.creep_poles) / 20e3)), rtol=1e-15
    )


def test_tustin_is_the_bilinear_map():
    s = control.tf("s")
    K = 2e3 * (s + 300) * (s**2 + 200 * s + 4e6) / ((s + 30) * (s + 5e3) * (s**2 + 1e3 * s + 9e6))
    fs = 20e3
    f = np.array([1.0, 50.0, 600.0, 2e3, 5e3])
    h = sos_frequency_response(discretize(K, fs, "tustin").sos, f, fs)
    warped = 2 * fs * np.tan(np.pi * f / fs)
    np.testing.assert_allclose(h, [complex(K(1j * w)) for w in warped], rtol=1e-10)
    # below fs/4 the warping is mild: a few % at most, exact at the prewarp frequency
    g = np.array([complex(K(2j * np.pi * x)) for x in f])
    assert np.all(np.abs(h[f < fs / 4] / g[f < fs / 4] - 1) < 0.05)
    hp = sos_frequency_response(discretize(K, fs, "tustin", prewarp_hz=600.0).sos, [600.0], fs)
    assert abs(hp[0] / complex(K(2j * np.pi * 600)) - 1) < 1e-10


def test_statespace_input_and_static_gain():
    sys = control.ss([[-10.0, 1.0], [0.0, -200.0]], [[0.0], [1.0]], [[300.0, 2.0]], [[0.5]])
    fs = 10e3
    f = np.array([0.1, 10.0, 500.0])
    A, B, C, D = (np.asarray(m) for m in (sys.A, sys.B, sys.C, sys.D))
    Ad, Bd, _, _, _ = scipy.signal.cont2discrete((A, B, C, D), 1 / fs, "zoh")
    ref = [
        (C @ np.linalg.solve(np.exp(2j * np.pi * x / fs) * np.eye(2) - Ad, Bd) + D)[0, 0] for x in f
    ]
    np.testing.assert_allclose(
        sos_frequency_response(discretize(sys, fs).sos, f, fs), ref, rtol=1e-10
    )
    static = discretize(control.tf([3.0], [1.0]), fs)
    np.testing.assert_allclose(static.apply(np.ones(4)), 3 * np.ones(4))


@st.composite
def stable_systems(draw):
    """Random stable proper systems with real and complex poles from 1 to 3000 rad/s."""
    n_real = draw(st.integers(0, 3))
    n_cplx = draw(st.integers(0 if n_real else 1, 2))
    mag = st.floats(1.0, 3000.0)
    poles = [-draw(mag) for _ in range(n_real)]
    for _ in range(n_cplx):
        w, zeta = draw(mag), draw(st.floats(0.05, 0.95))
        poles += [complex(-zeta * w, w * math.sqrt(1 - zeta**2))]
        poles += [poles[-1].conjugate()]
    n = len(poles)
    m = draw(st.integers(0, n))
    zeros = [draw(st.floats(-3000.0, 3000.0)) for _ in range(m)]
    # gain so that |G| is of order one at low frequency, whatever the pole magnitudes
    k = draw(st.floats(0.1, 10.0)) * np.prod(np.abs(poles)) / np.prod(np.maximum(np.abs(zeros), 1))
    return np.array(zeros, complex), np.array(poles, complex), float(k)


@settings(max_examples=40, deadline=None)
@given(stable_systems(), st.sampled_from([10e3, 20e3, 100e3]))
def test_zoh_sos_equals_exact_zoh(sys_zpk, fs):
    z, p, k = sys_zpk
    G = control.zpk(z, p, k)
    f = np.array([0.5, 20.0, 300.0, fs / 8, fs / 3])
    try:
        sos = zpk_to_sos(*discrete_zpk(G, fs))
    except ValueError as e:
        # allowed only for dynamics far below the rate with a high relative degree
        assert "ZOH zeros" in str(e)
        assert np.min(np.abs(p)) / fs < 1e-3 and len(p) - len(z) >= 3
        return
    # independent ZOH: scipy on python-control's own realisation of the transfer function
    ref_ss = control.ss(G)
    Ad, Bd, Cd, Dd, _ = scipy.signal.cont2discrete(
        (ref_ss.A, ref_ss.B, ref_ss.C, ref_ss.D), 1 / fs, "zoh"
    )
    ref = np.array(
        [
            (Cd @ np.linalg.solve(np.exp(2j * np.pi * x / fs) * np.eye(len(Ad)) - Ad, Bd) + Dd)[
                0, 0
            ]
            for x in f
        ]
    )
    got = sos_frequency_response(sos, f, fs)
    assert np.max(np.abs(got - ref)) <= 1e-5 * np.max(np.abs(ref))
    # the cascade realisation is the same system
    A, B, C, D = cascade_realization(z, p, k)
    h = [(C @ np.linalg.solve(2j * np.pi * x * np.eye(len(A)) - A, B) + D)[0, 0] for x in f]
    g = [zpk_eval(z, p, k, 2j * np.pi * x) for x in f]
    np.testing.assert_allclose(h, g, rtol=1e-8, atol=1e-12 * np.max(np.abs(g)))


def test_zoh_and_delta_forms_agree(paper):
    A, B, C, D = paper.realization()
    T = 1 / 20e3
    Ad, Bd, _, _ = zoh(A, B, C, D, T)
    Ae, Be, _, _ = zoh_delta(A, B, C, D, T)
    np.testing.assert_allclose(Ad, np.eye(len(A)) + T * Ae, rtol=0, atol=1e-15)
    np.testing.assert_allclose(Bd, T * Be, rtol=1e-12)
    # the delta form keeps the creep poles to full precision
    creep = np.sort(np.linalg.eigvals(Ae).real)[-5:]
    exact = np.sort(np.expm1(-np.array(paper.creep_poles) * T) / T)
    np.testing.assert_allclose(creep, exact, rtol=1e-9)


def test_bad_input():
    s = control.tf("s")
    G = 100 / (s + 100)
    with pytest.raises(ValueError, match="fs"):
        discretize(G, 0.0)
    with pytest.raises(ValueError, match="fs"):
        discretize(G, math.nan)
    with pytest.raises(ValueError, match="fs"):
        discretize(G, -20e3)
    with pytest.raises(ValueError, match="improper"):
        discretize((s + 1) ** 2 / (s + 100), 20e3)
    with pytest.raises(ValueError, match="unstable"):
        discretize(1 / (s - 3), 20e3)
    with pytest.raises(ValueError, match="non-finite"):
        discretize(control.tf([1.0], [1.0, math.nan]), 20e3)
    with pytest.raises(ValueError, match="method"):
        discretize(G, 20e3, method="euler")
    with pytest.raises(ValueError, match="prewarp"):
        discretize(G, 20e3, method="tustin", prewarp_hz=15e3)
    with pytest.raises(ValueError, match="SISO"):
        discretize(control.rss(2, 2, 2), 20e3)
    with pytest.raises(ValueError, match="continuous"):
        discretize(control.tf([1.0], [1.0, 0.5], 1e-3), 20e3)
    with pytest.raises(ValueError, match="TransferFunction"):
        discretize([1.0, 2.0], 20e3)
    with pytest.raises(ValueError, match="improper"):
        cascade_realization([-1.0, -2.0], [-3.0], 1.0)


def test_public_names():
    assert pms.discretize is discretize
    assert pms.lti.discretize is discretize


@pytest.mark.parametrize("delay_samples", [1.0, 2.0, 0.3, 0.5, 0.7, 1.79, 0.999])
def test_zoh_zpk_with_delay_equals_the_exact_delayed_zoh(paper, delay_samples):
    """discrete_zpk(..., delay=) is the exact ZOH of G·e^{−s·delay} (zoh_with_delay, the state
    space the Rust plant steps) to ≤ 1e-9 relative from 1 Hz to 0.45 fs (achieved ≤ 1e-10);
    m (+1) more poles at the origin, one more zero for a fractional delay."""
    from pms.lti.discretize import discrete_zpk
    from pms.lti.realization import cascade_realization
    from pms.lti.zoh import zoh_with_delay
    from pms.lti.zpk import siso_zpk, zpk_eval

    fs = 20e3
    G = dataclasses.replace(paper, extra_modes=((2 * math.pi * 2300.0, 0.02),)).G()
    z, p, k = siso_zpk(G)
    A, B, C, D = cascade_realization(z, p, k)
    zd, pd, kd = discrete_zpk(G, fs, delay=delay_samples / fs)
    Ad, Bd, Cd, Dd = zoh_with_delay(A, B, C, D, 1 / fs, delay_samples / fs)
    x = np.exp(2j * np.pi * np.geomspace(1.0, 0.45 * fs, 60) / fs)
    ss = np.array([(Cd @ np.linalg.solve(v * np.eye(len(Ad)) - Ad, Bd) + Dd)[0, 0] for v in x])
    got = np.array([kd * zpk_eval(zd, pd, v) for v in x])
    assert np.max(np.abs(got / ss - 1)) < 1e-9
    whole = math.floor(delay_samples + 1e-9)
    fractional = delay_samples - whole > 1e-9
    z0, p0, _ = discrete_zpk(G, fs)
    assert np.count_nonzero(pd == 0) == whole + fractional
    assert len(pd) == len(p0) + whole + fractional
    assert len(zd) in (len(z0) + fractional, len(z0))  # θ → 1: the extra zero leaves (0.999)
