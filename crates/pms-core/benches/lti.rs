//! Throughput of the LTI steppers and of one closed-loop sample (plant + composite controller).
//! Run: `cargo bench -p pms-core --bench lti`. Compare the per-sample times with the 50 µs
//! budget of a 20 kHz loop.
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use pms_core::composite::{closed_loop, Composite, CompositeConfig, LoopBuffers};
use pms_core::lti::{Lti, Sos, StateSpace};
use pms_core::plant::Plant;
use pms_core::Process;
use std::hint::black_box;

const N: usize = 20_000;

fn sections(n: usize) -> Vec<[f64; 6]> {
    (0..n)
        .map(|k| [1.0, -0.5, 0.1, 1.0, -1.2 + 0.01 * k as f64, 0.5])
        .collect()
}

/// A stable dense order-n system (a chain of lags with a coupling row).
fn dense(n: usize) -> StateSpace {
    let mut a = vec![0.0; n * n];
    for i in 0..n {
        a[i * n + i] = 0.9;
        if i + 1 < n {
            a[i * n + i + 1] = 0.05;
        }
    }
    StateSpace::new(&a, &vec![1.0; n], &vec![0.1; n], 0.0).unwrap()
}

fn input() -> Vec<f64> {
    (0..N).map(|k| libm::sin(0.001 * k as f64)).collect()
}

fn bench_lti(c: &mut Criterion) {
    let x = input();
    let mut y = vec![0.0; N];
    let mut g = c.benchmark_group("lti");
    g.throughput(Throughput::Elements(N as u64));
    for n in [1usize, 5, 10] {
        let mut f = Sos::new(&sections(n)).unwrap();
        g.bench_function(format!("sos_{n}_sections"), |b| {
            b.iter(|| f.block(black_box(&x), &mut y))
        });
    }
    for n in [2usize, 10, 32] {
        let mut f = dense(n);
        g.bench_function(format!("statespace_order_{n}"), |b| {
            b.iter(|| f.block(black_box(&x), &mut y))
        });
    }
    g.finish();
}

/// Plant (a gain standing in for Γ, order-10 G) + composite controller (F, Ĝ⁻¹F as 5-section
/// cascades, order-9 K), one 20 kHz second of closed loop.
fn bench_loop(c: &mut Criterion) {
    #[derive(Clone)]
    struct Gain;
    impl Process<f64> for Gain {
        fn process(&mut self, x: f64) -> f64 {
            0.6 * x
        }
    }
    let sos = || Lti::Sos(Sos::new(&sections(5)).unwrap());
    let cfg = CompositeConfig::new(-20.0, 120.0);
    let mut ctl = Composite::new(
        Some(sos()),
        Some(sos()),
        Some(Gain),
        Some(Lti::StateSpace(dense(9))),
        cfg,
    )
    .unwrap();
    let mut plant = Plant::new(Gain, Lti::StateSpace(dense(10)), -20.0, 120.0).unwrap();
    let r: Vec<f64> = input().iter().map(|v| 40.0 + 20.0 * v).collect();
    let noise = vec![0.0; N];
    let (mut y, mut u, mut rf) = (vec![0.0; N], vec![0.0; N], vec![0.0; N]);
    let mut g = c.benchmark_group("closed_loop");
    g.throughput(Throughput::Elements(N as u64));
    g.bench_function("composite_20k_samples", |b| {
        b.iter(|| {
            let out = LoopBuffers {
                y: &mut y,
                u: &mut u,
                r_f: &mut rf,
            };
            closed_loop(&mut plant, &mut ctl, black_box(&r), &noise, 3, out).unwrap()
        })
    });
    g.finish();
}

criterion_group!(benches, bench_lti, bench_loop);
criterion_main!(benches);
