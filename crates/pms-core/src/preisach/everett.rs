//! The Everett table: the coefficients of a Preisach operator.
//!
//! `cum[P·(n+1) + Q] = C[P][Q] = Σ_{i < P, j ≥ Q} w[i, j]` for `0 ≤ P, Q ≤ n` is the Everett
//! function of the step model at grid points: the mass of relays with `α_i ≤ e_P` and
//! `β_j ≥ e_Q`. In the linear model the mass of each cell is spread uniformly over it, so
//! inside one cell the Everett function is a polynomial of degree two in the fractional
//! coordinates, whose coefficients are differences of `C` and single weights: every lookup is
//! a table index plus a few flops, whatever `n`.
use super::{Interpolation, PreisachError};

/// Relative distance (in grid cells) under which a step-mode input is taken to be the grid
/// edge it rounds to, so that `u_min + k·h` computed in floating point switches relay `k`.
pub const EDGE_SNAP: f64 = 1e-9;

/// Immutable coefficients of Γ: grid, weights, cumulative sums, offset and interpolation.
#[derive(Clone, Debug)]
pub struct Everett<T> {
    n: usize,
    u_min: f64,
    u_max: f64,
    h: f64,
    inv_h: f64,
    offset: f64,
    interpolation: Interpolation,
    /// Row-major `n × n` weights.
    w: T,
    /// Row-major `(n+1) × (n+1)` cumulative sums `C[P][Q]`.
    cum: T,
}

/// Check a weight matrix against the contract (square, finite, ≥ 0, zero strict upper triangle).
pub fn validate_weights(weights: &[f64], n: usize) -> Result<(), PreisachError> {
    if n == 0 || weights.len() != n * n {
        return Err(PreisachError::Shape);
    }
    for (k, &v) in weights.iter().enumerate() {
        if !v.is_finite() {
            return Err(PreisachError::NonFiniteWeight);
        }
        if v < 0.0 {
            return Err(PreisachError::NegativeWeight);
        }
        if v != 0.0 && k % n > k / n {
            return Err(PreisachError::UpperTriangle);
        }
    }
    Ok(())
}

/// Fill `cum` (length `(n+1)²`) with the cumulative sums of `weights` (length `n²`).
pub fn fill_cumulative(weights: &[f64], n: usize, cum: &mut [f64]) -> Result<(), PreisachError> {
    validate_weights(weights, n)?;
    let m = n + 1;
    if cum.len() != m * m {
        return Err(PreisachError::Capacity);
    }
    cum[..m].fill(0.0);
    for p in 0..n {
        // C[p+1][q] = C[p][q] + Σ_{j ≥ q} w[p][j], the suffix sum accumulated right to left.
        let mut suffix = 0.0;
        cum[(p + 1) * m + n] = cum[p * m + n];
        for q in (0..n).rev() {
            suffix += weights[p * n + q];
            cum[(p + 1) * m + q] = cum[p * m + q] + suffix;
        }
    }
    Ok(())
}

impl<T: AsRef<[f64]>> Everett<T> {
    /// Assemble a table from `weights` (`n²`, validated) and `cum` (filled by
    /// [`fill_cumulative`] from the same weights). This is the no-alloc constructor.
    pub fn from_parts(
        weights: T,
        cum: T,
        n: usize,
        u_min: f64,
        u_max: f64,
        offset: f64,
        interpolation: Interpolation,
    ) -> Result<Self, PreisachError> {
        validate_weights(weights.as_ref(), n)?;
        if cum.as_ref().len() != (n + 1) * (n + 1) {
            return Err(PreisachError::Capacity);
        }
        if !(u_min.is_finite() && u_max.is_finite() && u_max > u_min) {
            return Err(PreisachError::Bounds);
        }
        let h = (u_max - u_min) / n as f64;
        if !(h.is_finite() && h > 0.0) {
            return Err(PreisachError::Bounds);
        }
        if !offset.is_finite() {
            return Err(PreisachError::Offset);
        }
        Ok(Everett {
            n,
            u_min,
            u_max,
            h,
            inv_h: 1.0 / h,
            offset,
            interpolation,
            w: weights,
            cum,
        })
    }

    /// Number of cells per axis.
    pub fn n(&self) -> usize {
        self.n
    }
    /// Lower input bound (V).
    pub fn u_min(&self) -> f64 {
        self.u_min
    }
    /// Upper input bound (V).
    pub fn u_max(&self) -> f64 {
        self.u_max
    }
    /// Output offset (µm).
    pub fn offset(&self) -> f64 {
        self.offset
    }
    /// Interpolation mode.
    pub fn interpolation(&self) -> Interpolation {
        self.interpolation
    }
    /// Row-major `n × n` weights.
    pub fn weights(&self) -> &[f64] {
        self.w.as_ref()
    }
    /// Total relay mass: the output span of the major loop.
    pub fn total(&self) -> f64 {
        self.c(self.n, 0)
    }

    #[inline(always)]
    fn c(&self, p: usize, q: usize) -> f64 {
        self.cum.as_ref()[p * (self.n + 1) + q]
    }
    #[inline(always)]
    fn wt(&self, i: usize, j: usize) -> f64 {
        self.w.as_ref()[i * self.n + j]
    }

    /// Input (V) → grid units; in step mode snapped to an edge within [`EDGE_SNAP`].
    #[inline(always)]
    pub fn to_grid(&self, u: f64) -> f64 {
        let x = (u - self.u_min) * self.inv_h;
        if self.interpolation == Interpolation::Step {
            let r = libm::round(x);
            if libm::fabs(x - r) <= EDGE_SNAP {
                return r;
            }
        }
        x
    }

    /// Grid units → input (V), exact at both ends.
    #[inline(always)]
    pub fn from_grid(&self, x: f64) -> f64 {
        if x <= 0.0 {
            self.u_min
        } else if x >= self.n as f64 {
            self.u_max
        } else {
            self.u_min + x * self.h
        }
    }

    /// Cell index and fraction of `x ∈ [0, n]`, with `x = n` as the top of the last cell.
    #[inline(always)]
    fn split(&self, x: f64) -> (usize, f64) {
        let f = libm::floor(x);
        let p = f as usize;
        if p >= self.n {
            (self.n - 1, 1.0)
        } else {
            (p, x - f)
        }
    }

    /// Everett function `E(a, b)` (grid units, `0 ≤ b, a ≤ n`): the relay mass of
    /// `{b ≤ β ≤ α ≤ a}` — the output change of a rise from a minimum `b` to `a`, or of a fall
    /// from a maximum `a` to `b`.
    #[inline(always)]
    pub fn everett(&self, a: f64, b: f64) -> f64 {
        match self.interpolation {
            Interpolation::Step => self.everett_step(a, b),
            Interpolation::Linear => self.everett_linear(a, b),
        }
    }

    /// Step model: relays with `i + 1 ≤ a` and `j ≥ b`, i.e. `C[⌊a⌋][⌈b⌉]`.
    #[inline(always)]
    fn everett_step(&self, a: f64, b: f64) -> f64 {
        let p = (libm::floor(a).max(0.0) as usize).min(self.n);
        let q = (libm::ceil(b).max(0.0) as usize).min(self.n);
        self.c(p, q)
    }

    #[inline(always)]
    fn everett_linear(&self, a: f64, b: f64) -> f64 {
        if !(a > b) {
            return 0.0;
        }
        let (p, s) = self.split(a);
        let (q, t) = self.split(b);
        if p == q {
            // Both ends in one diagonal half-cell (area ½, density 2w): 2w·(s − t)²/2.
            let d = s - t;
            return self.wt(p, p) * d * d;
        }
        let k = self.poly_alpha(p, q, t);
        k.0 + s * (k.1 + s * k.2)
    }

    /// Coefficients `(K0, K1, K2)` of `E(p + s, q + t) = K0 + K1 s + K2 s²` for `q < p`.
    #[inline(always)]
    fn poly_alpha(&self, p: usize, q: usize, t: f64) -> (f64, f64, f64) {
        let (full, row, col, wpq, wpp, wqq) = self.cell_terms(p, q);
        let v = 1.0 - t;
        (full + v * (col + wqq * v), row + v * wpq, wpp)
    }

    /// Coefficients `(K0, K1, K2)` of `E(p + s, q + t) = K0 + K1 v + K2 v²`, `v = 1 − t`, `q < p`.
    #[inline(always)]
    fn poly_beta(&self, p: usize, q: usize, s: f64) -> (f64, f64, f64) {
        let (full, row, col, wpq, wpp, wqq) = self.cell_terms(p, q);
        (full + s * (row + wpp * s), col + s * wpq, wqq)
    }

    /// For `q < p`: full cells `i < p, j > q` (incl. diagonal), row `p` off-diagonal cells
    /// `q < j < p`, column `q` off-diagonal cells `q < i < p`, and the cells `(p,q)`, `(p,p)`,
    /// `(q,q)`. Differences of cumulative sums can round a hair below zero: clamp.
    #[inline(always)]
    fn cell_terms(&self, p: usize, q: usize) -> (f64, f64, f64, f64, f64, f64) {
        let full = self.c(p, q + 1);
        let wpp = self.wt(p, p);
        let wqq = self.wt(q, q);
        let row = (self.c(p + 1, q + 1) - full - wpp).max(0.0);
        let col = (self.c(p, q) - full - wqq).max(0.0);
        (full, row, col, self.wt(p, q), wpp, wqq)
    }

    /// Smallest `x ∈ [lo, hi]` with `E(x, b) ≥ d` (rising branch from a minimum `b`), given
    /// `E(lo, b) < d ≤ E(hi, b)`. Step mode returns a grid edge.
    pub(crate) fn solve_rise(&self, b: f64, lo: f64, hi: f64, d: f64) -> f64 {
        if self.interpolation == Interpolation::Step {
            // Smallest edge k in [⌈lo⌉, ⌊hi⌋] with C[k][⌈b⌉] ≥ d.
            let qb = (libm::ceil(b).max(0.0) as usize).min(self.n);
            let mut l = libm::ceil(lo) as usize;
            let mut r = (libm::floor(hi) as usize).min(self.n);
            if l > r {
                return r as f64;
            }
            while l < r {
                let mid = (l + r) / 2;
                if self.c(mid, qb) >= d {
                    r = mid;
                } else {
                    l = mid + 1;
                }
            }
            return l as f64;
        }
        // Binary search for the cell: E(max(lo, kl)) < d ≤ E(min(hi, kh)).
        let mut kl = libm::floor(lo) as usize;
        let mut kh = (libm::ceil(hi) as usize).min(self.n);
        while kh - kl > 1 {
            let mid = (kl + kh) / 2;
            if self.everett_linear(mid as f64, b) < d {
                kl = mid;
            } else {
                kh = mid;
            }
        }
        let p = kl.min(self.n - 1);
        let x_lo = lo.max(p as f64);
        let x_hi = hi.min((p + 1) as f64);
        let (q, t) = self.split(b);
        let s = if q > p {
            0.0
        } else if q == p {
            let w = self.wt(p, p);
            if w > 0.0 {
                t + libm::sqrt(d / w)
            } else {
                0.0
            }
        } else {
            let (k0, k1, k2) = self.poly_alpha(p, q, t);
            positive_root(k2, k1, d - k0)
        };
        (p as f64 + s).max(x_lo).min(x_hi)
    }

    /// Largest `x ∈ [lo, hi]` with `E(a, x) ≥ d` (falling branch from a maximum `a`), given
    /// `E(a, hi) < d ≤ E(a, lo)`. Step mode returns a grid edge.
    pub(crate) fn solve_fall(&self, a: f64, lo: f64, hi: f64, d: f64) -> f64 {
        if self.interpolation == Interpolation::Step {
            // Largest edge k in [⌈lo⌉, ⌊hi⌋] with C[⌊a⌋][k] ≥ d.
            let pa = (libm::floor(a).max(0.0) as usize).min(self.n);
            let mut l = (libm::ceil(lo).max(0.0) as usize).min(self.n);
            let mut r = libm::floor(hi) as usize;
            if l > r {
                return l as f64;
            }
            while l < r {
                let mid = (l + r).div_ceil(2);
                if self.c(pa, mid) >= d {
                    l = mid;
                } else {
                    r = mid - 1;
                }
            }
            return l as f64;
        }
        // Cell search: E(a, max(lo, kl)) ≥ d > E(a, min(hi, kh)).
        let mut kl = libm::floor(lo) as usize;
        let mut kh = (libm::ceil(hi) as usize).min(self.n);
        if kh <= kl {
            kh = kl + 1;
        }
        while kh - kl > 1 {
            let mid = (kl + kh) / 2;
            if self.everett_linear(a, mid as f64) >= d {
                kl = mid;
            } else {
                kh = mid;
            }
        }
        let q = kl.min(self.n - 1);
        let x_lo = lo.max(q as f64);
        let x_hi = hi.min((q + 1) as f64);
        let (p, s) = self.split(a);
        let t = if q > p {
            0.0
        } else if q == p {
            let w = self.wt(p, p);
            if w > 0.0 {
                s - libm::sqrt(d / w)
            } else {
                1.0
            }
        } else {
            let (k0, k1, k2) = self.poly_beta(p, q, s);
            1.0 - positive_root(k2, k1, d - k0)
        };
        (q as f64 + t).max(x_lo).min(x_hi)
    }
}

/// Non-negative root of `a z² + b z = r` (`a, b ≥ 0`), in the cancellation-free form.
#[inline(always)]
fn positive_root(a: f64, b: f64, r: f64) -> f64 {
    if r <= 0.0 {
        return 0.0;
    }
    let den = b + libm::sqrt(b * b + 4.0 * a * r);
    if den > 0.0 {
        2.0 * r / den
    } else {
        0.0
    }
}

#[cfg(feature = "alloc")]
impl Everett<alloc::sync::Arc<[f64]>> {
    /// Build an owned, shareable table from row-major `n × n` weights.
    pub fn new(
        weights: &[f64],
        n: usize,
        u_min: f64,
        u_max: f64,
        offset: f64,
        interpolation: Interpolation,
    ) -> Result<Self, PreisachError> {
        validate_weights(weights, n)?;
        let mut cum = alloc::vec![0.0; (n + 1) * (n + 1)];
        fill_cumulative(weights, n, &mut cum)?;
        Everett::from_parts(
            weights.into(),
            cum.into(),
            n,
            u_min,
            u_max,
            offset,
            interpolation,
        )
    }
}
