//! `soak`: a long run that keeps running checks, extremes and a decimated sample instead
//! of the whole log (`teleop_core::sim::soak`).

use numpy::IntoPyArray;
use pyo3::prelude::*;
use pyo3::types::{IntoPyDict, PyBool, PyDict, PyList};
use teleop_core::sim::soak::{soak_with, SoakReport, NAN_BY_DESIGN, OBSERVERS, PARAMS};

use crate::errors::input_err;
use crate::interrupt::run_detached;
use crate::scenario_py;

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(soak, m)?)?;
    Ok(())
}

/// A whole number >= 1 for argument `field`, else an InputError naming it.
fn count(py: Python<'_>, obj: &Bound<'_, PyAny>, field: &str) -> PyResult<u64> {
    if obj.is_instance_of::<PyBool>() {
        return Err(input_err(py, field, "must be an int >= 1, got a bool"));
    }
    let v: i128 = obj.extract().map_err(|_| {
        input_err(
            py,
            field,
            format!("must be an int >= 1, got {}", type_name(obj)),
        )
    })?;
    if v < 1 {
        return Err(input_err(py, field, format!("must be >= 1, got {v}")));
    }
    u64::try_from(v).map_err(|_| input_err(py, field, format!("too large: {v}")))
}

fn type_name(obj: &Bound<'_, PyAny>) -> String {
    obj.get_type()
        .name()
        .map_or_else(|_| "?".to_owned(), |n| n.to_string())
}

/// Run a scenario (a Scenario or its to_dict()) for `ticks` ticks (its duration is
/// ignored), the GIL released, without keeping its log: every tick the record's values
/// are checked finite (the NaN-by-design ones may be NaN), each observer's covariance for
/// a Cholesky factor and symmetry, and the extremes of the estimates, torques, positions
/// and covariance diagonals kept; every `every` ticks the covariances' eigenvalues are
/// computed and a row of samples kept.
///
/// Returns a dict of the summary figures, with "samples" (a dict of float64 arrays of
/// shape (ceil(ticks / every),)), "counters" (the system's counters, as simulate's) and
/// "fault" (None or the message of the fault that stopped the controllers). ticks or
/// every not an int >= 1 raises InputError, as does a comparison controller (it has no
/// observers to check); invalid settings raise ConfigError. Ctrl-C stops it
/// (KeyboardInterrupt).
#[pyfunction]
#[pyo3(signature = (scenario, ticks, every=None), text_signature = "(scenario, ticks, every=10000)")]
fn soak<'py>(
    py: Python<'py>,
    scenario: &Bound<'py, PyAny>,
    ticks: &Bound<'py, PyAny>,
    every: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    let ticks = count(py, ticks, "ticks")?;
    let every = match every {
        None => 10_000,
        Some(e) => count(py, e, "every")?,
    };
    let settings = scenario_py::system(scenario)?;
    let report = run_detached(py, |halt| soak_with(&settings, ticks, every, halt))?;
    report_to_py(py, report)
}

fn report_to_py(py: Python<'_>, r: SoakReport) -> PyResult<Bound<'_, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("ticks", r.ticks)?;
    d.set_item("every", r.every)?;
    d.set_item("dt", r.dt)?;
    d.set_item("duration", r.ticks as f64 * r.dt)?;
    d.set_item("non_finite_ticks", r.non_finite_ticks)?;
    d.set_item("first_non_finite_tick", r.first_non_finite.map(|(k, _)| k))?;
    d.set_item(
        "first_non_finite_column",
        r.first_non_finite.map(|(_, c)| c),
    )?;
    d.set_item("nan_by_design", PyList::new(py, NAN_BY_DESIGN)?)?;
    for (obs, c) in OBSERVERS.iter().zip(&r.covariance) {
        // "ieaob_m" -> "_m".
        let sfx = obs.trim_start_matches("ieaob");
        d.set_item(format!("p_not_pd_ticks{sfx}"), c.not_pd_ticks)?;
        d.set_item(format!("p_first_not_pd{sfx}"), c.first_not_pd)?;
        d.set_item(format!("p_max_asymmetry{sfx}"), c.max_asymmetry)?;
        d.set_item(format!("p_min_eig{sfx}"), c.min_eig)?;
        d.set_item(format!("p_max_eig{sfx}"), c.max_eig)?;
        d.set_item(format!("p_min_corr_eig{sfx}"), c.min_corr_eig)?;
        let lo: Vec<f64> = c.diag.iter().map(|x| x.min).collect();
        let hi: Vec<f64> = c.diag.iter().map(|x| x.max).collect();
        d.set_item(
            format!("p_max_diag{sfx}"),
            hi.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        )?;
        d.set_item(format!("p_diag_min{sfx}"), lo.into_pyarray(py))?;
        d.set_item(format!("p_diag_max{sfx}"), hi.into_pyarray(py))?;
    }
    for (name, x) in PARAMS.iter().zip(&r.params) {
        d.set_item(format!("{name}_min"), x.min)?;
        d.set_item(format!("{name}_max"), x.max)?;
    }
    for (i, sfx) in ["_m", "_s"].into_iter().enumerate() {
        d.set_item(format!("torque_limit{sfx}"), r.torque_limit[i])?;
        d.set_item(format!("max_abs_t{sfx}"), r.max_abs_torque[i])?;
        d.set_item(format!("saturated_ticks{sfx}"), r.saturated_ticks[i])?;
        d.set_item(format!("max_abs_q{sfx}"), r.max_abs_q[i])?;
    }
    d.set_item("max_abs_q_err", r.max_abs_q_err)?;
    d.set_item("contact_ticks", r.contact_ticks)?;
    d.set_item("contact_entries", r.contact_entries)?;
    let samples = PyDict::new(py);
    for (name, col) in r.sample_names.iter().zip(r.samples) {
        samples.set_item(*name, col.into_pyarray(py))?;
    }
    d.set_item("samples", samples)?;
    d.set_item("counters", r.counters.into_py_dict(py)?)?;
    d.set_item("fault", r.fault.map(|(_, e)| e.to_string()))?;
    Ok(d)
}
