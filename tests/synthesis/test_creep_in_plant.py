"""The creep is plant, not model error (issue 13: identified bench members with their own W_m).

Identification's W_m bounds |Ĝ/G − 1| relative to the whole identified model, creep included.
The synthesis used to design on G without the creep and convert W_m to that plant, which counted
the creep's whole slow gain change as model error: on delay_2_mode (W_m 0.52 % below 1 Hz) the
converted W_m was 29× the given one from 0.001 Hz to 1 kHz (the order-6 fit of creep + Padé
error flattened at 15 %), and the member's paper-weights design ended at µ 1.27 (peak at
0.007 Hz), not proven. With ``model_error_base="model"`` the creep is now in the synthesis plant
(``creep_in_plant``, default there) and only the Padé's error is added to W_m.
"""

from __future__ import annotations

import control
import numpy as np
import pms
import pytest
from pms.synthesis import design_feedback, freqresp
from pms.synthesis.model_error import delay_pade, design_G, design_model_error

#: the identification's W_m of delay_2_mode (bench_robust's identification, noise seeds 1001…)
W_M_DELAY_2_MODE = control.tf([7.6523e-09, 1.0588e-04, 5.2334e-03], [4.3328e-08, 1.6337e-02, 1.0])


@pytest.fixture(scope="module")
def member():
    return pms.benches.named()["delay_2_mode"].stage


def _g_exact(model, w):
    """G_c G_e G_v G_m · Padé from the parameters (no realisation)."""
    s = 1j * w
    g = model.gain / (model.tau * s + 1)
    for z, p in zip(model.creep_zeros, model.creep_poles):
        g = g * (s + z) / (s + p)
    for wn, z in [(model.amp_wn, model.amp_zeta), (model.mech_wn, model.mech_zeta)] + list(
        model.extra_modes
    ):
        g = g * wn**2 / (s * s + 2 * z * wn * s + wn**2)
    num, den = control.pade(model.delay, 2)
    return g * np.polyval(num, s) / np.polyval(den, s)


def test_design_G_with_creep_is_the_model_and_well_scaled(member):
    """design_G(creep=True) is G_c·G_e·G_v·G_m·Padé (to 1e-6 to 10 kHz, measured 1.5e-7), as
    scaled sections: ‖B‖ and ‖C‖ within 1e3…1e5 (the product polynomial's companion form has
    ‖B‖ 1e-4 against ‖C‖ 9e4)."""
    f = np.logspace(-3, 4, 300)
    G = design_G(member, creep=True)
    assert G.nstates == len(member.creep_zeros) + 1 + 2 * 3 + 2  # creep, RC, 3 modes, Padé
    g = freqresp(G, 2 * np.pi * f)[:, 0, 0]
    assert np.max(np.abs(g / _g_exact(member, 2 * np.pi * f) - 1)) < 1e-6
    for x in (G.B, G.C):
        assert 1e3 < np.linalg.norm(np.asarray(x)) < 1e5
    # without the delay: the Padé left out
    Gn = design_G(member, creep=True, delay=False)
    pade = freqresp(control.ss(delay_pade(member.delay)), 2 * np.pi * f)[:, 0, 0]
    gn = freqresp(Gn, 2 * np.pi * f)[:, 0, 0]
    assert np.max(np.abs(gn * pade / g - 1)) < 1e-6


def test_converted_w_m_counts_only_the_pade(member):
    """With the creep in the plant the converted W_m is the given one plus the Padé's error:
    within 1.3× of it from 0.001 Hz to 1 kHz (measured 1.23, the fit's price for the step to
    2 at ωτ = π; without the creep in the plant: 29×), and it bounds |r − 1| + |W_m|,
    r = e^{−sτ}/Padé, on 400 points to 1 MHz, a grid other than the fit's (measured: ≥ 1.000002×
    it; before r was taken from the factors, the ratio of two realisations' responses above
    100 kHz, where G is ~1e-20, left the fit 2–50 % under there)."""
    f = np.logspace(-3, 6, 400)
    w = 2 * np.pi * f
    wm = np.abs(freqresp(control.ss(W_M_DELAY_2_MODE), w)[:, 0, 0])
    wd = np.abs(freqresp(control.ss(design_model_error(member, W_M_DELAY_2_MODE, creep=True)), w))
    wd = wd[:, 0, 0]
    assert np.all(wd[f <= 1e3] <= 1.3 * wm[f <= 1e3])
    pade = freqresp(control.ss(delay_pade(member.delay)), w)[:, 0, 0]
    env = np.abs(np.exp(-1j * w * member.delay) / pade - 1) + wm
    assert np.all(wd >= env * (1 - 1e-6))
    # the old conversion, for the record of what it did
    old = np.abs(freqresp(control.ss(design_model_error(member, W_M_DELAY_2_MODE)), w))[:, 0, 0]
    assert np.all(old[f <= 1] > 10 * wm[f <= 1])


def test_no_delay_and_creep_in_the_plant_keeps_w_m_itself():
    m = pms.PMSModel.paper()
    Wd = design_model_error(m, W_M_DELAY_2_MODE, creep=True)
    w = 2 * np.pi * np.logspace(-3, 6, 50)
    a = freqresp(control.ss(Wd), w)[:, 0, 0]
    b = freqresp(control.ss(W_M_DELAY_2_MODE), w)[:, 0, 0]
    assert np.allclose(a, b, rtol=1e-9)


def test_creep_in_plant_bad_value_is_refused(member):
    with pytest.raises(ValueError, match="creep_in_plant"):
        design_feedback(member, model_error=W_M_DELAY_2_MODE, creep_in_plant="yes")


def test_synthesis_creep_bad_values_are_refused(member):
    for bad in ((), ("yes",), True):
        with pytest.raises(ValueError, match="synthesis_creep"):
            design_feedback(
                member, model_error=W_M_DELAY_2_MODE, model_error_base="model", synthesis_creep=bad
            )
    with pytest.raises(ValueError, match="synthesis_creep needs a model_error"):
        design_feedback(member, synthesis_creep=(False,))
    with pytest.raises(ValueError, match="model_error_base='model'"):
        design_feedback(
            member, model_error=W_M_DELAY_2_MODE, creep_in_plant=True, synthesis_creep=(False,)
        )
