//! The memory of a Preisach operator: the staircase of alternating dominant extrema.
//!
//! Entry 0 is a sentinel minimum at `x = 0` (negative saturation, relay sum 0); entries at odd
//! indices are maxima, at even indices minima, with maxima strictly decreasing and minima
//! strictly increasing inwards (the wiping-out property keeps it so). Each entry stores the
//! relay sum (output without offset) at that extremum, so a branch is `y = y_k ± E(·)` and a
//! step only ever touches the top of the stack.
//!
//! The capacity is fixed at construction. When a reversal must be pushed onto a full stack, the
//! adjacent pair of inner extrema enclosing the smallest corner rectangle of the Preisach
//! plane (α-gap × β-gap, in grid cells²) is forgotten: that rectangle is the ε of the merge. The stored
//! outputs above it are then recomputed from the Everett table, so the memory is again that of
//! a real input history (outputs stay in range, branches monotone); the output moves by at most
//! the relay mass inside the rectangle. The choice depends
//! only on the inputs (not the weights), so operators and regression bases driven by the same
//! input stay consistent. With [`super::default_capacity`] the step mode never merges.

/// One stored extremum: position in grid units and the relay sum there.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Extremum {
    /// Input at the extremum, grid units `(u − u_min)/h`.
    pub x: f64,
    /// Relay sum (output minus offset) at the extremum.
    pub y: f64,
}

/// Fixed-capacity stack of extrema over caller-chosen storage `S`.
#[derive(Clone, Debug)]
pub struct Staircase<S> {
    buf: S,
    len: usize,
}

impl<S: AsRef<[Extremum]> + AsMut<[Extremum]>> Staircase<S> {
    /// Wrap a buffer (its length is the capacity, at least 4) and reset to negative saturation.
    pub fn new(buf: S) -> Option<Self> {
        if buf.as_ref().len() < 4 {
            return None;
        }
        let mut s = Staircase { buf, len: 0 };
        s.reset_low();
        Some(s)
    }

    /// Capacity (maximum number of stored extrema, sentinel included).
    pub fn capacity(&self) -> usize {
        self.buf.as_ref().len()
    }
    /// Number of stored extrema (at least 1: the sentinel).
    pub fn len(&self) -> usize {
        self.len
    }
    /// Always false: the sentinel is never popped.
    pub fn is_empty(&self) -> bool {
        false
    }
    /// The stored extrema, sentinel first.
    pub fn as_slice(&self) -> &[Extremum] {
        &self.buf.as_ref()[..self.len]
    }
    /// Index of the top entry.
    #[inline(always)]
    pub fn top(&self) -> usize {
        self.len - 1
    }
    /// Whether the top entry is a minimum (the input is on a rising branch).
    #[inline(always)]
    pub fn top_is_min(&self) -> bool {
        self.len % 2 == 1
    }
    #[inline(always)]
    pub(crate) fn get(&self, k: usize) -> Extremum {
        self.buf.as_ref()[k]
    }

    /// All relays down: only the sentinel.
    pub fn reset_low(&mut self) {
        self.buf.as_mut()[0] = Extremum { x: 0.0, y: 0.0 };
        self.len = 1;
    }

    /// All relays up: sentinel plus a maximum at `n` with the total mass.
    pub fn reset_high(&mut self, n: f64, total: f64) {
        self.reset_low();
        self.buf.as_mut()[1] = Extremum { x: n, y: total };
        self.len = 2;
    }

    /// Drop the two top entries (a wiped-out max/min pair).
    #[inline(always)]
    pub(crate) fn pop2(&mut self) {
        self.len -= 2;
    }

    /// Whether a push needs a merge first.
    #[inline(always)]
    pub(crate) fn is_full(&self) -> bool {
        self.len == self.buf.as_ref().len()
    }

    /// Overwrite the stored relay sum of entry `k`.
    #[inline(always)]
    pub(crate) fn set_y(&mut self, k: usize, y: f64) {
        self.buf.as_mut()[k].y = y;
    }

    /// Push a reversal (the caller has made room with [`Self::merge`] if full).
    #[inline(always)]
    pub(crate) fn push(&mut self, e: Extremum) {
        let len = self.len;
        self.buf.as_mut()[len] = e;
        self.len = len + 1;
    }

    /// Forget the inner pair `(j, j+1)`, `1 ≤ j < top`, with the smallest corner rectangle
    /// `|x_j − x_{j+2}|·|x_{j+1} − x_{j−1}|` (`x_next` stands for the entry about to be pushed).
    /// Returns the first index whose stored output must be recomputed.
    #[cold]
    pub(crate) fn merge(&mut self, x_next: f64) -> usize {
        let b = self.buf.as_mut();
        let top = self.len - 1;
        let mut best = 1;
        let mut best_area = f64::INFINITY;
        for j in 1..top {
            let after = if j + 2 <= top { b[j + 2].x } else { x_next };
            let area = libm::fabs(b[j].x - after) * libm::fabs(b[j + 1].x - b[j - 1].x);
            if area < best_area {
                best_area = area;
                best = j;
            }
        }
        b.copy_within(best + 2..self.len, best);
        self.len -= 2;
        best
    }
}
