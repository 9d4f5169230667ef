//! A scenario from Python, read by the core's one reader (`teleop_core::scenario`): a
//! `Scenario` (through its `to_dict()`), a dict of the same shape, or TOML text. The nested
//! Python values become a TOML table as they are (a bool stays a bool, `None` is `false`),
//! so the core refuses what does not fit, naming the dotted path; missing keys take the
//! core's defaults (`paper_tuned`'s).

use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};
use teleop_core::scenario::Scenario;
use teleop_core::sim::system::SystemSettings;

use crate::errors::{config_err, IntoPyResult};

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(validate_scenario, m)?)?;
    m.add_function(wrap_pyfunction!(scenario_toml, m)?)?;
    Ok(())
}

/// The core's scenario of `obj` (a Scenario, a dict, or TOML text), not yet validated.
pub fn scenario(obj: &Bound<'_, PyAny>) -> PyResult<Scenario> {
    let py = obj.py();
    if let Ok(text) = obj.cast::<PyString>() {
        return Scenario::from_toml(text.to_str()?).py_err(py);
    }
    let refuse = || {
        let kind = obj
            .get_type()
            .name()
            .map_or_else(|_| "?".to_string(), |n| n.to_string());
        config_err(
            py,
            "scenario",
            kind,
            "must be a Scenario, a dict (Scenario.to_dict()) or TOML text",
        )
    };
    let d = if obj.is_instance_of::<PyDict>() {
        obj.clone()
    } else if obj.hasattr("to_dict")? {
        obj.call_method0("to_dict")?
    } else {
        return Err(refuse());
    };
    match value(&d, "")? {
        toml::Value::Table(t) => Scenario::from_table(t).py_err(py),
        _ => Err(refuse()),
    }
}

/// The settings of the simulation and the controllers of `obj` (see [`scenario`]).
pub fn system(obj: &Bound<'_, PyAny>) -> PyResult<SystemSettings> {
    scenario(obj)?.to_system().py_err(obj.py())
}

fn join(path: &str, key: &str) -> String {
    if path.is_empty() {
        key.to_string()
    } else {
        format!("{path}.{key}")
    }
}

/// `obj` as a TOML value, `path` naming it in errors.
fn value(obj: &Bound<'_, PyAny>, path: &str) -> PyResult<toml::Value> {
    let py = obj.py();
    let bad = |why: &str| {
        let shown = obj
            .repr()
            .map_or_else(|_| "?".to_string(), |r| r.to_string());
        config_err(
            py,
            if path.is_empty() { "scenario" } else { path },
            shown,
            why,
        )
    };
    if obj.is_none() {
        return Ok(toml::Value::Boolean(false));
    }
    if let Ok(b) = obj.cast::<PyBool>() {
        return Ok(toml::Value::Boolean(b.is_true()));
    }
    if obj.is_instance_of::<PyInt>() {
        return obj
            .extract::<i64>()
            .map(toml::Value::Integer)
            .map_err(|_| bad("must be an integer within 64 bits"));
    }
    if obj.is_instance_of::<PyFloat>() {
        return Ok(toml::Value::Float(obj.extract::<f64>()?));
    }
    if let Ok(s) = obj.cast::<PyString>() {
        return Ok(toml::Value::String(s.to_str()?.to_string()));
    }
    if let Ok(d) = obj.cast::<PyDict>() {
        let mut t = toml::Table::new();
        for (k, v) in d.iter() {
            let key = k
                .cast::<PyString>()
                .map_err(|_| bad("must have string keys"))?
                .to_str()?
                .to_string();
            let v = value(&v, &join(path, &key))?;
            t.insert(key, v);
        }
        return Ok(toml::Value::Table(t));
    }
    if obj.is_instance_of::<PyList>() || obj.is_instance_of::<PyTuple>() {
        let items = obj
            .try_iter()?
            .enumerate()
            .map(|(i, v)| value(&v?, &format!("{path}[{i}]")))
            .collect::<PyResult<Vec<_>>>()?;
        return Ok(toml::Value::Array(items));
    }
    // A NumPy scalar or array: its builtin value.
    if obj.hasattr("tolist")? {
        let v = obj.call_method0("tolist")?;
        if !v.is(obj) {
            return value(&v, path);
        }
    }
    Err(bad("must be a number, a string, a list or a table of them"))
}

/// Check every setting of a scenario (a Scenario, a dict or TOML text) once, in the core:
/// a ConfigError names the first invalid one by its dotted path ("wall.k_e",
/// "ieaob_s.q[5]"), its value and why.
#[pyfunction]
fn validate_scenario(py: Python<'_>, scenario: &Bound<'_, PyAny>) -> PyResult<()> {
    let s = self::scenario(scenario)?;
    py.detach(|| crate::errors::caught(|| s.validate()))
        .py_err(py)
}

/// A scenario of the core as TOML text: its defaults (`name` None: `paper_tuned`'s, named
/// "custom"), or the preset `name` ("paper", "paper_tuned") with `seed`.
#[pyfunction]
#[pyo3(signature = (name=None, seed=0))]
fn scenario_toml(py: Python<'_>, name: Option<&str>, seed: u64) -> PyResult<String> {
    let s = match name {
        None => Scenario::default(),
        Some(n) => Scenario::preset(n, seed).py_err(py)?,
    };
    s.to_toml().py_err(py)
}
