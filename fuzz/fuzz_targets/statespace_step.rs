//! State-space steppers from arbitrary matrices: construction never panics (shape / finiteness
//! errors), stepping never panics, `peek` + `advance` equals `process`, and a contractive A
//! (every row's absolute sum ≤ 0.99, so ‖A‖∞ < 1) with bounded input keeps the state bounded.
#![no_main]
mod common;
use common::Bytes;
use libfuzzer_sys::fuzz_target;
use pms_core::lti::{Lookahead, StateSpace};
use pms_core::Process;

fuzz_target!(|data: &[u8]| {
    let mut b = Bytes(data);
    let Some(k) = b.u8() else { return };
    let n = (k % 34) as usize; // includes 0 and > MAX_ORDER
    let raw = k & 0x80 != 0;
    let next = |b: &mut Bytes| if raw { b.raw_f64() } else { b.tame(-1.0, 1.0) };
    let mut a = vec![0.0; n * n];
    let (mut bb, mut c) = (vec![0.0; n], vec![0.0; n]);
    for v in a.iter_mut().chain(bb.iter_mut()).chain(c.iter_mut()) {
        let Some(x) = next(&mut b) else { return };
        *v = x;
    }
    let Some(d) = next(&mut b) else { return };
    // a deliberately wrong shape now and then
    let a_len = if b.u8() == Some(0) {
        a.len().saturating_sub(1)
    } else {
        a.len()
    };
    let Ok(mut s) = StateSpace::new(&a[..a_len], &bb, &c, d) else {
        return;
    };
    let contractive =
        (0..n).all(|i| a[i * n..(i + 1) * n].iter().map(|v| v.abs()).sum::<f64>() <= 0.99);
    let mut t = s;
    while !b.is_empty() {
        let Some(x) = b.signal(-1e3, 1e3) else { break };
        let p = t.peek(x);
        t.advance(x);
        let y = s.process(x);
        assert!(y.to_bits() == p.to_bits() || (y.is_nan() && p.is_nan()));
        if contractive && x.is_finite() && x.abs() <= 1e3 {
            // ‖x⁺‖∞ ≤ 0.99 ‖x‖∞ + ‖B‖∞ · 1e3: bounded by 1e5 · ‖B‖∞ for ever
            let bmax = bb.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let xmax = s.state.x(n).iter().fold(0.0f64, |m, v| m.max(v.abs()));
            assert!(xmax <= 1e5 * bmax * (1.0 + 1e-9), "state grew to {xmax}");
        }
        if !(x.is_finite() && x.abs() <= 1e3) {
            // a huge or non-finite input voids the bound: start again from rest
            s.reset();
            t.reset();
        }
    }
});
