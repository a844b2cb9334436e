"""The piezo feedback design (paper §4.1, §5.2): ``design_feedback``.

H∞ (one SLICOT solve) or µ (D-K iteration) synthesis on the generalised plant of
:mod:`pms.synthesis.interconnection`, with the hysteresis as the gain sector of
:mod:`pms.synthesis.sector` and the weights of :mod:`pms.synthesis.weights`; then reduction to
``order`` states, a fixed-order polish, and the checks that robust stability and performance
survived (reported in :class:`FeedbackDesign`).
"""

from __future__ import annotations

import time
from dataclasses import MISSING, dataclass, field, fields, replace

import control
import numpy as np

from pms.errors import DesignInfeasible
from pms.lti.analysis import loop_margins

from .bounds import rank_one_synthesis
from .dk import check_omega, closed_loop_mu, dk_iteration, freqresp
from .hinf import as_statespace, hinf, lft_lower
from .interconnection import PIEZO_BLOCKS, piezo_blocks, piezo_plant
from .model_error import (
    delay_pade,
    design_G,
    design_model_error,
    fast_pade,
    model_error_bound,
)
from .mu import mu_upper_bound
from .polish import polish_controller, polish_statespace
from .reduce import reduce, reduce_weighted
from .sector import HysteresisGain, hysteresis_gain
from .weights import paper_w1, paper_w1_rolloff, paper_w2, reference_weight

__all__ = ["ROBUST_DESIGNS", "FeedbackDesign", "design_feedback", "robust_design_options"]


#: The settings that prove robust performance with a model error W_m (benches/bench_robust.py
#: ``DESIGNS``; on the identified paper bench with its own W_m, ``model_error_base="model"``:
#: proof µ 0.85 / 0.79 / 0.90), by reference frequency (None: the paper's weights). Every one
#: uses w1 = ``paper_w1_rolloff(100)``, the polish on the true three-block structure, and
#: K_full where the reduction is what fails (``full_order_fallback``).
_ROBUST_COMMON: dict = {
    "structure_polish": True,
    "synthesis_creep": (True, False),
    "full_order_fallback": True,
}
#: when D-K does not prove the requested order: the rank-one mixed-sensitivity controller
#: (``method="rank_one"``, µ ≤ √2 γ; identified two_modes_disturbed, paper weights: D-K's
#: 4-state reductions µ 1.72, this one proves 4 states at 0.972; 600 Hz: D-K µ 1.48, this 0.932)
_RANK_ONE_RETRY: dict = {"method": "rank_one"}
#: the reference-aware designs add a resonant term to w1 and iterate D-K on order-2 D-scales
_ROBUST_REFERENCE: dict = {
    **_ROBUST_COMMON,
    "d_orders": (2,),
    "max_iter": 10,
    "dk_options": {"patience": 3},
    # when that D-K does not prove, D-K on order-4 D-scales (identified delay_2_mode, 600 Hz:
    # µ 1.532 → 0.9685, 8 states), then the rank-one controller (two_modes_disturbed, 600 Hz),
    # then the paper-weights design with a resonator at the reference (``reference_addon``;
    # delay_2_mode 20 Hz: µ 1.195 → 0.9425, 6 states)
    "retry": [
        {"d_orders": (4,), "max_iter": 12, "dk_options": {"patience": 4}},
        _RANK_ONE_RETRY,
    ],
    "reference_addon": {"order": 4, **_ROBUST_COMMON},
}
ROBUST_DESIGNS: dict = {
    None: {"order": 4, **_ROBUST_COMMON, "retry": [_RANK_ONE_RETRY]},
    # orders: the smallest that prove µ < 1 on the identified paper bench and narrow_density,
    # each with its own W_m (benches/bench_robust.py --identified paper,narrow_density --order N;
    # proof µ, paper bench 20 Hz: 4 states 1.470, 5 0.756, 6 0.756, 7 0.668; 600 Hz: 4 1.047,
    # 5 1.047, 6 0.753, 8 0.767; narrow_density 20 Hz: 5 0.874; 600 Hz: 6 1.378, 7 1.378,
    # 8 0.861 — its D-K stalls at 1.38 below 8 states)
    20.0: {
        "reference_gain": 25.0,
        "reference_zeta": 0.002,
        "order": 5,
        **_ROBUST_REFERENCE,
        # last, the rank-one controller with 8 states (identified two_modes_disturbed: no
        # 5-state reduction is proven, D-K's 7.1, rank-one's 1.75, 6 states 51.7; 8 states
        # prove µ 0.871 where K_full needs 25)
        "retry": [*_ROBUST_REFERENCE["retry"], {**_RANK_ONE_RETRY, "order": 8}],
    },
    600.0: {"reference_gain": 20.0, "reference_zeta": 0.001, "order": 8, **_ROBUST_REFERENCE},
}


def robust_design_options(reference_hz: float | None = None) -> dict:
    """``design_feedback`` keywords of the robust design for ``reference_hz`` (None, 20 or 600
    Hz; see :data:`ROBUST_DESIGNS`), ``w1`` and ``reference_hz`` included; add ``model_error``
    (and ``model_error_base="model"`` for an identification's W_m)."""
    key = None if reference_hz is None else float(reference_hz)
    if key not in ROBUST_DESIGNS:
        raise ValueError(
            f"no robust design for reference_hz = {reference_hz!r}; there are "
            f"{sorted(k for k in ROBUST_DESIGNS if k is not None)} Hz and None"
        )
    opts = {
        k: dict(v) if isinstance(v, dict) else [dict(x) for x in v] if isinstance(v, list) else v
        for k, v in ROBUST_DESIGNS[key].items()
    }
    opts["w1"] = paper_w1_rolloff(100.0)
    if key is not None:
        opts["reference_hz"] = key
    return opts


@dataclass
class FeedbackDesign:
    """Result of :func:`design_feedback` (see there for what each field means).

    What anyone needs to re-check the design: the generalised plant ``P``, its µ-structure
    ``blocks`` (as :func:`~pms.synthesis.mu_upper_bound` takes it), the controller ``K`` and the
    grids: ``omega_design`` (D-K), ``omega`` (reduction / polish, where ``mu`` is reported) and
    ``omega_check`` (independent: other points, denser, wider), with ``mu_check`` the µ bound of
    F_l(P, K) there. ``robust_performance_proven`` is ``mu_check.max() < 1`` with a stable loop
    (and, for a reference-aware design, |S(j2π·f_ref)| ≤ ``s_ref_max``);
    ``robust_stability_proven`` the same for the uncertainty blocks alone (Δ_u, and Δ_m when
    a model error is given); ``sampled_gain_range_stable`` that the sampled loop (exact ZOH of
    k·G, delay included, with the Tustin-discretised K) is stable for every k of
    ``sampled["gains"]`` (2 %–150 % of k_h by default). ``proof_notes`` says why a flag is False.
    """

    K: control.StateSpace
    K_full: control.StateSpace
    k_h: float
    w_u: float
    hysteresis: HysteresisGain
    mu_peak: float
    mu_peak_full: float
    gamma: float
    history: list
    margins: dict
    weights: dict
    method: str
    P: control.StateSpace
    omega: np.ndarray
    mu: np.ndarray = field(repr=False)
    robust_stability: dict = field(default_factory=dict)
    blocks: list = field(default_factory=lambda: list(PIEZO_BLOCKS))
    omega_design: np.ndarray | None = field(default=None, repr=False)
    omega_check: np.ndarray | None = field(default=None, repr=False)
    mu_check: np.ndarray | None = field(default=None, repr=False)
    mu_check_peak: float = float("nan")
    mu_rs_check_peak: float = float("nan")
    mu_cover_check_peak: float = float("nan")
    P_synthesis: control.StateSpace | None = field(default=None, repr=False)
    robust_performance_proven: bool = False
    robust_stability_proven: bool = False
    sampled_gain_range_stable: bool = False
    sampled: dict = field(default_factory=dict, repr=False)
    S_at_reference: float | None = None
    reference_hz: float | None = None
    model_error: object = None
    proof_notes: list = field(default_factory=list)
    seconds: float = float("nan")
    dk_seconds: float = float("nan")
    structure_polish_mu: dict = field(default_factory=dict)
    synthesis_creep: bool | None = None
    reference_addon: dict = field(default_factory=dict)
    order_note: str = ""
    retries: list = field(default_factory=list)
    G_design: control.StateSpace | None = field(default=None, repr=False)

    def __setstate__(self, state: dict) -> None:
        # a pickle from before a field existed loads with that field's default
        for f in fields(self):
            if f.name not in state:
                if f.default is not MISSING:
                    state[f.name] = f.default
                elif f.default_factory is not MISSING:
                    state[f.name] = f.default_factory()
        self.__dict__.update(state)

    def robust_performance_lower_bound(self) -> float:
        """The least robust-performance µ that any controller can reach on this design's
        structure and weights (:func:`pms.synthesis.bounds.robust_performance_lower_bound`,
        one mixed-sensitivity H∞ solve): ≥ 1 means the requirement is infeasible for every K;
        NaN when the design plant was not kept (a pickle from before it was)."""
        if self.G_design is None:
            return float("nan")
        from .bounds import robust_performance_lower_bound

        w = self.weights
        return robust_performance_lower_bound(
            self.G_design, self.k_h, self.w_u, w["w1"], w["w2"], w["wr"], w["wn"]
        )

    def summary(self) -> dict:
        """The design's figures for a report: γ, robust-performance µ, method, design margins
        of k_h·G·K, whether the loop is stable over the whole hysteresis sector, and the proof:
        µ on the independent dense grid, the flags, the sampled gain range, |S| at the
        reference, the block structure and why a flag is False."""
        out = {"gamma": float(self.gamma), "mu_peak": float(self.mu_peak), "method": self.method}
        for key in ("gm", "pm", "crossover_hz"):
            if key in self.margins:
                out[f"design_{key}"] = float(self.margins[key])
        if "all_stable" in self.robust_stability:
            out["robustly_stable"] = bool(self.robust_stability["all_stable"])
        out.update(
            {
                "blocks": [tuple(b) for b in self.blocks],
                "model_error": self.model_error is not None,
                "mu_check": float(self.mu_check_peak),
                "mu_rs_check": float(self.mu_rs_check_peak),
                "mu_cover_check": float(self.mu_cover_check_peak),
                "n_check": 0 if self.omega_check is None else len(self.omega_check),
                "robust_performance_proven": bool(self.robust_performance_proven),
                "robust_stability_proven": bool(self.robust_stability_proven),
                "sampled_gain_range_stable": bool(self.sampled_gain_range_stable),
                "controller_states": int(self.K.nstates),
                "proof_notes": "; ".join(self.proof_notes) if self.proof_notes else "",
            }
        )
        if self.sampled:
            out["sampled_fs"] = float(self.sampled["fs"])
            out["sampled_stable_range"] = tuple(float(x) for x in self.sampled["stable_range"])
        if self.reference_hz is not None:
            out["reference_hz"] = float(self.reference_hz)
            out["S_at_reference"] = float(self.S_at_reference)
        if self.reference_addon:
            out["reference_addon"] = self.reference_addon.get("outcome", "")
        if self.order_note:
            out["order_note"] = self.order_note
        if self.retries:
            out["retries"] = "; ".join(
                f"{r['options']}: µ {r['mu']:.4f}" + (" proven" if r.get("proven") else "")
                for r in self.retries
            )
        return out


@dataclass(frozen=True)
class _Candidate:
    """One synthesis result before reduction: the full-order K, its γ, history and µ."""

    K_full: control.StateSpace
    gamma: float
    history: list
    mu_full: float


@dataclass(frozen=True)
class _Reduced:
    """A candidate reduced to the requested order, with its µ over the grid it was scored on."""

    K: control.StateSpace
    mu: np.ndarray
    source: _Candidate


#: D-K iterates besides the best that are reduced too, if their µ is within this factor
_N_ITERATES, _ITERATE_SPREAD = 5, 1.2


def _synthesise(
    P, method, omega, max_iter, d_orders, progress, blocks, dk_options=None, loop=None
) -> list[_Candidate]:
    """K_full candidates: one D-K run per D-scale order, or one H∞ solve: on P (mixsyn), or
    the rank-one mixed-sensitivity problem of ``loop`` = (G, k_h, w_T, w1, w2, wr, wn)
    (rank_one, :func:`~pms.synthesis.bounds.rank_one_synthesis`)."""
    if method in ("mixsyn", "rank_one"):
        r = hinf(P, 1, 1) if method == "mixsyn" else rank_one_synthesis(*loop)
        mu_full = float(closed_loop_mu(P, r.K, blocks, omega, check_stability=False)[0].max())
        first = {
            "iteration": 1,
            "gamma": r.gamma,
            "mu_peak": mu_full,
            "order": r.K.nstates,
            "seconds": float("nan"),
        }
        return [_Candidate(r.K, r.gamma, [first], mu_full)]
    out = []
    for d_order in d_orders:
        res = dk_iteration(
            P,
            nmeas=1,
            ncon=1,
            blocks=blocks,
            omega=omega,
            max_iter=max_iter,
            d_order=int(d_order),
            progress=progress,
            **(dk_options or {}),
        )
        out.append(_Candidate(res.K, res.gamma, res.history, res.mu_peak))
        # the reduction is the weak link: the best iterate's K_full can reduce far worse than a
        # near-best one (stand-in W_m, 600 Hz, 8 states: the best K_full, µ 0.944, reduced to
        # 1.32 and ended at proof µ 0.979; with the five next-best iterates within 20 % reduced
        # too, one with µ 1.085 reduced to 1.11 and ended at 0.940)
        others = sorted(
            (it for it in res.iterates if it[1] is not res.K and np.isfinite(it[0])),
            key=lambda it: it[0],
        )
        for peak, K_it, g_it in others[:_N_ITERATES]:
            if peak <= _ITERATE_SPREAD * res.mu_peak:
                out.append(_Candidate(K_it, g_it, res.history, peak))
    return out


def _grids(reference_hz, omega, omega_check, n_check=2000) -> tuple[np.ndarray, np.ndarray]:
    """The D-K grid and the (denser, wider) grid of the reduction, the polish and ``mu``."""
    if omega is None:
        omega = np.logspace(np.log10(2 * np.pi * 0.01), np.log10(2 * np.pi * 1e4), 160)
        if reference_hz is not None:
            omega = np.sort(np.append(omega, 2 * np.pi * reference_hz * np.linspace(0.9, 1.1, 21)))
    if omega_check is None:
        omega_check = np.logspace(np.log10(2 * np.pi * 0.01), np.log10(2 * np.pi * 1e6), n_check)
        if reference_hz is not None:
            omega_check = np.sort(
                np.append(omega_check, 2 * np.pi * reference_hz * np.linspace(0.98, 1.02, 81))
            )
    return check_omega(omega), check_omega(omega_check)


def _proof_grid(reference_hz, omega_proof) -> np.ndarray:
    """The independent check grid: 0.001 Hz – 1 MHz (wider than both others), 3001 log points
    shifted by a third of a step so that none coincides with a point of the default grids, plus
    a ±3 % band of 241 points around ``reference_hz`` (also shifted)."""
    if omega_proof is not None:
        return check_omega(omega_proof)
    lo, hi, n = np.log10(2 * np.pi * 1e-3), np.log10(2 * np.pi * 1e6), 3001
    step = (hi - lo) / (n - 1)
    w = np.logspace(lo + step / 3, hi + step / 3, n)
    if reference_hz is not None:
        band = np.linspace(0.97, 1.03, 241) + 0.06 / 240 / 3
        w = np.sort(np.append(w, 2 * np.pi * reference_hz * band))
    return check_omega(w)


def _sampled_check(model, K, k_h, fs, gains_rel, prewarp_hz):
    """Stability of the sampled loop for every gain k = g·k_h, g on a fine grid over gains_rel:
    exact ZOH of k·G (the model's G with its creep, modes and delay, ``zoh_matrices``) in series
    with the Tustin-discretised K (prewarped at ``prewarp_hz``), u = K_d (r − y)."""
    lo, hi = float(gains_rel[0]), float(gains_rel[1])
    if not (0 < lo < hi):
        raise ValueError(f"sampled_gains must be 0 < low < high, got {gains_rel!r}")
    Ad, Bd, Cd, Dd = (np.asarray(x, float) for x in model.zoh_matrices(fs))
    kw = {} if prewarp_hz is None else {"prewarp_frequency": 2 * np.pi * prewarp_hz}
    Kd = control.sample_system(control.ss(K), 1.0 / fs, method="tustin", **kw)
    Ak, Bk, Ck, Dk = (np.asarray(x, float) for x in (Kd.A, Kd.B, Kd.C, Kd.D))
    if np.any(Dd != 0):
        raise ValueError("the sampled plant must be strictly proper")
    rel = np.unique(np.concatenate([np.geomspace(lo, hi, 400), [1.0]]))
    radius = np.empty(rel.size)
    for i, g in enumerate(rel):
        k = g * k_h
        Acl = np.block([[Ad - k * Bd @ Dk @ Cd, k * Bd @ Ck], [-Bk @ Cd, Ak]])
        radius[i] = np.max(np.abs(np.linalg.eigvals(Acl)))
    stable = radius < 1.0
    # the contiguous stable range around the nominal gain
    i0 = int(np.argmin(np.abs(rel - 1.0)))
    a = b = i0
    if stable[i0]:
        while a > 0 and stable[a - 1]:
            a -= 1
        while b < rel.size - 1 and stable[b + 1]:
            b += 1
        rng = (float(rel[a]), float(rel[b]))
    else:
        rng = (float("nan"), float("nan"))
    return {
        "fs": float(fs),
        "gains": rel * k_h,
        "gains_rel": rel,
        "spectral_radius": radius,
        "stable": stable,
        "all_stable": bool(stable.all()),
        "stable_range": rng,
        "prewarp_hz": prewarp_hz,
    }


def design_feedback(
    model,
    *,
    method: str = "dk",
    order: int = 4,
    w1=None,
    w2=None,
    wr: float = 0.1,
    wn: float = 1e-4,
    reference_hz: float | None = None,
    reference_gain: float = 25.0,
    reference_zeta: float = 0.002,
    min_excursion: float = 0.25,
    simplify: bool = True,
    omega=None,
    max_iter: int = 8,
    d_orders=(2, 0),
    fast_hz: float = 1e4,
    polish: bool | None = None,
    omega_check=None,
    progress: bool = False,
    model_error=None,
    fs: float = 20_000.0,
    sampled_gains=(0.02, 1.5),
    require_proof: bool = False,
    s_ref_max: float = 0.05,
    omega_proof=None,
    cover: bool = True,
    dk_options: dict | None = None,
    structure_polish: bool = False,
    model_error_base: str = "design",
    creep_in_plant: bool | None = None,
    synthesis_creep=None,
    reference_addon: dict | None = None,
    full_order_fallback: bool = False,
    retry: list | None = None,
) -> FeedbackDesign:
    """H∞ / µ feedback controller K_FB for a piezo model (paper §4.1 and §5.2).

    Weights (defaults are the paper's eqs. 25–26 and §5.2):

    * ``w1`` = 350π/(s + 1e-4) on the tracking error e (µm → weighted, 1/µm): robust
      performance asks |S(jω)| < 1/|w1(jω)|, i.e. |S| ≤ 0.114 at 20 Hz and integral action (the
      pole at −1e-4 rad/s stands for s = 0, which SB10AD cannot take).
    * ``w2`` = 0.1 (s + 1000π)/(s + 10000π) on the control u (V): |K S| < 1/|w2|, i.e. at most
      100 V per µm of error at low frequency and 10 V/µm above ≈ 5 kHz (noise, resonances).
    * ``wr`` = 0.1 (µm of reference per unit exogenous input) and ``wn`` = 1e-4 (µm of sensor
      noise per unit input) scale the reference and noise channels; the output disturbance d
      (µm, which also stands for the feed-forward error) enters with weight 1.
    * ``w_u`` (dimensionless) and ``k_h`` (µm/V): the hysteresis as the gain k_h(1 + w_u Δ),
      both derived by :func:`hysteresis_gain` from ``model.hysteresis`` over
      [model.u_min, model.u_max] for excursions ≥ ``min_excursion`` of the range. w_u is a
      constant: Γ is rate independent, so its gain uncertainty does not depend on frequency.
      Why 0.25: the sector must cover the signals the loop is used with, and the paper's
      smallest is its 20 µm peak-to-peak sine; at the major loop's chord slope (80 µm / 140 V)
      that is 35 V, 25 % of the paper amplifier's 140 V span (the 40 µm square steps are 50 %).
      On the paper model this gives k ∈ [0.362, 0.659] µm/V, k_h = 0.511, w_u = 0.290; at
      10 % (8 µm) w_u would be 0.59, at 50 % 0.13. Below some excursion no sector with
      k_min > 0 exists (see :func:`hysteresis_gain`), so the threshold is part of the spec:
      lower it for smaller reference excursions and expect a more conservative controller.
    * ``reference_hz``: reference-aware design, w1 + reference_weight(reference_hz,
      reference_gain, reference_zeta) asks |S(j2π·reference_hz)| ≤ 1/reference_gain (default
      25: ≤ 0.04). The term is narrow (ζ = 0.002, a ±0.2 % band): an internal model of a known
      sine, not a wide-band demand that would fight the 792 Hz resonance next to it. Robust
      performance against this weight is not reachable with ≤ 4 states: on the paper model
      with the stand-in W_m the reductions of K_full to 4 (600 Hz) or 4–5 (20 Hz) states do
      not stabilise the loop; proven (:data:`ROBUST_DESIGNS`, ``structure_polish``) are 20 Hz
      with 7 states (stand-in µ 0.811) and 600 Hz with 8 (0.940); with the identified paper
      bench's own W_m and the D-K that rejects failed K steps, 20 Hz with 5 states (0.756)
      and 600 Hz with 8 (0.767), the orders shipped (600 Hz with 6 states proves the paper
      bench, 0.753, but not narrow_density, 1.378 against 0.861 with 8). Discretise such a K with ``prewarp_hz`` =
      reference_hz (Tustin moves 600 Hz by 2 Hz at 20 kHz otherwise, more than the band).

    The design uses ``model.G_ev()`` (no creep; the creep is a slow ≈10 % gain change with unity
    high-frequency gain that the integral action removes) when ``simplify`` and the model has
    it, else ``model.G()``; the margins and the robust-stability scan use the full ``model.G()``.
    ``method="dk"`` runs µ-synthesis (:func:`dk_iteration`) once per D-scale order in
    ``d_orders``; ``"mixsyn"`` one H∞ synthesis on the same plant (all channels lumped in one
    full block); ``"rank_one"`` one H∞ synthesis of [c·w1 S; c·w2 K S; W·T] with W the weight
    of the synthesis plant's one uncertainty block (the cover W_c with a model error, else
    w_u; :func:`~pms.synthesis.bounds.rank_one_synthesis`): the loop is rank one, so its µ is
    at most √2 γ. Where D-K stalls (its first step is the full-block H∞ design) this K is often
    far better: identified two_modes_disturbed, 600 Hz reference: D-K µ 1.48, rank_one 0.932
    with 8 states. Each K_full is reduced to ≤ ``order`` states (modes above ``fast_hz``
    residualised first, then balanced truncation keeping DC, and a |T|-weighted refit), and the
    reduced controller with the smallest robust-performance µ is kept with its K_full. With
    ``polish`` (default: for ``"dk"`` and ``"rank_one"``, so that "mixsyn" stays plain H∞)
    its poles, zeros and gain are then tuned (order kept) to lower µ on the dense grid
    ``omega_check`` (:func:`~pms.synthesis.polish.polish_controller`), accepting only
    steps that keep the loop stable for every slope in [0.01 k_min, k_max] with the full G and
    the robust-stability µ below max(0.8, that of the reduction).

    Grids: ``omega`` (rad/s, default 160 points, 0.01 Hz – 10 kHz) is the D-K grid; every µ
    reported (``mu_peak``, ``mu_peak_full``, ``mu``, the robust-stability µ) is computed on
    ``omega_check`` (default 2000 log-spaced points, 0.01 Hz – 1 MHz, plus a ±2 % band of 81
    points around ``reference_hz``), which is also returned as ``omega``.

    Model error (``model_error`` = W_m, a stable minimum-phase SISO weight bounding the relative
    error of the linear part, e.g. from :func:`~pms.synthesis.model_error_bound`; None keeps the
    behaviour above). With ``model_error_base="design"`` (default) W_m is relative to the G
    designed on (below); with ``"model"`` it is relative to ``model.G()``·e^{−s·delay}, creep and
    exact delay included, as identification reports it (``Identification.W_m``), and is first
    converted by :func:`~pms.synthesis.model_error.design_model_error` (the Padé's error
    added; ``model_error`` on the result is the converted W_m). ``creep_in_plant`` (default:
    True with ``model_error_base="model"``, False with ``"design"``) puts the creep G_c into
    the plant designed on and proven with, so that it is not counted as model error: on the
    identified bench members it made W_m 8–17 % below 1 Hz where the identification's own is
    0.5–2 % (and its true error ≤ 0.25 %), and delay_2_mode's paper-weights design went from
    proof µ 1.27 (peak at 0.007 Hz) to 1.15 (peak at 303 Hz). The plant becomes y = G (1 + W_m Δ_m) Γ(u) with
    G = [G_c·]G_e·G_v·G_m·Padé(delay) (:func:`~pms.synthesis.model_error.design_G`).
    ``synthesis_creep`` (a tuple of booleans, default ``(creep_in_plant,)``) says which
    synthesis plants the D-K runs on: with the creep (only when ``creep_in_plant``) and/or
    without it (then the cover takes the creep as error, with the W_m converted to the
    creep-free G); a whole design is made on each and the one whose F_l(P, K) has the lower µ
    on the polish grid (P, with the creep, is the same for all) is returned, with
    ``synthesis_creep`` saying which plant won (:data:`ROBUST_DESIGNS` try both; with the creep
    in the synthesis plant alone narrow_density's reference-aware designs ended at 1.34 / 1.37,
    without it at 0.85 / 0.86; the D-K outcome is very sensitive to the plant: see
    benches/bench_robust.py). ``P`` has the
    structure diag(Δ_u 1×1, Δ_m 1×1, Δ_P 3×2) (``blocks``). With ``cover`` (default) the D-K,
    reduction and polish run on ``P_synthesis``, where Δ_u and Δ_m are covered by one 1×1 block
    of weight |W_c| ≥ w_u + (1 + w_u)|W_m| (D-K on the two scalar blocks of one SISO loop does
    not converge: their optimal scales are nearly degenerate), and the proof is µ of the true
    three-block ``P``. ``dk_options`` go to :func:`dk_iteration` (e.g. ``{"patience": 3}``).
    ``reference_addon`` (a dict of ``design_feedback`` keywords; needs ``reference_hz`` and a
    model error): when the reference-aware design is not proven, a base design without the
    reference weight is made with those keywords (and this call's weights, model error, grids
    of the proof), a phase-compensated resonator at ``reference_hz`` is added to its K
    (:func:`pms.design.tones.tone_rejection`, convergence rates min(f_ref/6, 25 Hz) × 1 … 1/16),
    and each is proven on this design's own P, structure and grid; the proven one with the
    lowest µ is returned instead (K gains the resonator's 2 states). ``reference_addon`` on the
    result says what was tried (µ and |S(f_ref)| per rate) and the outcome.
    ``retry`` (a list of dicts of keyword overrides): when the design is not proven, each is
    tried in turn (a whole design with the overrides) until one is; the proven one, or else the
    one of lowest µ, is kept (``retries`` on the result: µ of each). Before the reference add-on.
    ``full_order_fallback``: when the reduced K is not proven but the full-order D-K controller
    K_full is (on the same P, grid, sector and sampled gains), K_full ships and ``order_note``
    says so with both µ (identified two_modes_disturbed, paper weights: the 4-state reduction
    µ 1.60, K_full with 25 states 0.77).
    With ``structure_polish`` (and a model error) the polished K is then polished once more on
    the true three-block ``P`` (:func:`~pms.synthesis.polish.polish_statespace`: K's poles and
    B, C, D with every block's D-scale free at each of 450 frequencies, 0.001 Hz – 1 MHz, plus
    61 in ±3 % of ``reference_hz``; order kept), which removes the cover's conservatism; a step
    is accepted only if the loop stays stable for every slope (as above), the robust-stability
    µ stays below max(0.8, its value before) and the sampled loop stays stable over
    ``sampled_gains``. ``structure_polish_mu`` records µ on that grid before and after.

    Proof (every design): ``mu_check`` is the µ bound of F_l(P, K) on ``omega_check``, a grid
    independent of the design and polish grids (0.001 Hz – 1 MHz, 3001 points shifted off theirs,
    plus 241 points in ±3 % of ``reference_hz``); ``robust_performance_proven`` = stable loop and
    max µ < 1 (and |S(j2π·reference_hz)| ≤ ``s_ref_max`` for a reference-aware design, with the
    full G and its delay, nominal k_h); ``robust_stability_proven`` the same for the uncertainty
    blocks alone; ``sampled_gain_range_stable``: the loop sampled at ``fs`` (exact ZOH of k·G with
    the model's creep, modes and delay; Tustin K, prewarped at ``reference_hz``) is stable for
    every k on a 400-point geometric grid over ``sampled_gains`` × k_h (2 %–150 %), with the
    contiguous stable range in ``sampled["stable_range"]``. ``proof_notes`` says, with the
    number (µ, where, γ), why a flag is False; with ``require_proof`` an unproven design raises
    :class:`pms.errors.DesignInfeasible` (the design is on the exception's ``design``).

    K is always stable: a real right-half-plane pole slower than a tenth of the grid's lowest
    frequency (an integral action's pole that a reduction left at +1e-4 rad/s) is mirrored, a
    reduction with any other unstable pole scores µ = inf, and when no stable controller of
    ``order`` states that stabilises the nominal loop is left :class:`pms.errors.DesignInfeasible`
    says so with γ and µ. With a
    model error, a delay whose Padé poles are > 100× faster than G's (a sub-sample delay, e.g.
    the 0.19 µs identified on the paper bench) is left out of the synthesis plant and its
    error |Padé − 1| added to the cover (SB10AD fails on the 11-decade spread otherwise; the
    proof keeps the Padé in ``P``).

    Returns a :class:`FeedbackDesign` with ``K`` (reduced; u = K·(r − y), V per µm), ``K_full``,
    ``k_h``, ``w_u``, ``hysteresis`` (the whole sector), ``mu_peak`` (robust-performance µ of the
    reduced K on ``omega_check``), ``mu_peak_full``, ``gamma``, ``history``, ``margins`` (of
    k_h·G·K: stable, gm, pm, crossover_hz, S_20hz, S_600hz), ``weights``, ``robust_stability``
    (closed-loop stability of k·G·K for k over [k_min, k_max] and down to 1 % of k_min, and
    ``mu_peak``: the robust-stability µ, max over ω of |w_u k_h K G/(1 + k_h K G)| on the design
    plant, < 1 ⇔ stable for every complex gain k_h(1 + w_u Δ), |Δ| ≤ 1).
    """
    args = dict(locals())  # for one design per synthesis plant (synthesis_creep)
    if reference_addon is not None and not isinstance(reference_addon, dict):
        raise ValueError(
            "reference_addon must be a dict of design_feedback keywords (the base design's), "
            f"got {type(reference_addon).__name__}"
        )
    if retry is not None and not (
        isinstance(retry, (list, tuple))
        and all(isinstance(x, dict) and "retry" not in x for x in retry)
    ):
        raise ValueError(
            f"retry must be a list of dicts of design_feedback keywords, got {retry!r}"
        )
    if reference_addon is not None or retry:
        return _with_fallbacks(args)
    t_start = time.perf_counter()
    if method not in ("dk", "mixsyn", "rank_one"):
        raise ValueError(f"method must be 'dk', 'mixsyn' or 'rank_one', got {method!r}")
    if not isinstance(order, (int, np.integer)) or order < 1:
        raise ValueError(f"order must be a positive integer, got {order!r}")
    for v, nm in ((wr, "wr"), (wn, "wn"), (fs, "fs"), (s_ref_max, "s_ref_max")):
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"{nm} must be a positive finite number, got {v!r}")
    G_full = as_statespace(model.G(), "model.G()")
    if model_error is not None:
        if model_error_base not in ("design", "model"):
            raise ValueError(
                f"model_error_base must be 'design' or 'model', got {model_error_base!r}"
            )
        if creep_in_plant is None:
            creep_in_plant = model_error_base == "model"
        if not isinstance(creep_in_plant, (bool, np.bool_)):
            raise ValueError(f"creep_in_plant must be True, False or None, got {creep_in_plant!r}")
        # the model error is relative to the G designed on: [G_c] G_e G_v G_m (Padé delay)
        G_design = (
            design_G(model, creep=bool(creep_in_plant))
            if simplify
            else as_statespace(model.G_delay(), "G_delay")
        )
        W_m = as_statespace(model_error, "model_error")
        if W_m.ninputs != 1 or W_m.noutputs != 1:
            raise ValueError("model_error must be a SISO weight W_m(s)")
        syn_creep = (creep_in_plant,) if synthesis_creep is None else synthesis_creep
        if (
            not isinstance(syn_creep, (tuple, list))
            or not syn_creep
            or not all(isinstance(c, (bool, np.bool_)) for c in syn_creep)
        ):
            raise ValueError(
                f"synthesis_creep must be a non-empty tuple of booleans, got {synthesis_creep!r}"
            )
        # a synthesis plant with the creep only when the proof's plant has it
        syn_creep = tuple(dict.fromkeys(bool(c and creep_in_plant) for c in syn_creep))
        if len(syn_creep) > 1:
            return _best_of_synthesis_plants(args, syn_creep, creep_in_plant)
        W_m_model = W_m  # relative to the G without the creep, for a synthesis plant without it
        if model_error_base == "model":  # the identification's: relative to G·e^{−s·delay}
            if not simplify:
                raise ValueError("model_error_base='model' needs simplify=True (design_G)")
            if False in syn_creep and creep_in_plant:
                W_m_model = as_statespace(design_model_error(model, W_m, creep=False), "W_m")
            W_m = as_statespace(
                design_model_error(model, W_m, creep=bool(creep_in_plant)), "design W_m"
            )
        elif False in syn_creep and creep_in_plant:
            raise ValueError(
                "synthesis_creep with False needs model_error_base='model' when the creep is "
                "in the plant (a W_m relative to the creep-free G is not known otherwise)"
            )
    else:
        if synthesis_creep is not None:
            raise ValueError("synthesis_creep needs a model_error")
        G_design = G_full
        if simplify and hasattr(model, "G_ev"):
            G_design = as_statespace(model.G_ev(), "model.G_ev()")
        W_m = None
    blocks = piezo_blocks(W_m is not None)
    hg = hysteresis_gain(model.hysteresis, model.u_min, model.u_max, min_excursion=min_excursion)
    w1 = paper_w1() if w1 is None else w1
    w2 = paper_w2() if w2 is None else w2
    w1_design = w1
    if reference_hz is not None:
        if not (np.isfinite(reference_hz) and reference_hz > 0):
            raise ValueError(f"reference_hz must be a positive frequency, got {reference_hz!r}")
        w1_design = control.tf(w1) + reference_weight(reference_hz, reference_gain, reference_zeta)
    P = piezo_plant(G_design, hg.k_h, hg.w_u, w1_design, w2, wr, wn, w_m=W_m)
    pw = (w1_design, w2, wr, wn)
    # synthesis plant: with a model error and ``cover``, Δ_u and Δ_m are covered by one 1×1
    # block k_h (1 + W_c Δ_c), |W_c| ≥ w_u + (1 + w_u)|W_m| (every (1 + w_u δ_u)(1 + W_m δ_m)
    # lies in that disc): D-K on two blocks converges (on three it does not), and the proof is
    # then done on the true three-block structure of P
    G_syn, Ps, sblocks, W_c = G_design, P, blocks, None
    if W_m is not None and cover:
        G_syn, Ps, sblocks, W_c = _cover_variant(
            model,
            syn_creep[0],
            W_m if syn_creep[0] == creep_in_plant else W_m_model,
            hg,
            simplify,
            pw,
        )
    # three blocks make every µ evaluation ~10× dearer: polish on a thinner grid (the proof
    # is on the independent grid anyway)
    n_polish = 2000 if len(sblocks) == 2 else 600
    omega, omega_check = _grids(reference_hz, omega, omega_check, n_polish)
    omega_proof = _proof_grid(reference_hz, omega_proof)
    # a higher D-scale order lowers µ of K_full but makes K_full harder to reduce: reduce each
    # candidate and keep the one whose *reduced* controller has the smallest µ
    t_dk = time.perf_counter()
    best: _Reduced | None = None
    # the one uncertainty block of the synthesis plant's loop: the cover W_c, or w_u
    loop = (G_syn, hg.k_h, hg.w_u if W_c is None else W_c, *pw)
    cands = _synthesise(Ps, method, omega, max_iter, d_orders, progress, sblocks, dk_options, loop)
    for cand in cands:
        K, mu = _best_reduction(Ps, cand.K_full, order, omega, G_syn, hg.k_h, fast_hz, sblocks)
        if best is None or mu.max() < best.mu.max():
            best = _Reduced(K, mu, cand)
    dk_seconds = time.perf_counter() - t_dk
    K, mu, K_full = best.K, best.mu, best.source.K_full
    # for full_order_fallback: the K_full whose reduction won, then the two of lowest µ
    fulls = [K_full] + [c.K_full for c in sorted(cands, key=lambda c: c.mu_full)]
    fulls = [k for i, k in enumerate(fulls) if all(k is not q for q in fulls[:i])][:3]
    gamma, history = best.source.gamma, best.source.history
    gains = _loop_gains(hg)

    def rs_mu(Kc, w=omega_check, plant=None):
        # the synthesis plant's uncertainty block(s) by default, else ``plant``'s (P's)
        if plant is None:
            return _rs_mu(Ps, Kc, sblocks, w)
        return _rs_mu(plant, Kc, blocks, w)

    # robust performance µ ≥ robust stability µ, but when it is above 1 anyway (the
    # reference-aware weight) lowering it can spend the stability margin: a polish step must
    # keep the robust-stability µ below max(0.8, the reduction's)
    rs_cap = max(0.8, float(rs_mu(K).max())) if np.isfinite(mu.max()) else np.inf

    def acceptable(Kc):
        return float(rs_mu(Kc).max()) <= rs_cap and all(
            _feedback_stable(G_full, Kc, k) for k in gains
        )

    if polish is None:
        polish = method != "mixsyn"
    if polish and np.isfinite(mu.max()):
        try:
            K, mu = polish_controller(Ps, K, sblocks, omega_check, extra_stable=acceptable)
        except ValueError:  # a structure the polish does not handle: keep the reduction
            mu = closed_loop_mu(Ps, K, sblocks, omega_check)[0]
    elif np.isfinite(mu.max()):
        mu = closed_loop_mu(Ps, K, sblocks, omega_check)[0]
    else:
        mu = np.full(len(omega_check), np.inf)
    sp_log = {}
    if structure_polish and W_m is not None and np.isfinite(mu.max()) and _stable_loop(P, K):
        K, sp_log = _structure_polish(
            P, K, blocks, reference_hz, G_full, gains, model, hg.k_h, fs, sampled_gains, rs_mu
        )
        mu = closed_loop_mu(Ps, K, sblocks, omega_check, check_stability=False)[0]
    K, mirrored = _mirror_slow_unstable_poles(K, float(np.min(omega_check)))
    if mirrored:
        mu = closed_loop_mu(Ps, K, sblocks, omega_check, check_stability=False)[0]
    mu_full = float(
        closed_loop_mu(Ps, K_full, sblocks, omega_check, check_stability=False)[0].max()
    )
    order_note = ""
    if full_order_fallback and not (_stable_K(K) and _stable_loop(P, K)):
        # no reduction to ``order`` states is a stable controller of a stable loop: K_full
        # (identified two_modes_disturbed, paper weights, on the plant with the creep)
        ok = [k for k in fulls if _stable_K(k) and _stable_loop(P, k)]
        if ok:
            K = K_full = ok[0]
            order_note = (
                f"no {order}-state reduction is a stable K of a stable loop; "
                f"K_full ({K_full.nstates} states) ships"
            )
            mu = closed_loop_mu(Ps, K, sblocks, omega_check, check_stability=False)[0]
    if not _stable_K(K):
        # never ship an unstable K: a stable loop with it is no controller the firmware runs
        poles = np.linalg.eigvals(np.asarray(K.A, float))
        bad = ", ".join(f"{p:.4g}" for p in poles[poles.real >= 0])
        raise DesignInfeasible(
            f"design_feedback: no stable {order}-state controller: K has right-half-plane "
            f"pole(s) at {bad} rad/s (γ = {gamma:.4f}, µ = {float(mu.max()):.4f} on the "
            f"polish grid, K_full µ = {mu_full:.4f}, K_full stable: {_stable_K(K_full)})"
        )
    margins = loop_margins(G_full, K, hg.k_h)
    rs = [_feedback_stable(G_full, K, k) for k in gains]
    # ---- the proof, on the independent dense grid
    notes = []
    loop_stable = _stable_loop(P, K)
    if not loop_stable:
        # nor one that does not stabilise the nominal loop (every reduction failed)
        raise DesignInfeasible(
            f"design_feedback: no {order}-state controller stabilises the loop F_l(P, K) "
            f"(γ = {gamma:.4f}, K_full µ = {mu_full:.4f}, K_full states {K_full.nstates}): "
            "raise order"
        )
    proof = _prove(
        P,
        K,
        blocks,
        omega_proof,
        Ps=Ps,
        sblocks=sblocks,
        cover=W_c is not None,
        G_full=G_full,
        model=model,
        k_h=hg.k_h,
        reference_hz=reference_hz,
        fs=fs,
        sampled_gains=sampled_gains,
        s_ref_max=s_ref_max,
        gamma=gamma,
        mu_full=mu_full,
    )
    notes += proof.pop("proof_notes")
    rp, rsp, sampled = (
        proof["robust_performance_proven"],
        proof["robust_stability_proven"],
        proof["sampled"],
    )
    design = FeedbackDesign(
        K=K,
        K_full=K_full,
        k_h=hg.k_h,
        w_u=hg.w_u,
        hysteresis=hg,
        mu_peak=float(mu.max()),
        mu_peak_full=mu_full,
        gamma=float(gamma),
        history=history,
        margins=margins,
        weights={
            "w1": w1_design,
            "w2": w2,
            "wr": wr,
            "wn": wn,
            "w_u": hg.w_u,
            "k_h": hg.k_h,
            "w_m": W_m,
            "w_cover": W_c,
            "reference_gain": reference_gain if reference_hz is not None else None,
            "reference_zeta": reference_zeta if reference_hz is not None else None,
            "min_excursion": min_excursion,
        },
        method=method,
        P=P,
        G_design=G_design,
        omega=omega_check,
        mu=mu,
        robust_stability={
            "gains": gains,
            "stable": rs,
            "all_stable": bool(all(rs)),
            "mu_peak": float(rs_mu(K, omega_check, P).max()),
        },
        blocks=blocks,
        omega_design=omega,
        omega_check=omega_proof,
        mu_check=proof["mu_check"],
        mu_check_peak=proof["mu_check_peak"],
        mu_rs_check_peak=proof["mu_rs_check_peak"],
        mu_cover_check_peak=proof["mu_cover_check_peak"],
        P_synthesis=Ps,
        robust_performance_proven=rp,
        robust_stability_proven=rsp,
        sampled_gain_range_stable=bool(sampled["all_stable"]),
        sampled=sampled,
        S_at_reference=proof["S_at_reference"],
        reference_hz=reference_hz,
        model_error=W_m,
        proof_notes=notes,
        seconds=time.perf_counter() - t_start,
        dk_seconds=dk_seconds,
        structure_polish_mu=sp_log,
        synthesis_creep=None if W_m is None or not cover else bool(syn_creep[0]),
        order_note=order_note,
    )
    if full_order_fallback and not _fully_proven(design) and K is not K_full:
        # the reduction is what fails (a K_full proven): ship the proven K_full of lowest µ,
        # and say why it is so large
        proven = []
        for k in fulls:
            full, _ = _with_controller(design, k, model, fs, sampled_gains, s_ref_max)
            if full is not None and _fully_proven(full):
                proven.append(full)
        if proven:
            full = min(proven, key=lambda x: x.mu_check_peak)
            full.order_note = (
                f"the {K.nstates}-state reduction is not proven (µ {design.mu_check_peak:.4f}); "
                f"K_full ({full.K.nstates} states, µ {full.mu_check_peak:.4f}) ships"
            )
            design = full
            rp, rsp, sampled, notes = True, True, full.sampled, []
    if require_proof and not (rp and rsp and sampled["all_stable"]):
        err = DesignInfeasible(
            "design_feedback: the requirement is not met: " + "; ".join(notes) + _bound_note(design)
        )
        err.design = design  # the unproven design, for inspection
        raise err
    return design


#: design_feedback's settings that a reference add-on's base design shares with the design
_SHARED_SETTINGS = (
    "w1",
    "w2",
    "wr",
    "wn",
    "min_excursion",
    "simplify",
    "fast_hz",
    "progress",
    "model_error",
    "fs",
    "sampled_gains",
    "s_ref_max",
    "cover",
    "model_error_base",
    "creep_in_plant",
)
#: convergence rates of the resonator at the reference (Hz): f/6 (≤ 25 Hz), halved four times
_ADDON_SCALES = (1.0, 0.5, 0.25, 0.125, 0.0625)


def _with_fallbacks(args: dict) -> FeedbackDesign:
    """``design_feedback(retry=..., reference_addon=...)``: the design; when it is not proven,
    each ``retry`` entry (keyword overrides, e.g. another D-scale order) in turn, keeping the
    proven one or else the lowest µ; when still not proven, the reference add-on: the base
    design (no reference weight; ``reference_addon`` its own keywords, the shared settings the
    caller's) with a phase-compensated resonator at the reference added to its K
    (:func:`pms.design.tones.tone_rejection`: S(j2π f_ref) → ≈ 0 at the resonator's convergence
    rate; each rate of ``_ADDON_SCALES`` × min(f_ref/6, 25 Hz) is tried), each proven on the
    reference-aware design's own P, structure and independent grid; the proven candidate with
    the lowest proof µ replaces the design. ``retries`` and ``reference_addon`` on the result
    say what was tried and why."""
    from pms.design.tones import tone_rejection  # design builds on synthesis, not the reverse

    retry = list(args.pop("retry") or [])
    addon = args.pop("reference_addon")
    model = args.pop("model")
    ref = args["reference_hz"]
    if addon is not None:
        addon = dict(addon)
        if ref is None or args["model_error"] is None:
            raise ValueError(
                "reference_addon needs reference_hz and a model_error (it is proven on both)"
            )
        if "reference_hz" in addon or "reference_addon" in addon or "retry" in addon:
            raise ValueError(
                "reference_addon: the base design takes no reference_hz, reference_addon or retry"
            )
    t0 = time.perf_counter()
    plain = {**args, "require_proof": False}
    d = design_feedback(model, **plain)
    retries = []
    for over in retry:
        if _settled(d):
            break
        try:
            d2 = design_feedback(model, **{**plain, **over})
        except DesignInfeasible as exc:
            retries.append({"options": over, "mu": float("nan"), "why": str(exc)})
            continue
        retries.append(
            {"options": over, "mu": float(d2.mu_check_peak), "proven": _fully_proven(d2)}
        )
        if _rank(d2) < _rank(d):
            d = d2
    if addon is not None:
        d = _with_reference_addon(d, model, args, addon, tone_rejection)
    d.retries = retries
    d.seconds = time.perf_counter() - t0
    if args["require_proof"] and not _fully_proven(d):
        err = DesignInfeasible(
            "design_feedback: the requirement is not met: "
            + "; ".join(d.proof_notes)
            + _bound_note(d)
        )
        err.design = d
        raise err
    return d


def _with_reference_addon(d, model, args, addon, tone_rejection) -> FeedbackDesign:
    """``d``, or the base design (``addon`` its keywords, the shared settings ``args``') with a
    resonator at the reference when that is proven with fewer states (``_best_addon``);
    ``reference_addon`` on the result logs what was tried and the outcome."""
    ref = args["reference_hz"]
    log: dict = {
        "reference_aware_mu": float(d.mu_check_peak),
        "reference_aware_states": int(d.K.nstates),
        "candidates": [],
    }
    d.reference_addon = log
    if _settled(d):
        log["outcome"] = "not needed: the reference-aware design is proven"
        return d
    base_args = {k: args[k] for k in _SHARED_SETTINGS}
    base_args.update(addon)
    try:
        base = design_feedback(model, **base_args)
    except DesignInfeasible as exc:
        log["outcome"] = f"the base design is infeasible: {exc}"
        base = new = None
    else:
        new = _best_addon(d, base, model, args, log, tone_rejection)
    if new is not None and _rank(new) < _rank(d):
        log["outcome"] = (
            f"the base design (proof µ {base.mu_check_peak:.4f}, {base.K.nstates} "
            f"states) with a resonator at {ref:g} Hz (rate {log['rate_hz']:.3g} Hz): "
            f"proof µ {new.mu_check_peak:.4f}, |S(j2π·{ref:g})| "
            f"{new.S_at_reference:.4f}; the reference-aware design: µ "
            f"{log['reference_aware_mu']:.4f} with {log['reference_aware_states']} states"
        )
        new.reference_addon = log
        return new
    if new is not None:
        log["outcome"] = (
            f"proven with a resonator at {ref:g} Hz (µ {new.mu_check_peak:.4f}, "
            f"{new.K.nstates} states), not kept: the design has "
            f"{d.K.nstates} states, µ {d.mu_check_peak:.4f}"
        )
        return d
    if base is not None:
        tried = ", ".join(f"{c['mu']:.4f}" for c in log["candidates"]) or "none"
        log["base_mu"] = float(base.mu_check_peak)
        log["outcome"] = (
            f"not proven either way: reference-aware µ {log['reference_aware_mu']:.4f}; "
            f"the base design (µ {base.mu_check_peak:.4f}) with a resonator: {tried}"
        )
    if not _fully_proven(d):
        d.proof_notes = [*d.proof_notes, f"reference add-on: {log['outcome']}"]
    return d


def _bound_note(d: FeedbackDesign) -> str:
    """What no controller can beat on d's structure, for an error message."""
    try:
        lb = d.robust_performance_lower_bound()
    except (ValueError, DesignInfeasible):
        return ""
    if not np.isfinite(lb):
        return ""
    if lb >= 1.0:
        return f"; infeasible for every controller: µ ≥ {lb:.4f} (a lower bound for any K)"
    return f"; no controller can reach µ below {lb:.4f} (a lower bound for any K)"


def _settled(d: FeedbackDesign) -> bool:
    """Proven with the requested order (not a K_full that full_order_fallback shipped)."""
    return _fully_proven(d) and not d.order_note


def _rank(d: FeedbackDesign) -> tuple:
    """Which of two designs to keep: a proven one, then fewer states, then the lower µ."""
    proven = _fully_proven(d)
    return (not proven, d.K.nstates if proven else 0, float(d.mu_check_peak))


def _fully_proven(d: FeedbackDesign) -> bool:
    return bool(
        d.robust_performance_proven and d.robust_stability_proven and d.sampled_gain_range_stable
    )


def _best_addon(d, base, model, args, log, tone_rejection) -> FeedbackDesign | None:
    """The proven base-plus-resonator design with the lowest proof µ on ``d``'s P, or None.
    Every candidate is logged in ``log["candidates"]`` (rate, µ, |S| at the reference, or why
    it was not admissible)."""
    hg, ref = d.hysteresis, float(d.reference_hz)
    best = None
    for scale in _ADDON_SCALES:
        rate = scale * min(ref / 6.0, 25.0)
        entry = {"rate_hz": rate, "mu": float("nan")}
        log["candidates"].append(entry)
        try:
            tr = tone_rejection(
                hg.k_h * model.G(),
                base.K,
                [ref],
                fs=args["fs"],
                prewarp_hz=ref,
                delay_s=float(getattr(model, "delay", 0.0)),
                bandwidth_hz=rate,
            )
        except DesignInfeasible as exc:  # the resonator costs more phase margin than there is
            entry["why"] = str(exc)
            continue
        cand, why = _with_controller(
            d, tr.K, model, args["fs"], args["sampled_gains"], args["s_ref_max"], base
        )
        if cand is None:
            entry["why"] = why
            continue
        entry.update(mu=cand.mu_check_peak, S_ref=cand.S_at_reference)
        if _fully_proven(cand) and (best is None or cand.mu_check_peak < best[0].mu_check_peak):
            best = (cand, rate)
    if best is None:
        return None
    log["rate_hz"] = best[1]
    return best[0]


def _with_controller(d, K, model, fs, sampled_gains, s_ref_max, source=None):
    """(``d`` with the controller K and its proof on d's P, structure and grids; None and why
    when K or F_l(P, K) is unstable). ``source``: the design K comes from (its γ, history and
    D-K time are carried; default ``d``). K_full is K itself (no reduction)."""
    source = d if source is None else source
    if not (_stable_K(K) and _stable_loop(d.P, K)):
        return None, "K or F_l(P, K) unstable"
    G_full = as_statespace(model.G(), "model.G()")
    hg = d.hysteresis
    cover = d.weights.get("w_cover") is not None
    Ps = d.P_synthesis if d.P_synthesis is not None else d.P
    sblocks = PIEZO_BLOCKS if cover else d.blocks
    gains = _loop_gains(hg)
    mu = closed_loop_mu(Ps, K, sblocks, d.omega, check_stability=False)[0]
    proof = _prove(
        d.P,
        K,
        d.blocks,
        d.omega_check,
        Ps=Ps,
        sblocks=sblocks,
        cover=cover,
        G_full=G_full,
        model=model,
        k_h=hg.k_h,
        reference_hz=d.reference_hz,
        fs=fs,
        sampled_gains=sampled_gains,
        s_ref_max=s_ref_max,
        gamma=source.gamma,
        mu_full=float(mu.max()),
    )
    stable = [_feedback_stable(G_full, K, k) for k in gains]
    notes = proof.pop("proof_notes")
    new = replace(
        d,
        K=K,
        K_full=K,
        mu_peak=float(mu.max()),
        mu_peak_full=float(mu.max()),
        mu=mu,
        gamma=source.gamma,
        history=source.history,
        margins=loop_margins(G_full, K, hg.k_h),
        robust_stability={
            "gains": gains,
            "stable": stable,
            "all_stable": bool(all(stable)),
            "mu_peak": float(_rs_mu(d.P, K, d.blocks, d.omega).max()),
        },
        proof_notes=notes,
        order_note="",
        structure_polish_mu={} if source is not d else d.structure_polish_mu,
        dk_seconds=d.dk_seconds + (source.dk_seconds if source is not d else 0.0),
        synthesis_creep=source.synthesis_creep,
        **proof,
    )
    if not all(stable):
        new.robust_performance_proven = False
    return new, ""


def _loop_gains(hg: HysteresisGain) -> np.ndarray:
    """The hysteresis gains a K must stabilise the continuous loop at: 1 % of k_min, then 9
    across the sector [k_min, k_max]."""
    return np.concatenate([[0.01 * hg.k_min], np.linspace(hg.k_min, hg.k_max, 9)])


def _rs_mu(P, K, blocks, w) -> np.ndarray:
    """Robust-stability µ of F_l(P, K) on ``w``: the uncertainty blocks (all but the last)."""
    nunc = sum(b[0] for b in blocks[:-1])
    M = freqresp(lft_lower(P, K, 1, 1), w)[:, :nunc, :nunc]
    return mu_upper_bound(M, blocks[:-1])[0]


def _prove(
    P,
    K,
    blocks,
    omega_proof,
    *,
    Ps,
    sblocks,
    cover,
    G_full,
    model,
    k_h,
    reference_hz,
    fs,
    sampled_gains,
    s_ref_max,
    gamma,
    mu_full,
) -> dict:
    """The proof of a K whose loop F_l(P, K) is stable, on the independent grid: the
    FeedbackDesign fields (µ of P's structure, of its uncertainty blocks alone, of the
    synthesis plant's cover; |S| at the reference with the full G and its delay at k_h; the
    sampled loop over ``sampled_gains``; the flags) and ``proof_notes``, why a flag is False."""
    notes = []
    mu_chk = closed_loop_mu(P, K, blocks, omega_proof)[0]
    mu_rs = _rs_mu(P, K, blocks, omega_proof)
    mu_cov = closed_loop_mu(Ps, K, sblocks, omega_proof)[0] if cover else mu_chk
    mu_chk_peak, mu_rs_peak = float(mu_chk.max()), float(mu_rs.max())
    s_ref = None
    if reference_hz is not None:
        wref = np.array([2 * np.pi * reference_hz])
        g_true = freqresp(G_full, wref)[0, 0, 0] * np.exp(-1j * wref[0] * model.delay)
        s_ref = float(abs(1.0 / (1.0 + k_h * g_true * freqresp(K, wref)[0, 0, 0])))
    sampled = _sampled_check(model, K, k_h, fs, sampled_gains, reference_hz)
    rp, rsp = mu_chk_peak < 1.0, mu_rs_peak < 1.0
    if not rp:
        f_pk = omega_proof[int(np.argmax(mu_chk))] / (2 * np.pi)
        notes.append(
            f"robust performance not proven: µ = {mu_chk_peak:.4f} ≥ 1 at {f_pk:.4g} Hz on the "
            f"{len(omega_proof)}-point check grid (γ = {gamma:.4f}, K_full µ = {mu_full:.4f})"
        )
    if not rsp:
        notes.append(f"robust stability not proven: µ_RS = {mu_rs_peak:.4f} ≥ 1")
    if s_ref is not None and s_ref > s_ref_max:
        rp = False
        notes.append(f"|S(j2π·{reference_hz:g})| = {s_ref:.4f} > {s_ref_max:g}")
    if not sampled["all_stable"]:
        lo_r, hi_r = sampled["stable_range"]
        notes.append(
            f"sampled loop at {fs:g} Hz not stable over {sampled_gains[0]:g}–{sampled_gains[1]:g}"
            f" × k_h (stable {lo_r:.4g}–{hi_r:.4g} × k_h)"
        )
    return {
        "mu_check": mu_chk,
        "mu_check_peak": mu_chk_peak,
        "mu_rs_check_peak": mu_rs_peak,
        "mu_cover_check_peak": float(mu_cov.max()),
        "S_at_reference": s_ref,
        "sampled": sampled,
        "robust_performance_proven": bool(rp),
        "robust_stability_proven": bool(rsp),
        "sampled_gain_range_stable": bool(sampled["all_stable"]),
        "proof_notes": notes,
    }


def _best_of_synthesis_plants(args, syn_creep, creep_in_plant) -> FeedbackDesign:
    """One whole design per synthesis plant of ``syn_creep`` (D-K, reduction, polish, structure
    polish, proof), the proven one of the requested order before a proven K_full
    (``full_order_fallback``) before an unproven one, and of equals the one with the lower µ
    of F_l(P, K) on the polish grid (the proof's plant P is the same for all; the proof grid
    stays independent) returned, with the seconds of all
    in ``seconds`` and ``dk_seconds``. A plant whose design raises DesignInfeasible loses; when
    all do, the last error is raised."""
    model = args.pop("model")
    designs, err = [], None
    for c in syn_creep:
        try:
            d = design_feedback(
                model, **{**args, "synthesis_creep": (c,), "creep_in_plant": creep_in_plant}
            )
        except DesignInfeasible as e:
            err = e
            continue
        score = float(closed_loop_mu(d.P, d.K, d.blocks, d.omega, check_stability=False)[0].max())
        # a proven design first, and of those one with the requested order (not a K_full that
        # full_order_fallback shipped), then the lower µ
        designs.append(((not _fully_proven(d), bool(d.order_note), score), d))
    if not designs:
        raise err
    best = min(designs, key=lambda x: x[0])[1]
    best.seconds = float(sum(d.seconds for _, d in designs))
    best.dk_seconds = float(sum(d.dk_seconds for _, d in designs))
    return best


def _cover_variant(model, creep, W_m, hg, simplify, weights):
    """(G_syn, P_synthesis, its blocks, W_c): the synthesis plant with (``creep``) or without
    the creep, Δ_u and Δ_m covered by one 1×1 block k_h (1 + W_c Δ_c),
    |W_c| ≥ w_u + (1 + w_u)|W_m| (every (1 + w_u δ_u)(1 + W_m δ_m) lies in that disc), W_m
    relative to that plant: D-K on two blocks converges (on three it does not), and the proof
    is then done on the true three-block structure of P."""
    G_syn = design_G(model, creep=creep) if simplify else as_statespace(model.G_delay())
    # to 10 MHz: an identified W_m keeps rising to ~1 MHz (a delay-like error), and a cover
    # that stops at 100 kHz left the proof µ 1.29 at 1 MHz (paper bench, 600 Hz)
    fc = np.logspace(-2, 7, 500)  # W_m and W_c are flat beyond (biproper fits)
    wm_mag = np.abs(freqresp(W_m, 2 * np.pi * fc)[:, 0, 0])
    if simplify and fast_pade(model):
        # a sub-sample delay's Padé (poles decades above every mode) breaks SB10AD: the
        # synthesis plant goes without it, and the cover takes its error: G·Padé·(1 + W_m Δ)
        # = G (1 + δ) with |δ| ≤ |Padé − 1| + |W_m| (Padé is all-pass)
        G_syn = design_G(model, creep=creep, delay=False)
        pade = delay_pade(model.delay)
        wm_mag = wm_mag + np.abs(freqresp(pade, 2 * np.pi * fc)[:, 0, 0] - 1.0)
    W_c = model_error_bound(fc, hg.w_u + (1 + hg.w_u) * wm_mag, order=3, margin=1.0)
    w1, w2, wr, wn = weights
    return G_syn, piezo_plant(G_syn, hg.k_h, W_c, w1, w2, wr, wn), PIEZO_BLOCKS, W_c


def _mirror_slow_unstable_poles(K, w_floor: float):
    """K with each real right-half-plane pole slower than w_floor/10 mirrored to −p.

    The integral action's pole (placed at −1e-4 rad/s for SB10AD) can come out of a
    reduction or polish at +1e-4 … +1e-3 rad/s: below every grid frequency the design saw, so
    the loop cannot tell, but the Rust filters rightly refuse an unstable K. A rank-one update
    A − 2p·v wᵀ (v, w the right and left eigenvectors, wᵀv = 1) moves exactly that eigenvalue
    to −p and leaves the others; the proof is then done on the corrected K. Returns (K, the
    poles mirrored)."""
    A = np.asarray(K.A, float)
    if A.size == 0:
        return K, []
    lam, V = np.linalg.eig(A)
    W = np.linalg.inv(V)  # rows: left eigenvectors with W V = I
    moved = []
    for i, p in enumerate(lam):
        if abs(p.imag) < 1e-12 * max(1.0, abs(p)) and 0 < p.real < 0.1 * w_floor:
            v = V[:, i].real
            w = W[i, :].real
            A = A - 2.0 * p.real * np.outer(v, w)
            moved.append(float(p.real))
    if not moved:
        return K, []
    return control.ss(A, K.B, K.C, K.D), moved


#: SLSQP rounds of the structure polish (each ≈ 10–30 s on the piezo loop)
_SP_ROUNDS = 2


def _structure_polish(P, K, blocks, reference_hz, G_full, gains, model, k_h, fs, sgains, rs_mu):
    """``structure_polish`` of :func:`design_feedback`: (K, {"before": µ, "after": µ})."""
    w = np.logspace(np.log10(2 * np.pi * 1e-3), np.log10(2 * np.pi * 1e6), 450)
    if reference_hz is not None:
        w = np.sort(np.append(w, 2 * np.pi * reference_hz * np.linspace(0.97, 1.03, 61)))
    rs_cap = max(0.8, float(rs_mu(K, w, P).max()))

    def acceptable(Kc):
        return (
            all(_feedback_stable(G_full, Kc, k) for k in gains)
            and float(rs_mu(Kc, w, P).max()) <= rs_cap
            and _sampled_check(model, Kc, k_h, fs, sgains, reference_hz)["all_stable"]
        )

    before = float(closed_loop_mu(P, K, blocks, w)[0].max())
    try:
        Kp, _ = polish_statespace(
            P, K, blocks, w, nmeas=1, ncon=1, rounds=_SP_ROUNDS, extra_stable=acceptable
        )
    except ValueError:  # e.g. a defective controller A: keep K
        return K, {"before": before, "after": before}
    # judged by µ of the returned K's own closed loop: polish_statespace's reported µ can
    # disagree with it (identified narrow_density, 600 Hz: reported 1.095, the K's own 12.13 at
    # 0.001 Hz; left for polish.py to explain)
    after = float(closed_loop_mu(P, Kp, blocks, w, check_stability=False)[0].max())
    if not after < before:
        return K, {"before": before, "after": before, "rejected": after}
    return Kp, {"before": before, "after": after}


def _feedback_stable(G, K, k: float) -> bool:
    """Closed-loop stability of u = K (r − y), y = k G u."""
    cl = control.feedback(k * control.ss(G) * control.ss(K), 1)
    return not cl.nstates or bool(np.max(np.linalg.eigvals(np.asarray(cl.A)).real) < 0)


def _stable_K(K) -> bool:
    """Every pole of K in the open left half plane (the Rust filters refuse any other K)."""
    return not K.nstates or bool(np.max(np.linalg.eigvals(np.asarray(K.A, float)).real) < 0)


def _stable_loop(P, K) -> bool:
    cl = lft_lower(P, K, 1, 1)
    return not cl.nstates or bool(np.max(np.linalg.eigvals(np.asarray(cl.A)).real) < 0)


def _weighted_fit(K_start, K_full, G, k_h, omega):
    """Refit the reduced controller's frequency response to K_full's, in complex log, weighted
    by |T| + 0.1|S| of the full loop: a relative controller error e changes L to L(1 + e), and the
    loop stays stable while |e T| < 1, so errors matter where |T| is large. The slow
    (near-integrator) pole is kept exactly; the rest of the numerator and denominator are fitted.
    """
    Kf = freqresp(K_full, omega)[:, 0, 0]
    L = freqresp(G, omega)[:, 0, 0] * k_h * Kf
    wt = np.abs(L / (1 + L)) + 0.1 * np.abs(1 / (1 + L))
    tf = control.tf(K_start)
    num, den = np.array(tf.num[0][0], float), np.array(tf.den[0][0], float)
    poles = np.roots(den)
    slow = poles[np.argmax(poles.real)]
    if abs(slow.imag) > 0 or len(den) < 2:
        return None
    q, _ = np.polydiv(den, [1.0, -slow.real])
    w0 = float(np.max(np.abs(poles))) or 1.0  # frequency scaling keeps coefficients O(1)
    k_q = w0 ** np.arange(len(q))[::-1]
    k_n = w0 ** np.arange(len(num))[::-1]
    qn, nn = q * k_q, num * k_n
    nn, qn = nn / qn[0], qn / qn[0]
    s = 1j * omega / w0
    base = s * w0 - slow.real
    nN = len(nn)

    def K_of(x):
        return np.polyval(x[:nN], s) / (np.polyval(np.concatenate([[1.0], x[nN:]]), s) * base)

    def res(x):
        e = np.log(K_of(x) / Kf)
        return np.concatenate([wt * e.real, wt * e.imag])

    from scipy.optimize import least_squares

    x = least_squares(res, np.concatenate([nn, qn[1:]]), method="lm", max_nfev=2000).x
    numK = x[:nN] / k_n
    denK = np.polymul(np.concatenate([[1.0], x[nN:]]) / k_q, [1.0, -slow.real])
    return control.ss(control.tf(numK, denK))


#: the weighted reduction is tried when the best plain one's µ exceeds this × K_full's
_WEIGHTED_IF = 1.25


def _best_reduction(P, K_full, order, omega, G, k_h, fast_hz, blocks=PIEZO_BLOCKS):
    """Candidates: balanced truncation (DC-matched or plain) with and without fast-mode
    stripping, and their |T|-weighted refits, each with its real right-half-plane poles slower
    than the grid mirrored (:func:`_mirror_slow_unstable_poles`); the one with the smallest
    robust-performance µ on ``omega`` among the stable controllers giving a stable loop wins
    (µ = inf if none does)."""
    cands = []
    for fh, keep_dc in ((fast_hz, True), (None, True), (fast_hz, False), (None, False)):
        try:
            Kr = reduce(K_full, order, keep_dc=keep_dc, fast_hz=fh)
        except ValueError:
            continue
        cands.append(Kr)
        Kw = _weighted_fit(Kr, K_full, G, k_h, omega) if Kr.nstates else None
        if Kw is not None and Kw.nstates <= order and np.all(np.isfinite(np.asarray(Kw.A))):
            cands.append(Kw)
        # residualising fast modes moves their DC gain into the feedthrough; the control
        # weight sees |w2(∞) K(∞)|, so also try each reduction made strictly proper
        for Kc in cands[-2:]:
            if Kc.nstates and np.any(np.asarray(Kc.D) != 0):
                cands.append(control.ss(Kc.A, Kc.B, Kc.C, np.zeros_like(np.asarray(Kc.D))))
    w_floor = float(np.min(omega))
    # score on the grid plus 100 kHz – 10 MHz: µ tends to |w2(∞) K(∞)| there (S → 1), which a
    # residualised feedthrough can push above the grid's peak (1.19 at 1 GHz on a 600 Hz design)
    omega = np.sort(np.concatenate([omega, 2 * np.pi * np.logspace(5, 7, 5)]))

    def pick(cands, best=None, best_mu=None):
        for Kc in cands:
            Kc, _ = _mirror_slow_unstable_poles(Kc, w_floor)
            if _stable_loop(P, Kc) and _stable_K(Kc):
                mu = closed_loop_mu(P, Kc, blocks, omega)[0]
            else:
                mu = np.full(len(omega), np.inf)
            if best is None or mu.max() < best_mu.max():
                best, best_mu = Kc, mu
        return best, best_mu

    best, best_mu = pick(cands)
    mu_full = float(closed_loop_mu(P, K_full, blocks, omega, check_stability=False)[0].max())
    if best is None or not best_mu.max() <= _WEIGHTED_IF * mu_full:
        # no plain reduction stabilises the loop, or the best loses > 25 % of K_full's µ: the
        # closed-loop weighted one, ‖k_h G S (K − K_r)‖∞ small keeps it stable and close
        # (paper bench, identified W_m, 20 Hz design: all eight 7-state reductions of the
        # 18-state K_full were unstable, weighted: proof µ 0.789; 600 Hz: plain 6.85 at 1 MHz
        # from a feedthrough, weighted 0.898). Only then: where a plain one is close, its
        # polish ends lower (the weighted one sits next to K_full, a local minimum of the
        # polish: 600 Hz paper model, 4 states, 1.79 against 1.41)
        weighted = []
        try:
            V = control.feedback(k_h * control.ss(G), control.ss(K_full))
            for keep_dc in (False, True):
                Kv = reduce_weighted(K_full, order, V, keep_dc=keep_dc)
                weighted.append(Kv)
                if Kv.nstates and np.any(np.asarray(Kv.D) != 0):
                    weighted.append(control.ss(Kv.A, Kv.B, Kv.C, np.zeros_like(np.asarray(Kv.D))))
        except (ValueError, np.linalg.LinAlgError):
            pass
        best, best_mu = pick(weighted, best, best_mu)
    if best is None:
        raise DesignInfeasible(f"K_full cannot be reduced to {order} states")
    return best, best_mu
