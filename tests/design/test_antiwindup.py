"""Observer-form anti-windup (pms.design.antiwindup) and design_composite(anti_windup="tracking")."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pms
import pytest
from pms import benches
from pms.design.antiwindup import tracking_gain, with_tracking
from pms.design.composite import design_composite
from pms.design.feedforward import design_feedforward
from pms.errors import DesignInfeasible, InvalidArgument
from pms.hysteresis import travel
from pms.paper.scenarios import SCENARIOS
from pms.simulate import bench_plant
from scipy import signal

FS = 20000.0


def _resonant_pi(f0=600.0, zeta=0.005):
    """A Tustin PI plus a lightly damped resonant term at f0: what a reference-aware K has."""
    w = 2 * np.pi * f0
    num = np.polyadd(np.polymul([0.2, 300.0], [1, 2 * zeta * w, w * w]), [0, 20 * zeta * w, 0, 0])
    den = np.polymul([1, 0], [1, 2 * zeta * w, w * w])
    A, B, C, D = signal.tf2ss(*signal.bilinear(num, den, fs=FS))
    return A, B, C, D


@pytest.mark.parametrize(
    "K",
    [
        (np.array([[1.0]]), np.array([1.0]), np.array([0.02]), 0.2),  # Tustin-free PI, D ≠ 0
        (np.array([[1.0]]), np.array([1.0]), np.array([0.05]), 0.0),  # pure integrator, D = 0
        _resonant_pi(),
        _resonant_pi(1500.0, 0.001),
    ],
    ids=["pi", "integrator", "resonant600", "resonant1500"],
)
def test_tracking_gain_makes_a_minus_lc_schur(K):
    A, B, C, D = K
    A = np.atleast_2d(A)
    L = tracking_gain(A, B, C, D)
    radius = np.max(np.abs(np.linalg.eigvals(A - np.outer(L, np.ravel(C)))))
    # the open K has poles on the unit circle (integrator) or at 1 − 1e-4; tracked they are
    # well inside: measured 0.905 (PI), 0.001 (integrator), 0.965 / 0.980 (resonant); the
    # bound 0.9995 is what a pole 2 Hz from z = 1 at 20 kHz would be
    assert radius < 0.9995, radius


def test_tracking_gain_refuses_an_undetectable_k():
    # an integrator whose state the output does not see: no gain can move its pole
    A, B, C = np.array([[1.0, 0.0], [0.0, 0.5]]), np.array([1.0, 1.0]), np.array([0.0, 1.0])
    with pytest.raises(DesignInfeasible, match="anti-windup tracking gain"):
        tracking_gain(A, B, C, 0.1)


def test_tracking_needs_the_outer_variant(model, paper_feedback):
    with pytest.raises(InvalidArgument, match="anti_windup='tracking' needs variant='outer'"):
        design_composite(
            model, FS, variant="inner", feedback_design=paper_feedback, anti_windup="tracking"
        )
    with pytest.raises(InvalidArgument, match="anti_windup must be"):
        design_composite(model, FS, feedback_design=paper_feedback, anti_windup="hold")
    c = design_composite(model, FS, feedback_design=paper_feedback, anti_windup="tracking")
    assert isinstance(c.feedback, pms.StateSpaceFilter) and c.feedback.tracking is not None
    assert c.core.anti_windup
    # the filter itself is the same K: tracking changes only what happens while clipped
    x = np.random.default_rng(0).normal(size=300)
    plain = design_composite(model, FS, feedback_design=paper_feedback)
    f = plain.feedback.copy()
    f.reset()
    g = c.feedback.copy()
    g.reset()
    np.testing.assert_allclose(g.apply(x), f.apply(x), rtol=1e-9, atol=1e-9)
    assert with_tracking(c.feedback).tracking is not None


def _loop_without_lead_in(stage, ctrl, r, n, seed=0):
    """The closed loop stepped from Python, the controller reading r[k + preview] from k = 0
    with no lead-in: its first input is a step from a zero history, which Ĝ⁻¹F turns into a
    rail-to-rail transient (what a hand-written loop that forgets the preview's lead-in does,
    or any start that saturates)."""
    plant = bench_plant(stage, FS)
    noise = np.random.default_rng(seed).normal(0.0, stage.noise_rms, r.size)
    ctrl.reset()
    y, u = np.empty(n), np.empty(n)
    for k in range(n):
        y[k] = plant.output
        u[k] = ctrl.step(r[min(k + ctrl.preview, r.size - 1)], y[k] + noise[k])
        plant.apply(np.array([u[k]]))
    return y, u


def _raised_cosine_lead_in(t):
    """The sine scenario's first lead-in (offset along a raised cosine in 10 ms, then the sine
    faded in over 10 ms): its jumps in r'' through Ĝ⁻¹F saturate u, a start that saturates."""
    rc = lambda t0, t1: 0.5 - 0.5 * np.cos(np.pi * np.clip((t - t0) / (t1 - t0), 0.0, 1.0))
    return 40.0 * rc(0.0, 0.010) + 10.0 * rc(0.010, 0.020) * np.sin(2 * np.pi * 600.0 * t)


def test_reference_aware_k_does_not_lock_at_a_limit(paper_feedback):
    """The 8-state 600 Hz D-K design (identified W_m) of paper_like, in the paper's outer loop.

    Started without a lead-in on the scenario's first (raised-cosine) start, u goes rail to
    rail in the first millisecond. Conditional
    integration froze the K's 600 Hz mode mid-swing and the loop locked at 120 V (40.5 µm RMS,
    measured); tracked, it settles as without anti-windup (0.026 µm measured).
    """
    K = pms.load(Path(__file__).parent / "data" / "k_ref600_locks.json")
    fb = dataclasses.replace(paper_feedback, K=K, k_h=0.5073668726639995)
    stage = benches.named()["paper_like"].stage
    sc = SCENARIOS["sine600"]
    n = round(sc.duration_s * FS)
    r = np.clip(_raised_cosine_lead_in(np.arange(n + 256) / FS), *travel(stage.hysteresis))
    ffd = design_feedforward(
        stage, FS, prefilter_hz=sc.prefilter_hz, reference_hz=600.0, harmonics=sc.harmonics
    )
    rms = {}
    for aw in (True, "tracking", False):
        c = design_composite(
            stage,
            FS,
            reference_hz=600.0,
            feedback_design=fb,
            feedforward_design=ffd,
            prefilter_hz=ffd.prefilter_hz,
            anti_windup=aw,
        )
        y, u = _loop_without_lead_in(stage, c, r, n)
        assert np.all((u >= stage.u_min) & (u <= stage.u_max))
        rms[aw] = float(np.sqrt(np.mean((r[:n] - y)[n // 2 :] ** 2)))
    assert rms[True] > 10.0, rms  # the lock this guards against (40.5 µm)
    # tracked: within 10 % of no anti-windup at all, and at the level measured (0.026)
    assert rms["tracking"] < 0.035 and rms["tracking"] < 1.1 * rms[False], rms
