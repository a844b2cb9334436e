//! The regression row of the current memory: the fraction of every cell of the Preisach
//! triangle that lies in S⁺ (relays up). With it the output is linear in the weights,
//! `y = offset + Σ_cells w_c · φ_c`, which is what identification by NNLS needs.
//!
//! S⁺ is read off the staircase as a step function of β: with stored extrema
//! `m_0 = 0, M_1, m_1, M_2, …`, the relays with `β ∈ [m_{k−1}, m_k)` are up iff `α ≤ M_k`;
//! the current input closes the last interval (falling: `β ∈ [m_K, x)` under `M_K`) or opens
//! one (rising: `β ≥ m_K` under `α ≤ x`).
use super::operator::PreisachOp;
use super::staircase::Extremum;
use super::Interpolation;

impl<T: AsRef<[f64]>, S: AsRef<[Extremum]> + AsMut<[Extremum]>> PreisachOp<T, S> {
    /// Write the S⁺ fraction of each cell `(i, j)`, `j ≤ i`, into `row` in `np.tril_indices(n)`
    /// order (`row[i(i+1)/2 + j]`); `row` must hold `n(n+1)/2` values. Step mode gives the
    /// 0/1 relay states. Allocation-free.
    pub fn basis_row(&self, row: &mut [f64]) {
        let n = self.table.n();
        let row = &mut row[..n * (n + 1) / 2];
        row.fill(0.0);
        let e = self.mem.as_slice();
        let top = e.len() - 1;
        // β-intervals [lo, hi) with α-level g, in increasing β.
        let mut k = 1;
        loop {
            let (lo, hi, g) = if k <= top {
                let hi = if k < top { e[k + 1].x } else { self.x };
                (e[k - 1].x, hi, e[k].x)
            } else if top % 2 == 0 {
                (e[top].x, n as f64 + 1.0, self.x)
            } else {
                break;
            };
            if hi > lo {
                match self.table.interpolation() {
                    Interpolation::Step => fill_step(row, n, lo, hi, g),
                    Interpolation::Linear => fill_linear(row, n, lo, hi, g),
                }
            }
            if k > top {
                break;
            }
            k += 2;
        }
    }
}

/// Relays `(i, j)` with `β_j = j ∈ [lo, hi)` and `α_i = i + 1 ≤ g` are up.
fn fill_step(row: &mut [f64], n: usize, lo: f64, hi: f64, g: f64) {
    let j0 = (libm::ceil(lo).max(0.0) as usize).min(n);
    let ga = libm::floor(g).max(0.0) as usize; // i + 1 ≤ g  ⇔  i < ⌊g⌋
    let mut j = j0;
    while j < n && (j as f64) < hi {
        for i in j..ga.min(n) {
            row[i * (i + 1) / 2 + j] = 1.0;
        }
        j += 1;
    }
}

/// Add the area fraction of `{β ∈ [lo, hi), β ≤ α ≤ g}` in each cell.
fn fill_linear(row: &mut [f64], n: usize, lo: f64, hi: f64, g: f64) {
    let hi = hi.min(n as f64);
    let mut j = (libm::floor(lo).max(0.0) as usize).min(n - 1);
    while j < n && (j as f64) < hi {
        let b0 = lo.max(j as f64);
        let b1 = hi.min((j + 1) as f64);
        if b1 > b0 {
            let db = b1 - b0;
            // Diagonal half-cell (area ½): ∫_{b0}^{b1} max(0, c − β) dβ with c = min(g, j+1).
            let c = g.min((j + 1) as f64);
            if c > b0 {
                let b1c = b1.min(c);
                let area = 0.5 * ((c - b0) * (c - b0) - (c - b1c) * (c - b1c));
                row[j * (j + 1) / 2 + j] += 2.0 * area;
            }
            // Off-diagonal cells i > j: the β-strip times the α-fraction below g.
            let mut i = j + 1;
            while i < n && (i as f64) < g {
                let fa = (g - i as f64).min(1.0);
                row[i * (i + 1) / 2 + j] += db * fa;
                i += 1;
            }
        }
        j += 1;
    }
}
