//! Step latency of the repetitive controller (N = 100 samples: three 600 Hz periods at 20 kHz,
//! Q of half-length M = 50, a 101-tap symmetric FIR, the guard on: what `pms.design_repetitive` builds): p50 / p99 / p99.9 / max over 2·10⁶ steps, each timed on its own.
//!
//!     cargo run -p pms-core --release --example repetitive_latency
use pms_core::repetitive::{Repetitive, RepetitiveConfig};
use std::hint::black_box;
use std::time::Instant;

fn main() {
    let cfg = RepetitiveConfig {
        period: 100,
        gain: 0.5,
        lead: 1,
        ahead: 12,
        c_max: 20.0,
        guard: 1.3,
    };
    let mut taps = [0.0f64; 51];
    for (m, t) in taps.iter_mut().enumerate() {
        *t = 0.02 * libm::cos(0.1 * m as f64) / (1.0 + m as f64);
    }
    let mut table = [0.0f64; 100];
    let mut ring = [0.0f64; 151];
    let mut memory = [0.0f64; 200];
    let mut rc = Repetitive::new(
        cfg,
        &taps[..],
        &mut table[..],
        &mut ring[..],
        &mut memory[..],
    )
    .unwrap();
    let n = 2_000_000usize;
    let mut t = Vec::with_capacity(n);
    let mut acc = 0.0;
    for k in 0..n {
        // a slowly growing error: the guard scores every period and trips now and then
        let e = 1e-3 * ((k % 100) as f64 - 50.0) * (1.0 + ((k / 100) % 7) as f64);
        let t0 = Instant::now();
        acc += rc.step(black_box(e));
        t.push(t0.elapsed().as_nanos() as u64);
    }
    black_box(acc);
    t.sort_unstable();
    let q = |p: f64| t[((p * n as f64) as usize).min(n - 1)];
    println!(
        "repetitive step (N=100, 101-tap Q): p50 {} ns, p99 {} ns, p99.9 {} ns, max {} ns (incl. ~20 ns timer)",
        q(0.5),
        q(0.99),
        q(0.999),
        t[n - 1]
    );
}
