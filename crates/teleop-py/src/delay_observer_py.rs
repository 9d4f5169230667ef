//! `DelayObserver`: the round-trip delay observer (16)–(20) with re-acquisition.

use numpy::{IntoPyArray, PyArray1, PyArray2, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyMapping};
use teleop_core::estimation::delay_observer::{AnyDelayObserver, DelayObserverSettings, MAX_TAU};
use teleop_core::estimation::pade::MAX_ORDER;
use teleop_core::estimation::{plausible, SIGNAL_MAX};
use teleop_core::sim::stop;

use crate::errors::{
    caught, config_err, input_err, read_covariance, read_series, read_setting, read_setting_bool,
    readers, IntoPyResult,
};
use crate::interrupt::run_detached;

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("MAX_TAU", MAX_TAU)?;
    m.add("SIGNAL_MAX", SIGNAL_MAX)?;
    m.add_class::<DelayObserver>()
}

readers! {
    fn order_setting(read_setting_in) -> usize = "order",
        &format!("must be an integer in 1..={MAX_ORDER}");
    fn dt_setting(read_setting) -> f64 = "dt";
    fn u_arg(read_arg) -> f64 = "u";
    fn y_arg(read_arg) -> f64 = "y";
}

/// The Padé order of a table that does not state one: the paper's.
const DEFAULT_ORDER: usize = 2;

/// `obj` as a dict of settings: a mapping as it is, a dataclass (`DelayObserverCfg`)
/// through `dataclasses.asdict`.
fn table_of<'py>(obj: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyDict>> {
    let py = obj.py();
    let table = PyDict::new(py);
    if let Ok(m) = obj.cast::<PyMapping>() {
        table.update(m)?;
    } else if obj.hasattr("__dataclass_fields__")? {
        let d = py.import("dataclasses")?.call_method1("asdict", (obj,))?;
        table.update(d.cast::<PyMapping>()?)?;
    } else {
        let kind = obj
            .get_type()
            .name()
            .map_or_else(|_| "?".into(), |n| n.to_string());
        return Err(config_err(
            py,
            "settings",
            kind,
            "must be a dict of settings or a DelayObserverCfg",
        ));
    }
    Ok(table)
}

/// `table[key]`, removed from it (`None` for a missing key).
fn take<'py>(table: &Bound<'py, PyDict>, key: &str) -> PyResult<Option<Bound<'py, PyAny>>> {
    let v = table.get_item(key)?;
    if v.is_some() {
        table.del_item(key)?;
    }
    Ok(v)
}

/// The settings of `table` over the defaults of Padé order `order`, through the core's
/// serde `DelayObserverSettings`: each value is read as the type of its default (so an
/// unknown key, a bool for a number or a float for an integer is refused by name), then
/// the whole table deserialized. `dt`, `order`, `q` and `p0` are read before.
fn settings_of(table: &Bound<'_, PyDict>, order: usize) -> PyResult<DelayObserverSettings> {
    let py = table.py();
    let bad = |field: &str, v: &Bound<'_, PyAny>, why: &str| {
        let shown = v.repr().map_or_else(|_| "?".into(), |r| r.to_string());
        config_err(py, field, shown, why)
    };
    let defaults = DelayObserverSettings::new(order);
    let mut merged = toml::Table::try_from(&defaults)
        .map_err(|e| config_err(py, "settings", "defaults", e.to_string()))?;
    for (k, v) in table.iter() {
        let key = k.str()?.to_string();
        let value = match merged.get(&key) {
            Some(toml::Value::Float(_)) => toml::Value::Float(read_setting(&v, &key)?),
            Some(toml::Value::Boolean(_)) => toml::Value::Boolean(read_setting_bool(&v, &key)?),
            Some(toml::Value::Integer(_)) => {
                let n: u64 = read_setting(&v, &key)?;
                toml::Value::Integer(
                    i64::try_from(n)
                        .map_err(|_| bad(&key, &v, "must be an integer below 2**63"))?,
                )
            }
            _ => return Err(bad(&key, &v, "unknown setting")),
        };
        merged.insert(key, value);
    }
    let mut s: DelayObserverSettings = toml::Value::Table(merged)
        .try_into()
        .map_err(|e: toml::de::Error| config_err(py, "settings", "table", e.to_string()))?;
    s.dt = defaults.dt;
    Ok(s)
}

/// Round-trip delay observer: the Padé model of eqs. (16)-(18) in scaled states, an
/// extended Kalman filter over [w; tau] with tau a random walk (eqs. 19-20), and a change
/// detector that re-acquires tau from a bank of fixed-delay models after a jump.
///
/// u is the master position sent forward at each tick, y the same signal echoed back by
/// the slave. The settings are those of a scenario's delay_observer table (a dict, or a
/// DelayObserverCfg), keywords over it, plus the tick dt; what neither states takes the
/// defaults of its order (order 2 if unstated). q and p0 may be full matrices as well as
/// diagonals. See docs/delay_observer.md.
#[pyclass(module = "teleop_asp._core")]
pub struct DelayObserver {
    inner: AnyDelayObserver,
}

#[pymethods]
impl DelayObserver {
    #[new]
    #[pyo3(signature = (settings = None, /, **overrides))]
    fn new(
        py: Python<'_>,
        settings: Option<&Bound<'_, PyAny>>,
        overrides: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let table = match settings.filter(|o| !o.is_none()) {
            Some(obj) => table_of(obj)?,
            None => PyDict::new(py),
        };
        if let Some(o) = overrides {
            table.update(o.as_mapping())?;
        }
        let dt = take(&table, "dt")?.map(|o| dt_setting(&o)).transpose()?;
        let order = take(&table, "order")?
            .map(|o| order_setting(&o))
            .transpose()?
            .unwrap_or(DEFAULT_ORDER);
        if !(1..=MAX_ORDER).contains(&order) {
            return Err(config_err(
                py,
                "order",
                order,
                format!("must be an integer in 1..={MAX_ORDER}"),
            ));
        }
        // A covariance of None is its default.
        let q = take(&table, "q")?.filter(|v| !v.is_none());
        let p0 = take(&table, "p0")?.filter(|v| !v.is_none());
        // bank_size beyond MAX_BANK_SIZE: refused by the settings' validation.
        let mut s = settings_of(&table, order)?;
        if let Some(dt) = dt {
            s.dt = dt;
        }
        if let Some(q) = q {
            s.q = read_covariance(&q, "q", order + 1, false)?;
        }
        if let Some(p0) = p0 {
            s.p0 = read_covariance(&p0, "p0", order + 1, true)?;
        }
        Ok(Self {
            inner: AnyDelayObserver::new(&s).py_err(py)?,
        })
    }

    /// The settings printed in section IV.A (order 2, R_t = 1e-4,
    /// Q_t = diag(1e-7, 1e-7, 1e-6), P_t0 = diag(1e-6, 1e-6, 1e-4), no re-acquisition;
    /// the printed initial delay 0 is read as tau_min).
    #[classmethod]
    #[pyo3(signature = (dt = 1e-3))]
    fn paper(
        _cls: &Bound<'_, pyo3::types::PyType>,
        py: Python<'_>,
        #[pyo3(from_py_with = dt_setting)] dt: f64,
    ) -> PyResult<Self> {
        Ok(Self {
            inner: AnyDelayObserver::new(&DelayObserverSettings::paper(dt)).py_err(py)?,
        })
    }

    /// One tick: fuse the echo y, then propagate with the sent position u, then check the
    /// observer's health (a fault is recovered from, counted in .recoveries). Returns the
    /// delay estimate in seconds, within [tau_min, tau_max]. A y that is NaN, infinite or
    /// beyond SIGNAL_MAX (1e6) skips the update (counted in .skipped); such a u raises
    /// InputError and leaves the observer untouched.
    fn step(
        &mut self,
        py: Python<'_>,
        #[pyo3(from_py_with = u_arg)] u: f64,
        #[pyo3(from_py_with = y_arg)] y: f64,
    ) -> PyResult<f64> {
        caught(|| self.inner.step(u, y)).py_err(py)
    }

    /// Step over whole arrays u (T,) and y (T,) in one call, the GIL released; returns
    /// the estimates (T,). Anything that is not a 1-D array of numbers (a 2-D one, strings,
    /// bools) raises InputError, as does a u that is not finite or beyond SIGNAL_MAX
    /// anywhere, before any tick runs. Ctrl-C stops it (KeyboardInterrupt) with the ticks
    /// before taken.
    fn run<'py>(
        &mut self,
        py: Python<'py>,
        u: &Bound<'py, PyAny>,
        y: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let u = read_series(u, "u", false)?;
        let y = read_series(y, "y", false)?;
        if u.len() != y.len() {
            return Err(input_err(
                py,
                "y",
                format!("must have the length of u ({}), got {}", u.len(), y.len()),
            ));
        }
        if let Some(i) = u.iter().position(|v| !v.is_finite()) {
            return Err(input_err(py, &format!("u[{i}]"), "must be finite"));
        }
        if let Some(i) = u.iter().position(|v| !plausible(*v)) {
            return Err(input_err(
                py,
                &format!("u[{i}]"),
                format!("must be within +-{SIGNAL_MAX:e} (the plausibility bound)"),
            ));
        }
        let inner = &mut self.inner;
        let out = run_detached(py, move |halt| {
            let mut out = Vec::with_capacity(u.len());
            for (k, (&uk, &yk)) in (0u64..).zip(u.iter().zip(y.iter())) {
                stop::check(halt, k)?;
                out.push(inner.step(uk, yk)?);
            }
            Ok(out)
        })?;
        Ok(out.into_pyarray(py))
    }

    /// Delay estimate (s).
    #[getter]
    fn tau(&self) -> f64 {
        self.inner.tau()
    }

    /// State estimate [w; tau], shape (order + 1,).
    #[getter]
    fn x<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.inner.x_vec().into_pyarray(py)
    }

    /// Covariance of [w; tau], shape (order + 1, order + 1).
    #[getter(P)]
    fn p<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let s = self.inner.settings().order + 1;
        self.inner.p_row_major().into_pyarray(py).reshape([s, s])
    }

    /// Measurements skipped (echoes that are NaN, infinite or beyond SIGNAL_MAX).
    #[getter]
    fn skipped(&self) -> u64 {
        self.inner.skipped()
    }

    /// Re-acquisitions made by the change detector.
    #[getter]
    fn reacquisitions(&self) -> u64 {
        self.inner.reacquisitions()
    }

    /// Recoveries from a health fault: P, x or tau not finite, P asymmetric or not
    /// positive definite, the variance of tau or of the predicted echo unbounded
    /// (docs/delay_observer.md).
    #[getter]
    fn recoveries(&self) -> u64 {
        self.inner.recoveries()
    }

    /// Averaged normalised innovation squared watched by the change detector.
    #[getter]
    fn nis_avg(&self) -> f64 {
        self.inner.nis_avg()
    }

    /// Padé order.
    #[getter]
    fn order(&self) -> usize {
        self.inner.settings().order
    }

    /// Tick (s).
    #[getter]
    fn dt(&self) -> f64 {
        self.inner.settings().dt
    }

    /// Lower bound of the estimate (s).
    #[getter]
    fn tau_min(&self) -> f64 {
        self.inner.settings().tau_min
    }

    /// Upper bound of the estimate (s).
    #[getter]
    fn tau_max(&self) -> f64 {
        self.inner.settings().tau_max
    }

    fn __repr__(&self) -> String {
        let s = self.inner.settings();
        format!(
            "DelayObserver(order={}, dt={}, tau={:.6}, tau_min={}, tau_max={}, reacquire={})",
            s.order,
            s.dt,
            self.inner.tau(),
            s.tau_min,
            s.tau_max,
            if s.reacquire { "True" } else { "False" }
        )
    }
}
