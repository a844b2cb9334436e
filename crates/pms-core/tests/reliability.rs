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
