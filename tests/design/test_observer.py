"""The internal-model channel (pms.design.observer): the inversion, the loop it closes, the Rust
channel against its prediction, save / load, export and bad input."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal as sg
from pms import _core
from pms.design.composite import design_composite
from pms.design.feedforward import design_feedforward
from pms.design.observer import (
    channel_robustness,
    design_observer,
    frequency_response,
    loop_matrices,
)
from pms.errors import DesignInfeasible, InvalidArgument
from pms.lti.analysis import filter_statespace
from pms.lti.sos import sos_frequency_response

FS = 20000.0


@pytest.fixture(scope="module")
def obs(model):
    return design_observer(model, FS)


@pytest.fixture(scope="module")
def ff(model):
    return design_feedforward(model, FS, prefilter_hz=250.0)


def _model_response(model, f):
    """Ĝ(e^{jωT}) of the ZOH model, straight from its matrices."""
    A, B, C, _ = (np.atleast_2d(np.asarray(m, float)) for m in model.zoh_matrices(FS))
    z = np.exp(2j * np.pi * f / FS)
    n = A.shape[0]
    return np.array([(C @ np.linalg.solve(zi * np.eye(n) - A, B.reshape(-1, 1)))[0, 0] for zi in z])


def test_q_inverts_the_sampled_model_up_to_its_delay_and_smoothing(model, obs):
    f = np.array([1.0, 50.0, 200.0, 600.0, 1500.0, 4000.0])
    q = sos_frequency_response(np.asarray(obs.filter.sos), f, FS)
    # Ĝ Q from the model's own matrices and Q's sections equals the design's removal Ĝ Q
    np.testing.assert_allclose(_model_response(model, f) * q, obs.removal(f), rtol=1e-6, atol=1e-9)
    assert abs(obs.removal(np.array([0.0]))[0] - 1.0) < 1e-9
    # |Ĝ Q| = |F_d| ≤ 1 everywhere: the small-gain argument of the module doc
    fg = np.linspace(0.5, 0.5 * FS - 1, 4000)
    assert np.max(np.abs(obs.removal(fg))) <= 1.0 + 1e-9
    # Q itself is stable and Ĝ strictly proper
    assert np.all(np.abs(obs.q_zpk[1]) < 1.0)
    assert float(np.asarray(obs.model.D).reshape(-1)[0]) == 0.0


def test_step_removal_figures_match_a_direct_simulation(obs):
    s = obs.step_removal(400)
    t = sg.sosfilt(np.asarray(obs.filter.sos), np.ones(400))  # Q on a unit step
    # Ĝ on Q's answer, by the model's own filter (a copy at rest)
    g = obs.model.copy()
    g.reset()
    y = g.apply(t)
    ise = float(np.sum((1.0 - y) ** 2) / FS) * 1e3
    assert s["integral_ms"] == pytest.approx(ise, rel=1e-6)
    assert s["tau_ms"] == pytest.approx(2 * ise, rel=1e-6)
    # the default design: the step is gone within ~1 ms (measured 0.69 ms ISE on the paper model)
    assert 0.2 < s["integral_ms"] < 1.0 and s["settle_ms"] < 2.0


def _channel_only(model, obs):
    """Γ̂⁻¹ of the model with the channel beside it: no filters, no feedback."""
    return _core.CompositeController(
        hysteresis_inverse=model.hysteresis.inverse(),
        u_min=model.u_min,
        u_max=model.u_max,
        observer_model=obs.model,
        observer_filter=obs.filter,
    )


def test_rust_channel_removes_a_step_as_the_design_predicts(model, obs):
    """Feed-forward only, Γ̂⁻¹ of the model against the model's own plant: y − Γ-free target
    follows S_q = 1 − Ĝ Q on an output step (Γ̂ = Γ, so Γ(Γ̂⁻¹(w)) = w inside the travel)."""
    n, k0, step = 1200, 400, 0.5
    plant = model.discrete_plant(FS)
    c = _channel_only(model, obs)
    r = np.full(n, 40.0)  # no inverse filter: Γ̂⁻¹ gets r itself
    d = np.where(np.arange(n) >= k0, step, 0.0)
    y_free, _, _ = _core.closed_loop(model.discrete_plant(FS), c.copy(), r, np.zeros(n))
    y, u, _ = _core.closed_loop(plant, c, r, d)  # d enters as "noise": in what is measured
    err = (y + d) - y_free  # what the stage shows of d, with the channel
    want = step * (1.0 - sg.sosfilt(_tf_sos(obs), np.ones(n - k0)))
    # measured: 2.5e-13 (the Preisach inversion is exact to rounding on its own model)
    np.testing.assert_allclose(err[k0:], want, atol=1e-9)
    assert np.all(np.abs(err[:k0]) < 1e-12)
    assert abs(c.disturbance - step) < 1e-9
    assert np.all((u >= model.u_min) & (u <= model.u_max))


def _tf_sos(obs):
    from pms.lti.sos import zpk_to_sos

    return zpk_to_sos(*obs.removal_zpk)


def test_loop_matrices_match_the_composite_s_own_sector_check(model, paper_feedback, ff):
    from pms.design.composite import _loop_radius

    c = design_composite(model, FS, feedback_design=paper_feedback, feedforward_design=ff)
    for g in (0.7 * c.k_h, c.k_h, 1.3 * c.k_h):
        A = loop_matrices(model, FS, gain=g, k_h=c.k_h, variant="outer", feedback=c.feedback)[0]
        want = _loop_radius(model, FS, c.feedback, c.k_h, "outer", g)
        assert np.max(np.abs(np.linalg.eigvals(A))) == pytest.approx(want, abs=1e-12)


def test_with_k_the_sensitivities_multiply(model, paper_feedback, ff, obs):
    """d → y of the linearised loop with K and the channel is S_K · S_q (the module doc)."""
    c = design_composite(model, FS, feedback_design=paper_feedback, feedforward_design=ff)
    f = np.array([5.0, 60.0, 300.0, 900.0])
    kw = {"gain": c.k_h, "k_h": c.k_h, "variant": "outer", "feedback": c.feedback}
    both = 1.0 + frequency_response(loop_matrices(model, FS, observer=obs, **kw), f, FS, 0, 0)
    s_k = 1.0 + frequency_response(loop_matrices(model, FS, **kw), f, FS, 0, 0)
    np.testing.assert_allclose(both, s_k * (1.0 - obs.removal(f)), rtol=1e-6)


def test_design_composite_runs_the_channel_and_checks_its_loop(model, paper_feedback, ff):
    c = design_composite(
        model, FS, feedback_design=paper_feedback, feedforward_design=ff, observer=True
    )
    assert c.observer is not None and c.core.observer_model is not None
    assert c.info["observer_radius_exact"] < 1 and c.info["observer_radius_frozen"] < 1
    assert c.info["observer_corner_hz"] == 1000.0
    rob = channel_robustness(
        model,
        FS,
        k_h=c.k_h,
        variant="outer",
        sector=c.sector(),
        observer=c.observer,
        feedback=c.feedback,
    )
    assert rob["radius_exact"] == pytest.approx(c.info["observer_radius_exact"])


def test_a_channel_unstable_with_k_inside_the_sector_is_refused():
    """On two_modes_disturbed's stage with the paper weights, F_d at 800 Hz (order 6) meets K
    where the loop fails inside the sector (measured pole radius 1.0044); 1000 Hz holds."""
    import pms.benches
    from pms import synthesis

    stage = pms.benches.named()["two_modes_disturbed"].stage
    fb = synthesis.design_feedback(stage, method="mixsyn")
    ff = design_feedforward(stage, FS, prefilter_hz=250.0)
    kw = {"feedback_design": fb, "feedforward_design": ff}
    with pytest.raises(DesignInfeasible, match=r"observer: the sampled loop .* 800 Hz, order 6"):
        design_composite(stage, FS, observer={"corner_hz": 800.0, "order": 6}, **kw)
    ok = design_composite(stage, FS, observer=True, **kw)
    assert max(ok.info["observer_radius_exact"], ok.info["observer_radius_frozen"]) < 1


def test_channel_survives_the_codec_pickle_and_is_refused_by_export(model, obs, tmp_path):
    import json
    import pickle

    import pms
    from pms.export import controller_parts

    c = _channel_only(model, obs)
    rng = np.random.default_rng(1)
    r = 40.0 + 5.0 * np.sin(2 * np.pi * 50.0 * np.arange(1500) / FS)
    y = 0.97 * r + 0.01 * rng.standard_normal(r.size)
    want = c.copy().apply(r, y)
    path = tmp_path / "ctrl.json"
    pms.save(c, path)
    for c2 in (pms.load(path), pickle.loads(pickle.dumps(c))):
        np.testing.assert_array_equal(c2.observer_filter.sos, c.observer_filter.sos)
        np.testing.assert_array_equal(c2.apply(r, y), want)
    with pytest.raises(ValueError, match="observer_model"):
        controller_parts(c)
    # a file from before the channel (no such fields) loads without one
    d = json.loads(path.read_text())
    body = next(v for v in d.values() if isinstance(v, dict) and "observer_model" in v)
    del body["observer_model"], body["observer_filter"]
    path.write_text(json.dumps(d))
    assert pms.load(path).observer_model is None


def test_bad_input(model, obs, ff, paper_feedback):
    for kw, what in (
        ({"corner_hz": 0.0}, "corner_hz"),
        ({"corner_hz": FS}, "corner_hz"),
        ({"order": 0}, "order"),
        ({"order": 9}, "order"),
        ({"order": True}, "order"),
        ({"order": 2.5}, "order"),
    ):
        with pytest.raises(InvalidArgument, match=what):
            design_observer(model, FS, **kw)
    with pytest.raises(InvalidArgument, match="observer must be"):
        design_composite(model, FS, feedforward_design=ff, observer="yes")
    with pytest.raises(InvalidArgument, match="needs feedforward=True"):
        design_composite(
            model, FS, feedforward=False, feedback_design=paper_feedback, observer=True
        )
    with pytest.raises(InvalidArgument, match="designed at"):
        design_composite(model, 10000.0, observer=obs, feedback=None)
    with pytest.raises(InvalidArgument, match="variant"):
        loop_matrices(model, FS, gain=0.5, k_h=0.5, variant="middle")
    lim = {"u_min": -20.0, "u_max": 120.0}
    with pytest.raises(ValueError, match="observer_model, observer_filter: give both"):
        _core.CompositeController(observer_model=obs.model, **lim)
    A, B, C, _ = filter_statespace(obs.model)
    feedthrough = _core.StateSpaceFilter(A, B, C, 0.5)
    with pytest.raises(ValueError, match="observer_model: the model must be strictly proper"):
        _core.CompositeController(observer_model=feedthrough, observer_filter=obs.filter, **lim)
    with pytest.raises(TypeError, match="observer_filter"):
        _core.CompositeController(observer_model=obs.model, observer_filter="Q", **lim)


@pytest.mark.slow
def test_reproduce_runs_the_channel_on_two_modes_disturbed_square():
    """pms reproduce turns the channel on where the identification found an output
    disturbance, on the square's outer composites (reproduce._make_controller). Measured
    (mixsyn, RMS(F r − y) µm, true y, off → on): composite 0.036 → 0.019, composite_ref 0.045 →
    0.023; bounds with ~30 % margin, both under the channel-off values."""
    import pms.benches
    from pms.paper.reproduce import reproduce

    rep = reproduce(
        pms.benches.named()["two_modes_disturbed"], method="mixsyn", figures=False, learning=False
    )
    on = {k for k, v in rep.designs.items() if v.get("observer")}
    assert on == {"square20/composite", "square20/composite_ref"}
    assert rep.row("square20", "composite")["rms_fr_true_um"] < 0.025
    assert rep.row("square20", "composite_ref")["rms_fr_true_um"] < 0.03
    for res in rep.results.values():
        assert np.all(np.isfinite(res.u)) and res.u.min() >= -20.0 and res.u.max() <= 120.0


def test_step_rejection_bound(model):
    from pms.design.observer import step_rejection_bound
    from pms.hysteresis import nominal_slope

    k_h = nominal_slope(model.hysteresis)
    n = 300
    u0 = np.full(n, 50.0)
    # no headroom at all: the step stays, Σ e²/fs = step² n/fs
    none = step_rejection_bound(
        model, FS, step_um=0.5, u_base=u0, slope=k_h, u_min=50.0, u_max=50.0 + 1e-12
    )
    assert none["ise_um2_s"] == pytest.approx(0.25 * n / FS, rel=1e-9)
    # more headroom never hurts, and nothing beats the plant's own delay (y[k] ← u[k−1] at best)
    b = [
        step_rejection_bound(
            model, FS, step_um=0.5, u_base=u0, slope=k_h, u_min=50 - v, u_max=50 + v
        )
        for v in (5.0, 30.0, 1e4)
    ]
    assert b[0]["ise_unit_ms"] >= b[1]["ise_unit_ms"] >= b[2]["ise_unit_ms"] >= 1e3 / FS
    assert b[1]["peak_V"] <= 30.0 + 1e-9
    # the default channel on the same model is slower than the bound it is measured against
    assert design_observer(model, FS).step_removal(n)["integral_ms"] > b[2]["ise_unit_ms"]
    with pytest.raises(InvalidArgument, match="u_base"):
        step_rejection_bound(model, FS, step_um=0.5, u_base=[1.0], slope=k_h)
    with pytest.raises(InvalidArgument, match="slope"):
        step_rejection_bound(model, FS, step_um=0.5, u_base=u0, slope=0.0)
