"""H∞ and µ-synthesis of the feedback controller (paper §4, §5.2).

python-control gives H∞ synthesis over SLICOT; the structured singular value and µ-synthesis
(D-K iteration) are ours, general for MIMO plants with several full complex blocks.

* :func:`hinf` — SB10AD with an explicit γ search, suboptimal at gamma_rel·γ_opt.
* :func:`mu_upper_bound` — D-scaling upper bound of µ for full complex (non-square) blocks.
* :func:`dk_iteration` — µ-synthesis; :func:`closed_loop_mu` — µ of F_l(P, K) on a grid.
* :func:`reduce` — fast-mode stripping + balanced truncation with slow/unstable modes kept.
* :func:`polish_controller` — fixed-order µ polish of a reduced SISO controller.
* :func:`design_feedback` — the piezo K_FB (feedback.py) on the generalised plant of
  interconnection.py, with the hysteresis sector of sector.py and the weights of weights.py.
* :func:`model_error_bound` — a stable minimum-phase W_m(s) bounding a relative model error;
  :func:`standin_model_error` the identified-like stand-in envelope used in development.
* :func:`robust_performance_lower_bound` — the least µ any controller can reach, and
  :func:`rank_one_synthesis` a controller with µ ≤ √2 γ from the same problem (bounds.py).
* :func:`to_discrete` — Tustin hand-off to the Rust ``SosFilter`` / ``StateSpaceFilter``.
"""

from .bounds import rank_one_synthesis, robust_performance_lower_bound
from .discrete import to_discrete
from .dk import DKResult, closed_loop_mu, dk_iteration, fit_scale, freqresp
from .feedback import ROBUST_DESIGNS, FeedbackDesign, design_feedback, robust_design_options
from .hinf import HinfResult, hinf, lft_lower
from .interconnection import PIEZO_BLOCKS, piezo_blocks, piezo_plant
from .model_error import design_G, design_model_error, model_error_bound, standin_model_error
from .mu import mu_upper_bound
from .polish import polish_controller
from .reduce import reduce
from .sector import HysteresisGain, hysteresis_gain
from .weights import paper_w1, paper_w1_rolloff, paper_w2, reference_weight

__all__ = [
    "PIEZO_BLOCKS",
    "ROBUST_DESIGNS",
    "DKResult",
    "FeedbackDesign",
    "HinfResult",
    "HysteresisGain",
    "closed_loop_mu",
    "design_G",
    "design_feedback",
    "design_model_error",
    "dk_iteration",
    "fit_scale",
    "freqresp",
    "hinf",
    "hysteresis_gain",
    "lft_lower",
    "model_error_bound",
    "mu_upper_bound",
    "paper_w1",
    "paper_w1_rolloff",
    "paper_w2",
    "piezo_blocks",
    "piezo_plant",
    "polish_controller",
    "rank_one_synthesis",
    "reduce",
    "reference_weight",
    "robust_design_options",
    "robust_performance_lower_bound",
    "standin_model_error",
    "to_discrete",
]
