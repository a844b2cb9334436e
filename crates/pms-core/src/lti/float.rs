//! The float type of an LTI stepper: `f64` (the default everywhere) or `f32` (firmware on an
//! FPU without double precision).
//!
//! Coefficients are always designed, validated and stored in f64 on the host; an `f32` stepper
//! rounds them once at construction and checks stability *after* rounding. What f32 cannot do:
//! the plant's creep poles at 20 kHz are 1 − 7e-7, and f32's spacing just below 1 is 6e-8, so a
//! creep section rounded to f32 has its pole and zero moved by up to 4 % of their distance to 1
//! (the paper's first pair, 1 − 7e-7 and 1 − 7.2e-7, round to the same f32 and cancel: its 2.9 %
//! of creep vanishes), and the rounding noise of its state, integrated by
//! the near-unity pole, grows by √(1/(1−p²)) ≈ 850. Keep such sections in an `f64` cascade (the
//! two precisions mix freely: `Sos<f64>` feeding `Sos<f32>`), or re-express them in
//! delta-operator form (state update δx = (p − 1)·x + …, with (p − 1) = −7e-7 stored exactly);
//! see docs/reliability.md.
use core::ops::{Add, Mul, Neg, Sub};

/// `f32` or `f64`: just what the steppers need (no_std, no libm).
pub trait Float:
    Copy
    + PartialEq
    + PartialOrd
    + Default
    + core::fmt::Debug
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Neg<Output = Self>
    + core::iter::Sum
    + Send
    + Sync
    + 'static
{
    /// 0.
    const ZERO: Self;
    /// Round an f64 coefficient to this type (round-to-nearest).
    fn from_f64(x: f64) -> Self;
    /// Widen to f64 (exact).
    fn to_f64(self) -> f64;
}

impl Float for f64 {
    const ZERO: Self = 0.0;
    #[inline(always)]
    fn from_f64(x: f64) -> Self {
        x
    }
    #[inline(always)]
    fn to_f64(self) -> f64 {
        self
    }
}

impl Float for f32 {
    const ZERO: Self = 0.0;
    #[inline(always)]
    fn from_f64(x: f64) -> Self {
        x as f32
    }
    #[inline(always)]
    fn to_f64(self) -> f64 {
        self as f64
    }
}
