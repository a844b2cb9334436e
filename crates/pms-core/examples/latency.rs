//! Worst-case latency of one composite-controller step, timed one step at a time.
//!
//!     cargo run --release -p pms-core --example latency [-- FIXTURE [STEPS]]
//!
//! Runs plant + composite controller in closed loop (a 20 Hz square between 20 and 60 µm, 3
//! samples of preview, 0.01 µm RMS sensor noise) and times each `Composite::step` alone with
//! `std::time::Instant` (the plant's update is the simulated world, outside the timed window).
//! The blocks are the same types the Python binding runs (`Composite<Lti, Lti, PreisachInverse,
//! Lti>`, `Plant<Preisach, Lti>`). FIXTURE is the text file benches/run.py writes (lines
//! `name v1 v2 ...`: the paper plant, its Preisach Γ, F, Ĝ⁻¹F, K); without it, synthetic blocks
//! of the same sizes are used. Prints the percentiles in ns, and the cost of the timer itself
//! (two `Instant::now()` calls), which every sample includes.
use pms_core::composite::{Composite, CompositeConfig};
use pms_core::lti::{Lti, Sos, StateSpace};
use pms_core::plant::Plant;
use pms_core::preisach::{Interpolation, Preisach, PreisachInverse};
use std::collections::HashMap;
use std::hint::black_box;
use std::time::Instant;

const FS: f64 = 20_000.0;
const WARMUP: usize = 20_000;

type Controller = Composite<Lti, Lti, PreisachInverse, Lti>;

struct Fixture {
    n: usize,
    u_min: f64,
    u_max: f64,
    interpolation: Interpolation,
    weights: Vec<f64>,
    prefilter: Vec<[f64; 6]>,
    inverse_filter: Vec<[f64; 6]>,
    plant: [Vec<f64>; 4],
    feedback: [Vec<f64>; 4],
}

fn rows(v: &[f64]) -> Vec<[f64; 6]> {
    v.chunks_exact(6)
        .map(|c| c.try_into().expect("6"))
        .collect()
}

fn read_fixture(path: &str) -> Result<Fixture, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{path}: {e}"))?;
    let mut m: HashMap<String, Vec<f64>> = HashMap::new();
    for line in text.lines().filter(|l| !l.trim().is_empty()) {
        let mut it = line.split_whitespace();
        let name = it.next().expect("non-empty").to_string();
        let vals = it
            .map(|t| t.parse::<f64>().map_err(|e| format!("{name}: {t}: {e}")))
            .collect::<Result<Vec<_>, _>>()?;
        m.insert(name, vals);
    }
    let mut get = |k: &str| m.remove(k).ok_or(format!("{path}: no line '{k}'"));
    let grid = get("grid")?;
    let abcd = |g: &mut dyn FnMut(&str) -> Result<Vec<f64>, String>, p: &str| {
        Ok::<_, String>([
            g(&format!("{p}_a"))?,
            g(&format!("{p}_b"))?,
            g(&format!("{p}_c"))?,
            g(&format!("{p}_d"))?,
        ])
    };
    Ok(Fixture {
        n: grid[0] as usize,
        u_min: grid[1],
        u_max: grid[2],
        interpolation: if grid[3] != 0.0 {
            Interpolation::Linear
        } else {
            Interpolation::Step
        },
        weights: get("weights")?,
        prefilter: rows(&get("prefilter")?),
        inverse_filter: rows(&get("inverse_filter")?),
        plant: abcd(&mut get, "plant")?,
        feedback: abcd(&mut get, "feedback")?,
    })
}

/// Blocks of the fixture's sizes without the Python design: a Gaussian ridge Γ (N = 50),
/// 3- and 5-section low-pass cascades, an order-10 lag chain for G and an order-4 K.
fn synthetic() -> Fixture {
    let (n, u_min, u_max) = (50usize, -20.0, 120.0);
    let h = (u_max - u_min) / n as f64;
    let mut weights = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..=i {
            let width = (i + 1 - j) as f64 * h;
            weights[i * n + j] = (-0.5 * (width / 18.5).powi(2)).exp();
        }
    }
    let total: f64 = weights.iter().sum();
    weights.iter_mut().for_each(|w| *w *= 80.0 / total);
    let lowpass = |k: usize| {
        (0..k)
            .map(|i| [0.02, 0.04, 0.02, 1.0, -1.6 + 0.02 * i as f64, 0.68])
            .collect::<Vec<_>>()
    };
    let chain = |order: usize, pole: f64, gain: f64| {
        let mut a = vec![0.0; order * order];
        for i in 0..order {
            a[i * order + i] = pole;
            if i > 0 {
                a[i * order + i - 1] = 1.0 - pole;
            }
        }
        let mut b = vec![0.0; order];
        b[0] = 1.0 - pole;
        let mut c = vec![0.0; order];
        c[order - 1] = gain;
        [a, b, c, vec![0.0]]
    };
    Fixture {
        n,
        u_min,
        u_max,
        interpolation: Interpolation::Linear,
        weights,
        prefilter: lowpass(3),
        inverse_filter: lowpass(5),
        plant: chain(10, 0.6, 1.0),
        feedback: chain(4, 0.9, 0.5),
    }
}

fn state_space(m: &[Vec<f64>; 4], what: &str) -> Lti {
    Lti::StateSpace(
        StateSpace::new(&m[0], &m[1], &m[2], m[3][0]).unwrap_or_else(|e| panic!("{what}: {e}")),
    )
}

fn build(fx: &Fixture) -> (Plant<Preisach, Lti>, Controller) {
    let gamma = Preisach::new(&fx.weights, fx.n, fx.u_min, fx.u_max, 0.0, fx.interpolation)
        .expect("Preisach weights");
    let sos = |r: &[[f64; 6]], what: &str| {
        Lti::Sos(Sos::new(r).unwrap_or_else(|e| panic!("{what}: {e}")))
    };
    let mut cfg = CompositeConfig::new(fx.u_min, fx.u_max);
    cfg.hysteresis_range = (fx.u_min, fx.u_max);
    let ctl = Composite::new(
        Some(sos(&fx.prefilter, "prefilter")),
        Some(sos(&fx.inverse_filter, "inverse_filter")),
        Some(PreisachInverse::new(gamma.clone())),
        Some(state_space(&fx.feedback, "feedback")),
        cfg,
    )
    .expect("controller");
    let plant =
        Plant::new(gamma, state_space(&fx.plant, "plant"), fx.u_min, fx.u_max).expect("plant");
    (plant, ctl)
}

/// Gaussian noise of standard deviation `sd` from a xorshift generator (Box-Muller).
struct Noise(u64, f64);
impl Noise {
    fn uniform(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        ((self.0 >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
    fn next(&mut self) -> f64 {
        let (a, b) = (self.uniform(), self.uniform());
        self.1 * (-2.0 * a.ln()).sqrt() * (core::f64::consts::TAU * b).cos()
    }
}

fn reference(k: usize) -> f64 {
    let t = k as f64 / FS;
    if (core::f64::consts::TAU * 20.0 * t).sin() >= 0.0 {
        60.0
    } else {
        20.0
    }
}

fn percentile(sorted: &[u32], p: f64) -> u32 {
    let i = ((p / 100.0) * (sorted.len() - 1) as f64).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let (fx, source) = match args.get(1) {
        Some(p) => (
            read_fixture(p).unwrap_or_else(|e| panic!("{e}")),
            p.as_str(),
        ),
        None => (synthetic(), "synthetic"),
    };
    let steps: usize = args
        .get(2)
        .map(|s| s.parse().expect("STEPS must be an integer"))
        .unwrap_or(1_000_000);
    let (mut plant, mut ctl) = build(&fx);
    let mut noise = Noise(0x9E37_79B9_7F4A_7C15, 0.01);
    let mut lat = vec![0u32; steps];
    let preview = 3;
    let mut k = 0usize;
    let mut step = |timed: Option<&mut u32>| {
        let y = plant.output_peek() + noise.next();
        let r = reference(k + preview);
        let u = match timed {
            Some(slot) => {
                let t0 = Instant::now();
                let u = ctl.step(black_box(r), black_box(y));
                *slot = t0.elapsed().as_nanos().min(u32::MAX as u128) as u32;
                u
            }
            None => ctl.step(r, y),
        };
        plant.advance(black_box(u));
        k += 1;
    };
    for _ in 0..WARMUP {
        step(None);
    }
    for slot in lat.iter_mut() {
        step(Some(slot));
    }
    // The timer alone: two Instant::now() around nothing.
    let mut timer: Vec<u32> = (0..100_000)
        .map(|_| {
            let t0 = Instant::now();
            black_box(0);
            t0.elapsed().as_nanos() as u32
        })
        .collect();
    timer.sort_unstable();
    let mean = lat.iter().map(|&v| v as f64).sum::<f64>() / steps as f64;
    lat.sort_unstable();
    println!(
        "composite step latency, {steps} steps ({source}, N = {})",
        fx.n
    );
    println!(
        "latency_ns p50={} p90={} p99={} p99.9={} p99.99={} max={} mean={:.1} timer_p50={}",
        percentile(&lat, 50.0),
        percentile(&lat, 90.0),
        percentile(&lat, 99.0),
        percentile(&lat, 99.9),
        percentile(&lat, 99.99),
        lat[steps - 1],
        mean,
        percentile(&timer, 50.0),
    );
}
