//! `teleop_asp._core`: the PyO3 binding of `teleop-core`.
//!
//! One `*_py.rs` file per exposed family, each with a `register` function; errors map in
//! one place, [`errors`]. Binding code never unwraps: a panic would reach Python as
//! `PanicException`.

use pyo3::prelude::*;

mod config;
mod delay_observer_py;
pub mod errors;
mod ieaob_py;
mod pade_py;
mod soak_py;
mod system_py;

/// The extension module `teleop_asp._core`.
#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    errors::register(m)?;
    pade_py::register(m)?;
    delay_observer_py::register(m)?;
    ieaob_py::register(m)?;
    system_py::register(m)?;
    soak_py::register(m)?;
    Ok(())
}
