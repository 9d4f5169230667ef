//! `DelayObserver`: the round-trip delay observer (16)–(20) with re-acquisition.

use numpy::{IntoPyArray, PyArray1, PyArray2, PyArrayMethods};
use pyo3::prelude::*;
use teleop_core::estimation::delay_observer::{
    AnyDelayObserver, DelayObserverSettings, MAX_BANK_SIZE, MAX_TAU,
};
use teleop_core::estimation::pade::MAX_ORDER;
use teleop_core::estimation::{plausible, SIGNAL_MAX};
use teleop_core::sim::stop;

use crate::errors::{
    caught, config_err, input_err, read_covariance, read_series, readers, IntoPyResult,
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
    fn tau0_setting(read_setting) -> f64 = "tau0";
    fn tau_min_setting(read_setting) -> f64 = "tau_min";
    fn tau_max_setting(read_setting) -> f64 = "tau_max";
    fn r_setting(read_setting) -> f64 = "r";
    fn bank_size_setting(read_setting_in) -> usize = "bank_size",
        &format!("must be an integer in 3..={MAX_BANK_SIZE}");
    fn bank_window_setting(read_setting) -> f64 = "bank_window";
    fn detect_window_setting(read_setting) -> f64 = "detect_window";
    fn detect_threshold_setting(read_setting) -> f64 = "detect_threshold";
    fn holdoff_setting(read_setting) -> f64 = "holdoff";
    fn reacquire_setting(read_setting_bool) -> bool = "reacquire";
    fn u_arg(read_arg) -> f64 = "u";
    fn y_arg(read_arg) -> f64 = "y";
}

/// Round-trip delay observer: the Padé model of eqs. (16)-(18) in scaled states, an
/// extended Kalman filter over [w; tau] with tau a random walk (eqs. 19-20), and a change
/// detector that re-acquires tau from a bank of fixed-delay models after a jump.
///
/// u is the master position sent forward at each tick, y the same signal echoed back by
/// the slave. See docs/delay_observer.md.
#[pyclass(module = "teleop_asp._core")]
pub struct DelayObserver {
    inner: AnyDelayObserver,
}

#[allow(clippy::too_many_arguments)]
#[pymethods]
impl DelayObserver {
    #[new]
    #[pyo3(signature = (
        order = 2, dt = 1e-3, tau0 = 0.1, tau_min = 0.01, tau_max = 0.5, q = None, r = 1e-6,
        p0 = None, *, reacquire = true, bank_size = 50, bank_window = 0.02,
        detect_window = 0.02, detect_threshold = 4.0, holdoff = 0.03
    ))]
    fn new(
        py: Python<'_>,
        #[pyo3(from_py_with = order_setting)] order: usize,
        #[pyo3(from_py_with = dt_setting)] dt: f64,
        #[pyo3(from_py_with = tau0_setting)] tau0: f64,
        #[pyo3(from_py_with = tau_min_setting)] tau_min: f64,
        #[pyo3(from_py_with = tau_max_setting)] tau_max: f64,
        q: Option<&Bound<'_, PyAny>>,
        #[pyo3(from_py_with = r_setting)] r: f64,
        p0: Option<&Bound<'_, PyAny>>,
        #[pyo3(from_py_with = reacquire_setting)] reacquire: bool,
        #[pyo3(from_py_with = bank_size_setting)] bank_size: usize,
        #[pyo3(from_py_with = bank_window_setting)] bank_window: f64,
        #[pyo3(from_py_with = detect_window_setting)] detect_window: f64,
        #[pyo3(from_py_with = detect_threshold_setting)] detect_threshold: f64,
        #[pyo3(from_py_with = holdoff_setting)] holdoff: f64,
    ) -> PyResult<Self> {
        if !(1..=MAX_ORDER).contains(&order) {
            return Err(config_err(
                py,
                "order",
                order,
                format!("must be an integer in 1..={MAX_ORDER}"),
            ));
        }
        // bank_size beyond MAX_BANK_SIZE: refused by the settings' validation.
        let mut s = DelayObserverSettings::new(order);
        s.dt = dt;
        s.tau0 = tau0;
        s.tau_min = tau_min;
        s.tau_max = tau_max;
        s.r = r;
        if let Some(q) = q {
            s.q = read_covariance(q, "q", order + 1, false)?;
        }
        if let Some(p0) = p0 {
            s.p0 = read_covariance(p0, "p0", order + 1, true)?;
        }
        s.reacquire = reacquire;
        s.bank_size = bank_size;
        s.bank_window = bank_window;
        s.detect_window = detect_window;
        s.detect_threshold = detect_threshold;
        s.holdoff = holdoff;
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
