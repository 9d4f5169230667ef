//! The soft limits every controller runs behind, and the hold that keeps a device safe
//! once its controller has stopped (`docs/faults.md`).
//!
//! [`Limits`] watches one side's encoder readings independently of the controller, whose
//! own estimates are what fails when a loop goes unstable. Each tick it
//!
//! 1. judges the reading: it is *consistent* when it is finite and lies within
//!    [`TRACK_SPEED`]` · n·dt` of where the last consistent reading, `n` ticks ago, and its
//!    velocity would have taken the joint, plus `½ (4 τ_lim/M)(n·dt)²` for what the motor
//!    (and the world) could have added ([`TRACK_ACCEL`], at most [`TRACK_ACCEL_MAX`]).
//!    The first finite reading is consistent (there is nothing to compare it with). A
//!    glitch, a burst of NaN or a sensor offset is not, until the joint could have got
//!    there; the velocity is the difference of two consecutive consistent readings, held
//!    across a gap;
//! 2. on a consistent reading `(q, q̇)`, stops the controller when the joint is beyond its
//!    plausible range (`|q| > q_range`: the *joint* is out of range, the sensor agrees with
//!    its motion), or when its braking distance would take it past its working range:
//!    `reach = |q| + 2|q̇| dt + 2·q̇²/(2 a) > q_limit` with `a = τ_lim/M` (`M` the model's
//!    inertia, `τ_lim` the controller's torque limit) while it moves outwards (`q q̇ ≥ 0`; a
//!    joint moving towards the centre is not about to leave), or `|q| > q_limit` in any
//!    case. The issue's `|q| + q̇²/(2a)` with two margins: [`LOOKAHEAD_TICKS`] of travel
//!    before the brake acts, and [`BRAKE_MARGIN`] on the distance for a model that is light.
//!
//! A stop is for good: the controller's `step` returns [`Error::Safety`] from then on, and
//! the device is held with [`Limits::hold`]:
//! - on a consistent reading, the master is damped, `−b q̇` (`b` the safe-state damping of
//!   [`SafetySettings`], `> |v_v|` of the printed active plant), the slave held where it
//!   stopped, `K_p (q_hold − q) − B q̇` with `B = M/(4 dt)` (`B dt/M` an eighth of the
//!   discrete limit 2, so that it stays stable with a tick of delay on a device twice
//!   lighter than its model; independent of the controller's gains, which may be what
//!   failed); either side *brakes*, `−B q̇` within the torque limit, when it moves outwards
//!   with a braking distance past `q_limit`; `q̇` here low-passed ([`HOLD_VELOCITY_TAU`]);
//! - without a consistent reading it never drives the motor from a prediction: `−b q̇_last`
//!   (the last consistent velocity) for up to [`BLIND`] or `t_max`, whichever is shorter,
//!   then no torque at all. On the printed plant (`v_v < 0`, an active device) a joint left
//!   without torque is stopped by its Coulomb friction below `v_c/|v_v|` (0.67 rad/s);
//!   faster, nothing but a brake or the amplifier's cut-off can stop a joint whose position
//!   is unknown, and that is the hardware's part.

use crate::control::clamp_torque;
use crate::control::safety::SafetySettings;
pub use crate::error::Safety as Stop;
use crate::{validate, Error, Result};

/// The speed, rad/s, beyond its last velocity at which a joint may have moved since its
/// last consistent reading for a new reading to be consistent: 50 rad/s (50 mrad a tick at
/// 1 kHz), far beyond a haptic joint, far below a glitch of a turn. On top of it the joint
/// may have accelerated at up to [`TRACK_ACCEL`] times what its motor alone can do.
pub const TRACK_SPEED: f64 = 50.0;

/// How many times the motor's own acceleration `τ_lim/M` a consistent reading may show:
/// 4, for a device up to twice lighter than its model and pushed as hard again by the
/// world.
pub const TRACK_ACCEL: f64 = 4.0;

/// The largest acceleration, rad/s², a consistent reading may show, whatever the torque
/// limit (an infinite one included): `10⁶`, half a radian a tick squared at 1 kHz.
pub const TRACK_ACCEL_MAX: f64 = 1e6;

/// The factor on the braking distance `q̇²/(2a)`: 2, for a device up to twice heavier than
/// its model (the paper's slave model is 20 % light), the wall's or the operator's push
/// while it brakes, and the discrete brake.
pub const BRAKE_MARGIN: f64 = 2.0;

/// Ticks of travel `|q̇| dt` added to the reach: 2, the tick the reading is old by when the
/// brake first acts and the tick the brake takes to act.
pub const LOOKAHEAD_TICKS: f64 = 2.0;

/// Longest time, s, the hold damps on the last consistent velocity without a new one.
pub const BLIND: f64 = 1.0;

/// The rule of a side that has no trusted reading: damp the last trusted velocity,
/// `−b q̇_last`, for up to `t_max` of readings (at most [`BLIND`]), then apply nothing. A1's
/// safe states ([`crate::control::safety::Supervisor`]) and the hold share it.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Blind {
    damping: f64,
    ticks: f64,
}

impl Blind {
    /// The rule for `safety` at the tick `dt`.
    pub(crate) fn new(safety: &SafetySettings, dt: f64) -> Self {
        Self {
            damping: safety.damping,
            ticks: safety.t_max.min(BLIND) / dt,
        }
    }

    /// The torque after `run` ticks without a trusted reading, `v_last` the last trusted
    /// velocity.
    pub(crate) fn torque(&self, run: u64, v_last: f64) -> f64 {
        if run as f64 <= self.ticks {
            -self.damping * v_last
        } else {
            0.0
        }
    }
}

/// Time constant, s, of the low-pass on the difference velocity that the hold's torques act
/// on: 4 ms, so that one encoder count (0.42 rad/s over a tick at 4.2·10⁻⁴ rad) is a step
/// of a fifth of that, not a torque pulse at every count; the brake's loop stays stable with
/// it on a device up to twice lighter than its model. The stops themselves are judged on
/// the unfiltered velocity.
pub const HOLD_VELOCITY_TAU: f64 = 4e-3;

/// What the hold does with a side: see the module documentation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HoldKind {
    /// Damp (the master: the operator holds it).
    Damp,
    /// Hold the position of the stop (the slave).
    Position,
}

/// Soft limits and the hold of one side (see the module documentation).
#[derive(Debug, Clone)]
pub struct Limits {
    name: &'static str,
    kind: HoldKind,
    q_limit: f64,
    q_range: f64,
    damping: f64,
    stiffness: f64,
    brake: f64,
    track_accel: f64,
    decel: f64,
    torque_limit: f64,
    dt: f64,
    blind: Blind,
    last: Option<(f64, f64)>,
    /// The low-passed velocity of the hold ([`HOLD_VELOCITY_TAU`]) and its weight a tick.
    v_hold: f64,
    alpha: f64,
    since: u64,
    inconsistent: u64,
    stop: Option<Stop>,
    q_hold: Option<f64>,
    /// This tick's verdict, when [`Limits::check`] judged the reading and the hold of the
    /// same tick has not used it yet (a reading is judged once).
    judged: Option<(u64, Option<(f64, f64)>)>,
}

impl Limits {
    /// Limits for side `name` (`"master"` or `"slave"`, for messages) with the safety
    /// settings `safety`, the model's inertia `inertia` (kg·m², `> 0`), the controller's
    /// torque limit (N·m, `> 0`, may be infinite), the hold's position gain `stiffness`
    /// (N·m/rad, `≥ 0`; used by [`HoldKind::Position`]) and the tick `dt`.
    pub fn new(
        name: &'static str,
        kind: HoldKind,
        safety: &SafetySettings,
        inertia: f64,
        torque_limit: f64,
        stiffness: f64,
        dt: f64,
    ) -> Result<Self> {
        safety.validate("safety")?;
        validate::positive("inertia", inertia)?;
        validate::positive("dt", dt)?;
        validate::nonnegative("stiffness", stiffness)?;
        validate::torque_limit("torque_limit", torque_limit)?;
        Ok(Self {
            name,
            kind,
            q_limit: safety.q_limit,
            q_range: safety.q_range,
            damping: safety.damping,
            stiffness,
            brake: inertia / (4.0 * dt),
            track_accel: (TRACK_ACCEL * torque_limit / inertia).min(TRACK_ACCEL_MAX),
            decel: torque_limit / inertia,
            torque_limit,
            dt,
            blind: Blind::new(safety, dt),
            last: None,
            v_hold: 0.0,
            alpha: dt / (dt + HOLD_VELOCITY_TAU),
            since: 0,
            inconsistent: 0,
            stop: None,
            q_hold: None,
            judged: None,
        })
    }

    /// Judge reading `y` (see the module documentation): the consistent `(q, q̇)`, or
    /// `None`.
    fn observe(&mut self, y: f64) -> Option<(f64, f64)> {
        let consistent = y.is_finite()
            && match self.last {
                None => true,
                Some((q, v)) => {
                    let t = (self.since + 1) as f64 * self.dt;
                    (y - (q + v * t)).abs() <= TRACK_SPEED * t + 0.5 * self.track_accel * t * t
                }
            };
        if !consistent {
            self.since = self.since.saturating_add(1);
            self.inconsistent = self.inconsistent.saturating_add(1);
            return None;
        }
        let v = match self.last {
            Some((q, _)) if self.since == 0 => {
                let v = (y - q) / self.dt;
                self.v_hold += self.alpha * (v - self.v_hold);
                v
            }
            Some((_, v)) => v,
            None => 0.0,
        };
        self.last = Some((y, v));
        self.since = 0;
        Some((y, v))
    }

    /// Where the joint at `(q, q̇)` would stop braking at full torque, with the margins of
    /// the module documentation, moving outwards; `|q|` otherwise.
    fn reach(&self, q: f64, qd: f64) -> f64 {
        if q * qd >= 0.0 {
            q.abs()
                + LOOKAHEAD_TICKS * qd.abs() * self.dt
                + BRAKE_MARGIN * qd * qd / (2.0 * self.decel)
        } else {
            q.abs()
        }
    }

    /// Before the controller's tick: judge reading `y` and stop on a limit. An
    /// [`Error::Safety`] naming the side, the reading and the limit when it stops, and on
    /// every tick after. Allocates nothing.
    pub fn check(&mut self, y: f64) -> Result<()> {
        if self.stop.is_some() {
            return Err(self.error());
        }
        let now = self.observe(y);
        self.judged = Some((y.to_bits(), now));
        let Some((q, qd)) = now else {
            return Ok(());
        };
        let stop = if q.abs() > self.q_range {
            Some(Stop::OutOfRange {
                q,
                q_range: self.q_range,
            })
        } else {
            let reach = self.reach(q, qd);
            (reach > self.q_limit).then_some(Stop::SoftLimit {
                q,
                qd,
                reach,
                q_limit: self.q_limit,
            })
        };
        match stop {
            None => Ok(()),
            Some(s) => {
                self.stop = Some(s);
                Err(self.error())
            }
        }
    }

    /// Mark the side stopped because its controller failed (no-op if already stopped).
    pub fn stop_for_controller(&mut self) {
        self.stop.get_or_insert(Stop::Controller);
    }

    /// The error of a stopped side (no allocation).
    fn error(&self) -> Error {
        Error::Safety {
            side: self.name,
            why: self.stop.unwrap_or(Stop::Controller),
        }
    }

    /// The torque that holds the stopped side, from reading `y` (see the module
    /// documentation; the reading [`Limits::check`] judged this tick, if it did). Allocates
    /// nothing.
    pub fn hold(&mut self, y: f64) -> f64 {
        let now = match self.judged.take() {
            Some((bits, now)) if bits == y.to_bits() => now,
            _ => self.observe(y),
        };
        let v = self.v_hold;
        let Some((q, qd)) = now else {
            return clamp(self.blind.torque(self.since, v), self.torque_limit);
        };
        let q_hold = *self.q_hold.get_or_insert(q);
        let mut t = match self.kind {
            HoldKind::Damp => -self.damping * v,
            HoldKind::Position => self.stiffness * (q_hold - q) - self.brake * v,
        };
        // Outwards with a braking distance past the working range: at least the brake's
        // deceleration (the low-passed velocity agreeing in sign, so it never pushes out).
        if q * qd >= 0.0 && v * qd > 0.0 && self.reach(q, qd) > self.q_limit {
            let brake = -self.brake * v;
            t = if v > 0.0 { t.min(brake) } else { t.max(brake) };
        }
        clamp(t, self.torque_limit)
    }

    /// Why the side stopped, `None` while it runs.
    pub fn stopped(&self) -> Option<Stop> {
        self.stop
    }

    /// Readings judged inconsistent so far.
    pub fn inconsistent(&self) -> u64 {
        self.inconsistent
    }

    /// The last consistent `(q, q̇)`, `None` before any.
    pub fn last(&self) -> Option<(f64, f64)> {
        self.last
    }
}

/// `t` within `±limit`, 0 for a non-finite `t`.
fn clamp(t: f64, limit: f64) -> f64 {
    clamp_torque(if t.is_finite() { t } else { 0.0 }, limit)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits(kind: HoldKind) -> Limits {
        Limits::new(
            "slave",
            kind,
            &SafetySettings::default(),
            5e-3,
            0.5,
            0.5,
            1e-3,
        )
        .unwrap()
    }

    #[test]
    fn a_joint_braking_past_the_working_range_stops_the_side() {
        let mut l = limits(HoldKind::Position);
        // 3 rad/s outwards: at a = 100 rad/s² it needs 45 mrad to stop, 96 mrad with the
        // margins.
        let mut q = 0.9;
        let mut stopped_at = None;
        for k in 0..100 {
            q += 3.0 * 1e-3;
            if l.check(q).is_err() {
                stopped_at = Some(k);
                break;
            }
        }
        let k = stopped_at.expect("must stop");
        let Some(Stop::SoftLimit {
            q: qs, qd, reach, ..
        }) = l.stopped()
        else {
            panic!("{:?}", l.stopped());
        };
        assert!(
            (qd - 3.0).abs() < 1e-9 && reach > 1.0 && qs < 1.0 - 0.04,
            "{qs} {reach}"
        );
        assert!(k < 60);
        // Every later tick is refused, with the reason.
        let e = l.check(0.0).unwrap_err().to_string();
        assert!(
            e.contains("slave soft limit") && e.contains("q_limit = 1"),
            "{e}"
        );
        // Moving inwards at the same speed near the limit is no reason to stop.
        let mut l = limits(HoldKind::Position);
        let mut q = 0.97;
        for _ in 0..100 {
            q -= 3.0 * 1e-3;
            l.check(q).unwrap();
        }
    }

    #[test]
    fn a_glitch_is_not_the_joint_but_a_consistent_excursion_is() {
        let mut l = limits(HoldKind::Position);
        l.check(0.1).unwrap();
        // Ten ticks 10 rad off, NaN, then back: none of it is consistent.
        for _ in 0..10 {
            l.check(10.1).unwrap();
            l.check(f64::NAN).unwrap();
        }
        assert_eq!(l.inconsistent(), 20);
        l.check(0.1).unwrap();
        assert_eq!(l.last(), Some((0.1, 0.0)));
        // After a long blind spell the joint is found at 4 rad: consistent with the time
        // passed (400 ms at up to 50 rad/s), and beyond q_range = π.
        for _ in 0..400 {
            l.check(f64::NAN).unwrap();
        }
        assert!(l.check(4.0).is_err());
        assert_eq!(
            l.stopped(),
            Some(Stop::OutOfRange {
                q: 4.0,
                q_range: core::f64::consts::PI
            })
        );
    }

    #[test]
    fn the_hold_brakes_damps_and_never_pushes_blind() {
        // 100 ticks at 2 rad/s outwards: the hold's low-passed velocity has converged.
        let mut l = limits(HoldKind::Damp);
        let mut q = 0.3;
        for _ in 0..100 {
            q += 2e-3;
            l.check(q).unwrap();
        }
        l.stop_for_controller();
        assert!(l.check(q).is_err());
        // Moving outwards at 2 rad/s inside the limit: only damped.
        q += 2e-3;
        let t = l.hold(q);
        assert!((t + 0.01 * 2.0).abs() < 1e-9, "{t}");
        // Blind: the last consistent velocity damped for up to 250 ms (t_max), then 0.
        for k in 0..300 {
            let t = l.hold(f64::NAN);
            if k < 250 {
                assert!((t + 0.02).abs() < 1e-9, "{k}: {t}");
            } else {
                assert_eq!(t, 0.0, "{k}");
            }
        }
        // Moving outwards fast: the soft limit stops the side, and the hold brakes in full.
        let mut l = limits(HoldKind::Damp);
        let mut q = 0.0;
        while l.check(q).is_ok() {
            q += 1e-2;
        }
        assert!(q < 0.6, "{q}");
        assert_eq!(l.hold(q + 1e-2), -0.5);
        // The slave holds where it stopped, with the model's damping.
        let mut l = limits(HoldKind::Position);
        l.check(0.2).unwrap();
        l.stop_for_controller();
        assert_eq!(l.hold(0.2), 0.0);
        // One encoder count: a fifth of its difference velocity (the 4 ms low-pass).
        let t = l.hold(0.2 + 4.2e-4);
        let v = 0.2 * 0.42;
        assert!((t - (0.5 * -4.2e-4 - 1.25 * v)).abs() < 1e-12, "{t}");
    }
}
