"""Fixed-order µ polish: it lowers µ (checked independently), keeps order and stability,
respects an acceptance test, and rejects what it cannot handle."""

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pms.synthesis import PIEZO_BLOCKS, closed_loop_mu, freqresp, hinf, piezo_plant
from pms.synthesis.polish import _sigma_max, _SSProblem, polish_controller, polish_statespace
from pms.synthesis.textbook import AIRCRAFT_BLOCKS, aircraft_omega, aircraft_plant
from pms.synthesis.weights import paper_w1, paper_w2

W = np.logspace(-1, 6, 600)


@pytest.fixture(scope="module")
def problem():
    """A lightly damped second-order stage in the piezo loop's weights; the central H∞
    controller (4 states, tuned for the lumped problem) has robust-performance µ ≈ 1.45."""
    G = control.tf([2e6], [1, 2 * 0.05 * 3000, 3000**2])
    P = piezo_plant(G, 0.5, 0.3, paper_w1(), paper_w2(), 0.1, 1e-4)
    return P, hinf(P, 1, 1).K


def test_polish_lowers_mu_keeps_order_and_stability(problem):
    P, K = problem
    mu0 = closed_loop_mu(P, K, PIEZO_BLOCKS, W)[0].max()
    Kp, mu = polish_controller(P, K, PIEZO_BLOCKS, W, rounds=2, max_nfev=300)
    assert Kp.nstates == K.nstates
    # closed_loop_mu raises on an unstable loop, so this also checks stability
    mu_check = closed_loop_mu(P, Kp, PIEZO_BLOCKS, W)[0]
    np.testing.assert_allclose(mu, mu_check, rtol=1e-6)
    assert mu.max() < 0.8 * mu0 and mu.max() < 1.0


def test_rejected_candidates_leave_the_start(problem):
    P, K = problem
    Kp, mu = polish_controller(
        P, K, PIEZO_BLOCKS, W, rounds=1, max_nfev=50, extra_stable=lambda _: False
    )
    np.testing.assert_allclose(freqresp(Kp, W), freqresp(K, W), rtol=1e-8)
    np.testing.assert_allclose(mu, closed_loop_mu(P, K, PIEZO_BLOCKS, W)[0], rtol=1e-8)


def test_polish_bad_input(problem):
    P, K = problem
    with pytest.raises(ValueError, match="SISO"):
        polish_controller(P, control.append(control.ss(K), control.ss(K)), PIEZO_BLOCKS, W)
    with pytest.raises(ValueError, match="right-half-plane"):
        polish_controller(P, control.ss(control.tf([1, -10], [1, 1e-4])), PIEZO_BLOCKS, W)
    with pytest.raises(ValueError, match="slow"):
        polish_controller(P, control.ss(control.tf([1, 10], [1, 100])), PIEZO_BLOCKS, W)
    with pytest.raises(ValueError, match="stabilise"):
        polish_controller(P, -K, PIEZO_BLOCKS, W)
    with pytest.raises(ValueError, match="omega"):
        polish_controller(P, K, PIEZO_BLOCKS, [])


@settings(max_examples=25, deadline=None)
@given(p=st.integers(1, 4), q=st.integers(1, 4), seed=st.integers(0, 2**32 - 1))
def test_sigma_max_matches_the_svd(p, q, seed):
    rng = np.random.default_rng(seed)
    M = rng.normal(size=(20, p, q)) + 1j * rng.normal(size=(20, p, q))
    M[0] = 0.0  # the zero matrix (p = 0 in the cubic's scaling)
    M[1] = np.outer(np.ones(p), np.ones(q))  # rank one, repeated eigenvalues of the Gram
    np.testing.assert_allclose(
        _sigma_max(M), np.linalg.norm(M, ord=2, axis=(1, 2)), rtol=1e-9, atol=1e-12
    )


@pytest.fixture(scope="module")
def aircraft_hinf():
    """The aircraft case's H∞ controller (20 states, µ ≈ 1.543 on 60 points)."""
    P = aircraft_plant()
    return P, hinf(P, 5, 2).K


def test_statespace_polish_gradient_is_exact(aircraft_hinf):
    """The analytic gradient of log σ̄(D M D⁻¹) against a central difference, in every
    parameter group (poles, B, C, D and the per-frequency scales)."""
    P, K = aircraft_hinf
    w = aircraft_omega(40)
    pr = _SSProblem(P, K, AIRCRAFT_BLOCKS, w, 5, 2, tune_poles=True)
    rng = np.random.default_rng(1)
    th, x = pr.theta0, rng.normal(size=(w.size, 1)) * 0.3
    _, gth, gx = pr.eval(th, x)
    h = 1e-6
    for i in rng.choice(th.size, 12, replace=False):
        e = np.zeros_like(th)
        e[i] = h * max(abs(th[i]), 1.0)
        num = (pr.eval(th + e, x)[0] - pr.eval(th - e, x)[0]) / (2 * e[i])
        np.testing.assert_allclose(gth[:, i], num, rtol=1e-4, atol=1e-6)
    num = (pr.eval(th, x + h)[0] - pr.eval(th, x - h)[0]) / (2 * h)
    np.testing.assert_allclose(gx[:, 0], num, rtol=1e-4, atol=1e-6)


def test_statespace_polish_realisation_and_gain(aircraft_hinf):
    """The modal realisation is the same controller, and one round lowers µ (1.543 → 1.10
    here, checked by closed_loop_mu, which also checks stability), order kept."""
    P, K = aircraft_hinf
    w = aircraft_omega(60)
    pr = _SSProblem(P, K, AIRCRAFT_BLOCKS, w, 5, 2, tune_poles=True)
    np.testing.assert_allclose(freqresp(pr.ss(pr.theta0), w), freqresp(K, w), rtol=1e-7, atol=1e-9)
    mu0 = closed_loop_mu(P, K, AIRCRAFT_BLOCKS, w)[0].max()
    Kp, mu = polish_statespace(P, K, AIRCRAFT_BLOCKS, w, nmeas=5, ncon=2, rounds=1, maxiter=20)
    assert Kp.nstates == K.nstates
    np.testing.assert_allclose(mu, closed_loop_mu(P, Kp, AIRCRAFT_BLOCKS, w)[0], rtol=1e-6)
    assert mu0 == pytest.approx(1.543, abs=2e-3)
    assert mu.max() < 1.12  # achieved 1.0995


def test_statespace_polish_rejected_rounds_leave_the_start(aircraft_hinf):
    P, K = aircraft_hinf
    w = aircraft_omega(30)
    Kp, mu = polish_statespace(
        P, K, AIRCRAFT_BLOCKS, w, nmeas=5, ncon=2, maxiter=5, extra_stable=lambda _: False
    )
    np.testing.assert_allclose(freqresp(Kp, w), freqresp(K, w), rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(mu, closed_loop_mu(P, K, AIRCRAFT_BLOCKS, w)[0], rtol=1e-7)


def test_statespace_polish_bad_input(aircraft_hinf):
    P, K = aircraft_hinf
    w = aircraft_omega(20)
    kw = {"nmeas": 5, "ncon": 2}
    with pytest.raises(ValueError, match="inputs"):
        polish_statespace(P, K[:, :4], AIRCRAFT_BLOCKS, w, **kw)
    with pytest.raises(ValueError, match="stabilise"):
        polish_statespace(P, -K, AIRCRAFT_BLOCKS, w, **kw)
    with pytest.raises(ValueError, match="blocks"):
        polish_statespace(P, K, [(2, 2), (7, 7)], w, **kw)
    with pytest.raises(ValueError, match="rounds"):
        polish_statespace(P, K, AIRCRAFT_BLOCKS, w, rounds=0, **kw)
    with pytest.raises(ValueError, match="box"):
        polish_statespace(P, K, AIRCRAFT_BLOCKS, w, box=-1.0, **kw)
    with pytest.raises(ValueError, match="omega"):
        polish_statespace(P, K, AIRCRAFT_BLOCKS, [], **kw)


def test_statespace_polish_holds_poles_below_the_grid(problem):
    """On the SISO piezo problem (K's integrator-like pole at ≈ −1e-4 rad/s, below the grid's
    0.1 rad/s) the polish lowers µ and leaves that pole exactly where it was."""
    P, K = problem
    slow = lambda k: np.min(np.abs(np.linalg.eigvals(np.asarray(k.A))))
    assert slow(K) < W.min()
    mu0 = closed_loop_mu(P, K, PIEZO_BLOCKS, W)[0].max()
    Kp, mu = polish_statespace(P, K, PIEZO_BLOCKS, W, nmeas=1, ncon=1, rounds=1, maxiter=15)
    assert mu0 == pytest.approx(1.453, abs=2e-3)
    assert mu.max() < 1.2  # achieved 1.175
    assert slow(Kp) == pytest.approx(slow(K), rel=1e-9)
