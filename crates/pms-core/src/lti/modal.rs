//! Parallel (modal) form of a ZOH-sampled continuous system: a sum of first-order real modes in
//! delta form and second-order sections for complex pole pairs, plus a direct term.
//!
//! ```text
//! real mode i:  x ← x + dᵢ·(u − x)                         y += gᵢ·x    (pole 1 − dᵢ)
//! pair j:       x₀ ← (−a₁x₀ + x₁) + b₁u,  x₁ ← −a₂x₀ + b₂u   y += x₀
//!               = (b₁z⁻¹ + b₂z⁻²)/(1 + a₁z⁻¹ + a₂z⁻²), observer form
//! y = (Σ real + Σ pairs) + D·u          (dlsim convention: y[k] before the update)
//! ```
//!
//! Why this form. The ZOH of a sum is the sum of the ZOHs, so a continuous partial-fraction
//! expansion sampled mode by mode is the *exact* sampled system, with no product of factors to
//! re-sample. A real mode's state is normalised to unit DC gain and stepped as a difference,
//! `d = 1 − e^{−aT}` = `-expm1(-aT)`: for the plant's creep poles (`1 − 7e-7` at 20 kHz) `d` is
//! stored to full relative precision, where `1 − d` (the pole of a dense A) keeps only ~9 of
//! its digits (the dense ZOH's creep rates are off by ~1e-10 relative; here by ~1e-16), and the
//! state stays of the size of the input. The modes are independent, so a step is a handful of
//! short dependency chains that the CPU runs side by side: 5 flops per real mode and 7 per
//! pair (the observer form needs no output weights), against 2n² for a dense A. The partial-fraction expansion needs simple poles; the
//! Python builder (`pms.lti.modal`) checks the conditioning and falls back to the dense
//! [`super::StateSpace`] form when the poles are (nearly) repeated.
//!
//! f32 firmware: `d` itself rounds to f32 with relative error 6e-8 (the creep rates move by
//! that, not by 4 % as the poles of an f32 biquad do), and the pairs (poles 0.1-0.9 away
//! from one) are fine in f32. But a slow real mode's increment d·(u − x) ≈ 7e-7 × (a few µm) is below
//! one f32 ulp of a state near 40 µm (3.8e-6): in f32 the creep states stall. Keep the real
//! modes in f64 (`Modal<f64>`, or a compensated / fixed-point accumulator for them) and step the
//! pairs in f32 if the FPU needs it; see docs/numerics.md §5.
//!
//! Arithmetic order (fixed, documented because tests compare bit for bit): modes are taken two
//! at a time (two SIMD lanes): the even-numbered real modes' gᵢxᵢ are summed in order, the
//! odd-numbered ones likewise, and the two sums added; the same for the pairs' x₀; then
//! `(Σ real + Σ pairs) + D·u`. A pair's rows are `(−a₁x₀ + x₁) + b₁u` and `−a₂x₀ + b₂u`: the
//! operations of a dense [`super::StateSpace`] with the block-diagonal
//! A = diag([[−a₁, 1], [−a₂, 0]]), B = [b₁, b₂], C = [1, 0], so a `Modal` of one or two pairs
//! equals it bit for bit (states and output; with more pairs the states still do).
use super::{Biquad, Float, LtiError, POLE_TOLERANCE};
use crate::Process;

/// Most real modes, and most complex pairs, of a modal form (order ≤ [`super::MAX_ORDER`]).
pub const MAX_MODES: usize = 16;

/// A real mode: x ← x + d (u − x), contributing g·x (DC gain g, pole 1 − d).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct RealMode<T = f64> {
    /// 1 − pole (for a sampled continuous pole −a: `-expm1(-a T)`).
    pub d: T,
    /// Output weight (the mode's DC gain).
    pub g: T,
}

/// A complex-pair section in observer form, (b₁z⁻¹ + b₂z⁻²)/(1 + a₁z⁻¹ + a₂z⁻²):
/// x₀ ← (−a₁x₀ + x₁) + b₁u, x₁ ← −a₂x₀ + b₂u, contributing x₀.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct PairMode<T = f64> {
    /// −a₁, −a₂ (stored negated: the step multiplies by them).
    na: [T; 2],
    /// b₁, b₂.
    b: [T; 2],
}

impl<T: Float> RealMode<T> {
    #[inline(always)]
    fn step(&self, x: T, u: T) -> T {
        x + self.d * (u - x)
    }
}

impl<T: Float> PairMode<T> {
    /// From the row `[a1 a2 b1 b2]` (rounded to `T`).
    pub fn from_row(r: &[f64; 4]) -> Self {
        let f = T::from_f64;
        PairMode {
            na: [f(-r[0]), f(-r[1])],
            b: [f(r[2]), f(r[3])],
        }
    }
    #[inline(always)]
    fn step(&self, x: [T; 2], u: T) -> [T; 2] {
        [
            (self.na[0] * x[0] + x[1]) + self.b[0] * u,
            self.na[1] * x[0] + self.b[1] * u,
        ]
    }
    /// The row `[a1 a2 b1 b2]` in f64.
    pub fn row(&self) -> [f64; 4] {
        let f = T::to_f64;
        [-f(self.na[0]), -f(self.na[1]), f(self.b[0]), f(self.b[1])]
    }
    /// Largest pole modulus (roots of z² + a₁z + a₂).
    pub fn pole_radius(&self) -> f64 {
        let r = self.row();
        Biquad {
            b: [0.0; 3],
            a: [r[0], r[1]],
        }
        .pole_radius()
    }
}

/// The coefficients of a modal form (fixed storage, `Copy`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ModalCoeffs<T = f64> {
    nr: usize,
    np: usize,
    real: [RealMode<T>; MAX_MODES],
    pairs: [PairMode<T>; MAX_MODES],
    d: T,
}

/// The state: one entry per real mode, two per pair.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ModalState<T = f64> {
    r: [T; MAX_MODES],
    p: [[T; 2]; MAX_MODES],
}

impl<T: Float> Default for ModalState<T> {
    fn default() -> Self {
        ModalState {
            r: [T::ZERO; MAX_MODES],
            p: [[T::ZERO; 2]; MAX_MODES],
        }
    }
}

impl<T: Float> ModalState<T> {
    /// The real-mode states (first `nr`) and the pair states (first `np`).
    pub fn parts(&self, nr: usize, np: usize) -> (&[T], &[[T; 2]]) {
        (&self.r[..nr], &self.p[..np])
    }
}

impl ModalCoeffs {
    /// Build from real modes `[d, g]`, pairs `[a1 a2 b1 b2]` and D. Checks
    /// counts, finiteness and stability (every pole |p| ≤ 1 + [`POLE_TOLERANCE`]).
    pub fn new(real: &[[f64; 2]], pairs: &[[f64; 4]], d: f64) -> Result<Self, LtiError> {
        Self::new_in(real, pairs, d)
    }
}

impl<T: Float> ModalCoeffs<T> {
    /// [`ModalCoeffs::new`] in the float type `T` (rounded once; stability checked after).
    pub fn new_in(real: &[[f64; 2]], pairs: &[[f64; 4]], d: f64) -> Result<Self, LtiError> {
        if real.len() > MAX_MODES || real.len() + 2 * pairs.len() > super::MAX_ORDER {
            return Err(LtiError::TooLarge { param: "real" });
        }
        if pairs.len() > MAX_MODES {
            return Err(LtiError::TooLarge { param: "pairs" });
        }
        let r = |v: f64| T::from_f64(v);
        let ok = |v: f64| v.is_finite() && r(v).to_f64().is_finite();
        if !real.iter().flatten().all(|v| ok(*v)) {
            return Err(LtiError::NonFinite { param: "real" });
        }
        if !pairs.iter().flatten().all(|v| ok(*v)) {
            return Err(LtiError::NonFinite { param: "pairs" });
        }
        if !ok(d) {
            return Err(LtiError::NonFinite { param: "D" });
        }
        let mut c = ModalCoeffs {
            nr: real.len(),
            np: pairs.len(),
            real: [RealMode::default(); MAX_MODES],
            pairs: [PairMode::default(); MAX_MODES],
            d: r(d),
        };
        for (dst, m) in c.real.iter_mut().zip(real) {
            *dst = RealMode {
                d: r(m[0]),
                g: r(m[1]),
            };
        }
        for (dst, m) in c.pairs.iter_mut().zip(pairs) {
            *dst = PairMode::from_row(m);
        }
        // pole 1 − d of a real mode, after rounding
        let tol = 1.0 + POLE_TOLERANCE;
        if c.real()
            .iter()
            .any(|m| libm::fabs(1.0 - m.d.to_f64()) > tol)
        {
            return Err(LtiError::Unstable { param: "real" });
        }
        if c.pairs().iter().any(|m| m.pole_radius() > tol) {
            return Err(LtiError::Unstable { param: "pairs" });
        }
        Ok(c)
    }

    /// The real modes.
    pub fn real(&self) -> &[RealMode<T>] {
        &self.real[..self.nr]
    }
    /// The pair blocks.
    pub fn pairs(&self) -> &[PairMode<T>] {
        &self.pairs[..self.np]
    }
    /// D.
    pub fn d(&self) -> T {
        self.d
    }
    /// The order: real modes + 2 × pairs.
    pub fn order(&self) -> usize {
        self.nr + 2 * self.np
    }

    /// The output without the D·u term. Modes are visited two lanes at a time (the entries past
    /// the last mode are zero coefficients with zero state and add exact zeros), in the order
    /// of the block path.
    #[inline]
    #[allow(clippy::needless_range_loop)] // lanes
    pub fn output_peek(&self, s: &ModalState<T>) -> T {
        let mut ar = [T::ZERO; 2];
        for c in 0..self.nr.div_ceil(2) {
            for l in 0..2 {
                let v = self.real[2 * c + l].g * s.r[2 * c + l];
                ar[l] = if c == 0 { v } else { ar[l] + v };
            }
        }
        let mut ap = [T::ZERO; 2];
        for c in 0..self.np.div_ceil(2) {
            for l in 0..2 {
                let v = s.p[2 * c + l][0];
                ap[l] = if c == 0 { v } else { ap[l] + v };
            }
        }
        (ar[0] + ar[1]) + (ap[0] + ap[1])
    }

    /// y = output_peek + D u.
    #[inline]
    pub fn output(&self, s: &ModalState<T>, u: T) -> T {
        self.output_peek(s) + self.d * u
    }

    /// Advance every mode with input u (two lanes at a time, as `output_peek`).
    #[inline]
    pub fn advance(&self, s: &mut ModalState<T>, u: T) {
        for k in 0..2 * self.nr.div_ceil(2) {
            s.r[k] = self.real[k].step(s.r[k], u);
        }
        for k in 0..2 * self.np.div_ceil(2) {
            s.p[k] = self.pairs[k].step(s.p[k], u);
        }
    }

    /// `block` with `2·R2` real modes and `2·P2` pairs known at compile time (at least as
    /// many as there are; the extra modes are zero: their state stays 0 and they add exact
    /// zeros), laid out as pairs of lanes so that the compiler steps two modes per instruction
    /// and keeps the state in registers. Same operations as `output` + `advance`.
    #[inline(always)]
    #[allow(clippy::needless_range_loop)] // lane loops over several arrays at once
    fn block_n<const R2: usize, const P2: usize>(
        &self,
        s: &mut ModalState<T>,
        x: &[T],
        y: &mut [T],
    ) {
        let lanes = |f: &dyn Fn(usize) -> T| -> [T; 2] { [f(0), f(1)] };
        let dr: [[T; 2]; R2] = core::array::from_fn(|c| lanes(&|l| self.real[2 * c + l].d));
        let gr: [[T; 2]; R2] = core::array::from_fn(|c| lanes(&|l| self.real[2 * c + l].g));
        let na0: [[T; 2]; P2] = core::array::from_fn(|c| lanes(&|l| self.pairs[2 * c + l].na[0]));
        let na1: [[T; 2]; P2] = core::array::from_fn(|c| lanes(&|l| self.pairs[2 * c + l].na[1]));
        let b0: [[T; 2]; P2] = core::array::from_fn(|c| lanes(&|l| self.pairs[2 * c + l].b[0]));
        let b1: [[T; 2]; P2] = core::array::from_fn(|c| lanes(&|l| self.pairs[2 * c + l].b[1]));
        let mut xr: [[T; 2]; R2] = core::array::from_fn(|c| lanes(&|l| s.r[2 * c + l]));
        let mut x0: [[T; 2]; P2] = core::array::from_fn(|c| lanes(&|l| s.p[2 * c + l][0]));
        let mut x1: [[T; 2]; P2] = core::array::from_fn(|c| lanes(&|l| s.p[2 * c + l][1]));
        let d = self.d;
        for (ui, yi) in x.iter().zip(y.iter_mut()) {
            let u = *ui;
            let mut ar = [T::ZERO; 2];
            for c in 0..R2 {
                for l in 0..2 {
                    let v = gr[c][l] * xr[c][l];
                    ar[l] = if c == 0 { v } else { ar[l] + v };
                }
            }
            let mut ap = [T::ZERO; 2];
            for c in 0..P2 {
                for l in 0..2 {
                    ap[l] = if c == 0 { x0[c][l] } else { ap[l] + x0[c][l] };
                }
            }
            *yi = ((ar[0] + ar[1]) + (ap[0] + ap[1])) + d * u;
            for c in 0..R2 {
                for l in 0..2 {
                    xr[c][l] = xr[c][l] + dr[c][l] * (u - xr[c][l]);
                }
            }
            for c in 0..P2 {
                for l in 0..2 {
                    let t = x0[c][l];
                    x0[c][l] = (na0[c][l] * t + x1[c][l]) + b0[c][l] * u;
                    x1[c][l] = na1[c][l] * t + b1[c][l] * u;
                }
            }
        }
        for c in 0..R2 {
            s.r[2 * c..2 * c + 2].copy_from_slice(&xr[c]);
        }
        for c in 0..P2 {
            for l in 0..2 {
                s.p[2 * c + l] = [x0[c][l], x1[c][l]];
            }
        }
    }

    fn block_any(&self, s: &mut ModalState<T>, x: &[T], y: &mut [T]) {
        for (ui, yi) in x.iter().zip(y.iter_mut()) {
            *yi = self.output(s, *ui);
            self.advance(s, *ui);
        }
    }

    /// Filter a block from state `s`.
    pub fn block(&self, s: &mut ModalState<T>, x: &[T], y: &mut [T]) {
        // Padded classes (5 × 4 instantiations: up to 8 real modes and 6 pairs) cover every
        // plant of this library; larger forms take the general loop.
        macro_rules! dispatch {
            ($($r:literal),*; $($p:literal),*) => {
                dispatch!(@r [$($r),*] [$($p),*])
            };
            (@r [$($r:literal),*] $ps:tt) => {{
                $( if self.nr <= 2 * $r { return dispatch!(@p $r $ps); } )*
                self.block_any(s, x, y)
            }};
            (@p $r:literal [$($p:literal),*]) => {{
                $( if self.np <= 2 * $p { return self.block_n::<$r, $p>(s, x, y); } )*
                self.block_any(s, x, y)
            }};
        }
        dispatch!(0, 1, 2, 3, 4; 0, 1, 2, 3)
    }
}

impl<T: Float> crate::process::SplitProcess<ModalState<T>, T> for ModalCoeffs<T> {
    #[inline]
    fn process(&self, state: &mut ModalState<T>, u: T) -> T {
        let y = self.output(state, u);
        self.advance(state, u);
        y
    }
    fn block(&self, state: &mut ModalState<T>, x: &[T], y: &mut [T]) {
        ModalCoeffs::block(self, state, x, y)
    }
}

/// A modal form with its own state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Modal<T = f64> {
    /// The coefficients.
    pub coeffs: ModalCoeffs<T>,
    /// The state.
    pub state: ModalState<T>,
}

impl Modal {
    /// A modal form at rest; see [`ModalCoeffs::new`].
    pub fn new(real: &[[f64; 2]], pairs: &[[f64; 4]], d: f64) -> Result<Self, LtiError> {
        Self::new_in(real, pairs, d)
    }
}

impl<T: Float> Modal<T> {
    /// A modal form at rest in the float type `T`.
    pub fn new_in(real: &[[f64; 2]], pairs: &[[f64; 4]], d: f64) -> Result<Self, LtiError> {
        Ok(Modal {
            coeffs: ModalCoeffs::new_in(real, pairs, d)?,
            state: ModalState::default(),
        })
    }
    /// The next output when D = 0.
    #[inline]
    pub fn output_peek(&self) -> T {
        self.coeffs.output_peek(&self.state)
    }
    /// Advance with input u.
    #[inline]
    pub fn advance(&mut self, u: T) {
        self.coeffs.advance(&mut self.state, u)
    }
    /// Back to rest.
    pub fn reset(&mut self) {
        self.state = ModalState::default();
    }
}

impl<T: Float> Process<T> for Modal<T> {
    #[inline]
    fn process(&mut self, u: T) -> T {
        crate::process::SplitProcess::process(&self.coeffs, &mut self.state, u)
    }
    fn block(&mut self, x: &[T], y: &mut [T]) {
        self.coeffs.block(&mut self.state, x, y)
    }
}

// peek/advance/save/restore on `coeffs` + a `Copy` state, as every stepper here does
crate::lti::impl_lookahead!(Modal, ModalState);
