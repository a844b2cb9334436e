//! The bench simulator: u (V) → amplifier clamp [u_min, u_max] → Γ (hysteresis) → G (linear) → y (µm).
//!
//! Γ is any rate-independent `Process` (the Preisach operator in practice), G a [`Lookahead`]
//! LTI block sampled with a ZOH (exact at the samples: a held u gives a held Γ output). Two ways
//! to step it: [`process`](Plant::process) for open-loop simulation (y[k] from u[k] as in
//! `scipy.signal.dlsim`), and [`output_peek`](Plant::output_peek) + [`advance`](Plant::advance)
//! for a closed loop, where y[k] must be read *before* the controller chooses u[k]; that needs
//! G strictly proper (D = 0), which [`Plant::strictly_proper`] reports.
use crate::lti::{Lookahead, Lti, Modal, Sos, StateSpace};
use crate::preisach::{Extremum, PreisachInverseOp, PreisachOp};
use crate::Process;

/// Back to the initial state. A separate trait because `Process` has no notion of state; the
/// composite controller uses it too.
pub trait Reset {
    /// Forget all memory.
    fn reset(&mut self);
}

impl Reset for Sos {
    fn reset(&mut self) {
        Sos::reset(self)
    }
}
impl Reset for StateSpace {
    fn reset(&mut self) {
        StateSpace::reset(self)
    }
}
impl Reset for Modal {
    fn reset(&mut self) {
        Modal::reset(self)
    }
}
impl Reset for Lti {
    fn reset(&mut self) {
        Lookahead::reset(self)
    }
}
impl<T: AsRef<[f64]>, S: AsRef<[Extremum]> + AsMut<[Extremum]>> Reset for PreisachOp<T, S> {
    fn reset(&mut self) {
        PreisachOp::reset(self)
    }
}
impl<T: AsRef<[f64]>, S: AsRef<[Extremum]> + AsMut<[Extremum]>> Reset for PreisachInverseOp<T, S> {
    fn reset(&mut self) {
        PreisachInverseOp::reset(self)
    }
}

/// Why a plant or loop could not be built.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlantError {
    /// u_min, u_max not finite or u_min ≥ u_max.
    Limits,
    /// The linear part has direct feedthrough, so y[k] cannot be read before u[k] is chosen.
    NotStrictlyProper,
}

impl PlantError {
    /// The parameter the error is about.
    pub const fn param(&self) -> &'static str {
        match self {
            PlantError::Limits => "u_min, u_max",
            PlantError::NotStrictlyProper => "linear",
        }
    }
}

impl core::fmt::Display for PlantError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            PlantError::Limits => "u_min and u_max must be finite with u_min < u_max",
            PlantError::NotStrictlyProper => {
                "linear: the linear part must have D = 0 for a closed loop (y[k] is read \
                 before u[k])"
            }
        })
    }
}

impl core::error::Error for PlantError {}

/// Γ followed by G, behind an amplifier that clamps to [u_min, u_max].
#[derive(Clone, Debug)]
pub struct Plant<H, L> {
    /// The hysteresis Γ (V → µm).
    pub hysteresis: H,
    /// The linear dynamics G (µm → µm).
    pub linear: L,
    u_min: f64,
    u_max: f64,
    /// The last clamped input: held when a non-finite u arrives (the amplifier keeps its output).
    u_last: f64,
}

impl<H: Process<f64>, L: Lookahead> Plant<H, L> {
    /// A plant at rest with the amplifier range [u_min, u_max].
    pub fn new(hysteresis: H, linear: L, u_min: f64, u_max: f64) -> Result<Self, PlantError> {
        if !(u_min.is_finite() && u_max.is_finite() && u_min < u_max) {
            return Err(PlantError::Limits);
        }
        let u_last = 0.0_f64.clamp(u_min, u_max);
        Ok(Plant {
            hysteresis,
            linear,
            u_min,
            u_max,
            u_last,
        })
    }

    /// The amplifier range.
    pub fn limits(&self) -> (f64, f64) {
        (self.u_min, self.u_max)
    }

    /// Whether the closed-loop form (`output_peek` / `advance`) is valid: G has D = 0.
    pub fn strictly_proper(&self) -> bool {
        self.linear.feedthrough() == 0.0
    }

    /// What the amplifier applies: u clamped, or the last value for a non-finite u.
    #[inline]
    fn amplifier(&mut self, u: f64) -> f64 {
        if u.is_finite() {
            self.u_last = u.clamp(self.u_min, self.u_max);
        }
        self.u_last
    }

    /// y[k] = C x[k]: the output before u[k] is known (valid when [`strictly_proper`](Self::strictly_proper)).
    #[inline]
    pub fn output_peek(&self) -> f64 {
        self.linear.peek(0.0)
    }

    /// Apply u[k] and advance to k + 1.
    #[inline(always)]
    pub fn advance(&mut self, u: f64) {
        let v = self.amplifier(u);
        let w = self.hysteresis.process(v);
        self.linear.advance(w);
    }
}

impl<H: Process<f64> + Reset, L: Lookahead> Plant<H, L> {
    /// Back to rest: Γ's memory wiped, G at x = 0.
    pub fn reset(&mut self) {
        self.hysteresis.reset();
        Lookahead::reset(&mut self.linear);
        self.u_last = 0.0_f64.clamp(self.u_min, self.u_max);
    }
}

impl<H: Process<f64>, L: Lookahead> Process<f64> for Plant<H, L> {
    /// Open loop: y[k] = G(Γ(clamp u))[k] (dlsim convention, so with D ≠ 0 u[k] reaches y[k]).
    #[inline]
    fn process(&mut self, u: f64) -> f64 {
        let v = self.amplifier(u);
        let w = self.hysteresis.process(v);
        self.linear.process(w)
    }
}
