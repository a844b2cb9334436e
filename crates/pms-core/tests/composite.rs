//! The composite controller and the closed loop against step-by-step hand computations.
mod common;
use common::{Gain, Play};
use pms_core::composite::{closed_loop, ClosedLoopError, Composite, CompositeConfig, LoopBuffers};
use pms_core::lti::{Sos, StateSpace};
use pms_core::plant::Plant;
use pms_core::Process;
use proptest::prelude::*;

type Ctl = Composite<Sos, Sos, Gain, StateSpace>;

fn prefilter() -> Sos {
    Sos::new(&[[0.04, 0.08, 0.04, 1.0, -1.4, 0.56]]).unwrap() // unit DC gain
}
fn inverse() -> Sos {
    Sos::new(&[[0.5, -0.3, 0.0, 1.0, -0.2, 0.0]]).unwrap() // DC gain 0.25
}
/// A PI controller: x⁺ = x + ki e, u = x + kp e.
fn pi(kp: f64, ki: f64) -> StateSpace {
    StateSpace::new(&[1.0], &[ki], &[1.0], kp).unwrap()
}

fn controller(inner: bool, anti_windup: bool, lo: f64, hi: f64) -> Ctl {
    let cfg = CompositeConfig {
        inner,
        anti_windup,
        ..CompositeConfig::new(lo, hi)
    };
    Composite::new(
        Some(prefilter()),
        Some(inverse()),
        Some(Gain(2.0)),
        Some(pi(0.3, 0.05)),
        cfg,
    )
    .unwrap()
}

fn signal(n: usize) -> Vec<f64> {
    (0..n)
        .map(|k| 40.0 + 20.0 * libm::sin(0.01 * k as f64))
        .collect()
}

#[test]
fn outer_and_inner_match_hand_computation() {
    for inner in [false, true] {
        let mut c = controller(inner, true, -1e6, 1e6);
        let (mut f, mut g, mut k) = (prefilter(), inverse(), pi(0.3, 0.05));
        for (i, r) in signal(300).into_iter().enumerate() {
            let y = 0.9 * r + libm::cos(i as f64);
            let r_f = f.process(r);
            let v = g.process(r);
            let fb = k.process(r_f - y);
            let want = if inner { 2.0 * (v + fb) } else { 2.0 * v + fb };
            assert_eq!(c.step(r, y), want);
            assert_eq!(c.last_reference(), r_f);
        }
    }
}

#[test]
fn absent_blocks() {
    let cfg = CompositeConfig::new(-100.0, 100.0);
    // feedback only: u = K e with e = r − y
    let mut fb: Ctl = Composite::new(None, None, None, Some(pi(0.3, 0.05)), cfg).unwrap();
    let mut k = pi(0.3, 0.05);
    for r in signal(50) {
        assert_eq!(fb.step(r, 10.0), k.process(r - 10.0).clamp(-100.0, 100.0));
    }
    // feed-forward only, static hysteresis compensation: u = Γ̂⁻¹(F r)
    let mut ff: Ctl = Composite::new(Some(prefilter()), None, Some(Gain(2.0)), None, cfg).unwrap();
    let mut f = prefilter();
    for r in signal(50) {
        assert_eq!(ff.step(r, 0.0), 2.0 * f.process(r));
    }
    // linear inverse only (its output taken as volts)
    let mut lin: Ctl = Composite::new(None, Some(inverse()), None, None, cfg).unwrap();
    let mut g = inverse();
    for r in signal(50) {
        assert_eq!(lin.step(r, 0.0), g.process(r));
    }
}

#[test]
fn fault_holds_u_and_touches_no_state() {
    let mut c = controller(false, true, -20.0, 120.0);
    for r in signal(100) {
        c.step(r, 0.5 * r);
    }
    let mut twin = c.clone();
    let u = c.last_u();
    assert_eq!(c.step(f64::NAN, 1.0), u);
    assert_eq!(c.step(1.0, f64::INFINITY), u);
    assert!(c.fault());
    // the states were not advanced: continuing equals the twin that never saw the fault
    for r in signal(100) {
        assert_eq!(c.step(r, 0.4 * r), twin.step(r, 0.4 * r));
    }
    assert!(c.fault(), "the flag is sticky");
    c.reset();
    assert!(!c.fault());
    let mut fresh = controller(false, true, -20.0, 120.0);
    for r in signal(50) {
        assert_eq!(c.step(r, 0.3 * r), fresh.step(r, 0.3 * r));
    }
}

#[test]
fn anti_windup_recovers_faster() {
    // Plant: Γ = 0.5 µm/V (linear stand-in), G = a first-order lag; reachable travel 0..60 µm.
    let lag = StateSpace::new(&[0.9], &[0.1], &[1.0], 0.0).unwrap();
    let n = 3000;
    // 2000 samples asking for 200 µm (unreachable), then back to 30 µm
    let r: Vec<f64> = (0..n)
        .map(|k| if k < 2000 { 200.0 } else { 30.0 })
        .collect();
    let noise = vec![0.0; n];
    let settle = |aw: bool| {
        let cfg = CompositeConfig {
            anti_windup: aw,
            ..CompositeConfig::new(0.0, 120.0)
        };
        let mut c: Ctl = Composite::new(None, None, None, Some(pi(0.5, 0.05)), cfg).unwrap();
        let mut p = Plant::new(Gain(0.5), lag, 0.0, 120.0).unwrap();
        let (mut y, mut u, mut rf) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        closed_loop(
            &mut p,
            &mut c,
            &r,
            &noise,
            0,
            LoopBuffers {
                y: &mut y,
                u: &mut u,
                r_f: &mut rf,
            },
        )
        .unwrap();
        assert!(u.iter().all(|v| (0.0..=120.0).contains(v)));
        // samples after the step down until |e| stays below 1 µm
        let last_bad = (2000..n)
            .rev()
            .find(|&k| (y[k] - 30.0).abs() > 1.0)
            .unwrap_or(2000);
        last_bad - 2000
    };
    let (with, without) = (settle(true), settle(false));
    assert!(with < 300, "with anti-windup settles in {with} samples");
    assert!(
        without > 5 * with.max(1),
        "without: {without}, with: {with}"
    );
}

#[test]
fn closed_loop_matches_manual_loop_with_preview() {
    let mk_plant = || {
        Plant::new(
            Play::new(3.0, 0.6),
            StateSpace::new(&[0.8], &[0.2], &[1.0], 0.0).unwrap(),
            -20.0,
            120.0,
        )
        .unwrap()
    };
    let r = signal(400);
    let noise: Vec<f64> = (0..400).map(|k| 0.01 * libm::sin(7.0 * k as f64)).collect();
    for preview in [0usize, 3] {
        let (mut p, mut c) = (mk_plant(), controller(false, true, -20.0, 120.0));
        let (mut p2, mut c2) = (p.clone(), c.clone());
        let (mut y, mut u, mut rf) = (vec![0.0; 400], vec![0.0; 400], vec![0.0; 400]);
        closed_loop(
            &mut p,
            &mut c,
            &r,
            &noise,
            preview,
            LoopBuffers {
                y: &mut y,
                u: &mut u,
                r_f: &mut rf,
            },
        )
        .unwrap();
        for &rj in &r[..preview] {
            // the lead-in: r's first samples go in before k = 0, with the noiseless y
            let yj = p2.output_peek();
            p2.advance(c2.step(rj, yj));
        }
        for k in 0..400 {
            let yk = p2.output_peek();
            let uk = c2.step(r[(k + preview).min(399)], yk + noise[k]);
            p2.advance(uk);
            assert_eq!((y[k], u[k], rf[k]), (yk, uk, c2.last_reference()));
        }
    }
    // a plant with feedthrough cannot close the loop
    let mut bad = Plant::new(
        Play::new(3.0, 0.6),
        StateSpace::new(&[0.8], &[0.2], &[1.0], 0.1).unwrap(),
        0.0,
        1.0,
    )
    .unwrap();
    let mut c = controller(false, true, 0.0, 1.0);
    let (mut y, mut u, mut rf) = ([0.0; 4], [0.0; 4], [0.0; 4]);
    let res = closed_loop(
        &mut bad,
        &mut c,
        &[1.0; 4],
        &[0.0; 4],
        0,
        LoopBuffers {
            y: &mut y,
            u: &mut u,
            r_f: &mut rf,
        },
    );
    assert_eq!(res, Err(ClosedLoopError::NotStrictlyProper));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn u_stays_in_range(
        inputs in prop::collection::vec((-1e4..1e4f64, -1e4..1e4f64, 0u8..20), 1..300),
        inner in any::<bool>(),
        aw in any::<bool>(),
    ) {
        let mut c = controller(inner, aw, -20.0, 120.0);
        for (r, y, tag) in inputs {
            // sprinkle non-finite samples
            let y = if tag == 0 { f64::NAN } else { y };
            let u = c.step(r, y);
            prop_assert!(u.is_finite() && (-20.0..=120.0).contains(&u));
        }
    }
}

#[test]
fn conditional_integration_freezes_only_the_winding_direction() {
    let cfg = CompositeConfig::new(0.0, 10.0);
    let mut c: Ctl = Composite::new(None, None, None, Some(pi(0.0, 1.0)), cfg).unwrap();
    // drive the integrator into the upper limit
    for _ in 0..20 {
        c.step(5.0, 0.0);
    }
    // the integrator stopped at the first sample with u ≥ 10 (x = 10), not at 5·20 = 100;
    // a negative error is integrated at once (x = 9 on the next sample)
    assert_eq!(c.step(0.0, 1.0), 10.0);
    assert_eq!(c.step(0.0, 1.0), 9.0);
}

/// Γ̂⁻¹ stand-in that clamps its output to [lo, hi] like the Preisach inverse does.
#[derive(Clone)]
struct ClampedGain(f64, f64, f64);
impl Process<f64> for ClampedGain {
    fn process(&mut self, x: f64) -> f64 {
        (self.0 * x).clamp(self.1, self.2)
    }
}

#[test]
fn inner_variant_sees_saturation_inside_the_hysteresis_inverse() {
    // Γ̂⁻¹ clamps at 100 V while the amplifier allows 120 V: K must stop winding at 100.
    let run = |range: (f64, f64)| {
        let cfg = CompositeConfig {
            inner: true,
            hysteresis_range: range,
            ..CompositeConfig::new(-20.0, 120.0)
        };
        let mut c: Composite<Sos, Sos, ClampedGain, StateSpace> = Composite::new(
            None,
            None,
            Some(ClampedGain(1.0, -20.0, 100.0)),
            Some(pi(0.0, 1.0)),
            cfg,
        )
        .unwrap();
        for _ in 0..200 {
            c.step(500.0, 0.0);
        }
        // how long until u leaves the limit once the error reverses
        (0..1000).find(|_| c.step(0.0, 1.0) < 100.0).unwrap_or(1000)
    };
    assert!(run((-20.0, 100.0)) <= 1);
    assert!(run((f64::NEG_INFINITY, f64::INFINITY)) > 100);
}

#[test]
fn inner_feedback_adds_into_the_hysteresis_inverse_target() {
    for inner in [false, true] {
        let mut c = controller(inner, true, -1e6, 1e6).with_inner_feedback(Some(pi(0.7, 0.02)));
        assert!(c.inner_feedback().is_some());
        let (mut f, mut g, mut k, mut rk) = (prefilter(), inverse(), pi(0.3, 0.05), pi(0.7, 0.02));
        for (i, r) in signal(300).into_iter().enumerate() {
            let y = 0.9 * r + libm::cos(i as f64);
            let r_f = f.process(r);
            let v = g.process(r);
            let e = r_f - y;
            let (fb, fr) = (k.process(e), rk.process(e));
            let want = if inner {
                2.0 * (v + fb + fr)
            } else {
                2.0 * (v + fr) + fb
            };
            assert_eq!(c.step(r, y), want);
        }
        // reset puts R back to rest too: the run repeats exactly
        let mut twin = controller(inner, true, -1e6, 1e6).with_inner_feedback(Some(pi(0.7, 0.02)));
        c.reset();
        for r in signal(100) {
            assert_eq!(c.step(r, 0.8 * r), twin.step(r, 0.8 * r));
        }
        // removing R gives the controller without it
        let mut plain = controller(inner, true, -1e6, 1e6);
        let mut none = controller(inner, true, -1e6, 1e6).with_inner_feedback(None);
        for r in signal(100) {
            assert_eq!(none.step(r, 0.8 * r), plain.step(r, 0.8 * r));
        }
    }
}

#[test]
fn inner_feedback_without_hysteresis_inverse_adds_to_the_feedforward_signal() {
    let cfg = CompositeConfig::new(-1e6, 1e6);
    let mut c: Ctl = Composite::new(None, Some(inverse()), None, Some(pi(0.3, 0.05)), cfg)
        .unwrap()
        .with_inner_feedback(Some(pi(0.0, 0.1)));
    let (mut g, mut k, mut rk) = (inverse(), pi(0.3, 0.05), pi(0.0, 0.1));
    for r in signal(100) {
        let e = r - 0.5 * r;
        assert_eq!(
            c.step(r, 0.5 * r),
            g.process(r) + k.process(e) + rk.process(e)
        );
    }
}

#[test]
fn inner_feedback_anti_windup_in_the_outer_variant() {
    // Outer variant, Γ̂⁻¹ clamps at 100 V (amplifier 120 V). R (an integrator, µm) passes
    // through Γ̂⁻¹: it must stop winding when Γ̂⁻¹ clamps, although u itself is below 120 V.
    // K (volts, outside Γ̂⁻¹) only stops at the amplifier limit.
    let run = |aw: bool| {
        let cfg = CompositeConfig {
            anti_windup: aw,
            hysteresis_range: (-20.0, 100.0),
            ..CompositeConfig::new(-20.0, 120.0)
        };
        let mut c: Composite<Sos, Sos, ClampedGain, StateSpace> =
            Composite::new(None, None, Some(ClampedGain(1.0, -20.0, 100.0)), None, cfg)
                .unwrap()
                .with_inner_feedback(Some(pi(0.0, 1.0)));
        for _ in 0..200 {
            c.step(50.0, 0.0);
        }
        // how long until u leaves the limit once the error reverses
        (0..1000).find(|_| c.step(0.0, 1.0) < 100.0).unwrap_or(1000)
    };
    assert!(run(true) <= 1, "{}", run(true));
    assert!(run(false) > 100);
    // with K in volts beside R, K winds only up to the amplifier limit
    let cfg = CompositeConfig {
        hysteresis_range: (-20.0, 100.0),
        ..CompositeConfig::new(-20.0, 120.0)
    };
    let mut c: Composite<Sos, Sos, ClampedGain, StateSpace> = Composite::new(
        None,
        None,
        Some(ClampedGain(1.0, -20.0, 100.0)),
        Some(pi(0.0, 0.1)),
        cfg,
    )
    .unwrap()
    .with_inner_feedback(Some(pi(0.0, 1.0)));
    for _ in 0..400 {
        c.step(50.0, 0.0);
    }
    assert_eq!(c.last_u(), 120.0);
    // R held at Γ̂⁻¹'s clamp (≈ 100), K at the rest (≈ 20): both leave their limits at once
    let steps = (0..1000).find(|_| c.step(0.0, 1.0) < 120.0).unwrap_or(1000);
    assert!(steps <= 1, "{steps}");
}
