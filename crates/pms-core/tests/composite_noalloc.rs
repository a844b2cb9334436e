//! The plant and the composite controller (with the real Preisach Γ and Γ⁻¹) step without
//! allocating (a global allocator that counts the allocations of the test thread only).
mod common;
use common::{Gain, Play};
use pms_core::composite::{closed_loop, Composite, CompositeConfig, LoopBuffers, Observer};
use pms_core::lti::{Lti, Sos, StateSpace};
use pms_core::plant::Plant;
use pms_core::preisach::{Interpolation, Preisach, PreisachInverse};
use pms_core::Process;
mod alloc_counter;

#[global_allocator]
static GLOBAL: alloc_counter::Counting = alloc_counter::Counting;

#[test]
fn plant_and_controller_steps_do_not_allocate() {
    let sos = || Lti::Sos(Sos::new(&[[0.04, 0.08, 0.04, 1.0, -1.4, 0.56]]).unwrap());
    let k = Lti::StateSpace(StateSpace::new(&[1.0], &[0.05], &[1.0], 0.3).unwrap());
    let cfg = CompositeConfig::new(-20.0, 120.0);
    let r_fb = Lti::StateSpace(StateSpace::new(&[0.99], &[0.01], &[1.0], 0.1).unwrap());
    // outer K in volts plus the inner feedback R through the hysteresis inverse
    let mut c = Composite::new(Some(sos()), Some(sos()), Some(Gain(2.0)), Some(k), cfg)
        .unwrap()
        .with_inner_feedback(Some(r_fb));
    let lin = Lti::StateSpace(StateSpace::new(&[0.8], &[0.2], &[1.0], 0.0).unwrap());
    let mut p = Plant::new(Play::new(3.0, 0.6), lin, -20.0, 120.0).unwrap();
    let r: Vec<f64> = (0..2000)
        .map(|k| 300.0 * libm::sin(0.01 * k as f64))
        .collect();
    let noise = vec![0.001; 2000];
    let (mut y, mut u, mut rf) = (vec![0.0; 2000], vec![0.0; 2000], vec![0.0; 2000]);

    // the real Preisach Γ in the plant and its inverse in the controller
    let n = 16;
    let w: Vec<f64> = (0..n * n)
        .map(|k| if k % n <= k / n { 0.3 } else { 0.0 })
        .collect();
    let gamma = Preisach::new(&w, n, -20.0, 120.0, 0.0, Interpolation::Linear).unwrap();
    let inv = PreisachInverse::new(gamma.clone());
    let k2 = Lti::StateSpace(StateSpace::new(&[1.0], &[0.05], &[1.0], 0.3).unwrap());
    let cfg_inner = CompositeConfig { inner: true, ..cfg };
    let lin2 = Lti::StateSpace(StateSpace::new(&[0.8], &[0.2], &[1.0], 0.0).unwrap());
    // with the internal-model channel: Ĝ on Γ̂(u), Q on d̂
    let channel = Observer::new(lin2.clone(), sos(), Some(gamma.clone())).unwrap();
    let mut c2 = Composite::new(Some(sos()), Some(sos()), Some(inv), Some(k2), cfg_inner)
        .unwrap()
        .with_observer(Some(channel))
        .unwrap();
    let mut p2 = Plant::new(gamma, lin2, -20.0, 120.0).unwrap();

    alloc_counter::start();
    let before = alloc_counter::allocations();
    closed_loop(
        &mut p2,
        &mut c2,
        &r,
        &noise,
        5,
        LoopBuffers {
            y: &mut y,
            u: &mut u,
            r_f: &mut rf,
        },
    )
    .unwrap();
    c2.reset();
    p2.reset();
    let mid = alloc_counter::allocations();
    for &rk in &r {
        let yk = p.output_peek();
        let uk = c.step(rk, yk);
        p.advance(uk);
        let _ = p.process(uk);
    }
    c.step(f64::NAN, 0.0);
    c.reset();
    p.reset();
    closed_loop(
        &mut p,
        &mut c,
        &r,
        &noise,
        5,
        LoopBuffers {
            y: &mut y,
            u: &mut u,
            r_f: &mut rf,
        },
    )
    .unwrap();
    let end = alloc_counter::allocations();
    assert_eq!((mid - before, end - mid), (0, 0));
    assert!(u.contains(&120.0), "the run reached saturation");
}
