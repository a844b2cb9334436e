"""The integral action's pole mirrored out of the right half plane (design_feedback)."""

from __future__ import annotations

import control
import numpy as np
from pms.synthesis.feedback import _mirror_slow_unstable_poles


def test_slow_unstable_pole_is_mirrored_and_nothing_else_moves():
    """A K with its integrator approximant at +2e-4 rad/s (as a reduction left it on the
    identified paper bench) gets it at −2e-4; the other poles stay to 1e-9 relative, and the
    response above the grid's floor (6.3e-3 rad/s) moves by < 4 % in gain at the floor and by
    the pole factor's 2p/ω from 1 rad/s up."""
    num = np.polymul([1.0, 300.0], [1.0, 50.0, 4e6])
    den = np.polymul(np.polymul([1.0, -2e-4], [1.0, 100.0]), [1.0, 10.0, 2.5e7])
    K = control.ss(control.tf(3e4 * num, den))
    K2, moved = _mirror_slow_unstable_poles(K, 2 * np.pi * 1e-3)
    assert len(moved) == 1 and abs(moved[0] - 2e-4) < 1e-10
    p = np.sort_complex(np.linalg.eigvals(K2.A))
    want = np.sort_complex(np.r_[np.roots(den)[np.abs(np.roots(den)) > 1e-3], -2e-4])
    # (the slow pole to 4e-12 absolute: eps · ‖A‖ with ‖A‖ ≈ 2.5e7)
    np.testing.assert_allclose(p, want, rtol=1e-9, atol=1e-10)
    w = np.array([2 * np.pi * 1e-3, 1.0, 100.0, 5000.0])
    h1 = np.array([complex(K(1j * x)) for x in w])
    h2 = np.array([complex(K2(1j * x)) for x in w])
    assert abs(abs(h2[0] / h1[0]) - 1) < 0.04
    # (s + p)/(s − p) at ω ≫ p: a relative change of 2p/ω (4e-4 at 1 rad/s), margin 1.5×
    assert np.all(np.abs(h2[1:] / h1[1:] - 1) <= 1.5 * 2 * 2e-4 / w[1:])
    # a stable K comes back unchanged
    K3, moved3 = _mirror_slow_unstable_poles(K2, 2 * np.pi * 1e-3)
    assert moved3 == [] and K3 is K2


def test_to_discrete_takes_poles_near_one_from_the_eigenvalues():
    """A 7-state K from pms reproduce --model-error (identified paper bench, ref 20 Hz): its
    Tustin poles at 20 kHz reach 0.99999995 and 0.99669, and scipy's ss2zpk (polynomial
    roots) put one at 1.0000015, which the Rust filter refused as unstable. to_discrete now
    builds it, with poles equal to A_d's eigenvalues to 1e-9."""
    from pathlib import Path

    import pms
    from pms.synthesis.discrete import to_discrete

    K = pms.load(Path(__file__).parent / "data" / "k_poles_near_one.json")
    f = to_discrete(K, 20000.0, method="tustin", prewarp_hz=20.0)
    sos = np.asarray(f.sos)
    poles = np.concatenate([np.roots(r[3:]) for r in sos])
    poles = poles[np.abs(poles) > 1e-12]
    Kd = control.sample_system(K, 1 / 20000.0, method="tustin", prewarp_frequency=2 * np.pi * 20)
    eig = np.linalg.eigvals(Kd.A)
    assert np.max(np.abs(poles)) < 1
    np.testing.assert_allclose(np.sort(np.abs(poles)), np.sort(np.abs(eig)), atol=1e-9)
