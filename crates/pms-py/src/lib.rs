//! `pms._core`: thin pyo3 bindings over pms-core. Each file converts, validates,
//! releases the GIL and calls the core; no numerics live here.
use pyo3::prelude::*;

mod composite;
mod convert;
mod lti;
mod plant;
mod preisach;

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    preisach::register(m)?;
    lti::register(m)?;
    plant::register(m)?;
    composite::register(m)?;
    Ok(())
}
