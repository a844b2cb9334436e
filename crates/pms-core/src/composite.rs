//! The composite controller of the paper (Fig. 10), one sample at a time, and the closed loop.
//!
//! ```text
//! r ──F──────────────▶ r_f ──(+)── e = r_f − y ──K──▶ u_fb
//! r ──Ĝ⁻¹F──▶ v_ff                 −y
//! outer (default): u = sat[u_min,u_max]( Γ̂⁻¹(v_ff + R(e)) + K(e) )   K in volts, R in µm
//! inner:           u = sat[u_min,u_max]( Γ̂⁻¹(v_ff + K(e) + R(e)) )   K and R in µm
//! ```
//!
//! R is an optional second feedback on the same error (see
//! [`Composite::with_inner_feedback`]); it always adds into Γ̂⁻¹'s µm target, so in the outer
//! variant the paper's K stays in volts while R (e.g. resonant terms that reject output tones)
//! acts through the hysteresis inverse, which undoes Γ's local slope. Without R the two lines
//! are the paper's and the inner variant.
//!
//! Missing blocks: no F → r_f = r; no Ĝ⁻¹F → v_ff = r_f when a Γ̂⁻¹ is given (static hysteresis
//! compensation), else no feed-forward at all (v_ff = 0, u = sat(K e)); no Γ̂⁻¹ → the feed-forward
//! signal is taken as volts as it is (a linear inverse that already includes 1/k_h); no K →
//! feed-forward only.
//!
//! **Anti-windup: conditional integration, generalised to any LTI K.** When u is at or beyond a
//! limit, K's state update is tried and kept only if it does not move K's output further into
//! that limit (judged from K's next output for the same error, so the test needs no knowledge of
//! K's structure or the sign of its gain); otherwise the saved state is restored and K holds
//! still for that sample. For an integrator or PI this is classic conditional integration; for a
//! general H∞ controller it freezes the modes only while they would wind up, and recovery after
//! saturation starts from a state that still matches the last unsaturated operation. R is
//! treated the same way, on its own output; since R passes through Γ̂⁻¹, Γ̂⁻¹ clamping at its
//! range counts as saturation for R in both variants. A back-calculation scheme needs a
//! tracking gain per controller: a state-space K that carries one ([`Lookahead::track`], chosen
//! by the Python side from a Riccati equation) is tracked instead in the outer variant,
//! x⁺ = A x + B e + L (u − u_wanted), which does not freeze an oscillating mode mid-swing as
//! conditional integration can.
//!
//! **Fault state.** A non-finite r or y returns the last safe u without touching any state and
//! latches [`Composite::fault`]; control resumes with the next finite sample (a one-sample sensor
//! glitch must not freeze the stage), but the flag stays set until [`Composite::reset`]. If the
//! computed u itself is non-finite (overflow inside a block) the last safe u is also held and the
//! flag set. u is never outside [u_min, u_max] and never NaN.
//!
//! **Internal-model channel** (optional, [`Composite::with_observer`], needs the `alloc`
//! feature): a model Ĝ (delay included, strictly proper) runs on what was applied,
//! v = Γ̂(u) (Γ̂ a forward Preisach model stepped on the clipped u, or u itself without Γ̂⁻¹),
//! ŷ = Ĝ v, and the estimated output disturbance d̂ = y − ŷ goes through Q ≈ Ĝ⁻¹F_d (a
//! causal stable inversion with its own smoothing F_d); c = Q d̂ is subtracted beside v_ff,
//! inside Γ̂⁻¹ like R (into the feed-forward signal without Γ̂⁻¹). On an exact model an output
//! disturbance d then leaves S_K · (1 − Ĝ Q) · d, the two sensitivities in series. Since Ĝ
//! sees the clipped u, d̂ stays the true disturbance while u is saturated (no windup). A
//! non-finite r or y still advances Ĝ (and Γ̂) with the held u, which the stage receives, so
//! ŷ stays aligned with y; Q holds.
use crate::lti::Lookahead;
use crate::plant::{Plant, PlantError, Reset};
use crate::Process;

/// Limits and options of the composite controller.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CompositeConfig {
    /// Lower amplifier limit (V).
    pub u_min: f64,
    /// Upper amplifier limit (V).
    pub u_max: f64,
    /// Feedback K inside the hysteresis inverse (K output in µm) instead of outside (in V).
    /// (The inner feedback R is always inside.)
    pub inner: bool,
    /// Conditional integration of K while u is saturated.
    pub anti_windup: bool,
    /// Where Γ̂⁻¹ itself clamps its output (its input range; ±∞ if it does not). In the inner
    /// variant K's signal passes through Γ̂⁻¹, so saturation there counts as saturation too
    /// (and always for R's).
    pub hysteresis_range: (f64, f64),
}

impl CompositeConfig {
    /// Outer feedback, anti-windup on.
    pub fn new(u_min: f64, u_max: f64) -> Self {
        CompositeConfig {
            u_min,
            u_max,
            inner: false,
            anti_windup: true,
            hysteresis_range: (f64::NEG_INFINITY, f64::INFINITY),
        }
    }
}

/// The forward hysteresis model of the internal-model channel.
#[cfg(feature = "alloc")]
pub type ObserverForward = crate::preisach::Preisach;
/// Without `alloc` there is no channel; the type only keeps [`Composite`]'s layout.
#[cfg(not(feature = "alloc"))]
pub type ObserverForward = core::convert::Infallible;

/// The internal-model (disturbance-observer) channel: model `M` = Ĝ (v → ŷ, strictly proper,
/// the delay included), filter `Q` ≈ Ĝ⁻¹F_d (d̂ → correction, µm), and the forward model Γ̂
/// that turns the applied u into v (None: v = u, for a controller without Γ̂⁻¹).
#[derive(Clone, Debug)]
pub struct Observer<M, Q> {
    model: M,
    q: Q,
    forward: Option<ObserverForward>,
    d_hat: f64,
    correction: f64,
}

/// Why [`Observer::new`] or [`Composite::with_observer`] refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ObserverError {
    /// The model Ĝ has direct feedthrough: ŷ[k] must be known before u[k].
    NotStrictlyProper,
    /// The controller has a Γ̂⁻¹ but the channel no forward model Γ̂ to map u back to µm
    /// (or the other way round).
    Forward,
}

impl ObserverError {
    /// The parameter the error is about.
    pub const fn param(&self) -> &'static str {
        match self {
            ObserverError::NotStrictlyProper => "observer_model",
            ObserverError::Forward => "observer_forward",
        }
    }
}

impl core::fmt::Display for ObserverError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            ObserverError::NotStrictlyProper => f.write_str(
                "observer_model: the model must be strictly proper (D = 0): ŷ[k] is read before u[k]",
            ),
            ObserverError::Forward => f.write_str(
                "observer_forward: a controller with a hysteresis inverse needs the forward model \
                 Γ̂ in its observer (and one without needs none)",
            ),
        }
    }
}

impl core::error::Error for ObserverError {}

impl<M: Lookahead, Q: Process<f64>> Observer<M, Q> {
    /// The channel at rest; fails if `model` has direct feedthrough.
    pub fn new(model: M, q: Q, forward: Option<ObserverForward>) -> Result<Self, ObserverError> {
        if model.feedthrough() != 0.0 {
            return Err(ObserverError::NotStrictlyProper);
        }
        Ok(Observer {
            model,
            q,
            forward,
            d_hat: 0.0,
            correction: 0.0,
        })
    }

    /// The model Ĝ (with its current state).
    pub fn model(&self) -> &M {
        &self.model
    }
    /// The filter Q ≈ Ĝ⁻¹F_d.
    pub fn q(&self) -> &Q {
        &self.q
    }
    /// The forward hysteresis model Γ̂, if any.
    pub fn forward(&self) -> Option<&ObserverForward> {
        self.forward.as_ref()
    }
    /// The last estimate d̂ = y − ŷ (µm).
    pub fn disturbance(&self) -> f64 {
        self.d_hat
    }
    /// The last correction c = Q d̂ (µm, subtracted beside v_ff).
    pub fn correction(&self) -> f64 {
        self.correction
    }

    /// ŷ[k] (depends only on inputs before k).
    #[inline(always)]
    fn predicted(&self) -> f64 {
        self.model.peek(0.0)
    }

    /// The correction for measurement y: d̂ = y − ŷ, c = Q d̂ (advances Q).
    #[inline(always)]
    fn correct(&mut self, y: f64) -> f64 {
        self.d_hat = y - self.predicted();
        self.correction = self.q.process(self.d_hat);
        self.correction
    }

    /// Advance Ĝ (and Γ̂) with the u the stage receives.
    #[inline(always)]
    fn applied(&mut self, u: f64) {
        #[cfg(feature = "alloc")]
        let v = match &mut self.forward {
            Some(h) => h.process(u),
            None => u,
        };
        #[cfg(not(feature = "alloc"))]
        let v = u;
        self.model.advance(v);
    }
}

impl<M: Lookahead, Q: Process<f64> + Reset> Observer<M, Q> {
    /// Back to rest.
    pub fn reset(&mut self) {
        Lookahead::reset(&mut self.model);
        self.q.reset();
        #[cfg(feature = "alloc")]
        if let Some(h) = &mut self.forward {
            h.reset();
        }
        self.d_hat = 0.0;
        self.correction = 0.0;
    }
}

/// The composite controller: prefilter `F`, feed-forward inverse `G` (Ĝ⁻¹F), hysteresis inverse
/// `H` (Γ̂⁻¹), feedback `K` and inner feedback `R` (of the same type as K), each optional.
#[derive(Clone, Debug)]
pub struct Composite<F, G, H, K> {
    prefilter: Option<F>,
    inverse: Option<G>,
    hysteresis_inverse: Option<H>,
    feedback: Option<K>,
    inner_feedback: Option<K>,
    observer: Option<Observer<K, G>>,
    cfg: CompositeConfig,
    fault: bool,
    u_last: f64,
    r_f_last: f64,
}

impl<F, G, H, K> Composite<F, G, H, K>
where
    F: Process<f64>,
    G: Process<f64>,
    H: Process<f64>,
    K: Lookahead,
{
    /// Build a controller; fails when the limits are not finite with u_min < u_max.
    pub fn new(
        prefilter: Option<F>,
        inverse: Option<G>,
        hysteresis_inverse: Option<H>,
        feedback: Option<K>,
        cfg: CompositeConfig,
    ) -> Result<Self, PlantError> {
        if !(cfg.u_min.is_finite() && cfg.u_max.is_finite() && cfg.u_min < cfg.u_max) {
            return Err(PlantError::Limits);
        }
        Ok(Composite {
            prefilter,
            inverse,
            hysteresis_inverse,
            feedback,
            inner_feedback: None,
            observer: None,
            cfg,
            fault: false,
            u_last: Self::safe_start(&cfg),
            r_f_last: 0.0,
        })
    }

    /// The same controller with a second feedback R on the same error e = r_f − y, whose
    /// output (µm) adds into Γ̂⁻¹'s target in either variant (into the feed-forward signal when
    /// there is no Γ̂⁻¹). `None` removes it. Anti-windup holds R as it holds K.
    pub fn with_inner_feedback(mut self, inner_feedback: Option<K>) -> Self {
        self.inner_feedback = inner_feedback;
        self
    }

    /// The same controller with the internal-model channel (module doc); `None` removes it.
    /// Fails if the channel's forward model does not match the controller: a Γ̂⁻¹ needs a Γ̂
    /// (u back to µm), no Γ̂⁻¹ needs none (the model then runs on u itself).
    pub fn with_observer(
        mut self,
        observer: Option<Observer<K, G>>,
    ) -> Result<Self, ObserverError> {
        if let Some(o) = &observer {
            if o.forward.is_some() != self.hysteresis_inverse.is_some() {
                return Err(ObserverError::Forward);
            }
        }
        self.observer = observer;
        Ok(self)
    }

    /// The internal-model channel, if any (with its current state).
    pub fn observer(&self) -> Option<&Observer<K, G>> {
        self.observer.as_ref()
    }

    /// 0 V if it is inside the range, else the nearer limit.
    fn safe_start(cfg: &CompositeConfig) -> f64 {
        0.0_f64.clamp(cfg.u_min, cfg.u_max)
    }

    /// The configuration.
    pub fn config(&self) -> &CompositeConfig {
        &self.cfg
    }

    /// The prefilter F, if any (with its current state).
    pub fn prefilter(&self) -> Option<&F> {
        self.prefilter.as_ref()
    }
    /// The feed-forward inverse Ĝ⁻¹F, if any.
    pub fn inverse(&self) -> Option<&G> {
        self.inverse.as_ref()
    }
    /// The hysteresis inverse Γ̂⁻¹, if any.
    pub fn hysteresis_inverse(&self) -> Option<&H> {
        self.hysteresis_inverse.as_ref()
    }
    /// The feedback K, if any.
    pub fn feedback(&self) -> Option<&K> {
        self.feedback.as_ref()
    }
    /// The inner feedback R, if any.
    pub fn inner_feedback(&self) -> Option<&K> {
        self.inner_feedback.as_ref()
    }

    /// Whether a non-finite input (or output) has been seen since the last reset.
    pub fn fault(&self) -> bool {
        self.fault
    }

    /// The last control output.
    pub fn last_u(&self) -> f64 {
        self.u_last
    }

    /// The last filtered reference r_f = F r (what y is compared with).
    pub fn last_reference(&self) -> f64 {
        self.r_f_last
    }

    /// One sample: reference `r` (µm, already advanced by any preview) and measurement `y` (µm)
    /// → u (V), within [u_min, u_max].
    #[inline(always)]
    pub fn step(&mut self, r: f64, y: f64) -> f64 {
        if !(r.is_finite() && y.is_finite()) {
            self.fault = true;
            if let Some(o) = &mut self.observer {
                o.applied(self.u_last);
            }
            return self.u_last;
        }
        let (lo, hi) = (self.cfg.u_min, self.cfg.u_max);
        let r_f = match &mut self.prefilter {
            Some(f) => f.process(r),
            None => r,
        };
        let has_ff = self.inverse.is_some() || self.hysteresis_inverse.is_some();
        let v_ff = match &mut self.inverse {
            Some(g) => g.process(r),
            None if has_ff => r_f,
            None => 0.0,
        };
        let e = r_f - y;
        let fb = self.feedback.as_ref().map_or(0.0, |k| k.peek(e));
        // R's signal and the channel's correction enter together (into Γ̂⁻¹'s target)
        let fr = self.inner_feedback.as_ref().map_or(0.0, |k| k.peek(e));
        let fc = fr - self.observer.as_mut().map_or(0.0, |o| o.correct(y));
        // raw: u before the limits; h_out: what Γ̂⁻¹ gave (R's signal passes through it)
        let (raw, h_out) = match (&mut self.hysteresis_inverse, self.cfg.inner) {
            (Some(h), true) => {
                let v = h.process(v_ff + fb + fc);
                (v, v)
            }
            (Some(h), false) => {
                let v = h.process(v_ff + fc);
                (v + fb, v)
            }
            (None, _) => (v_ff + fb + fc, 0.0),
        };
        let aw = self.cfg.anti_windup;
        let (h_lo, h_hi) = if self.hysteresis_inverse.is_some() {
            self.cfg.hysteresis_range
        } else {
            (f64::NEG_INFINITY, f64::INFINITY)
        };
        if let Some(k) = &mut self.feedback {
            let (k_lo, k_hi) = if self.cfg.inner {
                (lo.max(h_lo), hi.min(h_hi))
            } else {
                (lo, hi)
            };
            // Tracking (outer loop only: there K's output and the clip are both in volts).
            let clip = (!self.cfg.inner).then(|| raw.clamp(lo, hi) - raw);
            guarded_advance(k, e, fb, aw, raw >= k_hi, raw <= k_lo, clip);
        }
        if let Some(r) = &mut self.inner_feedback {
            guarded_advance(
                r,
                e,
                fr,
                aw,
                raw >= hi || h_out >= h_hi,
                raw <= lo || h_out <= h_lo,
                None,
            );
        }
        if !raw.is_finite() {
            self.fault = true;
            if let Some(o) = &mut self.observer {
                o.applied(self.u_last);
            }
            return self.u_last;
        }
        let u = raw.clamp(lo, hi);
        if let Some(o) = &mut self.observer {
            o.applied(u);
        }
        self.u_last = u;
        self.r_f_last = r_f;
        u
    }
}

impl<F, G, H, K> Composite<F, G, H, K>
where
    F: Process<f64> + Reset,
    G: Process<f64> + Reset,
    H: Process<f64> + Reset,
    K: Lookahead,
{
    /// Every block back to rest, the fault cleared, u back to the safe start (0 V clamped).
    pub fn reset(&mut self) {
        if let Some(f) = &mut self.prefilter {
            f.reset();
        }
        if let Some(g) = &mut self.inverse {
            g.reset();
        }
        if let Some(h) = &mut self.hysteresis_inverse {
            h.reset();
        }
        if let Some(k) = &mut self.feedback {
            Lookahead::reset(k);
        }
        if let Some(r) = &mut self.inner_feedback {
            Lookahead::reset(r);
        }
        if let Some(o) = &mut self.observer {
            o.reset();
        }
        self.fault = false;
        self.u_last = Self::safe_start(&self.cfg);
        self.r_f_last = 0.0;
    }
}

impl<F, G, H, K> Process<(f64, f64), f64> for Composite<F, G, H, K>
where
    F: Process<f64>,
    G: Process<f64>,
    H: Process<f64>,
    K: Lookahead,
{
    /// `(r, y) → u`, see [`Composite::step`].
    #[inline]
    fn process(&mut self, (r, y): (f64, f64)) -> f64 {
        self.step(r, y)
    }
}

/// Advance a feedback `k` whose output this sample was `out`, with anti-windup while `high`
/// (`low`): tracking if `clip` (u applied − u wanted) is given and `k` has a tracking gain,
/// else conditional integration (an update that would raise (lower) its output for the same
/// error is undone and the state held for this sample).
#[inline(always)]
fn guarded_advance<K: Lookahead>(
    k: &mut K,
    e: f64,
    out: f64,
    aw: bool,
    high: bool,
    low: bool,
    clip: Option<f64>,
) {
    if aw && (high || low) {
        let saved = k.save();
        k.advance(e);
        if clip.is_some_and(|d| k.track(d)) {
            return;
        }
        let next = k.peek(e);
        if (high && next > out) || (low && next < out) {
            k.restore(&saved);
        }
    } else {
        k.advance(e);
    }
}

/// The output buffers of [`closed_loop`]; all at least as long as the reference.
pub struct LoopBuffers<'a> {
    /// True plant output y[k] (µm, without noise).
    pub y: &'a mut [f64],
    /// Control u[k] (V).
    pub u: &'a mut [f64],
    /// Filtered reference r_f[k] (µm).
    pub r_f: &'a mut [f64],
}

/// Step plant and controller together over `r`: for each k, y_k = plant output (read before
/// u_k), the controller sees y_k + noise[k] and r[k + preview] (the last sample repeated past
/// the end; with a known reference this removes F's group delay), and u_k advances the plant.
/// The loop starts `preview` samples before k = 0 (a lead-in with r[0..preview] and the
/// noiseless y, not recorded), so the controller's first input is r[0], not r[preview].
///
/// Fails (writing nothing) if the plant's linear part has direct feedthrough or `noise` / the
/// output buffers are shorter than `r`.
pub fn closed_loop<PH, PL, F, G, H, K>(
    plant: &mut Plant<PH, PL>,
    controller: &mut Composite<F, G, H, K>,
    r: &[f64],
    noise: &[f64],
    preview: usize,
    out: LoopBuffers<'_>,
) -> Result<(), ClosedLoopError>
where
    PH: Process<f64>,
    PL: Lookahead,
    F: Process<f64>,
    G: Process<f64>,
    H: Process<f64>,
    K: Lookahead,
{
    let n = r.len();
    if !plant.strictly_proper() {
        return Err(ClosedLoopError::NotStrictlyProper);
    }
    if noise.len() < n || out.y.len() < n || out.u.len() < n || out.r_f.len() < n {
        return Err(ClosedLoopError::Length);
    }
    // Lead-in: the reference is known, so its first `preview` samples go in `preview` samples
    // before k = 0 (the plant moving with them), as a loop with preview would start in practice.
    // Else the controller's first input r[preview] is a step from a zero history, which Ĝ⁻¹F
    // (an inverse of the plant's lag) turns into a rail-to-rail transient.
    for &r_j in &r[..preview.min(n)] {
        let y = plant.output_peek();
        plant.advance(controller.step(r_j, y));
    }
    for k in 0..n {
        let y = plant.output_peek();
        let r_ahead = r[(k + preview).min(n - 1)];
        let u = controller.step(r_ahead, y + noise[k]);
        plant.advance(u);
        out.y[k] = y;
        out.u[k] = u;
        out.r_f[k] = controller.last_reference();
    }
    Ok(())
}

/// Why [`closed_loop`] refused to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ClosedLoopError {
    /// The plant's linear part has D ≠ 0.
    NotStrictlyProper,
    /// `noise` or an output buffer is shorter than `r`.
    Length,
}

impl ClosedLoopError {
    /// The parameter the error is about.
    pub const fn param(&self) -> &'static str {
        match self {
            ClosedLoopError::NotStrictlyProper => "plant",
            ClosedLoopError::Length => "noise, out",
        }
    }
}

impl core::fmt::Display for ClosedLoopError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            ClosedLoopError::NotStrictlyProper => {
                f.write_str("plant: ")?;
                PlantError::NotStrictlyProper.fmt(f)
            }
            ClosedLoopError::Length => {
                f.write_str("noise, out: noise and outputs must be as long as r")
            }
        }
    }
}

impl core::error::Error for ClosedLoopError {}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lti::{Sos, StateSpace};

    /// G(z) = 0.3 z⁻² / (1 − 0.7 z⁻¹): a lag behind two samples of delay, D = 0.
    fn plant() -> StateSpace {
        StateSpace::new(&[0.7, 0.3, 0.0, 0.0], &[0.0, 1.0], &[1.0, 0.0], 0.0).unwrap()
    }
    const P: f64 = 0.5;
    /// F_d(z) = (1 − p) / (1 − p z⁻¹).
    fn f_d() -> Sos {
        Sos::new(&[[1.0 - P, 0.0, 0.0, 1.0, -P, 0.0]]).unwrap()
    }
    /// Q = z² Ĝ⁻¹ F_d = F_d (1 − 0.7 z⁻¹) / 0.3: causal, stable.
    fn q() -> Sos {
        let g = (1.0 - P) / 0.3;
        Sos::new(&[[g, -0.7 * g, 0.0, 1.0, -P, 0.0]]).unwrap()
    }
    fn pi() -> StateSpace {
        StateSpace::new(&[1.0], &[0.2], &[1.0], 0.5).unwrap()
    }
    /// A step of 0.5 at k = 40 and a tone.
    fn disturbance(k: usize) -> f64 {
        let step = if k >= 40 { 0.5 } else { 0.0 };
        step + 0.2 * libm::sin(0.05 * k as f64)
    }
    type Ctl = Composite<Sos, Sos, Sos, StateSpace>;

    /// Run `c` against `plant()` with output disturbance `d`, returning y.
    fn run(c: &mut Ctl, d: &dyn Fn(usize) -> f64, n: usize) -> Vec<f64> {
        let mut g = plant();
        (0..n)
            .map(|k| {
                let y = g.peek(0.0) + d(k);
                g.advance(c.step(0.0, y));
                y
            })
            .collect()
    }

    /// 1 − z⁻² F_d applied to `d` over n samples.
    fn predicted(n: usize) -> Vec<f64> {
        let mut f = f_d();
        let fd: Vec<f64> = (0..n).map(|k| f.process(disturbance(k))).collect();
        (0..n)
            .map(|k| disturbance(k) - if k >= 2 { fd[k - 2] } else { 0.0 })
            .collect()
    }

    fn with_channel(k: Option<StateSpace>, lo: f64, hi: f64) -> Ctl {
        let obs = Observer::new(plant(), q(), None).unwrap();
        Composite::new(None, None, None, k, CompositeConfig::new(lo, hi))
            .unwrap()
            .with_observer(Some(obs))
            .unwrap()
    }

    /// Sample by sample within 1e-9 (the runs are the same arithmetic up to rounding).
    fn assert_matches(y: &[f64], want: &[f64]) {
        assert_eq!(y.len(), want.len());
        for (k, (a, b)) in y.iter().zip(want).enumerate() {
            assert!((a - b).abs() < 1e-9, "k={k}: {a} vs {b}");
        }
    }

    #[test]
    fn channel_removes_an_output_disturbance_as_one_minus_delayed_f_d() {
        let n = 400;
        let mut c = with_channel(None, -1e6, 1e6);
        let y = run(&mut c, &disturbance, n);
        assert_matches(&y, &predicted(n));
        // d̂ is d itself on an exact model
        assert!((c.observer().unwrap().disturbance() - disturbance(n - 1)).abs() < 1e-9);
        // ... and the step is gone after F_d's rise: the tone's residue is left,
        // 0.2 |1 − e^{−2jω} F_d(e^{jω})| = 0.030 at ω = 0.05
        assert!(y[n - 60..].iter().all(|v| v.abs() < 0.031));
    }

    #[test]
    fn with_feedback_the_two_sensitivities_are_in_series() {
        let n = 400;
        let mut both = with_channel(Some(pi()), -1e6, 1e6);
        let y = run(&mut both, &disturbance, n);
        // the feedback alone against the disturbance the channel leaves
        let left = predicted(n);
        let mut k_only: Ctl = Composite::new(
            None,
            None,
            None,
            Some(pi()),
            CompositeConfig::new(-1e6, 1e6),
        )
        .unwrap();
        assert_matches(&y, &run(&mut k_only, &|k| left[k], n));
    }

    #[test]
    fn estimate_stays_exact_while_u_is_clipped_and_reset_clears_it() {
        let mut c = with_channel(Some(pi()), -0.3, 0.3);
        let mut g = plant();
        let mut clipped = 0;
        for k in 0..300 {
            let y = g.peek(0.0) + 4.0 * disturbance(k);
            let u = c.step(0.0, y);
            assert!((-0.3..=0.3).contains(&u));
            clipped += usize::from(u.abs() == 0.3);
            g.advance(u);
            assert!((c.observer().unwrap().disturbance() - 4.0 * disturbance(k)).abs() < 1e-9);
        }
        assert!(clipped > 50, "the test must saturate ({clipped} samples)");
        // a NaN holds u, and the model still follows the stage
        let u_held = c.last_u();
        assert_eq!(c.step(0.0, f64::NAN), u_held);
        g.advance(u_held);
        let y = g.peek(0.0) + 4.0 * disturbance(300);
        c.step(0.0, y);
        assert!((c.observer().unwrap().disturbance() - 4.0 * disturbance(300)).abs() < 1e-9);
        c.reset();
        let o = c.observer().unwrap();
        assert_eq!(
            (o.disturbance(), o.correction(), o.model().peek(0.0)),
            (0.0, 0.0, 0.0)
        );
    }

    #[test]
    fn observer_refuses_feedthrough_and_a_missing_forward_model() {
        let d1 = StateSpace::new(&[0.5], &[1.0], &[1.0], 0.1).unwrap();
        assert_eq!(
            Observer::new(d1, q(), None).unwrap_err(),
            ObserverError::NotStrictlyProper
        );
        let obs = Observer::new(plant(), q(), None).unwrap();
        let c: Result<Ctl, _> = Composite::new(
            None,
            None,
            Some(f_d()),
            None,
            CompositeConfig::new(-1.0, 1.0),
        )
        .unwrap()
        .with_observer(Some(obs));
        assert_eq!(c.unwrap_err(), ObserverError::Forward);
        assert_eq!(ObserverError::Forward.param(), "observer_forward");
    }
}
