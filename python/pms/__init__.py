"""pms: modelling and H-infinity composite control of piezoelectric micro-displacement systems.

Units everywhere: displacement in µm, voltage in V, time in s; frequencies in Hz at the
user-facing API and rad/s inside transfer functions.
"""

from pms import _core
from pms._core import SosFilter, StateSpaceFilter
from pms.hysteresis import Preisach, PreisachInverse

__version__ = _core.__version__

__all__ = [
    "Preisach",
    "PreisachInverse",
    "SosFilter",
    "StateSpaceFilter",
    "__version__",
]
