//! Biquad cascades from arbitrary rows: construction never panics (bad rows are errors); an
//! accepted cascade steps without panicking, `peek` equals `process`, and a clearly stable one
//! (pole radius ≤ 0.999, coefficients ≤ 1e6) fed bounded finite input gives finite output.
#![no_main]
mod common;
use common::Bytes;
use libfuzzer_sys::fuzz_target;
use pms_core::lti::{Lookahead, Sos};
use pms_core::Process;

fuzz_target!(|data: &[u8]| {
    let mut b = Bytes(data);
    let Some(k) = b.u8() else { return };
    let n = (k % 18) as usize; // includes 0 and > MAX_SECTIONS
    let raw = k & 0x80 != 0;
    let mut rows = Vec::with_capacity(n);
    for _ in 0..n {
        let mut r = [0.0; 6];
        for v in &mut r {
            *v = if raw {
                let Some(x) = b.raw_f64() else { return };
                x
            } else {
                let Some(x) = b.tame(-2.0, 2.0) else { return };
                x
            };
        }
        if !raw {
            r[3] = 1.0;
        }
        rows.push(r);
    }
    let Ok(mut f) = Sos::new(&rows) else { return };
    // clearly stable, with gains small enough that 1e3 · gain cannot overflow
    let modest = rows.iter().flatten().all(|v| v.abs() <= 1e6);
    let stable = modest && f.coeffs.pole_radius() <= 0.999;
    let mut g = f;
    while !b.is_empty() {
        let Some(x) = b.signal(-1e3, 1e3) else { break };
        let p = g.peek(x);
        g.advance(x);
        let y = f.process(x);
        assert!(y.to_bits() == p.to_bits() || (y.is_nan() && p.is_nan()));
        if stable
            && x.is_finite()
            && x.abs() <= 1e3
            && f.state
                .registers(f.coeffs.n_sections())
                .iter()
                .flatten()
                .all(|s| s.is_finite())
        {
            assert!(y.is_finite(), "stable cascade gave {y}");
        }
        if !(x.is_finite() && x.abs() <= 1e3) {
            // a non-finite sample poisons a linear filter (the loop layer guards against it);
            // a huge one voids the bound below: start again from rest
            f.reset();
            g.reset();
        }
    }
});
