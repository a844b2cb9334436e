//! `RepetitiveController` and `closed_loop_repetitive`: the repetitive reference modifier in
//! front of the composite controller (see `pms_core::repetitive`).
use crate::composite::PyCompositeController;
use crate::convert::{finite, signal_view};
use crate::plant::PyPlant;
use numpy::{PyArray1, PyArrayMethods, PyUntypedArrayMethods};
use pms_core::composite::LoopBuffers;
use pms_core::repetitive::{
    closed_loop_repetitive as core_loop, RepetitiveConfig, RepetitiveLoopError, RepetitiveOwned,
    RepetitiveReference,
};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

/// c[j] (µm) for r_cmd[j] = r[j] + c[j], a table of `period` samples indexed by the phase
/// j mod N, refreshed once per period: c[j] = Σ q[|m|]·(c + gain·e[· + lead])[j − N + m].
/// `taps` = q[0..=M] (half of the symmetric Q), `ahead` = the composite's preview; needs
/// ahead + M + lead + 1 ≤ period. `step(e)` learns the error of command index k and returns
/// the correction of index k + 1 + ahead. `guard` (≥ 1, inf = off): a period of commands
/// whose error RMS exceeds guard × the best period's puts the best period's table back,
/// halves the relaxation weight a (c ← (1 − a)·c + a·Q(c + gain·e)) and holds the table for
/// one period.
#[pyclass(name = "RepetitiveController", module = "pms._core")]
#[derive(Clone)]
pub struct PyRepetitive {
    pub(crate) inner: RepetitiveOwned,
}

fn f64_vec(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Vec<f64>> {
    Ok(signal_view(obj, name)?
        .as_slice()
        .expect("C-contiguous")
        .to_vec())
}

#[pymethods]
impl PyRepetitive {
    #[new]
    #[pyo3(signature = (period, taps, *, gain=1.0, lead=0, ahead=0, c_max=100.0, table=None,
                        guard=f64::INFINITY))]
    #[allow(clippy::too_many_arguments)] // the constructor's keyword arguments
    fn new(
        period: i64,
        taps: &Bound<'_, PyAny>,
        gain: f64,
        lead: i64,
        ahead: i64,
        c_max: f64,
        table: Option<&Bound<'_, PyAny>>,
        guard: f64,
    ) -> PyResult<Self> {
        if period < 1 || lead < 0 || ahead < 0 {
            return Err(PyValueError::new_err(format!(
                "period must be >= 1 and lead, ahead >= 0, got {period}, {lead}, {ahead}"
            )));
        }
        finite(gain, "gain")?;
        finite(c_max, "c_max")?;
        if guard.is_nan() || guard < 1.0 {
            return Err(PyValueError::new_err(format!(
                "guard must be >= 1 (inf: off), got {guard}"
            )));
        }
        let taps = f64_vec(taps, "taps")?;
        let table = match table {
            Some(t) if !t.is_none() => Some(f64_vec(t, "table")?),
            _ => None,
        };
        if let Some(t) = &table {
            if t.len() != period as usize {
                return Err(PyValueError::new_err(format!(
                    "table must have period = {period} entries, got {}",
                    t.len()
                )));
            }
        }
        let cfg = RepetitiveConfig {
            period: period as usize,
            gain,
            lead: lead as usize,
            ahead: ahead as usize,
            c_max,
            guard,
        };
        RepetitiveOwned::owned(cfg, &taps, table.as_deref())
            .map(|inner| PyRepetitive { inner })
            .map_err(|e| PyValueError::new_err(e.to_string()))
    }

    /// Learn the error of command index k, return the correction of index k + 1 + ahead.
    fn step(&mut self, e: f64) -> f64 {
        self.inner.step(e)
    }
    /// Forget the history (the next step is phase 0 of a new first period); keep the table.
    fn reset(&mut self) {
        self.inner.reset()
    }
    /// Replace the table (period finite values) and reset.
    fn set_table(&mut self, values: &Bound<'_, PyAny>) -> PyResult<()> {
        let v = f64_vec(values, "table")?;
        self.inner
            .set_table(&v)
            .map_err(|e| PyValueError::new_err(format!("table: {e}")))
    }
    /// The correction table (µm), a copy.
    #[getter]
    fn table<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.inner.table())
    }
    /// q[0..=M], a copy.
    #[getter]
    fn taps<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.inner.taps())
    }
    #[getter]
    fn period(&self) -> usize {
        self.inner.config().period
    }
    #[getter]
    fn gain(&self) -> f64 {
        self.inner.config().gain
    }
    #[getter]
    fn lead(&self) -> usize {
        self.inner.config().lead
    }
    #[getter]
    fn ahead(&self) -> usize {
        self.inner.config().ahead
    }
    #[getter]
    fn c_max(&self) -> f64 {
        self.inner.config().c_max
    }
    /// Errors learned since the last reset.
    #[getter]
    fn samples(&self) -> usize {
        self.inner.samples()
    }
    /// The guard ratio (inf: off).
    #[getter]
    fn guard(&self) -> f64 {
        self.inner.config().guard
    }
    /// The relaxation weight a in use (c ← (1 − a)·c + a·Q(c + gain·e)): 1, halved at each
    /// guard trip since the last reset.
    #[getter]
    fn weight(&self) -> f64 {
        self.inner.weight()
    }
    /// Periods that tripped the guard since the last reset.
    #[getter]
    fn trips(&self) -> usize {
        self.inner.trips()
    }
    /// RMS of the best scored period's errors since the last reset (µm; inf before one).
    #[getter]
    fn best_rms(&self) -> f64 {
        self.inner.best_rms()
    }
    fn __repr__(&self) -> String {
        let c = self.inner.config();
        format!(
            "RepetitiveController(period={}, taps={}, gain={}, lead={}, ahead={}, c_max={}, guard={})",
            c.period,
            self.inner.taps().len(),
            c.gain,
            c.lead,
            c.ahead,
            c.c_max,
            c.guard
        )
    }
}

impl_copy!(PyRepetitive);

type Trace4<'py> = (
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
);

/// `closed_loop` with the repetitive reference modifier: the controller reads
/// r_cmd[k + preview] = clip(r + c, lo, hi)[k + preview]; the repetitive controller (reset,
/// table kept; its `ahead` must equal preview) learns e[k] = target[k] − (y[k] + noise[k])
/// from sample `learn_from` on (before it, e = NaN: the start-up from rest is neither learned
/// nor scored by the guard).
/// Returns (y, u, r_f, c): true output, control, filtered command, applied correction.
#[pyfunction]
#[pyo3(signature = (plant, controller, rc, r, target=None, noise=None, preview=0, limits=None,
                    learn_from=0))]
#[allow(clippy::too_many_arguments)]
fn closed_loop_repetitive<'py>(
    py: Python<'py>,
    plant: &Bound<'py, PyPlant>,
    controller: &Bound<'py, PyCompositeController>,
    rc: &Bound<'py, PyRepetitive>,
    r: &Bound<'py, PyAny>,
    target: Option<&Bound<'py, PyAny>>,
    noise: Option<&Bound<'py, PyAny>>,
    preview: i64,
    limits: Option<(f64, f64)>,
    learn_from: usize,
) -> PyResult<Trace4<'py>> {
    let r = signal_view(r, "r")?;
    let n = r.len();
    let target = match target {
        Some(v) if !v.is_none() => signal_view(v, "target")?,
        _ => r.clone(),
    };
    let noise = match noise {
        Some(v) if !v.is_none() => signal_view(v, "noise")?,
        _ => PyArray1::<f64>::zeros(py, n, false).readonly(),
    };
    if noise.len() != n || target.len() != n {
        return Err(PyValueError::new_err(format!(
            "r, target and noise must have the same length, got {}, {} and {}",
            n,
            target.len(),
            noise.len()
        )));
    }
    if preview < 0 {
        return Err(PyValueError::new_err(format!(
            "preview must be >= 0, got {preview}"
        )));
    }
    let (lo, hi) = limits.unwrap_or((f64::NEG_INFINITY, f64::INFINITY));
    if lo.is_nan() || hi.is_nan() || lo > hi {
        return Err(PyValueError::new_err(format!(
            "limits must be (lo, hi) with lo <= hi, got ({lo}, {hi})"
        )));
    }
    let mut p = plant.borrow_mut();
    let mut c = controller.borrow_mut();
    let mut q = rc.borrow_mut();
    if q.inner.config().ahead != preview as usize {
        return Err(PyValueError::new_err(format!(
            "the repetitive controller's ahead ({}) must equal preview ({preview})",
            q.inner.config().ahead
        )));
    }
    let (p, c, q) = (&mut p.inner, &mut c.inner, &mut q.inner);
    let preview = preview as usize;
    let (y, u, rf, cc) = (
        PyArray1::<f64>::zeros(py, n, false),
        PyArray1::<f64>::zeros(py, n, false),
        PyArray1::<f64>::zeros(py, n, false),
        PyArray1::<f64>::zeros(py, n, false),
    );
    let res = {
        let (mut yw, mut uw, mut rw, mut cw) =
            (y.readwrite(), u.readwrite(), rf.readwrite(), cc.readwrite());
        let out = LoopBuffers {
            y: yw.as_slice_mut().expect("new array"),
            u: uw.as_slice_mut().expect("new array"),
            r_f: rw.as_slice_mut().expect("new array"),
        };
        let corr = cw.as_slice_mut().expect("new array");
        let (r, target, noise) = (
            r.as_slice().expect("C-contiguous"),
            target.as_slice().expect("C-contiguous"),
            noise.as_slice().expect("C-contiguous"),
        );
        let reference = RepetitiveReference {
            r,
            target,
            limits: (lo, hi),
            learn_from,
        };
        py.detach(move || core_loop(p, c, q, reference, noise, preview, out, corr))
    };
    match res {
        Ok(()) => Ok((y, u, rf, cc)),
        Err(RepetitiveLoopError::Ahead) => Err(PyValueError::new_err(
            "the repetitive controller's ahead must equal preview",
        )),
        Err(e) => Err(PyValueError::new_err(e.to_string())),
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyRepetitive>()?;
    m.add_function(wrap_pyfunction!(closed_loop_repetitive, m)?)?;
    Ok(())
}
