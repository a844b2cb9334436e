//! Linear time-invariant steppers (issue 3): a biquad cascade ([`sos`]), a dense SISO
//! state-space stepper ([`statespace`]) and the parallel modal form of a ZOH-sampled plant
//! ([`modal`], issue 16).
//!
//! Both keep their coefficients apart from their state, live in fixed-size arrays (no heap, so
//! they work without `alloc` and never allocate in a step), follow the `scipy.signal.lfilter` /
//! `dlsim` convention (`y[k]` is produced from `x[k]` and the state before it, then the state
//! advances) and implement [`Lookahead`] so that a closed loop or an anti-windup scheme can look
//! at the output before committing to a state update.
/// `Lookahead` for a stepper that keeps `coeffs` (with `output(&state, u)` and the
/// feedthrough `d`) apart from a `Copy` `state`, and has inherent `advance` and `reset`.
macro_rules! impl_lookahead {
    ($ty:ty, $state:ty) => {
        $crate::lti::impl_lookahead!($ty, $state, {});
    };
    ($ty:ty, $state:ty, { $($extra:item)* }) => {
        impl $crate::lti::Lookahead for $ty {
            $($extra)*
            type State = $state;
            #[inline]
            fn peek(&self, u: f64) -> f64 {
                self.coeffs.output(&self.state, u)
            }
            #[inline]
            fn advance(&mut self, u: f64) {
                <$ty>::advance(self, u)
            }
            fn feedthrough(&self) -> f64 {
                self.coeffs.d
            }
            #[inline]
            fn save(&self) -> $state {
                self.state
            }
            #[inline]
            fn restore(&mut self, s: &$state) {
                self.state = *s;
            }
            fn reset(&mut self) {
                <$ty>::reset(self)
            }
        }
    };
}
pub(crate) use impl_lookahead;

pub mod float;
pub mod modal;
pub mod sos;
pub mod statespace;

pub use float::Float;

pub use modal::{Modal, ModalCoeffs, ModalState, PairMode, RealMode, MAX_MODES};
pub use sos::{Biquad, Sos, SosCoeffs, SosState, MAX_SECTIONS};
pub use statespace::{StateSpace, StateSpaceCoeffs, StateSpaceState, MAX_ORDER};

use crate::Process;

/// Why a set of coefficients was refused. Every variant names the parameter it is about
/// ([`param`](Self::param), also the start of the message): `"sos"` for a biquad cascade,
/// `"A"`, `"B"`, `"C"`, `"D"`, `"L"` (tracking gain) for a state-space model, `"real"` / `"pairs"` / `"D"` for a
/// [`Modal`] form.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LtiError {
    /// A coefficient of `param` is NaN or infinite (or overflows the float type).
    NonFinite {
        /// The offending argument.
        param: &'static str,
    },
    /// A section of `sos` has a0 = 0 (cannot normalise).
    ZeroA0,
    /// `sos` has no sections.
    Empty,
    /// More sections than [`MAX_SECTIONS`], order above [`MAX_ORDER`] or more modes than
    /// [`MAX_MODES`].
    TooLarge {
        /// The offending argument.
        param: &'static str,
    },
    /// The length of `param` does not agree with the order.
    Shape {
        /// The offending argument.
        param: &'static str,
    },
    /// A pole of `param` lies outside the unit circle (beyond the tolerance [`POLE_TOLERANCE`]).
    Unstable {
        /// The offending argument.
        param: &'static str,
    },
}

impl LtiError {
    /// The parameter the error is about.
    pub const fn param(&self) -> &'static str {
        match self {
            LtiError::ZeroA0 | LtiError::Empty => "sos",
            LtiError::NonFinite { param }
            | LtiError::TooLarge { param }
            | LtiError::Shape { param }
            | LtiError::Unstable { param } => param,
        }
    }

    /// The message without the parameter name.
    pub const fn reason(&self) -> &'static str {
        match self {
            LtiError::NonFinite { .. } => "coefficients must be finite",
            LtiError::ZeroA0 => "a section has a0 = 0",
            LtiError::Empty => "the filter has no sections / order 0",
            LtiError::TooLarge { .. } => "too many sections or too high an order",
            LtiError::Shape { .. } => "array shapes do not match the order",
            LtiError::Unstable { .. } => "unstable: a pole lies outside the unit circle",
        }
    }
}

impl core::fmt::Display for LtiError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{}: {}", self.param(), self.reason())
    }
}

impl core::error::Error for LtiError {}

/// Poles with |p| ≤ 1 + `POLE_TOLERANCE` are accepted: poles *on* the unit circle are legitimate
/// (a PID integrator is a pole at z = 1, computed to within a few ulp).
pub const POLE_TOLERANCE: f64 = 1e-9;

/// An LTI block whose next output can be computed without advancing it.
///
/// `process(x)` ≡ `{ let y = self.peek(x); self.advance(x); y }`. A closed loop reads the plant's
/// output with `peek` before it knows the input (valid when [`feedthrough`](Self::feedthrough)
/// is 0), and conditional integration restores a saved state.
pub trait Lookahead: Process<f64> {
    /// The state, small and `Copy`, so anti-windup can save and restore it without allocating.
    type State: Copy;
    /// y[k] for input `x` from the current state, without changing it.
    fn peek(&self, x: f64) -> f64;
    /// Advance the state with input `x` (what `process` does apart from the output).
    fn advance(&mut self, x: f64);
    /// Direct feedthrough D = ∂y[k]/∂x[k].
    fn feedthrough(&self) -> f64;
    /// A copy of the state.
    fn save(&self) -> Self::State;
    /// Put back a state taken with [`save`](Self::save).
    fn restore(&mut self, s: &Self::State);
    /// Back to the zero state.
    fn reset(&mut self);
    /// Anti-windup by tracking: after [`advance`](Self::advance), move the state by L·`delta`,
    /// with `delta` = u applied − u wanted (the part the limit cut off) and L the stepper's
    /// tracking gain. Returns false, doing nothing, when the stepper has no tracking gain (the
    /// caller then falls back to conditional integration).
    fn track(&mut self, delta: f64) -> bool {
        let _ = delta;
        false
    }
}

/// Either kind of LTI stepper, for callers (the Python bindings) that pick at run time.
///
/// The variants differ in size (fixed storage, no heap by design); an `Lti` is built once and
/// stepped in place, so the size is never copied in a loop.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug)]
pub enum Lti {
    /// A biquad cascade.
    Sos(Sos),
    /// A dense state-space model.
    StateSpace(StateSpace),
    /// A modal (parallel) form.
    Modal(Modal),
}

/// The state of either kind.
#[derive(Clone, Copy, Debug)]
pub enum LtiState {
    /// See [`SosState`].
    Sos(SosState),
    /// See [`StateSpaceState`].
    StateSpace(StateSpaceState),
    /// See [`ModalState`].
    Modal(ModalState),
}

impl Process<f64> for Lti {
    #[inline]
    fn process(&mut self, x: f64) -> f64 {
        match self {
            Lti::Sos(f) => f.process(x),
            Lti::StateSpace(f) => f.process(x),
            Lti::Modal(f) => f.process(x),
        }
    }
    fn block(&mut self, x: &[f64], y: &mut [f64]) {
        match self {
            Lti::Sos(f) => f.block(x, y),
            Lti::StateSpace(f) => f.block(x, y),
            Lti::Modal(f) => f.block(x, y),
        }
    }
}

impl Lookahead for Lti {
    type State = LtiState;
    #[inline]
    fn peek(&self, x: f64) -> f64 {
        match self {
            Lti::Sos(f) => f.peek(x),
            Lti::StateSpace(f) => f.peek(x),
            Lti::Modal(f) => f.peek(x),
        }
    }
    #[inline]
    fn advance(&mut self, x: f64) {
        match self {
            Lti::Sos(f) => f.advance(x),
            Lti::StateSpace(f) => f.advance(x),
            Lti::Modal(f) => f.advance(x),
        }
    }
    fn feedthrough(&self) -> f64 {
        match self {
            Lti::Sos(f) => f.feedthrough(),
            Lti::StateSpace(f) => f.feedthrough(),
            Lti::Modal(f) => f.feedthrough(),
        }
    }
    #[inline]
    fn save(&self) -> LtiState {
        match self {
            Lti::Sos(f) => LtiState::Sos(f.save()),
            Lti::StateSpace(f) => LtiState::StateSpace(f.save()),
            Lti::Modal(f) => LtiState::Modal(f.save()),
        }
    }
    #[inline]
    fn restore(&mut self, s: &LtiState) {
        match (self, s) {
            (Lti::Sos(f), LtiState::Sos(s)) => f.restore(s),
            (Lti::StateSpace(f), LtiState::StateSpace(s)) => f.restore(s),
            (Lti::Modal(f), LtiState::Modal(s)) => f.restore(s),
            // A state of the other kind cannot come from this object's `save`.
            _ => {}
        }
    }
    fn reset(&mut self) {
        match self {
            Lti::Sos(f) => Lookahead::reset(f),
            Lti::StateSpace(f) => Lookahead::reset(f),
            Lti::Modal(f) => Lookahead::reset(f),
        }
    }
    #[inline]
    fn track(&mut self, delta: f64) -> bool {
        match self {
            Lti::StateSpace(f) => f.track(delta),
            Lti::Sos(_) | Lti::Modal(_) => false,
        }
    }
}
