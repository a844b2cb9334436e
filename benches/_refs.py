"""Reference implementations and the loop fixture of the benchmark suite (benches/run.py).

* :func:`loop_fixture` — the blocks of one composite loop at 20 kHz, built here from the paper's
  numbers with numpy/scipy only (so the suite does not depend on the design code it times):
  the plant G (τ, amplifier, mechanics, five creep pairs; a block-triangular realisation,
  ZOH-sampled, order 10), a Gaussian Preisach Γ on [-20, 120] V, a 5th-order Butterworth
  pre-filter F at 200 Hz (Tustin), Ĝ⁻¹F (Tustin, proper because F's relative degree equals G's) and an
  order-4 feedback K (integral action behind a 3rd-order roll-off, Tustin).
* :class:`PyLoop` — the same closed loop stepped sample by sample in pure Python (lists and
  floats; Γ and Γ⁻¹ by the pure-Python staircase of benches/bench_preisach.py), operation for
  operation as crates/pms-core/src/{lti,plant,composite}.rs, so its output can be compared with
  ``pms.closed_loop`` to rounding.

The Preisach references (numpy relay grid, pure-Python staircase) live in bench_preisach.py and
are imported from there, not copied.
"""

from __future__ import annotations

import math

import numpy as np
from bench_preisach import U_MAX, U_MIN, PyStaircase
from scipy import signal

FS = 20_000.0
FC_HZ = 200.0  # pre-filter corner: keeps the 20 Hz square inside the amplifier range

# The paper's identified plant (eqs. 23-24).
TAU = 0.000474
AMP_W2, AMP_2ZW = 8.111e6, 3786.0
MECH_W2, MECH_2ZW = 2.478e7, 809.1
CREEP_Z = (0.0146, 0.172, 0.241, 1.07, 18.29)
CREEP_P = (0.0142, 0.169, 0.2402, 1.053, 17.57)


# ------------------------------------------------------------------------- continuous blocks
def _first_order_lag(p: float, gain: float = 1.0):
    """gain·p/(s + p)."""
    return np.array([[-p]]), np.array([[p]]), np.array([[gain]]), np.array([[0.0]])


def _lead_lag(z: float, p: float):
    """(s + z)/(s + p) = 1 + (z − p)/(s + p): unit high-frequency gain, like the creep pairs."""
    return np.array([[-p]]), np.array([[1.0]]), np.array([[z - p]]), np.array([[1.0]])


def _second_order(w2: float, two_zw: float):
    """ω²/(s² + 2ζω s + ω²) with both states scaled by ω (balanced, no ω² entries)."""
    w = math.sqrt(w2)
    a = np.array([[0.0, w], [-w, -two_zw]])
    return a, np.array([[0.0], [w]]), np.array([[1.0, 0.0]]), np.array([[0.0]])


def series(*blocks):
    """Cascade of SISO (A, B, C, D) blocks, first block first: block-lower-triangular A."""
    a, b, c, d = blocks[0]
    for a2, b2, c2, d2 in blocks[1:]:
        n1, n2 = a.shape[0], a2.shape[0]
        a = np.block([[a, np.zeros((n1, n2))], [b2 @ c, a2]])
        b = np.vstack([b, b2 @ d])
        c = np.hstack([d2 @ c, c2])
        d = d2 @ d
    return a, b, c, d


def plant_continuous():
    """G = G_c·G_e·G_v of the paper (µm per µm of Γ's output), order 10."""
    blocks = [
        _first_order_lag(1.0 / TAU),
        _second_order(AMP_W2, AMP_2ZW),
        _second_order(MECH_W2, MECH_2ZW),
    ]
    blocks += [_lead_lag(z, p) for z, p in zip(CREEP_Z, CREEP_P)]
    return series(*blocks)


def plant_dense_zoh(extra_modes: bool = False, fs: float = FS):
    """(A, B, C, D) of the ZOH of G (block-triangular realisation, scipy's expm), optionally
    with the two extra modes of :func:`plant_zpk` in series."""
    a, b, c, d = plant_continuous()
    if extra_modes:
        blocks = [(a, b, c, d)]
        blocks += [
            _second_order((2 * np.pi * f) ** 2, 2 * z * 2 * np.pi * f) for f, z in EXTRA_MODES
        ]
        a, b, c, d = series(*blocks)
    ad, bd, cd, dd, _ = signal.cont2discrete((a, b, c, d), 1.0 / fs, method="zoh")
    return ad, bd, cd, dd


def plant_zpk(extra_modes: bool = False):
    """Zeros, poles (rad/s) and gain of G; with ``extra_modes`` times two lightly damped
    unit-DC modes (2.2 kHz ζ 0.02, 4 kHz ζ 0.03: order 14, as in the identification issue)."""
    zeros = -np.array(CREEP_Z, dtype=complex)
    poles = [-1.0 / TAU]
    poles += list(np.roots([1.0, AMP_2ZW, AMP_W2])) + list(np.roots([1.0, MECH_2ZW, MECH_W2]))
    poles += [-p for p in CREEP_P]
    gain = AMP_W2 * MECH_W2 / TAU
    if extra_modes:
        for f_hz, zeta in EXTRA_MODES:
            w = 2 * np.pi * f_hz
            poles += list(np.roots([1.0, 2 * zeta * w, w * w]))
            gain *= w * w
    return zeros, np.array(poles, dtype=complex), gain


EXTRA_MODES = ((2200.0, 0.02), (4000.0, 0.03))


def modal_plant(extra_modes: bool = False, fs: float = FS):
    """G (or the order-14 G) sampled in modal form, as PMSModel.discrete_linear builds it."""
    from pms.lti.modal import sampled_plant

    return sampled_plant(*plant_zpk(extra_modes), fs)


# ---------------------------------------------------------------------------------- fixture
def loop_fixture(n: int = 50, interpolation: str = "step", fs: float = FS) -> dict:
    """Coefficients (numpy arrays) of one composite loop; see the module docstring."""
    from pms import Preisach

    gamma = Preisach.gaussian(
        n, U_MIN, U_MAX, output_span=80.0, width=18.5, interpolation=interpolation
    )
    ad, bd, cd, dd, _ = signal.cont2discrete(plant_continuous(), 1.0 / fs, method="zoh")
    # F: 5th-order Butterworth at FC_HZ (relative degree 5 = G's), Tustin.
    fz, fp, fk = signal.butter(5, 2 * np.pi * FC_HZ, analog=True, output="zpk")
    zd, pd, kd = signal.bilinear_zpk(fz, fp, fk, fs)
    prefilter = signal.zpk2sos(zd, pd, kd)
    # Ĝ⁻¹F: zeros = poles of G, poles = zeros of G and the poles of F.
    gz, gp, gk = plant_zpk()
    iz, ip, ik = signal.bilinear_zpk(gp, np.concatenate([gz, fp]), fk / gk, fs)
    inverse_filter = signal.zpk2sos(iz, ip, ik)
    # K: ki/s · (ω_l/(s + ω_l))³, V per µm of error; crossover ≈ k_h·ki ≈ 30 Hz.
    wl = 2 * np.pi * 1500.0
    integ = (np.array([[0.0]]), np.array([[1.0]]), np.array([[330.0]]), np.array([[0.0]]))
    k_c = series(integ, *[_first_order_lag(wl)] * 3)
    ka, kb, kc, kdd, _ = signal.cont2discrete(k_c, 1.0 / fs, method="bilinear")
    return {
        "n": n,
        "interpolation": interpolation,
        "u_min": U_MIN,
        "u_max": U_MAX,
        "fs": fs,
        "weights": np.asarray(gamma.weights),
        "plant": (ad, bd, cd, dd),
        "prefilter": prefilter,
        "inverse_filter": inverse_filter,
        "feedback": (ka, kb, kc, kdd),
    }


def rust_loop(fx: dict, *, weight_scale: float = 1.0, gain_scale: float = 1.0, modal: bool = False):
    """(Plant, CompositeController) in Rust from a fixture; the scales perturb the plant only
    (the controller keeps the nominal model), as a Monte-Carlo robustness run would. ``modal``
    steps G in the modal form of PMSModel.discrete_linear instead of the fixture's dense ZOH."""
    import pms

    interp = fx["interpolation"]
    model = pms.Preisach(fx["weights"], fx["u_min"], fx["u_max"], interpolation=interp)
    bench = pms.Preisach(
        fx["weights"] * weight_scale, fx["u_min"], fx["u_max"], interpolation=interp
    )
    a, b, c, d = fx["plant"]
    if modal:
        from pms._core import ModalFilter

        g = modal_plant(fs=fx["fs"])
        if gain_scale != 1.0:
            g = ModalFilter(
                g.real * [1.0, gain_scale], g.pairs * [1.0, 1.0, gain_scale, gain_scale]
            )
    else:
        g = pms.StateSpaceFilter(a, b, c * gain_scale, d)
    plant = pms.Plant(bench, g, fx["u_min"], fx["u_max"])
    ka, kb, kc, kd = fx["feedback"]
    ctl = pms.CompositeController(
        prefilter=pms.SosFilter(fx["prefilter"]),
        inverse_filter=pms.SosFilter(fx["inverse_filter"]),
        hysteresis_inverse=model.inverse(),
        feedback=pms.StateSpaceFilter(ka, kb, kc, kd),
        u_min=fx["u_min"],
        u_max=fx["u_max"],
    )
    return plant, ctl


def square_reference(m: int, fs: float = FS, f_hz: float = 20.0) -> np.ndarray:
    """The paper's 20 Hz square between 20 and 60 µm."""
    t = np.arange(m) / fs
    return np.where(np.sin(2 * np.pi * f_hz * t) >= 0.0, 60.0, 20.0)


def write_fixture(fx: dict, path: str) -> None:
    """The fixture as ``name v1 v2 ...`` lines for crates/pms-core/examples/latency.rs and
    loop_speed.rs."""
    rows = {
        "grid": [
            fx["n"],
            fx["u_min"],
            fx["u_max"],
            1.0 if fx["interpolation"] == "linear" else 0.0,
        ],
        "weights": np.ravel(fx["weights"]),
        "prefilter": np.ravel(fx["prefilter"]),
        "inverse_filter": np.ravel(fx["inverse_filter"]),
    }
    for name, mats in (("plant", fx["plant"]), ("feedback", fx["feedback"])):
        for tag, m in zip("abcd", mats):
            rows[f"{name}_{tag}"] = np.ravel(m)
    # G in modal form (as PMSModel.discrete_linear builds it), for examples/loop_speed.rs;
    # latency.rs steps the dense plant_* matrices and ignores these lines.
    g = modal_plant(fs=fx["fs"])
    rows["modal_real"] = np.ravel(g.real)
    rows["modal_pairs"] = np.ravel(g.pairs)
    with open(path, "w") as f:
        for name, vals in rows.items():
            f.write(name + " " + " ".join(repr(float(v)) for v in vals) + "\n")


# ------------------------------------------------------------------- pure-Python steppers
class PySos:
    """Biquad cascade in transposed direct form II (as sos.rs and scipy's sosfilt)."""

    def __init__(self, sos):
        self.sec = [
            (r[0] / r[3], r[1] / r[3], r[2] / r[3], r[4] / r[3], r[5] / r[3])
            for r in np.asarray(sos, dtype=float).tolist()
        ]
        self.s = [[0.0, 0.0] for _ in self.sec]

    def process(self, x: float) -> float:
        for (b0, b1, b2, a1, a2), s in zip(self.sec, self.s):
            y = b0 * x + s[0]
            s[0] = b1 * x - a1 * y + s[1]
            s[1] = b2 * x - a2 * y
            x = y
        return x


class PySS:
    """x⁺ = A x + B u, y = C x + D u on Python lists (as statespace.rs)."""

    def __init__(self, a, b, c, d):
        self.a = np.asarray(a, dtype=float).tolist()
        self.b = np.ravel(b).astype(float).tolist()
        self.c = np.ravel(c).astype(float).tolist()
        self.d = float(np.ravel(d)[0])
        self.x = [0.0] * len(self.b)

    def peek(self, u: float) -> float:
        return sum(ci * xi for ci, xi in zip(self.c, self.x)) + self.d * u

    def advance(self, u: float) -> None:
        x = self.x
        self.x = [
            sum(aij * xj for aij, xj in zip(row, x)) + bi * u for row, bi in zip(self.a, self.b)
        ]


class PyLoop:
    """Plant + composite controller (outer variant, conditional-integration anti-windup),
    stepped one sample at a time in pure Python; Γ and Γ⁻¹ in step mode."""

    def __init__(self, fx: dict):
        if fx["interpolation"] != "step":
            raise ValueError("the pure-Python staircase implements the step model only")
        w = fx["weights"]
        self.gamma = PyStaircase(w)  # the plant's Γ
        self.gamma_inv = PyStaircase(w)  # the controller's Γ̂⁻¹ (carries its own memory)
        self.g = PySS(*fx["plant"])
        self.f = PySos(fx["prefilter"])
        self.ginv = PySos(fx["inverse_filter"])
        self.k = PySS(*fx["feedback"])
        self.lo, self.hi = fx["u_min"], fx["u_max"]
        self.u_plant = min(max(0.0, self.lo), self.hi)

    def step(self, r: float, y: float) -> float:
        lo, hi = self.lo, self.hi
        r_f = self.f.process(r)
        v_ff = self.ginv.process(r)
        e = r_f - y
        fb = self.k.peek(e)
        raw = self.gamma_inv.inverse([v_ff])[0] + fb
        high, low = raw >= hi, raw <= lo
        if high or low:
            saved = self.k.x
            self.k.advance(e)
            nxt = self.k.peek(e)
            if (high and nxt > fb) or (low and nxt < fb):
                self.k.x = saved
        else:
            self.k.advance(e)
        return min(max(raw, lo), hi)

    def run(self, r, noise, preview: int = 0):
        r = np.asarray(r, dtype=float).tolist()
        noise = np.asarray(noise, dtype=float).tolist()
        m = len(r)
        ys, us = [0.0] * m, [0.0] * m
        for k in range(m):
            y = self.g.peek(0.0)
            u = self.step(r[min(k + preview, m - 1)], y + noise[k])
            v = min(max(u, self.lo), self.hi)
            self.g.advance(self.gamma.step(v))
            ys[k], us[k] = y, u
        return np.array(ys), np.array(us)
