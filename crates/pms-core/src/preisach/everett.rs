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

/// `⌊x⌋` for the non-negative grid coordinates of the hot path (a saturating cast: negative
/// and NaN give 0; callers clamp the top). libm's portable floor is far slower than this.
/// Through `i64`: one `cvttsd2si` (the cast to `u64` costs two and a blend on x86-64); the
/// same value for every `x < 2⁶³`, far above any grid.
#[inline(always)]
pub(crate) fn floor_u(x: f64) -> usize {
    let i = x as i64;
    if i > 0 {
        i as usize
    } else {
        0
    }
}

/// `⌈x⌉` for non-negative `x` (0 for negative or NaN).
#[inline(always)]
pub(crate) fn ceil_u(x: f64) -> usize {
    let p = floor_u(x);
    if idx_f(p) < x {
        p + 1
    } else {
        p
    }
}

/// `max(a, b)` of non-NaN values (one `maxsd`; `f64::max` also handles NaN, a compare and a
/// blend more). The hot path's operands are finite and never −0, so it equals `a.max(b)`.
#[inline(always)]
fn fmax(a: f64, b: f64) -> f64 {
    if a > b {
        a
    } else {
        b
    }
}

/// `min(a, b)` of non-NaN values, as [`fmax`].
#[inline(always)]
fn fmin(a: f64, b: f64) -> f64 {
    if a < b {
        a
    } else {
        b
    }
}

/// A grid index as f64, exact (`k ≤ n < 2⁵³`): through `i64`, one `cvtsi2sd` (x86-64 has no
/// unsigned conversion before AVX-512, so `k as f64` costs four instructions).
#[inline(always)]
pub(crate) fn idx_f(k: usize) -> f64 {
    k as i64 as f64
}

/// Square root: the hardware instruction with `std`, libm without.
#[inline(always)]
fn sqrt(x: f64) -> f64 {
    #[cfg(feature = "std")]
    {
        x.sqrt()
    }
    #[cfg(not(feature = "std"))]
    {
        libm::sqrt(x)
    }
}

/// The six table terms of one off-diagonal cell `(p, q)`, `q < p` (see `Everett::cell_terms`):
/// what an operator keeps of the last cell it looked up, so that the next lookup in the same
/// cell (the common case: a small move on the same branch) takes them from registers/L1 instead
/// of two table rows. Derived from the (immutable) table and keyed by the cell, so it is never
/// stale and the value computed from it is the same, bit for bit. `p == usize::MAX`: no cell.
///
/// It also keeps the split (cell index and fraction, [`Everett::split`]) of the last branch
/// base coordinate it was asked for, keyed by the coordinate's bits: a branch's base (the
/// minimum a rise starts from, the maximum a fall starts from) stays the same for many steps,
/// so every step of the branch and the inverse's search on it split it once, not each time.
#[derive(Clone, Copy, Debug)]
pub(crate) struct CellTerms {
    pub(crate) p: usize,
    pub(crate) q: usize,
    pub(crate) terms: (f64, f64, f64, f64, f64, f64),
    /// `split(f64::from_bits(base_bits)) == (base_p, base_s)`.
    base_bits: u64,
    base_p: usize,
    base_s: f64,
    /// `rise_k` = `(K0, K1, K2)` of cell `rise_p` on the rise from the base of bits
    /// `rise_bits` (`E(p + s, b) = K0 + s·(K1 + s·K2)`, see `poly_alpha`): a rise's every step
    /// in one cell, and the inverse's solve there, share one polynomial.
    rise_p: usize,
    rise_bits: u64,
    rise_k: (f64, f64, f64),
    /// `fall_k` = `(K0, K1, K2)` of `poly_beta` in cell row `fall_q` on the fall from the
    /// base of bits `fall_bits` (the inverse's in-cell solve of a fall).
    fall_q: usize,
    fall_bits: u64,
    fall_k: (f64, f64, f64),
    /// The first comparison of the inverse's searches, cached by its arguments:
    /// `edge_a_v = everett_edge_a(edge_a_k, b)` for `b` of bits `edge_a_bits` (rising), and
    /// `edge_b_v = everett_edge_b(a, edge_b_k)` for `a` of bits `edge_b_bits` (falling).
    edge_a_k: usize,
    edge_a_bits: u64,
    edge_a_v: f64,
    edge_b_k: usize,
    edge_b_bits: u64,
    edge_b_v: f64,
}

impl CellTerms {
    /// No cell: every lookup goes to the table (the split key 0.0 is split(0.0) = (0, 0)).
    pub(crate) const NONE: CellTerms = CellTerms {
        p: usize::MAX,
        q: usize::MAX,
        terms: (0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        base_bits: 0,
        base_p: 0,
        base_s: 0.0,
        rise_p: usize::MAX,
        rise_bits: 0,
        rise_k: (0.0, 0.0, 0.0),
        fall_q: usize::MAX,
        fall_bits: 0,
        fall_k: (0.0, 0.0, 0.0),
        edge_a_k: usize::MAX,
        edge_a_bits: 0,
        edge_a_v: 0.0,
        edge_b_k: usize::MAX,
        edge_b_bits: 0,
        edge_b_v: 0.0,
    };
}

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
        return Err(PreisachError::TableLength);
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
            return Err(PreisachError::TableLength);
        }
        if !(u_min.is_finite() && u_max.is_finite() && u_max > u_min) {
            return Err(PreisachError::Bounds);
        }
        let h = (u_max - u_min) / n as f64;
        // A subnormal step makes 1/h overflow (every input would map to "saturated"), found by
        // fuzz/preisach_inverse; the span must not overflow either.
        if !(h.is_normal() && h > 0.0 && (1.0 / h).is_finite()) {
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
            let r = idx_f(floor_u(x + 0.5));
            let d = x - r;
            if (-EDGE_SNAP..=EDGE_SNAP).contains(&d) {
                return r;
            }
        }
        x
    }

    /// Grid units → input (V), exact at both ends and never outside `[u_min, u_max]` (when
    /// |u_max| ≪ |u_min|, `u_min + x·h` can round past u_max: found by fuzz/preisach_inverse).
    #[inline(always)]
    pub fn from_grid(&self, x: f64) -> f64 {
        if x <= 0.0 {
            self.u_min
        } else if x >= idx_f(self.n) {
            self.u_max
        } else {
            (self.u_min + x * self.h).clamp(self.u_min, self.u_max)
        }
    }

    /// Cell index and fraction of `x ∈ [0, n]`, with `x = n` as the top of the last cell.
    #[inline(always)]
    fn split(&self, x: f64) -> (usize, f64) {
        let p = floor_u(x);
        if p >= self.n {
            (self.n - 1, 1.0)
        } else {
            (p, x - idx_f(p))
        }
    }

    /// [`Self::split`] of a branch base `x` through the cache in `cell` (the same value: the
    /// cache holds split's result for the key's bits, and the table never changes).
    #[inline(always)]
    fn split_base(&self, x: f64, cell: &mut CellTerms) -> (usize, f64) {
        let bits = x.to_bits();
        if bits == cell.base_bits {
            (cell.base_p, cell.base_s)
        } else {
            let (p, s) = self.split(x);
            cell.base_bits = bits;
            cell.base_p = p;
            cell.base_s = s;
            (p, s)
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
        let p = floor_u(a).min(self.n);
        let q = ceil_u(b).min(self.n);
        self.c(p, q)
    }

    #[inline(always)]
    fn everett_linear(&self, a: f64, b: f64) -> f64 {
        let mut none = CellTerms::NONE;
        self.everett_linear_with(a, b, &mut none)
    }

    /// [`Self::everett`] through the cell cache `cell`: its terms are used when `(a, b)` falls
    /// in that cell, else they are loaded and the cache is refilled (same value, bit for bit:
    /// the same expression of the same terms). `b` is the branch base (a rise from the
    /// minimum `b`): its split comes from the cache too.
    #[inline(always)]
    pub(crate) fn everett_rise_cached(&self, a: f64, b: f64, cell: &mut CellTerms) -> f64 {
        match self.interpolation {
            Interpolation::Step => self.everett_step(a, b),
            Interpolation::Linear => {
                if a.partial_cmp(&b) != Some(core::cmp::Ordering::Greater) {
                    return 0.0;
                }
                let (p, s) = self.split(a);
                let (q, t) = self.split_base(b, cell);
                if p == q {
                    // as everett_linear_split
                    let d = s - t;
                    return self.wt(p, p) * d * d;
                }
                let k = self.rise_poly(p, q, t, b.to_bits(), cell);
                k.0 + s * (k.1 + s * k.2)
            }
        }
    }

    /// `poly_alpha(p, q, t)` for `q < p`, `(q, t) = split(b)`, `bits = b.to_bits()`, through
    /// the rise cache in `cell` (keyed by `(p, bits)`, which determine `q` and `t`).
    #[inline(always)]
    fn rise_poly(
        &self,
        p: usize,
        q: usize,
        t: f64,
        bits: u64,
        cell: &mut CellTerms,
    ) -> (f64, f64, f64) {
        if p == cell.rise_p && bits == cell.rise_bits {
            cell.rise_k
        } else {
            let k = poly_alpha_of(self.terms_cached(p, q, cell), t);
            cell.rise_p = p;
            cell.rise_bits = bits;
            cell.rise_k = k;
            k
        }
    }

    /// As [`Self::everett_rise_cached`] for a fall from the maximum `a` (the base) to `b`.
    #[inline(always)]
    pub(crate) fn everett_fall_cached(&self, a: f64, b: f64, cell: &mut CellTerms) -> f64 {
        match self.interpolation {
            Interpolation::Step => self.everett_step(a, b),
            Interpolation::Linear => {
                if a.partial_cmp(&b) != Some(core::cmp::Ordering::Greater) {
                    return 0.0;
                }
                let ps = self.split_base(a, cell);
                let qt = self.split(b);
                self.everett_linear_split(ps, qt, cell)
            }
        }
    }

    /// The terms of cell `(p, q)`, `q < p`, from the cache or the table (refilling the cache).
    #[inline(always)]
    fn terms_cached(
        &self,
        p: usize,
        q: usize,
        cell: &mut CellTerms,
    ) -> (f64, f64, f64, f64, f64, f64) {
        if p == cell.p && q == cell.q {
            cell.terms
        } else {
            let terms = self.cell_terms(p, q);
            cell.p = p;
            cell.q = q;
            cell.terms = terms;
            terms
        }
    }

    #[inline(always)]
    fn everett_linear_with(&self, a: f64, b: f64, cell: &mut CellTerms) -> f64 {
        // a ≤ b (or NaN): an empty triangle.
        if a.partial_cmp(&b) != Some(core::cmp::Ordering::Greater) {
            return 0.0;
        }
        self.everett_linear_split(self.split(a), self.split(b), cell)
    }

    /// `E(a, b)`, `a > b`, from `(p, s) = split(a)` and `(q, t) = split(b)`.
    #[inline(always)]
    fn everett_linear_split(
        &self,
        (p, s): (usize, f64),
        (q, t): (usize, f64),
        cell: &mut CellTerms,
    ) -> f64 {
        if p == q {
            // Both ends in one diagonal half-cell (area ½, density 2w): 2w·(s − t)²/2.
            let d = s - t;
            return self.wt(p, p) * d * d;
        }
        let terms = self.terms_cached(p, q, cell);
        let k = poly_alpha_of(terms, t);
        k.0 + s * (k.1 + s * k.2)
    }

    /// `E(a, b)` at a grid edge `a = kh ≤ n` with `b = q + t` (`(q, t) = split(b)`), for the
    /// comparisons of the rising search. Inside the grid `s = 0`, so only `K0` of the cell
    /// polynomial is needed (`K0 + 0·(…) = K0`, and only the order of the value is used).
    #[inline(always)]
    fn everett_edge_a(&self, kh: usize, b: f64, q: usize, t: f64) -> f64 {
        let a = idx_f(kh);
        if kh >= self.n {
            return self.everett_linear(a, b);
        }
        if a.partial_cmp(&b) != Some(core::cmp::Ordering::Greater) {
            return 0.0;
        }
        if kh == q {
            let d = 0.0 - t;
            return self.wt(q, q) * d * d;
        }
        // K0 of poly_alpha: full + v·(col + wqq·v), col = (C[p][q] − full − wqq)⁺.
        let full = self.c(kh, q + 1);
        let wqq = self.wt(q, q);
        let col = fmax(self.c(kh, q) - full - wqq, 0.0);
        let v = 1.0 - t;
        full + v * (col + wqq * v)
    }

    /// `E(a, k)` at a grid edge `b = k` with `(p, s) = split(a)`, for the comparisons of the
    /// falling search: `everett_linear(a, k)` without its two splits (`split(k) = (k, 0)` for
    /// `k < n`): the same expressions of the same terms, bit for bit.
    #[inline(always)]
    fn everett_edge_b(&self, a: f64, p: usize, s: f64, k: usize) -> f64 {
        let b = idx_f(k);
        if k >= self.n {
            return self.everett_linear(a, b);
        }
        if a.partial_cmp(&b) != Some(core::cmp::Ordering::Greater) {
            return 0.0;
        }
        if p == k {
            let d = s - 0.0;
            return self.wt(p, p) * d * d;
        }
        let c = poly_alpha_of(self.cell_terms(p, k), 0.0);
        c.0 + s * (c.1 + s * c.2)
    }

    /// [`Self::everett_edge_a`] through its cache in `cell` (keyed by `kh` and `b`'s bits).
    #[inline(always)]
    fn edge_a_cached(&self, kh: usize, b: f64, q: usize, t: f64, cell: &mut CellTerms) -> f64 {
        let bits = b.to_bits();
        if kh == cell.edge_a_k && bits == cell.edge_a_bits {
            cell.edge_a_v
        } else {
            let v = self.everett_edge_a(kh, b, q, t);
            cell.edge_a_k = kh;
            cell.edge_a_bits = bits;
            cell.edge_a_v = v;
            v
        }
    }

    /// [`Self::everett_edge_b`] through its cache in `cell` (keyed by `k` and `a`'s bits).
    #[inline(always)]
    fn edge_b_cached(&self, a: f64, p: usize, s: f64, k: usize, cell: &mut CellTerms) -> f64 {
        let bits = a.to_bits();
        if k == cell.edge_b_k && bits == cell.edge_b_bits {
            cell.edge_b_v
        } else {
            let v = self.everett_edge_b(a, p, s, k);
            cell.edge_b_k = k;
            cell.edge_b_bits = bits;
            cell.edge_b_v = v;
            v
        }
    }

    /// `poly_beta(p, q, s)` for `q < p`, `(p, s) = split(a)`, `bits = a.to_bits()`, through
    /// the fall cache in `cell` (keyed by `(q, bits)`, which determine `p` and `s`).
    #[inline(always)]
    fn fall_poly(
        &self,
        p: usize,
        q: usize,
        s: f64,
        bits: u64,
        cell: &mut CellTerms,
    ) -> (f64, f64, f64) {
        if q == cell.fall_q && bits == cell.fall_bits {
            cell.fall_k
        } else {
            let k = poly_beta_of(self.terms_cached(p, q, cell), s);
            cell.fall_q = q;
            cell.fall_bits = bits;
            cell.fall_k = k;
            k
        }
    }

    /// Coefficients `(K0, K1, K2)` of `E(p + s, q + t) = K0 + K1 s + K2 s²` for `q < p`.
    #[inline(always)]
    #[allow(dead_code)]
    fn poly_alpha(&self, p: usize, q: usize, t: f64) -> (f64, f64, f64) {
        poly_alpha_of(self.cell_terms(p, q), t)
    }

    /// Coefficients `(K0, K1, K2)` of `E(p + s, q + t) = K0 + K1 v + K2 v²`, `v = 1 − t`, `q < p`.
    #[inline(always)]
    #[allow(dead_code)]
    fn poly_beta(&self, p: usize, q: usize, s: f64) -> (f64, f64, f64) {
        poly_beta_of(self.cell_terms(p, q), s)
    }

    /// For `q < p`: full cells `i < p, j > q` (incl. diagonal), row `p` off-diagonal cells
    /// `q < j < p`, column `q` off-diagonal cells `q < i < p`, and the cells `(p,q)`, `(p,p)`,
    /// `(q,q)`. Differences of cumulative sums can round a hair below zero: clamp.
    #[inline(always)]
    fn cell_terms(&self, p: usize, q: usize) -> (f64, f64, f64, f64, f64, f64) {
        let full = self.c(p, q + 1);
        let wpp = self.wt(p, p);
        let wqq = self.wt(q, q);
        let row = fmax(self.c(p + 1, q + 1) - full - wpp, 0.0);
        let col = fmax(self.c(p, q) - full - wqq, 0.0);
        (full, row, col, self.wt(p, q), wpp, wqq)
    }

    /// Smallest `x ∈ [lo, hi]` with `E(x, b) ≥ d` (rising branch from a minimum `b`), given
    /// `E(lo, b) < d ≤ E(hi, b)`, `d = y − offset − yb` (`y` in output units). Step mode returns a grid edge,
    /// testing `offset + (yb + C) ≥ y`, exactly the forward operator's output expression.
    #[inline(always)]
    pub(crate) fn solve_rise(
        &self,
        b: f64,
        lo: f64,
        hi: f64,
        yb: f64,
        y: f64,
        cell: &mut CellTerms,
    ) -> f64 {
        let d = (y - self.offset) - yb;
        let off = self.offset;
        if self.interpolation == Interpolation::Step {
            // Smallest edge k in [⌈lo⌉, ⌊hi⌋] with C[k][⌈b⌉] ≥ d, galloping up from ⌈lo⌉
            // (targets are usually near the current input: O(log distance), not O(log n)).
            let qb = ceil_u(b).min(self.n);
            let top = floor_u(hi).min(self.n);
            let mut l = ceil_u(lo).min(top);
            if off + (yb + self.c(l, qb)) >= y {
                return idx_f(l);
            }
            let mut step = 1;
            let mut r = (l + step).min(top);
            while r < top && off + (yb + self.c(r, qb)) < y {
                l = r;
                step *= 2;
                r = (l + step).min(top);
            }
            // C[l] < d ≤ C[r] (C[top] ≥ d by the caller).
            while r - l > 1 {
                let mid = (l + r) / 2;
                if off + (yb + self.c(mid, qb)) >= y {
                    r = mid;
                } else {
                    l = mid;
                }
            }
            return idx_f(r);
        }
        // Gallop, then bisect, for the cell: E(max(lo, kl)) < d ≤ E(min(hi, kh)).
        let top = ceil_u(hi).min(self.n);
        let mut kl = floor_u(lo).min(self.n - 1);
        let (q, t) = self.split_base(b, cell);
        let mut step = 1;
        let mut kh = (kl + step).min(top);
        while kh < top && self.edge_a_cached(kh, b, q, t, cell) < d {
            kl = kh;
            step *= 2;
            kh = (kl + step).min(top);
        }
        while kh > kl + 1 {
            let mid = (kl + kh) / 2;
            if self.everett_edge_a(mid, b, q, t) < d {
                kl = mid;
            } else {
                kh = mid;
            }
        }
        let p = kl.min(self.n - 1);
        let x_lo = fmax(lo, idx_f(p));
        let x_hi = fmin(hi, idx_f(p + 1));
        let s = if q > p {
            0.0
        } else if q == p {
            let w = self.wt(p, p);
            if w > 0.0 {
                t + sqrt(d / w)
            } else {
                0.0
            }
        } else {
            let (k0, k1, k2) = self.rise_poly(p, q, t, b.to_bits(), cell);
            positive_root(k2, k1, d - k0)
        };
        fmin(fmax(idx_f(p) + s, x_lo), x_hi)
    }

    /// Largest `x ∈ [lo, hi]` with `E(a, x) ≥ d` (falling branch from a maximum `a`), given
    /// `E(a, hi) < d ≤ E(a, lo)`, `d = ya − (y − offset)`. Step mode returns a grid edge (tested
    /// as `offset + (ya − C) ≤ y`, the forward's own expression).
    #[inline(always)]
    pub(crate) fn solve_fall(
        &self,
        a: f64,
        lo: f64,
        hi: f64,
        ya: f64,
        y: f64,
        cell: &mut CellTerms,
    ) -> f64 {
        let d = ya - (y - self.offset);
        let off = self.offset;
        if self.interpolation == Interpolation::Step {
            // Largest edge k in [⌈lo⌉, ⌊hi⌋] with C[⌊a⌋][k] ≥ d, galloping down from ⌊hi⌋.
            let pa = floor_u(a).min(self.n);
            let bottom = ceil_u(lo).min(self.n);
            let mut r = floor_u(hi).max(bottom);
            if off + (ya - self.c(pa, r)) <= y {
                return idx_f(r);
            }
            let mut step = 1;
            let mut l = r.saturating_sub(step).max(bottom);
            while l > bottom && off + (ya - self.c(pa, l)) > y {
                r = l;
                step *= 2;
                l = r.saturating_sub(step).max(bottom);
            }
            // C[l] ≥ d > C[r] (C[bottom] ≥ d by the caller).
            while r - l > 1 {
                let mid = (l + r) / 2;
                if off + (ya - self.c(pa, mid)) <= y {
                    l = mid;
                } else {
                    r = mid;
                }
            }
            return idx_f(l);
        }
        // Gallop down, then bisect, for the cell: E(a, max(lo, kl)) ≥ d > E(a, min(hi, kh)).
        let bottom = floor_u(lo);
        let mut kh = ceil_u(hi).min(self.n).max(bottom + 1);
        let (p, s) = self.split_base(a, cell);
        let mut step = 1;
        let mut kl = kh.saturating_sub(step).max(bottom);
        while kl > bottom && self.edge_b_cached(a, p, s, kl, cell) < d {
            kh = kl;
            step *= 2;
            kl = kh.saturating_sub(step).max(bottom);
        }
        while kh > kl + 1 {
            let mid = (kl + kh) / 2;
            if self.everett_edge_b(a, p, s, mid) >= d {
                kl = mid;
            } else {
                kh = mid;
            }
        }
        let q = kl.min(self.n - 1);
        let x_lo = fmax(lo, idx_f(q));
        let x_hi = fmin(hi, idx_f(q + 1));
        let t = if q > p {
            0.0
        } else if q == p {
            let w = self.wt(p, p);
            if w > 0.0 {
                s - sqrt(d / w)
            } else {
                1.0
            }
        } else {
            let (k0, k1, k2) = self.fall_poly(p, q, s, a.to_bits(), cell);
            1.0 - positive_root(k2, k1, d - k0)
        };
        fmin(fmax(idx_f(q) + t, x_lo), x_hi)
    }
}

/// `poly_alpha` from the cell terms.
#[inline(always)]
fn poly_alpha_of(terms: (f64, f64, f64, f64, f64, f64), t: f64) -> (f64, f64, f64) {
    let (full, row, col, wpq, wpp, wqq) = terms;
    let v = 1.0 - t;
    (full + v * (col + wqq * v), row + v * wpq, wpp)
}

/// `poly_beta` from the cell terms.
#[inline(always)]
fn poly_beta_of(terms: (f64, f64, f64, f64, f64, f64), s: f64) -> (f64, f64, f64) {
    let (full, row, col, wpq, wpp, wqq) = terms;
    (full + s * (row + wpp * s), col + s * wpq, wqq)
}

/// Non-negative root of `a z² + b z = r` (`a, b ≥ 0`), in the cancellation-free form.
#[inline(always)]
fn positive_root(a: f64, b: f64, r: f64) -> f64 {
    if r <= 0.0 {
        return 0.0;
    }
    let den = b + sqrt(b * b + 4.0 * a * r);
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cumulative_sums_count_relays() {
        // n = 2: w = [[1, 0], [2, 3]]; C[P][Q] = Σ_{i<P, j≥Q} w.
        let w = [1.0, 0.0, 2.0, 3.0];
        let mut c = [0.0; 9];
        fill_cumulative(&w, 2, &mut c).unwrap();
        assert_eq!(c, [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 6.0, 3.0, 0.0]);
    }

    #[test]
    fn linear_everett_at_edges_equals_step_and_is_continuous() {
        let w = [1.0, 0.0, 2.0, 3.0];
        let mut c = [0.0; 9];
        fill_cumulative(&w, 2, &mut c).unwrap();
        let lin =
            Everett::from_parts(&w[..], &c[..], 2, 0.0, 1.0, 0.0, Interpolation::Linear).unwrap();
        let stp =
            Everett::from_parts(&w[..], &c[..], 2, 0.0, 1.0, 0.0, Interpolation::Step).unwrap();
        for a in 0..=2 {
            for b in 0..=a {
                let (a, b) = (a as f64, b as f64);
                assert!((lin.everett(a, b) - stp.everett(a, b)).abs() < 1e-15);
            }
        }
        // Half the diagonal cell (0,0): the triangle {0.5 ≤ β ≤ α ≤ 1} has a quarter of its area.
        assert!((lin.everett(1.0, 0.5) - 0.25).abs() < 1e-15);
        for k in 1..200 {
            let a = k as f64 * 0.01;
            assert!((lin.everett(a + 1e-9, 0.3) - lin.everett(a, 0.3)).abs() < 1e-7);
        }
    }

    #[test]
    fn positive_root_solves_without_cancellation() {
        let z = positive_root(1e-20, 1.0, 1e-3);
        assert!((z - 1e-3).abs() < 1e-18);
        let z = positive_root(2.0, 0.0, 8.0);
        assert!((z - 2.0).abs() < 1e-15);
        assert_eq!(positive_root(0.0, 0.0, 1.0), 0.0);
        assert_eq!(positive_root(1.0, 1.0, -1.0), 0.0);
    }
}
