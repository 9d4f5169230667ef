//! `teleop_asp._core`: the PyO3 binding of `teleop-core`.
//!
//! One `*_py.rs` file per exposed family, each with a `register` function; errors map in
//! one place, [`errors`]; long calls release the GIL, stop on Ctrl-C and catch panics in
//! one place, `interrupt`. Binding code never unwraps: a panic would reach Python as
//! `PanicException`.

use pyo3::prelude::*;

mod delay_observer_py;
pub mod errors;
mod ieaob_py;
mod interrupt;
mod net_py;
mod pade_py;
mod scenario_py;
mod soak_py;
mod system_py;

/// Load NumPy's C API and rust-numpy's borrow checking now, at import. Loaded on first use
/// instead, a Ctrl-C pending then (after a long call) would interrupt the Python code
/// they run and rust-numpy would panic; here a failure fails the import, as it should.
fn load_numpy(py: Python<'_>) -> PyResult<()> {
    use numpy::{PyArray1, PyArrayMethods};
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        let a = PyArray1::<f64>::zeros(py, 1, false);
        drop(a.readonly());
    }))
    .map_err(|_| pyo3::exceptions::PyImportError::new_err("NumPy's C API could not be loaded"))
}

/// The extension module `teleop_asp._core`.
#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    load_numpy(m.py())?;
    errors::register(m)?;
    pade_py::register(m)?;
    delay_observer_py::register(m)?;
    ieaob_py::register(m)?;
    scenario_py::register(m)?;
    system_py::register(m)?;
    soak_py::register(m)?;
    net_py::register(m)?;
    Ok(())
}
