"""H∞ and µ-synthesis of the feedback controller (paper §4, §5.2).

python-control gives H∞ synthesis over SLICOT; the structured singular value and µ-synthesis
(D-K iteration) are ours, general for MIMO plants with several full complex blocks.

* :func:`hinf` — SB10AD with an explicit γ search, suboptimal at gamma_rel·γ_opt.
* :func:`mu_upper_bound` — D-scaling upper bound of µ for full complex (non-square) blocks.
* :func:`dk_iteration` — µ-synthesis; :func:`closed_loop_mu` — µ of F_l(P, K) on a grid.
* :func:`reduce` — fast-mode stripping + balanced truncation with slow/unstable modes kept.
* :func:`polish_controller` — fixed-order µ polish of a reduced SISO controller.
* :func:`design_feedback` — the piezo K_FB; :func:`paper_eq27_check` — the paper's eq. (27).
* :func:`to_discrete` — Tustin hand-off to the Rust ``SosFilter`` / ``StateSpaceFilter``.
"""

from .discrete import to_discrete
from .dk import DKResult, closed_loop_mu, dk_iteration, fit_scale, freqresp
from .hinf import HinfResult, hinf, lft_lower
from .mu import mu_upper_bound
from .piezo import (
    PIEZO_BLOCKS,
    FeedbackDesign,
    HysteresisGain,
    design_feedback,
    hysteresis_gain,
    loop_margins,
    paper_eq27_check,
    paper_eq27_controller,
    piezo_plant,
)
from .polish import polish_controller
from .reduce import reduce

__all__ = [
    "PIEZO_BLOCKS",
    "DKResult",
    "FeedbackDesign",
    "HinfResult",
    "HysteresisGain",
    "closed_loop_mu",
    "design_feedback",
    "dk_iteration",
    "fit_scale",
    "freqresp",
    "hinf",
    "hysteresis_gain",
    "lft_lower",
    "loop_margins",
    "mu_upper_bound",
    "paper_eq27_check",
    "paper_eq27_controller",
    "piezo_plant",
    "polish_controller",
    "reduce",
    "to_discrete",
]
