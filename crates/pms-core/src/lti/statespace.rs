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
//!
//! Generic over the float type ([`Float`]: f64 by default, f32 for firmware): matrices come in as
//! f64 and are rounded once; the caller checks stability of the rounded A (see [`super::float`]).
use super::{Float, LtiError};
use crate::Process;

/// Highest order a state-space stepper may have.
pub const MAX_ORDER: usize = 32;

/// A, B, C, D of an order-n SISO system (the leading n entries are used; the rest are zero).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StateSpaceCoeffs<T = f64> {
    n: usize,
    a: [[T; MAX_ORDER]; MAX_ORDER],
    b: [T; MAX_ORDER],
    c: [T; MAX_ORDER],
    d: T,
    /// Anti-windup tracking gain L (zero: none), see [`StateSpaceCoeffs::with_tracking`].
    l: [T; MAX_ORDER],
    tracking: bool,
}

impl StateSpaceCoeffs {
    /// Build from A (row-major, n·n entries), B (n), C (n) and D. n = 0 is a pure gain D.
    pub fn new(a: &[f64], b: &[f64], c: &[f64], d: f64) -> Result<Self, LtiError> {
        Self::new_in(a, b, c, d)
    }
}

impl<T: Float> StateSpaceCoeffs<T> {
    /// [`StateSpaceCoeffs::new`] in the float type `T` (f64 input, rounded once).
    pub fn new_in(a: &[f64], b: &[f64], c: &[f64], d: f64) -> Result<Self, LtiError> {
        let n = b.len();
        if n > MAX_ORDER {
            return Err(LtiError::TooLarge { param: "B" });
        }
        if a.len() != n * n {
            return Err(LtiError::Shape { param: "A" });
        }
        if c.len() != n {
            return Err(LtiError::Shape { param: "C" });
        }
        for (param, v) in [
            ("A", a),
            ("B", b),
            ("C", c),
            ("D", core::slice::from_ref(&d)),
        ] {
            if v.iter().any(|x| !x.is_finite()) {
                return Err(LtiError::NonFinite { param });
            }
        }
        let mut s = StateSpaceCoeffs {
            n,
            a: [[T::ZERO; MAX_ORDER]; MAX_ORDER],
            b: [T::ZERO; MAX_ORDER],
            c: [T::ZERO; MAX_ORDER],
            d: T::from_f64(d),
            l: [T::ZERO; MAX_ORDER],
            tracking: false,
        };
        let put = |dst: &mut [T], src: &[f64]| {
            for (o, v) in dst.iter_mut().zip(src) {
                *o = T::from_f64(*v);
            }
        };
        for i in 0..n {
            put(&mut s.a[i][..n], &a[i * n..(i + 1) * n]);
        }
        put(&mut s.b[..n], b);
        put(&mut s.c[..n], c);
        // f32 overflows where f64 did not
        let wide = |v: &T| v.to_f64().is_finite();
        let parts: [(&'static str, &[T]); 4] = [
            ("A", s.a.as_flattened()),
            ("B", &s.b),
            ("C", &s.c),
            ("D", core::slice::from_ref(&s.d)),
        ];
        for (param, v) in parts {
            if !v.iter().all(wide) {
                return Err(LtiError::NonFinite { param });
            }
        }
        Ok(s)
    }

    /// The same system with an anti-windup tracking gain L (n entries): while the controller's
    /// output is clipped, x⁺ = A x + B u + L (u_applied − u_wanted), i.e. the state evolves with
    /// A − L C against the applied output (observer-form anti-windup). The caller chooses L so
    /// that A − L C is stable (the Python side solves a Riccati equation for it).
    pub fn with_tracking(mut self, l: &[f64]) -> Result<Self, LtiError> {
        if l.len() != self.n {
            return Err(LtiError::Shape { param: "L" });
        }
        if l.iter().any(|v| !v.is_finite()) {
            return Err(LtiError::NonFinite { param: "L" });
        }
        let mut gain = [T::ZERO; MAX_ORDER];
        for (o, v) in gain.iter_mut().zip(l) {
            *o = T::from_f64(*v);
            if !o.to_f64().is_finite() {
                return Err(LtiError::NonFinite { param: "L" });
            }
        }
        self.l = gain;
        self.tracking = true;
        Ok(self)
    }

    /// The tracking gain L (length n), if one was set.
    pub fn tracking(&self) -> Option<&[T]> {
        self.tracking.then(|| &self.l[..self.n])
    }

    /// x ← x + L·delta when a tracking gain is set; returns whether it is.
    #[inline]
    pub fn track(&self, state: &mut StateSpaceState<T>, delta: T) -> bool {
        if self.tracking {
            for (x, l) in state.x[..self.n].iter_mut().zip(&self.l[..self.n]) {
                *x = *x + *l * delta;
            }
        }
        self.tracking
    }

    /// The order n.
    pub fn order(&self) -> usize {
        self.n
    }
    /// Row i of A (length n).
    pub fn a_row(&self, i: usize) -> &[T] {
        &self.a[i][..self.n]
    }
    /// B (length n).
    pub fn b(&self) -> &[T] {
        &self.b[..self.n]
    }
    /// C (length n).
    pub fn c(&self) -> &[T] {
        &self.c[..self.n]
    }
    /// D.
    pub fn d(&self) -> T {
        self.d
    }

    /// C x (the output when D = 0, or the part that does not depend on u).
    #[inline]
    pub fn output_peek(&self, state: &StateSpaceState<T>) -> T {
        let n = self.n;
        self.c[..n]
            .iter()
            .zip(&state.x[..n])
            .map(|(c, x)| *c * *x)
            .sum()
    }

    /// y = C x + D u without advancing.
    #[inline]
    pub fn output(&self, state: &StateSpaceState<T>, u: T) -> T {
        self.output_peek(state) + self.d * u
    }

    /// x ← A x + B u.
    #[inline]
    pub fn advance(&self, state: &mut StateSpaceState<T>, u: T) {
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
    fn advance_n<const N: usize>(&self, state: &mut StateSpaceState<T>, u: T) {
        let x: [T; N] = core::array::from_fn(|j| state.x[j]);
        for i in 0..N {
            let row = &self.a[i][..N];
            state.x[i] = row.iter().zip(&x).map(|(a, x)| *a * *x).sum::<T>() + self.b[i] * u;
        }
    }

    fn advance_any(&self, state: &mut StateSpaceState<T>, u: T) {
        let n = self.n;
        let mut next = [T::ZERO; MAX_ORDER];
        for (i, nx) in next[..n].iter_mut().enumerate() {
            let row = &self.a[i][..n];
            *nx = row
                .iter()
                .zip(&state.x[..n])
                .map(|(a, x)| *a * *x)
                .sum::<T>()
                + self.b[i] * u;
        }
        state.x[..n].copy_from_slice(&next[..n]);
    }
}

/// The state vector x (leading n entries used).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StateSpaceState<T = f64> {
    x: [T; MAX_ORDER],
}

impl<T: Float> Default for StateSpaceState<T> {
    fn default() -> Self {
        StateSpaceState {
            x: [T::ZERO; MAX_ORDER],
        }
    }
}

impl<T: Float> StateSpaceState<T> {
    /// The first n state entries.
    pub fn x(&self, n: usize) -> &[T] {
        &self.x[..n]
    }
}

impl<T: Float> crate::process::SplitProcess<StateSpaceState<T>, T> for StateSpaceCoeffs<T> {
    #[inline]
    fn process(&self, state: &mut StateSpaceState<T>, u: T) -> T {
        let y = self.output(state, u);
        self.advance(state, u);
        y
    }
}

/// A state-space system with its own state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StateSpace<T = f64> {
    /// The coefficients.
    pub coeffs: StateSpaceCoeffs<T>,
    /// The state.
    pub state: StateSpaceState<T>,
}

impl StateSpace {
    /// A system at rest; see [`StateSpaceCoeffs::new`].
    pub fn new(a: &[f64], b: &[f64], c: &[f64], d: f64) -> Result<Self, LtiError> {
        Self::new_in(a, b, c, d)
    }
}

impl<T: Float> StateSpace<T> {
    /// A system at rest in the float type `T` (`StateSpace::<f32>::new_in(..)`).
    pub fn new_in(a: &[f64], b: &[f64], c: &[f64], d: f64) -> Result<Self, LtiError> {
        Ok(StateSpace {
            coeffs: StateSpaceCoeffs::new_in(a, b, c, d)?,
            state: StateSpaceState::default(),
        })
    }
    /// C x: the next output when D = 0 (closed loops read it before choosing u).
    #[inline]
    pub fn output_peek(&self) -> T {
        self.coeffs.output_peek(&self.state)
    }
    /// x ← A x + B u.
    #[inline]
    pub fn advance(&mut self, u: T) {
        self.coeffs.advance(&mut self.state, u)
    }
    /// Back to x = 0.
    pub fn reset(&mut self) {
        self.state = StateSpaceState::default();
    }
}

impl<T: Float> Process<T> for StateSpace<T> {
    #[inline]
    fn process(&mut self, u: T) -> T {
        crate::process::SplitProcess::process(&self.coeffs, &mut self.state, u)
    }
}

// peek/advance/save/restore on `coeffs` + a `Copy` state, as every stepper here does
crate::lti::impl_lookahead!(StateSpace, StateSpaceState, {
    #[inline]
    fn track(&mut self, delta: f64) -> bool {
        self.coeffs.track(&mut self.state, delta)
    }
});

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shapes_and_values() {
        assert_eq!(
            StateSpaceCoeffs::new(&[1.0], &[1.0, 2.0], &[1.0, 0.0], 0.0),
            Err(LtiError::Shape { param: "A" })
        );
        assert_eq!(
            StateSpaceCoeffs::new(&[f64::INFINITY], &[1.0], &[1.0], 0.0),
            Err(LtiError::NonFinite { param: "A" })
        );
        let big = [0.0; (MAX_ORDER + 1) * (MAX_ORDER + 1)];
        let v = [0.0; MAX_ORDER + 1];
        assert_eq!(
            StateSpaceCoeffs::new(&big, &v, &v, 0.0),
            Err(LtiError::TooLarge { param: "B" })
        );
        // pure gain
        let mut g = StateSpace::new(&[], &[], &[], 2.5).unwrap();
        assert_eq!(g.process(2.0), 5.0);
    }

    #[test]
    fn f32_stepper_tracks_f64() {
        let (a, b, c) = ([0.9, 0.1, -0.2, 0.8], [0.5, 0.25], [1.0, -0.5]);
        let mut d = StateSpace::new(&a, &b, &c, 0.1).unwrap();
        let mut f = StateSpace::<f32>::new_in(&a, &b, &c, 0.1).unwrap();
        for k in 0..500 {
            let u = libm::cos(k as f64 * 0.07);
            let (yd, yf) = (d.process(u), f.process(u as f32));
            assert!((yd - yf as f64).abs() < 1e-5, "{yd} vs {yf}");
        }
        assert_eq!(
            StateSpace::<f32>::new_in(&[1e39], &[1.0], &[1.0], 0.0),
            Err(LtiError::NonFinite { param: "A" })
        );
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
    fn tracking_gain_moves_the_state_only_when_set() {
        let s = StateSpaceCoeffs::new(&[1.0], &[1.0], &[2.0], 0.0).unwrap();
        assert_eq!(s.tracking(), None);
        let mut x = StateSpaceState::default();
        assert!(!s.track(&mut x, 3.0));
        assert_eq!(x.x(1), &[0.0]);
        let t = s.with_tracking(&[0.25]).unwrap();
        assert_eq!(t.tracking(), Some(&[0.25][..]));
        assert!(t.track(&mut x, -4.0));
        assert_eq!(x.x(1), &[-1.0]);
        assert_eq!(
            s.with_tracking(&[1.0, 2.0]),
            Err(LtiError::Shape { param: "L" })
        );
        assert_eq!(
            s.with_tracking(&[f64::NAN]),
            Err(LtiError::NonFinite { param: "L" })
        );
        // a tracked integrator clipped at its output: x⁺ = x + u + L (u_sat − C x) settles
        let mut f = StateSpace::new(&[1.0], &[1.0], &[1.0], 0.0).unwrap();
        f.coeffs = f.coeffs.with_tracking(&[0.5]).unwrap();
        for _ in 0..200 {
            let want = f.output_peek();
            let applied = want.min(1.0);
            f.advance(0.1);
            crate::lti::Lookahead::track(&mut f, applied - want);
        }
        // fixed point: x = x + 0.1 + 0.5 (1 − x) → x = 1.2 (bounded, not wound up)
        assert!((f.output_peek() - 1.2).abs() < 1e-12, "{}", f.output_peek());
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
