//! CPU time per step of the closed loop (`composite::closed_loop`) on the suite's fixture, and a
//! hash of every output bit (y, u, r_f), for measuring and bit-identity checks of the loop.
//!
//!     cargo run --release -p pms-core --example loop_speed -- FIXTURE [REPEATS]
//!
//! FIXTURE is the text file of benches/run.py (`write_fixture`); when it has `modal_real` /
//! `modal_pairs` lines, G is stepped in that modal form (as `PMSModel.discrete_linear` builds
//! it), else as the dense `plant_*` state space. CPU time from /proc/thread-self/schedstat.
//! With `NO_INV` set in the environment the controller has no Γ̂⁻¹ (the feed-forward signal
//! goes to the amplifier as it is): not the same loop, only what the rest of it costs.
use pms_core::composite::{closed_loop, Composite, CompositeConfig, LoopBuffers};
use pms_core::lti::{Lti, Modal, Sos, StateSpace};
use pms_core::plant::Plant;
use pms_core::preisach::{Interpolation, Preisach, PreisachInverse};
use std::collections::HashMap;
use std::hint::black_box;

fn cpu_ns() -> u64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next().and_then(|v| v.parse().ok()))
        .unwrap_or(0)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let path = args.get(1).expect("usage: loop_speed FIXTURE [REPEATS]");
    let reps: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(7);
    let text = std::fs::read_to_string(path).expect("fixture");
    let m: HashMap<&str, Vec<f64>> = text
        .lines()
        .filter_map(|l| {
            let mut it = l.split_whitespace();
            let name = it.next()?;
            Some((
                name,
                it.map(|t| t.parse::<f64>().expect("number")).collect(),
            ))
        })
        .collect();
    let get = |k: &str| m.get(k).unwrap_or_else(|| panic!("no line {k}")).clone();
    let grid = get("grid");
    let (n, u_min, u_max) = (grid[0] as usize, grid[1], grid[2]);
    let interp = if grid[3] != 0.0 {
        Interpolation::Linear
    } else {
        Interpolation::Step
    };
    let rows = |v: Vec<f64>| -> Vec<[f64; 6]> {
        v.chunks_exact(6).map(|c| c.try_into().unwrap()).collect()
    };
    let ss = |p: &str| {
        Lti::StateSpace(
            StateSpace::new(
                &get(&format!("{p}_a")),
                &get(&format!("{p}_b")),
                &get(&format!("{p}_c")),
                get(&format!("{p}_d"))[0],
            )
            .unwrap(),
        )
    };
    let gamma = Preisach::new(&get("weights"), n, u_min, u_max, 0.0, interp).unwrap();
    let g = match (m.get("modal_real"), m.get("modal_pairs")) {
        (Some(r), Some(p)) => {
            let real: Vec<[f64; 2]> = r.chunks_exact(2).map(|c| c.try_into().unwrap()).collect();
            let pairs: Vec<[f64; 4]> = p.chunks_exact(4).map(|c| c.try_into().unwrap()).collect();
            Lti::Modal(Modal::new(&real, &pairs, 0.0).unwrap())
        }
        _ => ss("plant"),
    };
    let mut cfg = CompositeConfig::new(u_min, u_max);
    cfg.hysteresis_range = (u_min, u_max);
    let ctl0 = Composite::new(
        Some(Lti::Sos(Sos::new(&rows(get("prefilter"))).unwrap())),
        Some(Lti::Sos(Sos::new(&rows(get("inverse_filter"))).unwrap())),
        if std::env::var("NO_INV").is_ok() {
            None
        } else {
            Some(PreisachInverse::new(gamma.clone()))
        },
        Some(ss("feedback")),
        cfg,
    )
    .unwrap();
    let plant0 = Plant::new(gamma, g, u_min, u_max).unwrap();
    let steps = 1_000_000;
    let r: Vec<f64> = (0..steps)
        .map(|k| {
            let t = k as f64 / 20_000.0;
            if (core::f64::consts::TAU * 20.0 * t).sin() >= 0.0 {
                60.0
            } else {
                20.0
            }
        })
        .collect();
    let mut s = 0x9E37_79B9_7F4A_7C15u64;
    let noise: Vec<f64> = (0..steps)
        .map(|_| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            0.02 * ((s >> 11) as f64 / (1u64 << 53) as f64 - 0.5)
        })
        .collect();
    let (mut y, mut u, mut rf) = (vec![0.0; steps], vec![0.0; steps], vec![0.0; steps]);
    let mut ns = Vec::new();
    for _ in 0..reps {
        let (mut plant, mut ctl) = (plant0.clone(), ctl0.clone());
        let t0 = cpu_ns();
        closed_loop(
            &mut plant,
            &mut ctl,
            black_box(&r),
            &noise,
            3,
            LoopBuffers {
                y: &mut y,
                u: &mut u,
                r_f: &mut rf,
            },
        )
        .unwrap();
        ns.push((cpu_ns() - t0) as f64 / steps as f64);
        black_box(&y);
    }
    let mut h: u64 = 0xcbf29ce484222325;
    for v in y.iter().chain(&u).chain(&rf) {
        h ^= v.to_bits();
        h = h.wrapping_mul(0x100000001b3);
    }
    ns.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let med = ns[ns.len() / 2];
    println!(
        "closed loop {:.1} ns/step [{:.1}-{:.1}] = {:.2} M steps/s (CPU), hash {h:016x}",
        med,
        ns[0],
        ns[ns.len() - 1],
        1e3 / med
    );
}
