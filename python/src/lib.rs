//! The `tfstl._tfstl` extension module: the runtime's STL engine, blobs, controllers and the
//! host tools' commands, for Python (`python/tfstl/` wraps it; see its docstrings).

mod blob;
mod commands;
mod controller;
mod host;
mod signals;
mod spec;

use pyo3::prelude::*;

/// The extension module.
#[pymodule]
fn _tfstl(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_class::<spec::Spec>()?;
    m.add_class::<blob::Blob>()?;
    m.add_class::<controller::Controller>()?;
    m.add_class::<controller::StepReport>()?;
    m.add_function(wrap_pyfunction!(commands::_rollout, m)?)?;
    m.add_function(wrap_pyfunction!(commands::_simulate, m)?)?;
    m.add_function(wrap_pyfunction!(commands::_convert, m)?)?;
    m.add_function(wrap_pyfunction!(commands::_write_safetensors, m)?)?;
    Ok(())
}
