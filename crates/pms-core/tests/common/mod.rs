//! Stand-in blocks shared by the plant and composite tests.
#![allow(dead_code)]
use pms_core::plant::Reset;
use pms_core::Process;

/// A play (backlash) operator of half-width `w` times a gain: the simplest rate-independent
/// hysteresis, standing in for the Preisach operator.
#[derive(Clone, Debug)]
pub struct Play {
    pub w: f64,
    pub gain: f64,
    pub z: f64,
}

impl Play {
    pub fn new(w: f64, gain: f64) -> Self {
        Play { w, gain, z: 0.0 }
    }
}

impl Process<f64> for Play {
    fn process(&mut self, u: f64) -> f64 {
        self.z = self.z.clamp(u - self.w, u + self.w);
        self.gain * self.z
    }
}

impl Reset for Play {
    fn reset(&mut self) {
        self.z = 0.0;
    }
}

/// A static gain (a stand-in for Γ̂⁻¹ when Γ is a gain).
#[derive(Clone, Debug)]
pub struct Gain(pub f64);

impl Process<f64> for Gain {
    fn process(&mut self, x: f64) -> f64 {
        self.0 * x
    }
}

impl Reset for Gain {
    fn reset(&mut self) {}
}
