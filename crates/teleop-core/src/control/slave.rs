//! The slave controller: IEAOB_s (21) and the PD law (24b).
//!
//! `T_s = K_p (q̂_m,r − q̂_s) + K_v (q̂̇_m,r − q̂̇_s) + T̂_e + T̂_fs + ĝ_s`, the master's
//! estimate `(q̂_m,r, q̂̇_m,r)` as last received (held between packets), the estimated
//! environment torque, friction (23) and gravity (none for the 1-DOF joint) fed forward.
//! The PD acts on the position *and velocity* error (DESIGN §3.4), so the forward packet
//! carries the master's velocity. Per tick the observer fuses the encoder reading, the law
//! is computed from the posterior, and the observer is propagated with the torque sent.
//!
//! Around it (`docs/faults.md`, [`crate::control::safety`]): an implausible packet is
//! dropped and counted; the measurement guard decides whether the reading is fused; in
//! the safe state the slave holds the position it had on entry with its PD, friction
//! fed forward and no `T̂_e`, and blends back over the ramp on resuming; IEAOB_s's health
//! is checked every tick and its numerical failures recovered from.

use nalgebra::Vector1;

use crate::control::link::{link_in_field, Controller, LinkEnd, SlaveSide};
use crate::control::master::propagate_recovering;
use crate::control::packet::{FeedbackPacket, ForwardPacket, AUX};
use crate::control::safety::{tripped, Mode, SafetySettings, Supervisor};
use crate::control::{clamp_torque, observer_friction, param_sd, Gains};
use crate::estimation::ieaob::{IeaobSettings, PhantomJoint1Ieaob, Side};
use crate::model::PhantomJoint1;
use crate::{validate, Error, Result};

/// Settings of a [`Slave`].
#[derive(Debug, Clone, PartialEq)]
pub struct SlaveSettings {
    /// The PD gains (`k_f` unused here).
    pub gains: Gains,
    /// IEAOB_s (its `dt` is the tick).
    pub ieaob: IeaobSettings<1, 6>,
    /// Floor of the inertia estimate, kg·m².
    pub m_min: f64,
    /// The controller never commands more than this, N·m (`> 0`, may be infinite).
    pub torque_limit: f64,
    /// The measurement guard and the link watchdog.
    pub safety: SafetySettings,
}

/// What the slave computed this tick, for logging.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SlaveOutputs {
    /// `q̂_s`, rad (posterior of this tick).
    pub q_hat: f64,
    /// `q̂̇_s`, rad/s.
    pub qd_hat: f64,
    /// `T̂_e`, N·m.
    pub t_e_hat: f64,
    /// `M̂_s`.
    pub m_hat: f64,
    /// `v̂_vs`.
    pub vv_hat: f64,
    /// `v̂_cs`.
    pub vc_hat: f64,
    /// The observer's model acceleration (Theorem 1, `F_s23`).
    pub qdd_hat: f64,
    /// Standard deviations of `M̂_s`, `v̂_vs`, `v̂_cs` from the observer's covariance.
    pub param_sd: [f64; 3],
    /// The master position the law used, rad (NaN before the first packet).
    pub q_ref: f64,
    /// The master velocity the law used, rad/s (NaN before the first packet).
    pub qd_ref: f64,
    /// The torque commanded, N·m.
    pub torque: f64,
    /// The safe state: 0 normal, else [`crate::control::safety::SafeReason::code`].
    pub safe: f64,
}

impl SlaveOutputs {
    /// Every value NaN: the starting point of a controller that has only some of them
    /// (a baseline has no inertia estimate, no delay estimate, ...).
    pub fn nan() -> Self {
        Self {
            q_hat: f64::NAN,
            qd_hat: f64::NAN,
            t_e_hat: f64::NAN,
            m_hat: f64::NAN,
            vv_hat: f64::NAN,
            vc_hat: f64::NAN,
            qdd_hat: f64::NAN,
            param_sd: [f64::NAN; 3],
            q_ref: f64::NAN,
            qd_ref: f64::NAN,
            torque: f64::NAN,
            safe: f64::NAN,
        }
    }
}

/// The slave side of A1.
#[derive(Debug, Clone)]
pub struct Slave {
    link: LinkEnd<SlaveSide>,
    gains: Gains,
    torque_limit: f64,
    ieaob: PhantomJoint1Ieaob,
    sup: Supervisor,
    hold: Option<f64>,
    entries_seen: u64,
}

impl Slave {
    /// Build a slave, validating every setting (errors name `"gains.k_p"`,
    /// `"ieaob_s.q[5]"`, `"torque_limit"`, ...).
    pub fn new(settings: SlaveSettings) -> Result<Self> {
        settings.gains.validate("gains")?;
        validate::torque_limit("torque_limit", settings.torque_limit)?;
        settings.safety.validate("safety")?;
        let dt = settings.ieaob.dt;
        let model = PhantomJoint1::new(settings.m_min).map_err(|e| e.prefixed("ieaob_s"))?;
        let ieaob = PhantomJoint1Ieaob::new(model, Side::Slave, settings.ieaob)
            .map_err(|e| e.prefixed("ieaob_s"))?;
        Ok(Self {
            gains: settings.gains,
            torque_limit: settings.torque_limit,
            link: LinkEnd::new(dt, SlaveOutputs::default()),
            ieaob,
            sup: Supervisor::new(&settings.safety, dt),
            hold: None,
            entries_seen: 0,
        })
    }

    /// IEAOB_s.
    pub fn observer(&self) -> &PhantomJoint1Ieaob {
        &self.ieaob
    }

    /// The fault handling: the guard, the watchdog, the estimator trip, the counts.
    pub fn supervisor(&self) -> &Supervisor {
        &self.sup
    }
}

impl Controller<SlaveSide> for Slave {
    /// One tick: `y` the encoder reading (one the measurement guard refuses is not
    /// fused), `packet` a packet that arrived this tick, if any (an older one than held
    /// is ignored, an implausible one dropped and counted). Returns the torque to apply
    /// and the packet to send.
    fn step(&mut self, y: f64, packet: Option<&ForwardPacket>) -> Result<(f64, FeedbackPacket)> {
        if self.sup.trip.tripped() {
            return Err(tripped());
        }
        let mut fresh = false;
        if let Some(p) = packet {
            if p.q.abs() > self.sup.settings.q_range {
                self.link.reject();
            } else {
                fresh = self.link.receive(Some(p), false);
            }
        }
        self.sup.watchdog.heard(fresh);
        let x = self.sup.fuse(&mut self.ieaob, y);
        let (q, qd, m, vv, vc, t_e) = (x[0], x[1], x[2], x[3], x[4], x[5]);
        let peer_up = self.link.held.is_none_or(|p| p.link_up);
        let mode = self
            .sup
            .watchdog
            .decide(self.link.tick, peer_up, self.sup.guard.unfused_run());
        let f = observer_friction(&self.ieaob, vv, vc, qd);
        // Before the first master sample: hold the current position.
        let (q_ref, qd_ref) = self.link.held.map_or((q, 0.0), |p| (p.q, p.qd));
        // (24b).
        let raw = self.gains.k_p * (q_ref - q) + self.gains.k_v * (qd_ref - qd) + t_e + f;
        let safe = matches!(mode, Mode::Safe(_));
        if !raw.is_finite() && !safe {
            return Err(Error::numerical("slave torque is not finite"));
        }
        // (Not used in the safe state, where it may be non-finite.)
        let law = clamp_torque(if raw.is_finite() { raw } else { 0.0 }, self.torque_limit);
        // The safe state: hold the position of entry with the PD, no T̂_e fed forward; a
        // new entry (even during a blend back) takes a new position.
        if self.sup.watchdog.entries() != self.entries_seen {
            self.entries_seen = self.sup.watchdog.entries();
            self.hold = None;
        }
        let q_hold = match (mode, self.hold) {
            (Mode::Safe(_), None) => *self.hold.insert(q),
            (Mode::Safe(_), Some(h)) => h,
            (_, h) => h.unwrap_or(q),
        };
        // Without a fused reading, no torque from the prediction (`Supervisor::blind`).
        let hold = clamp_torque(
            self.sup
                .blind()
                .unwrap_or(self.gains.k_p * (q_hold - q) - self.gains.k_v * qd + f),
            self.torque_limit,
        );
        let torque = match mode {
            Mode::Normal => law,
            Mode::Safe(_) => hold,
            Mode::Blend(a) => clamp_torque(a * law + (1.0 - a) * hold, self.torque_limit),
        };
        if matches!(mode, Mode::Normal) {
            self.hold = None;
        }
        let u = Vector1::new(torque);
        // (The first RK4 stage of the propagation that follows, computed once.)
        let qdd = self.ieaob.acceleration_ahead(&u)?;
        propagate_recovering(&mut self.ieaob, torque)?;
        self.sup.after_propagation(&mut self.ieaob, 0)?;
        self.link.out = SlaveOutputs {
            q_hat: q,
            qd_hat: qd,
            t_e_hat: t_e,
            m_hat: m,
            vv_hat: vv,
            vc_hat: vc,
            qdd_hat: qdd[0],
            param_sd: param_sd(self.ieaob.p()),
            q_ref: self.link.held.map_or(f64::NAN, |p| p.q),
            qd_ref: self.link.held.map_or(f64::NAN, |p| p.qd),
            torque,
            safe: self.sup.watchdog.state().map_or(0.0, |r| r.code()),
        };
        let out = self.link.send_feedback((q, qd, t_e), torque, [0.0; AUX]);
        let link_up = self.sup.watchdog.link_up();
        Ok((torque, FeedbackPacket { link_up, ..out }))
    }

    link_in_field!(SlaveSide);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn slave(limit: f64) -> Slave {
        Slave::new(SlaveSettings {
            gains: Gains::PAPER,
            ieaob: IeaobSettings::phantom(Side::Slave, 1e-3),
            m_min: 1e-5,
            torque_limit: limit,
            safety: SafetySettings::default(),
        })
        .unwrap()
    }

    fn fwd(seq: u64, q: f64, qd: f64) -> ForwardPacket {
        ForwardPacket {
            seq,
            sent: seq as f64 * 1e-3,
            q,
            qd,
            aux: [0.0; AUX],
            link_up: true,
        }
    }

    #[test]
    fn echoes_the_freshest_master_sample_and_ignores_older_ones() {
        let mut s = slave(0.5);
        let (_, p) = s.step(0.0, None).unwrap();
        assert!(p.echo.is_none());
        s.step(0.0, Some(&fwd(5, 0.01, 0.0))).unwrap();
        let (_, p) = s.step(0.0, Some(&fwd(3, 0.02, 0.0))).unwrap();
        let e = p.echo.unwrap();
        assert_eq!((e.seq, e.q), (5, 0.01));
        assert_eq!(p.seq, 2);
    }

    #[test]
    fn torque_is_the_pd_law_within_the_limit_and_its_impulse_is_sent() {
        let mut s = slave(0.5);
        // At rest with zero estimates the law is K_p e + K_v ė (T̂_e = 0, no friction at
        // q̇ = 0).
        let (t0, p0) = s.step(0.0, Some(&fwd(0, 0.01, 0.02))).unwrap();
        assert!((t0 - (0.5 * 0.01 + 5.0 * 0.02)).abs() < 1e-6, "{t0}");
        assert_eq!(p0.impulse, 0.0);
        let (t1, _) = s.step(0.0, Some(&fwd(1, 1.0, 10.0))).unwrap();
        assert_eq!(t1, 0.5);
        let (t2, p2) = s.step(0.0, Some(&fwd(2, -1.0, -10.0))).unwrap();
        assert_eq!(t2, -0.5);
        assert!((p2.impulse - (t0 + t1) * 1e-3).abs() < 1e-15);
    }

    #[test]
    fn bad_packets_are_dropped_as_if_lost() {
        let mut s = slave(0.5);
        let x = *s.observer().x();
        s.step(0.0, Some(&fwd(0, f64::NAN, 0.0))).unwrap();
        s.step(0.0, Some(&fwd(1, 10.0, 0.0))).unwrap();
        // Dropped as if lost: the ticks run at rest on no reference.
        assert_eq!(s.rejected(), 2);
        assert!(s.held().is_none());
        assert_eq!(*s.observer().x(), x);
        assert_eq!(s.tick(), 2);
    }
}
