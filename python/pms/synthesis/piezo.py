"""The piezo feedback design (paper §4.1, §5.2) and the paper's eq. (27) cross-check.

The loop (units: y, r, d, n in µm; u in V):

    y  = G · Γ(u) + d,        Γ(u) ≈ k_h (1 + w_u Δ_u) u,  |Δ_u| ≤ 1
    e_m = w_r r − y − w_n n   (the measured tracking error, µm: what K sees and w1 weights)
    u  = K e_m                (V)

The hysteresis Γ is treated as a static input-multiplicative gain uncertainty: k_h and w_u are
*derived* from the Preisach model (:func:`hysteresis_gain`). The generalised plant P has
exogenous inputs [w_Δ, d, r, n], control u, outputs [z_Δ = w_u u, z1 = w1 e_m, z2 = w2 u, e_m], and
the µ-structure diag(Δ_u (1×1), Δ_P (3×2)): robust performance µ < 1 means that for every
hysteresis slope in [k_min, k_max] the weighted map [d; r; n] → [w1 e_m; w2 u] has H∞ norm < 1,
in particular |S| < 1/|w1| and |K S| < 1/|w2|.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import control
import numpy as np

from .dk import check_omega, closed_loop_mu, dk_iteration, freqresp
from .hinf import as_statespace, hinf, lft_lower
from .polish import polish_controller
from .reduce import reduce

__all__ = [
    "PIEZO_BLOCKS",
    "FeedbackDesign",
    "HysteresisGain",
    "design_feedback",
    "hysteresis_gain",
    "loop_margins",
    "paper_eq27_check",
    "paper_eq27_controller",
    "piezo_plant",
]

#: µ-structure of :func:`piezo_plant`: Δ_u (1×1) then the performance block Δ_P (3 × 2)
PIEZO_BLOCKS = [(1, 1), (3, 2)]


@dataclass(frozen=True)
class HysteresisGain:
    """The hysteresis as a gain sector, from the Preisach model's branches.

    k_min, k_max : extreme chord slopes (µm/V) over all monotone branches (major loop and
    first-order reversal curves) for input excursions of at least ``min_excursion`` V.
    k_h = (k_min + k_max)/2 is the nominal gain, w_u = (k_max − k_min)/(k_max + k_min) the relative
    uncertainty, so that k_h(1 + w_u δ), δ ∈ [−1, 1], covers exactly [k_min, k_max].
    k_chord : the major loop's overall slope, output span / input span (µm/V).
    """

    k_h: float
    w_u: float
    k_min: float
    k_max: float
    k_chord: float
    min_excursion: float


def _branch_chords(u, y, min_du):
    """Min and max chord slope between points of one monotone branch at least min_du apart."""
    du = u[None, :] - u[:, None]
    dy = y[None, :] - y[:, None]
    mask = np.abs(du) >= min_du * (1 - 1e-12)
    if not np.any(mask):
        return np.inf, -np.inf
    s = dy[mask] / du[mask]
    return float(s.min()), float(s.max())


def hysteresis_gain(
    H,
    u_min: float | None = None,
    u_max: float | None = None,
    *,
    min_excursion: float = 0.1,
    n_reversals: int = 24,
    n_points: int = 81,
) -> HysteresisGain:
    """Gain sector of a Preisach operator over the operating range [u_min, u_max] (V).

    The branches examined are the two major-loop branches and the first-order reversal curves
    (rise from u_min to a reversal u_r, then fall; fall from u_max to u_r, then rise) at
    ``n_reversals`` reversal voltages. On each monotone branch every chord between two points at
    least ``min_excursion``·(u_max − u_min) apart gives a slope. Excursions must be bounded
    below: right after a reversal a Preisach operator with a bounded density has zero slope, so
    the incremental gain of an arbitrarily small excursion is 0 and no gain sector with k_min > 0
    would cover it; ``min_excursion`` is the smallest excursion for which the uncertainty model
    is required to hold (this function's default, 10 %, is 14 V on the paper's amplifier;
    :func:`design_feedback` uses 25 %, the paper's 20 µm peak-to-peak sine, and says why).

    ``H`` is not modified (a copy is stepped).
    """
    lo = float(H.u_min if u_min is None else u_min)
    hi = float(H.u_max if u_max is None else u_max)
    if not (np.isfinite(lo) and np.isfinite(hi) and hi > lo):
        raise ValueError(f"operating range must satisfy u_min < u_max, got [{lo}, {hi}]")
    if not (0 < min_excursion < 1):
        raise ValueError(
            f"min_excursion must be a fraction of the range in (0, 1), got {min_excursion}"
        )
    span = hi - lo
    min_du = min_excursion * span
    Hc = H.copy()
    kmin, kmax = np.inf, -np.inf

    def run(path):
        Hc.reset()
        return Hc.apply(np.asarray(path, dtype=float))

    branches = []
    up = np.linspace(lo, hi, n_points)
    y = run(np.concatenate([[lo], up, up[::-1]]))[1:]
    branches += [(up, y[:n_points]), (up[::-1], y[n_points:])]
    for ur in np.linspace(lo + min_du, hi - min_du, n_reversals):
        # rise to ur, then the descending first-order reversal curve down to lo
        rise = np.linspace(lo, ur, n_points)
        fall = np.linspace(ur, lo, n_points)
        yy = run(np.concatenate([[lo], rise, fall[1:]]))[1:]
        branches.append((fall, yy[n_points - 1 :]))
        # fall to ur from the top, then the ascending reversal curve up to hi
        fall = np.linspace(hi, ur, n_points)
        rise = np.linspace(ur, hi, n_points)
        yy = run(np.concatenate([[hi], fall, rise[1:]]))[1:]
        branches.append((rise, yy[n_points - 1 :]))
    for bu, by in branches:
        a, b = _branch_chords(bu, by, min_du)
        kmin, kmax = min(kmin, a), max(kmax, b)
    if not (np.isfinite(kmin) and kmin > 0):
        raise ValueError(
            "the hysteresis has a non-positive chord slope over the operating "
            f"range (k_min = {kmin}); it cannot be modelled as a gain sector"
        )
    yl = run(np.array([lo, hi]))
    k_chord = float((yl[1] - yl[0]) / span)
    return HysteresisGain(
        k_h=0.5 * (kmin + kmax),
        w_u=(kmax - kmin) / (kmax + kmin),
        k_min=kmin,
        k_max=kmax,
        k_chord=k_chord,
        min_excursion=min_du,
    )


def _ss_parts(sys):
    s = control.ss(sys)
    return tuple(np.asarray(x, float) for x in (s.A, s.B, s.C, s.D))


def piezo_plant(G, k_h: float, w_u, w1, w2, wr: float, wn: float) -> control.StateSpace:
    """Generalised plant for the piezo loop (see the module docstring for the equations).

    Inputs [w_Δ, d, r, n, u], outputs [z_Δ, z1, z2, e_m]. G, w1, w2 and w_u (a number or a SISO
    system) must be continuous-time SISO; k_h > 0.
    """
    G = as_statespace(G, "G")
    if G.ninputs != 1 or G.noutputs != 1:
        raise ValueError(f"G must be SISO, has {G.ninputs} inputs and {G.noutputs} outputs")
    w1 = as_statespace(control.ss([], [], [], [[float(w1)]]) if np.isscalar(w1) else w1, "w1")
    w2 = as_statespace(control.ss([], [], [], [[float(w2)]]) if np.isscalar(w2) else w2, "w2")
    wu = as_statespace(control.ss([], [], [], [[float(w_u)]]) if np.isscalar(w_u) else w_u, "w_u")
    for s, nm in ((w1, "w1"), (w2, "w2"), (wu, "w_u")):
        if s.ninputs != 1 or s.noutputs != 1:
            raise ValueError(f"{nm} must be SISO")
    if not (np.isfinite(k_h) and k_h > 0):
        raise ValueError(f"k_h must be a positive gain (µm/V), got {k_h}")
    Ag, Bg, Cg, Dg = _ss_parts(G)
    A1, B1, C1, D1 = _ss_parts(w1)
    A2, B2, C2, D2 = _ss_parts(w2)
    Au, Bu, Cu, Du = _ss_parts(wu)
    ng, n1, n2, nu = Ag.shape[0], A1.shape[0], A2.shape[0], Au.shape[0]
    n = ng + n1 + n2 + nu
    ig, i1, i2, iu = (
        slice(0, ng),
        slice(ng, ng + n1),
        slice(ng + n1, ng + n1 + n2),
        slice(ng + n1 + n2, n),
    )
    # input vector [wΔ, d, r, n, u]; plant input v = k_h (wΔ + u)
    Bv = k_h * np.array([[1.0, 0, 0, 0, 1.0]])
    # e_m = wr r − d − (Cg xg + Dg v) − wn n   (the measured error, what K and w1 see)
    Ce = np.zeros((1, n))
    Ce[:, ig] = -Cg
    De = np.array([[0.0, -1.0, wr, -wn, 0.0]]) - Dg @ Bv
    eu = np.array([[0.0, 0, 0, 0, 1.0]])
    A = np.zeros((n, n))
    B = np.zeros((n, 5))
    A[ig, ig] = Ag
    B[ig] = Bg @ Bv
    A[i1, i1] = A1
    A[i1] += B1 @ Ce
    B[i1] = B1 @ De
    A[i2, i2] = A2
    B[i2] = B2 @ eu
    A[iu, iu] = Au
    B[iu] = Bu @ eu
    C = np.zeros((4, n))
    D = np.zeros((4, 5))
    C[0, iu] = Cu[0]
    D[0] = (Du @ eu)[0]
    C[1] = (D1 @ Ce)[0]
    C[1, i1] += C1[0]
    D[1] = (D1 @ De)[0]
    C[2, i2] = C2[0]
    D[2] = (D2 @ eu)[0]
    C[3] = Ce[0]
    D[3] = De[0]
    return control.ss(A, B, C, D)


def loop_margins(G, K, k: float = 1.0) -> dict:
    """Margins of the negative-feedback loop L = k·G·K (u = K (r − y)).

    Returns stable (closed loop), gm (gain margin, ratio), pm (deg), crossover_hz,
    S_20hz = |S(j2π·20)|, S_600hz = |S(j2π·600)|, L_20hz = |L(j2π·20)|.
    """
    L = control.ss(k * control.ss(G) * control.ss(K))
    cl = control.feedback(L, 1)
    stable = bool(np.all(np.linalg.eigvals(np.asarray(cl.A)).real < 0)) if cl.nstates else True
    with np.errstate(over="ignore", invalid="ignore"):  # its polynomial step on high orders
        gm, pm, _, _, wc, _ = control.stability_margins(L, returnall=False)

    def absS(f):
        Lj = complex(freqresp(L, [2 * np.pi * f])[0, 0, 0])
        return abs(1.0 / (1.0 + Lj)), abs(Lj)

    s20, l20 = absS(20.0)
    s600, _ = absS(600.0)
    return {
        "stable": stable,
        "gm": float(gm),
        "pm": float(pm),
        "crossover_hz": float(wc / (2 * np.pi)) if np.isfinite(wc) else float("nan"),
        "S_20hz": s20,
        "S_600hz": s600,
        "L_20hz": l20,
    }


def paper_w1():
    """w1 = 350π/(s + 1e-4): 1/µm on the tracking error; |S| ≤ 1/|w1| (0.114 at 20 Hz)."""
    return control.tf([350 * np.pi], [1.0, 1e-4])


def paper_w2():
    """w2 = 0.1 (s + 1000π)/(s + 10000π) on the control (1/V): |K S| ≤ 1/|w2| V/µm."""
    return control.tf([0.1, 0.1 * 1000 * np.pi], [1.0, 10000 * np.pi])


def reference_weight(reference_hz: float, gain: float, zeta: float = 0.05):
    """Lightly damped resonant term gain·2ζω_r s/(s² + 2ζω_r s + ω_r²): |·| = gain at ω_r.

    Added to w1 it asks for |S(jω_r)| ≤ 1/gain: the controller must contain (nearly) a model of
    the reference, a resonance at ω_r (internal-model principle).
    """
    wr_ = 2 * np.pi * reference_hz
    return control.tf([gain * 2 * zeta * wr_, 0.0], [1.0, 2 * zeta * wr_, wr_**2])


@dataclass
class FeedbackDesign:
    """Result of :func:`design_feedback` (see there for what each field means)."""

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
      performance against this weight is not reachable with ≤ 4 states (µ ≈ 1.4 on the paper
      model); what is kept is robust stability (``robust_stability["mu_peak"]`` < 1) and the
      loop's stability over the slope range. Discretise such a K with ``prewarp_hz`` =
      reference_hz (Tustin moves 600 Hz by 2 Hz at 20 kHz otherwise, more than the band).

    The design uses ``model.G_ev()`` (no creep; the creep is a slow ≈10 % gain change with unity
    high-frequency gain that the integral action removes) when ``simplify`` and the model has
    it, else ``model.G()``; the margins and the robust-stability scan use the full ``model.G()``.
    ``method="dk"`` runs µ-synthesis (:func:`dk_iteration`) once per D-scale order in
    ``d_orders``; ``"mixsyn"`` one H∞ synthesis on the same plant (all channels lumped in one
    full block). Each K_full is reduced to ≤ ``order`` states (modes above ``fast_hz``
    residualised first, then balanced truncation keeping DC, and a |T|-weighted refit), and the
    reduced controller with the smallest robust-performance µ is kept with its K_full. With
    ``polish`` (default: for ``method="dk"`` only, so that "mixsyn" stays plain H∞) its poles, zeros and gain are then tuned (order kept) to lower µ on the dense
    grid ``omega_check`` (:func:`~pms.synthesis.polish.polish_controller`), accepting only
    steps that keep the loop stable for every slope in [0.01 k_min, k_max] with the full G and
    the robust-stability µ below max(0.8, that of the reduction).

    Grids: ``omega`` (rad/s, default 160 points, 0.01 Hz – 10 kHz) is the D-K grid; every µ
    reported (``mu_peak``, ``mu_peak_full``, ``mu``, the robust-stability µ) is computed on
    ``omega_check`` (default 2000 log-spaced points, 0.01 Hz – 100 kHz, plus a ±2 % band of 81
    points around ``reference_hz``), which is also returned as ``omega``.

    Returns a :class:`FeedbackDesign` with ``K`` (reduced; u = K·(r − y), V per µm), ``K_full``,
    ``k_h``, ``w_u``, ``hysteresis`` (the whole sector), ``mu_peak`` (robust-performance µ of the
    reduced K on ``omega_check``), ``mu_peak_full``, ``gamma``, ``history``, ``margins`` (of
    k_h·G·K: stable, gm, pm, crossover_hz, S_20hz, S_600hz), ``weights``, ``robust_stability``
    (closed-loop stability of k·G·K for k over [k_min, k_max] and down to 1 % of k_min, and
    ``mu_peak``: the robust-stability µ, max over ω of |w_u k_h K G/(1 + k_h K G)| on the design
    plant, < 1 ⇔ stable for every complex gain k_h(1 + w_u Δ), |Δ| ≤ 1).
    """
    if method not in ("dk", "mixsyn"):
        raise ValueError(f"method must be 'dk' or 'mixsyn', got {method!r}")
    if not isinstance(order, (int, np.integer)) or order < 1:
        raise ValueError(f"order must be a positive integer, got {order!r}")
    for v, nm in ((wr, "wr"), (wn, "wn")):
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"{nm} must be a positive finite number, got {v!r}")
    G_full = as_statespace(model.G(), "model.G()")
    G_design = G_full
    if simplify and hasattr(model, "G_ev"):
        G_design = as_statespace(model.G_ev(), "model.G_ev()")
    hg = hysteresis_gain(model.hysteresis, model.u_min, model.u_max, min_excursion=min_excursion)
    w1 = paper_w1() if w1 is None else w1
    w2 = paper_w2() if w2 is None else w2
    w1_design = w1
    if reference_hz is not None:
        if not (np.isfinite(reference_hz) and reference_hz > 0):
            raise ValueError(f"reference_hz must be a positive frequency, got {reference_hz!r}")
        w1_design = control.tf(w1) + reference_weight(reference_hz, reference_gain, reference_zeta)
    P = piezo_plant(G_design, hg.k_h, hg.w_u, w1_design, w2, wr, wn)
    if omega is None:
        omega = np.logspace(np.log10(2 * np.pi * 0.01), np.log10(2 * np.pi * 1e4), 160)
        if reference_hz is not None:
            omega = np.sort(np.append(omega, 2 * np.pi * reference_hz * np.linspace(0.9, 1.1, 21)))
    omega = check_omega(omega)
    if omega_check is None:
        omega_check = np.logspace(np.log10(2 * np.pi * 0.01), np.log10(2 * np.pi * 1e5), 2000)
        if reference_hz is not None:
            omega_check = np.sort(
                np.append(omega_check, 2 * np.pi * reference_hz * np.linspace(0.98, 1.02, 81))
            )
    omega_check = check_omega(omega_check)
    designs = []  # (K_full, gamma, history, µ of K_full)
    if method == "dk":
        for d_order in d_orders:
            res = dk_iteration(
                P,
                nmeas=1,
                ncon=1,
                blocks=PIEZO_BLOCKS,
                omega=omega,
                max_iter=max_iter,
                d_order=int(d_order),
                progress=progress,
            )
            designs.append((res.K, res.gamma, res.history, res.mu_peak))
    else:
        r = hinf(P, 1, 1)
        mu_full = float(closed_loop_mu(P, r.K, PIEZO_BLOCKS, omega, check_stability=False)[0].max())
        designs.append(
            (
                r.K,
                r.gamma,
                [
                    {
                        "iteration": 1,
                        "gamma": r.gamma,
                        "mu_peak": mu_full,
                        "order": r.K.nstates,
                        "seconds": float("nan"),
                    }
                ],
                mu_full,
            )
        )
    # a higher D-scale order lowers µ of K_full but makes K_full harder to reduce: reduce each
    # design and keep the one whose *reduced* controller has the smallest µ
    best = None
    for K_full, gamma, history, mu_full in designs:
        K, mu = _best_reduction(P, K_full, order, omega, G_design, hg.k_h, fast_hz)
        if best is None or mu.max() < best[1].max():
            best = (K, mu, K_full, gamma, history, mu_full)
    K, mu, K_full, gamma, history, mu_full = best
    gains = np.concatenate([[0.01 * hg.k_min], np.linspace(hg.k_min, hg.k_max, 9)])

    def rs_mu(Kc):
        return float(np.abs(freqresp(lft_lower(P, Kc, 1, 1), omega_check)[:, 0, 0]).max())

    # robust performance µ ≥ robust stability µ, but when it is above 1 anyway (the
    # reference-aware weight) lowering it can spend the stability margin: a polish step must
    # keep the robust-stability µ below max(0.8, the reduction's)
    rs_cap = max(0.8, rs_mu(K)) if np.isfinite(mu.max()) else np.inf

    def acceptable(Kc):
        return rs_mu(Kc) <= rs_cap and all(_feedback_stable(G_full, Kc, k) for k in gains)

    if polish is None:
        polish = method == "dk"
    if polish and np.isfinite(mu.max()):
        try:
            K, mu = polish_controller(P, K, PIEZO_BLOCKS, omega_check, extra_stable=acceptable)
        except ValueError:  # a structure the polish does not handle: keep the reduction
            mu = closed_loop_mu(P, K, PIEZO_BLOCKS, omega_check)[0]
    elif np.isfinite(mu.max()):
        mu = closed_loop_mu(P, K, PIEZO_BLOCKS, omega_check)[0]
    else:
        mu = np.full(len(omega_check), np.inf)
    mu_full = float(
        closed_loop_mu(P, K_full, PIEZO_BLOCKS, omega_check, check_stability=False)[0].max()
    )
    margins = loop_margins(G_full, K, hg.k_h)
    rs = [_feedback_stable(G_full, K, k) for k in gains]
    M = freqresp(lft_lower(P, K, 1, 1), omega_check)
    return FeedbackDesign(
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
        weights={"w1": w1_design, "w2": w2, "wr": wr, "wn": wn, "w_u": hg.w_u, "k_h": hg.k_h},
        method=method,
        P=P,
        omega=omega_check,
        mu=mu,
        robust_stability={
            "gains": gains,
            "stable": rs,
            "all_stable": bool(all(rs)),
            "mu_peak": float(np.abs(M[:, 0, 0]).max()),
        },
    )


def _feedback_stable(G, K, k: float) -> bool:
    """Closed-loop stability of u = K (r − y), y = k G u."""
    cl = control.feedback(k * control.ss(G) * control.ss(K), 1)
    return not cl.nstates or bool(np.max(np.linalg.eigvals(np.asarray(cl.A)).real) < 0)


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


def _best_reduction(P, K_full, order, omega, G, k_h, fast_hz):
    """Candidates: balanced truncation (DC-matched or plain) with and without fast-mode
    stripping, and their
    |T|-weighted refits; the one with the smallest robust-performance µ on ``omega`` among those
    giving a stable loop wins (µ = inf if none does)."""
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
    best, best_mu = None, None
    for Kc in cands:
        if _stable_loop(P, Kc):
            mu = closed_loop_mu(P, Kc, PIEZO_BLOCKS, omega)[0]
        else:
            mu = np.full(len(omega), np.inf)
        if best is None or mu.max() < best_mu.max():
            best, best_mu = Kc, mu
    if best is None:
        raise ValueError(f"K_full cannot be reduced to {order} states")
    return best, best_mu


def paper_eq27_controller() -> control.TransferFunction:
    """The paper's printed K_FB, eq. (27), as printed (the text calls it order 4; it has three
    poles and three zeros): 1903075 (s+31360)(s+566.9)(s+0.313)/((s+19830)(s+2951)(s+923.7))."""
    num = 1903075 * np.poly([-31360.0, -566.9, -0.313])
    den = np.poly([-19830.0, -2951.0, -923.7])
    return control.tf(num, den)


def paper_eq27_check(model) -> dict:
    """Cross-check of the paper's eq. (27) controller on ``model`` (not a design target).

    The controller is closed around L = Γ-gain · G · K27 with the Γ gain the major loop's chord
    slope, once with y in µm (gain in µm/V) and once with y in metres (gain × 1e-6, i.e. about
    5.7e-7 m/V for the paper's 80 µm over 140 V). Returns {"um": margins, "m": margins} (see
    :func:`loop_margins`) and the gain used. With the paper's plant: in µm the loop is unstable;
    in metres it is stable with a gain margin near 1.1 and almost no loop gain at 20 Hz — so the
    printed controller neither matches the paper's units nor delivers the claimed tracking.
    """
    hg = hysteresis_gain(model.hysteresis, model.u_min, model.u_max)
    K27 = paper_eq27_controller()
    G = model.G()
    return {
        "k_chord_um_per_V": hg.k_chord,
        "um": loop_margins(G, K27, hg.k_chord),
        "m": loop_margins(G, K27, hg.k_chord * 1e-6),
    }
