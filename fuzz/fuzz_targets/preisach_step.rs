//! Γ under arbitrary inputs (NaN, ±inf, huge, tiny, repeated, alternating): no panic, output
//! finite and within [offset, offset + Σw], the fault flag set exactly when a non-finite input
//! was seen, a clone fed the same inputs bit-identical, and after saturating high then low the
//! output is exactly back at the offset (the memory is wiped).
#![no_main]
mod common;
use common::{preisach, Bytes};
use libfuzzer_sys::fuzz_target;
use pms_core::Process;

fuzz_target!(|data: &[u8]| {
    let mut b = Bytes(data);
    let Some(mut h) = preisach(&mut b) else {
        return;
    };
    let t = h.table();
    let (lo, hi) = (t.offset(), t.offset() + t.total());
    let (u_min, u_max) = (t.u_min(), t.u_max());
    let span = hi - lo;
    let tol = 1e-9 * span.abs().max(1e-300) + 1e-12 * lo.abs().max(hi.abs());
    let mut twin = h.clone();
    let mut bad = false;
    let range = u_max - u_min;
    // Tame inputs over 1.2× the input range (so saturation is hit too).
    let (s_lo, s_hi) = if range.is_finite() {
        (u_min - 0.1 * range, u_max + 0.1 * range)
    } else {
        (u_min, u_max)
    };
    while !b.is_empty() {
        let Some(u) = b.signal(s_lo, s_hi) else { break };
        bad |= !u.is_finite();
        let y = h.process(u);
        assert!(y.is_finite(), "non-finite output {y} for u = {u}");
        assert!(
            y >= lo - tol && y <= hi + tol,
            "y = {y} outside [{lo}, {hi}] for u = {u}"
        );
        assert_eq!(y.to_bits(), twin.process(u).to_bits(), "clone diverged");
        assert_eq!(h.fault(), bad);
    }
    h.process(f64::MAX);
    assert_eq!(h.process(f64::MIN), lo);
});
