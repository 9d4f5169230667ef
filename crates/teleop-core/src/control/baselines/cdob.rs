//! Baseline A2: the communication disturbance observer (CDOB) of Natori, Tsuji, Ohnishi,
//! Hace and Jezernik, "Time-delay compensation by communication disturbance observer for
//! bilateral teleoperation under time-varying delay", IEEE TIE 57(3), 2010, on Ohnishi's
//! four-channel acceleration-based bilateral control (`../shared/BASELINES.md` §A2;
//! `docs/baselines/cdob.md` gives the law as built and every reading).
//!
//! Each side runs acceleration control: a pseudo-derivative velocity ([`PseudoDerivative`]),
//! a disturbance observer (DOB, cut-off `g_d`) and a reaction-torque observer (RTOB,
//! `g_reac`), both [`DisturbanceObserver`]s, and `τ = J_n ẍ_ref + τ̂_dis`
//! ([`AccelerationJoint`]). The bilateral law splits the two modes between the sides
//! (Ohnishi's quarry matrix, `½[1 1; 1 −1]`):
//!
//! * master: `ẍ_m,ref = ½[K_f (T̂_h − T̂_e,rx)/J_f − C_p (q_m − q̃_s)]`,
//! * slave:  `ẍ_s,ref = ½[K_f (T̂_h,rx − T̂_e)/J_f + C_p (q_m,rx − q_s)]`,
//!
//! `C_p = K_p + K_v s` on the position and velocity errors, so that the position error
//! (differential mode) and the sum of the reaction torques `−T̂_h + T̂_e` (common mode) are
//! driven to zero. The reaction torques are the RTOBs' outputs: `τ̂_reac,m = −T̂_h` and
//! `τ̂_reac,s = T̂_e` in DESIGN §2's signs.
//!
//! The CDOB ([`NetworkDisturbanceObserver`]) sits on the master *\[inferred side\]*. An
//! undelayed virtual slave, the nominal slave under ideal acceleration control driven by
//! the slave's law with the master's current state, gives the undelayed model response
//! `x_v`; the network disturbance `d = x_v − x_rx` is what the delayed slave state `x_rx`
//! misses of it; `d̂ = Q d`, `Q = g_c/(s+g_c)`, and the master uses `x̃_s = x_rx + d̂`. With
//! `Q = 1` the master's loop closes on the virtual slave alone, and the delay leaves its
//! characteristic equation (BASELINES: `Y/R = C G_n e^{−sT} / (1 + C G_n Q +
//! C G_n (1−Q) e^{−sT})`).
//!
//! Packets: the forward `aux` is `[T̂_h, q̃_s, q̃̇_s, d̂_q]` (the slave uses `aux[0]`; the
//! rest is for logging), the feedback `aux` is `[ẍ_s,ref, τ̂_dis,s, 0, 0]`. Every first-order
//! filter is discretised by backward Euler. Nothing allocates per tick.

use crate::control::baselines::{Common, SideModel};
use crate::control::link::{link_in_field, Controller, LinkEnd, MasterSide, SlaveSide};
use crate::control::master::MasterOutputs;
use crate::control::packet::{FeedbackPacket, ForwardPacket, AUX, PACKET_MAX};
use crate::control::slave::SlaveOutputs;
use crate::control::{clamp_torque, friction, Gains};
use crate::{validate, Error, Result};

/// How the printed `K_p`, `K_v` are read *\[inferred\]*: the paper prints numbers, not units.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "lowercase")
)]
pub enum GainDimension {
    /// Acceleration per rad and per rad/s, `ẍ_ref = K_p e + K_v ė` (Ohnishi's acceleration
    /// dimension; the default).
    Acceleration,
    /// Torque per rad and per rad/s as in A1, `ẍ_ref = (K_p e + K_v ė)/J_f`. Measured
    /// unstable under the paper's delays (`docs/baselines/cdob.md`).
    Torque,
}

/// Settings of A2. Its printed `K_p = 0.5`, `K_v = 5`, `K_f = 0.8` are section IV.A's, and
/// are taken from [`Common::gains`].
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields)
)]
pub struct CdobSettings {
    /// DOB cut-off `g_d`, rad/s (printed: 25).
    pub g_d: f64,
    /// RTOB cut-off `g_reac`, rad/s (printed: 50).
    pub g_reac: f64,
    /// CDOB cut-off `g_c`, rad/s (*\[inferred\]* `= g_d`, BASELINES).
    pub g_c: f64,
    /// Cut-off of the pseudo-derivative velocity, rad/s (*\[inferred\]*: 200, four times
    /// `g_reac`).
    pub g_v: f64,
    /// Smoothing velocity of the modelled Coulomb sign the RTOB removes,
    /// `v_c tanh(q̇/ε)`, rad/s (*\[inferred\]*: `1e-3`, the IEAOB's).
    pub friction_eps: f64,
    /// The inertia that turns torques into accelerations in the bilateral law, kg·m²
    /// (*\[inferred\]*); `None`: [`Common::master_inertia`]. One value for both sides, so
    /// that the force channel asks the same acceleration of both.
    #[cfg_attr(
        feature = "serde",
        serde(default, with = "crate::scenario::none_as_false")
    )]
    pub j_f: Option<f64>,
    /// How `K_p`, `K_v` are read (*\[inferred\]*: [`GainDimension::Acceleration`]).
    pub gain_dimension: GainDimension,
    /// The CDOB on (A2) or off (the plain four-channel law over the delay).
    pub cdob: bool,
}

impl CdobSettings {
    /// The printed cut-offs and the inferred choices above.
    pub fn paper() -> Self {
        Self {
            g_d: 25.0,
            g_reac: 50.0,
            g_c: 25.0,
            g_v: 200.0,
            friction_eps: 1e-3,
            j_f: None,
            gain_dimension: GainDimension::Acceleration,
            cdob: true,
        }
    }

    /// Check the values; errors name `"{prefix}.g_d"`, `"{prefix}.j_f"` and so on.
    pub fn validate(&self, prefix: &str) -> Result<()> {
        for (name, v) in crate::named_fields!(self, g_d, g_reac, g_c, g_v, friction_eps) {
            validate::positive(&format!("{prefix}.{name}"), v)?;
        }
        if let Some(j) = self.j_f {
            validate::positive(&format!("{prefix}.j_f"), j)?;
        }
        Ok(())
    }
}

/// `g/(s+g)` by backward Euler: `y_k = (y_{k−1} + g·dt·x_k) / (1 + g·dt)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LowPass {
    gdt: f64,
    den: f64,
    y: f64,
}

impl LowPass {
    /// A filter of cut-off `g` (rad/s, `> 0`) at tick `dt` (`> 0`) starting at `y0`
    /// (finite); errors name `"g"`, `"dt"`, `"y0"`.
    pub fn new(g: f64, dt: f64, y0: f64) -> Result<Self> {
        validate::positive("g", g)?;
        validate::positive("dt", dt)?;
        validate::finite("y0", y0)?;
        let gdt = g * dt;
        Ok(Self {
            gdt,
            den: 1.0 + gdt,
            y: y0,
        })
    }

    /// Advance one tick with input `x`; the output.
    pub fn step(&mut self, x: f64) -> f64 {
        self.y = (self.y + self.gdt * x) / self.den;
        self.y
    }

    /// The last output.
    pub fn value(&self) -> f64 {
        self.y
    }
}

/// The encoder's position and its pseudo-derivative velocity `g s/(s+g)`.
///
/// Backward Euler, `v_k = (v_{k−1} + g Δq) / (1 + g dt)`, `Δq` the increment per tick since
/// the last valid reading: after a gap of `n` ticks the increment is spread over them (the
/// mean velocity over the gap, *\[inferred\]*), so a missing reading does not double the
/// next step. A non-finite reading holds `q` and `v`. Before the first valid reading
/// `q = v = 0`; the first one sets `q` without a velocity step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PseudoDerivative {
    g: f64,
    den: f64,
    q: f64,
    v: f64,
    valid: bool,
    gap: u64,
}

impl PseudoDerivative {
    /// A differentiator of cut-off `g` (rad/s, `> 0`) at tick `dt` (`> 0`); errors name
    /// `"g"`, `"dt"`.
    pub fn new(g: f64, dt: f64) -> Result<Self> {
        validate::positive("g", g)?;
        validate::positive("dt", dt)?;
        Ok(Self {
            g,
            den: 1.0 + g * dt,
            q: 0.0,
            v: 0.0,
            valid: false,
            gap: 0,
        })
    }

    /// Fuse the reading `y` (non-finite or beyond `PACKET_MAX`: missing); the position
    /// and velocity.
    pub fn update(&mut self, y: f64) -> (f64, f64) {
        self.gap += 1;
        if crate::control::filters::plausible_reading(y) {
            if self.valid {
                let dq = (y - self.q) / self.gap as f64;
                self.v = (self.v + self.g * dq) / self.den;
            }
            self.q = y;
            self.valid = true;
            self.gap = 0;
        }
        (self.q, self.v)
    }

    /// The position held, rad.
    pub fn q(&self) -> f64 {
        self.q
    }

    /// The velocity held, rad/s.
    pub fn v(&self) -> f64 {
        self.v
    }
}

/// `τ̂ = g/(s+g)(τ − T̂_f + g J_n q̇) − g J_n q̇` (BASELINES §A2), backward Euler.
///
/// The pseudo-derivative form of `Q(τ − T̂_f − J_n s q̇)`: no acceleration is computed.
/// With `T̂_f = 0` it is the DOB's `τ̂_dis`; with the modelled friction, the RTOB's
/// reaction torque. `τ` is the torque applied over the last tick (the one that produced
/// this tick's velocity; using this tick's would close an algebraic loop through the law;
/// *\[inferred\]*), `q̇` this tick's velocity. The sign is Ohnishi's, `J q̈ = τ − τ_dis`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DisturbanceObserver {
    lp: LowPass,
    gj: f64,
    out: f64,
}

impl DisturbanceObserver {
    /// An observer of cut-off `g` (rad/s) on nominal inertia `j_n` (kg·m², `> 0`) at tick
    /// `dt`; errors name `"g"`, `"dt"`, `"j_n"`.
    pub fn new(g: f64, j_n: f64, dt: f64) -> Result<Self> {
        let lp = LowPass::new(g, dt, 0.0)?;
        validate::positive("j_n", j_n)?;
        Ok(Self {
            lp,
            gj: g * j_n,
            out: 0.0,
        })
    }

    /// Advance one tick with the torque `torque` applied over it, the velocity `qd` at its
    /// end and the modelled friction `t_f` to remove; the estimate.
    pub fn estimate(&mut self, torque: f64, qd: f64, t_f: f64) -> f64 {
        let z = self.lp.step(torque - t_f + self.gj * qd);
        self.out = z - self.gj * qd;
        self.out
    }

    /// The last estimate.
    pub fn value(&self) -> f64 {
        self.out
    }
}

/// One side's acceleration control: velocity, DOB, RTOB and `τ = J_n ẍ_ref + τ̂_dis`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AccelerationJoint {
    sense: PseudoDerivative,
    dob: DisturbanceObserver,
    rtob: DisturbanceObserver,
    j_n: f64,
    vv: f64,
    vc: f64,
    eps: f64,
    torque_limit: f64,
    torque: f64,
}

impl AccelerationJoint {
    /// A side of nominal inertia `J_n` and modelled friction `v_v`, `v_c` (`side`'s model),
    /// with `settings`' `g_v`, `g_d`, `g_reac`, `friction_eps`, clamping its torque to
    /// `side`'s limit. Errors name `"g"`, `"dt"`, `"j_n"` (validate `settings` first for
    /// its names).
    pub fn new(settings: &CdobSettings, side: &SideModel, dt: f64) -> Result<Self> {
        let SideModel {
            inertia: j_n,
            vv,
            vc,
            torque_limit,
        } = *side;
        Ok(Self {
            sense: PseudoDerivative::new(settings.g_v, dt)?,
            dob: DisturbanceObserver::new(settings.g_d, j_n, dt)?,
            rtob: DisturbanceObserver::new(settings.g_reac, j_n, dt)?,
            j_n,
            vv,
            vc,
            eps: settings.friction_eps,
            torque_limit,
            torque: 0.0,
        })
    }

    /// Fuse the reading `y`: `(q, q̇, τ̂_dis, τ̂_reac)`.
    pub fn observe(&mut self, y: f64) -> (f64, f64, f64, f64) {
        let (q, v) = self.sense.update(y);
        let dis = self.dob.estimate(self.torque, v, 0.0);
        // BASELINES: the RTOB is the DOB's filter with the modelled friction removed.
        let reac = self
            .rtob
            .estimate(self.torque, v, friction(self.vv, self.vc, v, self.eps));
        (q, v, dis, reac)
    }

    /// `τ = J_n ẍ_ref + τ̂_dis`, clamped to the limit; kept as the observers' next input,
    /// so that they see the torque the motor produced.
    pub fn command(&mut self, acc_ref: f64, dis: f64) -> Result<f64> {
        let raw = self.j_n * acc_ref + dis;
        if !raw.is_finite() {
            return Err(Error::numerical("A2 torque is not finite"));
        }
        self.torque = clamp_torque(raw, self.torque_limit);
        Ok(self.torque)
    }

    /// The torque commanded last, N·m.
    pub fn torque(&self) -> f64 {
        self.torque
    }
}

/// The CDOB: the delayed slave state corrected towards an undelayed virtual slave.
///
/// The virtual slave is the nominal slave under ideal acceleration control, `q̈_v = a`,
/// `a` the slave's law evaluated at the master with the master's current state and the
/// virtual slave's own ([`drive`](Self::drive)), integrated by semi-implicit Euler. The
/// network disturbance is `d = x_v − x_rx` (what the delayed response misses of the
/// undelayed model response), estimated as `d̂ = Q d`, and `x̃ = x_rx + d̂` for the position
/// and the velocity ([`correct`](Self::correct)). In Natori's acceleration form,
/// `d̂_net = Q(J_n a − J_n s q̇_rx)` and `q̃̇ = q̇_rx + d̂_net/(J_n s)`: the same thing, with
/// the two integrations done on the model instead of on the estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NetworkDisturbanceObserver {
    lp_q: LowPass,
    lp_v: LowPass,
    dt: f64,
    q_v: f64,
    v_v: f64,
    a: f64,
    started: bool,
}

impl NetworkDisturbanceObserver {
    /// An observer of cut-off `g_c` (rad/s) at tick `dt`; errors name `"g"`, `"dt"`.
    pub fn new(g_c: f64, dt: f64) -> Result<Self> {
        Ok(Self {
            lp_q: LowPass::new(g_c, dt, 0.0)?,
            lp_v: LowPass::new(g_c, dt, 0.0)?,
            dt,
            q_v: 0.0,
            v_v: 0.0,
            a: 0.0,
            started: false,
        })
    }

    /// Advance the virtual slave one tick; the first call starts it at rest at `q0`
    /// *\[inferred: master and slave start aligned\]*. Its `(q_v, q̇_v)`.
    pub fn advance(&mut self, q0: f64) -> (f64, f64) {
        if self.started {
            self.v_v += self.dt * self.a;
            self.q_v += self.dt * self.v_v;
        } else {
            self.q_v = q0;
            self.v_v = 0.0;
            self.started = true;
        }
        (self.q_v, self.v_v)
    }

    /// `(q̃, q̃̇, d̂_q, d̂_v)` from the delayed slave state `(q_rx, q̇_rx)`.
    pub fn correct(&mut self, q_rx: f64, v_rx: f64) -> (f64, f64, f64, f64) {
        let dq = self.lp_q.step(self.q_v - q_rx);
        let dv = self.lp_v.step(self.v_v - v_rx);
        (q_rx + dq, v_rx + dv, dq, dv)
    }

    /// The virtual slave's acceleration over the next tick, rad/s².
    pub fn drive(&mut self, a: f64) {
        self.a = a;
    }

    /// The virtual slave's `(q_v, q̇_v)`.
    pub fn state(&self) -> (f64, f64) {
        (self.q_v, self.v_v)
    }
}

/// The four-channel law's two modes as both halves compute them: the position channel
/// `C_p` and the force channel, each an acceleration.
#[derive(Debug, Clone, Copy)]
struct FourChannel {
    gains: Gains,
    /// The force channel's inertia `J_f`.
    j_f: f64,
    /// The factor on `K_p e + K_v ė` ([`GainDimension`]).
    p_scale: f64,
}

impl FourChannel {
    /// The law of `settings` with `common`'s gains, after validating `settings` (prefix
    /// `"cdob"`) and `common` (prefix `"common"`).
    fn new(settings: &CdobSettings, common: &Common) -> Result<Self> {
        settings.validate("cdob")?;
        common.validate("common")?;
        // [inferred] One inertia for both sides' force channel: the same acceleration asked
        // of both for the same torque (each side's own J_n would make the 20 %-low slave
        // drift).
        let j_f = settings.j_f.unwrap_or(common.master_inertia);
        let p_scale = match settings.gain_dimension {
            GainDimension::Acceleration => 1.0,
            GainDimension::Torque => 1.0 / j_f,
        };
        Ok(Self {
            gains: common.gains,
            j_f,
            p_scale,
        })
    }

    /// The position channel on the error `e` and its rate `ė`: `p_scale (K_p e + K_v ė)`.
    fn position(&self, e: f64, e_dot: f64) -> f64 {
        self.p_scale * (self.gains.k_p * e + self.gains.k_v * e_dot)
    }

    /// The force channel on the sum of the reaction torques `t`: `K_f t / J_f`.
    fn force(&self, t: f64) -> f64 {
        self.gains.k_f * t / self.j_f
    }
}

/// The master of A2: the master half of the four-channel law, with the CDOB.
///
/// `ẍ_m,ref = ½[K_f (T̂_h − T̂_e,rx)/J_f − K_p (q_m − q̃_s) − K_v (q̇_m − q̃̇_s)]`,
/// `T̂_h = −τ̂_reac,m`. Sends `aux = [T̂_h, q̃_s, q̃̇_s, d̂_q]`.
#[derive(Debug, Clone)]
pub struct CdobMaster {
    link: LinkEnd<MasterSide>,
    law: FourChannel,
    cdob_on: bool,
    joint: AccelerationJoint,
    cdob: NetworkDisturbanceObserver,
}

impl CdobMaster {
    /// Build a master; errors name `"cdob.g_d"`, ..., `"common.dt"`, ....
    pub fn new(settings: &CdobSettings, common: &Common) -> Result<Self> {
        Ok(Self {
            law: FourChannel::new(settings, common)?,
            cdob_on: settings.cdob,
            link: LinkEnd::new(common.dt, MasterOutputs::nan()),
            joint: AccelerationJoint::new(settings, &common.master(), common.dt)?,
            cdob: NetworkDisturbanceObserver::new(settings.g_c, common.dt)?,
        })
    }

    /// The CDOB and its virtual slave.
    pub fn cdob(&self) -> &NetworkDisturbanceObserver {
        &self.cdob
    }

    /// The side's velocity, DOB and RTOB.
    pub fn joint(&self) -> &AccelerationJoint {
        &self.joint
    }
}

impl Controller<MasterSide> for CdobMaster {
    /// One tick: `y` the encoder reading (non-finite: missing, the last estimate is held),
    /// `packet` a slave packet that arrived this tick, if any (one no fresher than the one
    /// held is ignored; one holding a non-finite value is refused with no change of
    /// state). The torque to apply, within the limit, and the packet to send.
    fn step(&mut self, y: f64, packet: Option<&FeedbackPacket>) -> Result<(f64, ForwardPacket)> {
        self.link.receive(packet, false);
        let (q, v, dis, reac) = self.joint.observe(y);
        // The master's reaction torque is −T_h (M q̈ = T_m + T_h − T_f = τ − τ_reac − T_f).
        let t_h = -reac;
        let (q_v, v_v) = self.cdob.advance(q);
        // [inferred] Before the first packet the delayed state is the virtual slave's: d = 0.
        let (q_rx, v_rx, t_e_rx) = self
            .link
            .held
            .map_or((q_v, v_v, 0.0), |p| (p.q, p.qd, p.t_e));
        let (q_s, v_s, d_q) = if self.cdob_on {
            let (q_s, v_s, d_q, _) = self.cdob.correct(q_rx, v_rx);
            (q_s, v_s, d_q)
        } else {
            (q_rx, v_rx, 0.0)
        };
        // Differential mode, C_p on the compensated slave state (p_scale: [inferred] gain
        // dimension).
        let acc_p = self.law.position(q - q_s, v - v_s);
        // Common mode: the sum of the reaction torques, −T̂_h + T̂_e, driven to zero.
        let acc_f = self.law.force(t_h - t_e_rx);
        // Quarry matrix ½[1 1; 1 −1] [inferred split]: the master takes half of each mode,
        // the differential one negated.
        let acc_ref = 0.5 * (acc_f - acc_p);
        // [inferred] The virtual slave runs the slave's half on its own state with the
        // master's current one: the undelayed model response (no environment model).
        let acc_p_v = self.law.position(q - q_v, v - v_v);
        self.cdob.drive(0.5 * (acc_f + acc_p_v));
        let torque = self.joint.command(acc_ref, dis)?;
        self.link.out = MasterOutputs {
            q_hat: q,
            qd_hat: v,
            t_h_hat: t_h,
            t_e_recv: t_e_rx,
            // ẍ_m,ref = ½ K_f/J_f (T̂_h − T_fb): the torque the operator is held against,
            // comparable with A1's.
            t_fb: t_e_rx + self.law.j_f * acc_p / self.law.gains.k_f,
            torque,
            ..MasterOutputs::nan()
        };
        Ok((torque, self.link.send_forward(q, v, [t_h, q_s, v_s, d_q])))
    }

    link_in_field!(MasterSide);
}

/// The slave of A2: the slave half of the four-channel law.
///
/// `ẍ_s,ref = ½[K_f (T̂_h,rx − T̂_e)/J_f + K_p (q_m,rx − q_s) + K_v (q̇_m,rx − q̇_s)]`,
/// `T̂_e = τ̂_reac,s`. Sends `aux = [ẍ_s,ref, τ̂_dis,s, 0, 0]`.
#[derive(Debug, Clone)]
pub struct CdobSlave {
    link: LinkEnd<SlaveSide>,
    law: FourChannel,
    joint: AccelerationJoint,
}

impl CdobSlave {
    /// Build a slave; errors name `"cdob.g_d"`, ..., `"common.dt"`, ....
    pub fn new(settings: &CdobSettings, common: &Common) -> Result<Self> {
        Ok(Self {
            law: FourChannel::new(settings, common)?,
            link: LinkEnd::new(common.dt, SlaveOutputs::nan()),
            joint: AccelerationJoint::new(settings, &common.slave(), common.dt)?,
        })
    }

    /// The side's velocity, DOB and RTOB.
    pub fn joint(&self) -> &AccelerationJoint {
        &self.joint
    }
}

impl Controller<SlaveSide> for CdobSlave {
    /// One tick: `y` the encoder reading (non-finite: missing), `packet` a master packet
    /// that arrived this tick, if any (an older one than held is ignored; one holding a
    /// non-finite value is refused with no change of state). The torque and the packet.
    fn step(&mut self, y: f64, packet: Option<&ForwardPacket>) -> Result<(f64, FeedbackPacket)> {
        let packet = packet.filter(|p| {
            // Of the aux slots the slave reads only `T̂_h`.
            let ok = p.aux[0].abs() <= PACKET_MAX;
            if !ok {
                self.link.rejected = self.link.rejected.saturating_add(1);
            }
            ok
        });
        self.link.receive(packet, false);
        let (q, v, dis, t_e) = self.joint.observe(y);
        // [inferred] Before the first master sample: hold the position, no operator torque.
        let (q_ref, v_ref, t_h_rx) = self
            .link
            .held
            .map_or((q, 0.0, 0.0), |p| (p.q, p.qd, p.aux[0]));
        // The slave's half of both modes: +½ C_p on the delayed master state, +½ of the
        // force channel with its own T̂_e.
        let acc_p = self.law.position(q_ref - q, v_ref - v);
        let acc_f = self.law.force(t_h_rx - t_e);
        let acc_ref = 0.5 * (acc_f + acc_p);
        let torque = self.joint.command(acc_ref, dis)?;
        self.link.out = SlaveOutputs {
            q_hat: q,
            qd_hat: v,
            t_e_hat: t_e,
            q_ref: self.link.held.map_or(f64::NAN, |p| p.q),
            qd_ref: self.link.held.map_or(f64::NAN, |p| p.qd),
            torque,
            ..SlaveOutputs::nan()
        };
        let aux = [acc_ref, dis, 0.0, 0.0];
        let out = self.link.send_feedback((q, v, t_e), torque, aux);
        Ok((torque, out))
    }

    link_in_field!(SlaveSide);
}

const _: () = assert!(AUX == 4, "the aux layout above assumes four slots");
