"""The piezo loop's rank-one µ: a lower bound for every controller, and a controller from it.

With Δ_m = 0, the structure diag(Δ_u, Δ_P) of :func:`~pms.synthesis.piezo_plant` closes a
single SISO loop: every exogenous input reaches e_m through S, and every output is a multiple
of e_m or u = K e_m. So the closed loop M(jω) is rank one, and its µ is exact:

    µ(ω) = w_u |T| + c ‖[w1 S; w2 K S]‖,   c = ‖[1, wr, wn]‖,   T = k_h G K S.

That is at least the 2-norm ‖[c w1 S; c w2 K S; w_u T]‖. The µ of the full structure, Δ_m
included, is at least the µ of this sub-structure. Hence, for every stabilising K,

    max_ω µ(F_l(P, K)) ≥ γ_opt = inf_K ‖[c w1 S; c w2 K S; w_u T]‖∞,

the optimum of a mixed-sensitivity H∞ problem, which SB10AD brackets (:func:`pms.synthesis.hinf`).
If γ_opt ≥ 1, no controller of any order proves robust performance: the requirement is
infeasible, and the number says by how much. Below 1 the bound decides nothing; it only says
how far any K must stay from a design's µ.

The same identity gives a controller (:func:`rank_one_synthesis`). Covering Δ_u and Δ_m by one
block k_h (1 + W_c Δ_c), |W_c| ≥ w_u + (1 + w_u)|W_m| (as ``design_feedback`` does for its
synthesis plant), keeps the loop rank one, and by Cauchy–Schwarz (a + b ≤ √2 ‖[a; b]‖)

    µ_cover(ω) = |W_c T| + c ‖[w1 S; w2 K S]‖ ≤ √2 ‖[c w1 S; c w2 K S; W_c T]‖,

so the K of that one mixed-sensitivity H∞ problem has µ ≤ √2 γ on the cover, and the cover's µ
bounds the true structure's. Where D-K stalls (its first step is the full-block H∞ design, and
order-2 D-scales cannot follow a narrow reference weight), this K is often far better: on the
identified two_modes_disturbed bench, 600 Hz reference, D-K ended at µ 1.49; this K (γ 0.635)
proves µ 0.90 in one solve.
"""

from __future__ import annotations

import control
import numpy as np

from .hinf import as_statespace, hinf

__all__ = ["rank_one_synthesis", "robust_performance_lower_bound"]

#: relative width of the bracket on γ_opt; the bound returned is its lower end
_RTOL = 1e-3


def _ss(x, name: str) -> control.StateSpace:
    if np.isscalar(x):
        return control.ss([], [], [], [[float(x)]])
    s = as_statespace(x, name)
    if s.ninputs != 1 or s.noutputs != 1:
        raise ValueError(f"{name} must be SISO")
    return s


def robust_performance_lower_bound(G, k_h: float, w_u, w1, w2, wr: float, wn: float) -> float:
    """inf over every stabilising K of max_ω µ on ``piezo_plant(G, k_h, w_u, w1, w2, wr, wn,
    w_m=…)``'s structure (with or without a model error), from below (see the module doc):
    the lower end of SB10AD's bracket on γ_opt of [c·w1 S; c·w2 K S; w_u T], accurate to
    SB10AD's own accuracy. G, w1, w2 (and w_u if not a number) are continuous SISO systems;
    k_h > 0. Raises ValueError on bad input."""
    P = mixed_sensitivity_plant(G, k_h, w_u, w1, w2, wr, wn)
    return float(hinf(P, 1, 1, rtol=_RTOL).gamma_opt / (1.0 + _RTOL))


def rank_one_synthesis(G, k_h: float, w_T, w1, w2, wr: float, wn: float, **hinf_options):
    """The H∞ controller of [c·w1 S; c·w2 K S; w_T·T] (:func:`pms.synthesis.hinf`'s
    :class:`~pms.synthesis.hinf.HinfResult`; u = K·(r − y)): with w_T the weight of the one
    uncertainty block of the loop (w_u, or the cover W_c of Δ_u and Δ_m), its robust-performance
    µ on that structure is at most √2·γ (module doc). ``hinf_options`` go to ``hinf``. Raises
    ValueError on bad input."""
    return hinf(mixed_sensitivity_plant(G, k_h, w_T, w1, w2, wr, wn), 1, 1, **hinf_options)


def mixed_sensitivity_plant(G, k_h: float, w_T, w1, w2, wr: float, wn: float):
    """Inputs [d, u], outputs [c·w1 e, c·w2 u, w_T·k_h G u, e] with e = −d − k_h G u (so that
    from d: e = −S d, u = −K S d for u = K e), c = ‖[1, wr, wn]‖."""
    G = _ss(G, "G")
    if not (np.isfinite(k_h) and k_h > 0):
        raise ValueError(f"k_h must be a positive gain (µm/V), got {k_h}")
    for v, nm in ((wr, "wr"), (wn, "wn")):
        if not (np.isfinite(v) and v >= 0):
            raise ValueError(f"{nm} must be a finite number ≥ 0, got {v!r}")
    c = float(np.sqrt(1.0 + wr**2 + wn**2))
    blocks = [
        _named(k_h * G, "u", "yg", "G"),
        _named(_ss(w1, "w1") * c, "e", "z1", "W1"),
        _named(_ss(w2, "w2") * c, "u", "z2", "W2"),
        _named(_ss(w_T, "w_T"), "yg", "z3", "WT"),
        control.summing_junction(inputs=["-d", "-yg"], output="e", name="sum"),
    ]
    P = control.interconnect(blocks, inplist=["d", "u"], outlist=["z1", "z2", "z3", "e"])
    return control.ss(P.A, P.B, P.C, P.D)


def _named(sys, inp: str, out: str, name: str) -> control.StateSpace:
    s = control.ss(sys)
    return control.ss(s.A, s.B, s.C, s.D, inputs=inp, outputs=out, name=name)
