//! Reading a scenario (the nested dict of `teleop_asp.Scenario.to_dict()`) into the core's
//! settings. Every error is a `ConfigError` naming the dotted field, e.g. `"wall.k_e"`.
//! The Python `Scenario` validates first; the core validates again, so a dict built by
//! hand is refused just as clearly.

use nalgebra::{DMatrix, DVector, SMatrix, SVector};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use teleop_core::control::any::BaselineKind;
use teleop_core::control::baselines::cdob::{CdobSettings, GainDimension};
use teleop_core::control::baselines::rbfnn::{RbfnnSettings, INPUTS, UNITS};
use teleop_core::control::baselines::tdpa::TdpaSettings;
use teleop_core::control::baselines::wave::{ObserverSettings, WaveSettings};
use teleop_core::control::master::MasterSettings;
use teleop_core::control::safety::SafetySettings;
use teleop_core::control::slave::SlaveSettings;
use teleop_core::control::smc::SmcSettings;
use teleop_core::control::vim::VimSettings;
use teleop_core::control::Gains;
use teleop_core::estimation::delay_observer::DelayObserverSettings;
use teleop_core::estimation::ieaob::{
    IeaobSettings, JumpSettings, Side, PHANTOM_X0_MASTER, PHANTOM_X0_SLAVE,
};
use teleop_core::model::PhantomJoint1;
use teleop_core::sim::channel::{ChannelSettings, DelayProcess, LossModel};
use teleop_core::sim::device::DeviceSettings;
use teleop_core::sim::system::{SensorFault, SensorFaultKind, SystemSettings};
use teleop_core::sim::world::{Intent, Operator, Wall};

use crate::errors::{config_err, IntoPyResult};

/// One table of the scenario, with its dotted path for error messages.
pub struct Table<'py> {
    d: Bound<'py, PyDict>,
    path: String,
}

impl<'py> Table<'py> {
    /// The top-level table: a dict, or an object with `to_dict()` (a `Scenario`).
    pub fn root(obj: &Bound<'py, PyAny>) -> PyResult<Self> {
        let refuse = || {
            config_err(
                obj.py(),
                "scenario",
                type_name(obj),
                "must be a Scenario or a dict (Scenario.to_dict())",
            )
        };
        let d = match obj.cast::<PyDict>() {
            Ok(d) => d.clone(),
            Err(_) if obj.hasattr("to_dict")? => {
                let v = obj.call_method0("to_dict")?;
                v.cast::<PyDict>().map_err(|_| refuse())?.clone()
            }
            Err(_) => return Err(refuse()),
        };
        Ok(Self {
            d,
            path: String::new(),
        })
    }

    fn field(&self, key: &str) -> String {
        if self.path.is_empty() {
            key.to_string()
        } else {
            format!("{}.{key}", self.path)
        }
    }

    fn get(&self, key: &str) -> PyResult<Bound<'py, PyAny>> {
        self.d
            .get_item(key)?
            .ok_or_else(|| config_err(self.d.py(), &self.field(key), "<missing>", "is required"))
    }

    fn bad(&self, key: &str, v: &Bound<'py, PyAny>, why: &str) -> PyErr {
        let shown = v.repr().map_or_else(|_| "?".to_string(), |r| r.to_string());
        config_err(self.d.py(), &self.field(key), shown, why)
    }

    /// A nested table.
    pub fn table(&self, key: &str) -> PyResult<Table<'py>> {
        let v = self.get(key)?;
        let d = v
            .cast::<PyDict>()
            .map_err(|_| self.bad(key, &v, "must be a table (dict)"))?;
        Ok(Table {
            d: d.clone(),
            path: self.field(key),
        })
    }

    /// A nested table that may be absent (or `None`): `Ok(None)` then.
    pub fn opt_table(&self, key: &str) -> PyResult<Option<Table<'py>>> {
        match self.d.get_item(key)? {
            None => Ok(None),
            Some(v) if v.is_none() => Ok(None),
            Some(_) => self.table(key).map(Some),
        }
    }

    /// Refuse a key not in `known`, naming the first such key (`"a2.g_q"`).
    pub fn only_keys(&self, known: &[&str]) -> PyResult<()> {
        for (k, v) in self.d.iter() {
            let name = k
                .extract::<String>()
                .unwrap_or_else(|_| k.repr().map_or_else(|_| "?".to_string(), |r| r.to_string()));
            if !known.contains(&name.as_str()) {
                return Err(self.bad(
                    &name,
                    &v,
                    &format!("is not a setting here; known: {}", known.join(", ")),
                ));
            }
        }
        Ok(())
    }

    /// The list of float lists at `key` (empty when the key is absent).
    pub fn list_of_lists_or(&self, key: &str) -> PyResult<Vec<Vec<f64>>> {
        let Some(v) = self.d.get_item(key)? else {
            return Ok(Vec::new());
        };
        v.extract::<Vec<Vec<f64>>>()
            .map_err(|_| self.bad(key, &v, "must be a list of [start, end] pairs of numbers"))
    }

    /// The float at `key`, or `default` when the key is absent.
    pub fn f64_or(&self, key: &str, default: f64) -> PyResult<f64> {
        if self.d.contains(key)? {
            self.f64(key)
        } else {
            Ok(default)
        }
    }

    /// The bool at `key`, or `default` when the key is absent.
    pub fn bool_or(&self, key: &str, default: bool) -> PyResult<bool> {
        if self.d.contains(key)? {
            self.bool(key)
        } else {
            Ok(default)
        }
    }

    /// The `None`-or-float at `key`, or `default` when the key is absent.
    pub fn opt_f64_or(&self, key: &str, default: Option<f64>) -> PyResult<Option<f64>> {
        if self.d.contains(key)? {
            self.opt_f64(key)
        } else {
            Ok(default)
        }
    }

    /// A float (an int is accepted; a bool is not).
    pub fn f64(&self, key: &str) -> PyResult<f64> {
        let v = self.get(key)?;
        if v.is_instance_of::<pyo3::types::PyBool>() {
            return Err(self.bad(key, &v, "must be a number"));
        }
        v.extract::<f64>()
            .map_err(|_| self.bad(key, &v, "must be a number"))
    }

    /// A non-negative integer.
    pub fn u64(&self, key: &str) -> PyResult<u64> {
        let v = self.get(key)?;
        if v.is_instance_of::<pyo3::types::PyBool>() {
            return Err(self.bad(key, &v, "must be an integer >= 0"));
        }
        v.extract::<u64>()
            .map_err(|_| self.bad(key, &v, "must be an integer >= 0"))
    }

    /// A `u32`.
    pub fn u32(&self, key: &str) -> PyResult<u32> {
        let v = self.get(key)?;
        let n = self.u64(key)?;
        u32::try_from(n).map_err(|_| self.bad(key, &v, "is too large"))
    }

    /// A bool.
    pub fn bool(&self, key: &str) -> PyResult<bool> {
        let v = self.get(key)?;
        v.extract::<bool>()
            .map_err(|_| self.bad(key, &v, "must be true or false"))
    }

    /// A string.
    pub fn str(&self, key: &str) -> PyResult<String> {
        let v = self.get(key)?;
        v.extract::<String>()
            .map_err(|_| self.bad(key, &v, "must be a string"))
    }

    /// A list of floats.
    pub fn list(&self, key: &str) -> PyResult<Vec<f64>> {
        let v = self.get(key)?;
        v.extract::<Vec<f64>>()
            .map_err(|_| self.bad(key, &v, "must be a list of numbers"))
    }

    /// A list of exactly `n` floats.
    pub fn list_n(&self, key: &str, n: usize) -> PyResult<Vec<f64>> {
        let v = self.get(key)?;
        let l = self.list(key)?;
        if l.len() != n {
            return Err(self.bad(key, &v, &format!("must have {n} entries, has {}", l.len())));
        }
        Ok(l)
    }

    /// `None` (or absent) or a float.
    pub fn opt_f64(&self, key: &str) -> PyResult<Option<f64>> {
        match self.d.get_item(key)? {
            None => Ok(None),
            Some(v) if v.is_none() => Ok(None),
            Some(_) => self.f64(key).map(Some),
        }
    }

    /// `None` or a list of `n` floats.
    pub fn opt_list_n(&self, key: &str, n: usize) -> PyResult<Option<Vec<f64>>> {
        match self.d.get_item(key)? {
            None => Ok(None),
            Some(v) if v.is_none() => Ok(None),
            Some(_) => self.list_n(key, n).map(Some),
        }
    }

    fn unknown_kind(&self, key: &str, kind: &str, allowed: &str) -> PyErr {
        config_err(
            self.d.py(),
            &self.field(key),
            kind,
            format!("must be one of {allowed}"),
        )
    }
}

fn type_name(obj: &Bound<'_, PyAny>) -> String {
    obj.get_type()
        .name()
        .map_or_else(|_| "?".to_string(), |n| n.to_string())
}

fn device(t: &Table<'_>) -> PyResult<DeviceSettings> {
    Ok(DeviceSettings {
        m: t.f64("m")?,
        v_v: t.f64("v_v")?,
        v_c: t.f64("v_c")?,
        substeps: t.u32("substeps")?,
        stiction_velocity: t.f64("stiction_velocity")?,
        encoder_resolution: t.f64("encoder_resolution")?,
        noise_sigma: t.f64("noise_sigma")?,
        torque_limit: t.f64("torque_limit")?,
        q0: t.f64("q0")?,
        qd0: t.f64("qd0")?,
    })
}

fn intent(t: &Table<'_>) -> PyResult<Intent> {
    let kind = t.str("kind")?;
    Ok(match kind.as_str() {
        "waypoints" => Intent::Waypoints {
            times: t.list("times")?,
            positions: t.list("positions")?,
        },
        "sine" => Intent::Sine {
            amplitude: t.f64("amplitude")?,
            period: t.f64("period")?,
            phase: t.f64("phase")?,
            offset: t.f64("offset")?,
        },
        "trace" => Intent::Trace {
            dt: t.f64("trace_dt")?,
            positions: t.list("positions")?,
        },
        _ => return Err(t.unknown_kind("kind", &kind, "'waypoints', 'sine', 'trace'")),
    })
}

fn channel(t: &Table<'_>) -> PyResult<ChannelSettings> {
    let d = t.table("delay")?;
    let kind = d.str("kind")?;
    let delay = match kind.as_str() {
        "constant" => DelayProcess::Constant {
            delay: d.f64("value")?,
        },
        "uniform" => DelayProcess::Uniform {
            low: d.f64("low")?,
            high: d.f64("high")?,
        },
        "piecewise" => DelayProcess::Piecewise {
            times: d.list("times")?,
            delays: d.list("delays")?,
        },
        "random_walk" => DelayProcess::RandomWalk {
            initial: d.f64("value")?,
            sigma: d.f64("sigma")?,
            low: d.f64("low")?,
            high: d.f64("high")?,
        },
        "trace" => DelayProcess::Trace {
            delays: d.list("trace")?,
        },
        _ => {
            return Err(d.unknown_kind(
                "kind",
                &kind,
                "'constant', 'uniform', 'piecewise', 'random_walk', 'trace'",
            ))
        }
    };
    let l = t.table("loss")?;
    let kind = l.str("kind")?;
    let loss = match kind.as_str() {
        "none" => LossModel::None,
        "bernoulli" => LossModel::Bernoulli { p: l.f64("p")? },
        "gilbert_elliott" => LossModel::GilbertElliott {
            p_good_to_bad: l.f64("p_good_to_bad")?,
            p_bad_to_good: l.f64("p_bad_to_good")?,
            loss_good: l.f64("loss_good")?,
            loss_bad: l.f64("loss_bad")?,
        },
        _ => return Err(l.unknown_kind("kind", &kind, "'none', 'bernoulli', 'gilbert_elliott'")),
    };
    let mut outages = Vec::new();
    for (i, w) in t.list_of_lists_or("outages")?.into_iter().enumerate() {
        match w.as_slice() {
            [a, b] => outages.push((*a, *b)),
            _ => {
                return Err(config_err(
                    t.d.py(),
                    &format!("{}[{i}]", t.field("outages")),
                    format!("{w:?}"),
                    "must be [start, end]",
                ))
            }
        }
    }
    Ok(ChannelSettings {
        delay,
        loss,
        duplicate: t.f64("duplicate")?,
        outages,
        corrupt: t.f64_or("corrupt", 0.0)?,
    })
}

fn gains(t: &Table<'_>) -> PyResult<Gains> {
    Ok(Gains {
        k_p: t.f64("k_p")?,
        k_v: t.f64("k_v")?,
        k_f: t.f64("k_f")?,
    })
}

/// An IEAOB's settings from its table; `side` picks the default `x0`.
pub fn observer(t: &Table<'_>, side: Side, dt: f64) -> PyResult<IeaobSettings<1, 6>> {
    let x0 = t.opt_list_n("x0", 6)?.unwrap_or_else(|| {
        match side {
            Side::Master => PHANTOM_X0_MASTER,
            Side::Slave => PHANTOM_X0_SLAVE,
        }
        .to_vec()
    });
    let q = t.list_n("q", 6)?;
    let p0 = t.list_n("p0", 6)?;
    let jump = if t.bool("detect")? {
        Some(JumpSettings {
            drift: t.f64("cusum_drift")?,
            threshold: t.f64("cusum_threshold")?,
            var_q: t.f64("jump_var_q")?,
            var_qd: t.f64("jump_var_qd")?,
            var_t: t.f64("jump_var_t")?,
            refractory: t.u32("refractory")?,
        })
    } else {
        None
    };
    Ok(IeaobSettings {
        dt,
        x0: SVector::from_column_slice(&x0),
        q: SMatrix::from_diagonal(&SVector::<f64, 6>::from_column_slice(&q)),
        r: SMatrix::<f64, 1, 1>::new(t.f64("r")?),
        p0: SMatrix::from_diagonal(&SVector::<f64, 6>::from_column_slice(&p0)),
        eps: t.f64("eps")?,
        jump,
        learn_gate: t.opt_f64("learn_gate")?,
        contact_q_t: t.opt_f64("contact_q_t")?,
    })
}

fn delay_observer(t: &Table<'_>, dt: f64) -> PyResult<DelayObserverSettings> {
    let order = t.u64("order")? as usize;
    if !(1..=10).contains(&order) {
        let v = t.get("order")?;
        return Err(t.bad("order", &v, "must be in 1..=10"));
    }
    let q = t.list_n("q", order + 1)?;
    let p0 = t.list_n("p0", order + 1)?;
    Ok(DelayObserverSettings {
        order,
        dt,
        tau0: t.f64("tau0")?,
        tau_min: t.f64("tau_min")?,
        tau_max: t.f64("tau_max")?,
        q: DMatrix::from_diagonal(&DVector::from_vec(q)),
        r: t.f64("r")?,
        p0: DMatrix::from_diagonal(&DVector::from_vec(p0)),
        reacquire: t.bool("reacquire")?,
        bank_size: t.u64("bank_size")? as usize,
        bank_window: t.f64("bank_window")?,
        detect_window: t.f64("detect_window")?,
        detect_threshold: t.f64("detect_threshold")?,
        holdoff: t.f64("holdoff")?,
    })
}

fn vim(t: &Table<'_>) -> PyResult<VimSettings> {
    Ok(VimSettings {
        contact_threshold: t.f64("contact_threshold")?,
        forgetting: t.f64("forgetting")?,
        p0: t.f64("p0")?,
        k_max: t.f64("k_max")?,
        b_max: t.f64("b_max")?,
        max_catchup: t.u32("max_catchup")?,
        substeps: t.u32("substeps")?,
    })
}

/// The controller kinds the core runs.
pub const CONTROLLERS: &str = "'a1', 'direct', 'a2', 'a3', 'wave', 'tdpa'";

/// The settings of the wave/TDPA joint observer from the table `key` of `t` (absent: `d`).
fn wave_observer(t: &Table<'_>, key: &str, d: ObserverSettings) -> PyResult<ObserverSettings> {
    let Some(o) = t.opt_table(key)? else {
        return Ok(d);
    };
    o.only_keys(&["bandwidth", "eps"])?;
    Ok(ObserverSettings {
        bandwidth: o.f64_or("bandwidth", d.bandwidth)?,
        eps: o.f64_or("eps", d.eps)?,
    })
}

fn cdob(t: &Table<'_>) -> PyResult<CdobSettings> {
    let d = CdobSettings::paper();
    t.only_keys(&[
        "g_d",
        "g_reac",
        "g_c",
        "g_v",
        "friction_eps",
        "j_f",
        "gain_dimension",
        "cdob",
    ])?;
    let gain_dimension = if t.d.contains("gain_dimension")? {
        let g = t.str("gain_dimension")?;
        match g.as_str() {
            "acceleration" => GainDimension::Acceleration,
            "torque" => GainDimension::Torque,
            _ => return Err(t.unknown_kind("gain_dimension", &g, "'acceleration', 'torque'")),
        }
    } else {
        d.gain_dimension
    };
    Ok(CdobSettings {
        g_d: t.f64_or("g_d", d.g_d)?,
        g_reac: t.f64_or("g_reac", d.g_reac)?,
        g_c: t.f64_or("g_c", d.g_c)?,
        g_v: t.f64_or("g_v", d.g_v)?,
        friction_eps: t.f64_or("friction_eps", d.friction_eps)?,
        j_f: t.opt_f64_or("j_f", d.j_f)?,
        gain_dimension,
        cdob: t.bool_or("cdob", d.cdob)?,
    })
}

fn rbfnn(t: &Table<'_>) -> PyResult<RbfnnSettings> {
    let d = RbfnnSettings::paper();
    t.only_keys(&[
        "lambda_",
        "k_v",
        "gamma_n",
        "gamma",
        "kappa",
        "width",
        "centres",
        "d_d",
        "c_d",
        "g_d",
        "velocity_cutoff",
        "reference_cutoff",
        "observer_cutoff",
        "friction_eps",
        "admittance_damping",
    ])?;
    let centres = if t.d.contains("centres")? {
        let v = t.get("centres")?;
        let rows = v.extract::<Vec<Vec<f64>>>().map_err(|_| {
            t.bad(
                "centres",
                &v,
                &format!("must be a list of {INPUTS} lists of {UNITS} numbers"),
            )
        })?;
        if rows.len() != INPUTS || rows.iter().any(|r| r.len() != UNITS) {
            return Err(t.bad(
                "centres",
                &v,
                &format!("must be a list of {INPUTS} lists of {UNITS} numbers"),
            ));
        }
        let mut c = [[0.0; UNITS]; INPUTS];
        for (dst, src) in c.iter_mut().zip(&rows) {
            dst.copy_from_slice(src);
        }
        c
    } else {
        d.centres
    };
    // `lambda` is a Python keyword: the key is `lambda_`, and so is the name in errors
    // (the core's `validate` would name `"a3.lambda"`).
    let lambda = t.f64_or("lambda_", d.lambda)?;
    if !(lambda.is_finite() && lambda > 0.0) {
        return Err(config_err(
            t.d.py(),
            &t.field("lambda_"),
            lambda,
            "must be finite and > 0",
        ));
    }
    Ok(RbfnnSettings {
        lambda,
        k_v: t.f64_or("k_v", d.k_v)?,
        gamma_n: t.f64_or("gamma_n", d.gamma_n)?,
        gamma: t.f64_or("gamma", d.gamma)?,
        kappa: t.f64_or("kappa", d.kappa)?,
        width: t.f64_or("width", d.width)?,
        centres,
        d_d: t.f64_or("d_d", d.d_d)?,
        c_d: t.f64_or("c_d", d.c_d)?,
        g_d: t.f64_or("g_d", d.g_d)?,
        velocity_cutoff: t.f64_or("velocity_cutoff", d.velocity_cutoff)?,
        reference_cutoff: t.f64_or("reference_cutoff", d.reference_cutoff)?,
        observer_cutoff: t.f64_or("observer_cutoff", d.observer_cutoff)?,
        friction_eps: t.f64_or("friction_eps", d.friction_eps)?,
        admittance_damping: t.f64_or("admittance_damping", d.admittance_damping)?,
    })
}

fn wave(t: &Table<'_>) -> PyResult<WaveSettings> {
    let d = WaveSettings::paper();
    t.only_keys(&[
        "b",
        "rate_window",
        "filter_cutoff",
        "drift_gain",
        "energy_limit",
        "observer",
    ])?;
    let rate_window = if t.d.contains("rate_window")? {
        t.u64("rate_window")?.try_into().unwrap_or(usize::MAX)
    } else {
        d.rate_window
    };
    Ok(WaveSettings {
        b: t.f64_or("b", d.b)?,
        rate_window,
        filter_cutoff: t.f64_or("filter_cutoff", d.filter_cutoff)?,
        drift_gain: t.f64_or("drift_gain", d.drift_gain)?,
        energy_limit: t.bool_or("energy_limit", d.energy_limit)?,
        observer: wave_observer(t, "observer", d.observer)?,
    })
}

fn tdpa(t: &Table<'_>) -> PyResult<TdpaSettings> {
    let d = TdpaSettings::paper();
    t.only_keys(&["passivity_control", "drift_gain", "observer"])?;
    Ok(TdpaSettings {
        passivity_control: t.bool_or("passivity_control", d.passivity_control)?,
        drift_gain: t.f64_or("drift_gain", d.drift_gain)?,
        observer: wave_observer(t, "observer", d.observer)?,
    })
}

/// Whether `controller` is one of the comparison controllers (not A1, not direct).
fn is_baseline(controller: &str) -> bool {
    matches!(controller, "a2" | "a3" | "wave" | "tdpa")
}

/// The comparison controller of `controller`, its settings read from the scenario's table
/// of the same name (absent table or key: the `paper()` value) and validated (errors name
/// `"a2.g_d"`, `"wave.observer.eps"`, ...), or `None` for A1 and direct reflection.
fn baseline_kind(root: &Table<'_>, controller: &str) -> PyResult<Option<BaselineKind>> {
    if !is_baseline(controller) {
        return Ok(None);
    }
    let py = root.d.py();
    let t = match root.opt_table(controller)? {
        Some(t) => t,
        None => Table {
            d: PyDict::new(py),
            path: root.field(controller),
        },
    };
    let dt = root.f64("dt")?;
    let kind = match controller {
        "a2" => {
            let s = cdob(&t)?;
            s.validate(&t.path).py_err(py)?;
            BaselineKind::Cdob(s)
        }
        "a3" => {
            let s = rbfnn(&t)?;
            s.validate(&t.path).py_err(py)?;
            BaselineKind::Rbfnn(s)
        }
        "wave" => {
            let s = wave(&t)?;
            s.validate_for(&t.path, dt).py_err(py)?;
            BaselineKind::Wave(s)
        }
        _ => {
            let s = tdpa(&t)?;
            s.validate_for(&t.path, dt).py_err(py)?;
            BaselineKind::Tdpa(s)
        }
    };
    Ok(Some(kind))
}

/// The safety settings (the `safety` table; the defaults when it is absent).
fn safety(root: &Table<'_>) -> PyResult<SafetySettings> {
    let d = SafetySettings::default();
    let Some(t) = root.opt_table("safety")? else {
        return Ok(d);
    };
    t.only_keys(&[
        "t_max",
        "damping",
        "ramp",
        "q_range",
        "q_limit",
        "chi2",
        "gate_floor",
        "reacquire",
        "frozen_ticks",
        "recovery_limit",
    ])?;
    let u32_or = |key: &str, default: u32| -> PyResult<u32> {
        if t.d.contains(key)? {
            t.u32(key)
        } else {
            Ok(default)
        }
    };
    let s = SafetySettings {
        t_max: t.f64_or("t_max", d.t_max)?,
        damping: t.f64_or("damping", d.damping)?,
        ramp: t.f64_or("ramp", d.ramp)?,
        q_range: t.f64_or("q_range", d.q_range)?,
        q_limit: t.f64_or("q_limit", d.q_limit)?,
        chi2: t.f64_or("chi2", d.chi2)?,
        gate_floor: t.f64_or("gate_floor", d.gate_floor)?,
        reacquire: u32_or("reacquire", d.reacquire)?,
        frozen_ticks: u32_or("frozen_ticks", d.frozen_ticks)?,
        recovery_limit: t.f64_or("recovery_limit", d.recovery_limit)?,
    };
    s.validate("safety").py_err(root.d.py())?;
    Ok(s)
}

/// The sensor fault of a device table (`fault`, `fault_start`, `fault_end`,
/// `fault_offset`; none when `fault` is absent or `"none"`).
fn sensor_faults(t: &Table<'_>) -> PyResult<Vec<SensorFault>> {
    if !t.d.contains("fault")? {
        return Ok(Vec::new());
    }
    let kind = t.str("fault")?;
    let kind = match kind.as_str() {
        "none" => return Ok(Vec::new()),
        "nan" => SensorFaultKind::Nan,
        "inf" => SensorFaultKind::Infinite,
        "frozen" => SensorFaultKind::Frozen,
        "offset" => SensorFaultKind::Offset(t.f64("fault_offset")?),
        _ => {
            return Err(t.unknown_kind("fault", &kind, "'none', 'nan', 'inf', 'frozen', 'offset'"))
        }
    };
    Ok(vec![SensorFault {
        start: t.f64("fault_start")?,
        end: t.f64("fault_end")?,
        kind,
    }])
}

/// The master's settings from a scenario.
pub fn master(root: &Table<'_>) -> PyResult<MasterSettings> {
    let dt = root.f64("dt")?;
    let controller = root.str("controller")?;
    let asp = match controller.as_str() {
        "a1" => true,
        "direct" => false,
        c if is_baseline(c) => true,
        _ => return Err(root.unknown_kind("controller", &controller, CONTROLLERS)),
    };
    let smc = root.table("smc")?;
    let smc = (asp && smc.bool("enabled")?)
        .then(|| -> PyResult<SmcSettings> {
            Ok(SmcSettings {
                k_l: smc.f64("k_l")?,
                k_s: smc.f64("k_s")?,
                phi: smc.f64("phi")?,
            })
        })
        .transpose()?;
    let dev = root.table("master_device")?;
    Ok(MasterSettings {
        gains: gains(&root.table("gains")?)?,
        ieaob: observer(&root.table("ieaob_m")?, Side::Master, dt)?,
        ieaob_v: observer(&root.table("ieaob_v")?, Side::Slave, dt)?,
        delay: delay_observer(&root.table("delay_observer")?, dt)?,
        vim: vim(&root.table("vim")?)?,
        smc,
        asp,
        m_min: PhantomJoint1::DEFAULT_M_MIN,
        torque_limit: dev.f64("torque_limit")?,
        safety: safety(root)?,
    })
}

/// The slave's settings from a scenario.
pub fn slave(root: &Table<'_>) -> PyResult<SlaveSettings> {
    let dt = root.f64("dt")?;
    Ok(SlaveSettings {
        gains: gains(&root.table("gains")?)?,
        ieaob: observer(&root.table("ieaob_s")?, Side::Slave, dt)?,
        m_min: PhantomJoint1::DEFAULT_M_MIN,
        torque_limit: root.table("slave_device")?.f64("torque_limit")?,
        safety: safety(root)?,
    })
}

/// A whole scenario.
pub fn system(root: &Table<'_>) -> PyResult<SystemSettings> {
    let op = root.table("operator")?;
    let wall = root.table("wall")?;
    let s = SystemSettings {
        dt: root.f64("dt")?,
        duration: root.f64("duration")?,
        seed: root.u64("seed")?,
        master_device: device(&root.table("master_device")?)?,
        slave_device: device(&root.table("slave_device")?)?,
        operator: Operator {
            k_h: op.f64("k_h")?,
            b_h: op.f64("b_h")?,
            intent: intent(&op.table("intent")?)?,
        },
        wall: Wall {
            position: wall.f64("position")?,
            k_e: wall.f64("k_e")?,
            b_e: wall.f64("b_e")?,
        },
        forward: channel(&root.table("forward")?)?,
        feedback: channel(&root.table("feedback")?)?,
        master: master(root)?,
        slave: slave(root)?,
        baseline: None,
        master_sensor: sensor_faults(&root.table("master_device")?)?,
        slave_sensor: sensor_faults(&root.table("slave_device")?)?,
    };
    Ok(match baseline_kind(root, &root.str("controller")?)? {
        Some(kind) => teleop_core::sim::scenarios::with_baseline(s, kind),
        None => s,
    })
}
