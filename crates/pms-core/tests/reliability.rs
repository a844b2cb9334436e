//! Regressions found by fuzzing (fuzz/), kept as plain tests.
use pms_core::preisach::{Interpolation, Preisach, PreisachError, PreisachInverse};
use pms_core::Process;

fn ones(n: usize) -> Vec<f64> {
    (0..n * n)
        .map(|k| if k % n <= k / n { 1.0 } else { 0.0 })
        .collect()
}

/// fuzz/preisach_inverse: an input range so narrow that the grid step is subnormal made
/// 1/h overflow, so every input mapped to "saturated" and Γ⁻¹ could not meet any target.
#[test]
fn grid_step_must_be_a_normal_float() {
    for (lo, hi) in [
        (9.71478e-318, 8.9202536779e-313),
        (0.0, 1e-310),
        (-1e-320, 1e-320),
    ] {
        for interp in [Interpolation::Linear, Interpolation::Step] {
            assert_eq!(
                Preisach::new(&ones(3), 3, lo, hi, 0.0, interp).err(),
                Some(PreisachError::Bounds),
                "[{lo:e}, {hi:e}]"
            );
        }
    }
    // the span overflows f64
    assert_eq!(
        Preisach::new(&ones(3), 3, -1.7e308, 1.7e308, 0.0, Interpolation::Linear).err(),
        Some(PreisachError::Bounds)
    );
    // narrow but normal ranges keep working, forward and inverse
    let h = Preisach::new(&ones(3), 3, 0.0, 1e-300, 0.0, Interpolation::Linear).unwrap();
    let (mut fwd, mut inv) = (h.clone(), PreisachInverse::new(h));
    for y in [2.0, 5.5, 1.0, 3.0] {
        let u = inv.process(y);
        assert!((fwd.process(u) - y).abs() < 1e-9, "y = {y}");
    }
    assert_eq!(fwd.process(0.0), 0.0);
}

/// fuzz/preisach_inverse: with |u_max| ≪ |u_min| the inverse's `u_min + x·h` rounded past u_max
/// (it returned 0 V for the range [−2.7e148, −3.8e31]; zero weights, so every target but the
/// offset is unreachable and the search ends inside the grid).
#[test]
fn inverse_output_stays_in_range_far_from_the_origin() {
    let (lo, hi) = (-2.6815009219206767e148, -3.781907272367394e31);
    for w in [vec![0.0; 9], ones(3)] {
        let h = Preisach::new(&w, 3, lo, hi, 84.31372549019608, Interpolation::Linear).unwrap();
        let mut inv = PreisachInverse::new(h);
        for y in [
            83.31372549019608,
            83.31372549019608,
            84.99089084452679,
            84.31372549019608,
            83.38459163192836,
            85.29010344295199,
            -131071.99999999999,
            85.06175698625907,
        ] {
            let u = inv.process(y);
            assert!((lo..=hi).contains(&u), "u = {u:e} for y = {y}");
        }
    }
}
