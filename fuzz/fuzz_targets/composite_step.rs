//! The composite controller + plant under arbitrary references and measurements (NaN, ±inf,
//! huge): u is never NaN and never outside [u_min, u_max], the fault flag is set once a non-finite
//! r or y arrived (it may also be set by an overflow inside a block with huge finite input), and
//! the plant's output stays finite.
#![no_main]
mod common;
use common::{preisach, Bytes};
use libfuzzer_sys::fuzz_target;
use pms_core::composite::{Composite, CompositeConfig};
use pms_core::lti::{Lti, Sos, StateSpace};
use pms_core::plant::Plant;
use pms_core::preisach::PreisachInverse;

fuzz_target!(|data: &[u8]| {
    let mut b = Bytes(data);
    let Some(h) = preisach(&mut b) else { return };
    let Some(flags) = b.u8() else { return };
    let (u_min, u_max) = (h.table().u_min(), h.table().u_max());
    if !(u_max - u_min).is_finite() {
        return;
    }
    let Some(kp) = b.tame(-1.0, 1.0) else { return };
    let Some(ki) = b.tame(0.0, 0.1) else { return };
    let f = Lti::Sos(Sos::new(&[[0.04, 0.08, 0.04, 1.0, -1.4, 0.56]]).unwrap());
    let k = Lti::StateSpace(StateSpace::new(&[1.0], &[ki], &[1.0], kp).unwrap());
    let mut cfg = CompositeConfig::new(u_min, u_max);
    cfg.inner = flags & 1 != 0;
    cfg.anti_windup = flags & 2 != 0;
    cfg.hysteresis_range = (u_min, u_max);
    let inv = PreisachInverse::new(h.clone());
    let mut c = Composite::new(Some(f), None::<Lti>, Some(inv), Some(k), cfg).unwrap();
    let lin = Lti::StateSpace(StateSpace::new(&[0.9], &[0.1], &[1.0], 0.0).unwrap());
    let mut p = Plant::new(h, lin, u_min, u_max).unwrap();
    let mut fault = false;
    let span = u_max - u_min;
    while !b.is_empty() {
        let Some(r) = b.signal(-span, 2.0 * span) else {
            break;
        };
        let Some(noise) = b.signal(-1.0, 1.0) else {
            break;
        };
        let y = p.output_peek();
        assert!(y.is_finite(), "plant output {y}");
        let ym = y + noise;
        fault |= !(r.is_finite() && ym.is_finite());
        let u = c.step(r, ym);
        assert!(
            u >= u_min && u <= u_max,
            "u = {u} outside [{u_min}, {u_max}]"
        );
        if fault {
            assert!(c.fault());
        }
        p.advance(u);
    }
});
