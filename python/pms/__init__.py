"""pms: modelling and H-infinity composite control of piezoelectric micro-displacement systems.

Units everywhere: displacement in µm, voltage in V, time in s; frequencies in Hz at the
user-facing API and rad/s inside transfer functions.
"""

from pms import _core
from pms._core import CompositeController, Plant, SosFilter, StateSpaceFilter, closed_loop
from pms.hysteresis import Preisach, PreisachInverse
from pms.sweep import sweep  # the function shadows the submodule name: pms.sweep(fn, params)

__version__ = _core.__version__

__all__ = [
    "CompositeController",
    "Plant",
    "Preisach",
    "PreisachInverse",
    "SosFilter",
    "StateSpaceFilter",
    "__version__",
    "closed_loop",
    "sweep",
]
