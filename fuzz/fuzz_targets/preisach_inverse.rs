//! Γ⁻¹ under arbitrary targets: no panic, u finite and within [u_min, u_max], the inverse's
//! memory equal to a forward operator fed the returned inputs, and in linear mode the target
//! met (to 1e-9 of the span, plus the input's own floating-point resolution) unless u had to
//! clamp to a limit.
#![no_main]
mod common;
use common::{preisach, Bytes};
use libfuzzer_sys::fuzz_target;
use pms_core::preisach::{Interpolation, PreisachInverse};
use pms_core::Process;

fuzz_target!(|data: &[u8]| {
    let mut b = Bytes(data);
    let Some(h) = preisach(&mut b) else { return };
    let t = h.table();
    let (lo, hi) = (t.offset(), t.offset() + t.total());
    let (u_min, u_max) = (t.u_min(), t.u_max());
    let linear = t.interpolation() == Interpolation::Linear;
    let n = t.n();
    let span = hi - lo;
    let mut fwd = h.clone();
    let mut inv = PreisachInverse::new(h);
    let pad = if span > 0.0 { 0.2 * span } else { 1.0 };
    while !b.is_empty() {
        let Some(y) = b.signal(lo - pad, hi + pad) else {
            break;
        };
        let u = inv.process(y);
        assert!(u.is_finite(), "u = {u} for y = {y}");
        assert!(
            u >= u_min && u <= u_max,
            "u = {u} outside [{u_min}, {u_max}]"
        );
        let got = fwd.process(u);
        assert_eq!(
            got.to_bits(),
            inv.achieved().to_bits(),
            "inverse memory diverged"
        );
        if linear && y.is_finite() && u > u_min && u < u_max && span.is_finite() {
            // 1e-9 of the span, plus what the input's own resolution allows: u is a double, so
            // the grid coordinate is known to ε·max|u|/h cells, and one cell moves the output by
            // at most the span (this only matters for ranges far from the origin, e.g. 1e90 V).
            let h = (u_max - u_min) / n as f64;
            let cells = 4.0 * f64::EPSILON * u_min.abs().max(u_max.abs()) / h;
            let tol = 1e-9 * span.max(1e-300) + 1e-12 * lo.abs().max(hi.abs()) + cells * span;
            assert!((got - y).abs() <= tol, "Γ(Γ⁻¹({y})) = {got}, u = {u}");
        }
    }
});
