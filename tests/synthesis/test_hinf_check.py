"""What SB10AD returns is checked (‖F_l(P, K)‖∞ ≤ γ), and a sub-sample delay's Padé stays out of
the synthesis plant (issue 13: the identified paper bench's 600 Hz design with W_m).

The case: the paper model with the delay identification reports on the paper bench (0.19 µs,
0.004 samples) and the identification's own W_m there. The Padé of that delay has poles at
1.8e7 rad/s; with the integral weight's pole at −1e-4 rad/s the generalised plant's eigenvalues
span 11 decades, and SB10AD then returned a "γ = 1.46" controller with a pole at +0.017 rad/s
whose closed loop had ‖·‖∞ = 173 below 0.01 Hz (µ 3.07 after reduction, refused by
design_composite).
"""

from __future__ import annotations

import dataclasses

import control
import numpy as np
import pms
import pytest
from pms.synthesis import (
    design_feedback,
    freqresp,
    hysteresis_gain,
    model_error_bound,
    paper_w1,
    paper_w1_rolloff,
    paper_w2,
    piezo_plant,
    reference_weight,
)
from pms.synthesis.hinf import hinf, lft_lower
from pms.synthesis.model_error import design_G, design_model_error, fast_pade
from pms.synthesis.reduce import reduce_weighted
from pms.synthesis.slicot import hinf_norm

#: the identification's W_m on the paper bench (pms.identify.identify of default_bench(), seed 0)
W_M_PAPER_BENCH = control.tf([7.421e-07, 0.0006136, 0.1268], [3.419e-09, 0.01413, 1.0])


@pytest.fixture(scope="module")
def bench_like():
    return dataclasses.replace(pms.PMSModel.paper(), delay=1.9e-7)


def _cover_plant(model, G):
    hg = hysteresis_gain(model.hysteresis, model.u_min, model.u_max, min_excursion=0.25)
    fc = np.logspace(-2, 5, 400)
    wm = np.abs(freqresp(control.ss(W_M_PAPER_BENCH), 2 * np.pi * fc)[:, 0, 0])
    W_c = model_error_bound(fc, hg.w_u + (1 + hg.w_u) * wm, order=3, margin=1.0)
    w1 = control.tf(paper_w1()) + reference_weight(600.0, 25.0, 0.002)
    return piezo_plant(G, hg.k_h, W_c, w1, paper_w2(), 0.1, 1e-4)


def _norm(P, K):
    cl = lft_lower(P, K, 1, 1)
    assert np.max(np.linalg.eigvals(np.asarray(cl.A)).real) < 0
    return hinf_norm(cl.A, cl.B, cl.C, cl.D)


def test_hinf_controller_meets_its_gamma_on_an_ill_conditioned_plant(bench_like):
    """With the Padé of the 0.19 µs delay in P: whatever γ comes back, the closed loop meets it
    (before the check: γ 1.46 reported, ‖F_l(P, K)‖∞ 173)."""
    P = _cover_plant(bench_like, design_G(bench_like))
    r = hinf(P, 1, 1, gamma_rel=1.002)
    assert _norm(P, r.K) <= r.gamma * (1 + 1e-3)


def test_without_the_fast_pade_the_gamma_is_the_designs(bench_like):
    """Without that Padé SB10AD is reliable: γ 2.03 (the stand-in designs' range), and met."""
    assert fast_pade(bench_like)
    G = control.ss(bench_like.G_ev() * bench_like.G_m())
    P = _cover_plant(bench_like, G)
    r = hinf(P, 1, 1, gamma_rel=1.002)
    assert 1.5 < r.gamma < 2.2
    assert _norm(P, r.K) <= r.gamma * (1 + 1e-3)


def test_fast_pade_only_for_sub_sample_delays():
    m = pms.PMSModel.paper()
    assert not fast_pade(m)  # no delay
    assert not fast_pade(dataclasses.replace(m, delay=5e-5))  # one sample at 20 kHz
    assert not fast_pade(dataclasses.replace(m, delay=1e-4))
    assert fast_pade(dataclasses.replace(m, delay=1e-7))


def test_hinf_norm_matches_the_peak_of_a_known_system():
    # 1/(s² + 0.2 s + 1): peak 1/(2ζ√(1 − ζ²)) = 5.0252 at ζ = 0.1
    A = np.array([[0.0, 1.0], [-1.0, -0.2]])
    n = hinf_norm(A, np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]]), np.zeros((1, 1)))
    assert abs(n - 1 / (2 * 0.1 * np.sqrt(1 - 0.01))) < 1e-6


@pytest.mark.slow
def test_identified_bench_600hz_design_with_w_m_is_stable_and_proven(bench_like):
    """The failing case end to end, with the identification's W_m taken as what it is
    (relative to G·e^{−s·delay}: ``model_error_base="model"``) and the shipped 600 Hz settings
    of benches/bench_robust.py: K stable (was: a pole at +0.0171 rad/s, µ 3.07), robust
    performance proven on the independent grid (measured µ 0.838, γ 0.906; asserted < 0.88),
    |S(j2π·600)| ≤ 0.05 (measured 0.019), the sampled loop stable from 2 % to 150 %."""
    d = design_feedback(
        bench_like,
        model_error=W_M_PAPER_BENCH,
        model_error_base="model",
        w1=paper_w1_rolloff(100.0),
        reference_hz=600.0,
        reference_gain=20.0,
        reference_zeta=0.001,
        order=8,
        structure_polish=True,
        d_orders=(2,),
        max_iter=10,
        dk_options={"patience": 3},
        synthesis_creep=(True, False),
    )
    assert np.max(np.linalg.eigvals(np.asarray(d.K.A)).real) < 0
    assert d.robust_performance_proven and d.mu_check_peak < 0.88
    assert d.S_at_reference <= 0.05 and d.sampled_gain_range_stable


def test_design_model_error_covers_creep_delay_and_the_given_w_m():
    """The identification's W_m is relative to G·e^{−s·delay} (creep, exact delay); converted,
    it bounds |G e^{−s·delay} (1 + W_m Δ)/G_d − 1| for every |Δ| = 1 against G_d = design_G
    (no creep, Padé): checked on 12 phases of Δ at 400 frequencies, 0.001 Hz – 1 MHz. The
    creep's ≈ 20 % at 0.001 Hz is in it (the given W_m is 12.7 %), and at 20–600 Hz it stays
    within 10 % of the given W_m (measured ≤ 3 %)."""
    model = dataclasses.replace(pms.PMSModel.paper(), delay=5e-5)
    Wd = design_model_error(model, W_M_PAPER_BENCH)
    f = np.logspace(-3, 6, 400)
    w = 2 * np.pi * f
    g_d = freqresp(design_G(model), w)[:, 0, 0]
    g_t = freqresp(control.ss(model.G()), w)[:, 0, 0] * np.exp(-1j * w * model.delay)
    wm = freqresp(control.ss(W_M_PAPER_BENCH), w)[:, 0, 0]
    wd = np.abs(freqresp(control.ss(Wd), w)[:, 0, 0])
    for phi in np.linspace(0, 2 * np.pi, 12, endpoint=False):
        delta = np.abs(g_t * (1 + np.abs(wm) * np.exp(1j * phi)) / g_d - 1)
        assert np.all(delta <= wd * (1 + 1e-6))
    assert wd[0] > abs(wm[0]) + 0.05
    band = (f >= 20) & (f <= 600)
    assert np.all(wd[band] <= 1.1 * np.abs(wm[band]))
    with pytest.raises(ValueError, match="SISO"):
        design_model_error(model, control.ss(np.zeros((2, 2)), np.zeros((2, 1)), np.eye(2), 0))


def _rand_stable_siso(n, seed):
    rng = np.random.default_rng(seed)
    poles = -np.geomspace(10.0, 1e4, n) * (1 + 0.1 * rng.random(n))
    zeros = -np.geomspace(20.0, 2e4, n - 1)
    return control.ss(control.zpk(zeros, poles, 1e4))


def test_reduce_weighted_with_a_unit_weight_is_balanced_truncation():
    """V = 1: Enns' method is plain balanced truncation, with its error bound
    ‖K − K_r‖∞ ≤ 2 Σ of the truncated Hankel singular values (checked on a dense grid)."""
    from scipy.linalg import solve_continuous_lyapunov

    K = _rand_stable_siso(8, 0)
    Kr = reduce_weighted(K, 4, control.ss([], [], [], [[1.0]]))
    assert Kr.nstates == 4 and np.max(np.linalg.eigvals(np.asarray(Kr.A)).real) < 0
    A, B, C = (np.asarray(x) for x in (K.A, K.B, K.C))
    P = solve_continuous_lyapunov(A, -B @ B.T)
    Q = solve_continuous_lyapunov(A.T, -C.T @ C)
    hsv = np.sort(np.sqrt(np.abs(np.linalg.eigvals(P @ Q))))[::-1]
    w = np.logspace(-1, 6, 2000)
    err = np.abs(freqresp(K, w)[:, 0, 0] - freqresp(Kr, w)[:, 0, 0])
    assert err.max() <= 2 * hsv[4:].sum() * (1 + 1e-6)
    assert err.max() > 0.05 * hsv[4]  # it did truncate something


def test_reduce_weighted_keeps_slow_modes_and_rejects_bad_input():
    K = control.ss(control.tf([1.0, 50.0], [1.0, 1e-4]) * _rand_stable_siso(6, 1))
    Kr = reduce_weighted(K, 3, control.ss(control.tf([1.0], [1e-3, 1.0])), keep_dc=True)
    p = np.linalg.eigvals(np.asarray(Kr.A))
    assert Kr.nstates == 3 and np.min(np.abs(p + 1e-4)) < 1e-9
    with pytest.raises(ValueError, match="stable"):
        reduce_weighted(K, 3, control.ss(control.tf([1.0], [1.0, -1.0])))
    with pytest.raises(ValueError, match="order"):
        reduce_weighted(K, -1, control.ss([], [], [], [[1.0]]))


def test_robust_design_options_are_the_shipped_settings():
    from pms.synthesis import ROBUST_DESIGNS, robust_design_options

    o = robust_design_options(600)
    assert o["reference_hz"] == 600.0 and o["order"] == 8 and o["structure_polish"]
    assert robust_design_options(20)["order"] == 5
    assert o["reference_gain"] == 20.0 and o["d_orders"] == (2,)
    w1 = np.abs(freqresp(control.ss(o["w1"]), 2 * np.pi * np.array([20.0, 1000.0]))[:, 0, 0])
    assert w1[0] > 8.0 and w1[1] < 0.02  # the paper's 350π/s at 20 Hz, rolled off above 100 Hz
    o["dk_options"]["patience"] = 99  # a copy: the table is not changed
    assert ROBUST_DESIGNS[600.0]["dk_options"]["patience"] == 3
    assert "reference_hz" not in robust_design_options(None)
    # the reference-aware designs fall back on the paper-weights design with a resonator
    # (without the retry: a base design takes none), and every design retries with rank_one
    for f in (20, 600):
        assert robust_design_options(f)["reference_addon"] == {
            k: v for k, v in ROBUST_DESIGNS[None].items() if k != "retry"
        }
    for f in (None, 600):
        assert robust_design_options(f)["retry"][-1] == {"method": "rank_one"}
    assert robust_design_options(20)["retry"][-2:] == [
        {"method": "rank_one"},
        {"method": "rank_one", "order": 8},
    ]
    o["retry"][-1]["method"] = "dk"  # a copy
    assert ROBUST_DESIGNS[600.0]["retry"][-1] == {"method": "rank_one"}
    assert "reference_addon" not in robust_design_options(None)
    with pytest.raises(ValueError, match="no robust design"):
        robust_design_options(100.0)
