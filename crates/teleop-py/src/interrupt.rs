//! Long calls that Ctrl-C stops, and that no Rust panic leaves.
//!
//! A long call (`simulate`, `simulate_many`, `soak`, `Ieaob.run`, `DelayObserver.run`)
//! runs with the GIL released, so Python's own handler cannot run until it returns. The
//! core asks a stop hook every few ticks (`teleop_core::sim::stop`); the hook here looks
//! at the clock and, every [`CHECK_INTERVAL`], takes the GIL back for a moment to run the
//! pending signal handlers (`PyErr_CheckSignals`, on the main thread; elsewhere it does
//! nothing, as in Python). When a handler raises (SIGINT's: `KeyboardInterrupt`), the
//! call stops and raises that exception. Between checks the hook is one clock read per
//! `STOP_EVERY` ticks; it allocates nothing.
//!
//! The work also runs under [`caught`]: a panic comes back as a `NumericalError`.

use std::time::{Duration, Instant};

use pyo3::prelude::*;

use crate::errors::{caught, core_err};

/// How often a long call runs the signal handlers. The latency of Ctrl-C is about this;
/// taking the GIL this often costs nothing measurable, even while another thread holds it
/// (the wait is then at most the interpreter's switch interval, 5 ms).
pub const CHECK_INTERVAL: Duration = Duration::from_millis(50);

/// The stop hook of one long call (see the module documentation).
pub struct Interrupt {
    last: Instant,
    raised: Option<PyErr>,
}

impl Interrupt {
    fn new() -> Self {
        Self {
            last: Instant::now(),
            raised: None,
        }
    }

    /// Whether to stop: a signal handler raised. Called with the GIL released.
    pub fn stop(&mut self) -> bool {
        if self.raised.is_some() {
            return true;
        }
        if self.last.elapsed() < CHECK_INTERVAL {
            return false;
        }
        self.last = Instant::now();
        if let Err(e) = Python::attach(|py| py.check_signals()) {
            self.raised = Some(e);
        }
        self.raised.is_some()
    }
}

/// Run `work` with the GIL released, its stop hook an [`Interrupt`], a panic in it caught.
/// Returns what it returned, or raises: the exception a signal handler raised (during the
/// work, or since its last check: a pending Ctrl-C is raised here, before anything is
/// converted to Python), a `NumericalError` for a panic, the core's error mapped by
/// [`core_err`].
pub fn run_detached<T, F>(py: Python<'_>, work: F) -> PyResult<T>
where
    T: Send,
    F: FnOnce(&mut dyn FnMut() -> bool) -> teleop_core::Result<T> + Send,
{
    let mut intr = Interrupt::new();
    let out = py.detach(|| caught(|| work(&mut || intr.stop())));
    if let Some(e) = intr.raised {
        return Err(e);
    }
    py.check_signals()?;
    out.map_err(|e| core_err(py, e))
}
