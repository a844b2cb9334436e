//! The LTI steppers against naive references, and linearity / superposition by proptest.
use pms_core::lti::{Lookahead, Sos, StateSpace};
use pms_core::Process;
use proptest::prelude::*;

/// Each section by its difference equation over the whole history (direct form I, no state
/// structure shared with the code under test).
fn naive_sos(rows: &[[f64; 6]], x: &[f64]) -> Vec<f64> {
    let mut v = x.to_vec();
    for r in rows {
        let (b, a) = (
            [r[0] / r[3], r[1] / r[3], r[2] / r[3]],
            [r[4] / r[3], r[5] / r[3]],
        );
        let mut y = vec![0.0; v.len()];
        for k in 0..v.len() {
            let at = |s: &[f64], d: usize| if k >= d { s[k - d] } else { 0.0 };
            y[k] = b[0] * v[k] + b[1] * at(&v, 1) + b[2] * at(&v, 2)
                - a[0] * at(&y, 1)
                - a[1] * at(&y, 2);
        }
        v = y;
    }
    v
}

/// y[k] = C A^k-sum convolution: y[k] = D u[k] + Σ_{j<k} C A^{k-1-j} B u[j].
fn naive_ss(a: &[f64], b: &[f64], c: &[f64], d: f64, u: &[f64]) -> Vec<f64> {
    let n = b.len();
    // Markov parameters h[m] = C A^m B
    let mut h = Vec::with_capacity(u.len());
    let mut v = b.to_vec();
    for _ in 0..u.len() {
        h.push(c.iter().zip(&v).map(|(c, v)| c * v).sum::<f64>());
        v = (0..n)
            .map(|i| (0..n).map(|j| a[i * n + j] * v[j]).sum())
            .collect();
    }
    (0..u.len())
        .map(|k| d * u[k] + (0..k).map(|j| h[k - 1 - j] * u[j]).sum::<f64>())
        .collect()
}

fn run<P: Process<f64>>(p: &mut P, x: &[f64]) -> Vec<f64> {
    let mut y = vec![0.0; x.len()];
    p.block(x, &mut y);
    y
}

fn close(y: &[f64], r: &[f64], tol: f64) -> bool {
    let scale = r.iter().fold(1e-300_f64, |m, v| m.max(v.abs()));
    y.iter().zip(r).all(|(a, b)| (a - b).abs() <= tol * scale)
}

const ROWS: [[f64; 6]; 3] = [
    [0.2, 0.3, 0.1, 2.0, -0.8, 0.3],
    [1.0, -0.5, 0.25, 1.0, -1.6, 0.81],
    // a creep pair at 1 − 7e-7 (zero slightly faster than the pole)
    [1.0, -(1.0 - 7.2e-7), 0.0, 1.0, -(1.0 - 7e-7), 0.0],
];

fn signal(n: usize) -> Vec<f64> {
    (0..n)
        .map(|k| libm::sin(0.05 * k as f64) + 0.3 * libm::cos(1.3 * k as f64) + 0.5)
        .collect()
}

#[test]
fn sos_matches_difference_equation() {
    let x = signal(2000);
    let y = run(&mut Sos::new(&ROWS).unwrap(), &x);
    assert!(close(&y, &naive_sos(&ROWS, &x), 1e-12));
}

#[test]
fn statespace_matches_markov_convolution() {
    let a = [0.5, 0.2, 0.0, -0.1, 0.7, 0.3, 0.0, -0.2, 0.9];
    let (b, c) = ([1.0, 0.0, 0.5], [0.3, -1.0, 2.0]);
    let u = signal(400);
    let y = run(&mut StateSpace::new(&a, &b, &c, 0.7).unwrap(), &u);
    assert!(close(&y, &naive_ss(&a, &b, &c, 0.7, &u), 1e-12));
}

#[test]
fn peek_advance_save_restore() {
    let mut s = StateSpace::new(&[0.9, 0.1, 0.0, 0.8], &[1.0, 1.0], &[1.0, -1.0], 0.0).unwrap();
    for k in 0..10 {
        s.advance(k as f64);
    }
    let saved = s.save();
    let y0 = s.output_peek();
    assert_eq!(s.peek(123.0), y0); // D = 0: the input does not matter
    s.advance(5.0);
    assert_ne!(s.output_peek(), y0);
    s.restore(&saved);
    assert_eq!(s.output_peek(), y0);
    assert_eq!(s.process(1.0), y0);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn sos_superposition(
        x1 in prop::collection::vec(-10.0..10.0f64, 1..200),
        seed in prop::collection::vec(-10.0..10.0f64, 200),
        alpha in -3.0..3.0f64,
        beta in -3.0..3.0f64,
    ) {
        let x2 = &seed[..x1.len()];
        let f = Sos::new(&ROWS).unwrap();
        let mix: Vec<f64> = x1.iter().zip(x2).map(|(a, b)| alpha * a + beta * b).collect();
        let y = run(&mut f.clone(), &mix);
        let (y1, y2) = (run(&mut f.clone(), &x1), run(&mut f.clone(), x2));
        let lin: Vec<f64> = y1.iter().zip(&y2).map(|(a, b)| alpha * a + beta * b).collect();
        let scale = 1.0 + lin.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
        for (a, b) in y.iter().zip(&lin) {
            prop_assert!((a - b).abs() <= 1e-11 * scale);
        }
    }

    #[test]
    fn statespace_superposition_and_time_invariance(
        x1 in prop::collection::vec(-10.0..10.0f64, 1..200),
        alpha in -3.0..3.0f64,
        delay in 0usize..20,
    ) {
        let a = [0.5, 0.2, -0.3, 0.8];
        let f = StateSpace::new(&a, &[1.0, -1.0], &[0.5, 2.0], 0.25).unwrap();
        let y = run(&mut f.clone(), &x1);
        let ys = run(&mut f.clone(), &x1.iter().map(|v| alpha * v).collect::<Vec<_>>());
        for (a, b) in ys.iter().zip(&y) {
            prop_assert!((a - alpha * b).abs() <= 1e-12 * (1.0 + b.abs() * 3.0));
        }
        // delaying the input by `delay` zeros delays the output the same way
        let mut xd = vec![0.0; delay];
        xd.extend_from_slice(&x1);
        let yd = run(&mut f.clone(), &xd);
        prop_assert!(yd[..delay].iter().all(|v| *v == 0.0));
        for (a, b) in yd[delay..].iter().zip(&y) {
            prop_assert!((a - b).abs() <= 1e-12 * (1.0 + b.abs()));
        }
    }
}
