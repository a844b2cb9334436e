//! The stepping traits shared by every block of the loop.
//!
//! Modelled on quartiq/idsp: `Process` for an object that owns its state, and
//! `SplitProcess` for the form where immutable coefficients and mutable state
//! live apart (one coefficient set can then drive many states).

/// A causal discrete-time system stepped one sample at a time.
pub trait Process<X: Copy = f64, Y = X> {
    /// Consume one input sample, return one output sample.
    fn process(&mut self, x: X) -> Y;

    /// Process a block; `y` must be at least as long as `x` (extra entries are untouched).
    fn block(&mut self, x: &[X], y: &mut [Y]) {
        for (xi, yi) in x.iter().zip(y.iter_mut()) {
            *yi = self.process(*xi);
        }
    }
}

/// Coefficients (`&self`) that step an externally held state `S`.
pub trait SplitProcess<S, X: Copy = f64, Y = X> {
    /// Consume one input sample with the given state, return one output sample.
    fn process(&self, state: &mut S, x: X) -> Y;

    /// Process a block with the given state.
    fn block(&self, state: &mut S, x: &[X], y: &mut [Y]) {
        for (xi, yi) in x.iter().zip(y.iter_mut()) {
            *yi = self.process(state, *xi);
        }
    }
}
