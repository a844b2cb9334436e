"""The internal-model channel of the composite controller (a disturbance observer through the model).

The model knows what y should be: ŷ = Ĝ Γ̂(u) on the u that was applied (Ĝ the ZOH of G with
its delay, Γ̂ the hysteresis model stepped on the clipped u), so d̂ = y − ŷ is the output
disturbance plus model error. Fed back through a causal stable inversion of the sampled plant
with its own smoothing F_d,

    Q = z^{−m} F_d / Ĝ_mp,      Ĝ Q = z^{−m} F_d · A(z),

(Ĝ_mp: Ĝ with its zeros outside the unit circle reflected inside, A the all-pass that leaves,
and the zeros near z = −1 that an inverse must not cancel replaced by their DC value; m the
samples that make Q causal), the correction c = Q d̂ enters beside the feed-forward Ĝ⁻¹F r,
inside Γ̂⁻¹ (``pms._core.CompositeController(observer_model=, observer_filter=)``). On an
exact model an output disturbance d then leaves

    y − F r = S_K · (1 − Ĝ Q) · d,

the feedback's sensitivity and the channel's in series: a step is gone after the m samples and
F_d's rise instead of after the feedback's time constant. d̂ carries the sensor noise, so F_d
is a separate low-corner Bessel, not the reference's F (the sine's exact F has |Ĝ⁻¹F| up to
1e4–4e5 between its harmonics); its corner trades the noise the channel lets into y for how
fast it removes a step (:func:`ObserverDesign.step_removal`).

Robustness: with the actual stage g·G (g the local hysteresis gain relative to Γ̂'s) the channel
closes a loop through (g − 1)·Ĝ Q, and |Ĝ Q| = |F_d| ≤ 1: stable for any g in (0, 2) by the
small-gain theorem on its own. With K beside it the loop is checked as it runs
(:func:`loop_matrices`, spectral radius over the sector), and against the identification's
multiplicative bound W_m (:func:`ObserverDesign.model_error_margin`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.linalg import toeplitz

from pms._checks import check_fs, check_hz
from pms._core import SosFilter, StateSpaceFilter
from pms.design.feedforward import _uncancellable, bessel_prefilter
from pms.errors import InvalidArgument
from pms.lti.analysis import filter_statespace
from pms.lti.discretize import discrete_zpk
from pms.lti.sos import sos_frequency_response, zpk_to_sos

__all__ = [
    "ObserverDesign",
    "channel_robustness",
    "design_observer",
    "loop_matrices",
    "step_rejection_bound",
]

#: Default corner (Hz) and order of the channel's smoothing F_d, chosen by measurement on
#: two_modes_disturbed (mixsyn, RMS µm, true y; off → on): square20 composite_ref 0.043 → 0.014,
#: sine600 composite_inner_ref 0.086 → 0.077. Order 6 keeps Q's answer to the 0.5 µm step
#: within the amplifier's headroom (18 V peak on the identified model; order 2 at 800 Hz needs
#: 4 kV); 1300 Hz reaches the −20 V rail on the sine, 800 Hz is slower and with the paper's
#: weights unstable in the sector.
DEFAULT_CORNER_HZ = 1000.0
DEFAULT_ORDER = 6


@dataclass
class ObserverDesign:
    """The channel: ``model`` (Ĝ, a StateSpaceFilter, D = 0) and ``filter`` (Q, a SosFilter),
    the z-plane (zeros, poles, gain) of Q and of Ĝ Q (``removal_zpk``: what y meets of d̂),
    F_d's ``corner_hz`` / ``order``, the causal delay ``delay_samples`` (m) and ``fs``."""

    fs: float
    corner_hz: float
    order: int
    delay_samples: int
    model: Any
    filter: Any
    q_zpk: tuple
    removal_zpk: tuple
    info: dict[str, Any] = field(default_factory=dict)

    def removal(self, f_hz: Any) -> np.ndarray:
        """Ĝ Q (e^{jωT}) at f_hz: the channel's complementary sensitivity (1 − it is S_q)."""
        f = np.atleast_1d(np.asarray(f_hz, dtype=float))
        return _zpk_response(self.removal_zpk, f, self.fs)

    def step_removal(self, n: int | None = None) -> dict[str, float]:
        """A unit output step through S_q = 1 − Ĝ Q on an exact model (no feedback):
        ``integral_ms`` = Σ s[k]² / fs (the ISE of a unit step; an exponential decay with time
        constant τ has τ/2), ``tau_ms`` = twice that, ``settle_ms`` (|s| < 2 % from there on)."""
        n = int(n if n is not None else round(0.02 * self.fs))
        s = 1.0 - _step(zpk_to_sos(*self.removal_zpk), n)
        ise = float(np.sum(s**2) / self.fs)
        big = np.nonzero(np.abs(s) >= 0.02)[0]
        settle = (big[-1] + 1) / self.fs if big.size else 0.0
        return {"integral_ms": 1e3 * ise, "tau_ms": 2e3 * ise, "settle_ms": 1e3 * settle}

    def noise_gain(self) -> float:
        """RMS of Ĝ Q n for unit white n: what of the sensor noise the channel puts into y."""
        h = _impulse(zpk_to_sos(*self.removal_zpk), round(0.05 * self.fs))
        return float(np.sqrt(np.sum(h**2)))

    def summary(self) -> dict[str, Any]:
        out = {
            "observer_corner_hz": self.corner_hz,
            "observer_order": self.order,
            "observer_delay_samples": self.delay_samples,
            "observer_noise_gain": self.noise_gain(),
        }
        out.update({f"observer_step_{k}": v for k, v in self.step_removal().items()})
        out.update(self.info)
        return out


def design_observer(
    model: Any,
    fs: float = 20000.0,
    *,
    corner_hz: float = DEFAULT_CORNER_HZ,
    order: int = DEFAULT_ORDER,
) -> ObserverDesign:
    """The internal-model channel of ``model`` (a ``PMSModel``) at ``fs``: Ĝ (ZOH of G with its
    delay, ``model.zoh_matrices``) and Q = z^{−m} F_d / Ĝ_mp, F_d a Bessel low-pass of
    ``order`` with its −3 dB corner at ``corner_hz`` (prewarped Tustin), unit DC gain of Ĝ Q."""
    fs = check_fs(fs)
    corner_hz = check_hz("corner_hz", corner_hz, fs)
    if isinstance(order, bool) or int(order) != order or not 1 <= order <= 8:
        raise InvalidArgument(f"order must be an integer in 1 … 8, got {order!r}")
    order = int(order)
    delay = float(getattr(model, "delay", 0.0))
    zd, pd, kd = discrete_zpk(model.G(), fs, "zoh", delay=delay)
    zd, pd = np.asarray(zd, complex), np.asarray(pd, complex)
    if kd == 0 or not np.all(np.abs(pd) < 1):
        raise InvalidArgument("the model's sampled G must be stable with a non-zero gain")
    bad = _uncancellable(zd)
    za, zb = zd[~bad], zd[bad]
    out = zb[np.abs(zb) >= 1.0 - 1e-9]  # reflected: Ĝ Q keeps an all-pass for them
    near = zb[np.abs(zb) < 1.0 - 1e-9]  # inside, near −1: replaced by their DC value
    F = bessel_prefilter(order, corner_hz)
    zF, pF, kF = discrete_zpk(F, fs, "tustin", prewarp_hz=corner_hz)
    # Ĝ_mp = kd Π(z − za) Π(1 − c z) Π(1 − c') / Π(z − p): (1 − c z) = −c (z − 1/c)
    m = len(pd) - len(za) - len(out)
    q_z = np.concatenate([pd, zF])
    q_p = np.concatenate([za, 1.0 / out, np.zeros(m), pF])
    q_k = kF / (kd * np.prod(-out) * np.prod(1.0 - near))
    q_z, q_p = _cancel_origin(q_z, q_p)
    # Ĝ Q = z^{−m} F_d Π (z − c)/(1 − c z) Π (z − c')/(1 − c')
    t_z = np.concatenate([out, near, zF])
    t_p = np.concatenate([1.0 / out, np.zeros(m + len(near)), pF])
    t_k = kF / (np.prod(-out) * np.prod(1.0 - near))
    t_z, t_p = _cancel_origin(t_z, t_p)
    q_zpk = (q_z, q_p, float(np.real(q_k)))
    t_zpk = (t_z, t_p, float(np.real(t_k)))
    dc = _zpk_response(t_zpk, np.array([0.0]), fs)[0]
    if not abs(dc - 1.0) < 1e-6:
        raise AssertionError(f"Ĝ Q has DC gain {dc}, not 1")  # a bug, not bad input
    A, B, C, D = (np.array(x, dtype=float) for x in model.zoh_matrices(fs))
    if np.any(np.asarray(D) != 0):
        raise InvalidArgument("the model's sampled G has direct feedthrough")
    G_hat = StateSpaceFilter(A, B, C, 0.0)
    Q = SosFilter(zpk_to_sos(*q_zpk))
    f = np.logspace(0, np.log10(0.45 * fs), 400)
    info = {
        "observer_q_peak": float(np.max(np.abs(_zpk_response(q_zpk, f, fs)))),
        # [re, im] pairs (JSON has no complex numbers)
        "observer_reflected_zeros": [[float(c.real), float(c.imag)] for c in out],
        "observer_replaced_zeros": [[float(c.real), float(c.imag)] for c in near],
    }
    return ObserverDesign(fs, float(corner_hz), order, int(m), G_hat, Q, q_zpk, t_zpk, info)


def _cancel_origin(z: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Drop as many zeros at the origin as there are poles there (and the other way)."""
    z0, p0 = np.abs(z) < 1e-14, np.abs(p) < 1e-14
    k = min(int(z0.sum()), int(p0.sum()))
    zi, pi = np.nonzero(z0)[0][:k], np.nonzero(p0)[0][:k]
    return np.delete(z, zi), np.delete(p, pi)


def _zpk_response(zpk: tuple, f: np.ndarray, fs: float) -> np.ndarray:
    return sos_frequency_response(zpk_to_sos(*zpk), f, fs)


def _step(sos: np.ndarray, n: int) -> np.ndarray:
    import scipy.signal as sg

    return sg.sosfilt(sos, np.ones(n))


def _impulse(sos: np.ndarray, n: int) -> np.ndarray:
    import scipy.signal as sg

    x = np.zeros(n)
    x[0] = 1.0
    return sg.sosfilt(sos, x)


def loop_matrices(
    model: Any,
    fs: float,
    *,
    gain: float,
    k_h: float,
    variant: str,
    feedback: Any | None = None,
    inner_feedback: Any | None = None,
    observer: ObserverDesign | None = None,
    model_gain: float | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The sampled closed loop as it runs, linearised, r = 0: (A, B, C, D) from
    [d, w] to [y, p]: d an output disturbance (µm, added to what is measured), w a signal added
    at the stage's linear input (µm, for a multiplicative error there), y the output, p the
    stage's linear input (µm, without w).

    Γ is the local gain ``gain`` (µm/V) and Γ̂⁻¹ its inverse at ``k_h``; the channel's Γ̂ runs
    at ``model_gain`` (default ``gain``: the hysteresis model exact, its slope moving with Γ's;
    ``k_h``: the model fixed at the nominal slope while Γ's moves through the sector).
    ``feedback``: K as it runs (V/µm outer, µm/µm inner), ``inner_feedback`` R (µm/µm)."""
    if variant not in ("outer", "inner"):
        raise InvalidArgument(f"variant must be 'outer' or 'inner', got {variant!r}")
    g_hat = gain if model_gain is None else float(model_gain)
    Ap, Bp, Cp, _ = (np.atleast_2d(np.asarray(m, dtype=float)) for m in model.zoh_matrices(fs))
    Bp, Cp = Bp.reshape(-1, 1), Cp.reshape(1, -1)

    def ss(f: Any) -> tuple:
        if f is None:
            return (np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), 0.0)
        return filter_statespace(f)

    Ak, Bk, Ck, Dk = ss(feedback)
    Ar, Br, Cr, Dr = ss(inner_feedback)
    if observer is not None:
        Am, Bm, Cm, _ = filter_statespace(observer.model)
        Aq, Bq, Cq, Dq = filter_statespace(observer.filter)
    else:
        Am, Bm, Cm = np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0))
        Aq, Bq, Cq, Dq = np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), 0.0
    blocks = [(Ap, Bp), (Ak, Bk), (Ar, Br), (Am, Bm), (Aq, Bq)]
    sizes = [a.shape[0] for a, _ in blocks]
    N = sum(sizes)
    off = np.cumsum([0, *sizes])
    nin = 2  # d, w

    def row(block: int, Cb: np.ndarray) -> np.ndarray:
        r = np.zeros(N + nin)
        r[off[block] : off[block + 1]] = Cb.reshape(-1)
        return r

    e_d = np.zeros(N + nin)
    e_d[N] = 1.0
    e_w = np.zeros(N + nin)
    e_w[N + 1] = 1.0
    y = row(0, Cp) + e_d  # measured y (the disturbance is in it)
    y_true = row(0, Cp)
    e = -y
    fb = row(1, Ck) + Dk * e
    fr = row(2, Cr) + Dr * e
    d_hat = y - row(3, Cm)
    c = row(4, Cq) + Dq * d_hat
    if variant == "outer":
        u = (fr - c) / k_h + fb
    else:
        u = (fb + fr - c) / k_h
    p = gain * u
    v = g_hat * u
    A = np.zeros((N, N))
    B = np.zeros((N, nin))
    inputs = [p + e_w, e, e, v, d_hat]
    for i, ((Ab, Bb), sig) in enumerate(zip(blocks, inputs, strict=True)):
        sl = slice(off[i], off[i + 1])
        A[sl, sl] += Ab
        A[sl, :] += Bb @ sig[:N].reshape(1, -1)
        B[sl, :] += Bb @ sig[N:].reshape(1, -1)
    C = np.vstack([y_true[:N], p[:N]])
    D = np.vstack([y_true[N:], p[N:]])
    return A, B, C, D


def spectral_radius(A: np.ndarray) -> float:
    """max |eig(A)| (0 for an empty A)."""
    return float(np.max(np.abs(np.linalg.eigvals(A)))) if A.size else 0.0


def frequency_response(
    mats: tuple[np.ndarray, ...], f_hz: np.ndarray, fs: float, out: int, inp: int
) -> np.ndarray:
    """C (zI − A)⁻¹ B + D from input ``inp`` to output ``out`` at z = e^{j2πf/fs}."""
    import control

    A, B, C, D = mats
    sys = control.ss(A, B[:, [inp]], C[[out], :], D[[out]][:, [inp]], 1.0 / fs)
    z = np.exp(2j * np.pi * np.asarray(f_hz, float) / fs)
    return np.asarray(sys(z), complex).reshape(-1)


def channel_robustness(
    model: Any,
    fs: float,
    *,
    k_h: float,
    variant: str,
    sector: tuple[float, float],
    observer: ObserverDesign | None,
    feedback: Any | None = None,
    inner_feedback: Any | None = None,
    model_error: Any | None = None,
    n: int = 7,
) -> dict[str, float]:
    """The sampled loop with the channel (and K, R) as it runs, over the hysteresis sector:

    - ``radius_exact``: max spectral radius at n gains g across ``sector`` (µm/V) with the
      channel's Γ̂ moving with Γ (an exact hysteresis model: the local slope is the same);
    - ``radius_frozen``: the same with Γ̂ held at k_h while Γ moves through the sector (the
      hysteresis model wrong by the whole sector: the pessimistic case);
    - ``model_error_peak`` (with ``model_error``, the identification's W_m(s), relative to
      G·e^{−s·delay} at the stage's input): max over frequency of |W_m · M| at g = k_h, M the
      loop seen from the stage's input (robustly stable against every such error if < 1), and
      ``model_error_peak_without`` the same without the channel.
    """
    lo, hi = (float(x) for x in sector)
    kw = {"k_h": k_h, "variant": variant, "feedback": feedback, "inner_feedback": inner_feedback}
    gains = np.linspace(lo, hi, n)
    out = {
        "radius_exact": max(
            spectral_radius(loop_matrices(model, fs, gain=g, observer=observer, **kw)[0])
            for g in gains
        ),
        "radius_frozen": max(
            spectral_radius(
                loop_matrices(model, fs, gain=g, observer=observer, model_gain=k_h, **kw)[0]
            )
            for g in gains
        ),
    }
    if model_error is not None:
        from pms.lti.analysis import freqresp_hz

        f = np.logspace(0, np.log10(0.49 * fs), 600)
        w = np.abs(freqresp_hz(model_error, f))
        for key, obs in (("model_error_peak", observer), ("model_error_peak_without", None)):
            mats = loop_matrices(model, fs, gain=k_h, observer=obs, **kw)
            out[key] = float(np.max(w * np.abs(frequency_response(mats, f, fs, 1, 1))))
    return out


def step_rejection_bound(
    model: Any,
    fs: float,
    *,
    step_um: float,
    u_base: Any,
    slope: float,
    u_min: float | None = None,
    u_max: float | None = None,
) -> dict[str, float]:
    """The least squared error any causal controller can leave after an output step of
    ``step_um`` appears in y at sample 0, with the command otherwise at ``u_base`` (V, one
    value per sample of the horizon) and the limits [u_min, u_max] (default the model's).

    The best correction Δu[k] (k ≥ 0, known from the step's first sample on, which is all a
    controller can know) is the bounded least-squares solution of G·(slope·Δu) = −step over the
    horizon (``scipy.optimize.lsq_linear``), G the model's ZOH with its delay and ``slope`` the
    hysteresis' local gain (µm/V). Returns ``ise_um2_s`` (Σ e²/fs), ``ise_unit_ms`` (the same for a
    unit step, ms, comparable with :meth:`ObserverDesign.step_removal`) and ``peak_V`` (the
    largest |Δu| the bound uses)."""
    import scipy.optimize

    fs = check_fs(fs)
    u0 = np.asarray(u_base, dtype=float).reshape(-1)
    if u0.size < 2 or not np.all(np.isfinite(u0)):
        raise InvalidArgument("u_base must be a finite 1-D array of at least 2 samples")
    if not (np.isfinite(step_um) and np.isfinite(slope) and slope > 0):
        raise InvalidArgument(f"step_um must be finite and slope > 0, got {step_um}, {slope}")
    lo = float(model.u_min if u_min is None else u_min)
    hi = float(model.u_max if u_max is None else u_max)
    if not lo < hi:
        raise InvalidArgument(f"u_min must be below u_max, got {lo}, {hi}")
    n = u0.size
    A, B, C, _ = (np.atleast_2d(np.asarray(m, dtype=float)) for m in model.zoh_matrices(fs))
    h = np.zeros(n)  # impulse response: y[k] from u[0] (h[0] = D = 0)
    x = B.reshape(-1).copy()
    c = C.reshape(-1)
    for k in range(1, n):
        h[k] = c @ x
        x = A @ x
    T = toeplitz(h, np.zeros(n)) * slope
    # Δu moves u from u_base towards the limits (u_base itself is allowed, even outside them)
    lb = np.minimum(lo - u0, 0.0)
    ub = np.maximum(hi - u0, 0.0)
    du = scipy.optimize.lsq_linear(T, -float(step_um) * np.ones(n), bounds=(lb, ub)).x
    e = float(step_um) + T @ du
    ise = float(np.sum(e**2) / fs)
    unit = 1e3 * ise / float(step_um) ** 2 if step_um != 0 else 0.0
    return {"ise_um2_s": ise, "ise_unit_ms": unit, "peak_V": float(np.max(np.abs(du)))}
