//! The time-domain passivity approach (Hannaford and Ryu 2002; Ryu, Artigas, Preusche
//! 2010) on a position–force architecture.
//!
//! **The architecture** (direct force reflection): the master sends `(q̂_m, q̂̇_m)`; the
//! slave's PD tracks them, `T_s = K_p (q_ref − q̂_s) + K_v (q̇_ref − q̂̇_s)`, with the
//! printed `K_p`, `K_v`; the slave returns its environment-torque estimate `F_s = T̂_e`
//! (the [`JointObserver`]'s `−d̂`); the master renders `T_m = −K_f F` *\[inferred\]*.
//!
//! **The network and its two ports** (the time-delay power network of Ryu, Artigas and
//! Preusche): the channel with everything between the two ports is what must stay
//! passive. Its ports are
//!
//! * at the master, effort `F` (the force received, before `K_f`), flow `q̂̇_m`:
//!   `fv > 0` is energy the operator pushes into the network;
//! * at the slave, effort `F_s` (the force sent the tick before, which is the one the
//!   master renders against this velocity when there is no delay) and flow `q̇_ref`:
//!   `fv > 0` is energy the network delivers into the environment.
//!
//! Each port's passivity observer (PO, [`PortEnergy`]) accumulates
//! `E_in += ΔT·max(p, 0)`, `E_out += ΔT·max(−p, 0)` with `p` the power *into the
//! network* there. Each side sends its `E_in` in `aux[0]`; the other compares it with its
//! own output. When `W = E_in,remote − E_out,local` would go negative this tick, the
//! passivity controller (PC) dissipates exactly the deficit: at the master an
//! impedance-type PC, a variable damper on the force rendered, `F' = F + α q̂̇_m`,
//! `α = −W/(q̂̇_m² ΔT)` ([`impedance_pc`]); at the slave an admittance-type PC, a variable
//! compliance on the velocity commanded, `q̇' = q̇ + β F_s`, `β = W/(F_s² ΔT)`
//! ([`admittance_pc`]). Either way the port then puts out exactly `E_in,remote − E_out`,
//! and the PO is 0, never negative (to rounding). `E_PC` is the energy dissipated.
//!
//! **Drift.** The slave's reference is `q_ref = q̂_m,r + δ`, `q̇_ref = q̇'`, with
//! `δ += (q̇' − q̂̇_m,r) ΔT` the offset the PC's velocity changes have left (no channel
//! delay, no PC action, `δ = 0`: the slave tracks the master's sample exactly). An
//! optional pull `q̇ = q̂̇_m,r − λ δ` *\[inferred\]* passes through the slave's PO, so it is
//! paid for out of the energy budget (in free motion `F_s ≈ 0` and it is free).
//!
//! **The K_f scaling** is outside the network: with `K_f ≠ 1` the scaling element
//! between the master's port and the operator is itself not lossless, and no PO here sees
//! it (a PO on the rendered force would make the slave's PC remove the 20 % the printed
//! `K_f = 0.8` withholds, even with no delay).
//!
//! Aux slots: forward `[E_in,m, E_out,m, E_PC,m, α]`, feedback
//! `[E_in,s, E_out,s, E_PC,s, β]` (cumulative, J; `α` N·m·s/rad, `β` rad/(N·m·s)).

use crate::control::baselines::Common;
use crate::control::filters::{drift_gain_for_tick, JointObserver, ObserverSettings};
use crate::control::link::{Controller, LinkEnd};
use crate::control::master::MasterOutputs;
use crate::control::packet::{Echo, FeedbackPacket, ForwardPacket};
use crate::control::slave::SlaveOutputs;
use crate::control::{clamp_torque, Gains};
use crate::{validate, Error, Result};

/// Settings of the TDPA baseline.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields)
)]
pub struct TdpaSettings {
    /// Run the passivity controllers (`false`: the observers only, i.e. plain
    /// position–force reflection with its energies logged).
    pub passivity_control: bool,
    /// `λ`, 1/s (`≥ 0`, `λ dt ≤ 1`): the slave's reference is pulled back towards the
    /// master's position at this rate, out of the energy budget. *\[inferred\]* 1/s.
    pub drift_gain: f64,
    /// The joint observer of both sides.
    pub observer: ObserverSettings,
}

impl TdpaSettings {
    /// The defaults: both PCs on, `λ = 1/s`, the observer at 80 rad/s.
    pub fn paper() -> Self {
        Self {
            passivity_control: true,
            drift_gain: 1.0,
            observer: ObserverSettings::paper(),
        }
    }

    /// Check the values; errors name `"{prefix}.drift_gain"`, `"{prefix}.observer.…"`.
    pub fn validate(&self, prefix: &str) -> Result<()> {
        validate::nonnegative(&format!("{prefix}.drift_gain"), self.drift_gain)?;
        self.observer.validate(&format!("{prefix}.observer"))
    }

    /// [`validate`](Self::validate), and `drift_gain·dt ≤ 1` at the tick `dt`.
    pub fn validate_for(&self, prefix: &str, dt: f64) -> Result<()> {
        self.validate(prefix)?;
        drift_gain_for_tick(&format!("{prefix}.drift_gain"), self.drift_gain, dt)
    }
}

/// One port's passivity observer, J.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PortEnergy {
    /// Energy that entered the network at this port, `Σ ΔT·max(p, 0)`.
    pub e_in: f64,
    /// Energy that left it here (after the PC), `Σ ΔT·max(−p, 0)`.
    pub e_out: f64,
    /// Energy the PC dissipated.
    pub e_pc: f64,
    /// The other port's `E_in` as last received (0 before the first packet).
    pub e_remote_in: f64,
}

impl PortEnergy {
    /// The PO, `E_in,remote − E_out`: never negative after the PC acts.
    pub fn w(&self) -> f64 {
        self.e_remote_in - self.e_out
    }
}

/// The master's PO and impedance-type PC for one tick: `f` the force received, `v` the
/// port velocity; the power into the network is `p = f v`. When `p < 0` and
/// `W = E_in,remote − (E_out + ΔT |p|)` is negative, the damper `α = −W/(v² ΔT)` gives
/// `F' = f + α v`, whose output is exactly `E_in,remote − E_out`. Returns `(F', α)`.
pub fn impedance_pc(port: &mut PortEnergy, f: f64, v: f64, dt: f64, control: bool) -> (f64, f64) {
    let p = f * v;
    if p >= 0.0 {
        port.e_in += p * dt;
        return (f, 0.0);
    }
    let e_out = port.e_out + -p * dt;
    let w = port.e_remote_in - e_out;
    if control && w < 0.0 {
        let alpha = -w / (v * v * dt);
        let f_pc = f + alpha * v;
        port.e_pc += -w;
        port.e_out += -(f_pc * v) * dt;
        return (f_pc, alpha);
    }
    port.e_out = e_out;
    (f, 0.0)
}

/// The slave's PO and admittance-type PC for one tick: `f` the port force, `v` the
/// velocity to command; the power out of the network is `p = f v`. When `p > 0` and
/// `W = E_in,remote − (E_out + ΔT p)` is negative, the compliance `β = W/(f² ΔT)` gives
/// `q̇' = v + β f`, whose output is exactly `E_in,remote − E_out`. Returns `(q̇', β)`.
pub fn admittance_pc(port: &mut PortEnergy, f: f64, v: f64, dt: f64, control: bool) -> (f64, f64) {
    let p = f * v;
    if p <= 0.0 {
        port.e_in += -p * dt;
        return (v, 0.0);
    }
    let e_out = port.e_out + p * dt;
    let w = port.e_remote_in - e_out;
    if control && w < 0.0 {
        let beta = w / (f * f * dt);
        let v_pc = v + beta * f;
        port.e_pc += -w;
        port.e_out += (f * v_pc) * dt;
        return (v_pc, beta);
    }
    port.e_out = e_out;
    (v, 0.0)
}

/// The master side.
#[derive(Debug, Clone)]
pub struct TdpaMaster {
    link: LinkEnd<FeedbackPacket, MasterOutputs>,
    control: bool,
    k_f: f64,
    torque_limit: f64,
    observer: JointObserver,
    port: PortEnergy,
}

impl TdpaMaster {
    /// Build the master side (`K_f` from `common.gains`); errors name `"common.…"` or
    /// `"tdpa.…"`.
    pub fn new(settings: &TdpaSettings, common: &Common) -> Result<Self> {
        common.validate("common")?;
        settings.validate_for("tdpa", common.dt)?;
        Ok(Self {
            control: settings.passivity_control,
            k_f: common.gains.k_f,
            link: LinkEnd::new(common.dt, MasterOutputs::nan()),
            torque_limit: common.master_torque_limit,
            observer: JointObserver::new(
                &settings.observer,
                common.master_inertia,
                common.master_vv,
                common.master_vc,
                common.dt,
                "tdpa.observer",
            )?,
            port: PortEnergy::default(),
        })
    }

    /// The port's energies.
    pub fn port(&self) -> &PortEnergy {
        &self.port
    }

    /// The joint observer.
    pub fn observer(&self) -> &JointObserver {
        &self.observer
    }
}

impl Controller for TdpaMaster {
    type Rx = FeedbackPacket;
    type Tx = ForwardPacket;
    type Outputs = MasterOutputs;

    /// One tick: `y` the encoder reading (NaN: the observer's prediction stands),
    /// `packet` a slave packet that arrived this tick, if any (one no fresher than the
    /// one held is ignored). Returns the torque and the packet to send.
    fn step(&mut self, y: f64, packet: Option<&FeedbackPacket>) -> Result<(f64, ForwardPacket)> {
        self.link.receive(packet, true);
        self.observer.update(y);
        let (q, qd, d) = (self.observer.q(), self.observer.qd(), self.observer.d());
        let f = self.link.held.map_or(0.0, |h| h.t_e);
        if let Some(h) = *self.link.held {
            self.port.e_remote_in = h.aux[0];
        }
        let (f_pc, alpha) = impedance_pc(&mut self.port, f, qd, self.link.dt, self.control);
        // The slave's force pushes the master back (M q̈ + T_f = T_m + T_h).
        let raw = -self.k_f * f_pc;
        if !raw.is_finite() {
            return Err(Error::numerical("tdpa master torque is not finite"));
        }
        let torque = clamp_torque(raw, self.torque_limit);
        self.observer.propagate(torque);
        let mut out = MasterOutputs::nan();
        out.q_hat = q;
        out.qd_hat = qd;
        out.t_h_hat = d;
        out.t_e_recv = f;
        out.t_fb = f_pc;
        out.torque = torque;
        self.link.out = out;
        let pkt = ForwardPacket {
            seq: self.link.tick,
            sent: self.link.sent(),
            q,
            qd,
            aux: [self.port.e_in, self.port.e_out, self.port.e_pc, alpha],
            link_up: true,
        };
        self.link.tick += 1;
        Ok((torque, pkt))
    }

    fn link(&self) -> &LinkEnd<FeedbackPacket, MasterOutputs> {
        &self.link
    }
}

/// The slave side.
#[derive(Debug, Clone)]
pub struct TdpaSlave {
    link: LinkEnd<ForwardPacket, SlaveOutputs>,
    control: bool,
    drift_gain: f64,
    gains: Gains,
    torque_limit: f64,
    observer: JointObserver,
    port: PortEnergy,
    hold_q: f64,
    delta: f64,
    f_prev: f64,
    impulse: f64,
}

impl TdpaSlave {
    /// Build the slave side (`K_p`, `K_v` from `common.gains`); errors name `"common.…"`
    /// or `"tdpa.…"`.
    pub fn new(settings: &TdpaSettings, common: &Common) -> Result<Self> {
        common.validate("common")?;
        settings.validate_for("tdpa", common.dt)?;
        Ok(Self {
            control: settings.passivity_control,
            drift_gain: settings.drift_gain,
            gains: common.gains,
            link: LinkEnd::new(common.dt, SlaveOutputs::nan()),
            torque_limit: common.slave_torque_limit,
            observer: JointObserver::new(
                &settings.observer,
                common.slave_inertia,
                common.slave_vv,
                common.slave_vc,
                common.dt,
                "tdpa.observer",
            )?,
            port: PortEnergy::default(),
            hold_q: f64::NAN,
            delta: 0.0,
            f_prev: 0.0,
            impulse: 0.0,
        })
    }

    /// The port's energies.
    pub fn port(&self) -> &PortEnergy {
        &self.port
    }

    /// The offset `δ` of the reference from the master's position, rad.
    pub fn drift(&self) -> f64 {
        self.delta
    }

    /// The joint observer.
    pub fn observer(&self) -> &JointObserver {
        &self.observer
    }
}

impl Controller for TdpaSlave {
    type Rx = ForwardPacket;
    type Tx = FeedbackPacket;
    type Outputs = SlaveOutputs;

    /// One tick: `y` the encoder reading, `packet` a master packet that arrived this
    /// tick, if any. Returns the torque and the packet to send. Before the first master
    /// packet the PD holds where the slave started.
    fn step(&mut self, y: f64, packet: Option<&ForwardPacket>) -> Result<(f64, FeedbackPacket)> {
        self.link.receive(packet, true);
        self.observer.update(y);
        let (q, qd, d) = (self.observer.q(), self.observer.qd(), self.observer.d());
        let t_e = -d;
        let (q_ref, qd_ref, beta) = match *self.link.held {
            None => {
                if self.hold_q.is_nan() {
                    self.hold_q = q;
                }
                (self.hold_q, 0.0, 0.0)
            }
            Some(h) => {
                self.port.e_remote_in = h.aux[0];
                let v = h.qd - self.drift_gain * self.delta;
                let (v_pc, beta) =
                    admittance_pc(&mut self.port, self.f_prev, v, self.link.dt, self.control);
                self.delta += (v_pc - h.qd) * self.link.dt;
                (h.q + self.delta, v_pc, beta)
            }
        };
        let raw = self.gains.k_p * (q_ref - q) + self.gains.k_v * (qd_ref - qd);
        if !raw.is_finite() {
            return Err(Error::numerical("tdpa slave torque is not finite"));
        }
        let torque = clamp_torque(raw, self.torque_limit);
        self.observer.propagate(torque);
        let mut out = SlaveOutputs::nan();
        out.q_hat = q;
        out.qd_hat = qd;
        out.t_e_hat = t_e;
        out.q_ref = q_ref;
        out.qd_ref = qd_ref;
        out.torque = torque;
        self.link.out = out;
        let pkt = FeedbackPacket {
            seq: self.link.tick,
            sent: self.link.sent(),
            q,
            qd,
            t_e,
            torque,
            impulse: self.impulse,
            echo: self.link.held.map(|h| Echo {
                seq: h.seq,
                sent: h.sent,
                q: h.q,
            }),
            aux: [self.port.e_in, self.port.e_out, self.port.e_pc, beta],
            link_up: true,
        };
        self.f_prev = t_e;
        self.impulse += torque * self.link.dt;
        self.link.tick += 1;
        Ok((torque, pkt))
    }

    fn link(&self) -> &LinkEnd<ForwardPacket, SlaveOutputs> {
        &self.link
    }
}

#[cfg(test)]
mod tests {
    use super::super::wave::testbed::{push, run, Delay, Pair, Trace};
    use super::*;

    const DT: f64 = 1e-3;

    fn field_of<T: core::fmt::Debug>(r: Result<T>) -> String {
        match r {
            Err(Error::Config { field, .. }) => field,
            other => panic!("expected a config error, got {other:?}"),
        }
    }

    #[test]
    fn the_observer_splits_power_into_input_and_output() {
        let mut p = PortEnergy::default();
        // Energy in at the master: no PC.
        assert_eq!(impedance_pc(&mut p, 0.1, 0.5, DT, true), (0.1, 0.0));
        assert!((p.e_in - 0.05 * DT).abs() < 1e-18 && p.e_out == 0.0);
        // Out, within what came in from the remote side: no PC.
        p.e_remote_in = 1e-3;
        assert_eq!(impedance_pc(&mut p, 0.1, -0.5, DT, true), (0.1, 0.0));
        assert!((p.e_out - 0.05 * DT).abs() < 1e-18);
        assert!((p.w() - (1e-3 - 5e-5)).abs() < 1e-18);
    }

    #[test]
    fn the_impedance_pc_dissipates_exactly_the_deficit() {
        let mut p = PortEnergy {
            e_remote_in: 2e-5,
            ..Default::default()
        };
        // 5e-5 J would leave; 2e-5 J are available.
        let (f, v) = (0.1, -0.5);
        let (f_pc, alpha) = impedance_pc(&mut p, f, v, DT, true);
        assert!((alpha - 3e-5 / (0.25 * DT)).abs() < 1e-12, "{alpha}");
        assert!((f_pc - (f + alpha * v)).abs() < 1e-15);
        // It renders a force between 0 and f: −F'v·dt = 2e-5.
        assert!((-f_pc * v * DT - 2e-5).abs() < 1e-18 && f_pc > 0.0 && f_pc < f);
        assert!((p.e_pc - 3e-5).abs() < 1e-18);
        assert!(p.w().abs() < 1e-18, "{}", p.w());
        // Nothing available: the force is 0, all of it dissipated.
        let (f_pc, _) = impedance_pc(&mut p, f, v, DT, true);
        assert!(f_pc.abs() < 1e-12, "{f_pc}");
        // With the PC off the PO goes negative.
        let (f_off, _) = impedance_pc(&mut p, f, v, DT, false);
        assert_eq!(f_off, f);
        assert!(p.w() < -4e-5);
    }

    #[test]
    fn the_admittance_pc_dissipates_exactly_the_deficit() {
        let mut p = PortEnergy {
            e_remote_in: 1e-5,
            ..Default::default()
        };
        let (f, v) = (0.2, 0.3); // 6e-5 J would leave into the wall
        let (v_pc, beta) = admittance_pc(&mut p, f, v, DT, true);
        assert!((beta - (-5e-5) / (0.04 * DT)).abs() < 1e-9, "{beta}");
        assert!((f * v_pc * DT - 1e-5).abs() < 1e-18 && v_pc > 0.0 && v_pc < v);
        assert!((p.e_pc - 5e-5).abs() < 1e-18 && p.w().abs() < 1e-18);
        // Energy coming back from the environment is input, never limited.
        assert_eq!(admittance_pc(&mut p, f, -v, DT, true), (-v, 0.0));
        assert!((p.e_in - 6e-5 * 1.0).abs() < 1e-18);
    }

    #[test]
    fn settings_errors_name_their_fields() {
        let c = Common::paper();
        let ok = TdpaSettings::paper();
        assert!(TdpaMaster::new(&ok, &c).is_ok() && TdpaSlave::new(&ok, &c).is_ok());
        let mut s = ok;
        s.drift_gain = -1.0;
        assert_eq!(field_of(TdpaSlave::new(&s, &c)), "tdpa.drift_gain");
        s.drift_gain = 2000.0;
        assert_eq!(field_of(TdpaMaster::new(&s, &c)), "tdpa.drift_gain");
        let mut s = ok;
        s.observer.bandwidth = f64::NAN;
        assert_eq!(field_of(TdpaMaster::new(&s, &c)), "tdpa.observer.bandwidth");
        assert_eq!(
            field_of(s.validate("baseline")),
            "baseline.observer.bandwidth"
        );
        let mut c2 = c;
        c2.gains.k_f = 0.0;
        assert_eq!(field_of(TdpaMaster::new(&ok, &c2)), "common.gains.k_f");
        c2 = c;
        c2.slave_torque_limit = -1.0;
        assert_eq!(
            field_of(TdpaSlave::new(&ok, &c2)),
            "common.slave_torque_limit"
        );
    }

    fn fb(seq: u64, t_e: f64, e_in: f64) -> FeedbackPacket {
        FeedbackPacket {
            seq,
            sent: seq as f64 * DT,
            q: 0.0,
            qd: 0.0,
            t_e,
            torque: 0.0,
            impulse: 0.0,
            echo: None,
            aux: [e_in, 0.0, 0.0, 0.0],
            link_up: true,
        }
    }

    #[test]
    fn the_master_renders_the_scaled_force_and_holds_the_freshest() {
        let mut m = TdpaMaster::new(&TdpaSettings::paper(), &Common::paper()).unwrap();
        m.step(0.0, None).unwrap();
        let (t, p) = m.step(0.0, Some(&fb(4, 0.05, 0.0))).unwrap();
        // At rest the port carries no power: the force is rendered as received, ×K_f.
        assert!((t - (-0.8 * 0.05)).abs() < 1e-15, "{t}");
        assert_eq!(p.aux, [0.0, 0.0, 0.0, 0.0]);
        m.step(0.0, Some(&fb(2, 0.5, 0.0))).unwrap();
        assert_eq!(m.outputs().t_e_recv, 0.05);
        m.step(0.0, Some(&fb(9, f64::INFINITY, 0.0))).unwrap();
        assert!(m.rejected() > 0);
        let (t, _) = m.step(f64::NAN, Some(&fb(10, 5.0, 0.0))).unwrap();
        assert!(t == -0.5 || t.abs() < 0.5, "{t}");
        assert_eq!(m.tick(), 5);
    }

    #[test]
    fn the_slave_tracks_the_master_sample_and_reports_its_energies() {
        let mut s = TdpaSlave::new(&TdpaSettings::paper(), &Common::paper()).unwrap();
        let (t0, p0) = s.step(0.0, None).unwrap();
        assert_eq!(t0, 0.0);
        assert!(p0.echo.is_none());
        let fw = ForwardPacket {
            seq: 3,
            sent: 3.0 * DT,
            q: 0.01,
            qd: 0.02,
            aux: [0.0; 4],
            link_up: true,
        };
        let (t1, p1) = s.step(0.0, Some(&fw)).unwrap();
        // No force yet: the PD on the master's sample.
        assert!((t1 - (0.5 * 0.01 + 5.0 * 0.02)).abs() < 1e-12, "{t1}");
        assert_eq!(s.outputs().q_ref, 0.01);
        assert_eq!(p1.echo.map(|e| e.seq), Some(3));
        assert_eq!(p1.aux, [0.0, 0.0, 0.0, 0.0]);
        assert_eq!(s.drift(), 0.0);
    }

    /// The TDPA pair with its POs checked every tick.
    struct Tdpa {
        m: TdpaMaster,
        s: TdpaSlave,
        w_min: [f64; 2],
    }

    impl Tdpa {
        fn new(settings: TdpaSettings) -> Self {
            let c = Common::paper();
            Self {
                m: TdpaMaster::new(&settings, &c).unwrap(),
                s: TdpaSlave::new(&settings, &c).unwrap(),
                w_min: [f64::INFINITY; 2],
            }
        }
    }

    impl Pair for Tdpa {
        fn master(&mut self, y: f64, p: Option<&FeedbackPacket>) -> Result<(f64, ForwardPacket)> {
            self.m.step(y, p)
        }
        fn slave(&mut self, y: f64, p: Option<&ForwardPacket>) -> Result<(f64, FeedbackPacket)> {
            self.s.step(y, p)
        }
        fn check(&mut self, _k: u64) {
            self.w_min[0] = self.w_min[0].min(self.m.port().w());
            self.w_min[1] = self.w_min[1].min(self.s.port().w());
        }
    }

    fn report(name: &str, tr: &Trace, t: &Tdpa) {
        eprintln!(
            "tdpa {name}: rms_free {:.4} max_q_s {:.4} contact {:.2} T_e {:.4} T_h {:.4} chat {:.2} {:.2} W_min {:.2e} {:.2e} E_pc {:.3e} {:.3e} E_in {:.3e} {:.3e}",
            tr.rms_free(),
            tr.max_q_s(),
            tr.contact_fraction(),
            tr.mean_in_contact(&tr.t_e),
            tr.mean_in_contact(&tr.t_h),
            Trace::chattering(&tr.t_m),
            Trace::chattering(&tr.t_s),
            t.w_min[0],
            t.w_min[1],
            t.m.port().e_pc,
            t.s.port().e_pc,
            t.m.port().e_in,
            t.s.port().e_in
        );
    }

    #[test]
    fn without_delay_it_tracks_and_the_slaves_pc_never_acts() {
        let mut t = Tdpa::new(TdpaSettings::paper());
        let tr = run(&mut t, Delay::Fixed(0), push(0.2), 1.0, 6.0).unwrap();
        report("free, no delay", &tr, &t);
        // Only the observer's noise and model error in F: the slave's PC never acts, the
        // master's on a fraction of a percent of that noise's energy.
        assert!(tr.rms_free() < 0.01, "{}", tr.rms_free());
        assert!(t.m.port().e_pc < 5e-3 * t.m.port().e_in && t.s.port().e_pc == 0.0);
        let mut t = Tdpa::new(TdpaSettings::paper());
        let tr = run(&mut t, Delay::Fixed(0), push(0.45), 1.0, 8.0).unwrap();
        report("wall, no delay", &tr, &t);
        // With no channel delay the two ports see the same (force, velocity) pairs: the
        // slave's PO is exactly 0 whenever energy leaves there, its PC never acts and the
        // reference is the master's sample. The master's PO learns of the slave's input a
        // tick late (the sampled loop's own round trip), so its PC acts on that tick's
        // worth only: measured, under 0.5 % of the energy that crossed.
        assert_eq!(t.s.port().e_pc, 0.0);
        assert_eq!(t.s.drift(), 0.0);
        assert!(t.w_min[1] >= 0.0);
        assert!(
            t.m.port().e_pc < 5e-3 * t.m.port().e_in,
            "{:e}",
            t.m.port().e_pc
        );
        assert!(
            tr.contact_fraction() > 0.4 && tr.max_q_s() < 0.36,
            "{}",
            tr.max_q_s()
        );
        // The operator feels K_f of the wall.
        let (te, th) = (tr.mean_in_contact(&tr.t_e), tr.mean_in_contact(&tr.t_h));
        assert!((th - 0.8 * te).abs() < 0.2 * te, "{th} {te}");
        let n = tr.q_s.len();
        assert!((tr.q_s[n - 1] - tr.q_m[n - 1]).abs() < 0.06);
    }

    #[test]
    fn with_delay_the_observer_never_goes_negative_and_the_loop_holds() {
        for delay in [Delay::Fixed(55), Delay::Uniform(0.04, 0.2, 7)] {
            // The PCs off: plain position–force reflection, the POs only watching.
            let mut off = Tdpa::new(TdpaSettings {
                passivity_control: false,
                ..TdpaSettings::paper()
            });
            let tr_off = run(&mut off, delay, push(0.45), 1.0, 8.0).unwrap();
            report(&format!("{delay:?}, PCs off"), &tr_off, &off);
            let mut on = Tdpa::new(TdpaSettings::paper());
            let tr = run(&mut on, delay, push(0.45), 1.0, 8.0).unwrap();
            report(&format!("{delay:?}, PCs on"), &tr, &on);
            // Without the PCs the network generates energy: the POs go negative by
            // tens of mJ and the slave bounces deep into the wall.
            assert!(
                off.w_min[0] < -1e-2 && off.w_min[1] < -1e-2,
                "{:?}",
                off.w_min
            );
            assert!(tr_off.max_q_s() > 0.45, "{}", tr_off.max_q_s());
            // With them the POs stay non-negative to rounding, and the slave stays near
            // the wall.
            assert!(
                on.w_min[0] > -1e-15 && on.w_min[1] > -1e-15,
                "{:?}",
                on.w_min
            );
            assert!(on.m.port().e_pc > 0.0 && on.s.port().e_pc > 0.0);
            assert!(tr.max_q_s() < 0.34, "{}", tr.max_q_s());
            assert!(tr.q_m.iter().chain(&tr.q_s).all(|q| q.abs() < 1.0));
        }
    }

    #[test]
    fn the_drift_pull_brings_the_reference_back_in_free_motion() {
        // The PC holds the reference back in contact; λ = 1/s returns it afterwards.
        let run_with = |lambda: f64| {
            let mut t = Tdpa::new(TdpaSettings {
                drift_gain: lambda,
                ..TdpaSettings::paper()
            });
            run(&mut t, Delay::Uniform(0.04, 0.2, 3), push(0.45), 1.0, 10.0).unwrap();
            t.s.drift()
        };
        let (none, pulled) = (run_with(0.0), run_with(1.0));
        eprintln!("tdpa drift at 10 s: λ = 0: {none:.4} rad, λ = 1/s: {pulled:.4} rad");
        assert!(none.abs() > 0.01, "{none}");
        assert!(pulled.abs() < 0.1 * none.abs(), "{pulled} {none}");
    }

    /// The figures of `docs/baselines/tdpa.md`: `cargo test -p teleop-core --lib
    /// control::baselines::tdpa -- --ignored --nocapture`.
    #[test]
    #[ignore = "prints the figures of the docs; a few seconds"]
    fn figures_for_the_docs() {
        use crate::sim::world::Intent;
        for k_e in [1.0, 3.0, 10.0] {
            for (name, delay) in [
                ("none", Delay::Fixed(0)),
                ("U0", Delay::Uniform(0.04, 0.2, 0)),
                ("U1", Delay::Uniform(0.04, 0.2, 1)),
                ("U2", Delay::Uniform(0.04, 0.2, 2)),
            ] {
                for pc in [true, false] {
                    let mut t = Tdpa::new(TdpaSettings {
                        passivity_control: pc,
                        ..TdpaSettings::paper()
                    });
                    let tr = run(&mut t, delay, Intent::fig4(), k_e, 18.0).unwrap();
                    report(&format!("fig4 K_e={k_e} delay={name} pc={pc}"), &tr, &t);
                }
            }
        }
    }
}
