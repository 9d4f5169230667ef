//! `simulate`: a whole run in one call; `Master`, `Slave` and the packets: the per-tick
//! controllers a real loop calls.

use numpy::IntoPyArray;
use pyo3::prelude::*;
use pyo3::types::{IntoPyDict, PyDict};
use teleop_core::control::any::{AnyMaster as CoreMaster, AnySlave as CoreSlave};
use teleop_core::control::link::Controller;
use teleop_core::control::master::MasterOutputs;
use teleop_core::control::packet::{
    Echo, FeedbackPacket as CoreFeedback, ForwardPacket as CoreForward, AUX,
};
use teleop_core::control::safety::Supervisor;
use teleop_core::control::slave::SlaveOutputs;
use teleop_core::sim::score::{ScoreSettings, Scores};
use teleop_core::sim::system::{
    run_with as core_run, simulate_with as core_simulate, Event, RunOptions,
};

use crate::errors::{caught, input_err, read_arg, read_array1, readers, what, IntoPyResult};
use crate::interrupt::run_detached;
use crate::scenario_py;

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(simulate, m)?)?;
    m.add_function(wrap_pyfunction!(_simulate_preset, m)?)?;
    m.add_function(wrap_pyfunction!(simulate_many, m)?)?;
    m.add_function(wrap_pyfunction!(score, m)?)?;
    m.add_function(wrap_pyfunction!(score_many, m)?)?;
    m.add_function(wrap_pyfunction!(score_arrays, m)?)?;
    m.add_class::<ForwardPacket>()?;
    m.add_class::<FeedbackPacket>()?;
    m.add_class::<Master>()?;
    m.add_class::<Slave>()?;
    // The columns only A1 records: a comparison controller's run leaves them out.
    use teleop_core::sim::system::{Recorded, TickRecord};
    let a1_only: Vec<&str> = TickRecord::NAMES
        .iter()
        .zip(TickRecord::RECORDED)
        .filter(|(_, r)| **r == Recorded::A1)
        .map(|(n, _)| *n)
        .collect();
    m.add("A1_ONLY", pyo3::types::PyTuple::new(m.py(), a1_only)?)?;
    Ok(())
}

/// Run one scenario (the dict of Scenario.to_dict()) in the core, the GIL released.
///
/// Returns (arrays, counters, fault, events): a dict of float64 arrays of shape (T,), one
/// per logged signal; a dict of event counters; None, or the message of the fault that
/// stopped the controllers (the system holds the devices from that tick, the controllers'
/// arrays are NaN; counters["fault_tick"] holds it); and the list of (tick, side, what)
/// events (safe-state entries and exits, the fault; docs/faults.md). Invalid settings
/// raise ConfigError naming the field, as does a run whose log does not fit in memory
/// ("duration"). Ctrl-C stops it (KeyboardInterrupt) within about 50 ms.
#[pyfunction]
fn simulate<'py>(py: Python<'py>, config: &Bound<'py, PyAny>) -> PyResult<RunTuple<'py>> {
    let settings = scenario_py::system(config)?;
    let log = run_detached(py, |halt| core_simulate(&settings, halt))?;
    log_to_py(py, log)
}

/// Run many scenarios in the core on `threads` threads (default: the machine's cores), the
/// GIL released, the work split one run at a time. Returns one (arrays, counters, fault,
/// events) per scenario, in order; `columns` keeps only the arrays named (to bound memory over
/// large batches; an unknown name is an InputError; none, `[]`, records nothing). Ctrl-C stops every worker
/// (KeyboardInterrupt).
#[pyfunction]
#[pyo3(signature = (configs, threads=None, columns=None))]
fn simulate_many<'py>(
    py: Python<'py>,
    configs: &Bound<'py, PyAny>,
    threads: Option<&Bound<'py, PyAny>>,
    columns: Option<&Bound<'py, PyAny>>,
) -> PyResult<Vec<RunTuple<'py>>> {
    use teleop_core::sim::system::TickRecord;
    // A negative or huge count, or a value of the wrong type, is an InputError.
    let threads = threads
        .map(|t| {
            crate::errors::read_arg_in::<usize>(t, "threads", "must be a non-negative integer")
        })
        .transpose()?;
    let configs = sequence(configs, "configs", "scenarios (Scenario or dict)")?;
    let columns = columns
        .filter(|c| !c.is_none())
        .map(|c| {
            sequence(c, "columns", "column names")?
                .iter()
                .map(|n| {
                    n.cast::<pyo3::types::PyString>()
                        .map(|s| s.to_string())
                        .map_err(|_| {
                            input_err(py, "columns", format!("expected str, got {}", what(n)))
                        })
                })
                .collect::<PyResult<Vec<String>>>()
        })
        .transpose()?;
    let settings = configs
        .iter()
        .map(|c| scenario_py::system(c))
        .collect::<PyResult<Vec<_>>>()?;
    if let Some(cols) = &columns {
        if let Some(bad) = cols
            .iter()
            .find(|c| !TickRecord::NAMES.contains(&c.as_str()))
        {
            return Err(input_err(py, "columns", format!("no array named {bad:?}")));
        }
    }
    let threads = threads.unwrap_or_else(|| {
        std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get)
    });
    // No column asked for: nothing recorded (the bare simulation, memory O(1) a run).
    let nothing = columns.as_ref().is_some_and(|c| c.is_empty());
    let logs = run_detached(py, |halt| {
        Ok(if nothing {
            let options = teleop_core::sim::system::RunOptions {
                record: false,
                scores: None,
            };
            teleop_core::sim::system::run_many_with(&settings, threads, &options, halt)
        } else {
            teleop_core::sim::system::simulate_many_with(&settings, threads, halt)
        })
    })?;
    logs.into_iter()
        .map(|r| {
            let mut log = r.py_err(py)?;
            if let Some(cols) = &columns {
                let (names, columns): (Vec<_>, Vec<_>) = log
                    .names
                    .iter()
                    .zip(std::mem::take(&mut log.columns))
                    .filter(|(n, _)| cols.iter().any(|c| c == **n))
                    .map(|(n, c)| (*n, c))
                    .unzip();
                return log_parts_to_py(py, &names, columns, log.counters, log.fault, &log.events);
            }
            log_to_py(py, log)
        })
        .collect()
}

/// Run one scenario and score it in the core as it runs (the scores of
/// teleop_asp.metrics.compute with these options, docs/metrics.md), the GIL released.
///
/// Returns (scores, arrays, counters, fault, events): the dict of scores (floats, bools,
/// and dicts of floats keyed "M", "v_v", "v_c" or "m", "s", "v"; no "counters"), then as
/// simulate(), arrays empty unless record. Invalid options are a ConfigError naming them.
#[pyfunction]
#[pyo3(signature = (config, *, record=true, osc_threshold=None, pe_window=None, pe_hop=None, pe_tol=None))]
fn score<'py>(
    py: Python<'py>,
    config: &Bound<'py, PyAny>,
    #[pyo3(from_py_with = record_arg)] record: bool,
    osc_threshold: Option<&Bound<'py, PyAny>>,
    pe_window: Option<&Bound<'py, PyAny>>,
    pe_hop: Option<&Bound<'py, PyAny>>,
    pe_tol: Option<&Bound<'py, PyAny>>,
) -> PyResult<ScoredTuple<'py>> {
    let options = run_options(py, record, [osc_threshold, pe_window, pe_hop, pe_tol])?;
    let settings = scenario_py::system(config)?;
    let log = run_detached(py, |halt| core_run(&settings, &options, halt))?;
    scored_to_py(py, log)
}

/// Run many scenarios on `threads` threads (default: the machine's cores), the GIL
/// released, each scored as it runs (as score()); without record (the default) no run
/// keeps its columns, and memory does not grow with the runs' length. Returns one
/// (scores, arrays, counters, fault, events) per scenario, in order.
#[pyfunction]
#[pyo3(signature = (configs, threads=None, *, record=false, osc_threshold=None, pe_window=None, pe_hop=None, pe_tol=None))]
#[allow(clippy::too_many_arguments)]
fn score_many<'py>(
    py: Python<'py>,
    configs: &Bound<'py, PyAny>,
    threads: Option<&Bound<'py, PyAny>>,
    #[pyo3(from_py_with = record_arg)] record: bool,
    osc_threshold: Option<&Bound<'py, PyAny>>,
    pe_window: Option<&Bound<'py, PyAny>>,
    pe_hop: Option<&Bound<'py, PyAny>>,
    pe_tol: Option<&Bound<'py, PyAny>>,
) -> PyResult<Vec<ScoredTuple<'py>>> {
    let threads = threads
        .filter(|t| !t.is_none())
        .map(|t| {
            crate::errors::read_arg_in::<usize>(t, "threads", "must be a non-negative integer")
        })
        .transpose()?
        .unwrap_or_else(|| {
            std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get)
        });
    let options = run_options(py, record, [osc_threshold, pe_window, pe_hop, pe_tol])?;
    let settings = sequence(configs, "configs", "scenarios (Scenario or dict)")?
        .iter()
        .map(|c| scenario_py::system(c))
        .collect::<PyResult<Vec<_>>>()?;
    let logs = run_detached(py, |halt| {
        Ok(teleop_core::sim::system::run_many_with(
            &settings, threads, &options, halt,
        ))
    })?;
    logs.into_iter()
        .map(|r| scored_to_py(py, r.py_err(py)?))
        .collect()
}

/// Score a recorded run in the core (as score() scores it while it runs), from its arrays:
/// a dict of float64 arrays of one length T, holding every array the scenario's controller
/// records (more are ignored). `fault_tick` is counters["fault_tick"] (negative: none):
/// the ticks from it on are scored with the last packet age before it. Returns the dict of
/// scores of score(). A missing array, or arrays of different lengths, is an InputError
/// naming it; invalid options a ConfigError.
#[pyfunction]
#[pyo3(signature = (config, arrays, fault_tick, *, osc_threshold=None, pe_window=None, pe_hop=None, pe_tol=None))]
#[allow(clippy::too_many_arguments)]
fn score_arrays<'py>(
    py: Python<'py>,
    config: &Bound<'py, PyAny>,
    arrays: &Bound<'py, PyAny>,
    #[pyo3(from_py_with = fault_tick_arg)] fault_tick: i64,
    osc_threshold: Option<&Bound<'py, PyAny>>,
    pe_window: Option<&Bound<'py, PyAny>>,
    pe_hop: Option<&Bound<'py, PyAny>>,
    pe_tol: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    use teleop_core::sim::score::Scorer;
    use teleop_core::sim::system::TickRecord;
    let options = run_options(py, false, [osc_threshold, pe_window, pe_hop, pe_tol])?;
    let settings = scenario_py::system(config)?;
    let arrays = arrays.cast::<PyDict>().map_err(|_| {
        input_err(
            py,
            "arrays",
            format!("expected a dict, got {}", what(arrays)),
        )
    })?;
    let a1 = settings.baseline.is_none();
    let keep = TickRecord::recorded_by(a1);
    let get = |name: &str| -> PyResult<Bound<'py, PyAny>> {
        arrays
            .get_item(name)?
            .ok_or_else(|| input_err(py, name, format!("the run has no array {name:?}")))
    };
    let n = get("t")?.len()?;
    let mut columns = Vec::with_capacity(keep.len());
    for &i in &keep {
        let name = TickRecord::NAMES[i];
        columns.push((i, read_array1(&get(name)?, name, n)?));
    }
    // Contiguous columns (what a run holds) are read in place, others copied once.
    let views: Vec<(usize, std::borrow::Cow<'_, [f64]>)> = columns
        .iter()
        .map(|(i, c)| {
            let col = c.as_slice().map_or_else(
                |_| std::borrow::Cow::Owned(c.as_array().to_vec()),
                std::borrow::Cow::Borrowed,
            );
            (*i, col)
        })
        .collect();
    let scores = caught(|| {
        let score = options.scores.unwrap_or_default();
        let mut scorer = Scorer::with_ticks(&settings, &score, a1, n as u64)?;
        // The arrays' packet ages may be anything (a run built by hand): look back over
        // the whole run.
        scorer.keep_all_history();
        let mut values = [f64::NAN; TickRecord::NAMES.len()];
        for k in 0..n {
            for (i, v) in &views {
                values[*i] = v[k];
            }
            let faulted = fault_tick >= 0 && fault_tick as u64 <= k as u64;
            scorer.push(&TickRecord::from_values(&values), faulted);
        }
        Ok(scorer.finish())
    })
    .py_err(py)?;
    scores_to_py(py, &scores)
}

/// `record` and the scoring options (None: the default) of score() and score_many().
fn run_options(
    py: Python<'_>,
    record: bool,
    given: [Option<&Bound<'_, PyAny>>; 4],
) -> PyResult<RunOptions> {
    let d = ScoreSettings::default();
    let defaults = [d.osc_threshold, d.pe_window, d.pe_hop, d.pe_tol];
    let names = ["osc_threshold", "pe_window", "pe_hop", "pe_tol"];
    let mut v = defaults;
    for ((slot, g), name) in v.iter_mut().zip(given).zip(names) {
        if let Some(g) = g.filter(|g| !g.is_none()) {
            *slot = read_arg(g, name)?;
        }
    }
    let s = ScoreSettings {
        osc_threshold: v[0],
        pe_window: v[1],
        pe_hop: v[2],
        pe_tol: v[3],
    };
    s.validate().py_err(py)?;
    Ok(RunOptions {
        record,
        scores: Some(s),
    })
}

type ScoredTuple<'py> = (
    Bound<'py, PyDict>,
    Bound<'py, PyDict>,
    Bound<'py, PyDict>,
    Option<String>,
    Vec<(u64, &'static str, &'static str)>,
);

/// The scores as the dict of metrics.compute (its keys in its order, less "counters").
fn scores_to_py<'py>(py: Python<'py>, s: &Scores) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let three = |keys: [&str; 3], v: [f64; 3]| keys.into_iter().zip(v).into_py_dict(py);
    let params = ["M", "v_v", "v_c"];
    let obs = ["m", "s", "v"];
    for (k, v) in teleop_core::named_fields!(
        s,
        pos_rmse,
        pos_rmse_free,
        pos_rmse_contact,
        force_rmse_contact,
        force_rmse_contact_rel,
        drag_free,
        t_h_est_rmse,
        t_e_est_rmse,
        tau_bias,
        tau_abs_err_mean
    ) {
        d.set_item(k, v)?;
    }
    d.set_item(
        "master_param_rel_err",
        three(params, s.master_param_rel_err)?,
    )?;
    d.set_item("slave_param_rel_err", three(params, s.slave_param_rel_err)?)?;
    d.set_item("vim_param_rel_err", three(params, s.vim_param_rel_err)?)?;
    for (k, v) in teleop_core::named_fields!(
        s,
        effort_m,
        effort_s,
        effort,
        chattering_m,
        chattering_s,
        chattering,
        max_abs_q,
        excursion,
        osc_rms
    ) {
        d.set_item(k, v)?;
    }
    d.set_item("finite", s.finite)?;
    d.set_item("stable", s.stable)?;
    d.set_item("saturation", s.saturation)?;
    d.set_item("admissible", s.admissible)?;
    d.set_item("benchmark_score", s.benchmark_score)?;
    d.set_item("pe_min_eig", s.pe_min_eig)?;
    d.set_item(
        "pe_min_eig_by_observer",
        three(obs, s.pe_min_eig_by_observer)?,
    )?;
    d.set_item("pe_excited_fraction", three(obs, s.pe_excited_fraction)?)?;
    Ok(d)
}

fn scored_to_py(
    py: Python<'_>,
    mut log: teleop_core::sim::system::RunLog,
) -> PyResult<ScoredTuple<'_>> {
    let scores = match log.scores.take() {
        Some(s) => scores_to_py(py, &s)?,
        None => {
            return Err(crate::errors::core_err(
                py,
                teleop_core::Error::numerical("the run was not scored"),
            ))
        }
    };
    let (arrays, counters, fault, events) = log_to_py(py, log)?;
    Ok((scores, arrays, counters, fault, events))
}

/// The items of a sequence argument `field` (a list, a tuple, any iterable but a str or a
/// mapping), else an InputError saying it expected a sequence of `items`.
fn sequence<'py>(
    obj: &Bound<'py, PyAny>,
    field: &str,
    items: &str,
) -> PyResult<Vec<Bound<'py, PyAny>>> {
    let refuse = || {
        input_err(
            obj.py(),
            field,
            format!("expected a sequence of {items}, got {}", what(obj)),
        )
    };
    if obj.is_instance_of::<pyo3::types::PyString>() || obj.is_instance_of::<PyDict>() {
        return Err(refuse());
    }
    let iter = obj.try_iter().map_err(|_| refuse())?;
    iter.collect()
}

fn log_parts_to_py<'py>(
    py: Python<'py>,
    names: &[&'static str],
    columns: Vec<Vec<f64>>,
    counters: Vec<(&'static str, f64)>,
    fault: Option<(u64, teleop_core::Error)>,
    events: &[Event],
) -> PyResult<RunTuple<'py>> {
    let arrays = PyDict::new(py);
    for (name, col) in names.iter().zip(columns) {
        arrays.set_item(*name, col.into_pyarray(py))?;
    }
    let c = counters.into_py_dict(py)?;
    let ev: Vec<(u64, &'static str, &'static str)> =
        events.iter().map(|e| (e.tick, e.side, e.what)).collect();
    Ok((arrays, c, fault.map(|(_, e)| e.to_string()), ev))
}

/// Run one of the core's own presets ("paper", "paper_tuned", "direct" = paper_tuned with
/// direct force reflection) for `duration` s; the same return as simulate(). For the test
/// that the Rust presets (used by the Rust tests and benchmarks) and teleop_asp.scenarios
/// agree.
#[pyfunction]
fn _simulate_preset<'py>(
    py: Python<'py>,
    name: &str,
    seed: u64,
    duration: f64,
) -> PyResult<RunTuple<'py>> {
    use teleop_core::sim::scenarios;
    let mut settings = match name {
        "paper" => scenarios::paper(seed),
        "paper_tuned" => scenarios::paper_tuned(seed),
        "direct" => scenarios::direct(scenarios::paper_tuned(seed)),
        _ => {
            return Err(crate::errors::config_err(
                py,
                "name",
                name,
                "must be 'paper', 'paper_tuned' or 'direct'",
            ))
        }
    };
    settings.duration = duration;
    let log = run_detached(py, |halt| core_simulate(&settings, halt))?;
    log_to_py(py, log)
}

type RunTuple<'py> = (
    Bound<'py, PyDict>,
    Bound<'py, PyDict>,
    Option<String>,
    Vec<(u64, &'static str, &'static str)>,
);

fn log_to_py(py: Python<'_>, log: teleop_core::sim::system::RunLog) -> PyResult<RunTuple<'_>> {
    let events = log.events;
    log_parts_to_py(
        py,
        &log.names,
        log.columns,
        log.counters,
        log.fault,
        &events,
    )
}

readers! {
    fn seq_arg(read_arg) -> u64 = "seq";
    fn sent_arg(read_arg) -> f64 = "sent";
    fn q_arg(read_arg) -> f64 = "q";
    fn qd_arg(read_arg) -> f64 = "qd";
    fn t_e_arg(read_arg) -> f64 = "t_e";
    fn torque_arg(read_arg) -> f64 = "torque";
    fn impulse_arg(read_arg) -> f64 = "impulse";
    // Master.step, Slave.step: the encoder reading.
    fn y_arg(read_arg) -> f64 = "y";
    fn link_up_arg(read_arg_bool) -> bool = "link_up";
    // score, score_many: keep the columns.
    fn record_arg(read_arg_bool) -> bool = "record";
    // score_arrays: the tick of the fault, negative for none.
    fn fault_tick_arg(read_arg) -> i64 = "fault_tick";
}

/// An optional argument (None: not given) read with [`read_arg`].
fn opt_arg<T: crate::errors::Number>(
    obj: Option<&Bound<'_, PyAny>>,
    field: &str,
) -> PyResult<Option<T>> {
    obj.map(|o| read_arg(o, field)).transpose()
}

fn read_aux(py: Python<'_>, aux: Option<&Bound<'_, PyAny>>) -> PyResult<[f64; AUX]> {
    let Some(aux) = aux else {
        return Ok([0.0; AUX]);
    };
    let mut arr = [0.0; AUX];
    for (a, v) in arr
        .iter_mut()
        .zip(read_array1(aux, "aux", AUX)?.as_array().iter())
    {
        *a = *v;
    }
    if arr.iter().any(|x| !x.is_finite()) {
        return Err(input_err(py, "aux", "must be finite"));
    }
    Ok(arr)
}

/// A packet argument `field` of class `P`, or None; anything else is an InputError.
fn read_packet<P, C>(
    obj: Option<&Bound<'_, PyAny>>,
    field: &str,
    inner: impl Fn(&P) -> C,
) -> PyResult<Option<C>>
where
    P: pyo3::PyClass<Frozen = pyo3::pyclass::boolean_struct::True> + Sync,
{
    let Some(obj) = obj.filter(|o| !o.is_none()) else {
        return Ok(None);
    };
    let p = obj.cast::<P>().map_err(|_| {
        let name = std::any::type_name::<P>()
            .rsplit("::")
            .next()
            .unwrap_or("packet");
        input_err(
            obj.py(),
            field,
            format!("expected a {name} or None, got {}", what(obj)),
        )
    })?;
    Ok(Some(inner(p.get())))
}

/// A master -> slave packet: seq (master tick), sent (s, master clock), q and qd (the
/// master's position and velocity estimates), aux (4 controller-specific floats, zero for
/// A1), link_up (the master has heard the slave within T_max; docs/faults.md).
#[pyclass(module = "teleop_asp._core", frozen, eq)]
#[derive(Clone, Copy, PartialEq)]
pub struct ForwardPacket(CoreForward);

#[pymethods]
impl ForwardPacket {
    #[new]
    #[pyo3(signature = (seq, sent, q, qd, aux=None, link_up=true))]
    fn new(
        py: Python<'_>,
        #[pyo3(from_py_with = seq_arg)] seq: u64,
        #[pyo3(from_py_with = sent_arg)] sent: f64,
        #[pyo3(from_py_with = q_arg)] q: f64,
        #[pyo3(from_py_with = qd_arg)] qd: f64,
        aux: Option<&Bound<'_, PyAny>>,
        #[pyo3(from_py_with = link_up_arg)] link_up: bool,
    ) -> PyResult<Self> {
        for (name, v) in [("sent", sent), ("q", q), ("qd", qd)] {
            if !v.is_finite() {
                return Err(input_err(py, name, format!("must be finite, got {v}")));
            }
        }
        let aux = read_aux(py, aux)?;
        Ok(Self(CoreForward {
            seq,
            sent,
            q,
            qd,
            aux,
            link_up,
        }))
    }

    /// Controller-specific values, a tuple of 4 floats (zero for A1).
    #[getter]
    fn aux(&self) -> (f64, f64, f64, f64) {
        let a = self.0.aux;
        (a[0], a[1], a[2], a[3])
    }

    #[getter]
    fn seq(&self) -> u64 {
        self.0.seq
    }
    #[getter]
    fn sent(&self) -> f64 {
        self.0.sent
    }
    #[getter]
    fn q(&self) -> f64 {
        self.0.q
    }
    #[getter]
    fn qd(&self) -> f64 {
        self.0.qd
    }

    #[getter]
    fn link_up(&self) -> bool {
        self.0.link_up
    }

    fn __repr__(&self) -> String {
        let p = self.0;
        format!(
            "ForwardPacket(seq={}, sent={:?}, q={:?}, qd={:?}, aux={:?}, link_up={})",
            p.seq,
            p.sent,
            p.q,
            p.qd,
            p.aux,
            if p.link_up { "True" } else { "False" }
        )
    }
}

/// A slave -> master packet: seq (slave tick), sent (s, slave clock), q, qd (the slave's
/// estimates), t_e (its environment-torque estimate), torque (its control torque), impulse
/// (its torque integrated over the ticks before this one, N m s), and
/// the echo of the freshest master packet it held (echo_seq, echo_sent, echo_q; all None
/// before the first), aux (4 controller-specific floats, zero for A1), and link_up (the
/// slave has heard the master within T_max; docs/faults.md).
#[pyclass(module = "teleop_asp._core", frozen, eq)]
#[derive(Clone, Copy, PartialEq)]
pub struct FeedbackPacket(CoreFeedback);

#[pymethods]
impl FeedbackPacket {
    #[new]
    #[pyo3(signature = (seq, sent, q, qd, t_e, torque, impulse, echo_seq=None, echo_sent=None, echo_q=None, aux=None, link_up=true))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        #[pyo3(from_py_with = seq_arg)] seq: u64,
        #[pyo3(from_py_with = sent_arg)] sent: f64,
        #[pyo3(from_py_with = q_arg)] q: f64,
        #[pyo3(from_py_with = qd_arg)] qd: f64,
        #[pyo3(from_py_with = t_e_arg)] t_e: f64,
        #[pyo3(from_py_with = torque_arg)] torque: f64,
        #[pyo3(from_py_with = impulse_arg)] impulse: f64,
        echo_seq: Option<&Bound<'_, PyAny>>,
        echo_sent: Option<&Bound<'_, PyAny>>,
        echo_q: Option<&Bound<'_, PyAny>>,
        aux: Option<&Bound<'_, PyAny>>,
        #[pyo3(from_py_with = link_up_arg)] link_up: bool,
    ) -> PyResult<Self> {
        let echo_seq: Option<u64> = opt_arg(echo_seq, "echo_seq")?;
        let echo_sent: Option<f64> = opt_arg(echo_sent, "echo_sent")?;
        let echo_q: Option<f64> = opt_arg(echo_q, "echo_q")?;
        for (name, v) in [
            ("sent", sent),
            ("q", q),
            ("qd", qd),
            ("t_e", t_e),
            ("torque", torque),
            ("impulse", impulse),
        ] {
            if !v.is_finite() {
                return Err(input_err(py, name, format!("must be finite, got {v}")));
            }
        }
        let echo = match (echo_seq, echo_sent, echo_q) {
            (None, None, None) => None,
            (Some(seq), Some(sent), Some(q)) => {
                if !(sent.is_finite() && q.is_finite()) {
                    return Err(input_err(py, "echo", "echo_sent and echo_q must be finite"));
                }
                Some(Echo { seq, sent, q })
            }
            _ => {
                return Err(input_err(
                    py,
                    "echo",
                    "give all of echo_seq, echo_sent, echo_q or none",
                ))
            }
        };
        Ok(Self(CoreFeedback {
            seq,
            sent,
            q,
            qd,
            t_e,
            torque,
            impulse,
            echo,
            aux: read_aux(py, aux)?,
            link_up,
        }))
    }

    /// Controller-specific values, a tuple of 4 floats (zero for A1).
    #[getter]
    fn aux(&self) -> (f64, f64, f64, f64) {
        let a = self.0.aux;
        (a[0], a[1], a[2], a[3])
    }

    #[getter]
    fn seq(&self) -> u64 {
        self.0.seq
    }
    #[getter]
    fn sent(&self) -> f64 {
        self.0.sent
    }
    #[getter]
    fn q(&self) -> f64 {
        self.0.q
    }
    #[getter]
    fn qd(&self) -> f64 {
        self.0.qd
    }
    #[getter]
    fn t_e(&self) -> f64 {
        self.0.t_e
    }
    #[getter]
    fn torque(&self) -> f64 {
        self.0.torque
    }
    #[getter]
    fn impulse(&self) -> f64 {
        self.0.impulse
    }
    #[getter]
    fn echo_seq(&self) -> Option<u64> {
        self.0.echo.map(|e| e.seq)
    }
    #[getter]
    fn echo_sent(&self) -> Option<f64> {
        self.0.echo.map(|e| e.sent)
    }
    #[getter]
    fn echo_q(&self) -> Option<f64> {
        self.0.echo.map(|e| e.q)
    }
    #[getter]
    fn link_up(&self) -> bool {
        self.0.link_up
    }

    fn __repr__(&self) -> String {
        let p = self.0;
        format!(
            "FeedbackPacket(seq={}, sent={:?}, q={:?}, qd={:?}, t_e={:?}, torque={:?}, \
             impulse={:?}, echo_seq={:?}, echo_sent={:?}, echo_q={:?}, aux={:?}, link_up={})",
            p.seq,
            p.sent,
            p.q,
            p.qd,
            p.t_e,
            p.torque,
            p.impulse,
            p.echo.map(|e| e.seq),
            p.echo.map(|e| e.sent),
            p.echo.map(|e| e.q),
            p.aux,
            if p.link_up { "True" } else { "False" }
        )
    }
}

fn master_outputs<'py>(py: Python<'py>, o: &MasterOutputs) -> PyResult<Bound<'py, PyDict>> {
    let v = &o.vim;
    [
        ("q_hat", o.q_hat),
        ("qd_hat", o.qd_hat),
        ("t_h_hat", o.t_h_hat),
        ("m_hat", o.m_hat),
        ("vv_hat", o.vv_hat),
        ("vc_hat", o.vc_hat),
        ("qdd_hat", o.qdd_hat),
        ("tau_hat", o.tau_hat),
        ("t_e_recv", o.t_e_recv),
        ("t_ve", v.t_ve),
        ("t_ve_delayed", o.t_ve_delayed),
        ("t_fb", o.t_fb),
        ("t_sliding", o.t_sliding),
        ("sigma", o.sigma),
        ("torque", o.torque),
        ("safe", o.safe),
        ("q_v", v.q_v),
        ("qd_v", v.qd_v),
        ("m_hat_v", v.m_hat),
        ("vv_hat_v", v.vv_hat),
        ("vc_hat_v", v.vc_hat),
        ("qd_hat_v", v.qd_hat),
        ("qdd_hat_v", v.qdd_hat),
        ("ke_hat", v.ke_hat),
        ("xc_hat", v.xc_hat),
        ("be_hat", v.be_hat),
    ]
    .into_py_dict(py)
}

fn slave_outputs<'py>(py: Python<'py>, o: &SlaveOutputs) -> PyResult<Bound<'py, PyDict>> {
    [
        ("q_hat", o.q_hat),
        ("qd_hat", o.qd_hat),
        ("t_e_hat", o.t_e_hat),
        ("m_hat", o.m_hat),
        ("vv_hat", o.vv_hat),
        ("vc_hat", o.vc_hat),
        ("qdd_hat", o.qdd_hat),
        ("q_ref", o.q_ref),
        ("qd_ref", o.qd_ref),
        ("torque", o.torque),
        ("safe", o.safe),
    ]
    .into_py_dict(py)
}

fn fill_safety(d: &Bound<'_, PyDict>, sup: &Supervisor) -> PyResult<()> {
    let (c, w) = (sup.guard().counts(), sup.watchdog());
    d.set_item("non_finite", c.non_finite)?;
    d.set_item("out_of_range", c.out_of_range)?;
    d.set_item("frozen", c.frozen)?;
    d.set_item("gated", c.gated)?;
    d.set_item("reacquired", c.reacquired)?;
    d.set_item("safe_entries", w.entries())?;
    d.set_item("safe_ticks", w.safe_ticks())?;
    d.set_item("health_faults", sup.health_faults())?;
    Ok(())
}

/// One side's controller as a Python class: `Master` and `Slave` differ only in the core
/// type, the scenario's side it is built from, the packets it takes and sends, its
/// outputs dict and the docs.
macro_rules! side_class {
    (
        $(#[$doc:meta])*
        $name:ident($core:ty, $side:ident): $rx:ident => $tx:ident, $outputs:ident;
        $(#[$hold_doc:meta])* hold;
        $(#[$stopped_doc:meta])* stopped;
        $(#[$x_doc:meta])* x;
        $(#[$counters_doc:meta])* counters;
    ) => {
        $(#[$doc])*
        #[pyclass(module = "teleop_asp._core")]
        pub struct $name($core);

        #[pymethods]
        impl $name {
            #[new]
            fn new(py: Python<'_>, scenario: &Bound<'_, PyAny>) -> PyResult<Self> {
                let s = scenario_py::system(scenario)?;
                <$core>::new(s.$side, s.baseline.as_ref())
                    .map(Self)
                    .py_err(py)
            }

            #[pyo3(signature = (y, packet=None))]
            fn step(
                &mut self,
                py: Python<'_>,
                #[pyo3(from_py_with = y_arg)] y: f64,
                packet: Option<&Bound<'_, PyAny>>,
            ) -> PyResult<(f64, $tx)> {
                let packet = read_packet(packet, "packet", |p: &$rx| p.0)?;
                let (t, p) = caught(|| self.0.step(y, packet.as_ref())).py_err(py)?;
                Ok((t, $tx(p)))
            }

            fn outputs<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
                $outputs(py, self.0.outputs())
            }

            $(#[$hold_doc])*
            fn hold(&mut self, #[pyo3(from_py_with = y_arg)] y: f64) -> f64 {
                self.0.hold(y)
            }

            $(#[$stopped_doc])*
            #[getter]
            fn stopped(&self) -> Option<&'static str> {
                crate::errors::stop_reason(self.0.stopped())
            }

            $(#[$x_doc])*
            #[getter]
            fn x<'py>(&self, py: Python<'py>) -> Option<Bound<'py, numpy::PyArray1<f64>>> {
                self.0
                    .a1()
                    .map(|c| c.observer().x().as_slice().to_vec().into_pyarray(py))
            }

            #[getter]
            fn tick(&self) -> u64 {
                self.0.tick()
            }

            $(#[$counters_doc])*
            fn counters<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
                let d = PyDict::new(py);
                d.set_item("packets_rejected", self.0.rejected())?;
                d.set_item("inconsistent", self.0.limits().inconsistent())?;
                if let Some(c) = self.0.a1() {
                    fill_safety(&d, c.supervisor())?;
                    d.set_item("recoveries", c.observer().recoveries())?;
                }
                Ok(d)
            }
        }
    };
}

side_class! {
    /// The master controller of a scenario (a Scenario or its to_dict()): IEAOB_m, the delay
    /// observer, the VIM, the Smith predictor and the sliding-mode term, with the law (24a);
    /// direct force reflection when the scenario's controller is "direct"; a comparison
    /// controller's master for "a2", "a3", "wave", "tdpa" (docs/baselines/).
    ///
    /// step(y, packet) takes the encoder reading (rad; NaN skips the update) and the
    /// FeedbackPacket that arrived this tick (or None), and returns (torque, ForwardPacket).
    /// outputs() is a dict of what the tick computed.
    Master(CoreMaster, master): FeedbackPacket => ForwardPacket, master_outputs;
    /// The torque that holds the master once its controller has stopped (step raised
    /// SafetyError, or any error): damping from consistent readings, the brake at the
    /// working range, nothing when no reading can be trusted (docs/faults.md). Calling it
    /// stops the controller for good.
    hold;
    /// Why the master stopped ("soft_limit", "out_of_range", "controller"), or None.
    stopped;
    /// IEAOB_m's state estimate [q, qd, M, v_v, v_c, T_h], shape (6,); None for a
    /// comparison controller (it has no IEAOB).
    x;
    /// What the controller's fault handling counted (docs/faults.md): packets_rejected,
    /// inconsistent (readings the soft limits did not trust), and for A1 non_finite, out_of_range, frozen, gated, reacquired, safe_entries,
    /// safe_ticks, recoveries, health_faults.
    counters;
}

side_class! {
    /// The slave controller of a scenario: IEAOB_s and the PD law (24b), or a comparison
    /// controller's slave.
    ///
    /// step(y, packet) takes the encoder reading (rad; NaN skips the update) and the
    /// ForwardPacket that arrived this tick (or None), and returns (torque, FeedbackPacket).
    Slave(CoreSlave, slave): ForwardPacket => FeedbackPacket, slave_outputs;
    /// The torque that holds the slave once its controller has stopped: its position at
    /// the stop from consistent readings, the brake at the working range, nothing when no
    /// reading can be trusted (docs/faults.md). Calling it stops the controller for good.
    hold;
    /// Why the slave stopped ("soft_limit", "out_of_range", "controller"), or None.
    stopped;
    /// IEAOB_s's state estimate [q, qd, M, v_v, v_c, T_e], shape (6,); None for a
    /// comparison controller.
    x;
    /// What the controller's fault handling counted (as Master.counters()).
    counters;
}
