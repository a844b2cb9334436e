"""Identification of the whole PMS model from bench data (paper §5.1).

* :mod:`pms.identify.signals` — the experiments to play (step, multisine, reversals).
* :func:`linear` — frequency-response estimate and structured fit of (τ, ω_a, ξ_a, ω_m, ξ_m, k).
* :func:`creep` — the zero/pole pairs of eq. 13 from a long step.
* :func:`preisach` — Preisach weights by non-negative least squares with a smoothness penalty.
* :mod:`pms.identify.density` — the density basis of the identified Γ̂: a fine uniform grid
  (200 cells) whose weights are a few hundred non-negative hat functions, fine near the
  diagonal.
* :func:`identify_model` — all of it on a bench (any callable ``run(u) -> y``), in order.
* :mod:`pms.identify.joint` — the linear part (delay, modes) fitted jointly with Γ̂ on
  operating-kind data, and the uncertainty bound W_m; :mod:`pms.identify.disturbance`.
* :mod:`pms.identify.csvio` — recorded CSV in, model JSON out; ``pms identify`` on the CLI.

Every fit returns its error on held-out data (another signal than the one it was fitted on).
"""

from pms.identify import density, disturbance, joint, signals
from pms.identify.creep import CreepFit, creep
from pms.identify.linear import FrequencyResponse, LinearFit, frequency_response, linear
from pms.identify.model import (
    Identification,
    Plan,
    fit_recording,
    identification_plan,
    identify,
    identify_model,
)
from pms.identify.preisach import PreisachFit, nrmse, preisach

__all__ = [
    "CreepFit",
    "FrequencyResponse",
    "Identification",
    "LinearFit",
    "Plan",
    "PreisachFit",
    "creep",
    "density",
    "disturbance",
    "fit_recording",
    "frequency_response",
    "identification_plan",
    "identify",
    "identify_model",
    "joint",
    "linear",
    "nrmse",
    "preisach",
    "signals",
]
