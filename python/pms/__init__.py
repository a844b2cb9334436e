"""pms: modelling and H-infinity composite control of piezoelectric micro-displacement systems.

Units everywhere: displacement in µm, voltage in V, time in s; frequencies in Hz at the
user-facing API and rad/s inside transfer functions.
"""

from pms import _core
from pms._core import SosFilter, StateSpaceFilter
from pms.hysteresis import Preisach, PreisachInverse
from pms.composite import CompositeDesign, design_composite, design_pid_notch, simulate_closed_loop
from pms.experiments import reproduce

__version__ = _core.__version__

__all__ = [
    "CompositeDesign",
    "design_composite",
    "design_pid_notch",
    "reproduce",
    "simulate_closed_loop",
    "Preisach",
    "PreisachInverse",
    "SosFilter",
    "StateSpaceFilter",
    "__version__",
]
