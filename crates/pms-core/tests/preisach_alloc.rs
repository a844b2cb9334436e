//! `process` of Γ and Γ⁻¹ never allocates (counted by a global allocator, on the test's own
//! thread only: the harness may allocate on its main thread meanwhile).
use pms_core::preisach::{Interpolation, Preisach, PreisachInverse};
use pms_core::Process;
mod alloc_counter;

#[global_allocator]
static GLOBAL: alloc_counter::Counting = alloc_counter::Counting;

#[test]
fn process_does_not_allocate() {
    let n = 20;
    let mut w = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..=i {
            w[i * n + j] = 1.0 + ((i * 7 + j * 3) % 5) as f64;
        }
    }
    for interp in [Interpolation::Linear, Interpolation::Step] {
        let mut h = Preisach::new(&w, n, -1.0, 2.0, 0.5, interp).unwrap();
        let mut hi = PreisachInverse::new(h.clone());
        // A small-capacity operator exercises the merge path too.
        let table = h.table().clone();
        let mut small = Preisach::with_table(table, 6).unwrap();
        let total = h.table().total();
        let mut acc = 0.0;
        let before = alloc_counter::allocations();
        alloc_counter::start();
        for k in 0..20_000 {
            // Decaying oscillation (many nested reversals), saturation, and a NaN.
            let t = k as f64;
            let u = 0.5 + 1.8 * (t * 0.37).sin() * (-(t % 500.0) / 200.0).exp();
            let u = if k % 777 == 0 { f64::NAN } else { u };
            acc += h.process(u) + small.process(u);
            acc += hi.process(total * (0.5 + 0.6 * (t * 0.21).sin()));
        }
        alloc_counter::stop();
        let after = alloc_counter::allocations();
        assert_eq!(after, before, "process allocated {} times", after - before);
        assert!(acc.is_finite());
        assert!(h.fault());
    }
}
