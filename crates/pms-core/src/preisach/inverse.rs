//! Γ⁻¹ by iterative lookup: walk the staircase to the branch that reaches the target, locate the
//! grid cell by binary search, solve the in-cell quadratic (closed form). The inverse carries its
//! own copy of the forward memory and advances it with the input it returns, so
//! `Γ(Γ⁻¹(y)) = y` sample by sample when Γ starts from the same memory.
//!
//! Where several inputs give the target (flat parts of a branch, and always in step mode), the
//! one nearest the current input is returned: the smallest input reaching the target on a rise,
//! the largest on a fall. In step mode that is a grid edge. Targets beyond what the memory can
//! reach clamp to `u_max` (above the saturated output) or `u_min` (below the offset).
use super::everett::{ceil_u, floor_u, idx_f, CellTerms, Everett};
use super::operator::PreisachOp;
use super::staircase::Extremum;
use super::Interpolation;
use crate::process::Process;

/// Γ⁻¹ (µm → V) over the storages of its forward operator.
#[derive(Clone, Debug)]
pub struct PreisachInverseOp<T, S> {
    fwd: PreisachOp<T, S>,
    /// Last returned input (V).
    u: f64,
    fault: bool,
}

impl<T: AsRef<[f64]>, S: AsRef<[Extremum]> + AsMut<[Extremum]>> PreisachInverseOp<T, S> {
    /// The inverse of `forward`, starting from its current memory.
    pub fn new(forward: PreisachOp<T, S>) -> Self {
        let u = forward.table.from_grid(forward.x);
        PreisachInverseOp {
            fwd: forward,
            u,
            fault: false,
        }
    }
    /// The forward operator the inverse tracks (its memory is that of the returned inputs).
    pub fn forward(&self) -> &PreisachOp<T, S> {
        &self.fwd
    }
    /// Last returned input (V).
    pub fn output(&self) -> f64 {
        self.u
    }
    /// Output of the forward model at the last returned input (µm).
    pub fn achieved(&self) -> f64 {
        self.fwd.output()
    }
    /// True once a non-finite target was seen (cleared by `reset`).
    pub fn fault(&self) -> bool {
        self.fault
    }
    /// Back to negative saturation (input u_min), fault cleared.
    pub fn reset(&mut self) {
        self.fwd.reset();
        self.u = self.fwd.table.u_min();
        self.fault = false;
    }

    /// The input (grid units) whose application from the current memory gives output `y`.
    /// The forward's cell cache is used for and refilled with the solution's cell (its
    /// fields borrowed apart, so that the cache is not copied out and back every step).
    #[inline(always)]
    fn solve(&mut self, y: f64) -> f64 {
        let f = &mut self.fwd;
        let tab: &Everett<T> = &f.table;
        let mem = &f.mem;
        let cell: &mut CellTerms = &mut f.cell;
        let z = y - tab.offset();
        let step = tab.interpolation() == Interpolation::Step;
        let (x0, z0) = (f.x, f.z);
        // `tab.offset() + z0` is `f.output()`.
        if y == tab.offset() + z0 || z == z0 {
            return x0;
        }
        let k = mem.top();
        if z > z0 {
            // Rising: the base is the top minimum, or the current point if we are falling.
            let (mut base, mut lim) = if mem.top_is_min() {
                (mem.get(k), if k >= 1 { Some(k - 1) } else { None })
            } else {
                let bx = if step { idx_f(ceil_u(x0)) } else { x0 };
                (Extremum { x: bx, y: z0 }, Some(k))
            };
            let mut lo = x0;
            loop {
                let hi = match lim {
                    Some(l) => mem.get(l),
                    None => Extremum {
                        x: idx_f(tab.n()),
                        y: tab.total(),
                    },
                };
                if z <= hi.y {
                    return tab.solve_rise(base.x, lo, hi.x, base.y, y, cell);
                }
                match lim {
                    None => return idx_f(tab.n()),
                    Some(l) => {
                        // The target lies beyond this maximum: it is wiped out, go one level down.
                        base = mem.get(l - 1);
                        lo = hi.x;
                        lim = if l >= 3 { Some(l - 2) } else { None };
                    }
                }
            }
        } else {
            let (mut base, mut lim) = if mem.top_is_min() {
                let bx = if step { idx_f(floor_u(x0)) } else { x0 };
                (Extremum { x: bx, y: z0 }, k)
            } else {
                (mem.get(k), k - 1)
            };
            let mut hi = x0;
            loop {
                let lo = mem.get(lim);
                if z >= lo.y {
                    return tab.solve_fall(base.x, lo.x, hi, base.y, y, cell);
                }
                if lim == 0 {
                    return 0.0;
                }
                base = mem.get(lim - 1);
                hi = lo.x;
                lim -= 2;
            }
        }
    }
}

impl<T: AsRef<[f64]>, S: AsRef<[Extremum]> + AsMut<[Extremum]>> Process<f64>
    for PreisachInverseOp<T, S>
{
    /// Target output (µm) → input (V). A NaN/inf target holds the last input and sets the fault.
    #[inline(always)]
    fn process(&mut self, y: f64) -> f64 {
        if !y.is_finite() {
            self.fault = true;
            return self.output();
        }
        let x = self.solve(y);
        let u = self.fwd.table.from_grid(x);
        // Advance the memory exactly as Γ will see `u` (`process` without its finiteness test:
        // `u` is always in [u_min, u_max]); its lookup finds the solved cell in the cache.
        let xg = self.fwd.table.to_grid(u);
        self.fwd.step_grid(xg);
        self.u = u;
        u
    }
}
