"""Rejection of output tones by resonant terms in the feedback (pms.design.tones): the
sensitivity at the tones, what it costs elsewhere, the sampled loop, the Rust loop on a bench
with floor vibration, and bad input."""

from __future__ import annotations

import numpy as np
import pytest
from pms.benches import Bench, Disturbance
from pms.design.composite import design_composite
from pms.design.feedforward import design_feedforward
from pms.design.tones import tone_rejection
from pms.errors import DesignInfeasible, InvalidArgument
from pms.paper.scenarios import default_bench
from pms.simulate import simulate_closed_loop

FS = 20000.0
TONES = (73.0, 120.0)


@pytest.fixture(scope="module")
def ff(model):
    return design_feedforward(model, FS, prefilter_hz=200.0)


@pytest.fixture(scope="module")
def vibrating_bench():
    """The paper bench with 0.2 µm at 120 Hz and 0.05 µm at 73 Hz of floor vibration."""
    b = default_bench()
    return Bench(
        "vibrating",
        b,
        disturbance=Disturbance(
            vibration_um=0.2, vibration_hz=120.0, vibration2_um=0.05, vibration2_hz=73.0
        ),
        seed=7,
    )


def test_sensitivity_at_the_tones_and_its_cost(model, paper_feedback):
    rej = tone_rejection(
        paper_feedback.k_h * model.G(), paper_feedback.K, TONES, fs=FS, prewarp_hz=20.0
    )
    # before: the paper-weight loop passes the tones almost whole
    assert min(rej.S_before) > 0.2
    # after: ζω/β with ζ = 1e-3, β = 2π·f/6: 0.006; measured ≤ 0.006 (bound 0.012)
    assert max(rej.S_after) < 0.012
    # the peak of |S| grew by no more than the 25 % the design allows
    assert rej.S_peak[1] <= 1.25 * rej.S_peak[0] + 1e-12
    # the continuous S of the augmented K is what the design reports
    ctrl_S = np.abs(1 / (1 + paper_feedback.k_h * _fr(model.G(), TONES) * _fr(rej.K, TONES)))
    np.testing.assert_allclose(ctrl_S, rej.S_after, rtol=1e-9)


def _fr(sys, f):
    from pms.lti.analysis import freqresp_hz

    return freqresp_hz(sys, list(f))


def _run(model, paper_feedback, ff, bench, variant, tones):
    """RMS of F r − y over the second half of a 20 Hz, ±15 µm sine, and its spectrum (µm)."""
    n = round(0.6 * FS)
    t = np.arange(n + 256) / FS
    r = 40.0 + 15.0 * np.sin(2 * np.pi * 20.0 * t)
    ctrl = design_composite(
        model,
        FS,
        variant=variant,
        feedback_design=paper_feedback,
        feedforward_design=ff,
        prefilter_hz=200.0,
        reject_tones_hz=tones,
    )
    if tones is not None:
        s = ctrl.summary()
        assert s["discrete_stable_over_sector"], s["discrete_max_pole_radius"]
        assert s["tones_rejected_hz"] == list(TONES)
    res = simulate_closed_loop(bench, ctrl, r, FS, noise=False).head(n)
    assert np.all((res.u >= model.u_min) & (res.u <= model.u_max))
    e = res.r_f[n // 2 :] - res.y[n // 2 :]
    line = 2 * np.abs(np.fft.rfft(e)) / e.size  # 0.3 s: lines every 3.33 Hz, on 20/80/120/160
    f = np.fft.rfftfreq(e.size, 1 / FS)
    return float(np.sqrt(np.mean(e**2))), {round(x): a for x, a in zip(f, line, strict=True)}


def test_inner_loop_rejects_the_vibration(model, paper_feedback, ff, vibrating_bench):
    """Feedback inside Γ̂⁻¹: the sampled resonances (predistorted Tustin) land on the tones
    and the error falls to what it is without vibration."""
    before, _ = _run(model, paper_feedback, ff, vibrating_bench, "inner", None)
    after, _ = _run(model, paper_feedback, ff, vibrating_bench, "inner", TONES)
    # measured 0.084 → 0.0057 µm (0.0056 without any vibration): bound 0.1×
    assert before > 0.06
    assert after < 0.1 * before


def test_outer_loop_rejects_the_tone_and_its_sidebands_through_the_inner_path(
    model, paper_feedback, ff, vibrating_bench
):
    """The paper's outer loop keeps K in volts after Γ̂⁻¹; the resonant terms run as the inner
    feedback R into Γ̂⁻¹'s target. A cancelling voltage added after Γ̂⁻¹ would meet Γ's local
    slope, which the 20 Hz scan modulates at 40 Hz, and leave sidebands at 120 ± 40 Hz
    (measured 0.021 / 0.044 µm when the tones were part of the outer K); through Γ̂⁻¹ they go."""
    rms0, before = _run(model, paper_feedback, ff, vibrating_bench, "outer", None)
    rms1, after = _run(model, paper_feedback, ff, vibrating_bench, "outer", TONES)
    # measured: RMS 0.1055 → 0.0091 µm; 120 Hz 0.133 → 0.0014, 80 / 160 Hz 0.0009 / 0.0008
    assert before[120] > 0.1
    assert after[120] < 0.003
    assert max(after[80], after[160]) < 0.003
    assert rms1 < 0.15 * rms0


def test_design_reports_what_it_cannot_do(model, paper_feedback):
    with pytest.raises(DesignInfeasible, match="peak of"):
        tone_rejection(
            paper_feedback.k_h * model.G(),
            paper_feedback.K,
            TONES,
            fs=FS,
            prewarp_hz=20.0,
            max_peak_growth=0.5,  # asks the resonances to halve the peak: they cannot
        )


@pytest.mark.parametrize(
    ("tones", "kw", "match"),
    [
        ((), {}, "empty"),
        ((float("nan"),), {}, "fs/2"),
        ((12000.0,), {}, "fs/2"),
        ((100.0, 105.0), {}, "closer than"),
        ((100.0,), {"bandwidth_hz": 60.0}, "bandwidth"),
        ((100.0,), {"bandwidth_hz": -1.0}, "bandwidth"),
        ((100.0,), {"max_peak_growth": 0.0}, "max_peak_growth"),
        ((100.0,), {"max_peak_growth": float("nan")}, "max_peak_growth"),
    ],
)
def test_bad_tones(model, paper_feedback, tones, kw, match):
    with pytest.raises(InvalidArgument, match=match):
        tone_rejection(
            paper_feedback.k_h * model.G(), paper_feedback.K, tones, fs=FS, prewarp_hz=20.0, **kw
        )


def test_tones_need_a_feedback(model, ff):
    with pytest.raises(InvalidArgument, match="needs a feedback"):
        design_composite(
            model,
            FS,
            feedback=None,
            feedforward_design=ff,
            prefilter_hz=200.0,
            reject_tones_hz=[120.0],
        )
