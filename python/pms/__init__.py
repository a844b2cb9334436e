"""pms: modelling and H-infinity composite control of piezoelectric micro-displacement systems.

Units everywhere: displacement in µm, voltage in V, time in s; frequencies in Hz at the
user-facing API and rad/s inside transfer functions.
"""

from pms import _core, synthesis
from pms._core import CompositeController, Plant, SosFilter, StateSpaceFilter, closed_loop
from pms.composite import CompositeDesign, design_composite, design_pid_notch, simulate_closed_loop
from pms.discretize import discretize, feedforward_filters, group_delay_samples
from pms.experiments import reproduce
from pms.hysteresis import Preisach, PreisachInverse
from pms.identify import identify_model
from pms.io import load, save
from pms.plant import PMSModel
from pms.sweep import sweep  # the function shadows the submodule name: pms.sweep(fn, params)
from pms.synthesis import design_feedback, to_discrete

__version__ = _core.__version__

__all__ = [
    "CompositeController",
    "CompositeDesign",
    "PMSModel",
    "Plant",
    "Preisach",
    "PreisachInverse",
    "SosFilter",
    "StateSpaceFilter",
    "__version__",
    "closed_loop",
    "design_composite",
    "design_feedback",
    "design_pid_notch",
    "discretize",
    "feedforward_filters",
    "group_delay_samples",
    "identify_model",
    "load",
    "reproduce",
    "save",
    "simulate_closed_loop",
    "sweep",
    "synthesis",
    "to_discrete",
]
