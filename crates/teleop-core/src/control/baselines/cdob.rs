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

use crate::control::baselines::Common;
use crate::control::link::{Controller, LinkEnd};
use crate::control::master::MasterOutputs;
use crate::control::packet::{Echo, FeedbackPacket, ForwardPacket, AUX, PACKET_MAX};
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
        for (name, v) in [
            ("g_d", self.g_d),
            ("g_reac", self.g_reac),
            ("g_c", self.g_c),
            ("g_v", self.g_v),
            ("friction_eps", self.friction_eps),
        ] {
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
    /// A side of nominal inertia `j_n` and modelled friction `vv`, `vc`, with `settings`'
    /// `g_v`, `g_d`, `g_reac`, `friction_eps`, clamping its torque to `torque_limit`.
    /// Errors name `"g"`, `"dt"`, `"j_n"` (validate `settings` first for its names).
    pub fn new(
        settings: &CdobSettings,
        j_n: f64,
        vv: f64,
        vc: f64,
        torque_limit: f64,
        dt: f64,
    ) -> Result<Self> {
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

/// `(J_f, p_scale)`: the law's inertia and the factor on `K_p e + K_v ė`, after
/// validating `settings` (prefix `"cdob"`) and `common` (prefix `"common"`).
fn scales(settings: &CdobSettings, common: &Common) -> Result<(f64, f64)> {
    settings.validate("cdob")?;
    common.validate("common")?;
    // [inferred] One inertia for both sides' force channel: the same acceleration asked of
    // both for the same torque (each side's own J_n would make the 20 %-low slave drift).
    let j_f = settings.j_f.unwrap_or(common.master_inertia);
    let p_scale = match settings.gain_dimension {
        GainDimension::Acceleration => 1.0,
        GainDimension::Torque => 1.0 / j_f,
    };
    Ok((j_f, p_scale))
}

/// The master of A2: the master half of the four-channel law, with the CDOB.
///
/// `ẍ_m,ref = ½[K_f (T̂_h − T̂_e,rx)/J_f − K_p (q_m − q̃_s) − K_v (q̇_m − q̃̇_s)]`,
/// `T̂_h = −τ̂_reac,m`. Sends `aux = [T̂_h, q̃_s, q̃̇_s, d̂_q]`.
#[derive(Debug, Clone)]
pub struct CdobMaster {
    link: LinkEnd<FeedbackPacket, MasterOutputs>,
    gains: Gains,
    j_f: f64,
    p_scale: f64,
    cdob_on: bool,
    joint: AccelerationJoint,
    cdob: NetworkDisturbanceObserver,
}

impl CdobMaster {
    /// Build a master; errors name `"cdob.g_d"`, ..., `"common.dt"`, ....
    pub fn new(settings: &CdobSettings, common: &Common) -> Result<Self> {
        let (j_f, p_scale) = scales(settings, common)?;
        Ok(Self {
            gains: common.gains,
            j_f,
            p_scale,
            cdob_on: settings.cdob,
            link: LinkEnd::new(common.dt, MasterOutputs::nan()),
            joint: AccelerationJoint::new(
                settings,
                common.master_inertia,
                common.master_vv,
                common.master_vc,
                common.master_torque_limit,
                common.dt,
            )?,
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

impl Controller for CdobMaster {
    type Rx = FeedbackPacket;
    type Tx = ForwardPacket;
    type Outputs = MasterOutputs;

    /// One tick: `y` the encoder reading (non-finite: missing, the last estimate is held),
    /// `packet` a slave packet that arrived this tick, if any (one no fresher than the one
    /// held is ignored; one holding a non-finite value is refused with no change of
    /// state). The torque to apply, within the limit, and the packet to send.
    fn step(&mut self, y: f64, packet: Option<&FeedbackPacket>) -> Result<(f64, ForwardPacket)> {
        self.link.receive(packet, false);
        let g = self.gains;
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
        let acc_p = self.p_scale * (g.k_p * (q - q_s) + g.k_v * (v - v_s));
        // Common mode: the sum of the reaction torques, −T̂_h + T̂_e, driven to zero.
        let acc_f = g.k_f * (t_h - t_e_rx) / self.j_f;
        // Quarry matrix ½[1 1; 1 −1] [inferred split]: the master takes half of each mode,
        // the differential one negated.
        let acc_ref = 0.5 * (acc_f - acc_p);
        // [inferred] The virtual slave runs the slave's half on its own state with the
        // master's current one: the undelayed model response (no environment model).
        let acc_p_v = self.p_scale * (g.k_p * (q - q_v) + g.k_v * (v - v_v));
        self.cdob.drive(0.5 * (acc_f + acc_p_v));
        let torque = self.joint.command(acc_ref, dis)?;
        self.link.out = MasterOutputs {
            q_hat: q,
            qd_hat: v,
            t_h_hat: t_h,
            t_e_recv: t_e_rx,
            // ẍ_m,ref = ½ K_f/J_f (T̂_h − T_fb): the torque the operator is held against,
            // comparable with A1's.
            t_fb: t_e_rx + self.j_f * acc_p / g.k_f,
            torque,
            ..MasterOutputs::nan()
        };
        let out = ForwardPacket {
            seq: self.link.tick,
            sent: self.link.sent(),
            q,
            qd: v,
            aux: [t_h, q_s, v_s, d_q],
            link_up: true,
        };
        self.link.tick += 1;
        Ok((torque, out))
    }

    fn link(&self) -> &LinkEnd<FeedbackPacket, MasterOutputs> {
        &self.link
    }
}

/// The slave of A2: the slave half of the four-channel law.
///
/// `ẍ_s,ref = ½[K_f (T̂_h,rx − T̂_e)/J_f + K_p (q_m,rx − q_s) + K_v (q̇_m,rx − q̇_s)]`,
/// `T̂_e = τ̂_reac,s`. Sends `aux = [ẍ_s,ref, τ̂_dis,s, 0, 0]`.
#[derive(Debug, Clone)]
pub struct CdobSlave {
    link: LinkEnd<ForwardPacket, SlaveOutputs>,
    gains: Gains,
    j_f: f64,
    p_scale: f64,
    joint: AccelerationJoint,
    impulse: f64,
}

impl CdobSlave {
    /// Build a slave; errors name `"cdob.g_d"`, ..., `"common.dt"`, ....
    pub fn new(settings: &CdobSettings, common: &Common) -> Result<Self> {
        let (j_f, p_scale) = scales(settings, common)?;
        Ok(Self {
            gains: common.gains,
            j_f,
            p_scale,
            link: LinkEnd::new(common.dt, SlaveOutputs::nan()),
            joint: AccelerationJoint::new(
                settings,
                common.slave_inertia,
                common.slave_vv,
                common.slave_vc,
                common.slave_torque_limit,
                common.dt,
            )?,
            impulse: 0.0,
        })
    }

    /// The side's velocity, DOB and RTOB.
    pub fn joint(&self) -> &AccelerationJoint {
        &self.joint
    }
}

impl Controller for CdobSlave {
    type Rx = ForwardPacket;
    type Tx = FeedbackPacket;
    type Outputs = SlaveOutputs;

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
        let g = self.gains;
        let (q, v, dis, t_e) = self.joint.observe(y);
        // [inferred] Before the first master sample: hold the position, no operator torque.
        let (q_ref, v_ref, t_h_rx) = self
            .link
            .held
            .map_or((q, 0.0, 0.0), |p| (p.q, p.qd, p.aux[0]));
        // The slave's half of both modes: +½ C_p on the delayed master state, +½ of the
        // force channel with its own T̂_e.
        let acc_p = self.p_scale * (g.k_p * (q_ref - q) + g.k_v * (v_ref - v));
        let acc_f = g.k_f * (t_h_rx - t_e) / self.j_f;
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
        let out = FeedbackPacket {
            seq: self.link.tick,
            sent: self.link.sent(),
            q,
            qd: v,
            t_e,
            torque,
            impulse: self.impulse,
            echo: self.link.held.map(|p| Echo {
                seq: p.seq,
                sent: p.sent,
                q: p.q,
            }),
            aux: [acc_ref, dis, 0.0, 0.0],
            link_up: true,
        };
        self.impulse += torque * self.link.dt;
        self.link.tick += 1;
        Ok((torque, out))
    }

    fn link(&self) -> &LinkEnd<ForwardPacket, SlaveOutputs> {
        &self.link
    }
}

const _: () = assert!(AUX == 4, "the aux layout above assumes four slots");

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::channel::{Channel, ChannelSettings, DelayProcess, LossModel};
    use crate::sim::device::{Device, DeviceSettings};
    use crate::sim::rng::Rng;
    use crate::sim::world::{Intent, Operator, Wall};
    use std::collections::VecDeque;

    const DT: f64 = 1e-3;

    fn field_of<T: core::fmt::Debug>(r: Result<T>) -> String {
        match r {
            Err(Error::Config { field, .. }) => field,
            other => panic!("expected a config error, got {other:?}"),
        }
    }

    // --- pieces -------------------------------------------------------------------------

    #[test]
    fn low_pass_step_response_is_the_backward_euler_geometric_sequence() {
        let g = 25.0;
        let mut lp = LowPass::new(g, DT, 0.0).unwrap();
        for k in 1..=400 {
            let y = lp.step(1.0);
            let exact = 1.0 - (1.0 + g * DT).powi(-k);
            assert!((y - exact).abs() < 1e-14, "k {k}: {y} vs {exact}");
        }
        // 400 ticks = 10 time constants: within 5e-5 of the input.
        assert!((lp.value() - 1.0).abs() < 6e-5);
        assert_eq!(field_of(LowPass::new(0.0, DT, 0.0)), "g");
        assert_eq!(field_of(LowPass::new(1.0, f64::NAN, 0.0)), "dt");
        assert_eq!(field_of(LowPass::new(1.0, DT, f64::INFINITY)), "y0");
    }

    #[test]
    fn pseudo_derivative_of_a_ramp_and_across_missing_readings() {
        let (g, r) = (200.0, 0.3);
        let mut pd = PseudoDerivative::new(g, DT).unwrap();
        let mut gapped = PseudoDerivative::new(g, DT).unwrap();
        let a = 1.0 + g * DT;
        for k in 0..50 {
            let y = r * k as f64 * DT;
            let (q, v) = pd.update(y);
            assert_eq!(q, y);
            // v_k = r (1 − (1 + g dt)^−k): the ramp's slope through the first-order lag.
            let exact = r * (1.0 - a.powi(-k));
            assert!((v - exact).abs() < 1e-13, "k {k}: {v} vs {exact}");
            // Readings 10, 11 and 12 missing: held, then the increment is spread.
            let yg = if (10..13).contains(&k) { f64::NAN } else { y };
            let (qg, vg) = gapped.update(yg);
            if (10..13).contains(&k) {
                assert_eq!(qg, r * 9.0 * DT);
                assert!((vg - r * (1.0 - a.powi(-9))).abs() < 1e-13);
            } else if k == 13 {
                // One filter step with the mean slope: the value tick 10 would have had.
                assert!((vg - r * (1.0 - a.powi(-10))).abs() < 1e-13, "{vg}");
            }
        }
        // Before any valid reading: zero, and the first one sets q without a step.
        let mut p = PseudoDerivative::new(g, DT).unwrap();
        assert_eq!(p.update(f64::NAN), (0.0, 0.0));
        assert_eq!(p.update(0.7), (0.7, 0.0));
        assert_eq!(field_of(PseudoDerivative::new(-1.0, DT)), "g");
    }

    /// The nominal plant `J_n q̈ = τ − d`, one exact tick (the torque held over it).
    fn plant(v: &mut f64, torque: f64, d: f64, j: f64) {
        *v += DT * (torque - d) / j;
    }

    #[test]
    fn dob_recovers_a_constant_disturbance_exactly_in_steady_state() {
        let (j, d) = (5e-3, 0.03);
        let mut dob = DisturbanceObserver::new(25.0, j, DT).unwrap();
        let (mut v, mut torque) = (0.0, 0.0);
        for _ in 0..2000 {
            // τ = J_n·0 + τ̂_dis: the DOB alone holds the joint against d.
            let est = dob.estimate(torque, v, 0.0);
            torque = est;
            plant(&mut v, torque, d, j);
        }
        assert!((dob.value() - d).abs() < 1e-14, "{}", dob.value());
        // A constant disturbance leaves the DOB-controlled joint a constant velocity
        // error (type 0 in velocity: the position loop's job), −d/(J_n g) continuous,
        // −d(1 + g dt)/(J_n g) with backward Euler.
        let v_inf = -d * (1.0 + 25.0 * DT) / (j * 25.0);
        assert!((v - v_inf).abs() < 1e-12 * v_inf.abs(), "{v} vs {v_inf}");
        assert_eq!(field_of(DisturbanceObserver::new(25.0, 0.0, DT)), "j_n");
    }

    #[test]
    fn rtob_removes_the_modelled_friction_and_returns_the_external_torque() {
        // A joint at constant velocity against an external torque and its own friction,
        // modelled exactly: the RTOB returns the external torque alone, the DOB the sum.
        let (j, vv, vc, eps) = (4e-3, -1.2e-3, 0.8e-3, 1e-3);
        let (v, t_ext) = (0.2, 0.05);
        let t_f = friction(vv, vc, v, eps);
        let mut rtob = DisturbanceObserver::new(50.0, j, DT).unwrap();
        let mut dob = DisturbanceObserver::new(25.0, j, DT).unwrap();
        for _ in 0..3000 {
            rtob.estimate(t_ext + t_f, v, t_f);
            dob.estimate(t_ext + t_f, v, 0.0);
        }
        assert!((rtob.value() - t_ext).abs() < 1e-13, "{}", rtob.value());
        assert!((dob.value() - (t_ext + t_f)).abs() < 1e-13);
    }

    #[test]
    fn cdob_removes_a_constant_lag_exactly_in_steady_state() {
        // A virtual slave at constant velocity r; the received state is it D ticks late.
        // d = r·D·dt, so q̃ → q_v: the delay is gone at low frequency.
        let (r, lag) = (0.4, 80_u32);
        let mut ob = NetworkDisturbanceObserver::new(25.0, DT).unwrap();
        ob.advance(0.1);
        ob.drive(r / DT);
        ob.advance(0.1);
        ob.drive(0.0);
        let mut last = (0.0, 0.0, 0.0, 0.0);
        for _ in 0..1000 {
            let (q_v, v_v) = ob.advance(0.0);
            last = ob.correct(q_v - r * f64::from(lag) * DT, v_v);
            assert_eq!(v_v, r);
        }
        let (q_v, _) = ob.state();
        let (q_t, v_t, d_q, d_v) = last;
        assert!((d_q - r * f64::from(lag) * DT).abs() < 1e-12, "{d_q}");
        assert!((q_t - q_v).abs() < 1e-12);
        assert!(d_v.abs() < 1e-15 && (v_t - r).abs() < 1e-15);
    }

    /// A networked PD loop: controller here, double integrator `ẍ = u` behind a forward
    /// delay of `t1` ticks, its state back after `t2`; with the CDOB the controller acts
    /// on `x̃`. Returns the worst deviation of `x(t)` from the undelayed loop's response
    /// delayed by `t1`, and the final `x`.
    fn networked_step(cdob: Option<f64>, t1: usize, t2: usize) -> (f64, f64) {
        let (k_p, k_v) = (100.0, 20.0);
        let mut ob = NetworkDisturbanceObserver::new(cdob.unwrap_or(1.0), DT).unwrap();
        let mut fwd: VecDeque<f64> = VecDeque::from(vec![0.0; t1]);
        let mut back: VecDeque<(f64, f64)> = VecDeque::from(vec![(0.0, 0.0); t2]);
        let (mut x, mut v, mut xi, mut vi) = (0.0, 0.0, 0.0, 0.0);
        let mut ideal = Vec::new();
        let mut worst = 0.0_f64;
        for k in 0..3000 {
            let (q_rx, v_rx) = back.front().copied().unwrap();
            ob.advance(0.0);
            let (qt, vt) = match cdob {
                Some(_) => {
                    let (a, b, _, _) = ob.correct(q_rx, v_rx);
                    (a, b)
                }
                None => (q_rx, v_rx),
            };
            let u = k_p * (1.0 - qt) - k_v * vt;
            ob.drive(u);
            fwd.push_back(u);
            v += DT * fwd.pop_front().unwrap();
            x += DT * v;
            back.push_back((x, v));
            back.pop_front();
            // The same loop with no delay, the reference.
            vi += DT * (k_p * (1.0 - xi) - k_v * vi);
            xi += DT * vi;
            ideal.push(xi);
            let reference = if k >= t1 { ideal[k - t1] } else { 0.0 };
            worst = worst.max((x - reference).abs());
        }
        (worst, x)
    }

    #[test]
    fn cdob_takes_the_delay_out_of_a_networked_loop() {
        // 50 + 50 ms around a 10 rad/s loop: unstable as it is.
        let (dev, x) = networked_step(None, 50, 50);
        assert!(dev > 1e3 && x.abs() > 1e3, "{dev} {x}");
        // With the CDOB at the printed-inferred 25 rad/s: stable, settled, close to the
        // undelayed response (BASELINES' Y/R with Q = 25/(s+25)).
        let (dev, x) = networked_step(Some(25.0), 50, 50);
        assert!(dev < 0.16 && (x - 1.0).abs() < 0.02, "{dev} {x}");
        // As Q → 1 the delay leaves the characteristic equation: Y/R → C G e^{−sT}/(1+C G).
        let (dev, _) = networked_step(Some(1000.0), 50, 50);
        assert!(dev < 4e-3, "{dev}");
        let (dev, _) = networked_step(Some(1e5), 50, 50);
        assert!(dev < 1e-4, "{dev}");
    }

    // --- settings -----------------------------------------------------------------------

    #[test]
    fn settings_errors_name_their_fields() {
        let ok = CdobSettings::paper();
        assert!(ok.validate("a2").is_ok());
        type Edit = fn(&mut CdobSettings);
        let cases: [(Edit, &str); 7] = [
            (|s| s.g_d = 0.0, "a2.g_d"),
            (|s| s.g_reac = -1.0, "a2.g_reac"),
            (|s| s.g_c = f64::NAN, "a2.g_c"),
            (|s| s.g_v = f64::INFINITY, "a2.g_v"),
            (|s| s.friction_eps = 0.0, "a2.friction_eps"),
            (|s| s.j_f = Some(0.0), "a2.j_f"),
            (|s| s.j_f = Some(f64::NAN), "a2.j_f"),
        ];
        for (set, name) in cases {
            let mut s = ok;
            set(&mut s);
            assert_eq!(field_of(s.validate("a2")), name);
            assert_eq!(
                field_of(CdobMaster::new(&s, &Common::paper())),
                name.replace("a2", "cdob")
            );
            assert_eq!(
                field_of(CdobSlave::new(&s, &Common::paper())),
                name.replace("a2", "cdob")
            );
        }
        let mut c = Common::paper();
        c.dt = 0.0;
        assert_eq!(field_of(CdobMaster::new(&ok, &c)), "common.dt");
        let mut c = Common::paper();
        c.slave_torque_limit = -0.5;
        assert_eq!(
            field_of(CdobSlave::new(&ok, &c)),
            "common.slave_torque_limit"
        );
        let mut c = Common::paper();
        c.gains.k_f = 0.0;
        assert_eq!(field_of(CdobMaster::new(&ok, &c)), "common.gains.k_f");
    }

    // --- master and slave ---------------------------------------------------------------

    fn fb(seq: u64, q: f64, qd: f64, t_e: f64) -> FeedbackPacket {
        FeedbackPacket {
            seq,
            sent: seq as f64 * DT,
            q,
            qd,
            t_e,
            torque: 0.0,
            impulse: 0.0,
            echo: None,
            aux: [0.0; AUX],
            link_up: true,
        }
    }

    fn fwd(seq: u64, q: f64, qd: f64, t_h: f64) -> ForwardPacket {
        ForwardPacket {
            seq,
            sent: seq as f64 * DT,
            q,
            qd,
            aux: [t_h, 0.0, 0.0, 0.0],
            link_up: true,
        }
    }

    #[test]
    fn master_at_rest_renders_the_received_torque_through_the_force_channel() {
        let c = Common::paper();
        let mut m = CdobMaster::new(&CdobSettings::paper(), &c).unwrap();
        let (t0, p0) = m.step(0.0, Some(&fb(0, 0.0, 0.0, 0.02))).unwrap();
        // At rest, T̂_h = 0, no position error: τ = J_m·½·K_f(0 − T̂_e)/J_f = −0.4 T̂_e.
        assert!((t0 - (-0.4 * 0.02)).abs() < 1e-15, "{t0}");
        let o = *m.outputs();
        assert_eq!((o.t_e_recv, o.t_fb, o.t_h_hat), (0.02, 0.02, 0.0));
        assert!(o.m_hat.is_nan() && o.tau_hat.is_nan() && o.sigma.is_nan());
        assert_eq!((p0.seq, p0.sent, p0.q, p0.qd), (0, 0.0, 0.0, 0.0));
        assert_eq!(p0.aux, [0.0, 0.0, 0.0, 0.0]);
        // A stale packet changes nothing; a fresher one is taken.
        m.step(0.0, Some(&fb(0, 0.0, 0.0, 0.4))).unwrap();
        assert_eq!(m.outputs().t_e_recv, 0.02);
        let (_, p2) = m.step(0.0, Some(&fb(5, 0.0, 0.0, 0.03))).unwrap();
        assert_eq!(m.held().map(|p| p.seq), Some(5));
        assert_eq!((p2.seq, p2.sent), (2, 2.0 * DT));
        assert_eq!(m.tick(), 3);
    }

    #[test]
    fn master_feels_the_operator_through_its_rtob() {
        // The master held still by its DOB against a constant operator torque T_h:
        // T̂_h = −τ̂_reac → T_h (no friction at rest), and the law asks ½K_f T̂_h/J_f.
        let c = Common {
            master_vv: 0.0,
            master_vc: 0.0,
            ..Common::paper()
        };
        let mut m = CdobMaster::new(&CdobSettings::paper(), &c).unwrap();
        let t_h = 0.04;
        let mut torque = 0.0;
        let mut v = 0.0_f64;
        let mut q = 0.0_f64;
        for k in 0..3000 {
            let (t, _) = m.step(q, Some(&fb(k, q, v, 0.0))).unwrap();
            torque = t;
            // The true master: M q̈ = T_m + T_h (no friction here).
            v += DT * (torque + t_h) / 5e-3;
            q += DT * v;
        }
        let o = *m.outputs();
        // The sum of reaction torques goes to zero only through the slave; alone, the
        // master accelerates at ½ K_f T̂_h / J_f = 3.2 rad/s² with T̂_h = T_h.
        assert!((o.t_h_hat - t_h).abs() < 2e-3 * t_h, "{}", o.t_h_hat);
        let acc = (torque + t_h) / 5e-3;
        assert!((acc - 0.5 * 0.8 * t_h / 5e-3).abs() < 0.02, "{acc}");
    }

    #[test]
    fn slave_law_echo_impulse_and_limit() {
        let c = Common::paper();
        let mut s = CdobSlave::new(&CdobSettings::paper(), &c).unwrap();
        let (t0, p0) = s.step(0.0, None).unwrap();
        assert_eq!(t0, 0.0);
        assert!(p0.echo.is_none());
        assert!(s.outputs().q_ref.is_nan());
        // At rest: ẍ_ref = ½[K_f T̂_h,rx/J_f + K_p e + K_v ė], τ = J_s ẍ_ref + τ̂_dis.
        let (t1, p1) = s.step(0.0, Some(&fwd(0, 0.01, 0.02, 0.05))).unwrap();
        let acc = 0.5 * (0.8 * 0.05 / 5e-3 + 0.5 * 0.01 + 5.0 * 0.02);
        assert!((p1.aux[0] - acc).abs() < 1e-12);
        assert!((t1 - (4e-3 * acc + p1.aux[1])).abs() < 1e-15);
        assert_eq!(p1.echo.map(|e| (e.seq, e.q)), Some((0, 0.01)));
        assert_eq!(p1.impulse, 0.0);
        let (t2, p2) = s.step(0.0, Some(&fwd(1, 0.0, 0.0, 100.0))).unwrap();
        assert_eq!(t2, 0.5);
        assert!((p2.impulse - (t0 + t1) * DT).abs() < 1e-18);
        // Older packet ignored; the echo stays the freshest.
        let (_, p3) = s.step(0.0, Some(&fwd(0, 0.3, 0.0, 0.0))).unwrap();
        assert_eq!(p3.echo.map(|e| e.seq), Some(1));
        assert_eq!(p3.seq, 3);
    }

    #[test]
    fn missing_readings_and_bad_packets() {
        let c = Common::paper();
        let mut s = CdobSlave::new(&CdobSettings::paper(), &c).unwrap();
        let mut m = CdobMaster::new(&CdobSettings::paper(), &c).unwrap();
        for k in 0..20 {
            let y = if k % 3 == 0 {
                f64::NAN
            } else {
                1e-3 * k as f64
            };
            let (ts, _) = s.step(y, Some(&fwd(k, 0.05, 0.1, 0.02))).unwrap();
            let (tm, _) = m.step(y, Some(&fb(k, 0.0, 0.0, 0.01))).unwrap();
            assert!(ts.is_finite() && tm.is_finite());
        }
        // A NaN reading holds the estimate.
        let q = s.outputs().q_hat;
        s.step(f64::NAN, None).unwrap();
        assert_eq!(s.outputs().q_hat, q);
        let tick = s.tick();
        s.step(0.0, Some(&fwd(99, 0.0, 0.0, f64::NAN))).unwrap();
        // Dropped as if lost: the tick runs on the packet held.
        assert_eq!(s.rejected(), 1);
        assert_eq!(s.tick(), tick + 1);
        assert!(s.held().is_some_and(|p| p.seq == 19));
        let tick = m.tick();
        m.step(0.0, Some(&fb(99, f64::INFINITY, 0.0, 0.0))).unwrap();
        assert_eq!(m.rejected(), 1);
        assert_eq!(m.tick(), tick + 1);
        assert!(m.held().is_some_and(|p| p.seq == 19));
    }

    // --- closed loop --------------------------------------------------------------------

    /// A closed-loop run on the paper's plant: Phantom joints (true `M = 5e-3`,
    /// `v_v = −1.5e-3`, `v_c = 1e-3`, 4.2e-4 rad encoder, 0.5 N·m), the operator
    /// `K_h = 0.5`, `B_h = 0.02` on the Fig. 4 intent (0 → 0.45 rad three times), a wall at
    /// `wall` of stiffness `k_e`, and the simulation's own channel, in `system.rs`'s order.
    struct Trial {
        settings: CdobSettings,
        common: Common,
        delay: DelayProcess,
        k_e: f64,
        wall: f64,
        seconds: f64,
    }

    impl Trial {
        fn paper(delay: DelayProcess) -> Self {
            Self {
                settings: CdobSettings::paper(),
                common: Common::paper(),
                delay,
                k_e: 1.0,
                wall: 0.25,
                seconds: 18.0,
            }
        }
    }

    #[derive(Debug, Default)]
    struct Measured {
        /// |q_s − q_m,rx| in free motion (slave and the master sample it holds both short
        /// of the wall), max and mean, rad.
        free_max: f64,
        free_mean: f64,
        /// Fraction of ticks in contact.
        contact: f64,
        /// |T_h − T_e| in contact, mean and max, N·m.
        force_mean: f64,
        force_max: f64,
        /// Σ T̂_e / Σ T_e over contact (the estimate's scale).
        te_scale: f64,
        /// Mean |T̂_h − T_h|, N·m.
        th_err: f64,
        /// Deepest penetration, rad.
        depth: f64,
        /// Largest |q| of either joint, rad.
        q_max: f64,
        /// Total variation of both torques, N·m.
        tv: f64,
        /// Fraction of ticks with a torque at its limit.
        saturated: f64,
    }

    fn simulate(t: &Trial) -> Measured {
        let ch = ChannelSettings {
            delay: t.delay.clone(),
            loss: LossModel::None,
            duplicate: 0.0,
            outages: Vec::new(),
            corrupt: 0.0,
        };
        let mut rng = Rng::new(7, 0);
        let mut forward: Channel<ForwardPacket> =
            Channel::new(&ch, DT, rng.fork(1), "forward").unwrap();
        let mut feedback: Channel<FeedbackPacket> =
            Channel::new(&ch, DT, rng.fork(2), "feedback").unwrap();
        let mut md = Device::new(DeviceSettings::phantom(), rng.fork(3), "m").unwrap();
        let mut sd = Device::new(DeviceSettings::phantom(), rng.fork(4), "s").unwrap();
        let op = Operator {
            k_h: 0.5,
            b_h: 0.02,
            intent: Intent::fig4(),
        };
        let wall = Wall {
            position: t.wall,
            k_e: t.k_e,
            b_e: 0.0,
        };
        let mut master = CdobMaster::new(&t.settings, &t.common).unwrap();
        let mut slave = CdobSlave::new(&t.settings, &t.common).unwrap();
        let n = (t.seconds / DT).round() as u64;
        let mut m = Measured::default();
        let (mut n_free, mut n_contact, mut sum_te_hat, mut sum_te) = (0, 0, 0.0, 0.0);
        let (mut prev_m, mut prev_s) = (0.0_f64, 0.0_f64);
        for k in 0..n {
            let time = k as f64 * DT;
            let (q_m, qd_m, q_s, qd_s) = (md.q(), md.qd(), sd.q(), sd.qd());
            let (y_m, y_s) = (md.measure(), sd.measure());
            let fb_in = feedback.receive(k);
            let (t_m, p) = master.step(y_m, fb_in.as_ref()).unwrap();
            forward.send(k, p);
            let fwd_in = forward.receive(k);
            let (t_s, p) = slave.step(y_s, fwd_in.as_ref()).unwrap();
            feedback.send(k, p);
            let t_h = op.torque(time, q_m, qd_m);
            let t_e = wall.torque(q_s, qd_s);
            md.step(time, DT, t_m, |ts, q, qd| op.torque(ts, q, qd));
            sd.step(time, DT, t_s, |_, q, qd| -wall.torque(q, qd));

            let q_m_rx = slave.outputs().q_ref;
            if q_s < t.wall && q_m_rx < t.wall {
                let e = (q_s - q_m_rx).abs();
                m.free_max = m.free_max.max(e);
                m.free_mean += e;
                n_free += 1;
            }
            if wall.in_contact(q_s) {
                let e = (t_h - t_e).abs();
                m.force_mean += e;
                m.force_max = m.force_max.max(e);
                sum_te += t_e;
                sum_te_hat += slave.outputs().t_e_hat;
                n_contact += 1;
            }
            m.th_err += (master.outputs().t_h_hat - t_h).abs();
            m.depth = m.depth.max(q_s - t.wall);
            m.q_max = m.q_max.max(q_m.abs()).max(q_s.abs());
            m.tv += (t_m - prev_m).abs() + (t_s - prev_s).abs();
            if t_m.abs() >= t.common.master_torque_limit || t_s.abs() >= t.common.slave_torque_limit
            {
                m.saturated += 1.0;
            }
            (prev_m, prev_s) = (t_m, t_s);
        }
        m.free_mean /= f64::from(n_free.max(1));
        m.force_mean /= f64::from(n_contact.max(1));
        m.contact = f64::from(n_contact) / n as f64;
        m.te_scale = sum_te_hat / sum_te;
        m.th_err /= n as f64;
        m.saturated /= n as f64;
        m
    }

    fn delay(name: &str) -> DelayProcess {
        match name {
            "c50" => DelayProcess::Constant { delay: 0.05 },
            "c120" => DelayProcess::Constant { delay: 0.12 },
            "paper" => DelayProcess::Uniform {
                low: 0.04,
                high: 0.2,
            },
            _ => DelayProcess::Constant { delay: 0.0 },
        }
    }

    #[test]
    fn without_delay_it_tracks_free_motion() {
        let mut t = Trial::paper(delay("none"));
        t.wall = 10.0;
        let m = simulate(&t);
        // Measured 0.040 / 0.012 rad: the master's DOB lets the operator's torque through
        // above g_d, so the master runs ahead, and K_p/K_v = 0.1 s⁻¹ closes the gap slowly.
        assert!(m.free_max < 0.045 && m.free_mean < 0.013, "{m:?}");
        assert!(m.saturated == 0.0 && m.tv < 70.0, "{m:?}");
        // T̂_h from the RTOB, mean error measured 3.4e-3 N·m.
        assert!(m.th_err < 4e-3, "{m:?}");
    }

    #[test]
    fn without_delay_it_is_stable_against_the_wall() {
        let m = simulate(&Trial::paper(delay("none")));
        // Contact about 61 % of the time (the Fig. 4 windows); measured: penetration
        // 0.055 rad, |T_h − T_e| 4.7e-3 N·m on average, no saturation.
        assert!((0.55..0.65).contains(&m.contact), "{m:?}");
        assert!(
            m.q_max < 0.42 && m.depth < 0.06 && m.saturated == 0.0,
            "{m:?}"
        );
        assert!(m.force_mean < 5.5e-3 && m.force_max < 0.06, "{m:?}");
        // The RTOB's scale in contact: the 20 %-low model leaves it within 1 % here.
        assert!((m.te_scale - 1.0).abs() < 0.02, "{m:?}");
        // Stiffer walls stay stable too: the slave's DOB takes the wall as a disturbance.
        let mut t = Trial::paper(delay("paper"));
        t.k_e = 50.0;
        let m = simulate(&t);
        assert!(
            m.q_max < 0.43 && m.depth < 0.008 && m.saturated == 0.0,
            "{m:?}"
        );
    }

    #[test]
    fn delay_degrades_force_tracking_and_the_paper_channel_stays_stable() {
        let none = simulate(&Trial::paper(delay("none")));
        let c120 = simulate(&Trial::paper(delay("c120")));
        let paper = simulate(&Trial::paper(delay("paper")));
        // Measured 4.7e-3 → 1.19e-2 N·m at 120 ms each way, 7.1e-3 on U[0.04, 0.2].
        assert!(c120.force_mean > 2.2 * none.force_mean, "{c120:?}");
        assert!(paper.force_mean > 1.3 * none.force_mean, "{paper:?}");
        for m in [&c120, &paper] {
            assert!(m.q_max < 0.45 && m.saturated == 0.0, "{m:?}");
            assert!(m.free_max < 0.14, "{m:?}");
        }
    }

    #[test]
    fn cdob_restores_free_motion_tracking_under_delay_with_stiff_position_gains() {
        // Ohnishi-like gains (30 rad/s) over 120 ms each way, in free space: the plain
        // four-channel law oscillates; with the CDOB the master closes on the virtual slave.
        let mut t = Trial::paper(delay("c120"));
        t.common.gains.k_p = 900.0;
        t.common.gains.k_v = 60.0;
        t.wall = 10.0;
        let with = simulate(&t);
        t.settings.cdob = false;
        let without = simulate(&t);
        // Measured 0.0095 vs 0.56 rad.
        assert!(with.free_max < 0.012, "{with:?}");
        assert!(without.free_max > 0.4, "{without:?}");
        // At the printed gains the loop is too slow (5 rad/s) for the delay to matter, and
        // the CDOB changes little: measured 0.0475 vs 0.0398 rad on the paper's channel.
        let mut t = Trial::paper(delay("paper"));
        let with = simulate(&t);
        t.settings.cdob = false;
        let without = simulate(&t);
        assert!(
            (with.free_mean - without.free_mean).abs() < 0.015,
            "{with:?} {without:?}"
        );
    }

    #[test]
    fn cdob_costs_force_tracking_in_contact() {
        // The virtual slave knows no wall: in contact the master's position channel closes
        // on a slave that is not blocked, and only the delayed force holds the operator.
        let mut t = Trial::paper(delay("c120"));
        t.common.gains.k_p = 100.0;
        t.common.gains.k_v = 20.0;
        let with = simulate(&t);
        t.settings.cdob = false;
        let without = simulate(&t);
        // Measured 0.058 vs 0.0096 N·m.
        assert!(
            with.force_mean > 4.0 * without.force_mean,
            "{with:?} {without:?}"
        );
    }

    #[test]
    fn torque_dimension_gains_track_tightly_but_break_under_delay() {
        // K_p, K_v read as A1's torque gains: a 1000 rad/s differential velocity loop.
        let mut t = Trial::paper(delay("none"));
        t.settings.gain_dimension = GainDimension::Torque;
        let m = simulate(&t);
        // Measured: free motion within 1.8e-3 rad, but each encoder count kicks the
        // torque by ~0.2 N·m (total variation 2.7e3 N·m in 18 s).
        assert!(m.free_max < 2.5e-3 && m.tv > 2000.0, "{m:?}");
        // On the paper's channel: a limit cycle at the torque limit (measured 86 % of the
        // ticks saturated, |q| up to 4.4 rad).
        let mut t = Trial::paper(delay("paper"));
        t.settings.gain_dimension = GainDimension::Torque;
        let m = simulate(&t);
        assert!(m.saturated > 0.7 && m.q_max > 2.0, "{m:?}");
    }
}
