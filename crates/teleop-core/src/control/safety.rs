//! What keeps A1's master and slave safe when the network or a sensor fails
//! (`docs/faults.md`): the measurement guard in front of each observer and the link
//! watchdog with its safe state.
//!
//! # The measurement guard
//!
//! Before IEAOB fuses a reading `y`, [`Guard::screen`] decides whether it may. A reading
//! is not fused when it is
//! - not finite (NaN, ±∞);
//! - out of range, `|y| > q_range`;
//! - frozen: bit-identical to the last `frozen_ticks` readings (off with `0`: an encoder
//!   with quantisation and no noise legitimately reads the same count for seconds at
//!   rest, so only a sensor with noise can be judged this way);
//! - gated: its innovation against the observer's prior, `ν = y − q̂⁻`, fails a χ² test
//!   with one degree of freedom, `ν²/(P_qq + R) > chi2`, *and* exceeds `gate_floor` in
//!   size. The floor is there because the tuned observers are deliberately confident (a
//!   small `Q` identifies the parameters): in fast transients they lag the joint by up to
//!   17 mrad, a normalised innovation of 10⁴, on readings that are right
//!   (`docs/faults.md`). A glitch must be both improbable and physically large.
//!
//! After `reacquire` consecutive gated readings the observer is judged lost rather than
//! the reading wrong: it re-acquires ([`crate::estimation::ieaob::Ieaob::reacquire`]) and
//! fuses the reading.
//!
//! # The link watchdog and the safe state
//!
//! A side counts the ticks since its last *fresh* packet. Past `t_max` of silence, or when
//! the peer says (its packets' `link_up`) that it hears nothing, or when no reading has
//! been fused for `t_max`, the side enters its safe state:
//! - master: no force feedback, damping only, `T_m = −b q̂̇_m`;
//! - slave: hold the position it had on entry with its PD, `T_s = K_p (q_hold − q̂_s) −
//!   K_v q̂̇_s + T̂_f`, and no `T̂_e` fed forward (nothing pushes on the environment on
//!   the strength of an estimate no one is commanding).
//!
//! Both laws act on the observer's posterior only on a tick whose reading was fused. On a
//! tick without one, the posterior is the observer's open-loop prediction, which a safe
//! state never drives the motor from: it damps the last fused velocity, `−b q̂̇_last`, for
//! up to `t_max` (at most [`crate::control::limits::BLIND`]) and then applies no torque
//! (the sensor safe state, entered after `t_max` without a fused reading, applies none).
//! `b` must exceed the devices' negative viscous coefficient, `b > −v_v` (the printed plant
//! is active, and a joint left to it speeds up): the scenario's validation says so.
//!
//! The observers keep running with the torque applied. When the cause clears, the side
//! leaves the safe state and blends from the safe torque to its law's over `ramp`.
//!
//! # The estimator trip
//!
//! An observer that has to recover (`Ieaob::recover`: a failed update or propagation, an
//! unhealthy covariance) now and then is mended; one that recovers over and over is
//! broken, and the torques computed from it are garbage. [`EstimatorTrip`] integrates the
//! recoveries with a leak of time constant [`RECOVERY_TAU`]; past `recovery_limit` the
//! controller stops for good: its `step` returns an error from then on, and the caller
//! (the simulated system, or a real loop) holds the device from its encoder readings.

use crate::{validate, Error, Result};

/// Settings of the guard and the watchdog, shared by A1's master and slave.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields)
)]
pub struct SafetySettings {
    /// Silence (no fresh packet) after which a side enters its safe state, s (`> 0`;
    /// `∞` turns the watchdog off).
    pub t_max: f64,
    /// The master's damping in the safe state, N·m·s/rad (`≥ 0`).
    pub damping: f64,
    /// Time to blend back from the safe torque to the law's on resuming, s (`≥ 0`).
    pub ramp: f64,
    /// Largest plausible `|position|`, rad (`> 0`): a reading or a packet position beyond
    /// it is out of range.
    pub q_range: f64,
    /// The working range `|q| ≤ q_limit`, rad (`0 < q_limit < q_range`): a joint whose
    /// braking distance would take it past it stops its side for good
    /// ([`crate::control::limits`]).
    pub q_limit: f64,
    /// χ² gate on the normalised innovation of a reading (`> 0`; `∞` turns it off).
    pub chi2: f64,
    /// Smallest `|ν|` the gate refuses, rad (`≥ 0`).
    pub gate_floor: f64,
    /// Consecutive gated readings after which the observer re-acquires (`≥ 1`).
    pub reacquire: u32,
    /// Identical readings after which a repeated one is frozen (`0`: off).
    pub frozen_ticks: u32,
    /// Observer recoveries, leaking with the time constant [`RECOVERY_TAU`], beyond which
    /// the controller stops (`> 0`; `∞`: never).
    pub recovery_limit: f64,
}

/// Time constant of the leak of [`EstimatorTrip`], s.
pub const RECOVERY_TAU: f64 = 1.0;

impl Default for SafetySettings {
    /// `t_max 0.25 s`, `damping 0.01`, `ramp 0.1 s`, `q_range π`, `q_limit 1 rad`, `chi2 25`,
    /// `gate_floor 0.05 rad`, `reacquire 20`, `frozen_ticks 0`, `recovery_limit 5`.
    fn default() -> Self {
        Self {
            t_max: 0.25,
            damping: 0.01,
            ramp: 0.1,
            q_range: core::f64::consts::PI,
            q_limit: 1.0,
            chi2: 25.0,
            gate_floor: 0.05,
            reacquire: 20,
            frozen_ticks: 0,
            recovery_limit: 5.0,
        }
    }
}

impl SafetySettings {
    /// Check the settings; errors name `"{prefix}.t_max"` and so on.
    pub fn validate(&self, prefix: &str) -> Result<()> {
        let f = |n: &str| format!("{prefix}.{n}");
        // NaN fails too; +∞ turns the watchdog off.
        if self.t_max.is_nan() || self.t_max <= 0.0 {
            return Err(Error::config(f("t_max"), self.t_max, "must be > 0"));
        }
        validate::nonnegative(&f("damping"), self.damping)?;
        validate::nonnegative(&f("ramp"), self.ramp)?;
        validate::positive(&f("q_range"), self.q_range)?;
        validate::positive(&f("q_limit"), self.q_limit)?;
        if self.q_limit >= self.q_range {
            return Err(Error::config(
                f("q_limit"),
                self.q_limit,
                format!("must be < q_range = {}", self.q_range),
            ));
        }
        if self.chi2.is_nan() || self.chi2 <= 0.0 {
            return Err(Error::config(f("chi2"), self.chi2, "must be > 0"));
        }
        validate::nonnegative(&f("gate_floor"), self.gate_floor)?;
        if self.reacquire == 0 {
            return Err(Error::config(f("reacquire"), 0, "must be >= 1"));
        }
        if self.recovery_limit.is_nan() || self.recovery_limit <= 0.0 {
            return Err(Error::config(
                f("recovery_limit"),
                self.recovery_limit,
                "must be > 0 (inf allowed)",
            ));
        }
        Ok(())
    }
}

/// Why a reading was not fused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Screened {
    /// Fuse it.
    Fuse,
    /// Fuse it after re-acquiring the observer (too many gated in a row).
    Reacquire,
    /// NaN or infinite.
    NonFinite,
    /// Beyond `q_range`.
    OutOfRange,
    /// Identical to the last `frozen_ticks` readings.
    Frozen,
    /// Failed the χ² test.
    Gated,
}

/// Counts of what [`Guard::screen`] decided.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct GuardCounts {
    /// Non-finite readings.
    pub non_finite: u64,
    /// Readings out of range.
    pub out_of_range: u64,
    /// Frozen readings.
    pub frozen: u64,
    /// Gated readings.
    pub gated: u64,
    /// Re-acquisitions.
    pub reacquired: u64,
}

/// The measurement guard (see the [module documentation](self)).
#[derive(Debug, Clone)]
pub struct Guard {
    q_range: f64,
    chi2: f64,
    gate_floor: f64,
    reacquire: u32,
    frozen_ticks: u32,
    last: f64,
    same: u32,
    gated_run: u32,
    unfused_run: u64,
    counts: GuardCounts,
}

impl Guard {
    /// A guard with `settings` (validated by the caller).
    pub fn new(settings: &SafetySettings) -> Self {
        Self {
            q_range: settings.q_range,
            chi2: settings.chi2,
            gate_floor: settings.gate_floor,
            reacquire: settings.reacquire,
            frozen_ticks: settings.frozen_ticks,
            last: f64::NAN,
            same: 0,
            gated_run: 0,
            unfused_run: 0,
            counts: GuardCounts::default(),
        }
    }

    /// Judge reading `y` against the observer's prior position `q_prior` with variance
    /// `var` (`P_qq + R`), and count the verdict.
    pub fn screen(&mut self, y: f64, q_prior: f64, var: f64) -> Screened {
        let verdict = if !y.is_finite() {
            self.counts.non_finite += 1;
            Screened::NonFinite
        } else if y.abs() > self.q_range {
            self.counts.out_of_range += 1;
            Screened::OutOfRange
        } else {
            if y.to_bits() == self.last.to_bits() {
                self.same = self.same.saturating_add(1);
            } else {
                self.same = 0;
            }
            self.last = y;
            let nu = y - q_prior;
            if self.frozen_ticks > 0 && self.same >= self.frozen_ticks {
                self.counts.frozen += 1;
                Screened::Frozen
            } else if nu.abs() > self.gate_floor && (nu * nu > self.chi2 * var || var.is_nan()) {
                self.gated_run += 1;
                if self.gated_run >= self.reacquire {
                    self.gated_run = 0;
                    self.counts.reacquired += 1;
                    Screened::Reacquire
                } else {
                    self.counts.gated += 1;
                    Screened::Gated
                }
            } else {
                self.gated_run = 0;
                Screened::Fuse
            }
        };
        match verdict {
            Screened::Fuse | Screened::Reacquire => self.unfused_run = 0,
            _ => self.unfused_run = self.unfused_run.saturating_add(1),
        }
        verdict
    }

    /// Consecutive readings not fused.
    pub fn unfused_run(&self) -> u64 {
        self.unfused_run
    }

    /// What the guard decided so far.
    pub fn counts(&self) -> &GuardCounts {
        &self.counts
    }
}

/// The estimator trip (see the [module documentation](self)).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EstimatorTrip {
    decay: f64,
    limit: f64,
    load: f64,
    seen: u64,
    tripped: bool,
}

impl EstimatorTrip {
    /// A trip for the tick `dt` (settings validated by the caller).
    pub fn new(settings: &SafetySettings, dt: f64) -> Self {
        Self {
            decay: (-dt / RECOVERY_TAU).exp(),
            limit: settings.recovery_limit,
            load: 0.0,
            seen: 0,
            tripped: false,
        }
    }

    /// Take this tick's total of recoveries so far (`total`, non-decreasing); returns
    /// whether the trip has fired (it stays fired).
    pub fn step(&mut self, total: u64) -> bool {
        let new = total.saturating_sub(self.seen);
        self.seen = total;
        self.load = self.load * self.decay + new as f64;
        if self.load > self.limit {
            self.tripped = true;
        }
        self.tripped
    }

    /// Whether it has fired.
    pub fn tripped(&self) -> bool {
        self.tripped
    }

    /// The leaking count of recoveries.
    pub fn load(&self) -> f64 {
        self.load
    }
}

/// What A1's master and slave each keep for their fault handling: the settings, the
/// measurement guard, the link watchdog, the estimator trip and the count of health faults.
#[derive(Debug, Clone)]
pub struct Supervisor {
    pub(crate) settings: SafetySettings,
    pub(crate) guard: Guard,
    pub(crate) watchdog: Watchdog,
    pub(crate) trip: EstimatorTrip,
    pub(crate) health_faults: u64,
    /// The posterior velocity of the last tick whose reading was fused, rad/s.
    last_fused_qd: f64,
    /// What [`Supervisor::blind`] applies without a fused reading.
    blind: crate::control::limits::Blind,
}

impl Supervisor {
    /// A supervisor with `settings` (validated by the caller) at the tick `dt`.
    pub fn new(settings: &SafetySettings, dt: f64) -> Self {
        Self {
            settings: *settings,
            guard: Guard::new(settings),
            watchdog: Watchdog::new(settings, dt),
            trip: EstimatorTrip::new(settings, dt),
            health_faults: 0,
            last_fused_qd: 0.0,
            blind: crate::control::limits::Blind::new(settings, dt),
        }
    }

    /// The safe torque when this tick's reading was not fused, `None` when it was: a safe
    /// state never drives the motor from the observer's open-loop prediction, so it damps
    /// the last fused velocity, `−b q̂̇_last`, for up to `t_max` (at most
    /// [`crate::control::limits::BLIND`]) without a fused reading, then applies nothing
    /// (`docs/faults.md`).
    pub(crate) fn blind(&self) -> Option<f64> {
        let run = self.guard.unfused_run();
        (run > 0).then(|| self.blind.torque(run, self.last_fused_qd))
    }

    /// Screen the reading `y` with the guard and fuse it into `ieaob` if it passes
    /// (re-acquiring first if the guard says so); a numerical failure of the update is
    /// recovered from (`Ieaob::recover`) and the reading dropped. Returns the posterior.
    pub(crate) fn fuse(
        &mut self,
        ieaob: &mut crate::estimation::ieaob::PhantomJoint1Ieaob,
        y: f64,
    ) -> nalgebra::SVector<f64, 6> {
        let q_prior = ieaob.x()[0];
        let var = ieaob.p()[(0, 0)] + ieaob.r()[(0, 0)];
        let verdict = self.guard.screen(y, q_prior, var);
        if verdict == Screened::Reacquire {
            ieaob.reacquire(&nalgebra::Vector1::new(y - q_prior));
        }
        let fused = matches!(verdict, Screened::Fuse | Screened::Reacquire);
        let y = nalgebra::Vector1::new(if fused { y } else { f64::NAN });
        if ieaob.update(&y).is_err() {
            ieaob.recover();
        }
        if fused {
            self.last_fused_qd = ieaob.x()[1];
        }
        *ieaob.x()
    }

    /// After the tick's propagation: check the observer's health (recovering it on a
    /// fault, counted), then take its recoveries, plus `others` from observers it does
    /// not own (the VIM's), into the estimator trip. An error once the trip has fired.
    pub(crate) fn after_propagation(
        &mut self,
        ieaob: &mut crate::estimation::ieaob::PhantomJoint1Ieaob,
        others: u64,
    ) -> Result<()> {
        if ieaob.check_health().is_some() {
            self.health_faults += 1;
        }
        // Recoveries other than the guard's re-acquisitions: failures.
        let failures = ieaob.recoveries() - self.guard.counts().reacquired + others;
        if self.trip.step(failures) {
            return Err(tripped());
        }
        Ok(())
    }

    /// The settings.
    pub fn settings(&self) -> &SafetySettings {
        &self.settings
    }

    /// The measurement guard (its counts).
    pub fn guard(&self) -> &Guard {
        &self.guard
    }

    /// The link watchdog (safe-state entries, ticks, the last entry).
    pub fn watchdog(&self) -> &Watchdog {
        &self.watchdog
    }

    /// The estimator trip: once it has fired, every `step` is an error.
    pub fn trip(&self) -> &EstimatorTrip {
        &self.trip
    }

    /// Ticks on which the observer's health check failed (each followed by its
    /// recovery).
    pub fn health_faults(&self) -> u64 {
        self.health_faults
    }
}

/// The error of a controller whose estimator trip has fired.
pub(crate) fn tripped() -> Error {
    Error::numerical(
        "the controller has stopped: its observers failed repeatedly (docs/faults.md, \
         the estimator trip); hold the device from its encoder",
    )
}

/// Why a side is in its safe state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SafeReason {
    /// No fresh packet for `t_max`.
    Silence,
    /// The peer says it hears nothing (its packets' `link_up` is `false`).
    PeerSilent,
    /// No reading fused for `t_max` (the sensor is lost).
    Sensor,
}

impl SafeReason {
    /// A code for logs: 1 silence, 2 peer silent, 3 sensor (0 is "not safe").
    pub fn code(self) -> f64 {
        match self {
            SafeReason::Silence => 1.0,
            SafeReason::PeerSilent => 2.0,
            SafeReason::Sensor => 3.0,
        }
    }

    /// The reason's name.
    pub fn as_str(self) -> &'static str {
        match self {
            SafeReason::Silence => "silence",
            SafeReason::PeerSilent => "peer_silent",
            SafeReason::Sensor => "sensor",
        }
    }
}

/// The link watchdog and the safe-state bookkeeping of one side.
#[derive(Debug, Clone)]
pub struct Watchdog {
    t_max_ticks: f64,
    ramp_ticks: u32,
    silence: u64,
    state: Option<SafeReason>,
    ramp: u32,
    entries: u64,
    safe_ticks: u64,
    entered: Option<(u64, SafeReason)>,
}

/// What the watchdog decided for this tick's torque.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Mode {
    /// The law's torque.
    Normal,
    /// The safe torque.
    Safe(SafeReason),
    /// `α·law + (1 − α)·safe`, resuming.
    Blend(f64),
}

impl Watchdog {
    /// A watchdog with the tick `dt` (validated by the caller).
    pub fn new(settings: &SafetySettings, dt: f64) -> Self {
        Self {
            // The 1e-9 absorbs the rounding of t_max/dt (0.25 s at 1 ms is 250 ticks).
            t_max_ticks: settings.t_max / dt + 1e-9,
            ramp_ticks: (settings.ramp / dt).round().min(f64::from(u32::MAX)) as u32,
            silence: 0,
            state: None,
            ramp: 0,
            entries: 0,
            safe_ticks: 0,
            entered: None,
        }
    }

    /// A fresh packet arrived this tick (`fresh`), or not. Call once per tick first.
    pub fn heard(&mut self, fresh: bool) {
        self.silence = if fresh {
            0
        } else {
            self.silence.saturating_add(1)
        };
    }

    /// Whether this side hears its peer (what its packets' `link_up` says).
    pub fn link_up(&self) -> bool {
        (self.silence as f64) <= self.t_max_ticks
    }

    /// Decide this tick's mode at tick `tick` from the peer's `link_up` and the run of
    /// readings not fused.
    pub fn decide(&mut self, tick: u64, peer_link_up: bool, unfused_run: u64) -> Mode {
        let cause = if !self.link_up() {
            Some(SafeReason::Silence)
        } else if !peer_link_up {
            Some(SafeReason::PeerSilent)
        } else if unfused_run as f64 > self.t_max_ticks {
            Some(SafeReason::Sensor)
        } else {
            None
        };
        match (self.state, cause) {
            (None, Some(r)) => {
                self.entries += 1;
                self.entered = Some((tick, r));
                self.state = Some(r);
            }
            (Some(_), Some(r)) => self.state = Some(r),
            (Some(_), None) => {
                self.state = None;
                self.ramp = self.ramp_ticks;
            }
            (None, None) => {}
        }
        if let Some(r) = self.state {
            self.safe_ticks += 1;
            return Mode::Safe(r);
        }
        if self.ramp > 0 {
            // In f64: ramp_ticks + 1 would wrap at u32::MAX.
            let a = 1.0 - f64::from(self.ramp) / (f64::from(self.ramp_ticks) + 1.0);
            self.ramp -= 1;
            return Mode::Blend(a);
        }
        Mode::Normal
    }

    /// The reason of the safe state the side is in, `None` when it is not.
    pub fn state(&self) -> Option<SafeReason> {
        self.state
    }

    /// Ticks since the last fresh packet.
    pub fn silence(&self) -> u64 {
        self.silence
    }

    /// Times the side entered its safe state.
    pub fn entries(&self) -> u64 {
        self.entries
    }

    /// Ticks spent in the safe state.
    pub fn safe_ticks(&self) -> u64 {
        self.safe_ticks
    }

    /// The tick and reason of the last entry, `None` before any.
    pub fn last_entry(&self) -> Option<(u64, SafeReason)> {
        self.entered
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn guard_screens_each_kind_of_bad_reading() {
        let mut g = Guard::new(&SafetySettings {
            frozen_ticks: 3,
            reacquire: 3,
            gate_floor: 1e-3,
            ..SafetySettings::default()
        });
        assert_eq!(g.screen(f64::NAN, 0.0, 1e-8), Screened::NonFinite);
        assert_eq!(g.screen(4.0, 0.0, 1e-8), Screened::OutOfRange);
        assert_eq!(g.screen(1e-4, 0.0, 1e-8), Screened::Fuse);
        // 9σ but under the floor passes; under 5σ passes, just above 5σ does not.
        assert_eq!(g.screen(9e-4, 0.0, 1e-8), Screened::Fuse);
        assert_eq!(g.screen(4.99e-3, 0.0, 1e-6), Screened::Fuse);
        assert_eq!(g.screen(5.01e-3, 0.0, 1e-6), Screened::Gated);
        assert_eq!(g.screen(4e-3, 0.0, 1e-8), Screened::Gated);
        assert_eq!(g.screen(8e-3, 0.0, 1e-8), Screened::Reacquire);
        assert_eq!(g.unfused_run(), 0);
        // The reading of the re-acquisition and two repeats are fused, the third repeat
        // (identical to the last three) is frozen.
        for _ in 0..2 {
            assert_eq!(g.screen(8e-3, 8e-3, 1e-8), Screened::Fuse);
        }
        assert_eq!(g.screen(8e-3, 8e-3, 1e-8), Screened::Frozen);
        assert_eq!(g.unfused_run(), 1);
        let c = *g.counts();
        assert_eq!(
            (
                c.non_finite,
                c.out_of_range,
                c.gated,
                c.reacquired,
                c.frozen
            ),
            (1, 1, 2, 1, 1)
        );
    }

    #[test]
    fn watchdog_enters_after_t_max_and_ramps_back() {
        let s = SafetySettings {
            t_max: 0.005,
            ramp: 0.003,
            ..SafetySettings::default()
        };
        let mut w = Watchdog::new(&s, 1e-3);
        let mut modes = Vec::new();
        for k in 0..12 {
            w.heard(k == 0 || k >= 9);
            modes.push(w.decide(k, true, 0));
        }
        // Silent from tick 1: 5 ticks of silence are allowed, the 6th (tick 6) is not.
        assert!(modes[..6].iter().all(|m| *m == Mode::Normal), "{modes:?}");
        assert_eq!(modes[6], Mode::Safe(SafeReason::Silence));
        assert_eq!(modes[8], Mode::Safe(SafeReason::Silence));
        assert_eq!(modes[9], Mode::Blend(0.25));
        assert_eq!(modes[11], Mode::Blend(0.75));
        assert_eq!((w.entries(), w.safe_ticks()), (1, 3));
        assert_eq!(w.last_entry(), Some((6, SafeReason::Silence)));
        assert_eq!(w.decide(12, false, 0), Mode::Safe(SafeReason::PeerSilent));
        assert_eq!(w.decide(13, true, 100), Mode::Safe(SafeReason::Sensor));
    }

    #[test]
    fn the_trip_fires_on_repeated_recoveries_only() {
        let s = SafetySettings::default();
        let mut t = EstimatorTrip::new(&s, 1e-3);
        // One recovery a second for a minute: the leak keeps the load near 1.6.
        let mut total = 0;
        for k in 0..60_000 {
            if k % 1000 == 0 {
                total += 1;
            }
            assert!(!t.step(total), "tick {k}: load {}", t.load());
        }
        // Six within a few ticks: fired, and it stays fired.
        for _ in 0..6 {
            total += 1;
            t.step(total);
        }
        assert!(t.tripped());
        for _ in 0..10_000 {
            assert!(t.step(total));
        }
    }

    #[test]
    fn settings_are_validated() {
        let bad = SafetySettings {
            reacquire: 0,
            ..SafetySettings::default()
        };
        assert!(matches!(bad.validate("safety"),
            Err(Error::Config { ref field, .. }) if field == "safety.reacquire"));
        let bad = SafetySettings {
            t_max: f64::NAN,
            ..SafetySettings::default()
        };
        assert!(bad.validate("safety").is_err());
        let off = SafetySettings {
            t_max: f64::INFINITY,
            chi2: f64::INFINITY,
            ..SafetySettings::default()
        };
        assert!(off.validate("safety").is_ok());
    }
}
