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
use crate::control::filters::{
    drift_gain_for_tick, JointObserver, ObservedJoint, ObserverSettings,
};
use crate::control::link::{link_in_field, Controller, LinkEnd, MasterSide, SlaveSide};
use crate::control::master::MasterOutputs;
use crate::control::packet::{FeedbackPacket, ForwardPacket};
use crate::control::slave::SlaveOutputs;
use crate::control::Gains;
use crate::{validate, Result};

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
    link: LinkEnd<MasterSide>,
    control: bool,
    k_f: f64,
    joint: ObservedJoint,
    port: PortEnergy,
}

impl TdpaMaster {
    /// Build the master side (`K_f` from `common.gains`); errors name `"common.…"` or
    /// `"tdpa.…"`.
    pub fn new(settings: &TdpaSettings, common: &Common) -> Result<Self> {
        Ok(Self {
            joint: joint(settings, common, true)?,
            control: settings.passivity_control,
            k_f: common.gains.k_f,
            link: LinkEnd::new(common.dt, MasterOutputs::nan()),
            port: PortEnergy::default(),
        })
    }

    /// The port's energies.
    pub fn port(&self) -> &PortEnergy {
        &self.port
    }

    /// The joint observer.
    pub fn observer(&self) -> &JointObserver {
        self.joint.observer()
    }
}

/// The master's (`master`) or the slave's observed joint, after checking `common` and
/// `settings` (errors name `"common.…"` or `"tdpa.…"`).
fn joint(settings: &TdpaSettings, common: &Common, master: bool) -> Result<ObservedJoint> {
    common.validate("common")?;
    settings.validate_for("tdpa", common.dt)?;
    let side = if master {
        common.master()
    } else {
        common.slave()
    };
    ObservedJoint::new(&settings.observer, &side, common.dt, "tdpa.observer")
}

impl Controller<MasterSide> for TdpaMaster {
    /// One tick: `y` the encoder reading (NaN: the observer's prediction stands),
    /// `packet` a slave packet that arrived this tick, if any (one no fresher than the
    /// one held is ignored). Returns the torque and the packet to send.
    fn step(&mut self, y: f64, packet: Option<&FeedbackPacket>) -> Result<(f64, ForwardPacket)> {
        self.link.receive(packet, true);
        let (q, qd, d) = self.joint.read(y);
        let f = self.link.held.map_or(0.0, |h| h.t_e);
        if let Some(h) = *self.link.held {
            self.port.e_remote_in = h.aux[0];
        }
        let (f_pc, alpha) = impedance_pc(&mut self.port, f, qd, self.link.dt, self.control);
        // The slave's force pushes the master back (M q̈ + T_f = T_m + T_h).
        let torque = self.joint.apply(-self.k_f * f_pc, "tdpa master")?;
        self.link.out = MasterOutputs {
            q_hat: q,
            qd_hat: qd,
            t_h_hat: d,
            t_e_recv: f,
            t_fb: f_pc,
            torque,
            ..MasterOutputs::nan()
        };
        let aux = [self.port.e_in, self.port.e_out, self.port.e_pc, alpha];
        Ok((torque, self.link.send_forward(q, qd, aux)))
    }

    link_in_field!(MasterSide);

    /// The held packet forgotten ([`Controller::new_session`]) and the port's energy
    /// accounts started again from zero (`restart_port`).
    fn new_session(&mut self) {
        self.link.held.restart();
        restart_port(&mut self.port);
    }
}

/// A restarted peer counts its port's energies from zero, so this side's accounts of the
/// old stream start again from zero too. Kept, the old totals would set the observer
/// against the new peer: here `E_in,remote` (the new peer's, small) below `E_out` (the
/// old stream's, large), so the controller would dissipate all it renders until the new
/// totals caught up; at the peer, this side's old `E_in` would be a budget of energy it
/// never received, and its controller would not act when it should.
fn restart_port(port: &mut PortEnergy) {
    *port = PortEnergy::default();
}

/// The slave side.
#[derive(Debug, Clone)]
pub struct TdpaSlave {
    link: LinkEnd<SlaveSide>,
    control: bool,
    drift_gain: f64,
    gains: Gains,
    joint: ObservedJoint,
    port: PortEnergy,
    hold_q: f64,
    delta: f64,
    f_prev: f64,
}

impl TdpaSlave {
    /// Build the slave side (`K_p`, `K_v` from `common.gains`); errors name `"common.…"`
    /// or `"tdpa.…"`.
    pub fn new(settings: &TdpaSettings, common: &Common) -> Result<Self> {
        Ok(Self {
            joint: joint(settings, common, false)?,
            control: settings.passivity_control,
            drift_gain: settings.drift_gain,
            gains: common.gains,
            link: LinkEnd::new(common.dt, SlaveOutputs::nan()),
            port: PortEnergy::default(),
            hold_q: f64::NAN,
            delta: 0.0,
            f_prev: 0.0,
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
        self.joint.observer()
    }
}

impl Controller<SlaveSide> for TdpaSlave {
    /// One tick: `y` the encoder reading, `packet` a master packet that arrived this
    /// tick, if any. Returns the torque and the packet to send. Before the first master
    /// packet the PD holds where the slave started.
    fn step(&mut self, y: f64, packet: Option<&ForwardPacket>) -> Result<(f64, FeedbackPacket)> {
        self.link.receive(packet, true);
        let (q, qd, d) = self.joint.read(y);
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
        let torque = self.joint.apply(raw, "tdpa slave")?;
        self.link.out = SlaveOutputs {
            q_hat: q,
            qd_hat: qd,
            t_e_hat: t_e,
            q_ref,
            qd_ref,
            torque,
            ..SlaveOutputs::nan()
        };
        let aux = [self.port.e_in, self.port.e_out, self.port.e_pc, beta];
        let pkt = self.link.send_feedback((q, qd, t_e), torque, aux);
        self.f_prev = t_e;
        Ok((torque, pkt))
    }

    link_in_field!(SlaveSide);

    /// The held packet forgotten ([`Controller::new_session`]) and the port's energy
    /// accounts started again from zero (`restart_port`); the drift `δ` is the slave's
    /// own and is kept.
    fn new_session(&mut self) {
        self.link.held.restart();
        restart_port(&mut self.port);
    }
}
