//! `run_node`: one side of the teleoperator as a real-time process over UDP
//! (`teleop_core::net::node`), the GIL released while it runs.
//!
//! The node runs on a thread of its own; the calling thread waits for it and, every
//! [`CHECK`], takes the GIL back for a moment to run the pending signal handlers. When
//! one raises (SIGINT's `KeyboardInterrupt`, or whatever a SIGTERM handler raises), the
//! node is asked to stop: it ramps to its hold, releases the device and returns its log,
//! which is returned as for a run that went to its end (with `stats["interrupted"]`
//! true); the exception is swallowed, since the stop is the answer to it.

use std::net::{SocketAddr, ToSocketAddrs};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use numpy::IntoPyArray;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use teleop_core::control::link::{MasterSide, SlaveSide};
use teleop_core::net::node::{run_master, run_slave, NodeLog, NodeSettings};
use teleop_core::net::openhaptics::{run_side_hd, HdSettings};
use teleop_core::net::rt::Histogram;
use teleop_core::net::wire::Reject;
use teleop_core::net::{load_key, Key};
use teleop_core::Error;

use crate::errors::{
    caught, config_err, core_err, input_err, read_arg, read_arg_bool, IntoPyResult,
};
use crate::scenario_py;

/// How often the waiting thread runs the signal handlers.
const CHECK: Duration = Duration::from_millis(20);

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(run_node, m)?)?;
    m.add_function(wrap_pyfunction!(monotonic, m)?)?;
    Ok(())
}

/// Seconds of CLOCK_MONOTONIC, the clock of the nodes' epochs (time.monotonic() on Linux).
#[pyfunction]
fn monotonic() -> f64 {
    teleop_core::net::rt::monotonic()
}

fn address(py: Python<'_>, text: &str, field: &str) -> PyResult<SocketAddr> {
    let refuse = |why: String| config_err(py, field, text, why);
    let mut addrs = text
        .to_socket_addrs()
        .map_err(|e| refuse(format!("must be HOST:PORT ({e})")))?;
    addrs
        .next()
        .ok_or_else(|| refuse("names no address".into()))
}

/// A path (or name) argument: None, a str, or an os.PathLike giving a str; anything else
/// an InputError naming `field`.
fn optional_path(
    py: Python<'_>,
    obj: Option<&Bound<'_, PyAny>>,
    field: &str,
) -> PyResult<Option<String>> {
    let Some(o) = obj.filter(|o| !o.is_none()) else {
        return Ok(None);
    };
    if let Ok(s) = o.extract::<String>() {
        return Ok(Some(s));
    }
    if let Ok(p) = o.call_method0("__fspath__") {
        if let Ok(s) = p.extract::<String>() {
            return Ok(Some(s));
        }
    }
    let kind = o
        .get_type()
        .name()
        .map_or_else(|_| "?".to_string(), |n| n.to_string());
    Err(input_err(
        py,
        field,
        format!("must be a str or a path, not {kind}"),
    ))
}

fn optional_f64(obj: Option<&Bound<'_, PyAny>>, field: &str) -> PyResult<Option<f64>> {
    obj.filter(|o| !o.is_none())
        .map(|o| read_arg::<f64>(o, field))
        .transpose()
}

/// Run one side ("master" or "slave") of a scenario (a Scenario, its to_dict() or TOML
/// text) as a real-time process over UDP, the GIL released, on the simulated device.
///
/// `bind` and `peer` are "HOST:PORT"; `key_file` a pre-shared key file (None: no key,
/// loopback addresses only unless `insecure`); `duration` (s) overrides the scenario's;
/// `emulate` passes the packets sent through the scenario's channel model; `start_at` is
/// the epoch of tick 0 in seconds of monotonic() (give both sides the same; None: now);
/// `spin` (s) spins that long before each tick; `realtime` asks for SCHED_FIFO and
/// locked memory. `device` is "sim" (the simulated joint, the default) or "openhaptics"
/// (joint 1 of a Touch/Phantom through OpenHaptics' HD library `hd_library`, default
/// "libHD.so", the controller stepped in HD's servo callback; `start_at` and `spin` are
/// then not used). A path argument of the wrong type raises InputError naming it.
///
/// Returns (arrays, events, fault, stats): a dict of float64 arrays of shape (T,), the
/// side's columns; the list of (tick, side, what) events; None or the message of the fault
/// that stopped the controller; a dict of the loop's and the link's figures (docs/
/// realtime.md). Invalid settings, addresses, a key file that cannot be read or an
/// address that cannot be bound raise ConfigError naming the field. A signal whose
/// handler raises stops the run cleanly: the log is returned, stats["interrupted"] true.
#[pyfunction]
#[pyo3(signature = (side, scenario, bind, peer, *, key_file=None, duration=None, emulate=None, insecure=None, start_at=None, spin=None, realtime=None, device=None, hd_library=None))]
#[allow(clippy::too_many_arguments)]
fn run_node<'py>(
    py: Python<'py>,
    side: &str,
    scenario: &Bound<'py, PyAny>,
    bind: &str,
    peer: &str,
    key_file: Option<&Bound<'py, PyAny>>,
    duration: Option<&Bound<'py, PyAny>>,
    emulate: Option<&Bound<'py, PyAny>>,
    insecure: Option<&Bound<'py, PyAny>>,
    start_at: Option<&Bound<'py, PyAny>>,
    spin: Option<&Bound<'py, PyAny>>,
    realtime: Option<&Bound<'py, PyAny>>,
    device: Option<&Bound<'py, PyAny>>,
    hd_library: Option<&Bound<'py, PyAny>>,
) -> PyResult<NodeTuple<'py>> {
    let master = match side {
        "master" => true,
        "slave" => false,
        _ => return Err(input_err(py, "side", "must be 'master' or 'slave'")),
    };
    let mut settings = scenario_py::system(scenario)?;
    if let Some(d) = optional_f64(duration, "duration")? {
        settings.duration = d;
    }
    let flag = |o: Option<&Bound<'py, PyAny>>, field: &str, default: bool| {
        o.filter(|o| !o.is_none())
            .map_or(Ok(default), |o| read_arg_bool(o, field))
    };
    let mut node = NodeSettings::new(address(py, bind, "bind")?, address(py, peer, "peer")?);
    node.emulate = flag(emulate, "emulate", true)?;
    node.insecure = flag(insecure, "insecure", false)?;
    node.realtime = flag(realtime, "realtime", false)?;
    node.start_at = optional_f64(start_at, "start_at")?;
    node.spin = optional_f64(spin, "spin")?.unwrap_or(0.0);
    let key_file = optional_path(py, key_file, "key_file")?;
    let key: Option<Key> = key_file.map(load_key).transpose().py_err(py)?;
    let hd = match optional_path(py, device, "device")?.as_deref() {
        None | Some("sim") => None,
        Some("openhaptics") => {
            let mut hd = HdSettings::default();
            if let Some(lib) = optional_path(py, hd_library, "hd_library")? {
                hd.library = lib.into();
            }
            Some(hd)
        }
        Some(other) => {
            return Err(config_err(
                py,
                "device",
                other,
                "must be 'sim' or 'openhaptics'".to_string(),
            ))
        }
    };
    let stop = AtomicBool::new(false);
    let mut raised = false;
    let out = py.detach(|| {
        std::thread::scope(|scope| {
            let handle = scope.spawn(|| {
                caught(|| match (&hd, master) {
                    (None, true) => run_master(&settings, &node, key, &stop),
                    (None, false) => run_slave(&settings, &node, key, &stop),
                    (Some(hd), true) => run_side_hd::<MasterSide>(&settings, &node, key, hd, &stop),
                    (Some(hd), false) => run_side_hd::<SlaveSide>(&settings, &node, key, hd, &stop),
                })
            });
            while !handle.is_finished() {
                std::thread::sleep(CHECK);
                if !stop.load(Ordering::Relaxed) && Python::attach(|py| py.check_signals()).is_err()
                {
                    raised = true;
                    stop.store(true, Ordering::Relaxed);
                }
            }
            handle
                .join()
                .unwrap_or_else(|_| Err(Error::numerical("the node's thread panicked")))
        })
    });
    let log = out.map_err(|e| core_err(py, e))?;
    log_to_py(py, log, raised, node.emulate, settings.dt)
}

type NodeTuple<'py> = (
    Bound<'py, PyDict>,
    Vec<(u64, &'static str, &'static str)>,
    Option<String>,
    Bound<'py, PyDict>,
);

fn quantile(h: &Histogram, q: f64) -> Option<f64> {
    h.quantile_us(q)
}

fn log_to_py<'py>(
    py: Python<'py>,
    log: NodeLog,
    interrupted: bool,
    emulate: bool,
    dt: f64,
) -> PyResult<NodeTuple<'py>> {
    let arrays = PyDict::new(py);
    for (name, col) in log.names.iter().zip(log.columns) {
        arrays.set_item(*name, col.into_pyarray(py))?;
    }
    let events: Vec<_> = log
        .events
        .iter()
        .map(|e| (e.tick, e.side, e.what))
        .collect();
    let fault = log.fault.map(|(_, e)| e.to_string());
    let s = &log.stats;
    let t = &s.timing;
    let d = PyDict::new(py);
    d.set_item("side", log.side)?;
    d.set_item("backend", s.backend)?;
    d.set_item("dt", dt)?;
    d.set_item("ticks", t.ticks)?;
    d.set_item("ticks_recorded", s.ticks_recorded)?;
    d.set_item("deadline_misses", t.deadline_misses)?;
    d.set_item("period_p50_us", quantile(&t.period, 0.5))?;
    d.set_item("period_p99_us", quantile(&t.period, 0.99))?;
    d.set_item("period_p999_us", quantile(&t.period, 0.999))?;
    d.set_item("period_max_us", t.period.max_us())?;
    d.set_item("period_min_us", t.period.min_us())?;
    d.set_item("period_mean_us", t.period.mean_us())?;
    d.set_item("period_histogram_us", t.period.nonzero())?;
    d.set_item("wake_late_max_us", t.wake_late_max_us)?;
    d.set_item("step_max_us", t.step_max_us)?;
    d.set_item("start_late_s", t.start_late)?;
    let p = &t.privileges;
    let rt = PyDict::new(py);
    rt.set_item("requested", p.requested)?;
    rt.set_item("sched_fifo", p.fifo)?;
    rt.set_item("sched_fifo_error", p.fifo_error.as_deref())?;
    rt.set_item("mlockall", p.mlock)?;
    rt.set_item("mlockall_error", p.mlock_error.as_deref())?;
    rt.set_item("timer_slack", p.timer_slack)?;
    d.set_item("realtime", rt)?;
    d.set_item("packets_rx", s.rx.packets_rx)?;
    d.set_item("packets_accepted", s.rx.packets_accepted)?;
    let rejected = PyDict::new(py);
    for r in Reject::ALL {
        rejected.set_item(r.name(), s.rx.rejected.get(r))?;
    }
    d.set_item("packets_rejected", rejected)?;
    d.set_item("packets_rejected_total", s.rx.rejected.total())?;
    d.set_item("packets_tx", s.tx.packets_tx)?;
    d.set_item("tx_full", s.tx.tx_full)?;
    d.set_item("tx_errors", s.tx.tx_errors)?;
    d.set_item("rx_errors", s.tx.rx_errors)?;
    d.set_item("keyed", s.keyed)?;
    d.set_item("emulate", emulate)?;
    d.set_item("local_addr", s.local_addr.to_string())?;
    d.set_item("peer", s.peer.to_string())?;
    match &s.channel {
        Some(c) => {
            let ch = PyDict::new(py);
            for (k, v) in teleop_core::named_fields!(
                c,
                sent,
                lost,
                duplicated,
                delivered,
                stale,
                outage_lost,
                corrupted
            ) {
                ch.set_item(k, v)?;
            }
            d.set_item("channel", ch)?;
        }
        None => d.set_item("channel", py.None())?,
    }
    d.set_item("stop_tick", s.stop_tick)?;
    d.set_item("interrupted", interrupted)?;
    d.set_item("events_dropped", s.events_dropped)?;
    let ev = PyList::empty(py);
    for e in &log.events {
        let x = PyDict::new(py);
        x.set_item("tick", e.tick)?;
        x.set_item("t", e.tick as f64 * dt)?;
        x.set_item("side", e.side)?;
        x.set_item("what", e.what)?;
        ev.append(x)?;
    }
    d.set_item("events", ev)?;
    d.set_item("fault", fault.as_deref())?;
    Ok((arrays, events, fault, d))
}
