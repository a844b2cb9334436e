"""The composite controller: the Rust loop against a pure-Python step-by-step reference, the
baseline's margins, the sensitivity claims and bad input."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import scipy.signal as sg
from hypothesis import given, settings
from hypothesis import strategies as st
from pms.design.composite import design_composite
from pms.design.feedforward import design_feedforward
from pms.design.pid import design_pid_notch
from pms.hysteresis import nominal_slope
from pms.simulate import simulate_closed_loop

FS = 20000.0


@pytest.fixture(scope="module")
def bench():
    from pms.paper.scenarios import default_bench

    return default_bench()


@pytest.fixture(scope="module")
def ff(model):
    return design_feedforward(model, FS, prefilter_hz=250.0)


@pytest.fixture()
def composite(model, paper_feedback, ff):
    return design_composite(
        model, FS, feedback_design=paper_feedback, feedforward_design=ff, prefilter_hz=250.0
    )


# ----------------------------------------------------------------------------------------------
# pure-Python reference of the loop: scipy filters stepped one sample at a time and the
# Preisach objects, the same equations as the Rust controller and plant.


class _Sos:
    """A biquad cascade stepped one sample at a time with scipy (``sosfilt`` with state)."""

    def __init__(self, sos: np.ndarray):
        self.sos = np.asarray(sos, dtype=float)
        self.zi = np.zeros((self.sos.shape[0], 2))

    def peek(self, x: float) -> float:
        return float(sg.sosfilt(self.sos, np.array([x]), zi=self.zi)[0][0])

    def step(self, x: float) -> float:
        y, self.zi = sg.sosfilt(self.sos, np.array([x]), zi=self.zi)
        return float(y[0])


class _StateSpace:
    """x' = A x + B u, y = C x + D u, in numpy."""

    def __init__(self, f):
        self.A, self.B, self.C, self.D = (np.asarray(m, dtype=float) for m in (f.A, f.B, f.C, f.D))
        self.B = self.B.reshape(-1)
        self.C = self.C.reshape(-1)
        self.D = float(np.asarray(self.D).reshape(-1)[0])
        self.zi = np.zeros(self.A.shape[0])

    def peek(self, u: float) -> float:
        return float(self.C @ self.zi + self.D * u)

    def step(self, u: float) -> float:
        y = self.peek(u)
        self.zi = self.A @ self.zi + self.B * u
        return y


def _lin(f):
    return _Sos(f.sos) if hasattr(f, "sos") else _StateSpace(f)


def _reference_loop(bench, ctrl, r, noise):
    """y, u, r_f of the loop, one sample at a time in Python (scipy/numpy + Preisach objects).

    A lead-in first (r[0:preview] before k = 0, noiseless y, not recorded). Then per sample k:
    the controller takes r[k + preview] (held at the end); r_f = F r and
    v = (Ĝ⁻¹F) r run in parallel on it; it sees y[k] + n[k], y[k] = C x[k] of the ZOH plant;
    u[k] = sat(Γ̂⁻¹(v + R e) + K e) (outer) or sat(Γ̂⁻¹(v + K e + R e)) (inner), R the inner
    feedback if any; K's (R's) state update is kept while u (or, for R and the inner K,
    Γ̂⁻¹'s output) is saturated only if it does not drive its output further into the limit
    (conditional integration); then the plant steps with Γ(clamp u[k]).
    """
    hyst = bench.hysteresis.copy()
    hyst.reset()
    plant = _StateSpace(bench.discrete_linear(FS))
    F = _lin(ctrl.prefilter)
    Gi = _lin(ctrl.inverse) if ctrl.inverse is not None else None
    Hi = ctrl.model.hysteresis.inverse() if ctrl.inverse is not None else None
    if Hi is not None:
        Hi.reset()
    K = _lin(ctrl.feedback) if ctrl.feedback is not None else None
    R = _lin(ctrl.inner_feedback) if ctrl.inner_feedback is not None else None
    hi_lo, hi_hi = ctrl.model.hysteresis.u_min, ctrl.model.hysteresis.u_max
    n = r.size
    y, u, rf = np.zeros(n), np.zeros(n), np.zeros(n)
    # the lead-in: r[0:preview] goes in before k = 0 with the noiseless y (not recorded)
    lead = min(ctrl.preview, n)
    for i in range(lead + n):
        k = i - lead
        y_i = plant.peek(0.0)
        rk = r[i] if k < 0 else r[min(k + ctrl.preview, n - 1)]
        rf_i = F.step(rk)
        e = rf_i - (y_i + (noise[k] if k >= 0 else 0.0))
        fb = K.peek(e) if K is not None else 0.0
        fr = R.peek(e) if R is not None else 0.0
        h_out = 0.0
        if Gi is None:
            raw = fb + fr
        elif ctrl.variant == "inner":
            raw = h_out = float(Hi.apply(np.array([Gi.step(rk) + fb + fr]))[0])
        else:
            h_out = float(Hi.apply(np.array([Gi.step(rk) + fr]))[0])
            raw = h_out + fb
        top, bottom = bench.u_max, bench.u_min
        if K is not None:
            if ctrl.variant == "inner" and Gi is not None:
                _hold(K, e, fb, raw >= min(top, hi_hi), raw <= max(bottom, hi_lo))
            else:
                _hold(K, e, fb, raw >= top, raw <= bottom)
        if R is not None:
            _hold(R, e, fr, raw >= top or h_out >= hi_hi, raw <= bottom or h_out <= hi_lo)
        u_i = min(max(raw, bench.u_min), bench.u_max)
        plant.step(float(hyst.apply(np.array([u_i]))[0]))
        if k >= 0:
            y[k], u[k], rf[k] = y_i, u_i, rf_i
    return y, u, rf


def _hold(K, e, out, high, low):
    """Advance K with conditional integration (see _reference_loop)."""
    saved = K.zi.copy()
    K.step(e)
    if (high and K.peek(e) > out) or (low and K.peek(e) < out):
        K.zi = saved


@pytest.mark.parametrize("variant", ["outer", "inner", "outer_tones"])
def test_rust_loop_matches_python_reference(model, bench, paper_feedback, variant):
    # A 600 Hz pre-filter makes the 40 µm step drive u into both limits, so the saturation
    # and the anti-windup logic are compared too. "outer_tones": the paper's outer loop with
    # resonant terms at 73 / 120 Hz, which run as the inner feedback R into Γ̂⁻¹'s target.
    tones = (73.0, 120.0) if variant == "outer_tones" else None
    ctrl = design_composite(
        model,
        FS,
        variant="outer" if tones else variant,
        feedback_design=paper_feedback,
        prefilter_hz=600.0,
        reject_tones_hz=tones,
    )
    assert (ctrl.inner_feedback is not None) == (tones is not None)
    from pms.paper.scenarios import SCENARIOS

    # 1200 samples: up to 20 µm, then to 60 µm
    r = SCENARIOS["square20"].reference(FS, 0.06)
    res = simulate_closed_loop(bench, ctrl, r, FS, noise=True, seed=5)
    assert np.any(res.u == bench.u_max) and np.any(res.u == bench.u_min)
    noise = np.random.default_rng(5).normal(0.0, bench.noise_rms, r.size)
    y, u, rf = _reference_loop(bench, ctrl, r, noise)
    np.testing.assert_allclose(res.r_f, rf, atol=1e-9)
    np.testing.assert_allclose(res.u, u, atol=1e-7)
    np.testing.assert_allclose(res.y, y, atol=1e-8)
    np.testing.assert_allclose(res.e, res.r_f - res.y)
    assert res.rms == pytest.approx(np.sqrt(np.mean((rf - y)[r.size // 2 :] ** 2)), rel=1e-6)


def test_feedforward_only_and_feedback_only_match_reference(model, bench, paper_feedback, ff):
    from pms.paper.scenarios import SCENARIOS

    r = SCENARIOS["sine600"].reference(FS, 0.02)
    noise = np.random.default_rng(0).normal(0.0, bench.noise_rms, r.size)
    for kw in ({"feedback": None}, {"feedforward": False, "feedback_design": paper_feedback}):
        ctrl = design_composite(model, FS, feedforward_design=ff, prefilter_hz=250.0, **kw)
        res = simulate_closed_loop(bench, ctrl, r, FS, noise=True, seed=0)
        y, u, _rf = _reference_loop(bench, ctrl, r, noise)
        np.testing.assert_allclose(res.u, u, atol=1e-7)
        np.testing.assert_allclose(res.y, y, atol=1e-8)


# ----------------------------------------------------------------------------------------------
# designs


def test_pid_notch_margins_hold_on_an_independent_check(model):
    import control as ct

    pid = design_pid_notch(model, FS)
    k_h = nominal_slope(model.hysteresis)
    L = k_h * model.G() * pid.tf()
    gm, pm, _, _ = ct.margin(L)
    assert gm >= 2.5 and pm >= 45.0  # the design included 1.5 samples of delay on top
    cl = ct.feedback(L, 1)
    assert np.all(np.real(ct.poles(cl)) < 0)
    assert abs(pid.notch_hz - model.mech_wn / (2 * np.pi)) < 1e-9
    # integral action: |S| small at 20 Hz, and the baseline is not a straw man
    assert (
        design_composite(model, FS, feedforward=False, feedback="pid_notch").sensitivity(20.0)[0]
        < 0.2
    )


def test_prefilter_passes_the_reference(model):
    ctrl = design_composite(model, FS, feedback=None, reference_hz=600.0)
    assert ctrl.prefilter_gain(600.0)[0] >= 0.95
    with pytest.raises(ValueError, match="keeps only"):
        design_composite(model, FS, feedback=None, reference_hz=600.0, prefilter_hz=300.0)


def test_paper_weights_amplify_at_600hz_reference_aware_does_not(model, paper_feedback, ff):
    paper = design_composite(
        model, FS, feedback_design=paper_feedback, feedforward_design=ff, prefilter_hz=250.0
    )
    assert 1.3 < paper.sensitivity(600.0)[0] < 2.5
    assert paper.sensitivity(20.0)[0] < 0.5
    from pms import synthesis

    ref = design_composite(
        model,
        FS,
        reference_hz=600.0,
        feedback_design=synthesis.design_feedback(model, method="mixsyn", reference_hz=600.0),
    )
    assert ref.sensitivity(600.0)[0] < 0.5
    assert ref.prefilter_gain(600.0)[0] >= 0.95


# ----------------------------------------------------------------------------------------------
# bad input


def test_bad_reference_and_rate(composite, bench):
    r = np.full(100, 40.0)
    for bad in (np.nan, np.inf, -np.inf):
        rb = r.copy()
        rb[17] = bad
        with pytest.raises(ValueError, match="NaN/inf"):
            simulate_closed_loop(bench, composite, rb, FS)
    with pytest.raises(ValueError, match="differs"):
        simulate_closed_loop(bench, composite, r, 10000.0)
    for fs in (0.0, -FS, np.nan):
        with pytest.raises(ValueError, match="fs"):
            simulate_closed_loop(bench, composite, r, fs)
    with pytest.raises(ValueError):
        simulate_closed_loop(bench, composite, np.zeros((3, 3)), FS)
    with pytest.raises(ValueError):
        simulate_closed_loop(bench, composite, np.array([]), FS)
    # step() is the same controller one sample at a time, within the amplifier range
    composite.reset()
    u0 = composite.step(40.0, 0.0)
    assert composite.u_min <= u0 <= composite.u_max
    # a rejected call leaves the controller usable and the result reproducible
    a = simulate_closed_loop(bench, composite, r, FS, seed=1)
    b = simulate_closed_loop(bench, composite, r, FS, seed=1)
    np.testing.assert_array_equal(a.y, b.y)


def test_bad_design_arguments(model):
    with pytest.raises(ValueError, match="fs"):
        design_composite(model, 0.0, feedback=None)
    with pytest.raises(ValueError, match="variant"):
        design_composite(model, FS, feedback=None, variant="middle")
    with pytest.raises(ValueError, match="needs"):
        design_composite(model, FS, feedforward=False, feedback=None)
    with pytest.raises(ValueError, match="reference_hz"):
        design_composite(model, FS, feedback=None, reference_hz=FS)
    with pytest.raises(ValueError, match="feedback"):
        design_composite(model, FS, feedback="lqg")
    with pytest.raises(ValueError, match="inner"):
        design_composite(model, FS, variant="inner", feedforward=False, feedback="pid_notch")
    with pytest.raises(ValueError, match="fs"):
        design_pid_notch(model, -1.0)


def test_reference_outside_travel_is_clamped_with_warning(composite, bench):
    lo, hi = composite.travel
    r = np.concatenate([np.full(300, hi + 50.0), np.full(300, lo - 50.0)])
    with pytest.warns(RuntimeWarning, match="clamped"):
        res = simulate_closed_loop(bench, composite, r, FS)
    assert np.all(np.isfinite(res.y)) and np.all(np.isfinite(res.u))
    assert res.r.max() <= hi and res.r.min() >= min(lo, 0.0)  # rest (y = 0) stays a target
    assert np.all((res.u >= bench.u_min) & (res.u <= bench.u_max))


@settings(max_examples=15, deadline=None)
@given(
    levels=st.lists(st.floats(-30.0, 110.0), min_size=1, max_size=6),
    variant=st.sampled_from(["outer", "inner"]),
)
def test_u_never_leaves_the_amplifier_range(model, bench, paper_feedback, ff, levels, variant):
    ctrl = design_composite(
        model,
        FS,
        variant=variant,
        feedback_design=paper_feedback,
        feedforward_design=ff,
        prefilter_hz=250.0,
    )
    r = np.repeat(np.asarray(levels), 200)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        res = simulate_closed_loop(bench, ctrl, r, FS, seed=2)
    assert np.all(np.isfinite(res.u)) and np.all(np.isfinite(res.y))
    assert res.u.min() >= bench.u_min and res.u.max() <= bench.u_max


def test_discrete_loop_radius_matches_python_control(model):
    import control as ct

    ctrl = design_composite(model, FS, feedforward=False, feedback="pid_notch")
    Ap, Bp, Cp, Dp = model.zoh_matrices(FS)
    G = ct.ss(Ap, Bp, Cp, Dp, 1 / FS)
    num, den = sg.sos2tf(ctrl.feedback.sos)
    Kd = ct.tf(num, den, 1 / FS)
    k_lo, k_hi = ctrl.sector()
    for k in (k_lo, 0.5 * (k_lo + k_hi), k_hi, 4 * k_hi):
        ref = np.max(np.abs(ct.poles(ct.feedback(k * G * Kd, 1))))
        assert ctrl.discrete_loop_radius(k) == pytest.approx(ref, abs=1e-9)
    assert ctrl.summary()["discrete_stable_over_sector"]
    assert ctrl.discrete_loop_radius(20 * k_hi) > 1  # the check can fail: high gain destabilises


def test_unstable_feedback_controller_is_refused_by_name(model, paper_feedback):
    """A K with a right-half-plane pole (what a reduction can leave: +0.0171 rad/s on the
    identified paper bench's 600 Hz design with W_m) is refused with DesignInfeasible naming
    the pole, before the filters are built."""
    import dataclasses

    import control
    from pms.errors import DesignInfeasible

    K = paper_feedback.K
    A, B, C, D = (np.asarray(x, float) for x in (K.A, K.B, K.C, K.D))
    n = A.shape[0]
    A2 = np.zeros((n + 1, n + 1))
    A2[:n, :n] = A
    A2[n, n] = 0.0171
    B2 = np.vstack([B, [[1.0]]])
    C2 = np.hstack([C, [[1e-3]]])
    bad = dataclasses.replace(paper_feedback, K=control.ss(A2, B2, C2, D))
    with pytest.raises(DesignInfeasible, match=r"right half-plane at 0\.0171 rad/s"):
        design_composite(model, FS, feedback_design=bad, prefilter_hz=250.0)


def test_feedback_whose_sampled_loop_fails_inside_the_sector_is_refused(model, paper_feedback):
    """A stable K whose sampled loop goes unstable inside its own hysteresis sector (here the
    paper K with 12× its gain: the radius at 20× is > 1, see above) is refused with the gains
    named, not shipped with a 'not proven' flag."""
    import dataclasses

    from pms.errors import DesignInfeasible

    hot = dataclasses.replace(paper_feedback, K=paper_feedback.K * 12.0)
    ctrl_ok = design_composite(model, FS, feedback_design=paper_feedback, prefilter_hz=250.0)
    assert ctrl_ok.summary()["discrete_stable_over_sector"]
    with pytest.raises(DesignInfeasible, match=r"unstable at .* × k_h inside the hysteresis"):
        design_composite(model, FS, feedback_design=hot, prefilter_hz=250.0)


# ----------------------------------------------------------------------------------------------
# the outer loop's second, inner feedback path (resonant tone terms into Γ̂⁻¹'s target)

TONES = (73.0, 120.0)


@pytest.fixture(scope="module")
def outer_tones(model, paper_feedback, ff):
    return design_composite(
        model,
        FS,
        feedback_design=paper_feedback,
        feedforward_design=ff,
        prefilter_hz=250.0,
        reject_tones_hz=TONES,
    )


def test_outer_variant_keeps_k_in_volts_and_runs_the_tones_inside(
    model, paper_feedback, ff, outer_tones, composite
):
    c = outer_tones
    assert c.variant == "outer" and not c.core.inner
    # K as it runs is the plain synthesised K, the same filter as without tones
    np.testing.assert_array_equal(c.feedback.sos, composite.feedback.sos)
    assert composite.inner_feedback is None and composite.core.inner_feedback is None
    # R = k_h · (the resonant terms), in µm/µm, with a pole pair on each tone (sampled)
    R = c.core.inner_feedback
    assert R is not None and c.summary()["inner_feedback"]
    poles = np.linalg.eigvals(np.asarray(R.A))
    tone_hz = np.sort(np.abs(np.angle(poles[poles.imag > 0])) * FS / (2 * np.pi))
    np.testing.assert_allclose(tone_hz, TONES, rtol=1e-6)
    # the design loop's S (K + R) is zero-ish at the tones
    assert np.max(c.sensitivity(TONES)) < 0.012
    # the inner variant keeps the tones in its K: no second path
    inner = design_composite(
        model,
        FS,
        variant="inner",
        feedback_design=paper_feedback,
        feedforward_design=ff,
        prefilter_hz=250.0,
        reject_tones_hz=TONES,
    )
    assert inner.inner_feedback is None and inner.core.inner_feedback is None


def test_sector_check_covers_the_combined_loop(outer_tones, model):
    """discrete_loop_radius(k) of the outer design with R is that of G·(k K + (k/k_h) R), built
    independently with python-control."""
    import control as ct

    c = outer_tones
    Ap, Bp, Cp, Dp = model.zoh_matrices(FS)
    G = ct.ss(Ap, Bp, Cp, Dp, 1 / FS)
    num, den = sg.sos2tf(c.feedback.sos)
    Kd = ct.tf(num, den, 1 / FS)
    R = c.inner_feedback
    Rd = ct.ss(R.A, np.reshape(R.B, (-1, 1)), np.reshape(R.C, (1, -1)), R.D, 1 / FS)
    k_lo, k_hi = c.sector()
    for k in (k_lo, k_hi, 30 * k_hi):
        ref = np.max(np.abs(ct.poles(ct.feedback(G * (k * Kd + (k / c.k_h) * Rd), 1))))
        assert c.discrete_loop_radius(k) == pytest.approx(ref, abs=1e-9)
    assert c.summary()["discrete_stable_over_sector"]
    # the check sees the second path: with R alone scaled up 40× the loop fails
    assert c.discrete_loop_radius(30 * k_hi) > 1
    from pms import _core
    from pms.design.composite import _loop_radius

    R40 = _core.StateSpaceFilter(R.A, R.B, 40 * np.asarray(R.C), 40 * R.D)
    radius = _loop_radius(model, FS, c.feedback, c.k_h, "outer", k_hi, R40)
    ref = np.max(np.abs(ct.poles(ct.feedback(G * (k_hi * Kd + 40 * (k_hi / c.k_h) * Rd), 1))))
    assert radius == pytest.approx(ref, abs=1e-9) and radius > 1


def test_inner_feedback_survives_the_file_codec_and_pickle(outer_tones, bench, tmp_path):
    import pickle

    import pms

    r = 40.0 + 10.0 * np.sin(2 * np.pi * 20.0 * np.arange(2000) / FS)
    y = 0.98 * r + 0.2 * np.sin(2 * np.pi * 120.0 * np.arange(2000) / FS)
    c0 = outer_tones.core.copy()
    c0.reset()
    want = c0.apply(r, y)
    path = tmp_path / "ctrl.json"
    pms.save(outer_tones.core, path)
    for c in (pms.load(path), pickle.loads(pickle.dumps(outer_tones.core))):
        assert c.inner_feedback is not None and not c.inner
        np.testing.assert_array_equal(c.inner_feedback.A, outer_tones.core.inner_feedback.A)
        c.reset()
        np.testing.assert_array_equal(c.apply(r, y), want)
    # a file written before the inner feedback existed (no such field) loads without one
    import json

    d = json.loads(path.read_text())
    body = next(v for v in d.values() if isinstance(v, dict) and "inner_feedback" in v)
    del body["inner_feedback"]
    path.write_text(json.dumps(d))
    assert pms.load(path).inner_feedback is None


def test_inner_feedback_bad_input(outer_tones):
    from pms import _core
    from pms.export import controller_parts

    with pytest.raises(TypeError, match="inner_feedback must be a SosFilter"):
        _core.CompositeController(inner_feedback="R", u_min=-20.0, u_max=120.0)
    # the coefficient export has no block for R: refused by name, not dropped silently
    with pytest.raises(ValueError, match="inner_feedback"):
        controller_parts(outer_tones)


def test_a_high_order_feedback_runs_in_state_space(model, bench, paper_feedback, ff):
    """A K of more than 10 states (full_order_fallback's K_full) runs as a state-space filter:
    the paper K in series with 8 pole-zero pairs that cancel to 1e-9 (20 states) gives the same
    closed loop as the paper K run as SOS (measured: y equal to 1.4e-9 µm)."""
    from dataclasses import replace

    import control

    K_hi = control.ss(paper_feedback.K)
    for a in np.logspace(1, 4, 8):
        K_hi = K_hi * control.ss(control.tf([1.0, a], [1.0, a * (1 + 1e-9)]))
    assert K_hi.nstates > 10
    kw = {"feedforward_design": ff, "prefilter_hz": 250.0}
    lo = design_composite(model, FS, feedback_design=paper_feedback, **kw)
    hi = design_composite(model, FS, feedback_design=replace(paper_feedback, K=K_hi), **kw)
    assert type(lo.feedback).__name__ == "SosFilter"
    assert type(hi.feedback).__name__ == "StateSpaceFilter"
    t = np.arange(2000) / FS
    r = 40.0 + 20.0 * np.sin(2 * np.pi * 20.0 * t)
    y_lo = simulate_closed_loop(bench, lo, r, FS, noise=False).y
    y_hi = simulate_closed_loop(bench, hi, r, FS, noise=False).y
    assert np.max(np.abs(y_hi - y_lo)) < 1e-7  # measured 1.4e-9
