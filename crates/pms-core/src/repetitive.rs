//! Repetitive control: the trial-domain learning of `pms.learn`, done once per period inside the
//! loop, as a reference modifier in front of the composite controller.
//!
//! ```text
//! r_cmd[j] = r[j] + c[j]          c[j] lives in a table indexed by the phase j mod N
//! s[i]     = c[i] + γ · e[i + ℓ]  e = target − y_meas (ℓ: phase lead of L, in samples)
//! c[j]     = (1 − a)·c[j − N] + a · Σ_{m=−M..M} q[|m|] · s[j − N + m]
//!                                  for j ≥ N (the first period plays the table)
//! ```
//!
//! a ∈ (0, 1] is the relaxation weight (1 until the guard halves it): the fixed point
//! c = Q(c + γ e) does not depend on it, so halving it slows the learning without moving
//! what it converges to (halving γ inside a leaky Q would).
//!
//! N (samples per period) is fixed at construction; `q` is a symmetric (zero-phase) FIR, the
//! robustness filter Q, given by its half `q[0..=M]`; L is γ·z^ℓ. Every table entry is
//! refreshed once per period, from the previous period's table and errors, just before it is
//! used: the cost is spread over the period (2M + 1 multiply-adds per step) instead of an
//! O(N·M) update at the period boundary, so the step latency stays flat.
//!
//! The controller sees the command `ahead` samples before the error of that sample is measured
//! (the composite's preview), so [`Repetitive::step`] takes the error of the command index k
//! and returns the correction of the command index k + 1 + `ahead` (the next one the loop
//! reads). Causality needs `ahead + M + ℓ + 1 ≤ N` (checked at construction).
//!
//! Storage: the table (N) and the ring of s (N + M + 1) are borrowed from the caller
//! ([`Repetitive::new`]: any `AsMut<[f64]>`, e.g. `[f64; 100]` or a `static mut` buffer in
//! firmware), or owned ([`Repetitive::owned`], with `alloc`). The step never allocates.
//!
//! Robustness: a non-finite error is not learned (s[i] = c[i]); the correction is clamped to
//! ±`c_max`. With Σ|q| ≤ 1 and zero error the table never grows.
//!
//! Guard (as the trial-domain learning's): the mean square of the errors of each period of
//! commands (command indices pN … pN + N − 1, all N errors finite) is its score. The table a
//! period ran is kept when its score is the best so far (a copy of N values, taken just before
//! the table's first entry is refreshed for the next period). A period scoring more than
//! `guard`² × the best (its RMS more than `guard` × the best RMS) halves the relaxation weight a
//! and puts the best table back: over the next period the commands go from the correction
//! being played to the best table by a raised-cosine ramp (a step in the command would kick
//! the loop), the period after runs the best table as it is, and learning resumes from its
//! errors, its weight faded in over one period (0 → a, raised cosine; also in the first
//! period learned). Neither switch steps the command: the entries refreshed just before a trip
//! carry the increment γ·Q·e of the errors that tripped it, and the first entry refreshed after
//! a hold would carry one too; through Ĝ⁻¹F such a step is volts (two_modes_disturbed's
//! output step: 0.09 µm → ±250 V, the loop saturated and diverged, 0.03 → 2.3 µm). That
//! period's score becomes the best table's: a best measured during a decaying start-up
//! transient is stale, and what the table gives now is what later periods are compared with. Storage: the
//! `memory` (2N: the candidate and the best table), borrowed or owned like the others. The
//! copies cost O(N) in one step per period (≈ 100 ns for N = 100), never an allocation.
use crate::composite::{ClosedLoopError, Composite, LoopBuffers};
use crate::lti::Lookahead;
use crate::plant::Plant;
use crate::Process;

/// The fixed parameters of a repetitive controller (the filter taps live in the storage).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RepetitiveConfig {
    /// Samples per period N.
    pub period: usize,
    /// Learning gain γ (0 < γ ≤ 2 for a useful loop; any finite value accepted).
    pub gain: f64,
    /// Phase lead ℓ of L (samples).
    pub lead: usize,
    /// Samples the correction is produced ahead of the error (the composite's preview).
    pub ahead: usize,
    /// Correction bound (µm): |c| ≤ c_max.
    pub c_max: f64,
    /// Guard ratio (≥ 1; `f64::INFINITY` turns the guard off): a period whose error RMS is more
    /// than `guard` × the best period's puts the best table back and halves the relaxation
    /// weight.
    pub guard: f64,
}

/// Why a repetitive controller could not be built.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RepetitiveError {
    /// N = 0.
    Period,
    /// The table is not N long, the ring not N + M + 1 or the memory not 2N.
    Storage,
    /// ahead + M + lead + 1 > N: the update would need errors not measured yet.
    Causality,
    /// A tap, the gain or c_max is not finite (or c_max < 0), guard is NaN or < 1, or there are
    /// no taps.
    Coefficient,
}

impl core::fmt::Display for RepetitiveError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            RepetitiveError::Period => "the period must be at least one sample",
            RepetitiveError::Storage => {
                "the table must be N long, the ring N + M + 1 and the memory 2N"
            }
            RepetitiveError::Causality => "ahead + M + lead + 1 must not exceed the period N",
            RepetitiveError::Coefficient => {
                "taps (at least one), gain and c_max must be finite, c_max >= 0, guard >= 1"
            }
        })
    }
}

/// A repetitive controller over caller storage: `Q` the taps q[0..=M], `T` the table (N),
/// `S` the ring of s (N + M + 1), `B` the guard's memory (2N: candidate, best table).
#[derive(Clone, Debug)]
pub struct Repetitive<Q, T, S, B> {
    cfg: RepetitiveConfig,
    taps: Q,
    table: T,
    ring: S,
    memory: B,
    /// Command index of the next error passed to `step`.
    k: usize,
    /// Commands j < hold play the table as it is (the first period, a period after a trip).
    hold: usize,
    /// The relaxation weight a (1, halved at each guard trip).
    scale: f64,
    /// Σe² and the number of finite errors of the period being scored.
    acc: f64,
    count: usize,
    /// The best period's mean square error (INFINITY: none yet) and whether memory holds it.
    best: f64,
    /// Periods whose score tripped the guard since the last reset.
    trips: usize,
    /// After a trip: 2 (the ramp's period, not scored), 1 (the next re-measures the best
    /// table), 0.
    rescore: u8,
    /// The command index where the ramp back to the best table starts (the last trip).
    back_from: usize,
    /// The correction returned by the last step (what the loop is playing).
    last_c: f64,
    /// At the last trip: the played correction minus the table entry the ramp starts from
    /// (faded out with the ramp, so the command does not jump).
    back_offset: f64,
}

/// The owned (Vec-backed) form.
#[cfg(feature = "alloc")]
pub type RepetitiveOwned = Repetitive<
    alloc::vec::Vec<f64>,
    alloc::vec::Vec<f64>,
    alloc::vec::Vec<f64>,
    alloc::vec::Vec<f64>,
>;

#[cfg(feature = "alloc")]
impl RepetitiveOwned {
    /// Owned storage; `table` gives the initial correction (None: zeros).
    pub fn owned(
        cfg: RepetitiveConfig,
        taps: &[f64],
        table: Option<&[f64]>,
    ) -> Result<Self, RepetitiveError> {
        use alloc::vec;
        if cfg.period == 0 {
            return Err(RepetitiveError::Period);
        }
        let t = match table {
            Some(t) if t.len() != cfg.period => return Err(RepetitiveError::Storage),
            Some(t) => t.to_vec(),
            None => vec![0.0; cfg.period],
        };
        let ring = vec![0.0; cfg.period + taps.len()];
        let memory = vec![0.0; 2 * cfg.period];
        Repetitive::new(cfg, taps.to_vec(), t, ring, memory)
    }
}

impl<Q, T, S, B> Repetitive<Q, T, S, B>
where
    Q: AsRef<[f64]>,
    T: AsRef<[f64]> + AsMut<[f64]>,
    S: AsRef<[f64]> + AsMut<[f64]>,
    B: AsRef<[f64]> + AsMut<[f64]>,
{
    /// Build over caller storage: `taps` = q[0..=M] (the half of the symmetric FIR),
    /// `table` (N, its contents are the initial correction), `ring` (N + M + 1) and `memory`
    /// (2N; contents of both ignored).
    pub fn new(
        cfg: RepetitiveConfig,
        taps: Q,
        table: T,
        ring: S,
        memory: B,
    ) -> Result<Self, RepetitiveError> {
        let n = cfg.period;
        if n == 0 {
            return Err(RepetitiveError::Period);
        }
        let q = taps.as_ref();
        if q.is_empty()
            || !q.iter().all(|v| v.is_finite())
            || !cfg.gain.is_finite()
            || !cfg.c_max.is_finite()
            || cfg.c_max < 0.0
            || cfg.guard.is_nan()
            || cfg.guard < 1.0
            || !table.as_ref().iter().all(|v| v.is_finite())
        {
            return Err(RepetitiveError::Coefficient);
        }
        let m = q.len() - 1;
        if table.as_ref().len() != n
            || ring.as_ref().len() != n + m + 1
            || memory.as_ref().len() != 2 * n
        {
            return Err(RepetitiveError::Storage);
        }
        if cfg.ahead + m + cfg.lead + 1 > n {
            return Err(RepetitiveError::Causality);
        }
        let mut rc = Repetitive {
            cfg,
            taps,
            table,
            ring,
            memory,
            k: 0,
            hold: n,
            scale: 1.0,
            acc: 0.0,
            count: 0,
            best: f64::INFINITY,
            trips: 0,
            rescore: 0,
            back_from: 0,
            last_c: 0.0,
            back_offset: 0.0,
        };
        rc.reset();
        Ok(rc)
    }

    /// The configuration.
    pub fn config(&self) -> &RepetitiveConfig {
        &self.cfg
    }
    /// The taps q[0..=M].
    pub fn taps(&self) -> &[f64] {
        self.taps.as_ref()
    }
    /// The correction table, indexed by phase (µm).
    pub fn table(&self) -> &[f64] {
        self.table.as_ref()
    }
    /// Errors learned so far (command index of the next `step`).
    pub fn samples(&self) -> usize {
        self.k
    }
    /// The relaxation weight a in use: 1, halved at each guard trip since the last reset.
    pub fn weight(&self) -> f64 {
        self.scale
    }
    /// Periods that tripped the guard since the last reset.
    pub fn trips(&self) -> usize {
        self.trips
    }
    /// RMS of the best period's errors since the last reset (INFINITY before one is scored).
    pub fn best_rms(&self) -> f64 {
        libm::sqrt(self.best)
    }

    /// Forget the history, keep the table (the next step starts a new first period that plays
    /// the table as it is). The guard forgets its best period and resets the weight to 1.
    /// Call it when the loop restarts at phase 0.
    pub fn reset(&mut self) {
        self.fill_ring(0);
        self.k = 0;
        self.hold = self.cfg.period;
        self.scale = 1.0;
        self.acc = 0.0;
        self.count = 0;
        self.best = f64::INFINITY;
        self.trips = 0;
        self.rescore = 0;
        self.back_from = 0;
        self.last_c = 0.0;
        self.back_offset = 0.0;
    }

    /// Set s of every ring slot to the table: slot i % len holds s[i] for the len indices
    /// i < `next` (the next to be written), as if no error had been learned there.
    fn fill_ring(&mut self, next: usize) {
        let n = self.cfg.period;
        let len = self.ring.as_ref().len();
        let (table, ring) = (self.table.as_ref(), self.ring.as_mut());
        // before the start: s of the "period before" is the table itself (no error learned)
        let next = next as isize;
        for (slot, v) in ring.iter_mut().enumerate() {
            // the index i < next with i ≡ slot (mod len), in [next − len, next)
            let i = next - 1 - (next - 1 - slot as isize).rem_euclid(len as isize);
            *v = table[i.rem_euclid(n as isize) as usize];
        }
    }

    /// Replace the table (N values, finite) and reset the history.
    pub fn set_table(&mut self, values: &[f64]) -> Result<(), RepetitiveError> {
        if values.len() != self.cfg.period {
            return Err(RepetitiveError::Storage);
        }
        if !values.iter().all(|v| v.is_finite()) {
            return Err(RepetitiveError::Coefficient);
        }
        self.table.as_mut().copy_from_slice(values);
        self.reset();
        Ok(())
    }

    /// The correction the loop uses at command index j before any step is taken for it
    /// (j < ahead at the start: the table as it is).
    pub fn initial(&self, j: usize) -> f64 {
        self.table.as_ref()[j % self.cfg.period]
    }

    /// Learn the error `e` of command index k (the k-th call) and return the correction of
    /// command index k + 1 + ahead, the next the loop reads (µm, |c| ≤ c_max). A non-finite e
    /// is neither learned nor scored.
    #[inline]
    pub fn step(&mut self, e: f64) -> f64 {
        let RepetitiveConfig {
            period: n,
            gain,
            lead,
            ahead,
            c_max,
            guard,
        } = self.cfg;
        let k = self.k;
        let len = self.ring.as_ref().len();
        // s[i] = c[i] + γ e[i + ℓ], i = k − ℓ: c[i] is still in the table (N ≥ ℓ + ahead + 1).
        if k >= lead {
            let i = k - lead;
            let c_i = self.table.as_ref()[i % n];
            let s = if e.is_finite() { c_i + gain * e } else { c_i };
            self.ring.as_mut()[i % len] = s;
        }
        let j = k + 1 + ahead;
        if guard.is_finite() {
            if j % n == 0 {
                // the table now holds exactly c[j − N .. j): the period of commands whose errors
                // end at k' = j − 1 (≥ k, as ahead ≥ 0) is about to be scored; keep it
                let (table, memory) = (self.table.as_ref(), self.memory.as_mut());
                memory[..n].copy_from_slice(table);
            }
            if e.is_finite() {
                self.acc += e * e;
                self.count += 1;
            }
            if (k + 1) % n == 0 {
                // the end of a period of commands: score it when all N errors were measured
                if self.count == n {
                    let score = self.acc / n as f64;
                    if self.rescore == 2 {
                        self.rescore = 1; // the period of the ramp back: not scored
                    } else if self.rescore == 1 {
                        // the second period after a trip ran the best table again: what it
                        // scores now is its score (a best measured during a decaying start-up
                        // transient is not held against the tables that come after it)
                        self.rescore = 0;
                        self.best = score;
                        let memory = self.memory.as_mut();
                        let (cand, best) = memory.split_at_mut(n);
                        best.copy_from_slice(cand);
                    } else if score < self.best {
                        self.best = score;
                        let memory = self.memory.as_mut();
                        let (cand, best) = memory.split_at_mut(n);
                        best.copy_from_slice(cand);
                    } else if score > guard * guard * self.best {
                        // worse: back to the best table (a raised-cosine ramp over one period:
                        // a step in the command would kick the loop), half the weight, two
                        // periods unrefreshed
                        self.scale *= 0.5;
                        self.hold = j + 2 * n;
                        self.back_from = j;
                        self.trips += 1;
                        self.rescore = 2;
                        // the ramp starts from the correction being played: the table entry
                        // at j still holds c[j − N] while c[j − 1] was refreshed from the
                        // errors that tripped the guard (a jump of γ·Q·e, volts through Ĝ⁻¹F)
                        self.back_offset = self.last_c - self.table.as_ref()[j % n];
                        // s over the period just run: its table (its errors are not learned)
                        self.fill_ring(k + 1 - lead.min(k + 1));
                    }
                }
                self.acc = 0.0;
                self.count = 0;
            }
        }
        // c[j], j = k + 1 + ahead: the first period (and one after a trip) plays the table,
        // later ones filter s.
        let c = if j < self.hold {
            if self.trips > 0 && j >= self.back_from {
                // back to the best table: c = best + w·(c one period ago − best), w 1 → 0
                let x = (j - self.back_from) as f64 / n as f64;
                let w = if x < 1.0 {
                    0.5 + 0.5 * libm::cos(core::f64::consts::PI * x)
                } else {
                    0.0
                };
                let b = self.memory.as_ref()[n + j % n];
                let d = self.back_offset;
                let slot = &mut self.table.as_mut()[j % n];
                *slot = (b + w * (*slot + d - b)).clamp(-c_max, c_max);
                *slot
            } else {
                self.table.as_ref()[j % n]
            }
        } else {
            let q = self.taps.as_ref();
            let ring = self.ring.as_ref();
            let base = j - n; // s[j − N + m], m ∈ [−M, M]; indices < 0 live at the ring's end
            let at = |idx: isize| ring[idx.rem_euclid(len as isize) as usize];
            let mut acc = q[0] * at(base as isize);
            for (m, qm) in q.iter().enumerate().skip(1) {
                acc += qm * (at(base as isize - m as isize) + at(base as isize + m as isize));
            }
            // learning fades in over the period after a hold (the first period, the one after a
            // trip): the first refreshed entry would otherwise differ from the held one before
            // it by one period's increment γ·Q·e, a step in the command
            let x = (j - self.hold) as f64 / n as f64;
            let a = if x < 1.0 {
                self.scale * (0.5 - 0.5 * libm::cos(core::f64::consts::PI * x))
            } else {
                self.scale
            };
            let slot = &mut self.table.as_mut()[j % n];
            let c = if a < 1.0 {
                (*slot + a * (acc - *slot)).clamp(-c_max, c_max)
            } else {
                acc.clamp(-c_max, c_max)
            };
            *slot = c;
            c
        };
        self.k = k + 1;
        self.last_c = c;
        c
    }
}

impl<Q, T, S, B> Process<f64> for Repetitive<Q, T, S, B>
where
    Q: AsRef<[f64]>,
    T: AsRef<[f64]> + AsMut<[f64]>,
    S: AsRef<[f64]> + AsMut<[f64]>,
    B: AsRef<[f64]> + AsMut<[f64]>,
{
    /// `e[k] → c[k + 1 + ahead]`, see [`Repetitive::step`].
    #[inline]
    fn process(&mut self, e: f64) -> f64 {
        self.step(e)
    }
}

/// The reference side of [`closed_loop_repetitive`].
pub struct RepetitiveReference<'a> {
    /// Reference r (µm), the run's length n.
    pub r: &'a [f64],
    /// What y should follow (µm; r for a sine, F r for a square), at least n long.
    pub target: &'a [f64],
    /// The command is clamped to [lo, hi] (the travel).
    pub limits: (f64, f64),
    /// Errors before this sample are not learned nor scored by the guard (the start-up from
    /// rest): e = NaN is passed.
    pub learn_from: usize,
}

/// [`crate::composite::closed_loop`] with the repetitive reference modifier: at each k the
/// controller sees y[k] + noise[k] and r_cmd[k + preview] = clamp(r + c)[k + preview] (the last
/// r repeated at the end), and the repetitive controller learns e[k] = target[k] − (y[k] +
/// noise[k]) from `learn_from` on. `rc.config().ahead` must equal `preview` and the loop starts at phase 0 (the
/// controller's history is reset, its table kept). `out.r_f` receives the filtered command;
/// `correction` (n long) receives c[k] as applied.
#[allow(clippy::too_many_arguments)] // the closed_loop arguments plus the controller and its trace
pub fn closed_loop_repetitive<PH, PL, F, G, H, K, Q, T, S, B>(
    plant: &mut Plant<PH, PL>,
    controller: &mut Composite<F, G, H, K>,
    rc: &mut Repetitive<Q, T, S, B>,
    reference: RepetitiveReference<'_>,
    noise: &[f64],
    preview: usize,
    out: LoopBuffers<'_>,
    correction: &mut [f64],
) -> Result<(), RepetitiveLoopError>
where
    PH: Process<f64>,
    PL: Lookahead,
    F: Process<f64>,
    G: Process<f64>,
    H: Process<f64>,
    K: Lookahead,
    Q: AsRef<[f64]>,
    T: AsRef<[f64]> + AsMut<[f64]>,
    S: AsRef<[f64]> + AsMut<[f64]>,
    B: AsRef<[f64]> + AsMut<[f64]>,
{
    let RepetitiveReference {
        r,
        target,
        limits,
        learn_from,
    } = reference;
    let n = r.len();
    if !plant.strictly_proper() {
        return Err(RepetitiveLoopError::Loop(
            ClosedLoopError::NotStrictlyProper,
        ));
    }
    if noise.len() < n
        || target.len() < n
        || out.y.len() < n
        || out.u.len() < n
        || out.r_f.len() < n
        || correction.len() < n
    {
        return Err(RepetitiveLoopError::Loop(ClosedLoopError::Length));
    }
    if rc.config().ahead != preview {
        return Err(RepetitiveLoopError::Ahead);
    }
    if n == 0 {
        return Ok(());
    }
    rc.reset();
    let (lo, hi) = limits;
    // The correction of the sample the controller reads next (index k + preview).
    let mut c_next = rc.initial(preview);
    // lead-in as in composite::closed_loop: the command's first `preview` samples before k = 0
    for (j, &r_j) in r.iter().enumerate().take(preview.min(n)) {
        let y = plant.output_peek();
        plant.advance(controller.step((r_j + rc.initial(j)).clamp(lo, hi), y));
    }
    for k in 0..n {
        let y = plant.output_peek();
        let y_meas = y + noise[k];
        let j = k + preview;
        let r_ahead = if j < n { r[j] } else { r[n - 1] };
        let r_cmd = (r_ahead + c_next).clamp(lo, hi);
        let u = controller.step(r_cmd, y_meas);
        plant.advance(u);
        out.y[k] = y;
        out.u[k] = u;
        out.r_f[k] = controller.last_reference();
        if k < preview {
            correction[k] = rc.initial(k);
        }
        if j < n {
            correction[j] = c_next;
        }
        // before learn_from the error is neither learned nor scored (NaN)
        c_next = rc.step(if k < learn_from {
            f64::NAN
        } else {
            target[k] - y_meas
        });
    }
    Ok(())
}

/// Why [`closed_loop_repetitive`] refused to run (nothing written).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RepetitiveLoopError {
    /// As [`crate::composite::closed_loop`] (D ≠ 0, or a buffer shorter than r).
    Loop(ClosedLoopError),
    /// The repetitive controller's `ahead` is not the loop's preview.
    Ahead,
}

impl core::fmt::Display for RepetitiveLoopError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            RepetitiveLoopError::Loop(e) => e.fmt(f),
            RepetitiveLoopError::Ahead => {
                f.write_str("the repetitive controller's ahead must equal the preview")
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn cfg(n: usize, gain: f64, lead: usize, ahead: usize) -> RepetitiveConfig {
        RepetitiveConfig {
            period: n,
            gain,
            lead,
            ahead,
            c_max: 100.0,
            guard: f64::INFINITY,
        }
    }

    #[test]
    fn learns_a_constant_plant_per_phase() {
        // y = c (identity plant, no delay): e = d − c converges to 0 with γ = 0.5, Q = 1.
        let n = 8;
        let mut table = [0.0; 8];
        let mut ring = [0.0; 9];
        let mut memory = [0.0; 16];
        let taps = [1.0];
        let mut c0 = cfg(n, 0.5, 0, 0);
        c0.guard = 1.3; // converging: the guard never trips
        let mut rc = Repetitive::new(
            c0,
            &taps[..],
            &mut table[..],
            &mut ring[..],
            &mut memory[..],
        )
        .unwrap();
        let d: [f64; 8] = [1.0, -2.0, 0.5, 3.0, 0.0, -1.0, 2.5, 0.25];
        let mut c = rc.initial(0);
        let mut last = 0.0;
        for k in 0..(40 * n) {
            let e = d[k % n] - c;
            last = e;
            c = rc.step(e);
        }
        assert!(last.abs() < 1e-9, "{last}");
        for (t, want) in rc.table().iter().zip(d) {
            assert!((t - want).abs() < 1e-9);
        }
        assert_eq!(rc.trips(), 0);
        assert!(rc.best_rms() < 1e-9);
    }

    /// y = −c (the learning diverges: e = d + c grows by 1 + γ per period): without the guard
    /// the table runs off to c_max; with it the first worse period puts the best table (the
    /// initial one) back and halves the weight, until the steps are too small to matter.
    #[test]
    fn guard_restores_the_best_table_when_learning_diverges() {
        let n = 8;
        let d: [f64; 8] = [1.0, -2.0, 0.5, 3.0, 0.0, -1.0, 2.5, 0.25];
        let run = |guard: f64| {
            let mut c0 = cfg(n, 0.5, 0, 0);
            c0.guard = guard;
            let mut rc = RepetitiveOwned::owned(c0, &[1.0], None).unwrap();
            let mut c = rc.initial(0);
            let mut worst = 0.0f64;
            for k in 0..(60 * n) {
                let e = d[k % n] + c;
                worst = worst.max(e.abs());
                c = rc.step(e);
            }
            (rc, worst)
        };
        let (free, worst_free) = run(f64::INFINITY);
        assert!(worst_free > 50.0, "{worst_free}");
        assert!(free.table().iter().any(|v| v.abs() >= 100.0 - 1e-12));
        let (guarded, worst) = run(1.3);
        assert!(guarded.trips() >= 3, "{}", guarded.trips());
        assert!(guarded.weight() < 1.0 / 4.0);
        // a period is at most guard × the best RMS, and the next grows by at most 1 + γ before
        // the trip: |e| ≤ max|d| · guard · (1 + γ) (measured 4.69, against 50+ unguarded)
        assert!(worst <= 3.0 * 1.3 * 1.5 + 1e-9, "{worst}");
        let rms_d = libm::sqrt(d.iter().map(|v| v * v).sum::<f64>() / n as f64);
        assert!((guarded.best_rms() - rms_d).abs() < 1e-12);
    }

    /// A guard trip at phase 0 with ahead > 0: the best table is the one the best period ran
    /// (taken before its first entry was refreshed), so after the trip the loop replays it.
    #[test]
    fn guard_keeps_the_table_the_best_period_ran() {
        let n = 10;
        let mut c0 = cfg(n, 1.0, 0, 3);
        c0.guard = 1.5;
        let t0: [f64; 10] = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0];
        let mut rc = RepetitiveOwned::owned(c0, &[1.0], Some(&t0)).unwrap();
        // period 0: small errors (its table t0 is the best); period 1: large ones (trip)
        for k in 0..n {
            rc.step(0.01 * (k as f64 + 1.0));
        }
        assert!((rc.best_rms() - libm::sqrt(0.0001 * 38.5)).abs() < 1e-12);
        for _ in 0..n {
            rc.step(5.0);
        }
        assert_eq!(rc.trips(), 1);
        assert!((rc.weight() - 0.5).abs() < 1e-15);
        // a ramp back over one period, then t0 as it is for one period
        for _ in 0..n {
            rc.step(0.0);
        }
        let mut after = [0.0; 10];
        for a in after.iter_mut() {
            *a = rc.step(0.0);
        }
        for (i, a) in after.iter().enumerate() {
            // the i-th step of the second period returns c of phase (30 + 3 + 1 + i) mod 10
            assert!((*a - t0[(34 + i) % n]).abs() < 1e-12, "{i}: {a}");
        }
        for (t, want) in rc.table().iter().zip(t0) {
            assert!((t - want).abs() < 1e-12);
        }
    }

    /// The guard's switches do not step the command: at a trip the ramp starts from the
    /// correction being played (the table entry there is one period older than the entries just
    /// refreshed from the errors that tripped it), and the learning fades in after a hold, so
    /// the first refreshed entry is the held one. Before, both jumped by one period's increment
    /// γ·Q·e (the output step of two_modes_disturbed: 0.09 µm, hundreds of volts through Ĝ⁻¹F).
    #[test]
    fn guard_switches_do_not_step_the_command() {
        let n = 10;
        let mut c0 = cfg(n, 1.0, 0, 3);
        c0.guard = 1.5;
        let mut rc = RepetitiveOwned::owned(c0, &[1.0], None).unwrap();
        let mut prev = rc.initial(3);
        let (mut at_trip, mut at_resume) = (None, None);
        for k in 0..(8 * n) {
            // small errors, one large period of commands (3: the trip), then small again
            let e = if (3 * n..4 * n).contains(&k) {
                5.0
            } else {
                0.01
            };
            let trips = rc.trips();
            let c = rc.step(e);
            let j = k + 1 + 3;
            if rc.trips() > trips {
                at_trip = Some((prev, c));
            }
            if rc.trips() == 1 && j == rc.hold {
                // the first entry refreshed after the hold: the held (best) table's entry
                at_resume = Some((rc.memory[n + j % n], c));
            }
            prev = c;
        }
        assert_eq!(rc.trips(), 1);
        let (before, after) = at_trip.unwrap();
        assert!(before > 4.0, "{before}"); // the refreshed entries had learned e = 5
        assert_eq!(after, before);
        let (held, first) = at_resume.unwrap();
        assert!((first - held).abs() < 1e-12, "{first} vs {held}");
    }

    #[test]
    fn rejects_bad_storage_and_causality() {
        let taps = [0.5, 0.25];
        let e = Repetitive::new(cfg(4, 1.0, 2, 2), &taps[..], [0.0; 4], [0.0; 6], [0.0; 8]);
        assert_eq!(e.unwrap_err(), RepetitiveError::Causality);
        let e = Repetitive::new(cfg(4, 1.0, 0, 0), &taps[..], [0.0; 3], [0.0; 6], [0.0; 8]);
        assert_eq!(e.unwrap_err(), RepetitiveError::Storage);
        let e = Repetitive::new(cfg(4, 1.0, 0, 0), &taps[..], [0.0; 4], [0.0; 6], [0.0; 7]);
        assert_eq!(e.unwrap_err(), RepetitiveError::Storage);
        let e = Repetitive::new(
            cfg(4, f64::NAN, 0, 0),
            &taps[..],
            [0.0; 4],
            [0.0; 6],
            [0.0; 8],
        );
        assert_eq!(e.unwrap_err(), RepetitiveError::Coefficient);
        for guard in [f64::NAN, 0.99] {
            let mut c = cfg(4, 1.0, 0, 0);
            c.guard = guard;
            let e = Repetitive::new(c, &taps[..], [0.0; 4], [0.0; 6], [0.0; 8]);
            assert_eq!(e.unwrap_err(), RepetitiveError::Coefficient);
        }
        let e = Repetitive::new(cfg(0, 1.0, 0, 0), &taps[..], [0.0; 0], [0.0; 2], [0.0; 0]);
        assert_eq!(e.unwrap_err(), RepetitiveError::Period);
    }

    #[cfg(feature = "alloc")]
    #[test]
    fn owned_matches_borrowed() {
        let taps = [0.5, 0.25];
        let mut c = cfg(10, 0.7, 1, 3);
        c.guard = 1.2;
        let mut a = RepetitiveOwned::owned(c, &taps, None).unwrap();
        let mut b = Repetitive::new(c, taps, [0.0; 10], [0.0; 12], [0.0; 20]).unwrap();
        for k in 0..300 {
            let e = libm::sin(k as f64 * 0.3) * (1.0 + 0.01 * k as f64);
            assert_eq!(a.step(e), b.step(e));
        }
    }

    proptest! {
        /// Zero error: with Q = 1 the table is unchanged; with Σ|q| ≤ 1 it never grows.
        #[test]
        fn zero_error_keeps_table(
            n in 4usize..40,
            table in proptest::collection::vec(-5.0f64..5.0, 40),
            w in proptest::collection::vec(0.0f64..1.0, 1..4),
            periods in 1usize..6,
        ) {
            let t0 = &table[..n];
            let m = (w.len() - 1).min(n - 1);
            let w = &w[..=m];
            let total: f64 = w[0] + 2.0 * w[1..].iter().sum::<f64>();
            let taps: Vec<f64> = w.iter().map(|v| v / total.max(1e-12)).collect();
            let mut ident = RepetitiveOwned::owned(cfg(n, 1.0, 0, 0), &[1.0], Some(t0)).unwrap();
            let mut smooth = RepetitiveOwned::owned(cfg(n, 1.0, 0, 0), &taps, Some(t0)).unwrap();
            let peak0 = t0.iter().fold(0.0f64, |a, v| a.max(v.abs()));
            for _ in 0..(periods * n) {
                ident.step(0.0);
                let c = smooth.step(0.0);
                prop_assert!(c.abs() <= peak0 + 1e-12);
            }
            prop_assert_eq!(ident.table(), t0);
        }

        /// Any error, NaN included: the correction stays finite and within ±c_max.
        #[test]
        fn bounded(
            errs in proptest::collection::vec(prop_oneof![-1e3f64..1e3, Just(f64::NAN)], 1..400),
            gain in 0.0f64..2.0,
            guard in prop_oneof![Just(f64::INFINITY), 1.0f64..3.0],
        ) {
            let mut rc = RepetitiveOwned::owned(
                RepetitiveConfig { period: 17, gain, lead: 2, ahead: 5, c_max: 3.0, guard },
                &[0.4, 0.2, 0.1],
                None,
            ).unwrap();
            for e in errs {
                let c = rc.step(e);
                prop_assert!(c.is_finite() && c.abs() <= 3.0);
            }
        }
    }
}
