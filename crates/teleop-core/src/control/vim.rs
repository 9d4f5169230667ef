//! The virtual internal model (VIM), eqs. (11)–(15), read as DESIGN §3.5 reads it.
//!
//! The Smith predictor needs the environment torque the slave *will* feel: the VIM is a
//! virtual slave at the master, driven by the current master estimate through a copy of
//! the slave law (24b), in contact with a virtual environment:
//!
//! * **IEAOB_v** (13) identifies the slave's inertia and friction from the slave data that
//!   reach the master (`q̂_s` and `T_s` in each [`FeedbackPacket`]). Packets arrive
//!   irregularly and the receiver only keeps the freshest, so the observer runs on the
//!   slave's time base: when a packet of slave tick `s₂` arrives after one of tick `s₁`, it
//!   is propagated `s₂ − s₁` ticks with the last torque received held, then fused.
//! * **The virtual environment** is identified online from the received `(q̂_s, q̂̇_s, T̂_e)`
//!   while the slave is in contact (`T̂_e` above a threshold): `T = k q + c + b q̇`, i.e. a
//!   spring–damper of stiffness `k`, damping `b` and contact position `x_c = −c/k`, by
//!   recursive least squares with forgetting ([`EnvironmentRls`]). Its prediction is
//!   unilateral: zero outside the wall, never pulling.
//! * **The virtual slave** (11) is the robot with the parameters IEAOB_v identifies, driven
//!   by `T_v = K_p(q̂_m − q_v) + K_v(q̂̇_m − q̇_v) + T̂_ve + T̂_fv` (a copy of (24b) with the
//!   current master estimate, no delay), integrated in substeps. `T̂_ve` is the torque of
//!   its virtual contact; by (15) it leads the slave's `T̂_e` by the forward delay.

use nalgebra::{Matrix3, Vector1, Vector3};

use crate::control::packet::FeedbackPacket;
use crate::control::{param_sd, Gains};
use crate::estimation::ieaob::{IeaobSettings, PhantomJoint1Ieaob, Side};
use crate::model::PhantomJoint1;
use crate::{validate, Error, Result};

/// Settings of the VIM's environment identification and virtual slave.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields)
)]
pub struct VimSettings {
    /// Received `T̂_e` (N·m) above which the slave is taken to be in contact and the sample
    /// is fitted (`≥ 0`).
    pub contact_threshold: f64,
    /// RLS forgetting factor per fitted sample, in `(0, 1]`.
    pub forgetting: f64,
    /// Initial RLS covariance (times the identity), `> 0`; also its cap: the fit forgets
    /// only while no diagonal entry of its covariance would exceed it (no wind-up in long
    /// static contacts).
    pub p0: f64,
    /// Largest stiffness the fit may report, N·m/rad (`> 0`).
    pub k_max: f64,
    /// Largest damping the fit may report, N·m·s/rad (`≥ 0`).
    pub b_max: f64,
    /// Most slave ticks IEAOB_v is propagated for one packet (a longer silence is cut).
    pub max_catchup: u32,
    /// Integration substeps of the virtual slave per tick (`≥ 1`).
    pub substeps: u32,
    /// The identified environment acts on the virtual slave and gives `T̂_ve`; off (an
    /// ablation), the virtual slave moves freely and `T̂_ve = 0` (the fit still runs and
    /// is logged).
    pub environment: bool,
}

impl Default for VimSettings {
    /// `contact_threshold 5e-3`, `forgetting 0.999`, `p0 1e4`, `k_max 1e3`, `b_max 10`,
    /// `max_catchup 250`, `substeps 4`, the environment on.
    fn default() -> Self {
        Self {
            contact_threshold: 5e-3,
            forgetting: 0.999,
            p0: 1e4,
            k_max: 1e3,
            b_max: 10.0,
            max_catchup: 250,
            substeps: 4,
            environment: true,
        }
    }
}

impl VimSettings {
    /// Check the settings; errors name `"{prefix}.forgetting"` and so on.
    pub fn validate(&self, prefix: &str) -> Result<()> {
        validate::nonnegative(
            &format!("{prefix}.contact_threshold"),
            self.contact_threshold,
        )?;
        validate::positive(&format!("{prefix}.forgetting"), self.forgetting)?;
        if self.forgetting > 1.0 {
            return Err(Error::config(
                format!("{prefix}.forgetting"),
                self.forgetting,
                "must be in (0, 1]",
            ));
        }
        validate::positive(&format!("{prefix}.p0"), self.p0)?;
        validate::positive(&format!("{prefix}.k_max"), self.k_max)?;
        validate::nonnegative(&format!("{prefix}.b_max"), self.b_max)?;
        if self.max_catchup == 0 {
            return Err(Error::config(
                format!("{prefix}.max_catchup"),
                self.max_catchup,
                "must be >= 1",
            ));
        }
        if self.substeps == 0 || self.substeps > 1000 {
            return Err(Error::config(
                format!("{prefix}.substeps"),
                self.substeps,
                "must be in 1..=1000",
            ));
        }
        Ok(())
    }
}

/// Most ticks IEAOB_v is propagated in one call while catching up with a packet gap.
pub const CATCHUP_SPAN: u64 = 10;

/// Smallest stiffness (N·m/rad) at which the fitted environment is taken as identified.
const K_IDENTIFIED: f64 = 1e-3;

/// Recursive least squares of a unilateral spring–damper `T = k q + c + b q̇`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnvironmentRls {
    theta: Vector3<f64>,
    p: Matrix3<f64>,
    lambda: f64,
    p_cap: f64,
    k_max: f64,
    b_max: f64,
    fitted: u64,
}

impl EnvironmentRls {
    /// A fit with no information (`θ = 0`, `P = p0·I`).
    pub fn new(settings: &VimSettings) -> Self {
        Self {
            theta: Vector3::zeros(),
            p: Matrix3::identity() * settings.p0,
            lambda: settings.forgetting,
            p_cap: settings.p0,
            k_max: settings.k_max,
            b_max: settings.b_max,
            fitted: 0,
        }
    }

    /// Fit one contact sample `(q, q̇, T)`. Non-finite samples are ignored.
    pub fn update(&mut self, q: f64, qd: f64, t: f64) {
        if !(q.is_finite() && qd.is_finite() && t.is_finite()) {
            return;
        }
        let phi = Vector3::new(q, 1.0, qd);
        let pphi = self.p * phi;
        let denom = self.lambda + phi.dot(&pphi);
        if !(denom.is_finite() && denom > 0.0) {
            return;
        }
        let gain = pphi / denom;
        let err = t - phi.dot(&self.theta);
        let theta = self.theta + gain * err;
        let mut p = self.p - gain * pphi.transpose();
        // Forgetting without excitation winds P up in the directions a static contact
        // does not excite: forget only while no diagonal entry would pass the cap.
        if p.diagonal().max() / self.lambda <= self.p_cap {
            p /= self.lambda;
        }
        p = (p + p.transpose()) * 0.5;
        if theta.iter().chain(p.iter()).all(|v| v.is_finite()) {
            // The fit itself stays unconstrained: clamping its state would leave an error
            // that a small P then corrects only as fast as it forgets. The physical bounds
            // apply to what is read out.
            self.theta = theta;
            self.p = p;
            self.fitted += 1;
        }
    }

    /// The predicted environment torque at `(q, q̇)`: zero until identified, zero outside
    /// the contact position, never negative.
    pub fn torque(&self, q: f64, qd: f64) -> f64 {
        match self.contact_position() {
            Some(xc) if q > xc => (self.stiffness() * (q - xc) + self.damping() * qd).max(0.0),
            _ => 0.0,
        }
    }

    /// Identified stiffness `k̂`, N·m/rad, within `[0, k_max]` (0 before any contact).
    pub fn stiffness(&self) -> f64 {
        self.theta[0].clamp(0.0, self.k_max)
    }

    /// Identified damping `b̂`, N·m·s/rad, within `[0, b_max]`.
    pub fn damping(&self) -> f64 {
        self.theta[2].clamp(0.0, self.b_max)
    }

    /// Identified contact position `x̂_c = −c/k̂`, rad; `None` until identified (while
    /// `k̂` is below 10⁻³ N·m/rad).
    pub fn contact_position(&self) -> Option<f64> {
        let k = self.theta[0];
        (k >= K_IDENTIFIED && k <= self.k_max).then(|| -self.theta[1] / k)
    }

    /// Number of samples fitted.
    pub fn fitted(&self) -> u64 {
        self.fitted
    }
}

/// What the VIM produced this tick, for logging.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct VimOutputs {
    /// Virtual slave position, rad.
    pub q_v: f64,
    /// Virtual slave velocity, rad/s.
    pub qd_v: f64,
    /// Predicted environment torque `T̂_ve`, N·m.
    pub t_ve: f64,
    /// IEAOB_v's inertia estimate `M̂_v`.
    pub m_hat: f64,
    /// IEAOB_v's viscous coefficient `v̂_vv`.
    pub vv_hat: f64,
    /// IEAOB_v's Coulomb coefficient `v̂_cv`.
    pub vc_hat: f64,
    /// IEAOB_v's velocity estimate.
    pub qd_hat: f64,
    /// IEAOB_v's model acceleration at its estimate (Theorem 1, `F_v23`).
    pub qdd_hat: f64,
    /// Standard deviations of `M̂_v`, `v̂_vv`, `v̂_cv` from IEAOB_v's covariance.
    pub param_sd: [f64; 3],
    /// Identified wall stiffness.
    pub ke_hat: f64,
    /// Identified contact position (NaN until identified).
    pub xc_hat: f64,
    /// Identified wall damping.
    pub be_hat: f64,
}

impl VimOutputs {
    /// Every value NaN: the starting point of a controller that has only some of them
    /// (a baseline has no inertia estimate, no delay estimate, ...).
    pub fn nan() -> Self {
        Self {
            q_v: f64::NAN,
            qd_v: f64::NAN,
            t_ve: f64::NAN,
            m_hat: f64::NAN,
            vv_hat: f64::NAN,
            vc_hat: f64::NAN,
            qd_hat: f64::NAN,
            qdd_hat: f64::NAN,
            param_sd: [f64::NAN; 3],
            ke_hat: f64::NAN,
            xc_hat: f64::NAN,
            be_hat: f64::NAN,
        }
    }
}

/// The VIM: IEAOB_v, the virtual environment and the virtual slave.
#[derive(Debug, Clone)]
pub struct Vim {
    settings: VimSettings,
    gains: Gains,
    dt: f64,
    ieaob: PhantomJoint1Ieaob,
    env: EnvironmentRls,
    last: Option<(u64, f64)>,
    last_torque: f64,
    q_v: f64,
    qd_v: f64,
    t_ve: f64,
    truncated: u64,
    health_faults: u64,
    out: VimOutputs,
}

impl Vim {
    /// A VIM at rest at the origin. `observer` are IEAOB_v's settings (side slave);
    /// `gains` the copy of the slave law's.
    pub fn new(
        settings: VimSettings,
        gains: Gains,
        observer: IeaobSettings<1, 6>,
        m_min: f64,
    ) -> Result<Self> {
        settings.validate("vim")?;
        gains.validate("gains")?;
        let dt = observer.dt;
        let ieaob = PhantomJoint1Ieaob::new(PhantomJoint1::new(m_min)?, Side::Slave, observer)
            .map_err(|e| e.prefixed("ieaob_v"))?;
        let mut vim = Self {
            settings,
            gains,
            dt,
            ieaob,
            env: EnvironmentRls::new(&settings),
            last: None,
            last_torque: 0.0,
            q_v: 0.0,
            qd_v: 0.0,
            t_ve: 0.0,
            truncated: 0,
            health_faults: 0,
            out: VimOutputs::default(),
        };
        vim.refresh_observer_outputs()?;
        vim.refresh_outputs();
        Ok(vim)
    }

    /// Forget the last slave packet seen (its sequence number and impulse): the slave
    /// restarted in a new session, numbering from 0 with its impulse at zero, and its
    /// next packet is taken as the first. The model's state and fit are kept.
    pub fn new_session(&mut self) {
        self.last = None;
    }

    /// Take in a newly received slave packet: catch IEAOB_v up to its tick and fuse its
    /// position; fit the environment if the slave is in contact. Older or repeated packets
    /// are ignored.
    pub fn observe(&mut self, packet: &FeedbackPacket) -> Result<()> {
        let gap = match self.last {
            Some((s, _)) if packet.seq <= s => return Ok(()),
            Some((s, _)) => packet.seq - s,
            None => packet.seq,
        };
        // The mean slave torque since the last packet seen, from the impulses: the exact
        // momentum change over the gap. Before the first packet the slave started at rest
        // with its impulse at zero.
        let impulse_then = self.last.map_or(0.0, |(_, j)| j);
        let mean = if gap > 0 {
            (packet.impulse - impulse_then) / (gap as f64 * self.dt)
        } else {
            packet.torque
        };
        let n = if gap > u64::from(self.settings.max_catchup) {
            self.truncated += 1;
            u64::from(self.settings.max_catchup)
        } else {
            gap
        };
        let u = Vector1::new(if mean.is_finite() {
            mean
        } else {
            packet.torque
        });
        // Across the gap in spans of at most CATCHUP_SPAN ticks: the same ODE as tick by
        // tick, in fewer RK4 steps (docs/performance.md).
        let mut left = n;
        while left > 0 {
            let span = left.min(CATCHUP_SPAN);
            if self.ieaob.propagate_ticks(&u, span as u32).is_err() {
                // A numerical failure across the gap: recover (docs/faults.md), and
                // start again from here.
                self.ieaob.recover();
                break;
            }
            left -= span;
        }
        // The slave reports contact: its wall is no random walk, hold the parameters.
        let contact = packet.t_e.abs() > self.settings.contact_threshold;
        if self
            .ieaob
            .update_holding(&Vector1::new(packet.q), contact)
            .is_err()
        {
            self.ieaob.recover();
        }
        if self.ieaob.check_health().is_some() {
            self.health_faults += 1;
        }
        self.last = Some((packet.seq, packet.impulse));
        self.last_torque = packet.torque;
        if contact && packet.t_e > 0.0 {
            self.env.update(packet.q, packet.qd, packet.t_e);
        }
        self.refresh_observer_outputs()
    }

    /// Advance the virtual slave one tick towards the master estimate `(q_m, q̇_m)` and
    /// return `T̂_ve` at its new state.
    pub fn step(&mut self, q_m: f64, qd_m: f64) -> Result<f64> {
        if !(q_m.is_finite() && qd_m.is_finite()) {
            return Err(Error::input("q_m", "master estimate must be finite"));
        }
        let m = self.ieaob.x()[2];
        let h = self.dt / f64::from(self.settings.substeps);
        let (mut q, mut qd) = (self.q_v, self.qd_v);
        // (24b) copied, with the previous tick's T̂_ve fed forward as the real slave feeds
        // its (lagging) T̂_e.
        let t_ve_prev = self.t_ve;
        let (k_p, k_v) = (self.gains.k_p, self.gains.k_v);
        let env = self.settings.environment;
        let torque = |e: &EnvironmentRls, q: f64, qd: f64| if env { e.torque(q, qd) } else { 0.0 };
        for _ in 0..self.settings.substeps {
            let t_e = torque(&self.env, q, qd);
            // (11) with the identified parameters and T_v = K_p(q_m − q) + K_v(q̇_m − q̇)
            // + T̂_ve + T̂_fv: the friction fed forward is the model's own, so the two
            // cancel and only M̂_v remains. The velocity term is taken implicitly: with
            // K_v h / M̂ near 1 (DESIGN §3.4) an explicit step would be on the edge of
            // stability for a low M̂.
            let rest = k_p * (q_m - q) + k_v * qd_m + t_ve_prev - t_e;
            qd = (m * qd + h * rest) / (m + h * k_v);
            q += h * qd;
        }
        if !(q.is_finite() && qd.is_finite()) {
            return Err(Error::numerical("virtual slave state is not finite"));
        }
        self.q_v = q;
        self.qd_v = qd;
        self.t_ve = torque(&self.env, q, qd);
        self.refresh_outputs();
        Ok(self.t_ve)
    }

    /// IEAOB_v's part of the outputs: it changes only when a packet is taken in.
    fn refresh_observer_outputs(&mut self) -> Result<()> {
        let x = *self.ieaob.x();
        let qdd = self.ieaob.acceleration(&Vector1::new(self.last_torque))?;
        self.out.m_hat = x[2];
        self.out.vv_hat = x[3];
        self.out.vc_hat = x[4];
        self.out.qd_hat = x[1];
        self.out.qdd_hat = qdd[0];
        self.out.param_sd = param_sd(self.ieaob.p());
        Ok(())
    }

    /// The virtual slave's and the environment's part, every tick.
    fn refresh_outputs(&mut self) {
        self.out.q_v = self.q_v;
        self.out.qd_v = self.qd_v;
        self.out.t_ve = self.t_ve;
        self.out.ke_hat = self.env.stiffness();
        self.out.xc_hat = self.env.contact_position().unwrap_or(f64::NAN);
        self.out.be_hat = self.env.damping();
    }

    /// This tick's outputs.
    pub fn outputs(&self) -> &VimOutputs {
        &self.out
    }

    /// IEAOB_v.
    pub fn observer(&self) -> &PhantomJoint1Ieaob {
        &self.ieaob
    }

    /// The environment fit.
    pub fn environment(&self) -> &EnvironmentRls {
        &self.env
    }

    /// How many packets arrived after a silence longer than `max_catchup` ticks.
    pub fn truncated(&self) -> u64 {
        self.truncated
    }

    /// Packets after which IEAOB_v's health check failed (each followed by its recovery).
    pub fn health_faults(&self) -> u64 {
        self.health_faults
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rls_identifies_a_spring_damper() {
        let s = VimSettings::default();
        let mut rls = EnvironmentRls::new(&s);
        let (k, b, xc) = (2.0, 0.01, 0.25);
        for i in 0..3000 {
            let t = i as f64 * 1e-3;
            let q = 0.3 + 0.04 * (2.0 * t).sin();
            let qd = 0.08 * (2.0 * t).cos();
            rls.update(q, qd, k * (q - xc) + b * qd);
        }
        assert!(
            (rls.stiffness() - k).abs() < 1e-3 * k,
            "{}",
            rls.stiffness()
        );
        assert!((rls.contact_position().unwrap() - xc).abs() < 1e-4);
        assert!((rls.damping() - b).abs() < 1e-3);
        assert_eq!(rls.torque(0.2, 0.5), 0.0);
        assert!(rls.torque(0.26, -5.0) >= 0.0);
    }

    #[test]
    fn unidentified_environment_predicts_nothing() {
        let rls = EnvironmentRls::new(&VimSettings::default());
        assert_eq!(rls.torque(1.0, 1.0), 0.0);
        assert!(rls.contact_position().is_none());
    }

    #[test]
    fn virtual_slave_tracks_the_master() {
        let obs = IeaobSettings::phantom(Side::Slave, 1e-3);
        let mut vim = Vim::new(VimSettings::default(), Gains::PAPER, obs, 1e-5).unwrap();
        // The paper's PD (K_p 0.5, K_v 5) tracks the velocity within ~1 ms and corrects a
        // position error with a time constant K_v/K_p = 10 s: follow a consistent motion.
        let mut worst = 0.0_f64;
        for i in 0..3000 {
            let t = (i + 1) as f64 * 1e-3;
            vim.step(0.1 * t.sin(), 0.1 * t.cos()).unwrap();
            worst = worst.max((vim.outputs().q_v - 0.1 * t.sin()).abs());
        }
        assert!(worst < 1e-3, "{worst}");
        assert_eq!(vim.outputs().t_ve, 0.0);
    }

    #[test]
    fn old_packets_are_ignored() {
        let obs = IeaobSettings::phantom(Side::Slave, 1e-3);
        let mut vim = Vim::new(VimSettings::default(), Gains::PAPER, obs, 1e-5).unwrap();
        let p = FeedbackPacket {
            seq: 10,
            sent: 0.01,
            ..FeedbackPacket::default()
        };
        vim.observe(&p).unwrap();
        let x = *vim.observer().x();
        vim.observe(&FeedbackPacket { seq: 5, ..p }).unwrap();
        assert_eq!(*vim.observer().x(), x);
        vim.observe(&FeedbackPacket { seq: 10_000, ..p }).unwrap();
        assert_eq!(vim.truncated(), 1);
    }
}
