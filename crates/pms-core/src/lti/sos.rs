//! Biquad cascade (second-order sections) in transposed direct form II.
//!
//! Rows come in scipy's layout `[b0 b1 b2 a0 a1 a2]` and are normalised by `a0`. A strictly
//! proper cascade (needed for a plant in a closed loop) has a row with b0 = 0; note that
//! `scipy.signal.tf2sos` / `zpk2sos` drop leading numerator zeros / pad zeros at the origin, which
//! silently removes the one-sample delay of a ZOH model — build such rows by hand or use the
//! state-space form.
//!
//! Why DF2T: it is the structure `scipy.signal.sosfilt` uses, so a design checked in Python is
//! reproduced here to rounding; it needs two states per section (DF1 needs four); and — unlike
//! plain direct form II, whose internal signal x/A(z) has a DC gain of 1/((1−p₁)(1−p₂)) ≈ 1e12 for
//! the plant's creep poles at 1 − 7e-7 — its states stay of the size of the section's input and
//! output (s₁ ≈ y − b₀x), so nothing large is formed and cancelled. A creep zero/pole pair placed
//! in one section has a DC gain near 1 and its rounding noise, integrated by the near-unity pole,
//! stays around √(1/(1−p²))·ε·|y| ≈ 1e-12 relative in f64. In f32 (firmware) that factor makes
//! ε ≈ 6e-8 useless: there use a delta-operator form or keep the creep sections in f64.
//! (DF1's advantage, glitch-free coefficient changes at run time, is not needed here: the
//! coefficients are fixed once designed.)
//!
//! Generic over the float type ([`Float`]: f64 by default, f32 for firmware); coefficients come in
//! as f64 and an f32 cascade checks stability after rounding them (see [`super::float`] for what
//! that means for the creep sections).
use super::{Float, Lookahead, LtiError, POLE_TOLERANCE};
use crate::Process;

/// Most sections a cascade may have (order 48). A sampled-plant inverse Ĝ⁻¹F of a stage with
/// six creep pairs, two extra modes and a fractional delay takes 18 (each slow real pole its
/// own section), beside an F of order 9; 16 could not hold it.
pub const MAX_SECTIONS: usize = 24;

/// One normalised section: y = (b0 + b1 z⁻¹ + b2 z⁻²) / (1 + a1 z⁻¹ + a2 z⁻²) x.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Biquad<T = f64> {
    /// Numerator b0, b1, b2 (after division by a0).
    pub b: [T; 3],
    /// Denominator a1, a2 (after division by a0; a0 = 1 implied).
    pub a: [T; 2],
}

impl<T: Float> Biquad<T> {
    /// Normalise a scipy row `[b0 b1 b2 a0 a1 a2]` in f64, then round to `T`.
    pub fn from_row_in(row: &[f64; 6]) -> Result<Self, LtiError> {
        let s = Biquad::<f64>::from_row(row)?;
        let r = Biquad {
            b: s.b.map(T::from_f64),
            a: s.a.map(T::from_f64),
        };
        // f32 overflows where f64 did not
        if r.widen()
            .b
            .iter()
            .chain(r.widen().a.iter())
            .any(|v| !v.is_finite())
        {
            return Err(LtiError::NonFinite { param: "sos" });
        }
        Ok(r)
    }

    /// The same section in f64 (exact).
    pub fn widen(&self) -> Biquad<f64> {
        Biquad {
            b: self.b.map(T::to_f64),
            a: self.a.map(T::to_f64),
        }
    }

    /// One DF2T step with an explicit state; returns y and the next state.
    #[inline(always)]
    fn step(&self, s: [T; 2], x: T) -> (T, [T; 2]) {
        let y = self.b[0] * x + s[0];
        let s0 = self.b[1] * x - self.a[0] * y + s[1];
        let s1 = self.b[2] * x - self.a[1] * y;
        (y, [s0, s1])
    }
}

impl Biquad {
    /// Normalise a scipy row `[b0 b1 b2 a0 a1 a2]`.
    pub fn from_row(row: &[f64; 6]) -> Result<Self, LtiError> {
        if row.iter().any(|v| !v.is_finite()) {
            return Err(LtiError::NonFinite { param: "sos" });
        }
        let a0 = row[3];
        if a0 == 0.0 {
            return Err(LtiError::ZeroA0);
        }
        let s = Biquad {
            b: [row[0] / a0, row[1] / a0, row[2] / a0],
            a: [row[4] / a0, row[5] / a0],
        };
        // Division by a tiny a0 can overflow.
        if s.b.iter().chain(s.a.iter()).any(|v| !v.is_finite()) {
            return Err(LtiError::NonFinite { param: "sos" });
        }
        Ok(s)
    }

    /// The normalised row `[b0 b1 b2 1 a1 a2]`.
    pub fn row(&self) -> [f64; 6] {
        [self.b[0], self.b[1], self.b[2], 1.0, self.a[0], self.a[1]]
    }

    /// Largest pole modulus: roots of z² + a1 z + a2, in the cancellation-free form.
    pub fn pole_radius(&self) -> f64 {
        let [a1, a2] = self.a;
        let d = a1 * a1 - 4.0 * a2;
        if d < 0.0 {
            // Complex pair: |p|² = p·p̄ = a2.
            return libm::sqrt(a2);
        }
        // Real roots: r1 = (−a1 − sign(a1)√d)/2 has no cancellation, r2 = a2 / r1.
        let sq = libm::sqrt(d);
        let r1 = if a1 >= 0.0 {
            -0.5 * (a1 + sq)
        } else {
            0.5 * (sq - a1)
        };
        if r1 == 0.0 {
            return 0.0; // a1 = a2 = 0: both poles at the origin
        }
        let r2 = a2 / r1;
        libm::fabs(r1).max(libm::fabs(r2))
    }
}

/// The coefficients of a cascade of up to [`MAX_SECTIONS`] sections (fixed storage, `Copy`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SosCoeffs<T = f64> {
    n: usize,
    sections: [Biquad<T>; MAX_SECTIONS],
}

impl SosCoeffs {
    /// Build from scipy rows; checks finiteness, a0 ≠ 0, count and stability
    /// (every pole |p| ≤ 1 + [`POLE_TOLERANCE`]; poles on the unit circle are allowed).
    pub fn new(rows: &[[f64; 6]]) -> Result<Self, LtiError> {
        Self::new_in(rows)
    }
}

impl<T: Float> SosCoeffs<T> {
    /// [`SosCoeffs::new`] in the float type `T` (`SosCoeffs::<f32>::new_in(&rows)`): the rows
    /// are normalised in f64, rounded to `T`, and the *rounded* poles are checked.
    pub fn new_in(rows: &[[f64; 6]]) -> Result<Self, LtiError> {
        if rows.is_empty() {
            return Err(LtiError::Empty);
        }
        if rows.len() > MAX_SECTIONS {
            return Err(LtiError::TooLarge { param: "sos" });
        }
        let mut sections = [Biquad::<T>::default(); MAX_SECTIONS];
        for (dst, row) in sections.iter_mut().zip(rows) {
            *dst = Biquad::from_row_in(row)?;
        }
        let c = SosCoeffs {
            n: rows.len(),
            sections,
        };
        if c.pole_radius() > 1.0 + POLE_TOLERANCE {
            return Err(LtiError::Unstable { param: "sos" });
        }
        Ok(c)
    }

    /// The sections in use.
    pub fn sections(&self) -> &[Biquad<T>] {
        &self.sections[..self.n]
    }

    /// Number of sections.
    pub fn n_sections(&self) -> usize {
        self.n
    }

    /// Largest pole modulus over all sections (of the coefficients as stored).
    pub fn pole_radius(&self) -> f64 {
        self.sections()
            .iter()
            .map(|s| s.widen().pole_radius())
            .fold(0.0, f64::max)
    }

    /// Direct feedthrough: the product of the b0.
    pub fn feedthrough(&self) -> f64 {
        self.sections().iter().map(|s| s.b[0].to_f64()).product()
    }

    /// The output for `x` from `state`, without changing it.
    #[inline]
    pub fn peek(&self, state: &SosState<T>, x: T) -> T {
        let mut v = x;
        for (sec, s) in self.sections().iter().zip(state.s.iter()) {
            v = sec.b[0] * v + s[0];
        }
        v
    }
}

/// The state of a cascade: two DF2T registers per section.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SosState<T = f64> {
    s: [[T; 2]; MAX_SECTIONS],
}

impl<T: Float> Default for SosState<T> {
    fn default() -> Self {
        SosState {
            s: [[T::ZERO; 2]; MAX_SECTIONS],
        }
    }
}

impl<T: Float> SosState<T> {
    /// The registers of the first `n` sections.
    pub fn registers(&self, n: usize) -> &[[T; 2]] {
        &self.s[..n]
    }
}

impl<T: Float> SosCoeffs<T> {
    /// One sample through exactly `N` sections: the section loop unrolled, with no loop
    /// bookkeeping (the same operations in the same order as the general loop: bit-identical).
    #[inline(always)]
    fn process_n<const N: usize>(&self, state: &mut SosState<T>, x: T) -> T {
        let mut v = x;
        for k in 0..N {
            let (y, next) = self.sections[k].step(state.s[k], v);
            state.s[k] = next;
            v = y;
        }
        v
    }
}

impl<T: Float> crate::process::SplitProcess<SosState<T>, T> for SosCoeffs<T> {
    /// One sample (per-sample callers such as the composite controller step every block once
    /// per sample: the counts up to 6 take an unrolled path).
    #[inline]
    fn process(&self, state: &mut SosState<T>, x: T) -> T {
        match self.n {
            1 => self.process_n::<1>(state, x),
            2 => self.process_n::<2>(state, x),
            3 => self.process_n::<3>(state, x),
            4 => self.process_n::<4>(state, x),
            5 => self.process_n::<5>(state, x),
            6 => self.process_n::<6>(state, x),
            _ => {
                let mut v = x;
                for (sec, s) in self.sections().iter().zip(state.s.iter_mut()) {
                    let (y, next) = sec.step(*s, v);
                    *s = next;
                    v = y;
                }
                v
            }
        }
    }
}

/// A cascade with its own state (coefficients + state).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sos<T = f64> {
    /// The coefficients.
    pub coeffs: SosCoeffs<T>,
    /// The state.
    pub state: SosState<T>,
}

impl Sos {
    /// A cascade at rest; see [`SosCoeffs::new`].
    pub fn new(rows: &[[f64; 6]]) -> Result<Self, LtiError> {
        Self::new_in(rows)
    }
}

impl<T: Float> Sos<T> {
    /// A cascade at rest in the float type `T` (`Sos::<f32>::new_in(&rows)`); see
    /// [`SosCoeffs::new_in`].
    pub fn new_in(rows: &[[f64; 6]]) -> Result<Self, LtiError> {
        Ok(Sos {
            coeffs: SosCoeffs::new_in(rows)?,
            state: SosState::default(),
        })
    }

    /// Back to rest.
    pub fn reset(&mut self) {
        self.state = SosState::default();
    }
}

impl<T: Float> Sos<T> {
    /// `block` for exactly `N` sections: with the count known at compile time the section loop
    /// unrolls and the registers stay in CPU registers across samples instead of round-tripping
    /// through memory every sample (the same operations in the same order: bit-identical).
    ///
    /// Software-pipelined ("skewed"): in one iteration section k works on sample t − k, taking
    /// the output section k − 1 produced in the previous iteration, so the N sections of an
    /// iteration are independent and run side by side; the only serial chain left is each
    /// section's own recursion. Every section still sees its inputs in order and performs the
    /// same operations on them as [`process`](Process::process): bit-identical.
    #[inline(always)]
    #[allow(clippy::needless_range_loop, clippy::manual_memcpy)] // explicit skew, unrolled
    fn block_n<const N: usize>(&mut self, x: &[T], y: &mut [T]) {
        let len = x.len().min(y.len());
        // Beyond ~10 sections the skewed loop's registers (inputs, outputs, states) no longer
        // fit the 16 SIMD registers and it spills; the plain order is faster there. At exactly
        // 3 sections the plain order is faster too (CPU time of `examples/modal_speed sos 3`,
        // 10⁸ samples: 3.9 against 4.6 ns/sample; 1, 2 equal, 4-10 faster skewed).
        if N > SKEW_MAX || N == 3 {
            return self.block_plain::<N>(x, y);
        }
        if len < N {
            for (xi, yi) in x.iter().zip(y.iter_mut()) {
                *yi = Process::process(self, *xi);
            }
            return;
        }
        let sec: [Biquad<T>; N] = core::array::from_fn(|k| self.coeffs.sections[k]);
        let mut st: [[T; 2]; N] = core::array::from_fn(|k| self.state.s[k]);
        // inp[k]: the sample waiting for section k
        let mut inp = [T::ZERO; N];
        // prologue: t = 0..N-1, section k active when k <= t
        for t in 0..N - 1 {
            inp[0] = x[t];
            let mut out = [T::ZERO; N];
            for k in 0..=t {
                let (v, next) = sec[k].step(st[k], inp[k]);
                st[k] = next;
                out[k] = v;
            }
            for k in (1..=t + 1).rev() {
                inp[k] = out[k - 1];
            }
        }
        // steady state: t = N-1..len, all sections active, y[t - (N-1)] leaves the last one
        for t in N - 1..len {
            inp[0] = x[t];
            let mut out = [T::ZERO; N];
            for k in 0..N {
                let (v, next) = sec[k].step(st[k], inp[k]);
                st[k] = next;
                out[k] = v;
            }
            y[t + 1 - N] = out[N - 1];
            for k in 1..N {
                inp[k] = out[k - 1];
            }
        }
        // epilogue: t = len..len+N-1, section k active when t - k < len
        for t in len..len + N - 1 {
            let mut out = [T::ZERO; N];
            for k in t + 1 - len..N {
                let (v, next) = sec[k].step(st[k], inp[k]);
                st[k] = next;
                out[k] = v;
            }
            y[t + 1 - N] = out[N - 1];
            for k in (t + 2 - len..N).rev() {
                inp[k] = out[k - 1];
            }
        }
        self.state.s[..N].copy_from_slice(&st);
    }

    /// `block` for exactly `N` sections, sample by sample through the unrolled cascade.
    #[inline(always)]
    fn block_plain<const N: usize>(&mut self, x: &[T], y: &mut [T]) {
        let sec: [Biquad<T>; N] = core::array::from_fn(|k| self.coeffs.sections[k]);
        let mut st: [[T; 2]; N] = core::array::from_fn(|k| self.state.s[k]);
        for (xi, yi) in x.iter().zip(y.iter_mut()) {
            let mut v = *xi;
            for (b, s) in sec.iter().zip(st.iter_mut()) {
                let (out, next) = b.step(*s, v);
                *s = next;
                v = out;
            }
            *yi = v;
        }
        self.state.s[..N].copy_from_slice(&st);
    }
}

/// Largest section count stepped by the software-pipelined block loop.
const SKEW_MAX: usize = 10;

impl<T: Float> Process<T> for Sos<T> {
    #[inline]
    fn process(&mut self, x: T) -> T {
        crate::process::SplitProcess::process(&self.coeffs, &mut self.state, x)
    }

    fn block(&mut self, x: &[T], y: &mut [T]) {
        match self.coeffs.n {
            1 => self.block_n::<1>(x, y),
            2 => self.block_n::<2>(x, y),
            3 => self.block_n::<3>(x, y),
            4 => self.block_n::<4>(x, y),
            5 => self.block_n::<5>(x, y),
            6 => self.block_n::<6>(x, y),
            7 => self.block_n::<7>(x, y),
            8 => self.block_n::<8>(x, y),
            9 => self.block_n::<9>(x, y),
            10 => self.block_n::<10>(x, y),
            11 => self.block_n::<11>(x, y),
            12 => self.block_n::<12>(x, y),
            _ => {
                for (xi, yi) in x.iter().zip(y.iter_mut()) {
                    *yi = self.process(*xi);
                }
            }
        }
    }
}

impl Lookahead for Sos {
    type State = SosState;
    #[inline]
    fn peek(&self, x: f64) -> f64 {
        self.coeffs.peek(&self.state, x)
    }
    #[inline]
    fn advance(&mut self, x: f64) {
        let _ = Process::process(self, x);
    }
    fn feedthrough(&self) -> f64 {
        self.coeffs.feedthrough()
    }
    #[inline]
    fn save(&self) -> SosState {
        self.state
    }
    #[inline]
    fn restore(&mut self, s: &SosState) {
        self.state = *s;
    }
    fn reset(&mut self) {
        Sos::reset(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pole_radius_cases() {
        let sec = |a1: f64, a2: f64| Biquad {
            b: [1.0, 0.0, 0.0],
            a: [a1, a2],
        };
        assert_eq!(sec(0.0, 0.0).pole_radius(), 0.0);
        assert!((sec(-0.5, 0.0).pole_radius() - 0.5).abs() < 1e-15);
        // (z − 0.9)(z − 0.2) = z² − 1.1 z + 0.18
        assert!((sec(-1.1, 0.18).pole_radius() - 0.9).abs() < 1e-15);
        // complex pair of radius 0.95
        assert!((sec(-1.0, 0.9025).pole_radius() - 0.95).abs() < 1e-15);
        // integrator on the unit circle and a creep pole
        assert_eq!(sec(-1.0, 0.0).pole_radius(), 1.0);
        assert!((sec(-(1.0 - 7e-7), 0.0).pole_radius() - (1.0 - 7e-7)).abs() < 1e-18);
        // (z − 1.2)(z + 0.1)
        assert!((sec(-1.1, -0.12).pole_radius() - 1.2).abs() < 1e-14);
    }

    #[test]
    fn rejects_bad_rows() {
        assert_eq!(SosCoeffs::new(&[]), Err(LtiError::Empty));
        assert_eq!(
            SosCoeffs::new(&[[1.0, 0.0, 0.0, 0.0, 0.0, 0.0]]),
            Err(LtiError::ZeroA0)
        );
        assert_eq!(
            SosCoeffs::new(&[[f64::NAN, 0.0, 0.0, 1.0, 0.0, 0.0]]),
            Err(LtiError::NonFinite { param: "sos" })
        );
        assert_eq!(
            SosCoeffs::new(&[[1.0, 0.0, 0.0, 1.0, -2.1, 1.1]]),
            Err(LtiError::Unstable { param: "sos" })
        );
        let rows = [[1.0, 0.0, 0.0, 1.0, 0.0, 0.0]; MAX_SECTIONS + 1];
        assert_eq!(
            SosCoeffs::new(&rows),
            Err(LtiError::TooLarge { param: "sos" })
        );
        // normalisation by a0
        let c = SosCoeffs::new(&[[2.0, 4.0, 6.0, 2.0, -1.0, 0.5]]).unwrap();
        assert_eq!(c.sections()[0].row(), [1.0, 2.0, 3.0, 1.0, -0.5, 0.25]);
    }

    #[test]
    fn f32_cascade_rounds_and_rechecks_poles() {
        // a 300 Hz low-pass at 20 kHz: f32 tracks f64 to f32 precision
        let rows = [[
            0.0020805671354922925,
            0.004161134270984585,
            0.0020805671354922925,
            1.0,
            -1.866892279711715,
            0.875214548253684,
        ]];
        let mut d = Sos::new(&rows).unwrap();
        let mut f = Sos::<f32>::new_in(&rows).unwrap();
        for k in 0..2000 {
            let x = libm::sin(k as f64 * 0.01);
            let (yd, yf) = (d.process(x), f.process(x as f32));
            assert!((yd - yf as f64).abs() < 1e-5, "{yd} vs {yf}");
        }
        // a creep pole 1 − 7e-7 and its zero 1 − 7.2e-7 both round to 1 − 12·2⁻²⁴ in f32: they
        // cancel and the section's 2.9 % of creep is gone — why f32 firmware keeps creep
        // sections in f64 (or in delta form)
        let (p, z) = (1.0 - 7e-7, 1.0 - 7.2e-7);
        let creep = [[1.0, -z, 0.0, 1.0, -p, 0.0]];
        let dc = |s: &Biquad<f64>| (s.b[0] + s.b[1]) / (1.0 + s.a[0]);
        let c64 = SosCoeffs::new(&creep).unwrap();
        let c32 = SosCoeffs::<f32>::new_in(&creep).unwrap();
        let (g64, g32) = (dc(&c64.sections()[0]), dc(&c32.sections()[0].widen()));
        assert!((g64 - (1.0 - z) / (1.0 - p)).abs() < 1e-6);
        assert_eq!(g32, 1.0, "f32 DC gain {g32} vs {g64}");
        assert!(g64 > 1.028);
        // rounding a pole just inside the circle onto / beyond it is caught after rounding
        let edge = [[1.0, 0.0, 0.0, 1.0, -(1.0 - 1e-12), 0.0]];
        assert!(SosCoeffs::<f32>::new_in(&edge).unwrap().pole_radius() == 1.0);
        assert_eq!(
            SosCoeffs::<f32>::new_in(&[[1.0, 0.0, 0.0, 1.0, 0.0, 1e39]]),
            Err(LtiError::NonFinite { param: "sos" })
        );
    }

    #[test]
    fn block_equals_process_for_every_section_count() {
        let x: [f64; 64] = core::array::from_fn(|k| libm::sin(0.37 * k as f64) + 0.1);
        for n in 1..=MAX_SECTIONS {
            let rows: [[f64; 6]; MAX_SECTIONS] = core::array::from_fn(|k| {
                [
                    0.2 + 0.01 * k as f64,
                    0.1,
                    -0.05,
                    1.0,
                    -0.9 + 0.02 * k as f64,
                    0.3,
                ]
            });
            let mut a = Sos::new(&rows[..n]).unwrap();
            let mut b = a;
            let mut ya = [0.0; 64];
            // in two blocks, so the state carries over between calls
            a.block(&x[..20], &mut ya[..20]);
            a.block(&x[20..], &mut ya[20..]);
            for (xi, yi) in x.iter().zip(ya.iter()) {
                assert_eq!(b.process(*xi), *yi, "n = {n}");
            }
            assert_eq!(a, b, "n = {n}");
        }
    }

    #[test]
    fn peek_then_advance_equals_process() {
        let rows = [
            [0.3, 0.2, 0.1, 1.0, -0.5, 0.2],
            [1.0, -0.9, 0.0, 1.0, -0.99, 0.0],
        ];
        let mut a = Sos::new(&rows).unwrap();
        let mut b = a;
        for k in 0..50 {
            let x = libm::sin(k as f64 * 0.3);
            let yp = b.peek(x);
            b.advance(x);
            assert_eq!(a.process(x), yp);
        }
        assert_eq!(a, b);
    }
}
