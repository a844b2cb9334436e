//! A firmware-style control loop: the composite controller and a simulated plant built from
//! coefficients exported by Python (`pms export-coefficients`, see `coeffs/generate.py`), with
//! no heap anywhere: the Everett tables and staircases live in fixed-size arrays on the stack,
//! filters in fixed-size structs. A counting global allocator asserts that the loop allocates
//! nothing, and the trace is checked against what `pms.closed_loop` computed in Python (bit for
//! bit: same coefficients, same arithmetic).
//!
//!     cargo run -p pms-core --example firmware_loop --release
//!
//! On a microcontroller the same code runs with `pms-core` built `--no-default-features`;
//! only `main`, the allocator and the printing are host-side.
use pms_core::composite::{Composite, CompositeConfig};
use pms_core::lti::{Lti, Sos, StateSpace};
use pms_core::plant::Plant;
use pms_core::preisach::{
    default_capacity, fill_cumulative, Everett, Extremum, Interpolation, PreisachInverseOp,
    PreisachOp,
};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

#[allow(dead_code, clippy::all)]
mod coeffs {
    include!("coeffs/demo.rs");
}
#[allow(dead_code)]
mod expected {
    include!("coeffs/expected.rs");
}

// ------------------------------------------------------------------ allocation counting
struct Counting;
static ALLOCS: AtomicUsize = AtomicUsize::new(0);
thread_local! {
    // Only the thread that runs the loop is counted (a test harness allocates on its own threads).
    static COUNTED: Cell<bool> = const { Cell::new(false) };
}
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        if COUNTED.with(|c| c.get()) {
            ALLOCS.fetch_add(1, Ordering::SeqCst);
        }
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, new: usize) -> *mut u8 {
        if COUNTED.with(|c| c.get()) {
            ALLOCS.fetch_add(1, Ordering::SeqCst);
        }
        unsafe { System.realloc(p, l, new) }
    }
}
#[global_allocator]
static GLOBAL: Counting = Counting;

// ------------------------------------------------------------------ building blocks
// This example needs a controller with Γ̂ and a plant in the exported file (checked at compile time).
const _: () = assert!(coeffs::HYST_PRESENT && coeffs::PLANT_PRESENT);
// The staircase capacity Python uses (pms.Preisach), so that the memories merge identically.
const CAP: usize = default_capacity(coeffs::HYST_N);
const PCAP: usize = default_capacity(coeffs::PLANT_HYST_N);
const M: usize = (coeffs::HYST_N + 1) * (coeffs::HYST_N + 1);
const PM: usize = (coeffs::PLANT_HYST_N + 1) * (coeffs::PLANT_HYST_N + 1);

/// An exported LTI block (`None` for `KIND_NONE`).
/// One exported block; `l` is its anti-windup tracking gain (empty: none).
fn lti(
    kind: u8,
    sos: &[[f64; 6]],
    (a, b, c, d): (&[f64], &[f64], &[f64], f64),
    l: &[f64],
) -> Option<Lti> {
    match kind {
        coeffs::KIND_SOS => Some(Lti::Sos(
            Sos::new(sos).expect("exported SOS rows are valid"),
        )),
        coeffs::KIND_SS => {
            let mut f = StateSpace::new(a, b, c, d).expect("exported state space is valid");
            if !l.is_empty() {
                f.coeffs = f
                    .coeffs
                    .with_tracking(l)
                    .expect("exported tracking gain is valid");
            }
            Some(Lti::StateSpace(f))
        }
        _ => None,
    }
}

fn interp(linear: bool) -> Interpolation {
    if linear {
        Interpolation::Linear
    } else {
        Interpolation::Step
    }
}

/// The 20 Hz square 20 ↔ 60 µm of generate.py, sample k.
fn reference(k: usize) -> f64 {
    let t = k as f64 / 20_000.0;
    if libm::floor(2.0 * 20.0 * t) % 2.0 == 0.0 {
        60.0
    } else {
        20.0
    }
}

/// What one run produced.
pub struct Summary {
    /// Allocations counted during the loop.
    pub allocations: usize,
    /// RMS of r_f − y over the second half (µm).
    pub rms_settled: f64,
    /// y at every `CHECK_EVERY` samples.
    pub y_check: [f64; N_CHECK],
    /// u at the same samples.
    pub u_check: [f64; N_CHECK],
    /// min and max of u (V).
    pub u_range: (f64, f64),
    /// Whether the controller's fault flag was set.
    pub fault: bool,
}

/// Build controller and plant from the exported constants and run `N_STEPS` samples.
pub fn run() -> Summary {
    // Controller: Γ̂⁻¹ over a stack-held Everett table and staircase.
    let mut cum = [0.0; M];
    fill_cumulative(&coeffs::HYST_WEIGHTS, coeffs::HYST_N, &mut cum).expect("valid weights");
    let table = Everett::from_parts(
        &coeffs::HYST_WEIGHTS[..],
        &cum[..],
        coeffs::HYST_N,
        coeffs::HYST_U_MIN,
        coeffs::HYST_U_MAX,
        coeffs::HYST_OFFSET,
        interp(coeffs::HYST_LINEAR),
    )
    .expect("valid table");
    let gamma_hat = PreisachOp::from_parts(table, [Extremum::default(); CAP]).expect("capacity");
    let mut cfg = CompositeConfig::new(coeffs::U_MIN, coeffs::U_MAX);
    cfg.inner = coeffs::INNER;
    cfg.anti_windup = coeffs::ANTI_WINDUP;
    cfg.hysteresis_range = (coeffs::HYST_U_MIN, coeffs::HYST_U_MAX);
    use coeffs::*;
    let mut ctl = Composite::new(
        lti(
            PREFILTER_KIND,
            PREFILTER_SOS,
            (PREFILTER_A, PREFILTER_B, PREFILTER_C, PREFILTER_D),
            PREFILTER_L,
        ),
        lti(
            INVERSE_KIND,
            INVERSE_SOS,
            (INVERSE_A, INVERSE_B, INVERSE_C, INVERSE_D),
            INVERSE_L,
        ),
        Some(PreisachInverseOp::new(gamma_hat)),
        lti(
            FEEDBACK_KIND,
            FEEDBACK_SOS,
            (FEEDBACK_A, FEEDBACK_B, FEEDBACK_C, FEEDBACK_D),
            FEEDBACK_L,
        ),
        cfg,
    )
    .expect("valid limits");

    // Plant (the bench simulator).
    let mut pcum = [0.0; PM];
    fill_cumulative(&PLANT_HYST_WEIGHTS, PLANT_HYST_N, &mut pcum).expect("valid weights");
    let ptable = Everett::from_parts(
        &PLANT_HYST_WEIGHTS[..],
        &pcum[..],
        PLANT_HYST_N,
        PLANT_HYST_U_MIN,
        PLANT_HYST_U_MAX,
        PLANT_HYST_OFFSET,
        interp(PLANT_HYST_LINEAR),
    )
    .expect("valid table");
    let gamma = PreisachOp::from_parts(ptable, [Extremum::default(); PCAP]).expect("capacity");
    let linear = lti(
        PLANT_LINEAR_KIND,
        PLANT_LINEAR_SOS,
        (
            PLANT_LINEAR_A,
            PLANT_LINEAR_B,
            PLANT_LINEAR_C,
            PLANT_LINEAR_D,
        ),
        PLANT_LINEAR_L,
    )
    .expect("plant linear part");
    let mut plant = Plant::new(gamma, linear, PLANT_U_MIN, PLANT_U_MAX).expect("valid limits");
    assert!(plant.strictly_proper());

    let n = expected::N_STEPS;
    let mut y_check = [0.0; N_CHECK];
    let mut u_check = y_check;
    let (mut sq, mut u_lo, mut u_hi) = (0.0, f64::INFINITY, f64::NEG_INFINITY);

    COUNTED.with(|c| c.set(true));
    let before = ALLOCS.load(Ordering::SeqCst);
    // ---- the control loop: what an ISR would run once per sample
    for k in 0..n {
        let y = plant.output_peek(); // ADC read
        let r = reference((k + PREVIEW).min(n - 1));
        let u = ctl.step(r, y);
        plant.advance(u); // DAC write
        if k >= n / 2 {
            let e = ctl.last_reference() - y;
            sq += e * e;
        }
        if k % expected::CHECK_EVERY == 0 {
            y_check[k / expected::CHECK_EVERY] = y;
            u_check[k / expected::CHECK_EVERY] = u;
        }
        u_lo = u_lo.min(u);
        u_hi = u_hi.max(u);
    }
    // ----
    let allocations = ALLOCS.load(Ordering::SeqCst) - before;
    COUNTED.with(|c| c.set(false));
    Summary {
        allocations,
        rms_settled: libm::sqrt(sq / (n - n / 2) as f64),
        y_check,
        u_check,
        u_range: (u_lo, u_hi),
        fault: ctl.fault(),
    }
}

/// Samples checked: k = 0, CHECK_EVERY, … below N_STEPS. CHECK_EVERY does not divide the
/// reference period, so the checks fall on edges, overshoots and plateaus alike.
const N_CHECK: usize = expected::N_STEPS.div_ceil(expected::CHECK_EVERY);

/// Compare a run with the trace Python recorded; a message on the first difference.
pub fn check(s: &Summary) -> Result<(), String> {
    if s.allocations != 0 {
        return Err(format!("the loop allocated {} times", s.allocations));
    }
    if expected::Y_CHECK.len() != N_CHECK || expected::U_CHECK.len() != N_CHECK {
        return Err(format!(
            "expected.rs holds {} / {} checkpoints, the loop records {N_CHECK}",
            expected::Y_CHECK.len(),
            expected::U_CHECK.len()
        ));
    }
    // The sum of squares runs in another order than numpy's pairwise mean: equal to rounding.
    if (s.rms_settled - expected::RMS_SETTLED).abs() > 1e-9 * expected::RMS_SETTLED {
        return Err(format!(
            "settled RMS {:e}, Python gave {:e}",
            s.rms_settled,
            expected::RMS_SETTLED
        ));
    }
    for (k, (got, want)) in s.y_check.iter().zip(expected::Y_CHECK).enumerate() {
        if got.to_bits() != want.to_bits() {
            return Err(format!(
                "y[{}] = {got:e}, Python gave {want:e}",
                k * expected::CHECK_EVERY
            ));
        }
    }
    for (k, (got, want)) in s.u_check.iter().zip(expected::U_CHECK).enumerate() {
        if got.to_bits() != want.to_bits() {
            return Err(format!(
                "u[{}] = {got:e}, Python gave {want:e}",
                k * expected::CHECK_EVERY
            ));
        }
    }
    if !(s.u_range.0 >= coeffs::U_MIN && s.u_range.1 <= coeffs::U_MAX) {
        return Err(format!("u left the amplifier range: {:?}", s.u_range));
    }
    Ok(())
}

#[allow(dead_code)]
fn main() {
    let s = run();
    println!(
        "{} steps, {} allocations in the loop, settled RMS error {:.4} µm (Python: {:.4}), \
         u in [{:.2}, {:.2}] V, fault = {}",
        expected::N_STEPS,
        s.allocations,
        s.rms_settled,
        expected::RMS_SETTLED,
        s.u_range.0,
        s.u_range.1,
        s.fault
    );
    match check(&s) {
        Ok(()) => println!("trace identical to pms.closed_loop (bit for bit)"),
        Err(e) => {
            eprintln!("mismatch: {e}");
            std::process::exit(1);
        }
    }
}
