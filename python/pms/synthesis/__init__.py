"""H∞ and µ-synthesis of the feedback controller (paper §4, §5.2).

python-control gives H∞ synthesis over SLICOT; the structured singular value and µ-synthesis
(D-K iteration) are ours, general for MIMO plants with several full complex blocks.
"""

from .dk import DKResult, closed_loop_mu, dk_iteration, fit_scale, freqresp
from .hinf import HinfResult, hinf, lft_lower
from .mu import mu_upper_bound

__all__ = [
    "DKResult",
    "HinfResult",
    "closed_loop_mu",
    "dk_iteration",
    "fit_scale",
    "freqresp",
    "hinf",
    "lft_lower",
    "mu_upper_bound",
]
