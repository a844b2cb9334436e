//! The plant simulator against the blocks stepped by hand.
mod common;
use common::Play;
use pms_core::lti::StateSpace;
use pms_core::plant::{Plant, PlantError};
use pms_core::Process;

fn linear(d: f64) -> StateSpace {
    // a lightly damped second-order section with unit DC gain
    let (a, b) = ([1.6, -0.81, 1.0, 0.0], [1.0, 0.0]);
    let c = [0.21 / 2.0, 0.21 / 2.0];
    StateSpace::new(&a, &b, &c, d).unwrap()
}

fn inputs() -> Vec<f64> {
    (0..500)
        .map(|k| 150.0 * libm::sin(0.02 * k as f64) + 20.0)
        .collect()
}

#[test]
fn process_is_clamp_then_hysteresis_then_linear() {
    let (mut h, mut l) = (Play::new(5.0, 0.6), linear(0.1));
    let mut p = Plant::new(h.clone(), l, -20.0, 120.0).unwrap();
    for u in inputs() {
        let want = l.process(h.process(u.clamp(-20.0, 120.0)));
        assert_eq!(p.process(u), want);
    }
}

#[test]
fn closed_loop_form_equals_open_loop_when_strictly_proper() {
    let mut a = Plant::new(Play::new(5.0, 0.6), linear(0.0), -20.0, 120.0).unwrap();
    let mut b = a.clone();
    assert!(a.strictly_proper());
    for u in inputs() {
        let y = b.output_peek();
        b.advance(u);
        assert_eq!(a.process(u), y);
    }
    assert!(!Plant::new(Play::new(1.0, 1.0), linear(0.5), 0.0, 1.0)
        .unwrap()
        .strictly_proper());
}

#[test]
fn limits_and_non_finite_input() {
    assert_eq!(
        Plant::new(Play::new(1.0, 1.0), linear(0.0), 1.0, 1.0).err(),
        Some(PlantError::Limits)
    );
    assert_eq!(
        Plant::new(Play::new(1.0, 1.0), linear(0.0), f64::NAN, 1.0).err(),
        Some(PlantError::Limits)
    );
    let mut p = Plant::new(Play::new(0.0, 1.0), linear(0.0), -20.0, 120.0).unwrap();
    let mut q = p.clone();
    // beyond the amplifier range is the same as at it; NaN holds the last applied value
    for u in [500.0, f64::NAN, -1e9, f64::INFINITY, 30.0] {
        p.advance(u);
    }
    for u in [120.0, 120.0, -20.0, -20.0, 30.0] {
        q.advance(u);
    }
    assert_eq!(p.output_peek(), q.output_peek());
    p.reset();
    assert_eq!(p.output_peek(), 0.0);
    assert_eq!(p.hysteresis.z, 0.0);
}
