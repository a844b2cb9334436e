//! Turning fuzzer bytes into inputs: a cursor that yields "raw" f64 (any bit pattern: NaN, ±inf,
//! subnormals, huge) or "tame" ones (small multiples of a step), so both the validation and the
//! stepping code are reached.
#![allow(dead_code)]
use pms_core::preisach::{Interpolation, Preisach};

pub struct Bytes<'a>(pub &'a [u8]);

impl<'a> Bytes<'a> {
    pub fn u8(&mut self) -> Option<u8> {
        let (&b, rest) = self.0.split_first()?;
        self.0 = rest;
        Some(b)
    }
    pub fn raw_f64(&mut self) -> Option<f64> {
        if self.0.len() < 8 {
            return None;
        }
        let (h, rest) = self.0.split_at(8);
        self.0 = rest;
        Some(f64::from_le_bytes(h.try_into().unwrap()))
    }
    /// A tame value in [lo, hi] from one byte.
    pub fn tame(&mut self, lo: f64, hi: f64) -> Option<f64> {
        Some(lo + (hi - lo) * self.u8()? as f64 / 255.0)
    }
    /// Mostly tame values in [lo, hi]; a 0xFF tag byte yields a raw f64 (NaN, inf, huge…).
    pub fn signal(&mut self, lo: f64, hi: f64) -> Option<f64> {
        let b = self.u8()?;
        if b == 0xFF {
            self.raw_f64()
        } else {
            Some(lo + (hi - lo) * b as f64 / 254.0)
        }
    }
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }
}

/// A Preisach operator from the bytes: n in 1..=12, weights tame (≥ 0) with some zeros, bounds
/// possibly extreme; `None` when the bytes run out or the constructor rejects them.
pub fn preisach(b: &mut Bytes) -> Option<Preisach> {
    let n = 1 + (b.u8()? % 12) as usize;
    let interp = if b.u8()? & 1 == 0 {
        Interpolation::Linear
    } else {
        Interpolation::Step
    };
    let (u_min, u_max) = match b.u8()? % 4 {
        0 => (-20.0, 120.0),
        1 => (0.0, 1e-300),   // a vanishing grid step
        2 => (-1e300, 1e300), // a step near overflow
        _ => (b.raw_f64()?, b.raw_f64()?),
    };
    let offset = if b.u8()? & 1 == 0 {
        0.0
    } else {
        b.tame(-100.0, 100.0)?
    };
    let mut w = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..=i {
            w[i * n + j] = match b.u8()? {
                0..=63 => 0.0,
                v => (v - 63) as f64 / 16.0,
            };
        }
    }
    Preisach::new(&w, n, u_min, u_max, offset, interp).ok()
}
