//! The master controller of A1: IEAOB_m (21), the delay observer (16)–(20), the VIM
//! (11)–(15), the adaptive Smith predictor (7), the sliding-mode term (33)–(36) and the
//! law (24a) as DESIGN §3.3 reads it:
//!
//! `T_m = K_f (T̂_h − T_fb + T_sliding) − T̂_h + T̂_fm + ĝ_m`,
//! `T_fb = T̂_ve(t) + T̂_e,received − T̂_ve(t − τ̂)`.
//!
//! Per tick ([`Master::step`]):
//! 1. a packet fresher than the one held replaces it and is given to the VIM;
//! 2. IEAOB_m fuses the encoder reading: `q̂_m`, `q̂̇_m`, `T̂_h` and the parameters;
//! 3. the delay observer takes `u = q̂_m` (the sample sent this tick) and the echo held
//!    (`y = u(t − τ)`) and returns `τ̂`;
//! 4. the VIM advances its virtual slave towards `(q̂_m, q̂̇_m)`: `T̂_ve(t)`; its history
//!    gives `T̂_ve(t − τ̂)`;
//! 5. the predictor forms `T_fb`; with the predictor off (direct force reflection)
//!    `T_fb = T̂_e,received` and there is no sliding term;
//! 6. the sliding variable integrates `σ̇ = M̂ q̈̂_m / K_f − T̂_h + T̂_ve` (DESIGN §3.7), `q̈̂_m`
//!    the observer's model acceleration with the previous torque;
//! 7. (24a), clamped to the torque limit; IEAOB_m is propagated with it.
//!
//! Around it (`docs/faults.md`, [`crate::control::safety`]): an implausible packet is
//! dropped and counted; the measurement guard decides whether the reading is fused; the
//! link watchdog replaces (24a) by damping only, `−b q̂̇_m`, in the safe state (the sliding
//! term off until the blend back is over, then from `σ = 0`; the delay observer given no
//! echo), and blends back over the ramp;
//! IEAOB_m's health is checked every tick, and a numerical failure of its update or
//! propagation is recovered from rather than returned.

use nalgebra::Vector1;

use crate::control::asp::{smith_feedback, DelayLine};
use crate::control::link::{link_in_field, Controller, LinkEnd, MasterSide};
use crate::control::packet::{FeedbackPacket, ForwardPacket, AUX};
use crate::control::safety::{tripped, Mode, SafetySettings, Supervisor};
use crate::control::smc::{SlidingMode, SmcSettings};
use crate::control::vim::{Vim, VimOutputs, VimSettings};
use crate::control::{clamp_torque, observer_friction, param_sd, Gains};
use crate::estimation::delay_observer::{AnyDelayObserver, DelayObserverSettings};
use crate::estimation::ieaob::{IeaobSettings, PhantomJoint1Ieaob, Side};
use crate::model::PhantomJoint1;
use crate::{validate, Error, Result};

/// Where the Smith predictor takes the round trip it undoes (the ablation of A1,
/// `docs/controllers.md`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "snake_case")
)]
pub enum DelaySource {
    /// The delay observer's `τ̂` (16)–(20): the paper's scheme.
    #[default]
    Estimated,
    /// A constant, [`PredictorSettings::fixed_delay`]: a fixed Smith predictor.
    Fixed,
    /// The age of the echoed master sample, read from its send time (`t − t_sent`): what
    /// a system with timestamped packets measures without estimating anything. Between
    /// fresh echoes it is the held echo's age, which grows as it ages; before the first
    /// echo, and while the link is down, the last one measured (`tau0` at first).
    Timestamp,
}

/// The Smith predictor of A1's master: whether it runs and where its round trip comes
/// from. The defaults are the paper's scheme; the others are its ablation.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields)
)]
pub struct PredictorSettings {
    /// The Smith correction (7), `T_fb = T̂_ve + (T̂_e,recv − T̂_ve(t − τ))`; off, the
    /// master feeds back the received `T̂_e` as it is (the sliding term and the VIM stay).
    pub enabled: bool,
    /// Where `τ` comes from.
    pub delay: DelaySource,
    /// The round trip held with [`DelaySource::Fixed`], s (in the delay observer's
    /// `[tau_min, tau_max]`).
    pub fixed_delay: f64,
}

impl Default for PredictorSettings {
    /// On, with the estimated round trip (`fixed_delay` 0.1 s, unused).
    fn default() -> Self {
        Self {
            enabled: true,
            delay: DelaySource::Estimated,
            fixed_delay: 0.1,
        }
    }
}

impl PredictorSettings {
    /// Check the settings against the delay observer's clamp (errors name
    /// `"predictor.fixed_delay"`).
    pub fn validate(&self, delay: &DelayObserverSettings) -> Result<()> {
        let d = self.fixed_delay;
        if !(d.is_finite() && delay.tau_min <= d && d <= delay.tau_max) {
            return Err(Error::config(
                "predictor.fixed_delay",
                d,
                format!(
                    "must lie in the delay observer's [tau_min, tau_max] = [{}, {}]",
                    delay.tau_min, delay.tau_max
                ),
            ));
        }
        Ok(())
    }
}

/// Settings of a [`Master`].
#[derive(Debug, Clone, PartialEq)]
pub struct MasterSettings {
    /// `K_f`, and the `K_p`, `K_v` of the VIM's copy of the slave law.
    pub gains: Gains,
    /// IEAOB_m (its `dt` is the tick).
    pub ieaob: IeaobSettings<1, 6>,
    /// The VIM's IEAOB_v.
    pub ieaob_v: IeaobSettings<1, 6>,
    /// The round-trip delay observer (its `dt` must equal the tick).
    pub delay: DelayObserverSettings,
    /// The VIM.
    pub vim: VimSettings,
    /// The sliding-mode term, `None` for none.
    pub smc: Option<SmcSettings>,
    /// `true`: A1 with the Smith predictor; `false`: direct force reflection (no
    /// predictor, no sliding term).
    pub asp: bool,
    /// The Smith predictor: on or off, and its round trip (with `asp`).
    pub predictor: PredictorSettings,
    /// Floor of the inertia estimates, kg·m².
    pub m_min: f64,
    /// The controller never commands more than this, N·m (`> 0`, may be infinite).
    pub torque_limit: f64,
    /// The measurement guard and the link watchdog.
    pub safety: SafetySettings,
}

/// What the master computed this tick, for logging.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MasterOutputs {
    /// `q̂_m`, rad (posterior of this tick).
    pub q_hat: f64,
    /// `q̂̇_m`, rad/s.
    pub qd_hat: f64,
    /// `T̂_h`, N·m.
    pub t_h_hat: f64,
    /// `M̂_m`.
    pub m_hat: f64,
    /// `v̂_vm`.
    pub vv_hat: f64,
    /// `v̂_cm`.
    pub vc_hat: f64,
    /// IEAOB_m's model acceleration with the previous torque (Theorem 1's `F_m23`, and
    /// the sliding variable).
    pub qdd_hat: f64,
    /// Standard deviations of `M̂_m`, `v̂_vm`, `v̂_cm` from IEAOB_m's covariance.
    pub param_sd: [f64; 3],
    /// The delay estimate `τ̂`, s.
    pub tau_hat: f64,
    /// `T̂_e` as held from the slave, N·m (0 before the first packet).
    pub t_e_recv: f64,
    /// `T̂_ve(t − τ̂)`, N·m.
    pub t_ve_delayed: f64,
    /// The torque fed back, `T_fb`, N·m.
    pub t_fb: f64,
    /// `T_sliding`, N·m.
    pub t_sliding: f64,
    /// The sliding variable `σ`, N·m·s.
    pub sigma: f64,
    /// The torque commanded, N·m.
    pub torque: f64,
    /// The safe state: 0 normal, else [`crate::control::safety::SafeReason::code`].
    pub safe: f64,
    /// The VIM's outputs.
    pub vim: VimOutputs,
}

impl MasterOutputs {
    /// Every value NaN: the starting point of a controller that has only some of them
    /// (a baseline has no inertia estimate, no delay estimate, ...).
    pub fn nan() -> Self {
        Self {
            q_hat: f64::NAN,
            qd_hat: f64::NAN,
            t_h_hat: f64::NAN,
            m_hat: f64::NAN,
            vv_hat: f64::NAN,
            vc_hat: f64::NAN,
            qdd_hat: f64::NAN,
            param_sd: [f64::NAN; 3],
            tau_hat: f64::NAN,
            t_e_recv: f64::NAN,
            t_ve_delayed: f64::NAN,
            t_fb: f64::NAN,
            t_sliding: f64::NAN,
            sigma: f64::NAN,
            torque: f64::NAN,
            safe: f64::NAN,
            vim: VimOutputs::nan(),
        }
    }
}

/// The master side of A1 (or of direct force reflection, with the predictor off).
#[derive(Debug, Clone)]
pub struct Master {
    link: LinkEnd<MasterSide>,
    gains: Gains,
    asp: bool,
    predictor: PredictorSettings,
    /// The last round trip read from an echo's send time ([`DelaySource::Timestamp`]).
    stamp: f64,
    /// The delay observer's clamp `[tau_min, tau_max]`, which the delay line spans.
    tau_bounds: (f64, f64),
    torque_limit: f64,
    ieaob: PhantomJoint1Ieaob,
    delay: AnyDelayObserver,
    vim: Vim,
    smc: Option<SlidingMode>,
    line: DelayLine,
    torque: f64,
    sup: Supervisor,
}

impl Master {
    /// Build a master, validating every setting (errors name `"gains.k_f"`,
    /// `"ieaob_m.q[5]"`, `"delay_observer.tau0"`, `"vim.forgetting"`, `"smc.k_s"`, ...).
    pub fn new(settings: MasterSettings) -> Result<Self> {
        settings.gains.validate("gains")?;
        validate::torque_limit("torque_limit", settings.torque_limit)?;
        settings.safety.validate("safety")?;
        let dt = settings.ieaob.dt;
        if settings.delay.dt != dt || settings.ieaob_v.dt != dt {
            return Err(Error::config(
                "delay_observer.dt",
                settings.delay.dt,
                format!("the observers must share the tick dt = {dt}"),
            ));
        }
        let model = PhantomJoint1::new(settings.m_min).map_err(|e| e.prefixed("ieaob_m"))?;
        let ieaob = PhantomJoint1Ieaob::new(model, Side::Master, settings.ieaob)
            .map_err(|e| e.prefixed("ieaob_m"))?;
        let delay =
            AnyDelayObserver::new(&settings.delay).map_err(|e| e.prefixed("delay_observer"))?;
        settings.predictor.validate(&settings.delay)?;
        let vim = Vim::new(
            settings.vim,
            settings.gains,
            settings.ieaob_v,
            settings.m_min,
        )?;
        let smc = match settings.smc {
            Some(s) => Some(SlidingMode::new(s, "smc")?),
            None => None,
        };
        // The Smith predictor's history spans tau_max: a setting that does not fit is that
        // setting's fault.
        let line = DelayLine::new(settings.delay.tau_max, dt, 0.0).map_err(|e| match e {
            Error::Config { reason, .. } => {
                Error::config("delay_observer.tau_max", settings.delay.tau_max, reason)
            }
            e => e,
        })?;
        Ok(Self {
            gains: settings.gains,
            asp: settings.asp,
            predictor: settings.predictor,
            stamp: settings.delay.tau0,
            tau_bounds: (settings.delay.tau_min, settings.delay.tau_max),
            torque_limit: settings.torque_limit,
            link: LinkEnd::new(dt, MasterOutputs::default()),
            ieaob,
            delay,
            vim,
            smc,
            line,
            torque: 0.0,
            sup: Supervisor::new(&settings.safety, dt),
        })
    }

    /// IEAOB_m.
    pub fn observer(&self) -> &PhantomJoint1Ieaob {
        &self.ieaob
    }

    /// The delay observer.
    pub fn delay_observer(&self) -> &AnyDelayObserver {
        &self.delay
    }

    /// The VIM.
    pub fn vim(&self) -> &Vim {
        &self.vim
    }

    /// The fault handling: the guard, the watchdog, the estimator trip, the counts.
    pub fn supervisor(&self) -> &Supervisor {
        &self.sup
    }
}

impl Controller<MasterSide> for Master {
    /// One tick: `y` the encoder reading (one the measurement guard refuses is not
    /// fused), `packet` a slave packet that arrived this tick, if any (one no fresher than
    /// the one held is ignored, an implausible one dropped and counted). Returns the
    /// torque to apply and the packet to send. An error is left only for what the
    /// recoveries cannot mend (the VIM's or the delay observer's numerical failure); the
    /// caller should then apply no torque (`crate::sim` goes to its fault state).
    fn step(&mut self, y: f64, packet: Option<&FeedbackPacket>) -> Result<(f64, ForwardPacket)> {
        if self.sup.trip.tripped() {
            return Err(tripped());
        }
        let mut fresh = false;
        if let Some(p) = packet {
            let plausible = p.q.abs() <= self.sup.settings.q_range
                && p.echo
                    .is_none_or(|e| e.q.abs() <= self.sup.settings.q_range);
            if !plausible {
                self.link.reject();
            } else if self.link.receive(Some(p), false) {
                fresh = true;
                self.vim.observe(p)?;
            }
        }
        self.sup.watchdog.heard(fresh);

        let u_prev = Vector1::new(self.torque);
        let x = self.sup.fuse(&mut self.ieaob, y);
        let (q, qd, m, vv, vc, t_h) = (x[0], x[1], x[2], x[3], x[4], x[5]);
        let qdd = self.ieaob.acceleration(&u_prev)?[0];
        let peer_up = self.link.held.is_none_or(|p| p.link_up);
        let mode = self
            .sup
            .watchdog
            .decide(self.link.tick, peer_up, self.sup.guard.unfused_run());
        let safe = matches!(mode, Mode::Safe(_));

        // (19)–(20): the echo held is the master sample the round trip ago; in the safe
        // state it is stale (the link is down one way or the other) and not used.
        let held_echo = match (safe, self.link.held.and_then(|p| p.echo)) {
            (false, Some(e)) => Some(e),
            _ => None,
        };
        let estimated = self.delay.step(q, held_echo.map_or(f64::NAN, |e| e.q))?;
        let tau = match self.predictor.delay {
            DelaySource::Estimated => estimated,
            DelaySource::Fixed => self.predictor.fixed_delay,
            DelaySource::Timestamp => {
                if let Some(e) = held_echo {
                    let (lo, hi) = self.tau_bounds;
                    self.stamp = (self.link.sent() - e.sent).clamp(lo, hi);
                }
                self.stamp
            }
        };

        let t_ve = self.vim.step(q, qd)?;
        self.line.push(t_ve);
        let t_ve_delayed = self.line.at(tau);
        let t_e_recv = self.link.held.map_or(0.0, |p| p.t_e);

        let (t_fb, t_sliding) = if self.asp {
            let t_fb = if self.predictor.enabled {
                smith_feedback(t_ve, t_e_recv, t_ve_delayed)
            } else {
                t_e_recv
            };
            let t_sl = match self.smc.as_mut() {
                // (33) with (32): σ̇ = M q̈/K_f − T̂_h + T̂_ve.
                Some(s) if matches!(mode, Mode::Normal) => {
                    s.step(m * qdd / self.gains.k_f - t_h + t_ve, self.link.dt)?
                }
                // Off in the safe state and the blend back, from σ = 0 after: what σ
                // would integrate with the loop open is no tracking error.
                Some(s) => {
                    s.reset();
                    0.0
                }
                None => 0.0,
            };
            (t_fb, t_sl)
        } else {
            (t_e_recv, 0.0)
        };

        // (24a) as DESIGN §3.3 reads it.
        let raw = self.gains.k_f * (t_h - t_fb + t_sliding) - t_h
            + observer_friction(&self.ieaob, vv, vc, qd);
        if !raw.is_finite() && !safe {
            return Err(Error::numerical("master torque is not finite"));
        }
        // (Not used in the safe state, where it may be non-finite.)
        let law = clamp_torque(if raw.is_finite() { raw } else { 0.0 }, self.torque_limit);
        // The safe state: damping only, no force feedback; without a fused reading, no
        // torque from the prediction (`Supervisor::blind`).
        let damp = clamp_torque(
            self.sup.blind().unwrap_or(-self.sup.settings.damping * qd),
            self.torque_limit,
        );
        let torque = match mode {
            Mode::Normal => law,
            Mode::Safe(_) => damp,
            Mode::Blend(a) => clamp_torque(a * law + (1.0 - a) * damp, self.torque_limit),
        };
        propagate_recovering(&mut self.ieaob, torque)?;
        self.sup
            .after_propagation(&mut self.ieaob, self.vim.observer().recoveries())?;
        self.torque = torque;
        self.link.out = MasterOutputs {
            q_hat: q,
            qd_hat: qd,
            t_h_hat: t_h,
            m_hat: m,
            vv_hat: vv,
            vc_hat: vc,
            qdd_hat: qdd,
            param_sd: param_sd(self.ieaob.p()),
            tau_hat: tau,
            t_e_recv,
            t_ve_delayed,
            t_fb,
            t_sliding,
            sigma: self.smc.as_ref().map_or(0.0, |s| s.sigma()),
            torque,
            safe: self.sup.watchdog.state().map_or(0.0, |r| r.code()),
            vim: *self.vim.outputs(),
        };
        let out = self.link.send_forward(q, qd, [0.0; AUX]);
        let link_up = self.sup.watchdog.link_up();
        Ok((torque, ForwardPacket { link_up, ..out }))
    }

    link_in_field!(MasterSide);

    /// The held packet forgotten ([`Controller::new_session`]), and the VIM's last slave
    /// packet ([`Vim::new_session`]): the restarted slave's numbering and impulse start
    /// from 0.
    fn new_session(&mut self) {
        self.link.held.restart();
        self.vim.new_session();
    }
}

/// Propagate `ieaob` with `torque`; on a numerical failure recover and try once more.
pub(crate) fn propagate_recovering(ieaob: &mut PhantomJoint1Ieaob, torque: f64) -> Result<()> {
    let u = Vector1::new(torque);
    if ieaob.propagate(&u).is_err() {
        ieaob.recover();
        ieaob.propagate(&u)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::scenarios::{direct, paper_tuned};

    fn fb(seq: u64, t_e: f64, echo_seq: Option<u64>) -> FeedbackPacket {
        FeedbackPacket {
            seq,
            sent: seq as f64 * 1e-3,
            t_e,
            echo: echo_seq.map(|s| crate::control::packet::Echo {
                seq: s,
                sent: s as f64 * 1e-3,
                q: 0.0,
            }),
            ..FeedbackPacket::default()
        }
    }

    #[test]
    fn direct_reflection_feeds_back_the_received_torque() {
        let mut m = Master::new(direct(paper_tuned(0)).master).unwrap();
        m.step(0.0, Some(&fb(0, 0.03, None))).unwrap();
        let o = *m.outputs();
        assert_eq!(o.t_fb, 0.03);
        assert_eq!(o.t_sliding, 0.0);
        // At rest: T_m = K_f(T̂_h − T_fb) − T̂_h + T̂_f with T̂_h = 0, no friction.
        assert!((o.torque - (-0.8 * 0.03)).abs() < 1e-9, "{}", o.torque);
        // An older packet changes nothing.
        m.step(0.0, Some(&fb(0, 0.5, None))).unwrap();
        assert_eq!(m.outputs().t_e_recv, 0.03);
    }

    #[test]
    fn smith_predictor_compares_the_received_torque_with_the_delayed_prediction() {
        let mut m = Master::new(paper_tuned(0).master).unwrap();
        for k in 0..50 {
            m.step(0.0, Some(&fb(k, 0.02, Some(k)))).unwrap();
            let o = *m.outputs();
            // The VIM predicts no contact at rest: T_fb = T̂_e,recv − 0 + 0.
            assert!((o.t_fb - (o.vim.t_ve + o.t_e_recv - o.t_ve_delayed)).abs() < 1e-15);
            assert_eq!(o.vim.t_ve, 0.0);
        }
        assert_eq!(m.tick(), 50);
    }

    #[test]
    fn commanded_torque_respects_the_limit() {
        let mut s = paper_tuned(0).master;
        s.torque_limit = 0.01;
        let mut m = Master::new(s).unwrap();
        let (t, _) = m.step(0.0, Some(&fb(0, 5.0, None))).unwrap();
        assert_eq!(t, -0.01);
    }

    #[test]
    fn a_safe_state_never_drives_the_motor_from_the_prediction() {
        // No packet ever: silent from the start, the master is safe from tick 251 and
        // damps the fused velocity. Then the encoder fails: the posterior is the observer's
        // prediction, so the master damps the last fused velocity for t_max of readings,
        // then applies nothing.
        let mut m = Master::new(paper_tuned(0).master).unwrap();
        let mut v_last = 0.0;
        for k in 0..300 {
            let (t, _) = m.step(0.5 * k as f64 * 1e-3, None).unwrap();
            v_last = m.outputs().qd_hat;
            if k > 260 {
                assert_eq!(m.outputs().safe, 1.0);
                assert!((t + 0.01 * v_last).abs() < 1e-15, "{k}: {t}");
            }
        }
        assert!((v_last - 0.5).abs() < 0.05, "{v_last}");
        for k in 0..400 {
            let (t, _) = m.step(f64::NAN, None).unwrap();
            let want = if k < 250 { -0.01 * v_last } else { 0.0 };
            assert_eq!(t, want, "{k}");
        }
    }

    #[test]
    fn a_round_trip_beyond_a_minute_is_refused_not_allocated() {
        // A tau_max of 1e9 s once asked for 8 TB of Smith-predictor history (an abort).
        for (tau_max, dt) in [(1e9, 1e-3), (1.8e16, 1e-3), (61.0, 1e-3), (60.0, 1e-9)] {
            let mut s = paper_tuned(0).master;
            s.delay.tau_max = tau_max;
            for d in [&mut s.ieaob.dt, &mut s.ieaob_v.dt, &mut s.delay.dt] {
                *d = dt;
            }
            assert!(
                matches!(
                    Master::new(s),
                    Err(Error::Config { ref field, .. }) if field == "delay_observer.tau_max"
                ),
                "{tau_max} at {dt}"
            );
        }
    }

    #[test]
    fn mismatched_ticks_are_refused() {
        let mut s = paper_tuned(0).master;
        s.delay.dt = 2e-3;
        assert!(matches!(
            Master::new(s),
            Err(Error::Config { ref field, .. }) if field == "delay_observer.dt"
        ));
    }
}
