"""CompositeController and closed_loop against a pure-Python step-by-step reference."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pms import Preisach, SosFilter, StateSpaceFilter
from pms._core import CompositeController, Plant, closed_loop
from scipy import signal

FS = 20000.0
U_MIN, U_MAX = -20.0, 120.0


def weights(n, seed):
    rng = np.random.default_rng(seed)
    w = np.tril(rng.uniform(0.2, 1.0, (n, n))) * np.exp(
        -np.subtract.outer(np.arange(n), np.arange(n)) / 3
    )
    return w * 80.0 / w.sum()


def lin_plant():
    """ZOH-sampled 2nd-order mechanics with unit DC gain (D = 0)."""
    wn, z = 2 * np.pi * 900.0, 0.3
    a, b, c, d, _ = signal.cont2discrete(
        signal.tf2ss([wn**2], [1.0, 2 * z * wn, wn**2]), 1 / FS, method="zoh"
    )
    return a, b[:, 0], c[0], float(d[0, 0])


PREFILTER = signal.butter(2, 300.0, fs=FS, output="sos")
# a proper stand-in for Ĝ⁻¹F: lead-lag with unit DC gain
INVERSE = signal.zpk2sos([0.9], [0.6], 0.4 / 0.1)


def pi(kp, ki):
    return (np.array([[1.0]]), np.array([ki]), np.array([1.0]), kp)


def make(inner=False, anti_windup=True, kp=0.2, ki=0.02, feedback=True, ff=True, tracking=None):
    gamma = Preisach(weights(10, 0), U_MIN, U_MAX)
    model = Preisach(weights(10, 1), U_MIN, U_MAX)  # identified model ≠ true plant
    plant = Plant(gamma, StateSpaceFilter(*lin_plant()), U_MIN, U_MAX)
    ctl = CompositeController(
        prefilter=SosFilter(PREFILTER),
        inverse_filter=SosFilter(INVERSE) if ff else None,
        hysteresis_inverse=model.inverse() if ff else None,
        feedback=StateSpaceFilter(*pi(kp, ki), tracking=tracking) if feedback else None,
        u_min=U_MIN,
        u_max=U_MAX,
        inner=inner,
        anti_windup=anti_windup,
    )
    return plant, ctl, gamma, model


class RefSos:
    def __init__(self, sos):
        self.sos, self.zi = sos, np.zeros((len(sos), 2))

    def __call__(self, x):
        y, self.zi = signal.sosfilt(self.sos, [x], zi=self.zi)
        return y[0]


class RefSS:
    def __init__(self, a, b, c, d):
        self.a, self.b, self.c, self.d = map(np.asarray, (a, b, c, d))
        self.x = np.zeros(len(self.b))

    def peek(self, e):
        return float(self.c @ self.x + self.d * e)

    def advance(self, e):
        self.x = self.a @ self.x + self.b * e


def reference_loop(r, noise, preview, inner, anti_windup, kp, ki, gamma, model, tracking=None):
    """The same computation, one sample at a time in Python (scipy filters, numpy state space).

    tracking: K's anti-windup gain L (outer loop): x⁺ = A x + B e + L (u − raw) while clipped."""
    n = len(r)
    plant_lin = RefSS(*lin_plant())
    g = gamma.copy()
    f, ginv, k = RefSos(PREFILTER), RefSos(INVERSE), RefSS(*pi(kp, ki))
    hinv = model.inverse()
    hr = (U_MIN, U_MAX) if inner else (-np.inf, np.inf)
    ys, us, rfs = np.zeros(n), np.zeros(n), np.zeros(n)
    # the lead-in: r[0:preview] goes in before i = 0, with the noiseless y (not recorded)
    steps = [(r[j], 0.0, False) for j in range(min(preview, n))]
    steps += [(r[min(i + preview, n - 1)], noise[i], True) for i in range(n)]
    i = 0
    for rk, nk, recorded in steps:
        y = plant_lin.peek(0.0)
        rf, v = f(rk), ginv(rk)
        e = rf - (y + nk)
        fb = k.peek(e)
        raw = hinv.apply([v + fb])[0] if inner else hinv.apply([v])[0] + fb
        high, low = raw >= min(U_MAX, hr[1]), raw <= max(U_MIN, hr[0])
        if anti_windup and (high or low) and tracking is not None and not inner:
            k.advance(e)
            k.x = k.x + np.asarray(tracking) * (min(max(raw, U_MIN), U_MAX) - raw)
        elif anti_windup and (high or low):
            saved = k.x.copy()
            k.advance(e)
            nxt = k.peek(e)
            if (high and nxt > fb) or (low and nxt < fb):
                k.x = saved
        else:
            k.advance(e)
        u = min(max(raw, U_MIN), U_MAX)
        plant_lin.advance(g.apply([u])[0])
        if recorded:
            ys[i], us[i], rfs[i] = y, u, rf
            i += 1
    return ys, us, rfs


def reference_signal(n=1500):
    t = np.arange(n) / FS
    r = 40.0 + 20.0 * np.sign(np.sin(2 * np.pi * 40 * t))
    r[600:800] = 150.0  # beyond the travel: saturation and anti-windup
    return r


@pytest.mark.parametrize("inner", [False, True])
@pytest.mark.parametrize("anti_windup", [True, False])
@pytest.mark.parametrize("preview", [0, 4])
def test_closed_loop_matches_python_reference(inner, anti_windup, preview):
    r = reference_signal()
    noise = 0.01 * np.random.default_rng(0).standard_normal(len(r))
    plant, ctl, gamma, model = make(inner, anti_windup)
    y, u, rf = closed_loop(plant, ctl, r, noise, preview)
    ry, ru, rrf = reference_loop(r, noise, preview, inner, anti_windup, 0.2, 0.02, gamma, model)
    np.testing.assert_allclose(rf, rrf, rtol=0, atol=1e-9)
    np.testing.assert_allclose(u, ru, rtol=0, atol=1e-7)
    np.testing.assert_allclose(y, ry, rtol=0, atol=1e-7)
    assert np.any(u == U_MAX), "the run must reach saturation"
    assert np.all((u >= U_MIN) & (u <= U_MAX))


@pytest.mark.parametrize("inner", [False, True])
def test_tracking_anti_windup_matches_python_reference(inner):
    """A K with a tracking gain: tracked in the outer loop, conditional integration inside."""
    r = reference_signal()
    noise = 0.01 * np.random.default_rng(1).standard_normal(len(r))
    L = [0.3]
    plant, ctl, gamma, model = make(inner, True, tracking=L)
    y, u, _ = closed_loop(plant, ctl, r, noise, 4)
    ry, ru, _ = reference_loop(r, noise, 4, inner, True, 0.2, 0.02, gamma, model, tracking=L)
    np.testing.assert_allclose(u, ru, rtol=0, atol=1e-7)
    np.testing.assert_allclose(y, ry, rtol=0, atol=1e-7)
    assert np.any(u == U_MAX), "the run must reach saturation"
    if not inner:  # the tracked run differs from conditional integration
        _, uc, _ = reference_loop(r, noise, 4, inner, True, 0.2, 0.02, gamma, model)
        assert np.max(np.abs(u - uc)) > 1.0


def test_preview_removes_prefilter_lag():
    """With the reference known, preview = F's group delay aligns r_f with r."""
    t = np.arange(4000) / FS
    r = 40.0 + 10.0 * np.sin(2 * np.pi * 50 * t)
    _w, gd = signal.group_delay((*signal.sos2tf(PREFILTER),), w=[50.0], fs=FS)
    lag = round(gd[0])
    errs = []
    for preview in (0, lag):
        plant, ctl, *_ = make()
        _, _, rf = closed_loop(plant, ctl, r, np.zeros_like(r), preview)
        errs.append(np.sqrt(np.mean((rf[2000:] - r[2000:]) ** 2)))
    assert lag >= 2 and errs[1] < 0.2 * errs[0]


def test_matches_step_and_apply():
    r = reference_signal(400)
    _, a, *_ = make()
    _, b, *_ = make()
    y = 0.8 * r
    u_batch = a.apply(r, y)
    u_step = np.array([b.step(ri, yi) for ri, yi in zip(r, y)])
    np.testing.assert_array_equal(u_batch, u_step)


def settle_after_drop(anti_windup, tracking=None):
    n = 6000
    r = np.full(n, 40.0)
    r[:3000] = 300.0  # far beyond the reachable travel (~80 µm)
    plant, ctl, *_ = make(anti_windup=anti_windup, kp=0.3, ki=0.05, ff=False, tracking=tracking)
    y, u, _ = closed_loop(plant, ctl, r, np.zeros(n))
    assert np.all((u >= U_MIN) & (u <= U_MAX))
    bad = np.nonzero(np.abs(y[3000:] - 40.0) > 1.0)[0]
    return (bad[-1] + 1) if len(bad) else 0


def test_anti_windup_recovers_quickly():
    fast, slow = settle_after_drop(True), settle_after_drop(False)
    assert fast < 0.01 * FS, f"{fast} samples with anti-windup"
    assert slow > 5 * fast, f"without anti-windup {slow}, with {fast}"


def test_tracking_anti_windup_recovers_quickly():
    """The PI with the Riccati tracking gain of pms.design.antiwindup: no wind-up either."""
    from pms.design.antiwindup import tracking_gain

    L = tracking_gain(*pi(0.3, 0.05))
    tracked, slow = settle_after_drop(True, tracking=L), settle_after_drop(False)
    assert tracked < 0.01 * FS, f"{tracked} samples with tracking"
    assert slow > 5 * tracked, f"without anti-windup {slow}, with tracking {tracked}"


def test_tracking_gain_is_checked():
    A, B, C, D = pi(0.2, 0.02)
    f = StateSpaceFilter(A, B, C, D, tracking=[0.5])
    np.testing.assert_array_equal(f.tracking, [0.5])
    assert StateSpaceFilter(A, B, C, D).tracking is None
    assert f.copy().tracking is not None
    with pytest.raises(ValueError, match="tracking must have shape"):
        StateSpaceFilter(A, B, C, D, tracking=[0.5, 0.1])
    with pytest.raises(ValueError, match="tracking must be finite"):
        StateSpaceFilter(A, B, C, D, tracking=[np.nan])


def test_fault_holds_last_u_and_freezes_state():
    _, c, *_ = make()
    for ri in np.linspace(20, 60, 200):
        c.step(ri, 0.9 * ri)
    twin = c.copy()
    u_last = c.last_u
    assert c.step(np.nan, 30.0) == u_last
    assert c.step(30.0, np.inf) == u_last
    assert c.fault and not twin.fault
    r = np.linspace(60, 20, 100)
    np.testing.assert_array_equal(c.apply(r, 0.9 * r), twin.apply(r, 0.9 * r))
    assert c.fault, "sticky until reset"
    c.reset()
    assert not c.fault
    _, fresh, *_ = make()
    np.testing.assert_array_equal(c.apply(r, 0.5 * r), fresh.apply(r, 0.5 * r))


def test_absent_blocks():
    k = StateSpaceFilter(*pi(0.2, 0.02))
    fb = CompositeController(feedback=k, u_min=U_MIN, u_max=U_MAX)
    r, y = np.linspace(0, 50, 100), np.linspace(0, 40, 100)
    np.testing.assert_allclose(fb.apply(r, y), np.clip(k.copy().apply(r - y), U_MIN, U_MAX))
    model = Preisach(weights(10, 1), U_MIN, U_MAX)
    ff = CompositeController(hysteresis_inverse=model.inverse(), u_min=U_MIN, u_max=U_MAX)
    np.testing.assert_array_equal(ff.apply(r, y), model.inverse().apply(r))


@given(
    r=st.lists(st.floats(-1e5, 1e5), min_size=1, max_size=200),
    inner=st.booleans(),
    aw=st.booleans(),
    kp=st.floats(-50, 50),
    ki=st.floats(-5, 5),
)
@settings(max_examples=30, deadline=None)
def test_u_never_leaves_range(r, inner, aw, kp, ki):
    plant, ctl, *_ = make(inner, aw, kp, ki)
    r = np.asarray(r)
    noise = np.random.default_rng(0).standard_normal(len(r))
    _, u, _ = closed_loop(plant, ctl, r, noise)
    assert np.all(np.isfinite(u)) and np.all((u >= U_MIN) & (u <= U_MAX))


def test_copy_is_independent():
    plant, ctl, *_ = make()
    r = reference_signal(300)
    p2, c2 = plant.copy(), ctl.copy()
    out1 = closed_loop(plant, ctl, r, np.zeros_like(r))
    out2 = closed_loop(p2, c2, r, np.zeros_like(r))
    for a, b in zip(out1, out2):
        np.testing.assert_array_equal(a, b)
    # the loop continues from the advanced state; reset brings both back
    plant.reset()
    ctl.reset()
    for a, b in zip(closed_loop(plant, ctl, r, np.zeros_like(r)), out2):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize(
    "kwargs,exc,msg",
    [
        ({"u_min": 1.0, "u_max": 0.0}, ValueError, "u_min"),
        ({"u_min": np.nan, "u_max": 1.0}, ValueError, "finite"),
        ({"u_min": 0.0, "u_max": 1.0, "feedback": np.eye(1)}, TypeError, "feedback"),
        (
            {"u_min": 0.0, "u_max": 1.0, "hysteresis_inverse": SosFilter(PREFILTER)},
            TypeError,
            "Inverse",
        ),
    ],
)
def test_bad_controller(kwargs, exc, msg):
    with pytest.raises(exc, match=msg):
        CompositeController(**kwargs)


def test_bad_arrays_change_no_state():
    plant, ctl, *_ = make()
    r = reference_signal(200)
    closed_loop(plant, ctl, r, np.zeros_like(r))
    p2, c2 = plant.copy(), ctl.copy()
    bad_calls = [
        (lambda: closed_loop(plant, ctl, np.r_[r[:5], np.nan], np.zeros(6)), "finite"),
        (lambda: closed_loop(plant, ctl, r, np.zeros(3)), "same length"),
        (lambda: closed_loop(plant, ctl, r[None, :], np.zeros((1, len(r)))), "1-D"),
        (lambda: closed_loop(plant, ctl, r, np.zeros_like(r), -1), "preview"),
        (lambda: ctl.apply(r, r[:-1]), "same length"),
        (lambda: ctl.apply([np.inf], [0.0]), "finite"),
    ]
    for call, msg in bad_calls:
        with pytest.raises(ValueError, match=msg):
            call()
    assert not ctl.fault
    for a, b in zip(
        closed_loop(plant, ctl, r, np.zeros_like(r)), closed_loop(p2, c2, r, np.zeros_like(r))
    ):
        np.testing.assert_array_equal(a, b)


def test_plant_with_feedthrough_is_refused():
    gamma = Preisach(weights(10, 0), U_MIN, U_MAX)
    plant = Plant(gamma, SosFilter(PREFILTER), U_MIN, U_MAX)
    ctl = CompositeController(feedback=StateSpaceFilter(*pi(0.1, 0.01)), u_min=U_MIN, u_max=U_MAX)
    with pytest.raises(ValueError, match="D = 0"):
        closed_loop(plant, ctl, np.ones(10), np.zeros(10))


def test_strictly_proper_sos_plant_equals_statespace_plant():
    """A cascade with a b0 = 0 row closes the loop exactly like the same system in state space."""
    b, a = [0.0, 0.03, 0.02], [1.0, -1.6, 0.65]  # DC gain 1, one-sample delay kept
    # the same H(z) = (0.03 z + 0.02) / (z² − 1.6 z + 0.65) in controllable canonical form
    ss = ([[1.6, -0.65], [1.0, 0.0]], [1.0, 0.0], [0.03, 0.02], 0.0)
    gamma = Preisach(weights(10, 0), U_MIN, U_MAX)
    runs = []
    for lin in (SosFilter([b + a]), StateSpaceFilter(*ss)):
        plant = Plant(gamma, lin, U_MIN, U_MAX)
        assert plant.strictly_proper
        ctl = CompositeController(
            feedback=StateSpaceFilter(*pi(0.2, 0.02)), u_min=U_MIN, u_max=U_MAX
        )
        runs.append(closed_loop(plant, ctl, reference_signal(500), np.zeros(500)))
    for x, y in zip(*runs):
        np.testing.assert_allclose(x, y, rtol=0, atol=1e-9)
