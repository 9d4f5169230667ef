//! `pade_ss`, `pade_ss_dtau`: the Padé delay model (16)–(18).

use nalgebra::{DMatrix, DVector};
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2};
use pyo3::prelude::*;
use teleop_core::estimation::pade::{self, ContinuousSs, Realization, MAX_ORDER};

use crate::errors::{config_err, IntoPyResult};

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

/// `order` as a `usize`; a negative one is a ConfigError like any out-of-range order.
fn order_arg(py: Python<'_>, order: i64) -> PyResult<usize> {
    usize::try_from(order).map_err(|_| {
        config_err(
            py,
            "order",
            order,
            format!("must be an integer in 1..={MAX_ORDER}"),
        )
    })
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
/// "scaled" (states in the units of u). Raises ConfigError for an invalid tau, order, dt
/// or realization.
#[pyfunction]
#[pyo3(signature = (tau, order, dt = None, realization = "paper"))]
fn pade_ss<'py>(
    py: Python<'py>,
    tau: f64,
    order: i64,
    dt: Option<f64>,
    realization: &str,
) -> PyResult<SsTuple<'py>> {
    let order = order_arg(py, order)?;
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
/// Shapes as pade_ss. Raises ConfigError for an invalid tau, order or realization.
#[pyfunction]
#[pyo3(signature = (tau, order, realization = "paper"))]
fn pade_ss_dtau<'py>(
    py: Python<'py>,
    tau: f64,
    order: i64,
    realization: &str,
) -> PyResult<SsTuple<'py>> {
    let order = order_arg(py, order)?;
    let r = realization_arg(py, realization)?;
    let d = pade::pade_ss_dtau(tau, order, r).py_err(py)?;
    Ok(to_tuple(py, &d))
}
