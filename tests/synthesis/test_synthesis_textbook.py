"""D-K on the two published cases, checked by SLICOT AB13MD on grids 6× denser than the design
grids; the per-iteration history, the stall rule, reduction, and bad input.

Achieved here (2 shared cores, default D-K settings unless stated): distillation µ = 0.9750 in
8 iterations (the 8th only analyses the K the stall rule left pending), ≈ 6 s on an idle
machine (book: 0.974; target ≤ 0.98 in ≤ 10 s); aircraft: D-K with γ_rel = 1.0001 stops at
its fixed point 0.9755 (µ flat over the grid), the final joint K–D polish (``polish=True``)
takes it to 0.9711 (dkpy's documentation: 0.9824; target ≤ 0.975).
"""

import time
from itertools import pairwise

import control
import numpy as np
import pytest
from pms.synthesis import closed_loop_mu, dk_iteration, freqresp, hinf, lft_lower
from pms.synthesis.dk import ScaleFit, _scale_plant, stall_stop
from pms.synthesis.mu import mu_upper_bound
from pms.synthesis.reduce import reduce
from pms.synthesis.textbook import (
    AIRCRAFT_BLOCKS,
    DISTILLATION_BLOCKS,
    aircraft_omega,
    aircraft_plant,
    distillation_book_scale,
    distillation_omega,
    distillation_plant,
)
from slycot import ab13md

DIST_MU = 0.9750  # achieved by the D-K below; the assertions allow the stated margins
AIR_MU = 0.9711  # after the polish; D-K alone: 0.9755
STEPS = {"fit", "fit (order cap)", "fit (same order)", "fit x2", "fit x4", "gradient", "final"}


def ab13md_mu(P, K, blocks, omega, nmeas, ncon):
    """µ upper bound of F_l(P, K) by SLICOT AB13MD at each frequency. AB13MD takes square
    blocks only: a rows × cols block is padded to max × max with zero rows / columns of M,
    which changes neither µ nor its D-scaling bound."""
    M = freqresp(lft_lower(P, K, nmeas, ncon), omega)
    rows, cols = [], []
    r0 = c0 = 0
    sizes = []
    for r, c in blocks:
        n = max(r, c)
        rows += list(range(r0, r0 + c)) + [-1] * (n - c)  # M's rows are the z (cols) side
        cols += list(range(c0, c0 + r)) + [-1] * (n - r)
        r0, c0 = r0 + c, c0 + r
        sizes.append(n)
    n = sum(sizes)
    out = np.empty(len(omega))
    for k, Mk in enumerate(M):
        Z = np.zeros((n, n), complex)
        for i, ri in enumerate(rows):
            for j, cj in enumerate(cols):
                if ri >= 0 and cj >= 0:
                    Z[i, j] = Mk[ri, cj]
        out[k] = ab13md(Z, np.array(sizes), np.full(len(sizes), 2))[0]
    return out


def dense(omega, factor=6):
    """A log grid over the same range with ``factor`` times the points (independent of the
    design grid except at its ends)."""
    return np.logspace(np.log10(omega[0]), np.log10(omega[-1]), factor * len(omega))


@pytest.fixture(scope="module")
def distillation():
    P = distillation_plant()
    cpu = time.process_time()
    res = dk_iteration(
        P, nmeas=2, ncon=2, blocks=DISTILLATION_BLOCKS, omega=distillation_omega(), progress=False
    )
    res.cpu_seconds = time.process_time() - cpu
    return P, res


@pytest.fixture(scope="module")
def aircraft():
    P = aircraft_plant()
    res = dk_iteration(
        P,
        nmeas=5,
        ncon=2,
        blocks=AIRCRAFT_BLOCKS,
        omega=aircraft_omega(),
        gamma_rel=1.0001,
        gamma_tol=5e-5,
        stall_tol=5e-5,
        max_iter=15,
        progress=False,
        polish=True,
    )
    return P, res


def test_distillation_plant_is_the_book_case():
    """The minimal plant equals the suite's original construction (8 states, same transfer),
    and the book's own third-order D-scales (Lundström's K_opt) give the book's µ = 0.974:
    the plant and the weights are those of S&P §8.12.4."""
    from test_synthesis_dk import distillation_rp_plant

    P = distillation_plant()
    assert P.nstates == 6
    w = np.logspace(-3, 3, 40)
    ref = freqresp(distillation_rp_plant(), w)
    assert np.max(np.abs(freqresp(P, w) - ref)) < 1e-12 * np.max(np.abs(ref))
    num, den = distillation_book_scale()
    d = ScaleFit(num, den, 0.0)
    r = hinf(
        _scale_plant(P, [d, d, ScaleFit.constant()], DISTILLATION_BLOCKS, 2, 2),
        2,
        2,
        gamma_rel=1.0001,
        rtol=1e-4,
    )
    mu = ab13md_mu(P, r.K, DISTILLATION_BLOCKS, dense(distillation_omega()), 2, 2)
    assert r.gamma_opt == pytest.approx(0.974, abs=1e-3)
    assert mu.max() == pytest.approx(0.974, abs=1e-3)


def test_distillation_dk_reaches_the_book(distillation):
    """µ ≤ 0.98 (book 0.974, achieved 0.9750) within 8 iterations; AB13MD on 366 points agrees
    with the design-grid µ; the first step is the book's Table 8.2 row 1 (γ ≈ µ ≈ 1.18)."""
    P, res = distillation
    h = res.history
    assert h[0]["gamma"] == pytest.approx(1.18, abs=0.01)
    assert h[0]["mu_peak"] == pytest.approx(1.18, abs=0.01)
    assert res.mu_peak <= min(0.98, DIST_MU + 0.003)
    assert res.iterations <= 8
    # the 10-s target (≈ 6 s wall here when the machine is idle) is measured by
    # benches/bench_dk.py, not asserted: these machines are shared
    mu_dense = ab13md_mu(P, res.K, DISTILLATION_BLOCKS, dense(distillation_omega()), 2, 2)
    assert mu_dense.max() <= 0.98
    assert mu_dense.max() == pytest.approx(res.mu_peak, rel=2e-3)
    ours, _ = mu_upper_bound(
        freqresp(lft_lower(P, res.K, 2, 2), dense(distillation_omega())), DISTILLATION_BLOCKS
    )
    assert np.max(np.abs(ours / mu_dense - 1)) < 1e-5
    assert np.all(np.real(lft_lower(P, res.K, 2, 2).poles()) < 0)
    assert res.converged


def test_distillation_reduction_keeps_mu_below_one(distillation):
    """Balanced truncation of the 22-state K to 10 states keeps µ < 1 (0.979, AB13MD) on an
    independent grid (400 points, wider than the design grid); at 8 states it does not (1.04).
    The fixed-order polish is SISO-only (the piezo loop), so it does not apply to this 2 × 2
    case."""
    P, res = distillation
    wi = np.logspace(-3.1, 3.1, 400)
    Kr = reduce(res.K, 10)
    assert Kr.nstates <= 10
    assert ab13md_mu(P, Kr, DISTILLATION_BLOCKS, wi, 2, 2).max() < 0.985
    mu8, _ = closed_loop_mu(P, reduce(res.K, 8), DISTILLATION_BLOCKS, wi)
    assert mu8.max() > 1.0


def test_dk_history_reports_every_step(distillation):
    res = distillation[1]
    h = res.history
    keys = {
        "iteration",
        "gamma",
        "gamma_opt",
        "mu_peak",
        "order",
        "bound_before",
        "bound_after",
        "fit_fallback",
        "d_orders",
        "step",
        "next_gamma",
        "best_mu",
        "seconds",
        "elapsed",
    }
    assert all(set(e) >= keys for e in h)
    assert [e["iteration"] for e in h] == list(range(1, len(h) + 1))
    best = [e["best_mu"] for e in h]
    assert all(b1 <= b0 for b0, b1 in pairwise(best))  # monotone best-so-far
    assert best[-1] == res.mu_peak == min(e["mu_peak"] for e in h)
    assert all(e["step"] in STEPS for e in h)
    # each K step's γ is what the previous iteration's chosen scaling promised, and µ ≤ γ
    for prev, cur in pairwise(h):
        assert cur["gamma"] == pytest.approx(prev["next_gamma"])
    assert all(e["mu_peak"] <= e["gamma"] * (1 + 1e-6) for e in h)
    # once the scales have settled, the rational fit's bound is within 1 % of the pointwise µ
    # it was fitted to (what the fit loses against the optimal scales)
    last = [e for e in h if e["step"] != "final"][-1]
    assert last["bound_after"] < last["mu_peak"] * 1.01
    assert all(0 <= e["d_orders"][0] <= 4 for e in h)
    assert all(np.diff([e["elapsed"] for e in h]) > 0)
    assert res.stop_reason.startswith("stall")


def test_aircraft_dk_beats_the_published_result(aircraft):
    """Mackenroth §14.1 (dkpy's documentation: µ = 0.9824 with 4th-order scales; target
    ≤ 0.975): D-K reaches its fixed point 0.9755, the polish 0.9711, confirmed by AB13MD on
    600 points (the 7 × 8 block padded to 8 × 8). Margin 0.002 (run-to-run spread of the
    SLSQP polish seen: 0.9711–0.9720)."""
    P, res = aircraft
    assert P.nstates == 20 and (P.ninputs, P.noutputs) == (11, 15)
    dk = [e for e in res.history if not e["step"].startswith("polish")]
    assert len(dk) == res.iterations
    assert min(e["mu_peak"] for e in dk) == pytest.approx(0.9755, abs=5e-4)
    last = res.history[-1]
    assert last["step"] == "polish" and last["mu_peak"] == res.mu_peak
    assert res.K.nstates == dk[-1]["order"]  # the polish keeps the order
    assert res.mu_peak <= AIR_MU + 0.002 < 0.975
    mu_dense = ab13md_mu(P, res.K, AIRCRAFT_BLOCKS, dense(aircraft_omega()), 5, 2)
    assert mu_dense.max() <= AIR_MU + 0.002
    assert mu_dense.max() == pytest.approx(res.mu_peak, rel=1e-3)
    assert np.all(np.real(lft_lower(P, res.K, 5, 2).poles()) < 0)
    best = [e["best_mu"] for e in res.history]
    assert all(b1 <= b0 for b0, b1 in pairwise(best))


def test_stall_rule_waits_for_patience():
    # falling by more than stall_tol each iteration: never stops
    assert not stall_stop([1.2, 1.1, 1.0, 0.99, 0.98], stall_tol=1e-3, patience=2)
    # one slow iteration is not a stall with patience 2 ...
    assert not stall_stop([1.0, 0.99, 0.9899], stall_tol=1e-3, patience=2)
    # ... two in a row are
    assert stall_stop([1.0, 0.99, 0.9899, 0.9898], stall_tol=1e-3, patience=2)
    # a fast iteration resets the count
    assert not stall_stop([1.0, 0.9999, 0.98, 0.9799], stall_tol=1e-3, patience=2)
    assert stall_stop([1.0, 0.9999], stall_tol=1e-3, patience=1)
    assert not stall_stop([1.0], stall_tol=1e-3, patience=1)
    # an unstable first iterate (inf) is not a stall
    assert not stall_stop([np.inf, np.inf, 1.0], stall_tol=1e-3, patience=2)


def test_dk_continues_while_mu_falls_and_stops_after_patience(distillation):
    """On the distillation case µ falls by more than stall_tol for several iterations (the old
    rule stopped at 1.031): D-K goes on, then stops after exactly ``patience`` slow ones."""
    P, res = distillation
    h = [e for e in res.history if e["step"] != "final"]  # the pending K's analysis after it
    best = [e["best_mu"] for e in h]
    nxt = [min(b, e["next_gamma"]) for b, e in zip(best, h)]
    gains = [(a - b) / a for a, b in pairwise(nxt)]
    assert gains[0] > 1e-3 and gains[1] > 1e-3  # the early iterations gain a lot
    assert all(g < 1e-3 for g in gains[-2:])  # the last two did not
    assert not any(all(g < 1e-3 for g in gains[i : i + 2]) for i in range(len(gains) - 2))
    r1 = dk_iteration(
        P,
        nmeas=2,
        ncon=2,
        blocks=DISTILLATION_BLOCKS,
        omega=distillation_omega(),
        patience=1,
        stall_tol=0.5,
        progress=False,
    )
    # the second iteration's gain is < 50 %: stop at once, after analysing the pending K
    assert r1.iterations == 3 and r1.history[-1]["step"] == "final"


def test_dk_time_limit_and_plain_mode():
    P = distillation_plant()
    r = dk_iteration(
        P,
        nmeas=2,
        ncon=2,
        blocks=DISTILLATION_BLOCKS,
        omega=distillation_omega(),
        max_seconds=1e-3,
        progress=False,
    )
    assert r.iterations == 1 and r.stop_reason.startswith("time limit")
    r = dk_iteration(
        P,
        nmeas=2,
        ncon=2,
        blocks=DISTILLATION_BLOCKS,
        omega=distillation_omega(),
        search=False,
        max_iter=3,
        progress=False,
    )
    assert all(e["step"] in {"fit", "fit (order cap)"} for e in r.history)
    assert r.history[1]["mu_peak"] == pytest.approx(1.036, abs=0.005)


def test_dk_new_arguments_bad_input():
    P = distillation_plant()
    kw = {"nmeas": 2, "ncon": 2, "blocks": DISTILLATION_BLOCKS, "omega": distillation_omega()}
    kw["progress"] = False
    with pytest.raises(ValueError, match="patience"):
        dk_iteration(P, patience=0, **kw)
    with pytest.raises(ValueError, match="stall_tol"):
        dk_iteration(P, stall_tol=-1.0, **kw)
    with pytest.raises(ValueError, match="gamma_tol"):
        dk_iteration(P, gamma_tol=0.0, **kw)
    with pytest.raises(ValueError, match="max_seconds"):
        dk_iteration(P, max_seconds=0.0, **kw)
    with pytest.raises(ValueError, match="d0"):
        mu_upper_bound(np.ones((3, 4, 4)), DISTILLATION_BLOCKS, d0=np.ones((3, 2)))
    with pytest.raises(ValueError, match="d0"):
        mu_upper_bound(np.ones((3, 4, 4)), DISTILLATION_BLOCKS, d0=-np.ones((3, 3)))


def test_hinf_gamma_hint_gives_the_same_optimum():
    P = distillation_plant()
    r0 = hinf(P, 2, 2, rtol=1e-4)
    for hint in (0.5 * r0.gamma_opt, r0.gamma_opt, 3.0 * r0.gamma_opt):
        r = hinf(P, 2, 2, rtol=1e-4, gamma_hint=hint)
        assert r.gamma_opt == pytest.approx(r0.gamma_opt, rel=2e-4)
    # a hint below the D11 floor is ignored
    assert hinf(P, 2, 2, gamma_hint=1e-9).gamma_opt == pytest.approx(r0.gamma_opt, rel=2e-3)
    assert control.isctime(r0.K)
