//! What only the scenario's own tables can check, named as the file names them: every
//! setting of a flat table, the kind in use or not (a file with a bad value anywhere is
//! refused), the sensor fault's window, the name. The rest is checked by the parts the
//! settings fan out to ([`super::Scenario::validate`]).

use super::{Channel, Delay, DelayKind, Device, FaultKind, Intent, IntentKind, Loss};
use crate::estimation::delay_observer::DelayObserverSettings;
use crate::sim::channel::order_preserved;
use crate::validate::{self, join, probability};
use crate::{Error, Result};

fn nonnegative_list(field: &str, xs: &[f64]) -> Result<()> {
    for (i, &v) in xs.iter().enumerate() {
        validate::nonnegative(&format!("{field}[{i}]"), v)?;
    }
    Ok(())
}

/// Non-empty, strictly increasing, and starting at `first` unless `None` (`ts` finite).
fn times(field: &str, ts: &[f64], first: Option<f64>) -> Result<()> {
    let Some(&t0) = ts.first() else {
        return Err(Error::config(field, "[]", "must not be empty"));
    };
    if let Some(f) = first {
        if t0 != f {
            return Err(Error::config(
                format!("{field}[0]"),
                t0,
                format!("must be {f}"),
            ));
        }
    }
    validate::increasing(field, ts)
}

fn same_length(field: &str, n: usize, other: &str, m: usize) -> Result<()> {
    if n == m {
        Ok(())
    } else {
        Err(Error::config(
            field,
            format!("<{n} values>"),
            format!("must have as many values as {other} ({m})"),
        ))
    }
}

/// A scenario's name names the directory `teleop-asp run` writes: a slug of 1 to 64
/// letters, digits, `.`, `_` or `-`, starting with a letter or a digit, without `..`.
pub(super) fn name(name: &str) -> Result<()> {
    let mut chars = name.chars();
    let first_ok = chars.next().is_some_and(|c| c.is_ascii_alphanumeric());
    let rest_ok = chars.all(|c| c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-'));
    if first_ok && rest_ok && name.len() <= 64 && !name.contains("..") {
        Ok(())
    } else {
        Err(Error::config(
            "name",
            name,
            "must be 1 to 64 letters, digits, '.', '_' or '-', starting with a letter or a \
             digit, without '..' (it names a directory)",
        ))
    }
}

impl Device {
    /// The device's settings, and its sensor fault's.
    pub(super) fn check(&self, at: &str) -> Result<()> {
        self.settings().validate(at)?;
        validate::finite(&join(at, "fault_start"), self.fault_start)?;
        validate::finite(&join(at, "fault_end"), self.fault_end)?;
        validate::finite(&join(at, "fault_offset"), self.fault_offset)?;
        if self.fault != FaultKind::None && self.fault_end <= self.fault_start {
            return Err(Error::config(
                join(at, "fault_end"),
                self.fault_end,
                "must be > fault_start",
            ));
        }
        Ok(())
    }
}

impl Intent {
    /// Every setting of every kind, and the structure of the kind in use.
    pub(super) fn check(&self, at: &str) -> Result<()> {
        validate::finite_each(&join(at, "times"), &self.times)?;
        validate::finite_each(&join(at, "positions"), &self.positions)?;
        validate::finite(&join(at, "amplitude"), self.amplitude)?;
        validate::positive(&join(at, "period"), self.period)?;
        validate::finite(&join(at, "phase"), self.phase)?;
        validate::finite(&join(at, "offset"), self.offset)?;
        validate::positive(&join(at, "trace_dt"), self.trace_dt)?;
        match self.kind {
            IntentKind::Waypoints => {
                times(&join(at, "times"), &self.times, None)?;
                same_length(
                    &join(at, "positions"),
                    self.positions.len(),
                    &join(at, "times"),
                    self.times.len(),
                )
            }
            IntentKind::Trace if self.positions.is_empty() => Err(Error::config(
                join(at, "positions"),
                "[]",
                "must not be empty",
            )),
            _ => Ok(()),
        }
    }
}

impl Delay {
    /// Every setting of every kind, and the structure of the kind in use.
    fn check(&self, at: &str) -> Result<()> {
        validate::nonnegative(&join(at, "value"), self.value)?;
        validate::nonnegative(&join(at, "low"), self.low)?;
        validate::nonnegative(&join(at, "high"), self.high)?;
        if self.low > self.high {
            return Err(Error::config(
                join(at, "low"),
                self.low,
                format!("must be <= high = {}", self.high),
            ));
        }
        validate::finite_each(&join(at, "times"), &self.times)?;
        nonnegative_list(&join(at, "delays"), &self.delays)?;
        validate::nonnegative(&join(at, "sigma"), self.sigma)?;
        nonnegative_list(&join(at, "trace"), &self.trace)?;
        validate::positive(&join(at, "alpha"), self.alpha)?;
        validate::positive(&join(at, "smoothing"), self.smoothing)?;
        match self.kind {
            DelayKind::Piecewise => {
                times(&join(at, "times"), &self.times, Some(0.0))?;
                same_length(
                    &join(at, "delays"),
                    self.delays.len(),
                    &join(at, "times"),
                    self.times.len(),
                )
            }
            DelayKind::RandomWalk | DelayKind::Transport
                if !(self.low..=self.high).contains(&self.value) =>
            {
                Err(Error::config(
                    join(at, "value"),
                    self.value,
                    format!("must lie in [low, high] = [{}, {}]", self.low, self.high),
                ))
            }
            DelayKind::Transport => order_preserved(at, self.low, self.high, self.smoothing),
            DelayKind::Pareto if self.low <= 0.0 => Err(Error::config(
                join(at, "low"),
                self.low,
                "must be > 0 for a Pareto delay",
            )),
            DelayKind::Trace if self.trace.is_empty() => {
                Err(Error::config(join(at, "trace"), "[]", "must not be empty"))
            }
            _ => Ok(()),
        }
    }
}

impl Loss {
    /// Every probability, the model in use or not.
    fn check(&self, at: &str) -> Result<()> {
        for (name, v) in
            crate::named_fields!(self, p, p_good_to_bad, p_bad_to_good, loss_good, loss_bad)
        {
            probability(&join(at, name), v)?;
        }
        Ok(())
    }
}

impl Channel {
    /// The delay's and the loss's settings of every kind (the rest is checked by the
    /// simulated channel).
    pub(super) fn check(&self, at: &str) -> Result<()> {
        self.delay.check(&join(at, "delay"))?;
        self.loss.check(&join(at, "loss"))
    }
}

/// The delay observer's covariances, by their diagonals as the file states them
/// (`order + 1` of each, each entry named; the order and the rest are checked by the delay
/// observer).
pub(super) fn delay_observer(d: &DelayObserverSettings, at: &str) -> Result<()> {
    validate::order_in(
        &join(at, "order"),
        d.order,
        1,
        crate::estimation::pade::MAX_ORDER,
    )?;
    let n = d.order + 1;
    for (name, m) in [("q", &d.q), ("p0", &d.p0)] {
        if m.nrows() != n || m.ncols() != n {
            return Err(Error::config(
                join(at, name),
                format!("<{} values>", m.nrows()),
                format!("must have order + 1 = {n} values"),
            ));
        }
    }
    nonnegative_list(&join(at, "q"), d.q.diagonal().as_slice())?;
    for (i, &v) in d.p0.diagonal().iter().enumerate() {
        validate::positive(&format!("{}[{i}]", join(at, "p0")), v)?;
    }
    Ok(())
}
