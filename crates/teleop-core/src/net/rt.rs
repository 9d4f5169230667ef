//! The real-time loop: a step run at a fixed tick against absolute deadlines.
//!
//! Tick `k` is released at `epoch + k·dt` on `CLOCK_MONOTONIC`. The loop sleeps until the
//! release with `clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)`, so the error of one
//! tick never carries into the next (a relative sleep would add each tick's lateness to
//! every later one), after asking the kernel for a small timer slack
//! (`prctl(PR_SET_TIMERSLACK)`, 1 µs by default instead of 50 µs). On request it wakes
//! `spin` early and spins on the clock for the rest, which trims the wake-up latency but
//! keeps a core busy: two spinning loops starve a 2-core machine, so it is off by
//! default.
//!
//! A tick whose step ends after the next release has missed its deadline and is
//! counted ([`LoopStats::deadline_misses`]). The loop never skips a tick: a late tick is
//! followed by the next at once, so the tick count stays the clock (a controller's send
//! times are `k·dt`), and a stall shows as a burst of short periods after a long one.
//!
//! The period (the time between two consecutive wake-ups) is recorded in a fixed
//! histogram of 1 µs bins ([`Histogram`]), allocated when the loop is made; nothing
//! allocates per tick. With [`LoopSettings::realtime`] the loop asks for `SCHED_FIFO` and
//! locked memory (`mlockall`) for the thread that runs it and reports what it got
//! ([`Privileges`]); a refusal is reported, never an error.

use crate::{validate, Error, Result};

/// Bins of the period histogram, one per microsecond: periods up to 20 ms are binned, a
/// longer one is counted apart (and the maximum is kept exactly).
pub const HISTOGRAM_BINS: usize = 20_000;

/// A histogram of durations in 1 µs bins up to [`HISTOGRAM_BINS`] µs, with the count
/// above, the exact maximum and the sum. Allocated once; [`Histogram::record`] does not
/// allocate.
#[derive(Debug, Clone, PartialEq)]
pub struct Histogram {
    bins: Vec<u32>,
    above: u64,
    count: u64,
    max_ns: u64,
    min_ns: u64,
    sum_ns: u128,
}

impl Default for Histogram {
    fn default() -> Self {
        Self::new()
    }
}

impl Histogram {
    /// An empty histogram.
    pub fn new() -> Self {
        Self {
            bins: vec![0; HISTOGRAM_BINS],
            above: 0,
            count: 0,
            max_ns: 0,
            min_ns: u64::MAX,
            sum_ns: 0,
        }
    }

    /// Count one duration of `ns` nanoseconds.
    pub fn record(&mut self, ns: u64) {
        let us = (ns / 1000) as usize;
        match self.bins.get_mut(us) {
            Some(b) => *b = b.saturating_add(1),
            None => self.above = self.above.saturating_add(1),
        }
        self.count = self.count.saturating_add(1);
        self.max_ns = self.max_ns.max(ns);
        self.min_ns = self.min_ns.min(ns);
        self.sum_ns = self.sum_ns.saturating_add(u128::from(ns));
    }

    /// Durations counted.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// The `q`-quantile (`0 ≤ q ≤ 1`), µs: the upper edge of the first bin where the
    /// cumulative count reaches `⌈q·n⌉` (so within 1 µs above the true quantile), never
    /// above the maximum; `None` when empty or `q` is outside `[0, 1]`.
    pub fn quantile_us(&self, q: f64) -> Option<f64> {
        if self.count == 0 || !(0.0..=1.0).contains(&q) {
            return None;
        }
        let rank = ((q * self.count as f64).ceil() as u64).max(1);
        let mut seen = 0u64;
        for (i, &b) in self.bins.iter().enumerate() {
            seen += u64::from(b);
            if seen >= rank {
                return Some(((i + 1) as f64).min(self.max_us().unwrap_or(f64::MAX)));
            }
        }
        self.max_us()
    }

    /// The longest duration, µs (`None` when empty).
    pub fn max_us(&self) -> Option<f64> {
        (self.count > 0).then(|| self.max_ns as f64 / 1e3)
    }

    /// The shortest duration, µs (`None` when empty).
    pub fn min_us(&self) -> Option<f64> {
        (self.count > 0).then(|| self.min_ns as f64 / 1e3)
    }

    /// The mean duration, µs (`None` when empty).
    pub fn mean_us(&self) -> Option<f64> {
        (self.count > 0).then(|| self.sum_ns as f64 / self.count as f64 / 1e3)
    }

    /// Durations longer than the binned range.
    pub fn above(&self) -> u64 {
        self.above
    }

    /// The non-empty bins, `(lower edge µs, count)`, then the count above the range at
    /// [`HISTOGRAM_BINS`] (for writing the histogram out; allocates).
    pub fn nonzero(&self) -> Vec<(u32, u64)> {
        let mut out: Vec<(u32, u64)> = self
            .bins
            .iter()
            .enumerate()
            .filter(|(_, &b)| b > 0)
            .map(|(i, &b)| (i as u32, u64::from(b)))
            .collect();
        if self.above > 0 {
            out.push((HISTOGRAM_BINS as u32, self.above));
        }
        out
    }
}

/// How a [`RtLoop`] runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopSettings {
    /// The tick, s (finite, `> 0`, at least 10 µs).
    pub dt: f64,
    /// Wake this long before each release and spin on the clock for the rest, s (`0`: no
    /// spinning, the default; at most `dt`).
    pub spin: f64,
    /// The timer slack asked for, ns (`1000` by default; Linux only).
    pub timer_slack_ns: u64,
    /// Ask for `SCHED_FIFO` at [`LoopSettings::priority`] and `mlockall`.
    pub realtime: bool,
    /// The `SCHED_FIFO` priority asked for with `realtime` (1–99; 80 by default).
    pub priority: i32,
}

impl LoopSettings {
    /// A loop at tick `dt`, no spinning, 1 µs of timer slack, not real-time.
    pub fn new(dt: f64) -> Self {
        Self {
            dt,
            spin: 0.0,
            timer_slack_ns: 1000,
            realtime: false,
            priority: 80,
        }
    }

    /// Check the settings; errors name `"dt"`, `"spin"`, `"priority"`.
    pub fn validate(&self) -> Result<()> {
        validate::positive("dt", self.dt)?;
        if self.dt < 1e-5 || self.dt > 10.0 {
            return Err(Error::config("dt", self.dt, "must lie in [1e-5, 10] s"));
        }
        validate::nonnegative("spin", self.spin)?;
        if self.spin > self.dt {
            return Err(Error::config("spin", self.spin, "must be at most dt"));
        }
        if !(1..=99).contains(&self.priority) {
            return Err(Error::config(
                "priority",
                self.priority,
                "must lie in 1..=99",
            ));
        }
        Ok(())
    }
}

/// What the host granted a loop that asked ([`LoopSettings::realtime`]).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Privileges {
    /// Whether `SCHED_FIFO` and locked memory were asked for.
    pub requested: bool,
    /// `SCHED_FIFO` granted.
    pub fifo: bool,
    /// Why not, when asked and refused (the OS's message).
    pub fifo_error: Option<String>,
    /// `mlockall(MCL_CURRENT | MCL_FUTURE)` granted.
    pub mlock: bool,
    /// Why not, when asked and refused.
    pub mlock_error: Option<String>,
    /// The timer slack was set.
    pub timer_slack: bool,
}

/// What a loop measured.
#[derive(Debug, Clone, PartialEq)]
pub struct LoopStats {
    /// Ticks run.
    pub ticks: u64,
    /// Ticks whose step ended after the next tick's release.
    pub deadline_misses: u64,
    /// The periods between consecutive wake-ups.
    pub period: Histogram,
    /// The latest wake-up after a release, µs.
    pub wake_late_max_us: f64,
    /// The longest step, µs.
    pub step_max_us: f64,
    /// How late the first tick woke after its release, s (a side started after the
    /// common epoch; it then runs its ticks back to back until it has caught up).
    pub start_late: f64,
    /// What was asked for and granted.
    pub privileges: Privileges,
}

impl Default for LoopStats {
    fn default() -> Self {
        Self::new()
    }
}

impl LoopStats {
    /// Nothing measured yet.
    pub fn new() -> Self {
        Self {
            ticks: 0,
            deadline_misses: 0,
            period: Histogram::new(),
            wake_late_max_us: 0.0,
            step_max_us: 0.0,
            start_late: 0.0,
            privileges: Privileges::default(),
        }
    }
}

/// What the step says after a tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flow {
    /// Run the next tick.
    Continue,
    /// End the loop after this tick.
    Stop,
}

/// The real-time loop (see the module documentation).
#[derive(Debug, Clone)]
pub struct RtLoop {
    settings: LoopSettings,
    dt_ns: u64,
    spin_ns: u64,
    stats: LoopStats,
}

impl RtLoop {
    /// A loop with `settings` (validated), its histogram allocated.
    pub fn new(settings: LoopSettings) -> Result<Self> {
        settings.validate()?;
        Ok(Self {
            settings,
            dt_ns: (settings.dt * 1e9).round() as u64,
            spin_ns: (settings.spin * 1e9).round() as u64,
            stats: LoopStats::new(),
        })
    }

    /// Run `step(k, now)` for `k = 0, 1, …` at the releases `epoch + k·dt` (`epoch` in
    /// seconds of [`monotonic`], `None`: now; `now` the wake-up time in seconds since
    /// `epoch`), until it returns [`Flow::Stop`] or `max_ticks` ticks are done. Asks for
    /// the timer slack and, if set, the real-time privileges first, for the calling
    /// thread (locking the memory of a large process takes tens of milliseconds: an
    /// epoch of `None` is taken after it). Allocates nothing per tick. An epoch in the
    /// past starts at once and catches up.
    pub fn run<F: FnMut(u64, f64) -> Flow>(
        &mut self,
        epoch: Option<f64>,
        max_ticks: u64,
        mut step: F,
    ) -> &LoopStats {
        self.stats.privileges = prepare(&self.settings);
        let epoch_ns = match epoch {
            Some(e) if e.is_finite() && e > 0.0 => (e * 1e9) as u64,
            _ => monotonic_ns(),
        };
        let mut last_wake: Option<u64> = None;
        let mut late_max = 0u64;
        let mut step_max = 0u64;
        for k in 0..max_ticks {
            let release = epoch_ns.saturating_add(k.saturating_mul(self.dt_ns));
            sleep_until(release.saturating_sub(self.spin_ns));
            let mut wake = monotonic_ns();
            while wake < release {
                core::hint::spin_loop();
                wake = monotonic_ns();
            }
            if let Some(prev) = last_wake {
                self.stats.period.record(wake.saturating_sub(prev));
            } else {
                self.stats.start_late = wake.saturating_sub(release) as f64 / 1e9;
            }
            last_wake = Some(wake);
            if k > 0 {
                late_max = late_max.max(wake.saturating_sub(release));
            }
            let flow = step(k, wake.saturating_sub(epoch_ns) as f64 / 1e9);
            let end = monotonic_ns();
            step_max = step_max.max(end.saturating_sub(wake));
            if end > release.saturating_add(self.dt_ns) {
                self.stats.deadline_misses += 1;
            }
            self.stats.ticks += 1;
            if flow == Flow::Stop {
                break;
            }
        }
        self.stats.wake_late_max_us = late_max as f64 / 1e3;
        self.stats.step_max_us = step_max as f64 / 1e3;
        &self.stats
    }

    /// What the last [`RtLoop::run`] measured.
    pub fn stats(&self) -> &LoopStats {
        &self.stats
    }

    /// The settings.
    pub fn settings(&self) -> &LoopSettings {
        &self.settings
    }
}

/// Seconds of `CLOCK_MONOTONIC` (the clock of Python's `time.monotonic()` on Linux,
/// shared by every process of the host).
pub fn monotonic() -> f64 {
    monotonic_ns() as f64 / 1e9
}

/// Nanoseconds of `CLOCK_MONOTONIC` ([`monotonic`]).
#[cfg(unix)]
pub(crate) fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC always exists.
    unsafe {
        libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts);
    }
    (ts.tv_sec as u64)
        .saturating_mul(1_000_000_000)
        .saturating_add(ts.tv_nsec as u64)
}

#[cfg(not(unix))]
pub(crate) fn monotonic_ns() -> u64 {
    use std::sync::OnceLock;
    use std::time::Instant;
    static BASE: OnceLock<Instant> = OnceLock::new();
    // Offset by a day so that an epoch "in the past" is never before 0.
    BASE.get_or_init(Instant::now).elapsed().as_nanos() as u64 + 86_400_000_000_000
}

/// Sleep until `CLOCK_MONOTONIC` reads `t_ns` (at once if it has passed).
#[cfg(target_os = "linux")]
fn sleep_until(t_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (t_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (t_ns % 1_000_000_000) as libc::c_long,
    };
    loop {
        // SAFETY: `ts` is a valid timespec; no remainder is asked for (absolute sleep).
        let r = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                core::ptr::null_mut(),
            )
        };
        if r != libc::EINTR {
            break;
        }
    }
}

#[cfg(not(target_os = "linux"))]
fn sleep_until(t_ns: u64) {
    let now = monotonic_ns();
    if t_ns > now {
        std::thread::sleep(std::time::Duration::from_nanos(t_ns - now));
    }
}

/// The timer slack, then, if asked, `SCHED_FIFO` and `mlockall`, for the calling thread.
#[cfg(target_os = "linux")]
fn prepare(s: &LoopSettings) -> Privileges {
    let mut p = Privileges {
        requested: s.realtime,
        ..Privileges::default()
    };
    // SAFETY: PR_SET_TIMERSLACK takes one integer argument; the others are ignored.
    p.timer_slack = unsafe {
        libc::prctl(
            libc::PR_SET_TIMERSLACK,
            s.timer_slack_ns as libc::c_ulong,
            0,
            0,
            0,
        )
    } == 0;
    if s.realtime {
        let param = libc::sched_param {
            sched_priority: s.priority,
        };
        // SAFETY: `param` is a valid sched_param; pid 0 is the calling thread.
        if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } == 0 {
            p.fifo = true;
        } else {
            p.fifo_error = Some(std::io::Error::last_os_error().to_string());
        }
        // SAFETY: mlockall takes flags only.
        if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } == 0 {
            p.mlock = true;
        } else {
            p.mlock_error = Some(std::io::Error::last_os_error().to_string());
        }
    }
    p
}

#[cfg(not(target_os = "linux"))]
fn prepare(s: &LoopSettings) -> Privileges {
    let why = Some("not available on this platform".to_string());
    Privileges {
        requested: s.realtime,
        fifo: false,
        fifo_error: if s.realtime { why.clone() } else { None },
        mlock: false,
        mlock_error: if s.realtime { why } else { None },
        timer_slack: false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_of_a_known_histogram() {
        let mut h = Histogram::new();
        assert_eq!(h.quantile_us(0.5), None);
        assert_eq!(h.max_us(), None);
        for _ in 0..990 {
            h.record(1_000_400); // 1000.4 µs
        }
        for _ in 0..9 {
            h.record(1_200_000);
        }
        h.record(25_000_000); // beyond the bins
        assert_eq!(h.count(), 1000);
        assert_eq!(h.above(), 1);
        assert_eq!(h.quantile_us(0.5), Some(1001.0));
        assert_eq!(h.quantile_us(0.99), Some(1001.0));
        assert_eq!(h.quantile_us(0.999), Some(1201.0));
        assert_eq!(h.quantile_us(1.0), Some(25_000.0));
        assert_eq!(h.max_us(), Some(25_000.0));
        assert_eq!(h.quantile_us(1.5), None);
        assert_eq!(h.nonzero().last(), Some(&(HISTOGRAM_BINS as u32, 1)));
    }

    #[test]
    fn settings_are_checked() {
        let mut s = LoopSettings::new(1e-3);
        assert!(RtLoop::new(s).is_ok());
        s.spin = 2e-3;
        assert!(matches!(RtLoop::new(s), Err(Error::Config { ref field, .. }) if field == "spin"));
        s.spin = 0.0;
        s.priority = 0;
        assert!(RtLoop::new(s).is_err());
        assert!(RtLoop::new(LoopSettings::new(f64::NAN)).is_err());
    }

    #[test]
    fn a_loop_keeps_its_tick_against_absolute_deadlines() {
        let mut l = RtLoop::new(LoopSettings::new(2e-3)).unwrap();
        let mut seen = Vec::with_capacity(100);
        let t0 = monotonic();
        let stats = l
            .run(Some(t0), 100, |k, now| {
                seen.push((k, now));
                if k == 49 {
                    Flow::Stop
                } else {
                    Flow::Continue
                }
            })
            .clone();
        assert_eq!(stats.ticks, 50);
        assert_eq!(stats.period.count(), 49);
        // Absolute deadlines: tick k never wakes before k·dt, and the whole run is not
        // stretched by the per-tick latencies (each at most a few ms on a loaded host).
        for &(k, now) in &seen {
            assert!(now >= k as f64 * 2e-3 - 1e-6, "{k} {now}");
        }
        let end = seen.last().unwrap().1;
        assert!(end < 49.0 * 2e-3 + 0.05, "{end}");
        let p50 = stats.period.quantile_us(0.5).unwrap();
        assert!((1500.0..4000.0).contains(&p50), "{p50}");
        assert!(!stats.privileges.requested);
    }

    #[test]
    fn a_late_epoch_catches_up_without_skipping() {
        let mut l = RtLoop::new(LoopSettings::new(1e-3)).unwrap();
        let mut ks = Vec::new();
        let stats = l.run(Some(monotonic() - 0.02), 30, |k, _| {
            ks.push(k);
            Flow::Continue
        });
        assert_eq!(stats.ticks, 30);
        assert!(stats.start_late >= 0.02);
        assert_eq!(ks, (0..30).collect::<Vec<_>>());
    }

    #[test]
    fn a_refused_privilege_is_reported_not_raised() {
        let mut s = LoopSettings::new(1e-3);
        s.realtime = true;
        let mut l = RtLoop::new(s).unwrap();
        let p = l.run(None, 2, |_, _| Flow::Continue).privileges.clone();
        assert!(p.requested);
        assert_eq!(p.fifo, p.fifo_error.is_none());
        assert_eq!(p.mlock, p.mlock_error.is_none());
    }
}
