//! `Plant`: the bench simulator u → clamp → Γ (Preisach) → G (SosFilter | StateSpaceFilter) → y.
use crate::convert::{finite, run, signal_view};
use crate::lti::{extract_lti, lti_to_py};
use crate::preisach::PyPreisach;
use numpy::PyArray1;
use pms_core::lti::Lti;
use pms_core::plant::Plant;
use pms_core::preisach::Preisach;
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;

/// The simulated PMS: amplifier clamp to [u_min, u_max] V, Preisach Γ, linear G (ZOH-sampled).
///
/// `hysteresis` and `linear` are copied in (their current state included). `apply(u)` is the
/// open-loop response with the `scipy.signal.dlsim` convention and continues from the state.
#[pyclass(name = "Plant", module = "pms._core")]
#[derive(Clone)]
pub struct PyPlant {
    pub(crate) inner: Plant<Preisach, Lti>,
}

#[pymethods]
impl PyPlant {
    #[new]
    fn new(
        hysteresis: &Bound<'_, PyAny>,
        linear: &Bound<'_, PyAny>,
        u_min: f64,
        u_max: f64,
    ) -> PyResult<Self> {
        let h = hysteresis
            .cast::<PyPreisach>()
            .map_err(|_| PyTypeError::new_err("hysteresis must be a pms.Preisach"))?
            .borrow()
            .inner
            .clone();
        let l = extract_lti(linear, "linear")?;
        finite(u_min, "u_min")?;
        finite(u_max, "u_max")?;
        let inner = Plant::new(h, l, u_min, u_max).map_err(|e| {
            PyValueError::new_err(format!("{e} (got u_min={u_min}, u_max={u_max})"))
        })?;
        Ok(PyPlant { inner })
    }

    /// Output y (µm) for the 1-D finite input `u` (V), continuing from the current state.
    fn apply<'py>(
        &mut self,
        py: Python<'py>,
        u: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let u = signal_view(u, "u")?;
        Ok(run(py, &mut self.inner, u.as_slice().expect("contiguous")))
    }

    /// Back to rest: Γ at negative saturation, G at x = 0.
    fn reset(&mut self) {
        self.inner.reset();
    }

    #[getter]
    fn u_min(&self) -> f64 {
        self.inner.limits().0
    }
    #[getter]
    fn u_max(&self) -> f64 {
        self.inner.limits().1
    }
    /// Whether G has D = 0 (required by `closed_loop`).
    #[getter]
    fn strictly_proper(&self) -> bool {
        self.inner.strictly_proper()
    }
    /// The next output y[k] = C x[k] (meaningful when `strictly_proper`).
    #[getter]
    fn output(&self) -> f64 {
        self.inner.output_peek()
    }
    /// Γ in its current memory state (a copy).
    #[getter]
    fn hysteresis(&self) -> PyPreisach {
        PyPreisach {
            inner: self.inner.hysteresis.clone(),
        }
    }
    /// G in its current state (a copy: SosFilter or StateSpaceFilter).
    #[getter]
    fn linear<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        lti_to_py(py, &self.inner.linear)
    }
    fn __repr__(&self) -> String {
        let (lo, hi) = self.inner.limits();
        format!("Plant(u_min={lo}, u_max={hi})")
    }
}

impl_copy!(PyPlant);

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyPlant>()?;
    Ok(())
}
