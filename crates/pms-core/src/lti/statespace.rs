//! Dense SISO state-space stepper: x⁺ = A x + B u, y = C x + D u.
//!
//! The order n is chosen at run time up to [`MAX_ORDER`]; storage is fixed-size arrays (no heap,
//! no const generic to thread through every caller), and each step touches only the leading
//! n × n block, so a 10-state plant costs 10² multiply-adds, not 32². Output convention as
//! `scipy.signal.dlsim`: y[k] = C x[k] + D u[k], then x[k+1] = A x[k] + B u[k].
//!
//! Conditioning: the realisation matters more than the structure. A companion (controllable
//! canonical) form of the plant with its creep poles at 1 − 7e-7 has coefficients that cancel
//! to ~1e-7 and loses digits; use a modal / block-diagonal or balanced realisation (or a
//! [`super::Sos`] cascade with each creep pair in its own section).
//!
//! Stability is not checked here (an eigenvalue solver needs more than no_std offers robustly);
//! the Python binding checks the poles with LAPACK before building one.
use super::{Lookahead, LtiError};
use crate::Process;

/// Highest order a state-space stepper may have.
pub const MAX_ORDER: usize = 32;

/// A, B, C, D of an order-n SISO system (the leading n entries are used; the rest are zero).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StateSpaceCoeffs {
    n: usize,
    a: [[f64; MAX_ORDER]; MAX_ORDER],
    b: [f64; MAX_ORDER],
    c: [f64; MAX_ORDER],
    d: f64,
}

impl StateSpaceCoeffs {
    /// Build from A (row-major, n·n entries), B (n), C (n) and D. n = 0 is a pure gain D.
    pub fn new(a: &[f64], b: &[f64], c: &[f64], d: f64) -> Result<Self, LtiError> {
        let n = b.len();
        if n > MAX_ORDER {
            return Err(LtiError::TooLarge);
        }
        if a.len() != n * n || c.len() != n {
            return Err(LtiError::Shape);
        }
        if !d.is_finite() || a.iter().chain(b).chain(c).any(|v| !v.is_finite()) {
            return Err(LtiError::NonFinite);
        }
        let mut s = StateSpaceCoeffs {
            n,
            a: [[0.0; MAX_ORDER]; MAX_ORDER],
            b: [0.0; MAX_ORDER],
            c: [0.0; MAX_ORDER],
            d,
        };
        for i in 0..n {
            s.a[i][..n].copy_from_slice(&a[i * n..(i + 1) * n]);
        }
        s.b[..n].copy_from_slice(b);
        s.c[..n].copy_from_slice(c);
        Ok(s)
    }

    /// The order n.
    pub fn order(&self) -> usize {
        self.n
    }
    /// Row i of A (length n).
    pub fn a_row(&self, i: usize) -> &[f64] {
        &self.a[i][..self.n]
    }
    /// B (length n).
    pub fn b(&self) -> &[f64] {
        &self.b[..self.n]
    }
    /// C (length n).
    pub fn c(&self) -> &[f64] {
        &self.c[..self.n]
    }
    /// D.
    pub fn d(&self) -> f64 {
        self.d
    }

    /// C x (the output when D = 0, or the part that does not depend on u).
    #[inline]
    pub fn output_peek(&self, state: &StateSpaceState) -> f64 {
        let n = self.n;
        self.c[..n]
            .iter()
            .zip(&state.x[..n])
            .map(|(c, x)| c * x)
            .sum()
    }

    /// y = C x + D u without advancing.
    #[inline]
    pub fn output(&self, state: &StateSpaceState, u: f64) -> f64 {
        self.output_peek(state) + self.d * u
    }

    /// x ← A x + B u.
    #[inline]
    pub fn advance(&self, state: &mut StateSpaceState, u: f64) {
        // Orders up to 12 (every plant and controller of this library) with the order known at
        // compile time: the loops unroll, no 32-entry scratch is zeroed, and rows overlap in the
        // pipeline. Same operations in the same order as the general loop: bit-identical.
        match self.n {
            0 => {}
            1 => self.advance_n::<1>(state, u),
            2 => self.advance_n::<2>(state, u),
            3 => self.advance_n::<3>(state, u),
            4 => self.advance_n::<4>(state, u),
            5 => self.advance_n::<5>(state, u),
            6 => self.advance_n::<6>(state, u),
            7 => self.advance_n::<7>(state, u),
            8 => self.advance_n::<8>(state, u),
            9 => self.advance_n::<9>(state, u),
            10 => self.advance_n::<10>(state, u),
            11 => self.advance_n::<11>(state, u),
            12 => self.advance_n::<12>(state, u),
            _ => self.advance_any(state, u),
        }
    }

    #[inline(always)]
    fn advance_n<const N: usize>(&self, state: &mut StateSpaceState, u: f64) {
        let x: [f64; N] = core::array::from_fn(|j| state.x[j]);
        for i in 0..N {
            let row = &self.a[i][..N];
            state.x[i] = row.iter().zip(&x).map(|(a, x)| a * x).sum::<f64>() + self.b[i] * u;
        }
    }

    fn advance_any(&self, state: &mut StateSpaceState, u: f64) {
        let n = self.n;
        let mut next = [0.0; MAX_ORDER];
        for (i, nx) in next[..n].iter_mut().enumerate() {
            let row = &self.a[i][..n];
            *nx = row
                .iter()
                .zip(&state.x[..n])
                .map(|(a, x)| a * x)
                .sum::<f64>()
                + self.b[i] * u;
        }
        state.x[..n].copy_from_slice(&next[..n]);
    }
}

/// The state vector x (leading n entries used).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StateSpaceState {
    x: [f64; MAX_ORDER],
}

impl Default for StateSpaceState {
    fn default() -> Self {
        StateSpaceState {
            x: [0.0; MAX_ORDER],
        }
    }
}

impl StateSpaceState {
    /// The first n state entries.
    pub fn x(&self, n: usize) -> &[f64] {
        &self.x[..n]
    }
}

impl crate::process::SplitProcess<StateSpaceState> for StateSpaceCoeffs {
    #[inline]
    fn process(&self, state: &mut StateSpaceState, u: f64) -> f64 {
        let y = self.output(state, u);
        self.advance(state, u);
        y
    }
}

/// A state-space system with its own state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StateSpace {
    /// The coefficients.
    pub coeffs: StateSpaceCoeffs,
    /// The state.
    pub state: StateSpaceState,
}

impl StateSpace {
    /// A system at rest; see [`StateSpaceCoeffs::new`].
    pub fn new(a: &[f64], b: &[f64], c: &[f64], d: f64) -> Result<Self, LtiError> {
        Ok(StateSpace {
            coeffs: StateSpaceCoeffs::new(a, b, c, d)?,
            state: StateSpaceState::default(),
        })
    }
    /// C x: the next output when D = 0 (closed loops read it before choosing u).
    #[inline]
    pub fn output_peek(&self) -> f64 {
        self.coeffs.output_peek(&self.state)
    }
    /// x ← A x + B u.
    #[inline]
    pub fn advance(&mut self, u: f64) {
        self.coeffs.advance(&mut self.state, u)
    }
    /// Back to x = 0.
    pub fn reset(&mut self) {
        self.state = StateSpaceState::default();
    }
}

impl Process<f64> for StateSpace {
    #[inline]
    fn process(&mut self, u: f64) -> f64 {
        crate::process::SplitProcess::process(&self.coeffs, &mut self.state, u)
    }
}

impl Lookahead for StateSpace {
    type State = StateSpaceState;
    #[inline]
    fn peek(&self, u: f64) -> f64 {
        self.coeffs.output(&self.state, u)
    }
    #[inline]
    fn advance(&mut self, u: f64) {
        StateSpace::advance(self, u)
    }
    fn feedthrough(&self) -> f64 {
        self.coeffs.d
    }
    #[inline]
    fn save(&self) -> StateSpaceState {
        self.state
    }
    #[inline]
    fn restore(&mut self, s: &StateSpaceState) {
        self.state = *s;
    }
    fn reset(&mut self) {
        StateSpace::reset(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shapes_and_values() {
        assert_eq!(
            StateSpaceCoeffs::new(&[1.0], &[1.0, 2.0], &[1.0, 0.0], 0.0),
            Err(LtiError::Shape)
        );
        assert_eq!(
            StateSpaceCoeffs::new(&[f64::INFINITY], &[1.0], &[1.0], 0.0),
            Err(LtiError::NonFinite)
        );
        let big = [0.0; (MAX_ORDER + 1) * (MAX_ORDER + 1)];
        let v = [0.0; MAX_ORDER + 1];
        assert_eq!(
            StateSpaceCoeffs::new(&big, &v, &v, 0.0),
            Err(LtiError::TooLarge)
        );
        // pure gain
        let mut g = StateSpace::new(&[], &[], &[], 2.5).unwrap();
        assert_eq!(g.process(2.0), 5.0);
    }

    #[test]
    fn unrolled_orders_equal_the_general_loop() {
        for n in 1..=MAX_ORDER {
            let a: Vec<f64> = (0..n * n)
                .map(|k| 0.5 / n as f64 * libm::cos(k as f64))
                .collect();
            let b: Vec<f64> = (0..n).map(|k| 1.0 + 0.1 * k as f64).collect();
            let c: Vec<f64> = (0..n).map(|k| libm::sin(k as f64 + 0.5)).collect();
            let s = StateSpaceCoeffs::new(&a, &b, &c, 0.0).unwrap();
            let (mut x1, mut x2) = (StateSpaceState::default(), StateSpaceState::default());
            for k in 0..50 {
                let u = libm::sin(0.3 * k as f64);
                s.advance(&mut x1, u);
                s.advance_any(&mut x2, u);
                assert_eq!(x1, x2, "n = {n}");
            }
        }
    }

    #[test]
    fn integrator_accumulates() {
        // x⁺ = x + u, y = x: the output lags the input sum by one sample.
        let mut s = StateSpace::new(&[1.0], &[1.0], &[1.0], 0.0).unwrap();
        let ys: [f64; 4] = core::array::from_fn(|_| s.process(1.0));
        assert_eq!(ys, [0.0, 1.0, 2.0, 3.0]);
        assert_eq!(s.output_peek(), 4.0);
    }
}
