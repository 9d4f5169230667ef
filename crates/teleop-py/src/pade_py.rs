//! `pade_ss`, `pade_ss_dtau`: the Padé delay model (16)–(18).

use nalgebra::{DMatrix, DVector};
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2};
use pyo3::prelude::*;
use teleop_core::estimation::pade::{self, ContinuousSs, Realization, MAX_ORDER};

use crate::errors::{read_setting, readers, IntoPyResult};

type SsTuple<'py> = (
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    f64,
);

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(pade_ss, m)?)?;
    m.add_function(wrap_pyfunction!(pade_ss_dtau, m)?)?;
    m.add("PADE_MAX_ORDER", MAX_ORDER)?;
    Ok(())
}

readers! {
    fn tau_setting(read_setting) -> f64 = "tau";
    // A negative order, or one beyond usize, is a ConfigError like any out-of-range order
    // (pade::pade_ss refuses the rest).
    fn order_setting(read_setting_in) -> usize = "order",
        &format!("must be an integer in 1..={MAX_ORDER}");
}

/// `dt` (None: continuous time) as a setting.
fn dt_setting(dt: Option<&Bound<'_, PyAny>>) -> PyResult<Option<f64>> {
    dt.map(|d| read_setting(d, "dt")).transpose()
}

fn realization_arg(py: Python<'_>, realization: &str) -> PyResult<Realization> {
    realization.parse::<Realization>().py_err(py)
}

fn mat<'py>(py: Python<'py>, a: &DMatrix<f64>) -> Bound<'py, PyArray2<f64>> {
    Array2::from_shape_fn(a.shape(), |(i, j)| a[(i, j)]).into_pyarray(py)
}

fn vec1<'py>(py: Python<'py>, v: &DVector<f64>) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_slice(py, v.as_slice())
}

fn to_tuple<'py>(py: Python<'py>, ss: &ContinuousSs) -> SsTuple<'py> {
    (mat(py, &ss.a), vec1(py, &ss.b), vec1(py, &ss.c), ss.d)
}

/// Padé approximation of e^{-tau s} of the given order in state space, eqs. (16)-(18).
///
/// Returns (A, B, C, D): A (n, n), B (n,), C (n,) float64 arrays and D a float; with dt,
/// the zero-order-hold discretisation (Ad, Bd, C, D). realization is "paper" (eq. 18) or
/// "scaled" (states in the units of u). Raises ConfigError for an invalid tau (one so
/// small that the matrices would not be finite included), order, dt (one so large that
/// A dt would not be finite included) or realization.
#[pyfunction]
#[pyo3(signature = (tau, order, dt = None, realization = "paper"))]
fn pade_ss<'py>(
    py: Python<'py>,
    #[pyo3(from_py_with = tau_setting)] tau: f64,
    #[pyo3(from_py_with = order_setting)] order: usize,
    dt: Option<&Bound<'py, PyAny>>,
    realization: &str,
) -> PyResult<SsTuple<'py>> {
    let dt = dt_setting(dt)?;
    let r = realization_arg(py, realization)?;
    let ss = pade::pade_ss(tau, order, r).py_err(py)?;
    match dt {
        None => Ok(to_tuple(py, &ss)),
        Some(dt) => {
            let d = pade::c2d_zoh(&ss, dt).py_err(py)?;
            Ok((mat(py, &d.ad), vec1(py, &d.bd), vec1(py, &d.c), d.d))
        }
    }
}

/// Exact derivatives (dA/dtau, dB/dtau, dC/dtau, dD/dtau = 0.0) of pade_ss.
///
/// Shapes as pade_ss. Raises ConfigError for an invalid tau (one so small that the
/// derivatives would not be finite included), order or realization.
#[pyfunction]
#[pyo3(signature = (tau, order, realization = "paper"))]
fn pade_ss_dtau<'py>(
    py: Python<'py>,
    #[pyo3(from_py_with = tau_setting)] tau: f64,
    #[pyo3(from_py_with = order_setting)] order: usize,
    realization: &str,
) -> PyResult<SsTuple<'py>> {
    let r = realization_arg(py, realization)?;
    let d = pade::pade_ss_dtau(tau, order, r).py_err(py)?;
    Ok(to_tuple(py, &d))
}
