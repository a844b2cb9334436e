# Type stubs for the Rust extension module pms._core (filled in per family).
# Docstrings follow the `///` doc comments in crates/pms-py/src/*.rs (first paragraph verbatim;
# tests/examples/test_stubs.py checks names, signatures and docstrings against the module).
__version__: str

# --- Preisach (issue 2) ---
import numpy as np
import numpy.typing as npt
from numpy.typing import ArrayLike, NDArray

class Preisach:
    """The Preisach hysteresis operator Γ (V → µm) on an n-cell relay grid over [u_min, u_max].

    `weights` is (n, n) with a zero strict upper triangle; relay (i, j) switches up at
    u_min + (i+1)·h and down at u_min + j·h, h = (u_max − u_min)/n. `interpolation="linear"`
    spreads each weight uniformly over its cell (continuous output), `"step"` is the exact relay
    sum. `apply(u)` continues from the current memory.

    Weights must be finite and ≥ 0 and u_max > u_min (finite), else ValueError naming the
    problem. The memory is a staircase of dominant extrema of fixed `capacity`: a step costs
    O(1) amortised and never allocates. Inputs outside [u_min, u_max] saturate; a NaN / inf
    input is rejected (the whole array is checked before any state moves).
    """

    def __init__(
        self,
        weights: npt.ArrayLike,
        u_min: float,
        u_max: float,
        *,
        offset: float = 0.0,
        interpolation: str = "linear",
    ) -> None:
        """Γ with these (n, n) weights (µm per relay) on [u_min, u_max] V, all relays down.

        `offset` (µm) is the output with every relay down; `interpolation` is "linear"
        (default) or "step".
        """
    def apply(self, u: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """Apply Γ to a 1-D array of inputs (V), continuing from the current memory; returns µm."""
    def reset(self) -> None:
        """Forget the history: all relays down, output = offset."""
    def copy(self) -> Preisach:
        """An independent copy (coefficients and state)."""
    def inverse(self) -> PreisachInverse:
        """The stateful inverse Γ⁻¹ (µm → V), starting from this operator's current memory."""
    @property
    def weights(self) -> npt.NDArray[np.float64]:
        """The (n, n) weight matrix (a copy)."""
    @property
    def u_min(self) -> float:
        """Low end of the input grid (V); inputs below it saturate."""
    @property
    def u_max(self) -> float:
        """High end of the input grid (V); inputs above it saturate."""
    @property
    def offset(self) -> float:
        """Output with every relay down (µm)."""
    @property
    def interpolation(self) -> str:
        """The interpolation: "linear" (weights spread over their cells) or "step" (relay sum)."""
    @property
    def n(self) -> int:
        """Number of grid cells per axis."""
    @property
    def output(self) -> float:
        """The last output (µm); `offset` after construction or reset."""
    @property
    def output_range(self) -> tuple[float, float]:
        """(min, max) of the output over all inputs and histories: (offset, offset + Σw)."""
    @property
    def capacity(self) -> int:
        """Number of extrema the memory can hold (fixed at construction)."""
    def major_loop(
        self, n_points: int = 201
    ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """The major loop: `n_points` inputs rising from u_min to u_max then `n_points` falling
        back, applied to a fresh copy from negative saturation. Returns (u, y).

        This operator's own memory is not touched. `n_points` must be at least 2.
        """
    @staticmethod
    def gaussian(
        n: int,
        u_min: float,
        u_max: float,
        *,
        output_span: float,
        width: float,
        center: float | None = None,
        spread: float | None = None,
        offset: float = 0.0,
        interpolation: str = "linear",
    ) -> Preisach:
        """A smooth parametric density: weights ∝ exp(−(α−β)²/(2·width²)) ·
        exp(−((α+β)/2 − center)²/(2·spread²)) on α ≥ β (volts), integrated over each cell and
        normalised so that the major loop spans `output_span` µm (Σw = output_span).

        `width` (V) is the standard deviation of the relay widths α − β, i.e. the hysteresis
        width; `center` (V, default mid-range) and `spread` (V, default the full range) place
        the relay centres (α+β)/2.
        """
    @staticmethod
    def basis(
        u: npt.ArrayLike, n: int, u_min: float, u_max: float, interpolation: str = "linear"
    ) -> npt.NDArray[np.float64]:
        """The regression matrix Φ, shape (len(u), n(n+1)/2), columns in `np.tril_indices(n)`
        order: a fresh operator with these grid parameters gives
        `apply(u) == offset + Φ @ weights[np.tril_indices(n)]`. Row t is the S⁺ fraction of
        each cell after sample t (0/1 relay states in step mode).
        """

class PreisachInverse:
    """The stateful inverse Γ⁻¹ (µm → V) of a Preisach operator, with its own memory advanced by
    the inputs it returns. Targets beyond reach clamp to u_min / u_max; where several inputs
    give the target the one nearest the current input is returned (a grid edge in step mode).

    Made by `Preisach.inverse()` (it has no constructor of its own). In linear mode
    Γ(Γ⁻¹(y)) = y to within 1e-9 of the output span.
    """

    def apply(self, y: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """Inputs (V) that make Γ produce the 1-D array of targets `y` (µm), continuing from memory."""
    def reset(self) -> None:
        """Back to negative saturation (last input u_min)."""
    def copy(self) -> PreisachInverse:
        """An independent copy (coefficients and state)."""
    @property
    def output(self) -> float:
        """The last returned input (V)."""
    @property
    def forward(self) -> Preisach:
        """The forward operator in the inverse's memory state (a copy)."""

# --- lti (SosFilter, StateSpaceFilter, ModalFilter) ---------------------------------------------
MAX_ORDER: int
MAX_SECTIONS: int
MAX_MODES: int

class SosFilter:
    """Biquad cascade (scipy's (n, 6) SOS layout), stepped like `scipy.signal.sosfilt`.

    Rows are [b0 b1 b2 a0 a1 a2], normalised to a0 = 1 on construction; at most
    `MAX_SECTIONS` sections, and a section with a pole outside the unit circle is rejected
    (ValueError). Stepped in direct form II transposed, coefficients apart from the state.
    """

    def __init__(self, sos: ArrayLike) -> None:
        """The cascade of the (n_sections, 6) array `sos`, at rest."""
    @property
    def sos(self) -> NDArray[np.float64]:
        """The normalised sections, (n, 6) with a0 = 1."""
    @property
    def n_sections(self) -> int:
        """Number of biquad sections."""
    @property
    def feedthrough(self) -> float:
        """Direct feedthrough (the product of the b0)."""
    def apply(self, x: ArrayLike) -> NDArray[np.float64]:
        """Filter `x` (1-D, finite), continuing from the current state."""
    def reset(self) -> None:
        """Back to rest (zero state)."""
    def copy(self) -> SosFilter:
        """An independent copy (coefficients and state)."""

class StateSpaceFilter:
    """SISO state-space system x⁺ = A x + B u, y = C x + D u, stepped like `scipy.signal.dlsim`.

    `tracking` (optional, n entries) is an anti-windup gain L: as the feedback K of a
    CompositeController, while u is clipped its state also moves by L (u applied − u wanted).

    Order at most `MAX_ORDER`; A, B, C, D must be finite and A's spectral radius at most
    1 + the core's pole tolerance (ValueError otherwise).
    """

    def __init__(
        self,
        A: ArrayLike,
        B: ArrayLike,
        C: ArrayLike,
        D: ArrayLike,
        tracking: ArrayLike | None = None,
    ) -> None:
        """The system (A (n, n), B (n,) or (n, 1), C (n,) or (1, n), D scalar), at x = 0.

        tracking: the anti-windup gain L ((n,) or (n, 1), finite), or None for none.
        """
    @property
    def A(self) -> NDArray[np.float64]:
        """A as an (n, n) matrix (a copy)."""
    @property
    def B(self) -> NDArray[np.float64]:
        """B as an (n, 1) column."""
    @property
    def C(self) -> NDArray[np.float64]:
        """C as a (1, n) row."""
    @property
    def D(self) -> float:
        """The direct feedthrough D."""
    @property
    def order(self) -> int:
        """The number of states n."""
    @property
    def tracking(self) -> NDArray[np.float64] | None:
        """The anti-windup tracking gain L as an (n,) array, or None."""
    def apply(self, u: ArrayLike) -> NDArray[np.float64]:
        """Filter `u` (1-D, finite), continuing from the current state."""
    def reset(self) -> None:
        """Back to x = 0."""
    def copy(self) -> StateSpaceFilter:
        """An independent copy (coefficients and state)."""

class ModalFilter:
    """The parallel modal form of a ZOH-sampled continuous system (`pms.lti.modal` builds it from a zpk): real modes `[d, g]` (x ← x + d (u − x), y += g x) and complex-pair sections `[a1 a2 b1 b2]` ((b1 z⁻¹ + b2 z⁻²)/(1 + a1 z⁻¹ + a2 z⁻²), observer form), plus D. Stepped like `scipy.signal.dlsim`.

    A ZOH-sampled system in parallel modal form (pms.lti.modal builds it from a zpk):
    real modes [d, g] (x <- x + d (u - x), y += g x; pole 1 - d, DC gain g), complex-pair
    sections [a1, a2, b1, b2] ((b1 z^-1 + b2 z^-2)/(1 + a1 z^-1 + a2 z^-2), observer form,
    y += x0), plus D. Stepped like scipy.signal.dlsim.
    """

    def __init__(self, real: ArrayLike, pairs: ArrayLike, D: float = 0.0) -> None:
        """From (n, 2) real-mode rows [d, g], (m, 4) pair rows [a1, a2, b1, b2] and D."""
    @property
    def real(self) -> NDArray[np.float64]:
        """The real modes, (n, 2) rows `[d, g]` (pole 1 − d, DC gain g).

        The real modes, (n, 2) rows [d, g].
        """
    @property
    def pairs(self) -> NDArray[np.float64]:
        """The pair sections, (m, 4) rows `[a1 a2 b1 b2]`.

        The complex-pair sections, (m, 4) rows [a1, a2, b1, b2].
        """
    def state_space(
        self,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], float]:
        """The equivalent block-diagonal (A, B, C, D) (a real mode is A = 1 − d, B = d, C = g — rounding 1 − d loses the digits the delta form keeps; a pair is [[−a1, 1], [−a2, 0]], [b1, b2], [1, 0]), for tools that want a matrix.

        The equivalent block-diagonal (A, B, C, D); rounds 1 - d (less accurate).
        """
    @property
    def A(self) -> NDArray[np.float64]:
        """A of [`state_space`](Self::state_space) (for code that reads a filter's matrices).

        Block-diagonal state matrix of `state_space()`.
        """
    @property
    def B(self) -> NDArray[np.float64]:
        """B of `state_space()`, (n, 1).

        Input matrix of `state_space()`.
        """
    @property
    def C(self) -> NDArray[np.float64]:
        """C of `state_space()`, (1, n).

        Output matrix of `state_space()`.
        """
    @property
    def D(self) -> float:
        """The direct feedthrough D."""
    @property
    def feedthrough(self) -> float:
        """Direct feedthrough D.

        Direct feedthrough (as `D`): 0 for a strictly proper plant.
        """
    @property
    def order(self) -> int:
        """Number of states."""
    def apply(self, u: ArrayLike) -> NDArray[np.float64]:
        """Filter `u` (1-D, finite), continuing from the current state.

        Filter the 1-D finite array u, continuing from the current state.
        """
    def reset(self) -> None:
        """Back to rest."""
    def copy(self) -> ModalFilter:
        """An independent copy (coefficients and state)."""

# --- plant and composite controller (Plant, CompositeController, closed_loop) -----------------
class Plant:
    """The simulated PMS: amplifier clamp to [u_min, u_max] V, Preisach Γ, linear G (ZOH-sampled).

    `hysteresis` and `linear` are copied in (their current state included). `apply(u)` is the
    open-loop response with the `scipy.signal.dlsim` convention and continues from the state.
    """

    def __init__(
        self,
        hysteresis: Preisach,
        linear: SosFilter | StateSpaceFilter | ModalFilter,
        u_min: float,
        u_max: float,
    ) -> None:
        """u → clamp[u_min, u_max] → `hysteresis` (a Preisach) → `linear` (G, already sampled)."""
    def apply(self, u: ArrayLike) -> NDArray[np.float64]:
        """Output y (µm) for the 1-D finite input `u` (V), continuing from the current state."""
    def reset(self) -> None:
        """Back to rest: Γ at negative saturation, G at x = 0."""
    def copy(self) -> Plant:
        """An independent copy (coefficients and state)."""
    @property
    def u_min(self) -> float:
        """Low end of the amplifier clamp (V)."""
    @property
    def u_max(self) -> float:
        """High end of the amplifier clamp (V)."""
    @property
    def strictly_proper(self) -> bool:
        """Whether G has D = 0 (required by `closed_loop`)."""
    @property
    def output(self) -> float:
        """The next output y[k] = C x[k] (meaningful when `strictly_proper`)."""
    @property
    def hysteresis(self) -> Preisach:
        """Γ in its current memory state (a copy)."""
    @property
    def linear(self) -> SosFilter | StateSpaceFilter | ModalFilter:  # a copy (reliability: pms.io)
        """G in its current state (a copy: SosFilter or StateSpaceFilter).

        G in its current state (a copy: SosFilter, StateSpaceFilter or ModalFilter).
        """

class CompositeController:
    """u = sat[u_min,u_max](Γ̂⁻¹(Ĝ⁻¹F r + R e) + K e), e = F r − y, or with `inner=True`
    u = sat(Γ̂⁻¹(Ĝ⁻¹F r + K e + R e)); R (`inner_feedback`, µm/µm) is optional. Filters (SosFilter / StateSpaceFilter) and the PreisachInverse
    are copied in with their current state. Any block may be None (see the module docs of
    `pms_core::composite`): no F → r_f = r; no inverse filter → Γ̂⁻¹ gets r_f; neither
    inverse → feedback only; no feedback → feed-forward only. Anti-windup is conditional
    integration of K and of R. A NaN / inf passed to `step` holds the last u and latches `fault`.

    `observer_model` (Ĝ with its delay, µm → µm, D = 0) and `observer_filter` (Q ≈ Ĝ⁻¹F_d)
    add the internal-model channel: ŷ = Ĝ Γ̂(u) on the applied u (Γ̂ a copy of the hysteresis
    inverse's forward memory; u itself without one), d̂ = y − ŷ, and Q d̂ subtracted beside
    Ĝ⁻¹F r inside Γ̂⁻¹. Both or neither (pms.design.observer).

    u never leaves [u_min, u_max] and is never NaN; `step` allocates nothing.
    """

    def __init__(
        self,
        *,
        prefilter: SosFilter | StateSpaceFilter | ModalFilter | None = None,
        inverse_filter: SosFilter | StateSpaceFilter | ModalFilter | None = None,
        hysteresis_inverse: PreisachInverse | None = None,
        feedback: SosFilter | StateSpaceFilter | ModalFilter | None = None,
        u_min: float,
        u_max: float,
        inner: bool = False,
        anti_windup: bool = True,
        inner_feedback: SosFilter | StateSpaceFilter | ModalFilter | None = None,
        observer_model: SosFilter | StateSpaceFilter | ModalFilter | None = None,
        observer_filter: SosFilter | StateSpaceFilter | ModalFilter | None = None,
    ) -> None:
        """The controller from its blocks: F (`prefilter`), Ĝ⁻¹F (`inverse_filter`), Γ̂⁻¹
        (`hysteresis_inverse`), K (`feedback`) and R (`inner_feedback`, added into Γ̂⁻¹'s µm
        target in either variant), saturating to [u_min, u_max] V; optionally the
        internal-model channel (`observer_model` Ĝ, `observer_filter` Q)."""
    def step(self, r: float, y: float) -> float:
        """One sample: reference r (µm) and measurement y (µm) → u (V). Non-finite r or y: the
        last u is held, no state moves and `fault` latches (until `reset`).
        """
    def apply(self, r: ArrayLike, y: ArrayLike) -> NDArray[np.float64]:
        """`step` over 1-D finite arrays r, y of the same length (validated first) → u."""
    def reset(self) -> None:
        """Every block back to rest, fault cleared, last u back to 0 V (clamped into range)."""
    def copy(self) -> CompositeController:
        """An independent copy (coefficients and state)."""
    @property
    def fault(self) -> bool:
        """True once a non-finite input was seen since the last reset."""
    @property
    def u_min(self) -> float:
        """Low end of the output saturation (V)."""
    @property
    def u_max(self) -> float:
        """High end of the output saturation (V)."""
    @property
    def inner(self) -> bool:
        """Whether the feedback acts inside the hysteresis inverse (u = sat(Γ̂⁻¹(Ĝ⁻¹F r + K e)))."""
    @property
    def anti_windup(self) -> bool:
        """Whether K's state is frozen while it would drive u further into a limit."""
    @property
    def last_u(self) -> float:
        """The last control output u (V)."""
    # the blocks, as copies (reliability: pms.io, pms.export)
    @property
    def prefilter(self) -> SosFilter | StateSpaceFilter | ModalFilter | None:
        """The prefilter F (a copy with its current state), or None."""
    @property
    def inverse_filter(self) -> SosFilter | StateSpaceFilter | ModalFilter | None:
        """The feed-forward inverse Ĝ⁻¹F (a copy), or None."""
    @property
    def hysteresis_inverse(self) -> PreisachInverse | None:
        """The hysteresis inverse Γ̂⁻¹ (a copy with its current memory), or None."""
    @property
    def feedback(self) -> SosFilter | StateSpaceFilter | ModalFilter | None:
        """The feedback K (a copy), or None."""
    @property
    def inner_feedback(self) -> SosFilter | StateSpaceFilter | ModalFilter | None:
        """The inner feedback R (a copy), or None."""
    @property
    def observer_model(self) -> SosFilter | StateSpaceFilter | ModalFilter | None:
        """The internal-model channel's model Ĝ (a copy with its state), or None."""
    @property
    def observer_filter(self) -> SosFilter | StateSpaceFilter | ModalFilter | None:
        """The internal-model channel's filter Q ≈ Ĝ⁻¹F_d (a copy), or None."""
    @property
    def disturbance(self) -> float:
        """The channel's last disturbance estimate d̂ = y − ŷ (µm); 0 without a channel."""

def closed_loop(
    plant: Plant,
    controller: CompositeController,
    r: ArrayLike,
    noise: ArrayLike | None = None,
    preview: int = 0,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Run plant and controller together over the reference `r` (µm), both continuing from their
    state (they are advanced in place). At each k the controller sees y[k] + noise[k] and
    r[k + preview] (the last sample repeated at the end), after a lead-in: r[0:preview] goes in
    preview samples before k = 0 (the plant moving, y noiseless, not recorded), so the
    controller's first input is r[0], not a step to r[preview]. Returns (y, u, r_f): the true output
    (µm, noise-free), the control (V) and the filtered reference F r (µm).

    The plant must be `strictly_proper` (y[k] is read before u[k]); the loop runs in Rust with
    the GIL released.
    """

class RepetitiveController:
    """c[j] (µm) for r_cmd[j] = r[j] + c[j], a table of `period` samples indexed by the phase j mod N, refreshed once per period: c[j] = Σ q[|m|]·(c + gain·e[· + lead])[j − N + m]. `taps` = q[0..=M] (half of the symmetric Q), `ahead` = the composite's preview; needs ahead + M + lead + 1 ≤ period. `step(e)` learns the error of command index k and returns the correction of index k + 1 + ahead. `guard` (≥ 1, inf = off): a period of commands whose error RMS exceeds guard × the best period's puts the best period's table back, halves the relaxation weight a (c ← (1 − a)·c + a·Q(c + gain·e)) and holds the table for one period.

    Repetitive control table: c[j] (µm) for r_cmd[j] = r[j] + c[j], indexed by j mod period,
    each entry refreshed once per period, c[j] = Σ q[|m|]·(c + gain·e[· + lead])[j − N + m]
    (``taps`` = q[0..=M], the half of a symmetric FIR). ``ahead`` = the composite's preview;
    needs ahead + M + lead + 1 ≤ period. No allocation in ``step``.
    """

    def __init__(
        self,
        period: int,
        taps: ArrayLike,
        *,
        gain: float = 1.0,
        lead: int = 0,
        ahead: int = 0,
        c_max: float = 100.0,
        table: ArrayLike | None = None,
        guard: float = ...,
    ) -> None:
        """A controller with an all-zero table (or ``table``), at phase 0; see the class docstring.
        ``guard`` (≥ 1, default inf: off): a period of commands whose error RMS exceeds guard ×
        the best period's puts that period's table back, halves the relaxation weight and holds
        the table for one period."""
    def step(self, e: float) -> float:
        """Learn the error of command index k, return the correction of index k + 1 + ahead."""
    def reset(self) -> None:
        """Forget the history (the next step is phase 0 of a new first period); keep the table.

        Forget the history (next step is phase 0 of a new first period); keep the table.
        """
    def set_table(self, values: ArrayLike) -> None:
        """Replace the table (period finite values) and reset."""
    def copy(self) -> RepetitiveController:
        """An independent copy (coefficients and state)."""
    @property
    def table(self) -> NDArray[np.float64]:
        """The correction table (µm), a copy."""
    @property
    def taps(self) -> NDArray[np.float64]:
        """q[0..=M], a copy."""
    @property
    def period(self) -> int:
        """Samples per period N (the size of the table)."""
    @property
    def gain(self) -> float:
        """The learning gain applied to the error."""
    @property
    def lead(self) -> int:
        """Phase lead of the learning filter, in samples."""
    @property
    def ahead(self) -> int:
        """Samples the correction is read ahead by (the composite's preview)."""
    @property
    def c_max(self) -> float:
        """Bound on every table entry (µm)."""
    @property
    def samples(self) -> int:
        """Errors learned since the last reset."""
    @property
    def guard(self) -> float:
        """The guard ratio (inf: off)."""
    @property
    def weight(self) -> float:
        """The relaxation weight a in use (c ← (1 − a)·c + a·Q(c + gain·e)): 1, halved at each
        guard trip since the last reset."""
    @property
    def trips(self) -> int:
        """Periods that tripped the guard since the last reset."""
    @property
    def best_rms(self) -> float:
        """RMS of the best scored period's errors since the last reset (µm; inf before one)."""

def closed_loop_repetitive(
    plant: Plant,
    controller: CompositeController,
    rc: RepetitiveController,
    r: ArrayLike,
    target: ArrayLike | None = None,
    noise: ArrayLike | None = None,
    preview: int = 0,
    limits: tuple[float, float] | None = None,
    learn_from: int = 0,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """`closed_loop` with the repetitive reference modifier: the controller reads r_cmd[k + preview] = clip(r + c, lo, hi)[k + preview]; the repetitive controller (reset, table kept; its `ahead` must equal preview) learns e[k] = target[k] − (y[k] + noise[k]) from sample `learn_from` on (before it, e = NaN: the start-up from rest is neither learned nor scored by the guard). Returns (y, u, r_f, c): true output, control, filtered command, applied correction."""
