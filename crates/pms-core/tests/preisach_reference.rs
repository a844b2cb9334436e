//! Γ and Γ⁻¹ against independent references on small grids:
//! * step mode against a naive relay grid (every relay stepped every sample), exactly;
//! * linear mode against an exact brute-force integration: a relay with thresholds (α, β)
//!   is simulated through the whole history, and the plane is cut at every cell edge and every
//!   past input, so membership of S⁺ is constant on each piece and the integral is exact.
use pms_core::preisach::{Interpolation, Preisach, PreisachInverse};
use pms_core::Process;
use proptest::prelude::*;

const U_MIN: f64 = -2.0;
const U_MAX: f64 = 3.0;

fn relay_on(hist: &[f64], a: f64, b: f64) -> bool {
    let mut on = false;
    for &u in hist {
        if u >= a {
            on = true;
        } else if u <= b {
            on = false;
        }
    }
    on
}

fn naive_step(w: &[f64], n: usize, hist: &[f64]) -> f64 {
    let h = (U_MAX - U_MIN) / n as f64;
    let mut y = 0.0;
    for i in 0..n {
        for j in 0..=i {
            let a = U_MIN + (i + 1) as f64 * h;
            let b = U_MIN + j as f64 * h;
            if relay_on(hist, a, b) {
                y += w[i * n + j];
            }
        }
    }
    y
}

/// Exact integral of the cell-uniform density over S⁺ after `hist` (inputs in volts).
fn brute_linear(w: &[f64], n: usize, hist: &[f64]) -> f64 {
    let h = (U_MAX - U_MIN) / n as f64;
    let mut cuts: Vec<f64> = (0..=n).map(|k| k as f64).collect();
    for &u in hist {
        let x = (u - U_MIN) / h;
        if x > 0.0 && x < n as f64 {
            cuts.push(x);
        }
    }
    cuts.sort_by(|a, b| a.partial_cmp(b).unwrap());
    cuts.dedup();
    let g: Vec<f64> = hist.iter().map(|u| (u - U_MIN) / h).collect();
    let mut y = 0.0;
    for ia in 0..cuts.len() - 1 {
        for ib in 0..=ia {
            let (a0, a1, b0, b1) = (cuts[ia], cuts[ia + 1], cuts[ib], cuts[ib + 1]);
            let (i, j) = (a0.floor() as usize, b0.floor() as usize);
            let (area, pa, pb) = if ia == ib {
                (
                    (a1 - a0) * (a1 - a0) / 2.0,
                    a0 + 0.75 * (a1 - a0),
                    a0 + 0.25 * (a1 - a0),
                )
            } else {
                ((a1 - a0) * (b1 - b0), 0.5 * (a0 + a1), 0.5 * (b0 + b1))
            };
            let density = if i == j {
                2.0 * w[i * n + j]
            } else {
                w[i * n + j]
            };
            if density > 0.0 && relay_on(&g, pa, pb) {
                y += density * area;
            }
        }
    }
    y
}

fn weights(n: usize, raw: &[f64]) -> Vec<f64> {
    let mut w = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..=i {
            let r = raw[(i * n + j) % raw.len()];
            // Some exact zeros: flat branches must be handled too.
            w[i * n + j] = if r < 0.2 { 0.0 } else { r };
        }
    }
    w
}

/// Inputs mostly on a finer grid (ties between samples and edges) and some anywhere,
/// including beyond the bounds (saturation).
fn inputs() -> impl Strategy<Value = Vec<f64>> {
    prop::collection::vec(
        prop_oneof![
            (-2i32..=22).prop_map(|k| U_MIN + k as f64 * 0.25),
            (U_MIN - 0.5..U_MAX + 0.5),
        ],
        1..14,
    )
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn step_matches_relay_grid(n in 1usize..6, raw in prop::collection::vec(0.0f64..2.0, 36),
                               u in inputs()) {
        let w = weights(n, &raw);
        let mut op = Preisach::new(&w, n, U_MIN, U_MAX, 0.7, Interpolation::Step).unwrap();
        for k in 0..u.len() {
            let y = op.process(u[k]);
            let r = 0.7 + naive_step(&w, n, &u[..=k]);
            prop_assert!((y - r).abs() <= 1e-12, "k={} y={} ref={}", k, y, r);
        }
    }

    #[test]
    fn linear_matches_exact_integral(n in 1usize..6, raw in prop::collection::vec(0.0f64..2.0, 36),
                                     u in inputs()) {
        let w = weights(n, &raw);
        let mut op = Preisach::new(&w, n, U_MIN, U_MAX, -0.3, Interpolation::Linear).unwrap();
        for k in 0..u.len() {
            let y = op.process(u[k]);
            let r = -0.3 + brute_linear(&w, n, &u[..=k]);
            prop_assert!((y - r).abs() <= 1e-11, "k={} y={} ref={}", k, y, r);
        }
    }

    #[test]
    fn basis_row_matches_output(n in 1usize..6, raw in prop::collection::vec(0.0f64..2.0, 36),
                                u in inputs(), linear in any::<bool>()) {
        let w = weights(n, &raw);
        let interp = if linear { Interpolation::Linear } else { Interpolation::Step };
        let mut op = Preisach::new(&w, n, U_MIN, U_MAX, 0.0, interp).unwrap();
        let mut row = vec![0.0; n * (n + 1) / 2];
        for &x in &u {
            let y = op.process(x);
            op.basis_row(&mut row);
            let mut s = 0.0;
            let mut c = 0;
            for i in 0..n {
                for j in 0..=i {
                    prop_assert!((-1e-12..=1.0 + 1e-12).contains(&row[c]));
                    s += row[c] * w[i * n + j];
                    c += 1;
                }
            }
            prop_assert!((y - s).abs() <= 1e-11, "y={} basis={}", y, s);
        }
    }

    #[test]
    fn inverse_round_trip_linear(n in 1usize..7, raw in prop::collection::vec(0.0f64..2.0, 49),
                                 u in inputs(), t in prop::collection::vec(-0.2f64..1.2, 1..12)) {
        let w = weights(n, &raw);
        let mut op = Preisach::new(&w, n, U_MIN, U_MAX, 1.0, Interpolation::Linear).unwrap();
        for &x in &u { op.process(x); }
        let total = op.table().total();
        let mut inv = PreisachInverse::new(op.clone());
        for &f in &t {
            let target = 1.0 + f * total;
            let ui = inv.process(target);
            prop_assert!((U_MIN..=U_MAX).contains(&ui));
            let y = op.process(ui);
            let want = target.clamp(1.0, 1.0 + total);
            prop_assert!((y - want).abs() <= 1e-9 * total.max(1e-300) + 1e-15,
                         "target={} got={} u={}", target, y, ui);
            if total > 0.0 && f > 1.0 { prop_assert_eq!(ui, U_MAX); }
            if total > 0.0 && f < 0.0 { prop_assert_eq!(ui, U_MIN); }
        }
    }

    #[test]
    fn inverse_step_smallest_edge(n in 1usize..7, raw in prop::collection::vec(0.0f64..2.0, 49),
                                  u in inputs(), t in prop::collection::vec(-0.2f64..1.2, 1..12)) {
        let w = weights(n, &raw);
        let h = (U_MAX - U_MIN) / n as f64;
        let mut op = Preisach::new(&w, n, U_MIN, U_MAX, 0.0, Interpolation::Step).unwrap();
        for &x in &u { op.process(x); }
        let total = op.table().total();
        let mut inv = PreisachInverse::new(op.clone());
        for &f in &t {
            let target = f * total;
            let before = op.clone();
            let y0 = before.output();
            let ui = inv.process(target);
            let y = op.process(ui);
            if target == y0 { continue; }
            let k = ((ui - U_MIN) / h).round();
            prop_assert!((ui - (U_MIN + k * h)).abs() < 1e-12, "not an edge: {}", ui);
            if target > y0 {
                prop_assert!(y >= target.min(total) - 1e-12);
                // The previous edge (if still a rise) does not reach the target.
                let prev = U_MIN + (k - 1.0) * h;
                if k >= 1.0 && prev > U_MIN + before.grid_input() * h + 1e-12 {
                    let mut b = before.clone();
                    prop_assert!(b.process(prev) < target);
                }
            } else {
                prop_assert!(y <= target.max(0.0) + 1e-12);
                let next = U_MIN + (k + 1.0) * h;
                if next < U_MIN + before.grid_input() * h - 1e-12 {
                    let mut b = before.clone();
                    prop_assert!(b.process(next) > target);
                }
            }
        }
    }

    #[test]
    fn small_capacity_stays_bounded_and_exact_in_step(raw in prop::collection::vec(0.0f64..2.0, 16),
                                                      u in prop::collection::vec(U_MIN..U_MAX, 1..60)) {
        // Step mode with the default capacity never merges: equal to the relay grid.
        let n = 4;
        let w = weights(n, &raw);
        let mut op = Preisach::new(&w, n, U_MIN, U_MAX, 0.0, Interpolation::Step).unwrap();
        for k in 0..u.len() {
            let y = op.process(u[k]);
            prop_assert!(op.staircase().len() <= op.staircase().capacity());
            prop_assert!((y - naive_step(&w, n, &u[..=k])).abs() <= 1e-12);
        }
        // Linear mode with capacity 4: the output stays within the major loop range.
        let table = pms_core::preisach::EverettTable::new(&w, n, U_MIN, U_MAX, 0.0,
                                                          Interpolation::Linear).unwrap();
        let total = table.total();
        let mut small = Preisach::with_table(table, 4).unwrap();
        for &x in &u {
            let y = small.process(x);
            prop_assert!(y >= -1e-12 && y <= total + 1e-12);
            prop_assert!(small.staircase().len() <= 4);
        }
    }
}

#[test]
fn nan_holds_output_and_sets_fault() {
    let w = [1.0, 0.0, 2.0, 3.0];
    let mut op = Preisach::new(&w, 2, 0.0, 1.0, 0.0, Interpolation::Linear).unwrap();
    let y = op.process(0.7);
    assert!(!op.fault());
    assert_eq!(op.process(f64::NAN), y);
    assert!(op.fault());
    assert_eq!(op.process(0.7), y);
    op.reset();
    assert!(!op.fault());
    assert_eq!(op.output(), 0.0);
    let mut inv = PreisachInverse::new(op);
    let u = inv.process(3.0);
    assert_eq!(inv.process(f64::INFINITY), u);
    assert!(inv.fault());
}

#[test]
fn constructor_rejects_bad_weights() {
    use pms_core::preisach::PreisachError as E;
    let i = Interpolation::Linear;
    assert_eq!(
        Preisach::new(&[], 0, 0.0, 1.0, 0.0, i).err(),
        Some(E::Shape)
    );
    assert_eq!(
        Preisach::new(&[1.0; 3], 2, 0.0, 1.0, 0.0, i).err(),
        Some(E::Shape)
    );
    assert_eq!(
        Preisach::new(&[1.0, 1.0, 1.0, 1.0], 2, 0.0, 1.0, 0.0, i).err(),
        Some(E::UpperTriangle)
    );
    assert_eq!(
        Preisach::new(&[-1.0, 0.0, 1.0, 1.0], 2, 0.0, 1.0, 0.0, i).err(),
        Some(E::NegativeWeight)
    );
    assert_eq!(
        Preisach::new(&[f64::NAN, 0.0, 1.0, 1.0], 2, 0.0, 1.0, 0.0, i).err(),
        Some(E::NonFiniteWeight)
    );
    assert_eq!(
        Preisach::new(&[1.0], 1, 1.0, 1.0, 0.0, i).err(),
        Some(E::Bounds)
    );
    assert_eq!(
        Preisach::new(&[1.0], 1, 0.0, f64::INFINITY, 0.0, i).err(),
        Some(E::Bounds)
    );
}
