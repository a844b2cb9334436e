//! Γ: the Preisach operator (V → µm), an Everett table plus a staircase.
use super::everett::{ceil_u, floor_u, idx_f, CellTerms, Everett};
use super::staircase::{Extremum, Staircase};
use super::{Interpolation, PreisachError};
use crate::process::Process;

/// The Preisach operator over table storage `T` and staircase storage `S`
/// (see [`super::Preisach`] for the owned form).
#[derive(Clone, Debug)]
pub struct PreisachOp<T, S> {
    pub(crate) table: Everett<T>,
    pub(crate) mem: Staircase<S>,
    /// Current input, grid units (clamped to `[0, n]`).
    pub(crate) x: f64,
    /// Current relay sum (output minus offset).
    pub(crate) z: f64,
    /// The terms of the last table cell looked up (a cache of the coefficients, keyed by the
    /// cell: not part of the memory, never stale, see `CellTerms`).
    pub(crate) cell: CellTerms,
    fault: bool,
}

impl<T: AsRef<[f64]>, S: AsRef<[Extremum]> + AsMut<[Extremum]>> PreisachOp<T, S> {
    /// An operator at negative saturation (all relays down, output = offset).
    pub fn from_parts(table: Everett<T>, staircase: S) -> Result<Self, PreisachError> {
        let mem = Staircase::new(staircase).ok_or(PreisachError::Capacity)?;
        Ok(PreisachOp {
            table,
            mem,
            x: 0.0,
            z: 0.0,
            cell: CellTerms::NONE,
            fault: false,
        })
    }

    /// The coefficients.
    pub fn table(&self) -> &Everett<T> {
        &self.table
    }
    /// The memory.
    pub fn staircase(&self) -> &Staircase<S> {
        &self.mem
    }
    /// Last output (µm).
    #[inline]
    pub fn output(&self) -> f64 {
        self.table.offset() + self.z
    }
    /// Current input in grid units.
    pub fn grid_input(&self) -> f64 {
        self.x
    }
    /// True once a non-finite input was seen (cleared by `reset`).
    pub fn fault(&self) -> bool {
        self.fault
    }
    /// Back to the initial state: all relays down, output = offset, fault cleared.
    pub fn reset(&mut self) {
        self.mem.reset_low();
        self.x = 0.0;
        self.z = 0.0;
        self.fault = false;
    }

    /// Step-mode extrema only matter through the edge they reach (a maximum through ⌊x⌋,
    /// a minimum through ⌈x⌉): store that, which bounds the stack by the grid.
    #[inline(always)]
    fn quantise(&self, x: f64, is_max: bool) -> f64 {
        match self.table.interpolation() {
            Interpolation::Linear => x,
            Interpolation::Step if is_max => idx_f(floor_u(x)),
            Interpolation::Step => idx_f(ceil_u(x)),
        }
    }

    /// Forget one inner pair of extrema (full stack) and recompute the stored outputs above it
    /// from the table; returns the relay sum at the reversal `x_new` about to be pushed.
    #[cold]
    fn merge(&mut self, x_new: f64, new_is_max: bool) -> f64 {
        let from = self.mem.merge(x_new);
        let mut prev = self.mem.get(from - 1);
        for k in from..self.mem.len() {
            let e = self.mem.get(k);
            // Odd entries are maxima (reached by a rise), even ones minima (by a fall).
            let y = if k % 2 == 1 {
                prev.y + self.table.everett(e.x, prev.x)
            } else {
                prev.y - self.table.everett(prev.x, e.x)
            };
            self.mem.set_y(k, y);
            prev = Extremum { x: e.x, y };
        }
        if new_is_max {
            prev.y + self.table.everett(x_new, prev.x)
        } else {
            prev.y - self.table.everett(prev.x, x_new)
        }
    }

    /// Move the input to `x` (grid units, finite) and return the new relay sum.
    #[inline(always)]
    pub(crate) fn step_grid(&mut self, x: f64) -> f64 {
        let n = idx_f(self.table.n());
        if x <= 0.0 {
            self.mem.reset_low();
            self.x = 0.0;
            self.z = 0.0;
            return 0.0;
        }
        if x >= n {
            let total = self.table.total();
            self.mem.reset_high(n, total);
            self.x = n;
            self.z = total;
            return total;
        }
        if x == self.x {
            return self.z;
        }
        let rising = x > self.x;
        if self.mem.top_is_min() != rising {
            // Reversal: the previous input becomes an extremum.
            let mut e = Extremum {
                x: self.quantise(self.x, !rising),
                y: self.z,
            };
            if self.mem.is_full() {
                e.y = self.merge(e.x, !rising);
            }
            self.mem.push(e);
        }
        let mut k = self.mem.top();
        let z = if rising {
            // Wipe out every maximum the input reaches (entry k−1 is the max above the base).
            while k >= 2 && x >= self.mem.get(k - 1).x {
                self.mem.pop2();
                k -= 2;
            }
            let base = self.mem.get(k);
            base.y + self.table.everett_rise_cached(x, base.x, &mut self.cell)
        } else {
            while k >= 3 && x <= self.mem.get(k - 1).x {
                self.mem.pop2();
                k -= 2;
            }
            let base = self.mem.get(k);
            base.y - self.table.everett_fall_cached(base.x, x, &mut self.cell)
        };
        self.x = x;
        self.z = z;
        z
    }
}

impl<T: AsRef<[f64]>, S: AsRef<[Extremum]> + AsMut<[Extremum]>> Process<f64> for PreisachOp<T, S> {
    /// One input sample (V) → output (µm). Inputs beyond `[u_min, u_max]` saturate (and wipe
    /// the memory); a NaN/inf input holds the last output and sets the fault flag.
    #[inline(always)]
    fn process(&mut self, u: f64) -> f64 {
        if !u.is_finite() {
            self.fault = true;
            return self.output();
        }
        let x = self.table.to_grid(u);
        self.step_grid(x);
        self.output()
    }
}

#[cfg(feature = "alloc")]
impl PreisachOp<alloc::sync::Arc<[f64]>, alloc::vec::Vec<super::Extremum>> {
    /// Owned operator from row-major `n × n` weights with the default staircase capacity.
    pub fn new(
        weights: &[f64],
        n: usize,
        u_min: f64,
        u_max: f64,
        offset: f64,
        interpolation: Interpolation,
    ) -> Result<Self, PreisachError> {
        let table = Everett::new(weights, n, u_min, u_max, offset, interpolation)?;
        Self::with_table(table, super::default_capacity(n))
    }

    /// Owned operator on a (shared) table with a given staircase capacity (≥ 4).
    pub fn with_table(
        table: Everett<alloc::sync::Arc<[f64]>>,
        capacity: usize,
    ) -> Result<Self, PreisachError> {
        Self::from_parts(table, alloc::vec![Extremum::default(); capacity])
    }
}
