//! `CompositeController` and `closed_loop`: the paper's composite controller over the core blocks.
use crate::convert::{finite, signal_view};
use crate::lti::{extract_lti, lti_to_py};
use crate::plant::PyPlant;
use crate::preisach::PyPreisachInverse;
use numpy::{PyArray1, PyArrayMethods, PyUntypedArrayMethods};
use pms_core::composite::{
    closed_loop as core_loop, Composite, CompositeConfig, LoopBuffers, Observer,
};
use pms_core::lti::Lti;
use pms_core::preisach::PreisachInverse;
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;

type Core = Composite<Lti, Lti, PreisachInverse, Lti>;
/// (y, u, r_f) of a closed-loop run.
type Trace<'py> = (
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
);

/// u = sat[u_min,u_max](Γ̂⁻¹(Ĝ⁻¹F r + R e) + K e), e = F r − y, or with `inner=True`
/// u = sat(Γ̂⁻¹(Ĝ⁻¹F r + K e + R e)); R (`inner_feedback`, µm/µm) is optional. Filters (SosFilter / StateSpaceFilter) and the PreisachInverse
/// are copied in with their current state. Any block may be None (see the module docs of
/// `pms_core::composite`): no F → r_f = r; no inverse filter → Γ̂⁻¹ gets r_f; neither
/// inverse → feedback only; no feedback → feed-forward only. Anti-windup is conditional
/// integration of K and of R. A NaN / inf passed to `step` holds the last u and latches `fault`.
///
/// `observer_model` (Ĝ with its delay, µm → µm, D = 0) and `observer_filter` (Q ≈ Ĝ⁻¹F_d) add
/// the internal-model channel: ŷ = Ĝ Γ̂(u) on the applied u (Γ̂ a copy of the hysteresis
/// inverse's forward memory; u itself without one), d̂ = y − ŷ, and Q d̂ subtracted beside
/// Ĝ⁻¹F r inside Γ̂⁻¹. Both or neither.
#[pyclass(name = "CompositeController", module = "pms._core")]
#[derive(Clone)]
pub struct PyCompositeController {
    pub(crate) inner: Core,
}

fn opt_lti(obj: Option<&Bound<'_, PyAny>>, name: &str) -> PyResult<Option<Lti>> {
    match obj {
        Some(o) if !o.is_none() => Ok(Some(extract_lti(o, name)?)),
        _ => Ok(None),
    }
}

#[pymethods]
impl PyCompositeController {
    #[new]
    #[pyo3(signature = (*, prefilter=None, inverse_filter=None, hysteresis_inverse=None,
                        feedback=None, u_min, u_max, inner=false, anti_windup=true,
                        inner_feedback=None, observer_model=None, observer_filter=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        prefilter: Option<&Bound<'_, PyAny>>,
        inverse_filter: Option<&Bound<'_, PyAny>>,
        hysteresis_inverse: Option<&Bound<'_, PyAny>>,
        feedback: Option<&Bound<'_, PyAny>>,
        u_min: f64,
        u_max: f64,
        inner: bool,
        anti_windup: bool,
        inner_feedback: Option<&Bound<'_, PyAny>>,
        observer_model: Option<&Bound<'_, PyAny>>,
        observer_filter: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        finite(u_min, "u_min")?;
        finite(u_max, "u_max")?;
        let f = opt_lti(prefilter, "prefilter")?;
        let g = opt_lti(inverse_filter, "inverse_filter")?;
        let k = opt_lti(feedback, "feedback")?;
        let r = opt_lti(inner_feedback, "inner_feedback")?;
        let om = opt_lti(observer_model, "observer_model")?;
        let of = opt_lti(observer_filter, "observer_filter")?;
        let h = match hysteresis_inverse {
            Some(o) if !o.is_none() => Some(
                o.cast::<PyPreisachInverse>()
                    .map_err(|_| {
                        PyTypeError::new_err("hysteresis_inverse must be a pms.PreisachInverse")
                    })?
                    .borrow()
                    .inner
                    .clone(),
            ),
            _ => None,
        };
        let mut cfg = CompositeConfig {
            inner,
            anti_windup,
            ..CompositeConfig::new(u_min, u_max)
        };
        if let Some(h) = &h {
            // Γ̂⁻¹ clamps to its grid: saturation there counts for the inner variant's anti-windup.
            let t = h.forward().table();
            cfg.hysteresis_range = (t.u_min(), t.u_max());
        }
        // the channel's Γ̂ starts from Γ̂⁻¹'s forward memory
        let forward = h.as_ref().map(|h| h.forward().clone());
        let inner = Composite::new(f, g, h, k, cfg).map_err(|e| {
            PyValueError::new_err(format!("{e} (got u_min={u_min}, u_max={u_max})"))
        })?;
        let observer = match (om, of) {
            (None, None) => None,
            (Some(m), Some(q)) => Some(
                Observer::new(m, q, forward).map_err(|e| PyValueError::new_err(e.to_string()))?,
            ),
            _ => {
                return Err(PyValueError::new_err(
                    "observer_model, observer_filter: give both (the channel's model Ĝ and its \
                     filter Q) or neither",
                ))
            }
        };
        let inner = inner
            .with_inner_feedback(r)
            .with_observer(observer)
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        Ok(PyCompositeController { inner })
    }

    /// One sample: reference r (µm) and measurement y (µm) → u (V). Non-finite r or y: the
    /// last u is held, no state moves and `fault` latches (until `reset`).
    fn step(&mut self, r: f64, y: f64) -> f64 {
        self.inner.step(r, y)
    }

    /// `step` over 1-D finite arrays r, y of the same length (validated first) → u.
    fn apply<'py>(
        &mut self,
        py: Python<'py>,
        r: &Bound<'py, PyAny>,
        y: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let r = signal_view(r, "r")?;
        let y = signal_view(y, "y")?;
        if r.len() != y.len() {
            return Err(PyValueError::new_err(format!(
                "r and y must have the same length, got {} and {}",
                r.len(),
                y.len()
            )));
        }
        let (r, y) = (
            r.as_slice().expect("C-contiguous"),
            y.as_slice().expect("C-contiguous"),
        );
        let c = &mut self.inner;
        // Output in numpy's memory (see lti::run: fresh Rust Vecs cost page faults).
        let out = PyArray1::<f64>::zeros(py, r.len(), false);
        {
            let mut rw = out.readwrite();
            let u = rw.as_slice_mut().expect("new array");
            py.detach(|| {
                for ((u, r), y) in u.iter_mut().zip(r).zip(y) {
                    *u = c.step(*r, *y);
                }
            });
        }
        Ok(out)
    }

    /// Every block back to rest, fault cleared, last u back to 0 V (clamped into range).
    fn reset(&mut self) {
        self.inner.reset();
    }

    /// True once a non-finite input was seen since the last reset.
    #[getter]
    fn fault(&self) -> bool {
        self.inner.fault()
    }
    #[getter]
    fn u_min(&self) -> f64 {
        self.inner.config().u_min
    }
    #[getter]
    fn u_max(&self) -> f64 {
        self.inner.config().u_max
    }
    #[getter]
    fn inner(&self) -> bool {
        self.inner.config().inner
    }
    #[getter]
    fn anti_windup(&self) -> bool {
        self.inner.config().anti_windup
    }
    /// The prefilter F (a copy with its current state), or None.
    #[getter]
    fn prefilter<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        self.inner.prefilter().map(|f| lti_to_py(py, f)).transpose()
    }
    /// The feed-forward inverse Ĝ⁻¹F (a copy), or None.
    #[getter]
    fn inverse_filter<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        self.inner.inverse().map(|f| lti_to_py(py, f)).transpose()
    }
    /// The hysteresis inverse Γ̂⁻¹ (a copy with its current memory), or None.
    #[getter]
    fn hysteresis_inverse(&self) -> Option<PyPreisachInverse> {
        self.inner
            .hysteresis_inverse()
            .map(|h| PyPreisachInverse { inner: h.clone() })
    }
    /// The feedback K (a copy), or None.
    #[getter]
    fn feedback<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        self.inner.feedback().map(|f| lti_to_py(py, f)).transpose()
    }
    /// The inner feedback R (a copy), or None.
    #[getter]
    fn inner_feedback<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        self.inner
            .inner_feedback()
            .map(|f| lti_to_py(py, f))
            .transpose()
    }
    /// The internal-model channel's model Ĝ (a copy with its state), or None.
    #[getter]
    fn observer_model<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        self.inner
            .observer()
            .map(|o| lti_to_py(py, o.model()))
            .transpose()
    }
    /// The internal-model channel's filter Q ≈ Ĝ⁻¹F_d (a copy), or None.
    #[getter]
    fn observer_filter<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        self.inner
            .observer()
            .map(|o| lti_to_py(py, o.q()))
            .transpose()
    }
    /// The channel's last disturbance estimate d̂ = y − ŷ (µm); 0 without a channel.
    #[getter]
    fn disturbance(&self) -> f64 {
        self.inner.observer().map_or(0.0, |o| o.disturbance())
    }
    /// The last control output u (V).
    #[getter]
    fn last_u(&self) -> f64 {
        self.inner.last_u()
    }
    fn __repr__(&self) -> String {
        let c = self.inner.config();
        format!(
            "CompositeController(u_min={}, u_max={}, inner={}, anti_windup={}, inner_feedback={}, \
             observer={})",
            c.u_min,
            c.u_max,
            c.inner,
            c.anti_windup,
            self.inner.inner_feedback().is_some(),
            self.inner.observer().is_some()
        )
    }
}

/// Run plant and controller together over the reference `r` (µm), both continuing from their
/// state (they are advanced in place). At each k the controller sees y[k] + noise[k] and
/// r[k + preview] (the last sample repeated at the end), after a lead-in: r[0:preview] goes in
/// preview samples before k = 0 (the plant moving, y noiseless, not recorded), so the
/// controller's first input is r[0], not a step to r[preview]. Returns (y, u, r_f): the true output
/// (µm, noise-free), the control (V) and the filtered reference F r (µm).
#[pyfunction]
#[pyo3(signature = (plant, controller, r, noise=None, preview=0))]
fn closed_loop<'py>(
    py: Python<'py>,
    plant: &Bound<'py, PyPlant>,
    controller: &Bound<'py, PyCompositeController>,
    r: &Bound<'py, PyAny>,
    noise: Option<&Bound<'py, PyAny>>,
    preview: i64,
) -> PyResult<Trace<'py>> {
    let r = signal_view(r, "r")?;
    let n = r.len();
    // Absent noise and the outputs live in numpy's memory (see lti::run).
    let noise = match noise {
        Some(v) if !v.is_none() => signal_view(v, "noise")?,
        _ => PyArray1::<f64>::zeros(py, n, false).readonly(),
    };
    if noise.len() != n {
        return Err(PyValueError::new_err(format!(
            "r and noise must have the same length, got {} and {}",
            n,
            noise.len()
        )));
    }
    if preview < 0 {
        return Err(PyValueError::new_err(format!(
            "preview must be >= 0, got {preview}"
        )));
    }
    let mut p = plant.borrow_mut();
    if !p.inner.strictly_proper() {
        return Err(PyValueError::new_err(
            "the plant's linear part must have D = 0 for a closed loop (y[k] is read before u[k])",
        ));
    }
    let mut c = controller.borrow_mut();
    let (p, c) = (&mut p.inner, &mut c.inner);
    let preview = preview as usize;
    let (y, u, rf) = (
        PyArray1::<f64>::zeros(py, n, false),
        PyArray1::<f64>::zeros(py, n, false),
        PyArray1::<f64>::zeros(py, n, false),
    );
    {
        let (mut yw, mut uw, mut rw) = (y.readwrite(), u.readwrite(), rf.readwrite());
        let out = LoopBuffers {
            y: yw.as_slice_mut().expect("new array"),
            u: uw.as_slice_mut().expect("new array"),
            r_f: rw.as_slice_mut().expect("new array"),
        };
        let (r, noise) = (
            r.as_slice().expect("C-contiguous"),
            noise.as_slice().expect("C-contiguous"),
        );
        py.detach(move || core_loop(p, c, r, noise, preview, out))
            .expect("validated above");
    }
    Ok((y, u, rf))
}

impl_copy!(PyCompositeController);

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyCompositeController>()?;
    m.add_function(wrap_pyfunction!(closed_loop, m)?)?;
    Ok(())
}
