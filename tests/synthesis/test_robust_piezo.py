"""Robust piezo synthesis with the model error W_m: the proof fields, their honesty, the targets.

The shipped structure with a model error is diag(Δ_u 1×1, Δ_m 1×1, Δ_P 3×2) on
``piezo_plant(..., w_m=W_m)``; the targets (issue 13) on the paper model with the stand-in W_m
(``standin_model_error`` → ``model_error_bound``) and the rolled-off paper w1
(``paper_w1_rolloff(100)``): µ < 1 on the independent dense grid, |S(j2π·20)| ≤ 0.12, the
sampled loop stable from 2 % to 150 % of k_h, ≤ 4 controller states.
"""

import control
import numpy as np
import pms
import pytest
from pms.errors import DesignInfeasible
from pms.synthesis import (
    PIEZO_BLOCKS,
    closed_loop_mu,
    design_feedback,
    freqresp,
    hysteresis_gain,
    model_error_bound,
    paper_w1,
    paper_w1_rolloff,
    paper_w2,
    piezo_blocks,
    piezo_plant,
    standin_model_error,
)
from pms.synthesis.hinf import as_statespace
from pms.synthesis.model_error import design_G


@pytest.fixture(scope="module")
def W_m(model):
    f, e = standin_model_error(model)
    return model_error_bound(f, e, order=3)


@pytest.fixture(scope="module")
def robust(model, W_m):
    return design_feedback(model, model_error=W_m, w1=paper_w1_rolloff(100.0))


def test_model_error_bound_bounds_the_envelope_stable_minimum_phase(model):
    f, e = standin_model_error(model)
    W = model_error_bound(f, e, order=3, margin=1.2)
    mag = np.abs(freqresp(as_statespace(W), 2 * np.pi * f)[:, 0, 0])
    assert np.all(mag >= 1.2 * e * (1 - 1e-9))
    assert np.all(np.roots(W.den[0][0]).real < 0) and np.all(np.roots(W.num[0][0]).real < 0)
    # a few per cent at low frequency, the mode / delay residuals above 1 kHz
    assert 0.03 < mag[0] < 0.3 and mag[-1] > 1.0
    with pytest.raises(ValueError):
        model_error_bound(f, -e)


def test_plant_with_a_negligible_model_error_is_the_two_block_plant(model):
    """W_m → 0 decouples Δ_m: the three-block µ equals the two-block one."""
    hg = hysteresis_gain(model.hysteresis, model.u_min, model.u_max, min_excursion=0.25)
    G = design_G(model)
    args = (G, hg.k_h, hg.w_u, paper_w1(), paper_w2(), 0.1, 1e-4)
    P2 = piezo_plant(*args)
    P3 = piezo_plant(*args, w_m=control.tf([1e-9], [1.0]))
    assert piezo_blocks(True) == [(1, 1), (1, 1), (3, 2)] and piezo_blocks() == PIEZO_BLOCKS
    K = control.ss(control.tf([30.0, 3e4], [1.0, 1e-4]) * control.tf([1.0], [1e-4, 1.0]))
    w = np.logspace(0, 4, 40)
    mu2 = closed_loop_mu(P2, K, PIEZO_BLOCKS, w, check_stability=False)[0]
    mu3 = closed_loop_mu(P3, K, piezo_blocks(True), w, check_stability=False)[0]
    np.testing.assert_allclose(mu3, mu2, rtol=1e-5)


def test_paper_weights_with_model_error_is_proven(robust, W_m):
    d = robust
    assert d.blocks == [(1, 1), (1, 1), (3, 2)]
    assert d.model_error is not None and d.P.ninputs == 6 and d.P.noutputs == 5
    # the check grid is independent: wider, denser, no shared points
    assert d.omega_check.size > d.omega.size > d.omega_design.size
    assert d.omega_check.min() < d.omega.min() and d.omega_check.max() >= d.omega.max()
    assert not np.intersect1d(d.omega_check, d.omega).size
    assert d.mu_check.shape == d.omega_check.shape
    assert d.mu_check_peak < 0.95  # achieved ≈ 0.90
    assert d.robust_performance_proven and d.robust_stability_proven
    assert d.sampled_gain_range_stable
    assert d.sampled["stable_range"][0] <= 0.02 and d.sampled["stable_range"][1] >= 1.5
    assert d.margins["S_20hz"] <= 0.12
    assert d.K.nstates <= 4
    # re-check from what the design carries
    mu = closed_loop_mu(d.P, d.K, d.blocks, d.omega_check[::7])[0]
    assert mu.max() <= d.mu_check_peak * (1 + 1e-6)
    s = d.summary()
    for key in (
        "mu_check",
        "robust_performance_proven",
        "robust_stability_proven",
        "sampled_gain_range_stable",
        "blocks",
        "controller_states",
        "proof_notes",
    ):
        assert key in s
    assert s["robust_performance_proven"] is True and s["proof_notes"] == ""


def test_sampled_check_sees_an_unstable_gain(model, robust):
    from pms.synthesis.feedback import _sampled_check

    out = _sampled_check(model, robust.K, robust.k_h, 20_000.0, (0.02, 100.0), None)
    assert not out["all_stable"] and out["stable_range"][1] < 100.0


def test_unproven_design_says_so_and_require_proof_raises(model, W_m):
    """The paper's w1 with W_m by one H∞ solve: µ > 1, and the flags say False."""
    d = design_feedback(model, model_error=W_m, method="mixsyn")
    assert d.mu_check_peak >= 1.0
    assert not d.robust_performance_proven
    assert "robust performance not proven" in d.summary()["proof_notes"]
    with pytest.raises(DesignInfeasible, match="µ ="):
        design_feedback(model, model_error=W_m, method="mixsyn", require_proof=True)


def test_without_model_error_the_old_structure_is_kept(model):
    d = design_feedback(model, method="mixsyn")
    assert d.blocks == PIEZO_BLOCKS and d.model_error is None
    assert np.isfinite(d.mu_check_peak)
    assert d.summary()["robust_performance_proven"] == (d.mu_check_peak < 1)


@pytest.mark.slow
def test_member_with_standin_model_error():
    """The nominal counterpart of the paper-like bench member with its stand-in W_m: proven
    (achieved µ 0.909, 4 states). The narrow-density members (sector w_u = 0.40 against 0.29)
    are not: see the issue-13 report; their flags must still be honest."""
    stage = pms.benches.named()["paper_like"].stage
    f, e = standin_model_error(stage)
    W = model_error_bound(f, e, order=3)
    d = design_feedback(stage, model_error=W, w1=paper_w1_rolloff(100.0))
    assert d.mu_check_peak < 0.95
    assert d.robust_performance_proven and d.sampled_gain_range_stable
    assert d.margins["S_20hz"] <= 0.12 and d.K.nstates <= 4


#: the shipped reference-aware settings (benches/bench_robust.py DESIGNS)
REF = {
    20.0: {"reference_gain": 25.0, "reference_zeta": 0.002, "order": 7, "structure_polish": True},
    600.0: {"reference_gain": 20.0, "reference_zeta": 0.001, "order": 8, "structure_polish": True},
}


@pytest.mark.slow
@pytest.mark.parametrize("f_ref, mu_max", [(20.0, 0.84), (600.0, 0.96)])
def test_reference_aware_with_model_error_is_proven(model, W_m, f_ref, mu_max):
    """≈ 2 min each under load. Achieved with the structure polish: 20 Hz µ 0.811 (7 states),
    600 Hz µ 0.940 (8 states). (Before every SB10AD controller was checked against its γ the
    D-K took another path: 0.8074 and 0.9127.)"""
    d = design_feedback(
        model,
        model_error=W_m,
        w1=paper_w1_rolloff(100.0),
        reference_hz=f_ref,
        d_orders=(2,),
        max_iter=10,
        dk_options={"patience": 3},
        **REF[f_ref],
    )
    assert d.mu_check_peak < mu_max
    assert d.robust_performance_proven and d.robust_stability_proven
    assert d.S_at_reference <= 0.05
    assert d.sampled_gain_range_stable
    assert d.K.nstates <= REF[f_ref]["order"]
    assert d.summary()["S_at_reference"] == pytest.approx(d.S_at_reference)


@pytest.mark.slow
def test_structure_polish_proves_the_paper_like_600hz_design():
    """The paper-like member's 600 Hz reference-aware design at 10 states: the cover-structure
    design has µ 1.046 on the polish's grid (not proven; 1.0024 before D-K rejected K steps
    worse than their bound, 1.0129 before the SB10AD check); the polish on the true
    three-block P takes it to 0.909 there and 0.930 on the independent grid (≈ 2 min under
    load; 0.878 / 0.890 on the earlier D-K path). Its log says what it gained on its own grid."""
    stage = pms.benches.named()["paper_like"].stage
    f, e = standin_model_error(stage)
    W = model_error_bound(f, e, order=3)
    d = design_feedback(
        stage,
        model_error=W,
        w1=paper_w1_rolloff(100.0),
        reference_hz=600.0,
        d_orders=(2,),
        max_iter=10,
        dk_options={"patience": 3},
        **{**REF[600.0], "order": 10},
    )
    sp = d.structure_polish_mu
    assert sp["before"] - sp["after"] > 0.1  # achieved 1.0462 → 0.9091
    assert sp["after"] < 0.93  # achieved 0.9091 on its grid
    assert d.mu_check_peak < 0.95  # achieved 0.9297 on the independent grid
    assert d.robust_performance_proven and d.robust_stability_proven
    assert d.S_at_reference <= 0.05 and d.sampled_gain_range_stable
    assert d.K.nstates == 10


def test_reference_addon_proves_the_base_design_with_a_resonator(model, W_m):
    """The 20 Hz reference-aware design by one H∞ solve is not proven; with ``reference_addon``
    the paper-weights D-K design (4 states, proven) plus a resonator at 20 Hz is, on the
    reference-aware design's own P (its w1 has the 25× term at 20 Hz) and grid. Measured: the
    H∞ design µ 1.636; the base µ 0.904; with the resonator at 3.33 / 1.67 / 0.83 / 0.42 /
    0.21 Hz µ 0.940 / 0.912 / 0.910 / 0.909 / 0.934, the 0.42 Hz one kept (|S(j2π·20)| 0.0025).
    Bounds: µ < 0.95 and |S| < 0.01, about 4 % and 4× above what is achieved."""
    kw = {"model_error": W_m, "w1": paper_w1_rolloff(100.0), "reference_hz": 20.0}
    plain = design_feedback(model, method="mixsyn", **kw)
    assert not plain.robust_performance_proven
    d = design_feedback(model, method="mixsyn", reference_addon={}, **kw)
    log = d.reference_addon
    assert log["reference_aware_mu"] == pytest.approx(plain.mu_check_peak, rel=1e-9)
    assert (
        "resonator at 20 Hz" in log["outcome"]
        and "with a resonator" in d.summary()["reference_addon"]
    )
    assert d.robust_performance_proven and d.robust_stability_proven and d.sampled_gain_range_stable
    assert d.S_at_reference < 0.01 and d.K.nstates == 4 + 2
    assert d.mu_check_peak < 0.95
    assert [c["mu"] for c in log["candidates"]] and all(
        np.isnan(c["mu"]) or c["mu"] >= d.mu_check_peak - 1e-12 for c in log["candidates"]
    )  # the lowest µ of the proven candidates is the one kept
    # the proof is the reference-aware one: the same P, structure and grid, µ re-computed here
    assert np.allclose(np.asarray(d.P.A), np.asarray(plain.P.A))
    mu = closed_loop_mu(d.P, d.K, d.blocks, d.omega_check)[0]
    assert float(mu.max()) == pytest.approx(d.mu_check_peak, rel=1e-6) and d.mu_check_peak < 1.0
    w20 = 2j * np.pi * 20.0
    assert abs(complex(d.weights["w1"](w20))) > 2 * abs(complex(paper_w1_rolloff(100.0)(w20)))


def test_reference_addon_bad_input_is_refused(model, W_m):
    with pytest.raises(ValueError, match="reference_hz"):
        design_feedback(model, model_error=W_m, method="mixsyn", reference_addon={})
    with pytest.raises(ValueError, match="dict"):
        design_feedback(
            model, model_error=W_m, method="mixsyn", reference_hz=20.0, reference_addon=4
        )
    with pytest.raises(ValueError, match="base design takes no"):
        design_feedback(
            model,
            model_error=W_m,
            method="mixsyn",
            reference_hz=20.0,
            reference_addon={"reference_hz": 600.0},
        )


def test_a_pickle_from_before_a_field_existed_loads_with_its_default(model):
    """FeedbackDesign pickles as a dataclass: one written before ``reference_addon`` existed
    (its state without the key) loads with the field's default, and summary() works."""
    import pickle

    d = design_feedback(model, method="mixsyn")
    state = dict(d.__dict__)
    del state["reference_addon"]
    old = object.__new__(type(d))
    old.__setstate__(state)
    assert old.reference_addon == {} and "reference_addon" not in old.summary()
    again = pickle.loads(pickle.dumps(old))
    assert again.summary() == old.summary()


@pytest.fixture(scope="module")
def two_modes_identified():
    """two_modes_disturbed identified from its own recording (as benches/bench_robust.py does:
    noise seeds 1001, 1002, …), with its own W_m."""
    from pms.identify import identify

    bench = pms.benches.named()["two_modes_disturbed"]
    calls = [0]

    def play(u):
        calls[0] += 1
        return bench.simulate(np.asarray(u, float), 20000.0, noise=True, seed=1000 + calls[0])

    return identify(play, 20000.0, u_min=float(bench.u_min), u_max=float(bench.u_max))


@pytest.mark.slow
def test_identified_two_modes_paper_weights_ship_the_full_order_controller(
    two_modes_identified,
):
    """Without the rank-one retry: the 4-state reductions of the paper-weights D-K are not
    proven (µ 1.60), the full-order K is (measured µ 0.768, 25 states, |S(20 Hz)| 0.040), and
    ``full_order_fallback`` (in ROBUST_DESIGNS) ships it and says why. ≈ 3 min."""
    from pms.synthesis import robust_design_options

    opts = robust_design_options(None)
    opts.pop("retry")
    ident = two_modes_identified
    d = design_feedback(ident.model, model_error=ident.W_m, model_error_base="model", **opts)
    assert d.robust_performance_proven and d.robust_stability_proven
    assert d.sampled_gain_range_stable and d.margins["S_20hz"] <= 0.12
    assert d.mu_check_peak < 0.85  # measured 0.768
    assert d.K.nstates > 4 and "reduction is not proven" in d.summary()["order_note"]
    assert d.K is d.K_full


@pytest.mark.slow
@pytest.mark.parametrize(
    "f_ref, states, mu_max, s20_max, s_ref_max",
    # measured: µ 0.972, |S(20 Hz)| 0.064; 600 Hz: µ 0.932, |S(20)| 0.056, |S(600)| 0.026;
    # 20 Hz (the 8-state retry): µ 0.871, |S(20)| 0.0175
    [(None, 4, 0.99, 0.08, None), (600.0, 8, 0.96, 0.07, 0.035), (20.0, 8, 0.9, 0.025, 0.025)],
)
def test_identified_two_modes_rank_one_retry_proves_the_requested_order(
    two_modes_identified, f_ref, states, mu_max, s20_max, s_ref_max
):
    """The shipped settings on the member where D-K stalls (paper weights: 4-state reductions
    µ 1.6–1.7; 600 Hz: D-K on order-2 and order-4 D-scales ends at µ ≈ 1.5): the rank-one
    retry proves the requested order, and the retries say which one did; at 20 Hz no 5-state
    controller is proven and the 8-state rank-one retry replaces a 25-state K_full. ≈ 3 / 6 /
    12 min."""
    from pms.synthesis import robust_design_options

    ident = two_modes_identified
    d = design_feedback(
        ident.model,
        model_error=ident.W_m,
        model_error_base="model",
        **robust_design_options(f_ref),
    )
    assert d.robust_performance_proven and d.robust_stability_proven
    assert d.sampled_gain_range_stable and not d.order_note
    assert d.method == "rank_one" and d.retries[-1]["options"]["method"] == "rank_one"
    assert d.K.nstates == states and d.mu_check_peak < mu_max
    assert d.margins["S_20hz"] <= s20_max
    if f_ref is not None:
        assert d.S_at_reference <= s_ref_max


def test_rank_one_synthesis_bounds_mu_by_sqrt2_gamma(model, W_m):
    """µ of the rank-one loop lies between the closed loop's 2-norm and √2 times it at every
    frequency (600 Hz reference weight: µ / ‖CL‖ measured 1.0000 … 1.4141, both ends reached;
    µ 0.715 against √2 γ = 0.717), so µ ≤ √2 γ; as a design
    method it proves the paper model with the stand-in W_m in 4 states (measured µ 0.870,
    0.814 with the structure polish; its K_full 0.9386 against √2 γ = 0.9407)."""
    from pms.synthesis import rank_one_synthesis, reference_weight

    hg = hysteresis_gain(model.hysteresis, model.u_min, model.u_max, min_excursion=0.25)
    G = design_G(model)
    w1 = control.tf(paper_w1_rolloff(100.0)) + reference_weight(600.0, 20.0, 0.001)
    r = rank_one_synthesis(G, hg.k_h, hg.w_u, w1, paper_w2(), 0.1, 1e-4)
    P = piezo_plant(G, hg.k_h, hg.w_u, w1, paper_w2(), 0.1, 1e-4)
    w = 2 * np.pi * np.concatenate([np.logspace(-2, 5, 300), np.linspace(590, 610, 41)])
    mu = closed_loop_mu(P, r.K, PIEZO_BLOCKS, w)[0]
    two_norm = np.linalg.norm(freqresp(r.CL, w)[:, :, 0], axis=1)
    assert np.all(mu >= two_norm * (1 - 1e-8))
    assert np.all(mu <= np.sqrt(2) * two_norm * (1 + 1e-8))
    assert mu.max() <= np.sqrt(2) * r.gamma
    d = design_feedback(
        model, model_error=W_m, w1=paper_w1_rolloff(100.0), method="rank_one", order=4
    )
    assert d.robust_performance_proven and d.sampled_gain_range_stable
    assert d.K.nstates == 4 and d.mu_check_peak < 0.9
    assert d.mu_peak_full <= np.sqrt(2) * d.gamma
    with pytest.raises(ValueError, match="method"):
        design_feedback(model, method="rank-one")
    with pytest.raises(ValueError, match="w_T"):
        two = control.ss([], [], [], [[1.0], [1.0]])
        rank_one_synthesis(G, hg.k_h, two, w1, paper_w2(), 0.1, 1e-4)


def test_retry_keeps_the_lower_mu_and_logs_each_try(model, W_m):
    """An unproven design retried with other settings: both unproven (one H∞ solve each), the
    lower µ is kept and every try is logged; a proven first design is not retried."""
    kw = {"model_error": W_m, "w1": paper_w1_rolloff(100.0), "method": "mixsyn"}
    plain = design_feedback(model, reference_hz=20.0, **kw)
    other = design_feedback(model, reference_hz=20.0, wn=1e-2, **kw)
    d = design_feedback(model, reference_hz=20.0, retry=[{"wn": 1e-2}], **kw)
    assert not (plain.robust_performance_proven or other.robust_performance_proven)
    assert len(d.retries) == 1 and d.retries[0]["options"] == {"wn": 1e-2}
    assert d.retries[0]["mu"] == pytest.approx(other.mu_check_peak, rel=1e-9)
    assert d.mu_check_peak == pytest.approx(min(plain.mu_check_peak, other.mu_check_peak))
    assert "wn" in d.summary()["retries"]
    proven = design_feedback(model, model_error=W_m, w1=paper_w1_rolloff(100.0), order=2)
    again = design_feedback(
        model, model_error=W_m, w1=paper_w1_rolloff(100.0), order=2, retry=[{"order": 1}]
    )
    assert proven.robust_performance_proven and again.retries == []
    assert again.K.nstates == 2
    with pytest.raises(ValueError, match="retry"):
        design_feedback(model, method="mixsyn", retry="order")
    with pytest.raises(ValueError, match="retry"):
        design_feedback(model, method="mixsyn", retry=[{"retry": []}])


def test_lower_bound_is_the_rank_one_mu_and_below_every_design(model, W_m):
    """With Δ_m = 0 the loop is rank one and µ = w_u|T| + c‖[w1 S; w2 K S]‖ exactly (measured:
    to 9e-12 against the D-scaling bound); the mixed-sensitivity optimum under it bounds µ of
    every K from below (0.669 on the paper model without W_m), and with w1 30× the bound
    exceeds 1: the requirement is then infeasible for every K, and require_proof says so."""
    from pms.synthesis import robust_performance_lower_bound

    d = design_feedback(model, method="mixsyn")
    w = d.omega_check[::40]
    mu = closed_loop_mu(d.P, d.K, d.blocks, w)[0]
    G = as_statespace(model.G_ev())
    L = d.k_h * freqresp(G, w)[:, 0, 0] * freqresp(d.K, w)[:, 0, 0]
    S = 1.0 / (1.0 + L)
    w1 = freqresp(as_statespace(d.weights["w1"]), w)[:, 0, 0]
    w2 = freqresp(as_statespace(d.weights["w2"]), w)[:, 0, 0]
    KS = freqresp(d.K, w)[:, 0, 0] * S
    c = np.sqrt(1 + d.weights["wr"] ** 2 + d.weights["wn"] ** 2)
    rank_one = d.w_u * np.abs(L * S) + c * np.hypot(np.abs(w1 * S), np.abs(w2 * KS))
    np.testing.assert_allclose(rank_one, mu, rtol=1e-8)
    lb = d.robust_performance_lower_bound()
    assert 0.6 < lb < 0.75  # measured 0.669
    assert lb <= d.mu_check_peak
    proven = design_feedback(model, model_error=W_m, w1=paper_w1_rolloff(100.0), order=2)
    assert proven.robust_performance_lower_bound() <= proven.mu_check_peak
    heavy = control.tf(d.weights["w1"]) * 30.0
    assert robust_performance_lower_bound(G, d.k_h, d.w_u, heavy, paper_w2(), 0.1, 1e-4) > 1.0
    with pytest.raises(DesignInfeasible, match="infeasible for every controller"):
        design_feedback(model, method="mixsyn", w1=heavy, require_proof=True)
    with pytest.raises(ValueError, match="k_h"):
        robust_performance_lower_bound(G, -1.0, d.w_u, heavy, paper_w2(), 0.1, 1e-4)
