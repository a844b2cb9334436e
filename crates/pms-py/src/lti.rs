//! `SosFilter` and `StateSpaceFilter`: validated wrappers over `pms_core::lti`.
//!
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2};
use pms_core::lti::{
    Lookahead, Lti, LtiError, Modal, Sos, StateSpace, MAX_MODES, MAX_ORDER, MAX_SECTIONS,
    POLE_TOLERANCE,
};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;

use crate::convert::{run, signal_view, to_f64};

/// The core error as a ValueError, worded as before the core errors named their parameter:
/// callers (pms.io) prefix the field path themselves, and each binding names its own arguments.
fn lti_err(e: LtiError) -> PyErr {
    let msg = match e {
        LtiError::TooLarge { .. } => {
            format!("too many sections (max {MAX_SECTIONS}) or too high an order (max {MAX_ORDER})")
        }
        LtiError::Unstable { .. } => {
            format!("unstable: a pole lies outside the unit circle (|p| > 1 + {POLE_TOLERANCE:e})")
        }
        other => other.reason().to_string(),
    };
    PyValueError::new_err(msg)
}

/// Biquad cascade (scipy's (n, 6) SOS layout), stepped like `scipy.signal.sosfilt`.
#[pyclass(name = "SosFilter", module = "pms._core")]
#[derive(Clone)]
pub struct PySosFilter {
    pub(crate) inner: Sos,
}

#[pymethods]
impl PySosFilter {
    #[new]
    fn new(sos: &Bound<'_, PyAny>) -> PyResult<Self> {
        let (shape, data) = to_f64(sos, "sos")?;
        if shape.len() != 2 || shape[1] != 6 {
            return Err(PyValueError::new_err(format!(
                "sos must have shape (n_sections, 6), got {shape:?}"
            )));
        }
        let rows: Vec<[f64; 6]> = data
            .chunks_exact(6)
            .map(|c| c.try_into().expect("chunk of 6"))
            .collect();
        Ok(PySosFilter {
            inner: Sos::new(&rows).map_err(lti_err)?,
        })
    }

    /// The normalised sections, (n, 6) with a0 = 1.
    #[getter]
    fn sos<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let rows: Vec<f64> = self
            .inner
            .coeffs
            .sections()
            .iter()
            .flat_map(|s| s.row())
            .collect();
        Array2::from_shape_vec((rows.len() / 6, 6), rows)
            .expect("rows of 6")
            .into_pyarray(py)
    }

    #[getter]
    fn n_sections(&self) -> usize {
        self.inner.coeffs.n_sections()
    }

    /// Direct feedthrough (the product of the b0).
    #[getter]
    fn feedthrough(&self) -> f64 {
        self.inner.feedthrough()
    }

    /// Filter `x` (1-D, finite), continuing from the current state.
    fn apply<'py>(
        &mut self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let x = signal_view(x, "x")?;
        Ok(run(py, &mut self.inner, x.as_slice().expect("contiguous")))
    }

    /// Back to rest (zero state).
    fn reset(&mut self) {
        self.inner.reset();
    }

    fn __repr__(&self) -> String {
        format!("SosFilter(n_sections={})", self.inner.coeffs.n_sections())
    }
}

/// SISO state-space system x⁺ = A x + B u, y = C x + D u, stepped like `scipy.signal.dlsim`.
/// `tracking` (optional, n entries) is an anti-windup gain L: as the feedback K of a
/// CompositeController, while u is clipped its state also moves by L (u applied − u wanted).
#[pyclass(name = "StateSpaceFilter", module = "pms._core")]
#[derive(Clone)]
pub struct PyStateSpaceFilter {
    pub(crate) inner: StateSpace,
}

/// Largest |eigenvalue| of the n × n row-major `a`, by LAPACK (numpy.linalg.eigvals, balanced).
fn spectral_radius(py: Python<'_>, a: &[f64], n: usize) -> PyResult<f64> {
    if n == 0 {
        return Ok(0.0);
    }
    let m = Array2::from_shape_vec((n, n), a.to_vec())
        .expect("n*n")
        .into_pyarray(py);
    let np = py.import("numpy")?;
    let eig = np.getattr("linalg")?.call_method1("eigvals", (m,))?;
    np.call_method1("max", (np.call_method1("abs", (eig,))?,))?
        .extract()
}

#[pymethods]
impl PyStateSpaceFilter {
    #[new]
    #[pyo3(signature = (A, B, C, D, tracking=None))]
    #[allow(non_snake_case)]
    fn new(
        py: Python<'_>,
        A: &Bound<'_, PyAny>,
        B: &Bound<'_, PyAny>,
        C: &Bound<'_, PyAny>,
        D: &Bound<'_, PyAny>,
        tracking: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let (sa, a) = to_f64(A, "A")?;
        let (sb, b) = to_f64(B, "B")?;
        let (sc, c) = to_f64(C, "C")?;
        let (sd, d) = to_f64(D, "D")?;
        if sa.len() != 2 || sa[0] != sa[1] {
            return Err(PyValueError::new_err(format!(
                "A must be square (n, n), got {sa:?}"
            )));
        }
        let n = sa[0];
        if n > MAX_ORDER {
            return Err(PyValueError::new_err(format!(
                "order {n} exceeds the maximum {MAX_ORDER}"
            )));
        }
        let b_ok = sb == [n] || sb == [n, 1];
        let c_ok = sc == [n] || sc == [1, n];
        if !b_ok {
            return Err(PyValueError::new_err(format!(
                "B must have shape ({n},) or ({n}, 1) (SISO), got {sb:?}"
            )));
        }
        if !c_ok {
            return Err(PyValueError::new_err(format!(
                "C must have shape ({n},) or (1, {n}) (SISO), got {sc:?}"
            )));
        }
        if d.len() != 1 || sd.len() > 2 {
            return Err(PyValueError::new_err(format!(
                "D must be a scalar (SISO), got shape {sd:?}"
            )));
        }
        for (name, v) in [("A", &a), ("B", &b), ("C", &c), ("D", &d)] {
            if v.iter().any(|x| !x.is_finite()) {
                return Err(PyValueError::new_err(format!("{name} must be finite")));
            }
        }
        let rho = spectral_radius(py, &a, n)?;
        if rho > 1.0 + POLE_TOLERANCE {
            return Err(PyValueError::new_err(format!(
                "unstable: spectral radius of A is {rho} > 1 + {POLE_TOLERANCE:e}"
            )));
        }
        let mut inner = StateSpace::new(&a, &b, &c, d[0]).map_err(lti_err)?;
        if let Some(t) = tracking {
            let (st, l) = to_f64(t, "tracking")?;
            if !(st == [n] || st == [n, 1]) {
                return Err(PyValueError::new_err(format!(
                    "tracking must have shape ({n},) or ({n}, 1), got {st:?}"
                )));
            }
            if l.iter().any(|x| !x.is_finite()) {
                return Err(PyValueError::new_err("tracking must be finite"));
            }
            inner.coeffs = inner.coeffs.with_tracking(&l).map_err(lti_err)?;
        }
        Ok(PyStateSpaceFilter { inner })
    }

    /// The anti-windup tracking gain L as an (n,) array, or None.
    #[getter]
    fn tracking<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray1<f64>>> {
        self.inner
            .coeffs
            .tracking()
            .map(|l| PyArray1::from_slice(py, l))
    }

    #[getter(A)]
    fn a<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let c = &self.inner.coeffs;
        let n = c.order();
        let v: Vec<f64> = (0..n).flat_map(|i| c.a_row(i).to_vec()).collect();
        Array2::from_shape_vec((n, n), v)
            .expect("n*n")
            .into_pyarray(py)
    }
    /// B as an (n, 1) column.
    #[getter(B)]
    fn b<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let b = self.inner.coeffs.b().to_vec();
        Array2::from_shape_vec((b.len(), 1), b)
            .expect("n")
            .into_pyarray(py)
    }
    /// C as a (1, n) row.
    #[getter(C)]
    fn c<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let c = self.inner.coeffs.c().to_vec();
        Array2::from_shape_vec((1, c.len()), c)
            .expect("n")
            .into_pyarray(py)
    }
    #[getter(D)]
    fn d(&self) -> f64 {
        self.inner.coeffs.d()
    }
    #[getter]
    fn order(&self) -> usize {
        self.inner.coeffs.order()
    }

    /// Filter `u` (1-D, finite), continuing from the current state.
    fn apply<'py>(
        &mut self,
        py: Python<'py>,
        u: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let u = signal_view(u, "u")?;
        Ok(run(py, &mut self.inner, u.as_slice().expect("contiguous")))
    }

    /// Back to x = 0.
    fn reset(&mut self) {
        self.inner.reset();
    }

    fn __repr__(&self) -> String {
        format!("StateSpaceFilter(order={})", self.inner.coeffs.order())
    }
}

/// The parallel modal form of a ZOH-sampled continuous system (`pms.lti.modal` builds it
/// from a zpk): real modes `[d, g]` (x ← x + d (u − x), y += g x) and complex-pair sections
/// `[a1 a2 b1 b2]` ((b1 z⁻¹ + b2 z⁻²)/(1 + a1 z⁻¹ + a2 z⁻²), observer form), plus D. Stepped
/// like `scipy.signal.dlsim`.
#[pyclass(name = "ModalFilter", module = "pms._core")]
#[derive(Clone)]
pub struct PyModalFilter {
    pub(crate) inner: Modal,
}

#[pymethods]
impl PyModalFilter {
    #[new]
    #[pyo3(signature = (real, pairs, D = 0.0))]
    #[allow(non_snake_case)]
    fn new(real: &Bound<'_, PyAny>, pairs: &Bound<'_, PyAny>, D: f64) -> PyResult<Self> {
        let (sr, r) = to_f64(real, "real")?;
        let (sp, p) = to_f64(pairs, "pairs")?;
        let rows = |shape: &[usize], width: usize, name: &str| -> PyResult<usize> {
            match shape {
                [n, w] if *w == width => Ok(*n),
                [0] => Ok(0),
                _ => Err(PyValueError::new_err(format!(
                    "{name} must have shape (n, {width}), got {shape:?}"
                ))),
            }
        };
        rows(&sr, 2, "real")?;
        rows(&sp, 4, "pairs")?;
        let real: Vec<[f64; 2]> = r.chunks_exact(2).map(|c| [c[0], c[1]]).collect();
        let pairs: Vec<[f64; 4]> = p
            .chunks_exact(4)
            .map(|c| c.try_into().expect("chunk of 4"))
            .collect();
        let inner = Modal::new(&real, &pairs, D).map_err(|e| match e {
            LtiError::TooLarge { param } => PyValueError::new_err(format!(
                "{param}: at most {MAX_MODES} real modes and {MAX_MODES} pairs, order <= {MAX_ORDER}"
            )),
            other => PyValueError::new_err(format!("{}: {}", other.param(), other.reason())),
        })?;
        Ok(PyModalFilter { inner })
    }

    /// The real modes, (n, 2) rows `[d, g]` (pole 1 − d, DC gain g).
    #[getter]
    fn real<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let v: Vec<f64> = self
            .inner
            .coeffs
            .real()
            .iter()
            .flat_map(|m| [m.d, m.g])
            .collect();
        Array2::from_shape_vec((v.len() / 2, 2), v)
            .expect("rows of 2")
            .into_pyarray(py)
    }
    /// The pair sections, (m, 4) rows `[a1 a2 b1 b2]`.
    #[getter]
    fn pairs<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let v: Vec<f64> = self
            .inner
            .coeffs
            .pairs()
            .iter()
            .flat_map(|m| m.row())
            .collect();
        Array2::from_shape_vec((v.len() / 4, 4), v)
            .expect("rows of 4")
            .into_pyarray(py)
    }
    /// The equivalent block-diagonal (A, B, C, D) (a real mode is A = 1 − d, B = d, C = g —
    /// rounding 1 − d loses the digits the delta form keeps; a pair is [[−a1, 1], [−a2, 0]],
    /// [b1, b2], [1, 0]), for tools that want a matrix.
    fn state_space<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let c = &self.inner.coeffs;
        let n = c.order();
        let (mut a, mut b, mut cc) = (vec![0.0; n * n], vec![0.0; n], vec![0.0; n]);
        for (i, m) in c.real().iter().enumerate() {
            a[i * n + i] = 1.0 - m.d;
            b[i] = m.d;
            cc[i] = m.g;
        }
        for (j, m) in c.pairs().iter().enumerate() {
            let k = c.real().len() + 2 * j;
            let r = m.row();
            a[k * n + k] = -r[0];
            a[k * n + k + 1] = 1.0;
            a[(k + 1) * n + k] = -r[1];
            b[k] = r[2];
            b[k + 1] = r[3];
            cc[k] = 1.0;
        }
        let a = Array2::from_shape_vec((n, n), a)
            .expect("n*n")
            .into_pyarray(py);
        let b = Array2::from_shape_vec((n, 1), b)
            .expect("n")
            .into_pyarray(py);
        let cc = Array2::from_shape_vec((1, n), cc)
            .expect("n")
            .into_pyarray(py);
        Ok((a, b, cc, c.d()).into_pyobject(py)?.into_any())
    }
    /// A of [`state_space`](Self::state_space) (for code that reads a filter's matrices).
    #[getter(A)]
    fn a<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.state_space(py)?.get_item(0)
    }
    /// B of `state_space()`, (n, 1).
    #[getter(B)]
    fn b<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.state_space(py)?.get_item(1)
    }
    /// C of `state_space()`, (1, n).
    #[getter(C)]
    fn c<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.state_space(py)?.get_item(2)
    }
    #[getter(D)]
    fn d(&self) -> f64 {
        self.inner.coeffs.d()
    }
    /// Direct feedthrough D.
    #[getter]
    fn feedthrough(&self) -> f64 {
        self.inner.coeffs.d()
    }
    #[getter]
    fn order(&self) -> usize {
        self.inner.coeffs.order()
    }

    /// Filter `u` (1-D, finite), continuing from the current state.
    fn apply<'py>(
        &mut self,
        py: Python<'py>,
        u: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let u = signal_view(u, "u")?;
        Ok(run(py, &mut self.inner, u.as_slice().expect("contiguous")))
    }

    /// Back to rest.
    fn reset(&mut self) {
        self.inner.reset();
    }

    fn __repr__(&self) -> String {
        let c = &self.inner.coeffs;
        format!(
            "ModalFilter(order={}, real_modes={}, pairs={})",
            c.order(),
            c.real().len(),
            c.pairs().len()
        )
    }
}

/// A SosFilter, StateSpaceFilter or ModalFilter object as a core `Lti` (cloned), or a TypeError.
pub(crate) fn extract_lti(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Lti> {
    if let Ok(f) = obj.cast::<PySosFilter>() {
        return Ok(Lti::Sos(f.borrow().inner));
    }
    if let Ok(f) = obj.cast::<PyStateSpaceFilter>() {
        return Ok(Lti::StateSpace(f.borrow().inner));
    }
    if let Ok(f) = obj.cast::<PyModalFilter>() {
        return Ok(Lti::Modal(f.borrow().inner));
    }
    Err(PyTypeError::new_err(format!(
        "{name} must be a SosFilter or a StateSpaceFilter (or a ModalFilter)"
    )))
}

/// A core `Lti` (cloned, with its state) as a new SosFilter / StateSpaceFilter object.
pub(crate) fn lti_to_py<'py>(py: Python<'py>, lti: &Lti) -> PyResult<Bound<'py, PyAny>> {
    Ok(match lti {
        Lti::Sos(f) => Bound::new(py, PySosFilter { inner: *f })?.into_any(),
        Lti::StateSpace(f) => Bound::new(py, PyStateSpaceFilter { inner: *f })?.into_any(),
        Lti::Modal(f) => Bound::new(py, PyModalFilter { inner: *f })?.into_any(),
    })
}

impl_copy!(PySosFilter);
impl_copy!(PyStateSpaceFilter);
impl_copy!(PyModalFilter);

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PySosFilter>()?;
    m.add_class::<PyStateSpaceFilter>()?;
    m.add_class::<PyModalFilter>()?;
    m.add("MAX_MODES", MAX_MODES)?;
    m.add("MAX_ORDER", MAX_ORDER)?;
    m.add("MAX_SECTIONS", MAX_SECTIONS)?;
    Ok(())
}
