"""pms.lti.loop_margins on loops whose polynomials overflow (python-control's margins fail)."""

import control
import numpy as np
import pms
import pytest
from pms.lti.analysis import loop_margins


@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # python-control's overflow on the way
def test_high_order_loop_margins_match_the_low_order_loop():
    """K in series with 30 pole-zero pairs that cancel to 1e-9 (0.16 Hz – 160 kHz): the same
    loop, 31 controller states. python-control's margins (roots of L's polynomials) fail on
    it; loop_margins answers from the state space on a dense grid and matches the low-order
    loop's exact margins (measured: gm to 1.4e-5, pm to 0.008°, crossover to 7e-5; the grid's
    spacing is 0.1 %, so a crossing is off by at most half of that)."""
    G = pms.PMSModel.paper().G()
    K = control.tf([3.0, 3.0 * 2 * np.pi * 50], [1.0, 1e-3])
    K_hi = control.ss(K)
    for a in np.logspace(0, 6, 30):
        K_hi = K_hi * control.ss(control.tf([1.0, a], [1.0, a * (1 + 1e-9)]))
    with pytest.raises(np.linalg.LinAlgError):
        control.stability_margins(control.ss(0.5 * control.ss(G) * K_hi), returnall=False)
    lo, hi = loop_margins(G, K, 0.5), loop_margins(G, K_hi, 0.5)
    assert hi["stable"] == lo["stable"]
    assert hi["gm"] == pytest.approx(lo["gm"], rel=2e-4)
    assert hi["pm"] == pytest.approx(lo["pm"], abs=0.05)
    assert hi["crossover_hz"] == pytest.approx(lo["crossover_hz"], rel=5e-4)
    assert hi["S_20hz"] == pytest.approx(lo["S_20hz"], rel=1e-6)
