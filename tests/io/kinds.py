"""One object of each kind pms.save writes, shared by the file and the pickle tests.

Values chosen to be awkward for a text format: decimal forms that are long (0.1 + 0.2, thirds),
a subnormal weight, a bound that is not a round number.
"""

from __future__ import annotations

import numpy as np
from pms import CompositeController, Plant, Preisach, SosFilter, StateSpaceFilter
from scipy import signal

FS = 20000.0


def bits(a) -> bytes:
    return np.ascontiguousarray(np.asarray(a, dtype=np.float64)).tobytes()


def tricky_weights(n: int, seed: int) -> np.ndarray:
    """Weights whose decimal forms are long (0.1 + 0.2, thirds, subnormals)."""
    rng = np.random.default_rng(seed)
    w = np.tril(rng.uniform(0.0, 1.0, (n, n))) / 3.0
    w[0, 0] = 0.1 + 0.2
    w[-1, 0] = 5e-324  # the smallest subnormal
    return w


def preisach(interp="linear", n=7, offset=-1.0 / 3.0):
    return Preisach(tricky_weights(n, 1), -20.0, 120.0 + 1e-13, offset=offset, interpolation=interp)


def sos():
    return SosFilter(signal.butter(4, 317.0, fs=FS, output="sos"))


def ss():
    a, b, c, d, _ = signal.cont2discrete(
        signal.tf2ss([1.0], [1.0, 2 * 0.3 * 5000.0, 5000.0**2]), 1 / FS, method="zoh"
    )
    return StateSpaceFilter(a, b, c, d)


def ss_tracked():
    """A state-space feedback carrying an anti-windup tracking gain (awkward decimals)."""
    return StateSpaceFilter(
        [[1.0, 0.0], [0.1 + 0.2, 0.5]],
        [0.05, 1.0 / 3.0],
        [1.0, 2.0 / 3.0],
        0.3,
        tracking=[0.1 + 0.2, -1.0 / 7.0],
    )


def plant():
    return Plant(preisach(), ss(), -20.0, 120.0)


def controller(**kw):
    args = {
        "prefilter": sos(),
        "inverse_filter": SosFilter(signal.zpk2sos([0.9], [0.6], 4.0)),
        "hysteresis_inverse": preisach().inverse(),
        "feedback": StateSpaceFilter([[1.0]], [0.05], [1.0], 0.3),
        "u_min": -20.0,
        "u_max": 120.0,
        "inner": True,
        "anti_windup": False,
    }
    args.update(kw)
    return CompositeController(**args)
