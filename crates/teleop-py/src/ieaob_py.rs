//! `Ieaob`: the IEAOB (3), (13), (21)–(23) of the 1-DOF Phantom joint (37).

use nalgebra::{SMatrix, SVector, Vector1};
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2};
use pyo3::prelude::*;
use pyo3::types::PyType;
use teleop_core::estimation::ieaob::{IeaobSettings, JumpSettings, PhantomJoint1Ieaob, Side};
use teleop_core::estimation::{plausible, SIGNAL_MAX};
use teleop_core::model::PhantomJoint1;
use teleop_core::sim::stop;

use crate::errors::{
    caught, input_err, read_covariance, read_scalar, read_series, read_setting, read_vec, readers,
    IntoPyResult,
};
use crate::interrupt::run_detached;

const S: usize = 6;

readers! {
    fn dt_setting(read_setting) -> f64 = "dt";
    fn eps_setting(read_setting) -> f64 = "eps";
    fn m_min_setting(read_setting) -> f64 = "m_min";
    fn cusum_drift_setting(read_setting) -> f64 = "cusum_drift";
    fn cusum_threshold_setting(read_setting) -> f64 = "cusum_threshold";
    fn jump_var_q_setting(read_setting) -> f64 = "jump_var_q";
    fn jump_var_qd_setting(read_setting) -> f64 = "jump_var_qd";
    fn jump_var_t_setting(read_setting) -> f64 = "jump_var_t";
    // A negative refractory, or one beyond u32, is a ConfigError.
    fn refractory_setting(read_setting) -> u32 = "refractory";
    fn detect_setting(read_setting_bool) -> bool = "detect";
    fn side_setting(read_setting_str) -> String = "side";
}

/// The shapes of one value (y, u in step; r): a number, or shape (), (1,), (1, 1).
const ONE: &[&[usize]] = &[&[], &[1], &[1, 1]];

/// An optional float setting (None: not set).
fn opt_setting(obj: Option<&Bound<'_, PyAny>>, field: &str) -> PyResult<Option<f64>> {
    obj.map(|o| read_setting(o, field)).transpose()
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Ieaob>()
}

fn to_static(m: &nalgebra::DMatrix<f64>) -> SMatrix<f64, S, S> {
    SMatrix::from_fn(|i, j| m[(i, j)])
}

/// The IEAOB of one 1-DOF Phantom joint (eqs. 3, 13, 21-23, 37): an extended Kalman
/// filter over X = [q, qd, M, v_v, v_c, T_ext] with the measurement y = q + noise.
///
/// side is "master" (+T_h) or "slave" (-T_e, also the VIM's virtual slave). x0, q, r,
/// p0 default to the tuned settings of docs/ieaob.md with that side's x0 of section IV.A;
/// q is the variance added per tick (Q_c = q / dt), r the variance of one measurement
/// (rad^2). q and p0 are a length-6 diagonal or a 6x6 matrix. Beyond the paper, a CUSUM
/// test on the normalised innovation (cusum_drift, cusum_threshold) detects an unexplained
/// force and re-opens the variances of q, qd and T_ext (jump_var_q, jump_var_qd,
/// jump_var_t), then rests for refractory ticks; detect=False turns it off. learn_gate
/// (N m) holds the parameters while |T_ext| exceeds it or the detector rests, and
/// contact_q_t replaces q[5] while they are held (docs/ieaob.md). Ieaob.paper()
/// gives section IV.A as printed.
#[pyclass(module = "teleop_asp._core")]
pub struct Ieaob {
    inner: PhantomJoint1Ieaob,
}

#[allow(clippy::too_many_arguments)]
#[pymethods]
impl Ieaob {
    #[new]
    #[pyo3(signature = (
        side, dt = 1e-3, x0 = None, q = None, r = None, p0 = None, *, eps = 1e-3,
        m_min = 1e-5, detect = true, cusum_drift = 0.5, cusum_threshold = 10.0,
        jump_var_q = 1e-6, jump_var_qd = 1e-2, jump_var_t = 1e-4, refractory = 200,
        learn_gate = None, contact_q_t = None
    ))]
    fn new(
        py: Python<'_>,
        #[pyo3(from_py_with = side_setting)] side: String,
        #[pyo3(from_py_with = dt_setting)] dt: f64,
        x0: Option<&Bound<'_, PyAny>>,
        q: Option<&Bound<'_, PyAny>>,
        r: Option<&Bound<'_, PyAny>>,
        p0: Option<&Bound<'_, PyAny>>,
        #[pyo3(from_py_with = eps_setting)] eps: f64,
        #[pyo3(from_py_with = m_min_setting)] m_min: f64,
        #[pyo3(from_py_with = detect_setting)] detect: bool,
        #[pyo3(from_py_with = cusum_drift_setting)] cusum_drift: f64,
        #[pyo3(from_py_with = cusum_threshold_setting)] cusum_threshold: f64,
        #[pyo3(from_py_with = jump_var_q_setting)] jump_var_q: f64,
        #[pyo3(from_py_with = jump_var_qd_setting)] jump_var_qd: f64,
        #[pyo3(from_py_with = jump_var_t_setting)] jump_var_t: f64,
        #[pyo3(from_py_with = refractory_setting)] refractory: u32,
        learn_gate: Option<&Bound<'_, PyAny>>,
        contact_q_t: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let learn_gate = opt_setting(learn_gate, "learn_gate")?;
        let contact_q_t = opt_setting(contact_q_t, "contact_q_t")?;
        let side: Side = side.parse().py_err(py)?;
        let mut s = IeaobSettings::phantom(side, dt);
        if let Some(x0) = x0 {
            s.x0 = SVector::from_column_slice(&read_vec(x0, "x0", S)?);
        }
        if let Some(q) = q {
            s.q = to_static(&read_covariance(q, "q", S, false)?);
        }
        if let Some(r) = r {
            s.r = SMatrix::<f64, 1, 1>::new(read_scalar(r, "r", ONE, "(1, 1)")?);
        }
        if let Some(p0) = p0 {
            s.p0 = to_static(&read_covariance(p0, "p0", S, true)?);
        }
        s.eps = eps;
        s.jump = detect.then_some(JumpSettings {
            drift: cusum_drift,
            threshold: cusum_threshold,
            var_q: jump_var_q,
            var_qd: jump_var_qd,
            var_t: jump_var_t,
            refractory,
        });
        s.learn_gate = learn_gate;
        s.contact_q_t = contact_q_t;
        let model = PhantomJoint1::new(m_min).py_err(py)?;
        Ok(Self {
            inner: PhantomJoint1Ieaob::new(model, side, s).py_err(py)?,
        })
    }

    /// How many measurement updates held the parameters (learn_gate; docs/ieaob.md).
    #[getter]
    fn held(&self) -> u64 {
        self.inner.held()
    }

    /// The learning gate (N m), or None: parameters are learnt only while |T_ext| is
    /// below it and the jump detector rests.
    #[getter]
    fn learn_gate(&self) -> Option<f64> {
        self.inner.learn_gate()
    }

    /// Section IV.A as printed for side: R = 1e-4, Q = diag(1e-7 x5, 1e-6),
    /// P0 = diag(1e-6 x5, 1e-4), that side's x0; the force-jump detector off.
    #[classmethod]
    #[pyo3(signature = (side, dt = 1e-3))]
    fn paper(
        _cls: &Bound<'_, PyType>,
        py: Python<'_>,
        #[pyo3(from_py_with = side_setting)] side: String,
        #[pyo3(from_py_with = dt_setting)] dt: f64,
    ) -> PyResult<Self> {
        let side: Side = side.parse().py_err(py)?;
        let s = IeaobSettings::phantom_paper(side, dt);
        Ok(Self {
            inner: PhantomJoint1Ieaob::new(PhantomJoint1::default(), side, s).py_err(py)?,
        })
    }

    /// One tick: fuse the measured position y of this tick, then propagate over the tick
    /// with the torque u, then check the observer's health (a fault is recovered from,
    /// counted in .recoveries). Returns the estimate for the next tick, shape (6,). y and u
    /// are numbers or arrays of shape (1,); anything else (None, a bool, a str) raises
    /// InputError. A y that is NaN, infinite or beyond SIGNAL_MAX (1e6) skips the update
    /// (counted in .skipped); such a u raises InputError and leaves the state untouched.
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        y: &Bound<'py, PyAny>,
        u: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let y = read_scalar(y, "y", ONE, "(1,) or (1, 1)")?;
        let u = read_scalar(u, "u", ONE, "(1,) or (1, 1)")?;
        let x = caught(|| Ok(*self.inner.step(&Vector1::new(y), &Vector1::new(u))?)).py_err(py)?;
        Ok(PyArray1::from_slice(py, x.as_slice()))
    }

    /// step over whole arrays y, u of shape (T,) or (T, 1) in one call (the GIL
    /// released); returns the estimates, shape (T, 6). A u that is not finite or beyond
    /// SIGNAL_MAX anywhere raises InputError before any tick runs. Ctrl-C stops it
    /// (KeyboardInterrupt) with the ticks before taken.
    fn run<'py>(
        &mut self,
        py: Python<'py>,
        y: &Bound<'py, PyAny>,
        u: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let y = read_series(y, "y", true)?;
        let u = read_series(u, "u", true)?;
        if u.len() != y.len() {
            return Err(input_err(
                py,
                "u",
                format!("expected the length of y ({}), got {}", y.len(), u.len()),
            ));
        }
        if let Some(i) = u.iter().position(|v| !plausible(*v)) {
            return Err(input_err(
                py,
                "u",
                format!(
                    "must be finite and within +-{SIGNAL_MAX:e}, got u[{i}] = {}",
                    u[i]
                ),
            ));
        }
        // Six estimates a tick: reserved fallibly, as it is six times the input.
        let n = y.len();
        let mut buf: Vec<f64> = Vec::new();
        if n.checked_mul(S)
            .is_none_or(|len| buf.try_reserve_exact(len).is_err())
        {
            return Err(input_err(
                py,
                "y",
                format!("the estimates of {n} ticks (x {S}) do not fit in memory"),
            ));
        }
        let inner = &mut self.inner;
        let buf = run_detached(py, move |halt| {
            for (k, (&yk, &uk)) in (0u64..).zip(y.iter().zip(u.iter())) {
                stop::check(halt, k)?;
                let x = inner.step(&Vector1::new(yk), &Vector1::new(uk))?;
                buf.extend_from_slice(x.as_slice());
            }
            Ok(buf)
        })?;
        let out = Array2::from_shape_vec((n, S), buf)
            .map_err(|e| input_err(py, "y", format!("internal shape error: {e}")))?;
        Ok(out.into_pyarray(py))
    }

    /// State estimate [q, qd, M, v_v, v_c, T_ext], shape (6,).
    #[getter]
    fn x<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.inner.x().as_slice())
    }

    /// Its covariance, shape (6, 6).
    #[getter(P)]
    fn p<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let p = self.inner.p();
        Array2::from_shape_fn((S, S), |(i, j)| p[(i, j)]).into_pyarray(py)
    }

    /// Measurements skipped as NaN, infinite or beyond SIGNAL_MAX.
    #[getter]
    fn skipped(&self) -> u64 {
        self.inner.skipped()
    }

    /// Recoveries from a health fault (X or P not finite, P asymmetric, not positive
    /// definite, or a variance beyond 1e8 times its P0; docs/faults.md): P <- P0.
    #[getter]
    fn recoveries(&self) -> u64 {
        self.inner.recoveries()
    }

    /// How many times the force-jump detector fired.
    #[getter]
    fn detections(&self) -> u64 {
        self.inner.detections()
    }

    /// The detector's CUSUM statistics [g+, g-], shape (2,).
    #[getter]
    fn cusum<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        let (gp, gn) = self.inner.cusum();
        PyArray1::from_slice(py, &[gp[0], gn[0]])
    }

    /// Normalised innovation squared of the last fused measurement (0 before any).
    #[getter]
    fn nis(&self) -> f64 {
        self.inner.nis()
    }

    /// "master" or "slave".
    #[getter]
    fn side(&self) -> &'static str {
        self.inner.side().as_str()
    }

    /// Tick (s).
    #[getter]
    fn dt(&self) -> f64 {
        self.inner.dt()
    }

    /// Number of states, 6.
    #[getter]
    fn n_states(&self) -> usize {
        S
    }

    /// Smoothing velocity of the Coulomb sign tanh(qd / eps), rad/s.
    #[getter]
    fn eps(&self) -> f64 {
        self.inner.eps()
    }

    /// Floor of the inertia estimate (kg m^2).
    #[getter]
    fn m_min(&self) -> f64 {
        self.inner.model().m_min()
    }

    /// Whether the force-jump detector runs.
    #[getter]
    fn detect(&self) -> bool {
        self.inner.jump().is_some()
    }

    fn __repr__(&self) -> String {
        let x = self.inner.x();
        format!(
            "Ieaob(side='{}', dt={}, detect={}, M={:.4e}, v_v={:.4e}, v_c={:.4e}, T_ext={:.4e})",
            self.inner.side(),
            self.inner.dt(),
            if self.inner.jump().is_some() {
                "True"
            } else {
                "False"
            },
            x[2],
            x[3],
            x[4],
            x[5]
        )
    }
}
