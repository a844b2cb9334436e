"""The composite controller: the Rust loop against a pure-Python step-by-step reference, the
baseline's margins, the sensitivity claims and bad input."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal as sg

import pms
from pms import composite as C

FS = 20000.0


@pytest.fixture(scope="module")
def model():
    return pms.PMSModel.paper()


@pytest.fixture(scope="module")
def bench():
    from pms.experiments import default_bench

    return default_bench()


@pytest.fixture(scope="module")
def paper_feedback(model):
    from pms import synthesis

    return synthesis.design_feedback(model, method="mixsyn")


@pytest.fixture(scope="module")
def ff(model):
    return pms.discretize.feedforward_filters(model.G(), FS, prefilter_hz=250.0)


@pytest.fixture()
def composite(model, paper_feedback, ff):
    return C.design_composite(
        model, FS, feedback_design=paper_feedback, feedforward_design=ff, prefilter_hz=250.0
    )


# ----------------------------------------------------------------------------------------------
# pure-Python reference of the loop: scipy filters stepped one sample at a time and the
# Preisach objects, the same equations as the Rust controller and plant.


class _Sos:
    """A biquad cascade stepped sample by sample with scipy (direct form II transposed)."""

    def __init__(self, sos: np.ndarray):
        self.sos = np.asarray(sos, dtype=float)
        self.zi = np.zeros((self.sos.shape[0], 2))

    def step(self, x: float) -> float:
        y, self.zi = sg.sosfilt(self.sos, np.array([x]), zi=self.zi)
        return float(y[0])


def _reference_loop(bench, ctrl, r, noise):
    """y, u, r_f of the composite loop, one sample at a time in Python."""
    lin = bench.discrete_plant(FS)
    plant_h = bench.hysteresis.copy()
    plant_h.reset()
    plant_g = _Sos(lin[1].sos if isinstance(lin, tuple) else lin.linear.sos)
    F = _Sos(ctrl.prefilter.sos)
    Gi = _Sos(ctrl.inverse.sos) if ctrl.inverse is not None else None
    Hi = ctrl.model.hysteresis.inverse() if ctrl.inverse is not None else None
    K = _Sos(ctrl.feedback.sos) if ctrl.feedback is not None else None
    n = r.size
    y = np.zeros(n)
    u = np.zeros(n)
    rf = np.zeros(n)
    y_now = plant_g.step(float(plant_h.apply(np.array([bench.u_min]))[0])) * 0.0
    plant_h.reset()
    plant_g = _Sos(plant_g.sos)
    y_now = 0.0
    for k in range(n):
        rk = r[min(k + ctrl.preview, n - 1)]
        rf[k] = F.step(rk)
        e = rf[k] - (y_now + noise[k])
        ufb = K.step(e) if K is not None else 0.0
        if Gi is not None:
            v = Gi.step(rf[k])
            if ctrl.variant == "inner":
                uk = float(Hi.apply(np.array([v + ufb]))[0])
            else:
                uk = float(Hi.apply(np.array([v]))[0]) + ufb
        else:
            uk = ufb
        uk = min(max(uk, bench.u_min), bench.u_max)
        u[k] = uk
        y[k] = y_now
        y_now = plant_g.step(float(plant_h.apply(np.array([uk]))[0]))
    return y, u, rf
