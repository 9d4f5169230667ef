//! A3: RBF neural-network adaptive control (`../shared/BASELINES.md` §A3), after Lewis,
//! Liu and Yesildirek, "Neural net robot controller with guaranteed tracking
//! performance", IEEE TNN 6(3), 1995, in its widely copied textbook form, on both sides of
//! the teleoperator (the paper's reference \[27\] applies it to delayed teleoperation; that
//! source is not pinned).
//!
//! Per side, with a reference `(q_d, q̇_d, q̈_d)` and `e = q_d − q`:
//!
//! * `r = ė + Λe`, `q̇_r = q̇_d + Λe`, `q̈_r = q̈_d + Λė` (Lewis 1995, (2.9) and (2.11));
//! * regressor `z = [e, ė, q_d, q̇_d, q̈_d]`, seven Gaussian units
//!   `h_j = exp(−‖z − c_j‖² / b²)` ([`gaussians`]);
//! * `τ = D_d q̈_r + C_d q̇_r + G_d cos q + Ŵᵀh + K_v r + γ_N sgn(r)` ([`LewisLaw`]): a
//!   nominal model *\[inferred form\]*, the network for the residual, the filtered-error
//!   feedback and the robust term `(ε_N + b_d) sgn(r)`;
//! * `Ŵ̇ = Γ h r − κ Γ |r| Ŵ` (the e-modification, Lewis 1995 (3.21)), forward Euler at the
//!   tick, `Ŵ(0) = 0`.
//!
//! The sides ([`RbfnnMaster`], [`RbfnnSlave`]):
//!
//! * the **slave** tracks the freshest master position received, `q_d = q̂_m(t − t1)`,
//!   held between packets; `q̇_d`, `q̈_d` are filtered differences of it *\[inferred\]*;
//! * the **master** reflects the slave's delayed environment-torque estimate through an
//!   admittance reference *\[inferred\]*: `M q̈_d = T̂_h − K_f T̂_e,recv − B_a q̇_d`, `M` the
//!   master's model inertia, `K_f` the force gain printed for A1 and A2, `T̂_h` estimated; the law makes
//!   the master follow `q_d`, so the operator feels the device's own inertia pushed by
//!   `K_f T̂_e`;
//! * `T̂_h` (master) and `T̂_e` (slave) come from a first-order external-torque observer on
//!   the side's model ([`ExternalTorqueObserver`]) *\[inferred\]*: A3 prints no force
//!   estimator, and direct force reflection needs one;
//! * velocities are filtered differences of the encoder ([`DirtyDerivative`]).
//!
//! What the printed values do on a Phantom joint (`docs/baselines/rbfnn.md`): `D_d = 1.8`
//! is 360 times the joint's inertia, `G_d cos q ≈ 19.6 N·m` 39 times its torque limit, and
//! `K_v·dt/M = 10` (an explicit velocity loop is stable below 2), so the torque sits at its
//! limit almost every tick and the loop is a relay; the filtered-error feedback balances
//! `G_d` only with each side `G_d/(K_v Λ) ≈ 0.078 rad` ahead of its reference. With the
//! printed centres and width the network's units are nearly zero whenever `|ė|` exceeds
//! a few tenths of a rad/s, so `Ŵ` hardly moves.
//!
//! Packets' `aux` (both directions): `[q_d, r, Ŵᵀh, ‖Ŵ‖₂]`, the side's reference
//! position, filtered error, network output (weights before this tick's update) and
//! weight norm (after it). Nothing allocates per tick.

use crate::control::baselines::Common;
use crate::control::link::{Controller, LinkEnd};
use crate::control::master::MasterOutputs;
use crate::control::packet::{Echo, FeedbackPacket, ForwardPacket, Receipt};
use crate::control::slave::SlaveOutputs;
use crate::control::{clamp_torque, friction};
use crate::{validate, Error, Result};

/// Inputs of the network: `z = [e, ė, q_d, q̇_d, q̈_d]`.
pub const INPUTS: usize = 5;

/// Gaussian units of the network.
pub const UNITS: usize = 7;

/// The printed centres `E = 0.1·[−1.5 −1 −0.5 0 0.5 1 1.5]`, the same in each of the five
/// rows: `PAPER_CENTRES[i][j]` is input `i` of unit `j`.
pub const PAPER_CENTRES: [[f64; UNITS]; INPUTS] = [PAPER_ROW; INPUTS];

// 0.1 × [−1.5 −1 −0.5 0 0.5 1 1.5], written so that each entry is the product `0.1 * v`
// rounded as the twin computes it (the ±1 and 0 products are exact).
const PAPER_ROW: [f64; UNITS] = [0.1 * -1.5, -0.1, 0.1 * -0.5, 0.0, 0.1 * 0.5, 0.1, 0.1 * 1.5];

/// Settings of A3, the same on both sides (the paper prints master and slave alike).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields)
)]
pub struct RbfnnSettings {
    /// `Λ` of `r = ė + Λe`, 1/s (`> 0`). Printed: 5.
    #[cfg_attr(feature = "serde", serde(rename = "lambda_"))]
    pub lambda: f64,
    /// `K_v`, N·m·s/rad (`≥ 0`). Printed: 50 (`k_mv = k_sv`).
    pub k_v: f64,
    /// `γ_N = ε_N + b_d`, the robust term's gain, N·m (`≥ 0`). Printed: 0.3.
    pub gamma_n: f64,
    /// `Γ` (the adaptation gain `Γ·I`, `≥ 0`). Printed: 2.5.
    pub gamma: f64,
    /// `κ`, the e-modification gain (`≥ 0`). Printed: 0.01 (`k_m = k_s`).
    pub kappa: f64,
    /// `b`, the Gaussians' width (`> 0`). Printed: 0.2 (`b_md = b_sd`, read as the width).
    pub width: f64,
    /// `E`: `centres[i][j]` is input `i` of unit `j` (finite). Printed: [`PAPER_CENTRES`].
    pub centres: [[f64; UNITS]; INPUTS],
    /// `D_d`, the nominal model's inertia multiplying `q̈_r` (finite). Printed: 1.8.
    pub d_d: f64,
    /// `C_d`, the nominal model's Coriolis term multiplying `q̇_r` (finite). Printed: 0.
    pub c_d: f64,
    /// `G_d`, the nominal model's gravity, entering as `G_d cos q` *\[inferred: the
    /// textbook's one-link `m g l cos q`\]* (finite). Printed: 19.6.
    pub g_d: f64,
    /// Cut-off of the filtered difference that gives `q̂̇` from the encoder, rad/s (`> 0`).
    /// *\[inferred\]*: 200.
    pub velocity_cutoff: f64,
    /// Cut-off of the filtered differences that give the slave's `q̇_d`, `q̈_d` from the
    /// held master position, rad/s (`> 0`). *\[inferred\]*: 200.
    pub reference_cutoff: f64,
    /// Cut-off `g` of the external-torque observers (`T̂_h`, `T̂_e`), rad/s (`> 0`).
    /// *\[inferred\]*: 200.
    pub observer_cutoff: f64,
    /// Smoothing velocity of the sign in the observers' model friction, rad/s (`> 0`).
    /// *\[inferred\]*: `1e-3`, the IEAOB's.
    pub friction_eps: f64,
    /// Damping `B_a` of the master's admittance, N·m·s/rad (`≥ 0`). *\[inferred\]*: 0.
    pub admittance_damping: f64,
}

impl RbfnnSettings {
    /// The printed values (section IV.A, A3) and the inferred defaults.
    pub fn paper() -> Self {
        Self {
            lambda: 5.0,
            k_v: 50.0,
            gamma_n: 0.3,
            gamma: 2.5,
            kappa: 0.01,
            width: 0.2,
            centres: PAPER_CENTRES,
            d_d: 1.8,
            c_d: 0.0,
            g_d: 19.6,
            velocity_cutoff: 200.0,
            reference_cutoff: 200.0,
            observer_cutoff: 200.0,
            friction_eps: 1e-3,
            admittance_damping: 0.0,
        }
    }

    /// Check every value; errors name `"{prefix}.lambda_"` (the key in a scenario file: `lambda` is a Python keyword), `"{prefix}.centres[i][j]"`, ...
    pub fn validate(&self, prefix: &str) -> Result<()> {
        validate::positive(&format!("{prefix}.lambda_"), self.lambda)?;
        for (name, v) in [
            ("k_v", self.k_v),
            ("gamma_n", self.gamma_n),
            ("gamma", self.gamma),
            ("kappa", self.kappa),
        ] {
            validate::nonnegative(&format!("{prefix}.{name}"), v)?;
        }
        validate::positive(&format!("{prefix}.width"), self.width)?;
        for (i, row) in self.centres.iter().enumerate() {
            for (j, &c) in row.iter().enumerate() {
                validate::finite(&format!("{prefix}.centres[{i}][{j}]"), c)?;
            }
        }
        for (name, v) in [("d_d", self.d_d), ("c_d", self.c_d), ("g_d", self.g_d)] {
            validate::finite(&format!("{prefix}.{name}"), v)?;
        }
        for (name, v) in [
            ("velocity_cutoff", self.velocity_cutoff),
            ("reference_cutoff", self.reference_cutoff),
            ("observer_cutoff", self.observer_cutoff),
            ("friction_eps", self.friction_eps),
        ] {
            validate::positive(&format!("{prefix}.{name}"), v)?;
        }
        validate::nonnegative(
            &format!("{prefix}.admittance_damping"),
            self.admittance_damping,
        )
    }
}

/// The sign of the robust term: `1`, `−1`, and `0` at `0` (and for NaN), as the textbook's
/// MATLAB `sign` (Rust's `f64::signum` gives `1` at `+0`, which would switch at rest).
pub fn sgn(x: f64) -> f64 {
    if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// The hidden layer `h_j = exp(−‖z − c_j‖² / b²)`, `c_j` column `j` of `centres`.
pub fn gaussians(z: &[f64; INPUTS], centres: &[[f64; UNITS]; INPUTS], width: f64) -> [f64; UNITS] {
    let b2 = width * width;
    let mut h = [0.0; UNITS];
    for (j, hj) in h.iter_mut().enumerate() {
        let mut s = 0.0;
        for (zi, row) in z.iter().zip(centres.iter()) {
            let d = zi - row[j];
            s += d * d;
        }
        *hj = (-s / b2).exp();
    }
    h
}

/// A filtered difference: `s/(τs + 1)` discretised by backward Euler,
/// `v_k = (τ v_{k−1} + x_k − x_{k−1}) / (τ + dt)`, `τ = 1/cutoff`.
///
/// It differentiates below the cut-off and passes the encoder's quantum only smoothed:
/// one count of `4.2·10⁻⁴ rad` moves the estimate by `4.2·10⁻⁴/(τ + dt)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DirtyDerivative {
    tau: f64,
    dt: f64,
    prev: f64,
    value: f64,
}

impl DirtyDerivative {
    /// A differentiator with the given cut-off, rad/s, at tick `dt`, s, at rest at 0.
    /// Unchecked: the settings that feed it are validated by their owner.
    pub fn new(cutoff: f64, dt: f64) -> Self {
        Self {
            tau: 1.0 / cutoff,
            dt,
            prev: 0.0,
            value: 0.0,
        }
    }

    /// Start from `x` at rest (no spike from the jump to the first sample).
    pub fn reset(&mut self, x: f64) {
        self.prev = x;
        self.value = 0.0;
    }

    /// Take this tick's sample and return the derivative estimate.
    pub fn update(&mut self, x: f64) -> f64 {
        self.value = (self.tau * self.value + (x - self.prev)) / (self.tau + self.dt);
        self.prev = x;
        self.value
    }

    /// The last estimate.
    pub fn value(&self) -> f64 {
        self.value
    }
}

/// A first-order observer of the external torque on a joint whose model is
/// `M q̈ + T_f(q̇) = T + d`: `d̂ = g/(s+g)·(M q̈ + T_f − T)`.
///
/// Realised without differentiating the velocity: `y = g/(s+g)·(T − T_f + g M q̇)` by
/// backward Euler, `d̂ = g M q̇ − y`. A constant `d` at constant velocity, and a constant
/// `d` under constant acceleration, are recovered exactly in the discrete steady state.
/// `d` is `T_h` on the master and `−T_e` on the slave (DESIGN §2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExternalTorqueObserver {
    g: f64,
    m: f64,
    vv: f64,
    vc: f64,
    eps: f64,
    dt: f64,
    y: f64,
    estimate: f64,
}

impl ExternalTorqueObserver {
    /// An observer with cut-off `g`, rad/s, on the model `(m, v_v, v_c)` with the friction
    /// sign smoothed by `eps`, at tick `dt`, starting from `d̂ = 0` at rest. Unchecked: the
    /// settings that feed it are validated by their owner.
    pub fn new(g: f64, m: f64, vv: f64, vc: f64, eps: f64, dt: f64) -> Self {
        Self {
            g,
            m,
            vv,
            vc,
            eps,
            dt,
            y: 0.0,
            estimate: 0.0,
        }
    }

    /// One tick: `qd` this tick's velocity, `torque` the torque applied over the tick that
    /// led to it. Returns `d̂`, N·m.
    pub fn update(&mut self, qd: f64, torque: f64) -> f64 {
        let gm = self.g * self.m;
        let u = torque - friction(self.vv, self.vc, qd, self.eps) + gm * qd;
        self.y = (self.y + self.g * self.dt * u) / (1.0 + self.g * self.dt);
        self.estimate = gm * qd - self.y;
        self.estimate
    }

    /// The last estimate `d̂`, N·m.
    pub fn estimate(&self) -> f64 {
        self.estimate
    }
}

/// The pieces of one tick of a [`LewisLaw`], N·m unless stated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LawTerms {
    /// `e = q_d − q`, rad.
    pub e: f64,
    /// `ė = q̇_d − q̇`, rad/s.
    pub ed: f64,
    /// `r = ė + Λe`, rad/s.
    pub r: f64,
    /// `Ŵᵀh`, with the weights before this tick's update.
    pub network: f64,
    /// `D_d q̈_r + C_d q̇_r + G_d cos q`.
    pub nominal: f64,
    /// `K_v r`.
    pub feedback: f64,
    /// `γ_N sgn(r)`.
    pub robust: f64,
    /// `nominal + network + feedback + robust`, before the torque limit.
    pub raw: f64,
}

impl LawTerms {
    /// Every value NaN (before the first tick).
    pub fn nan() -> Self {
        Self {
            e: f64::NAN,
            ed: f64::NAN,
            r: f64::NAN,
            network: f64::NAN,
            nominal: f64::NAN,
            feedback: f64::NAN,
            robust: f64::NAN,
            raw: f64::NAN,
        }
    }
}

/// One side's law and network weights.
#[derive(Debug, Clone, PartialEq)]
pub struct LewisLaw {
    s: RbfnnSettings,
    dt: f64,
    weights: [f64; UNITS],
    h: [f64; UNITS],
}

impl LewisLaw {
    /// The law of `settings` at tick `dt` (the forward-Euler step of the weights), with
    /// `Ŵ(0) = 0`. Unchecked: [`RbfnnMaster::new`] and [`RbfnnSlave::new`] validate.
    pub fn new(settings: &RbfnnSettings, dt: f64) -> Self {
        Self {
            s: *settings,
            dt,
            weights: [0.0; UNITS],
            h: [0.0; UNITS],
        }
    }

    /// The torque for the state `(q, q̇)` and the reference `(q_d, q̇_d, q̈_d)`, then one
    /// forward-Euler step of the weights.
    pub fn step(&mut self, q: f64, qd: f64, q_d: f64, qd_d: f64, qdd_d: f64) -> LawTerms {
        let s = &self.s;
        let e = q_d - q;
        let ed = qd_d - qd;
        // Lewis (2.9): the filtered tracking error.
        let r = ed + s.lambda * e;
        self.h = gaussians(&[e, ed, q_d, qd_d, qdd_d], &s.centres, s.width);
        let mut network = 0.0;
        for (w, h) in self.weights.iter().zip(self.h.iter()) {
            network += w * h;
        }
        // Lewis (2.11): f = M q̈_r + V q̇_r + G (+ F); the nominal part is fed forward and
        // the residual is left to the network [inferred form, BASELINES §A3].
        let qd_r = qd_d + s.lambda * e;
        let qdd_r = qdd_d + s.lambda * ed;
        let nominal = s.d_d * qdd_r + s.c_d * qd_r + s.g_d * q.cos();
        let feedback = s.k_v * r;
        // The robust term −v, v = −(ε_N + b_d) sgn(r).
        let robust = s.gamma_n * sgn(r);
        let raw = nominal + network + feedback + robust;
        // Lewis (3.21): Ŵ̇ = Γ h r − κ Γ ‖r‖ Ŵ, forward Euler.
        let leak = s.kappa * r.abs();
        for (w, h) in self.weights.iter_mut().zip(self.h.iter()) {
            *w += self.dt * s.gamma * (h * r - leak * *w);
        }
        LawTerms {
            e,
            ed,
            r,
            network,
            nominal,
            feedback,
            robust,
            raw,
        }
    }

    /// The weights `Ŵ` (after the last update).
    pub fn weights(&self) -> &[f64; UNITS] {
        &self.weights
    }

    /// The hidden layer `h` of the last tick.
    pub fn h(&self) -> &[f64; UNITS] {
        &self.h
    }

    /// `‖Ŵ‖₂`.
    pub fn weight_norm(&self) -> f64 {
        let mut s = 0.0;
        for w in &self.weights {
            s += w * w;
        }
        s.sqrt()
    }
}

/// The master side of A3: force reflection through an admittance reference tracked by the
/// law (see the [module documentation](self)).
#[derive(Debug, Clone)]
pub struct RbfnnMaster {
    link: LinkEnd<FeedbackPacket, MasterOutputs>,
    k_f: f64,
    m_a: f64,
    b_a: f64,
    torque_limit: f64,
    law: LewisLaw,
    vel: DirtyDerivative,
    dob: ExternalTorqueObserver,
    primed: bool,
    q: f64,
    qd: f64,
    t_h: f64,
    q_d: f64,
    qd_d: f64,
    torque: f64,
    terms: LawTerms,
}

impl RbfnnMaster {
    /// Build a master, validating `settings` (errors name `"rbfnn.lambda_"`, ...) and
    /// `common` (`"common.dt"`, ...). Uses `common`'s tick, `K_f`, the master's model and
    /// torque limit.
    pub fn new(settings: &RbfnnSettings, common: &Common) -> Result<Self> {
        settings.validate("rbfnn")?;
        common.validate("common")?;
        let dt = common.dt;
        Ok(Self {
            link: LinkEnd::new(dt, MasterOutputs::nan()),
            k_f: common.gains.k_f,
            m_a: common.master_inertia,
            b_a: settings.admittance_damping,
            torque_limit: common.master_torque_limit,
            law: LewisLaw::new(settings, dt),
            vel: DirtyDerivative::new(settings.velocity_cutoff, dt),
            dob: ExternalTorqueObserver::new(
                settings.observer_cutoff,
                common.master_inertia,
                common.master_vv,
                common.master_vc,
                settings.friction_eps,
                dt,
            ),
            primed: false,
            q: 0.0,
            qd: 0.0,
            t_h: 0.0,
            q_d: 0.0,
            qd_d: 0.0,
            torque: 0.0,
            terms: LawTerms::nan(),
        })
    }

    /// This tick's law terms (NaN before the first tick).
    pub fn terms(&self) -> &LawTerms {
        &self.terms
    }

    /// The admittance reference `(q_d, q̇_d)` after this tick.
    pub fn reference(&self) -> (f64, f64) {
        (self.q_d, self.qd_d)
    }

    /// The law and its weights.
    pub fn law(&self) -> &LewisLaw {
        &self.law
    }
}

impl Controller for RbfnnMaster {
    type Rx = FeedbackPacket;
    type Tx = ForwardPacket;
    type Outputs = MasterOutputs;

    /// One tick: `y` the encoder reading (NaN: missing, the estimates are held),
    /// `packet` the slave packet that arrived this tick, if any (one no fresher than the
    /// one held is ignored). Returns the torque, within the limit, and the packet to send.
    /// A packet holding a non-finite value is refused before anything changes.
    fn step(&mut self, y: f64, packet: Option<&FeedbackPacket>) -> Result<(f64, ForwardPacket)> {
        self.link.receive(packet, false);
        if crate::control::filters::plausible_reading(y) {
            if !self.primed {
                // The admittance starts where the master is.
                self.vel.reset(y);
                self.q_d = y;
                self.qd_d = 0.0;
                self.primed = true;
            }
            self.q = y;
            self.qd = self.vel.update(y);
            // The torque of the previous tick produced this tick's velocity.
            self.t_h = self.dob.update(self.qd, self.torque);
        }
        let t_e_recv = self.link.held.map_or(0.0, |p| p.t_e);
        // The admittance M q̈_d = T̂_h − K_f T̂_e,recv − B_a q̇_d [inferred], semi-implicit
        // Euler; its q̈_d is exact, not differenced.
        let qdd_d = (self.t_h - self.k_f * t_e_recv - self.b_a * self.qd_d) / self.m_a;
        self.qd_d += self.link.dt * qdd_d;
        self.q_d += self.link.dt * self.qd_d;
        let terms = self.law.step(self.q, self.qd, self.q_d, self.qd_d, qdd_d);
        if !terms.raw.is_finite() {
            return Err(Error::numerical("rbfnn master torque is not finite"));
        }
        let torque = clamp_torque(terms.raw, self.torque_limit);
        self.torque = torque;
        self.terms = terms;
        self.link.out = MasterOutputs {
            q_hat: self.q,
            qd_hat: self.qd,
            t_h_hat: self.t_h,
            t_e_recv,
            t_fb: t_e_recv,
            torque,
            ..MasterOutputs::nan()
        };
        let out = ForwardPacket {
            seq: self.link.tick,
            sent: self.link.sent(),
            q: self.q,
            qd: self.qd,
            aux: [self.q_d, terms.r, terms.network, self.law.weight_norm()],
            link_up: true,
        };
        self.link.tick += 1;
        Ok((torque, out))
    }

    fn link(&self) -> &LinkEnd<FeedbackPacket, MasterOutputs> {
        &self.link
    }
}

/// The slave side of A3: the law tracking the master position as received.
#[derive(Debug, Clone)]
pub struct RbfnnSlave {
    link: LinkEnd<ForwardPacket, SlaveOutputs>,
    torque_limit: f64,
    law: LewisLaw,
    vel: DirtyDerivative,
    ref_v: DirtyDerivative,
    ref_a: DirtyDerivative,
    dob: ExternalTorqueObserver,
    primed: bool,
    q: f64,
    qd: f64,
    t_e: f64,
    torque: f64,
    impulse: f64,
    terms: LawTerms,
}

impl RbfnnSlave {
    /// Build a slave, validating `settings` (errors name `"rbfnn.lambda_"`, ...) and
    /// `common` (`"common.dt"`, ...). Uses `common`'s tick, the slave's model (20 % low in
    /// the paper) for its observer, and its torque limit.
    pub fn new(settings: &RbfnnSettings, common: &Common) -> Result<Self> {
        settings.validate("rbfnn")?;
        common.validate("common")?;
        let dt = common.dt;
        Ok(Self {
            link: LinkEnd::new(dt, SlaveOutputs::nan()),
            torque_limit: common.slave_torque_limit,
            law: LewisLaw::new(settings, dt),
            vel: DirtyDerivative::new(settings.velocity_cutoff, dt),
            ref_v: DirtyDerivative::new(settings.reference_cutoff, dt),
            ref_a: DirtyDerivative::new(settings.reference_cutoff, dt),
            dob: ExternalTorqueObserver::new(
                settings.observer_cutoff,
                common.slave_inertia,
                common.slave_vv,
                common.slave_vc,
                settings.friction_eps,
                dt,
            ),
            primed: false,
            q: 0.0,
            qd: 0.0,
            t_e: 0.0,
            torque: 0.0,
            impulse: 0.0,
            terms: LawTerms::nan(),
        })
    }

    /// This tick's law terms (NaN before the first tick).
    pub fn terms(&self) -> &LawTerms {
        &self.terms
    }

    /// The law and its weights.
    pub fn law(&self) -> &LewisLaw {
        &self.law
    }
}

impl Controller for RbfnnSlave {
    type Rx = ForwardPacket;
    type Tx = FeedbackPacket;
    type Outputs = SlaveOutputs;

    /// One tick: `y` the encoder reading (NaN: missing, the estimates are held),
    /// `packet` the master packet that arrived this tick, if any (one no fresher than the
    /// one held is ignored). Returns the torque, within the limit, and the packet to send.
    /// Before the first master packet the slave holds its position (`q_d = q̂`, no
    /// reference derivatives). A packet holding a non-finite value is refused before
    /// anything changes.
    fn step(&mut self, y: f64, packet: Option<&ForwardPacket>) -> Result<(f64, FeedbackPacket)> {
        if let Some(p) = packet {
            let first = self.link.held.is_none();
            if self.link.held.receive(p, false, &mut self.link.rejected) == Receipt::Fresh && first
            {
                // No spike from the jump to the first reference.
                self.ref_v.reset(p.q);
                self.ref_a.reset(0.0);
            }
        }
        if crate::control::filters::plausible_reading(y) {
            if !self.primed {
                self.vel.reset(y);
                self.primed = true;
            }
            self.q = y;
            self.qd = self.vel.update(y);
            // d = −T_e on the slave (DESIGN §2).
            self.t_e = -self.dob.update(self.qd, self.torque);
        }
        let (q_d, qd_d, qdd_d) = match *self.link.held {
            None => (self.q, 0.0, 0.0),
            Some(p) => {
                // q_d = q̂_m(t − t1), held between packets; its derivatives by filtered
                // differences [inferred].
                let qd_d = self.ref_v.update(p.q);
                let qdd_d = self.ref_a.update(qd_d);
                (p.q, qd_d, qdd_d)
            }
        };
        let terms = self.law.step(self.q, self.qd, q_d, qd_d, qdd_d);
        if !terms.raw.is_finite() {
            return Err(Error::numerical("rbfnn slave torque is not finite"));
        }
        let torque = clamp_torque(terms.raw, self.torque_limit);
        self.torque = torque;
        self.terms = terms;
        let reference = self.link.held.map(|_| (q_d, qd_d));
        self.link.out = SlaveOutputs {
            q_hat: self.q,
            qd_hat: self.qd,
            t_e_hat: self.t_e,
            q_ref: reference.map_or(f64::NAN, |r| r.0),
            qd_ref: reference.map_or(f64::NAN, |r| r.1),
            torque,
            ..SlaveOutputs::nan()
        };
        let out = FeedbackPacket {
            seq: self.link.tick,
            sent: self.link.sent(),
            q: self.q,
            qd: self.qd,
            t_e: self.t_e,
            torque,
            impulse: self.impulse,
            echo: self.link.held.map(|p| Echo {
                seq: p.seq,
                sent: p.sent,
                q: p.q,
            }),
            aux: [q_d, terms.r, terms.network, self.law.weight_norm()],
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::device::{Device, DeviceSettings};
    use crate::sim::rng::Rng;
    use crate::sim::world::{Intent, Operator, Wall};

    const DT: f64 = 1e-3;

    fn field_of<T: std::fmt::Debug>(r: Result<T>) -> String {
        match r {
            Err(Error::Config { field, .. }) => field,
            other => panic!("expected a config error, got {other:?}"),
        }
    }

    fn fb(seq: u64, t_e: f64) -> FeedbackPacket {
        FeedbackPacket {
            seq,
            sent: seq as f64 * DT,
            q: 0.0,
            qd: 0.0,
            t_e,
            torque: 0.0,
            impulse: 0.0,
            echo: None,
            aux: [0.0; 4],
            link_up: true,
        }
    }

    fn fwd(seq: u64, q: f64) -> ForwardPacket {
        ForwardPacket {
            seq,
            sent: seq as f64 * DT,
            q,
            qd: 0.0,
            aux: [0.0; 4],
            link_up: true,
        }
    }

    /// The printed law with the nominal model, the robust term and the network's
    /// adaptation off and a low `K_v`: a plain filtered-error PD, for tests of the
    /// surrounding structure only (never a comparison setting).
    fn structure_only() -> RbfnnSettings {
        RbfnnSettings {
            k_v: 0.5,
            gamma_n: 0.0,
            d_d: 0.0,
            c_d: 0.0,
            g_d: 0.0,
            ..RbfnnSettings::paper()
        }
    }

    // --- settings ---------------------------------------------------------------------

    #[test]
    fn paper_settings_are_the_printed_values() {
        let s = RbfnnSettings::paper();
        assert_eq!(
            (s.lambda, s.k_v, s.gamma_n, s.gamma, s.kappa, s.width),
            (5.0, 50.0, 0.3, 2.5, 0.01, 0.2)
        );
        assert_eq!((s.d_d, s.c_d, s.g_d), (1.8, 0.0, 19.6));
        for row in &s.centres {
            for (c, v) in row.iter().zip([-1.5, -1.0, -0.5, 0.0, 0.5, 1.0, 1.5]) {
                assert!((c - 0.1 * v).abs() < 1e-16);
            }
        }
        assert!(s.validate("rbfnn").is_ok());
    }

    #[test]
    fn validation_names_the_field() {
        let p = RbfnnSettings::paper();
        let bad = |f: &dyn Fn(&mut RbfnnSettings)| {
            let mut s = p;
            f(&mut s);
            field_of(s.validate("a3"))
        };
        assert_eq!(bad(&|s| s.lambda = 0.0), "a3.lambda_");
        assert_eq!(bad(&|s| s.k_v = -1.0), "a3.k_v");
        assert_eq!(bad(&|s| s.gamma_n = f64::NAN), "a3.gamma_n");
        assert_eq!(bad(&|s| s.gamma = -2.5), "a3.gamma");
        assert_eq!(bad(&|s| s.kappa = f64::INFINITY), "a3.kappa");
        assert_eq!(bad(&|s| s.width = 0.0), "a3.width");
        assert_eq!(bad(&|s| s.centres[2][3] = f64::NAN), "a3.centres[2][3]");
        assert_eq!(bad(&|s| s.g_d = f64::INFINITY), "a3.g_d");
        assert_eq!(bad(&|s| s.velocity_cutoff = 0.0), "a3.velocity_cutoff");
        assert_eq!(bad(&|s| s.reference_cutoff = -1.0), "a3.reference_cutoff");
        assert_eq!(bad(&|s| s.observer_cutoff = 0.0), "a3.observer_cutoff");
        assert_eq!(bad(&|s| s.friction_eps = 0.0), "a3.friction_eps");
        assert_eq!(
            bad(&|s| s.admittance_damping = -0.1),
            "a3.admittance_damping"
        );
        // The sides name the settings "rbfnn" and the shared values "common".
        let mut s = p;
        s.width = -0.2;
        assert_eq!(
            field_of(RbfnnMaster::new(&s, &Common::paper())),
            "rbfnn.width"
        );
        let mut c = Common::paper();
        c.dt = 0.0;
        assert_eq!(field_of(RbfnnMaster::new(&p, &c)), "common.dt");
        let mut c = Common::paper();
        c.slave_torque_limit = 0.0;
        assert_eq!(
            field_of(RbfnnSlave::new(&p, &c)),
            "common.slave_torque_limit"
        );
    }

    // --- pieces -----------------------------------------------------------------------

    #[test]
    fn sign_is_zero_at_zero() {
        assert_eq!(sgn(0.0), 0.0);
        assert_eq!(sgn(-0.0), 0.0);
        assert_eq!(sgn(f64::NAN), 0.0);
        assert_eq!(sgn(1e-300), 1.0);
        assert_eq!(sgn(-3.0), -1.0);
    }

    #[test]
    fn gaussians_match_known_values() {
        let c = &PAPER_CENTRES;
        // At z = 0: ‖c_j‖² = 5 c_j², h_j = exp(−125 c_j²).
        let h = gaussians(&[0.0; INPUTS], c, 0.2);
        let want = [2.8125, 1.25, 0.3125, 0.0, 0.3125, 1.25, 2.8125].map(|x: f64| (-x).exp());
        for (a, b) in h.iter().zip(want) {
            assert!((a - b).abs() < 1e-15, "{a} {b}");
        }
        // At the last centre: that unit is 1, its neighbour exp(−5·0.05²/0.04).
        let h = gaussians(&[0.15; INPUTS], c, 0.2);
        assert!((h[6] - 1.0).abs() < 1e-15);
        assert!((h[5] - (-0.3125_f64).exp()).abs() < 1e-15);
        // A velocity error of 0.5 rad/s alone leaves every unit below exp(−(0.35/0.2)²).
        let h = gaussians(&[0.0, 0.5, 0.0, 0.0, 0.0], c, 0.2);
        assert!(h
            .iter()
            .all(|&x| x <= (-(0.35_f64 / 0.2).powi(2)).exp() + 1e-15));
    }

    #[test]
    fn filtered_difference_has_the_first_order_step_and_ramp_responses() {
        let cutoff = 200.0;
        let tau = 1.0 / cutoff;
        let a = tau / (tau + DT);
        // Ramp of slope 2 rad/s: v_k = 2 (1 − a^k), converging to the slope.
        let mut d = DirtyDerivative::new(cutoff, DT);
        d.reset(0.0);
        for k in 1..=200 {
            let v = d.update(2.0 * DT * k as f64);
            assert!((v - 2.0 * (1.0 - a.powi(k))).abs() < 1e-12, "{k}: {v}");
        }
        assert!((d.value() - 2.0).abs() < 1e-12);
        // Unit step: a spike 1/(τ + dt) decaying by a per tick.
        let mut d = DirtyDerivative::new(cutoff, DT);
        d.reset(0.0);
        let v0 = d.update(1.0);
        assert!((v0 - 1.0 / (tau + DT)).abs() < 1e-12);
        let v1 = d.update(1.0);
        assert!((v1 - a * v0).abs() < 1e-12);
    }

    #[test]
    fn observer_recovers_a_constant_disturbance_exactly_in_steady_state() {
        let (m, vv, vc) = (5e-3, -1.5e-3, 1e-3);
        // At constant velocity v: M·0 + T_f(v) = T + d.
        let (v, t) = (0.3, 0.02);
        let d = friction(vv, vc, v, 1e-3) - t;
        let mut o = ExternalTorqueObserver::new(200.0, m, vv, vc, 1e-3, DT);
        for _ in 0..2000 {
            o.update(v, t);
        }
        assert!((o.estimate() - d).abs() < 1e-14, "{} {d}", o.estimate());
        // Under constant acceleration a (no friction): d = M a − T, exact as well.
        let (acc, t) = (4.0, -0.01);
        let mut o = ExternalTorqueObserver::new(200.0, m, 0.0, 0.0, 1e-3, DT);
        let mut est = 0.0;
        for k in 0..2000 {
            est = o.update(acc * DT * k as f64, t);
        }
        assert!((est - (m * acc - t)).abs() < 1e-12, "{est}");
        // First-order lag: after one time constant of a step, 1 − 1/(1 + g dt)^5.
        let mut o = ExternalTorqueObserver::new(200.0, m, 0.0, 0.0, 1e-3, DT);
        for _ in 0..5 {
            est = o.update(0.0, -1.0);
        }
        assert!((est - (1.0 - 1.2_f64.powi(-5))).abs() < 1e-12, "{est}");
    }

    #[test]
    fn law_matches_a_hand_computation() {
        let s = RbfnnSettings::paper();
        let mut law = LewisLaw::new(&s, DT);
        let (q, qd, q_d, qd_d, qdd_d) = (0.1, 0.2, 0.13, 0.1, 0.3);
        let t = law.step(q, qd, q_d, qd_d, qdd_d);
        let (e, ed) = (0.03, -0.1);
        let r = ed + 5.0 * e;
        assert!((t.e - e).abs() < 1e-15 && (t.ed - ed).abs() < 1e-15);
        assert!((t.r - r).abs() < 1e-15);
        assert_eq!(t.network, 0.0);
        let nominal = 1.8 * (qdd_d + 5.0 * ed) + 19.6 * q.cos();
        assert!((t.nominal - nominal).abs() < 1e-14);
        assert!((t.feedback - 50.0 * r).abs() < 1e-14);
        assert_eq!(t.robust, 0.3);
        assert!((t.raw - (nominal + 50.0 * r + 0.3)).abs() < 1e-13);
        // The first update from Ŵ = 0 is dt Γ h r.
        let h = gaussians(&[e, ed, q_d, qd_d, qdd_d], &s.centres, 0.2);
        for (w, hj) in law.weights().iter().zip(h) {
            assert!((w - DT * 2.5 * hj * r).abs() < 1e-18);
        }
        // The second tick's network output is Σ Ŵ_j h_j.
        let want: f64 = law.weights().iter().zip(h).map(|(w, hj)| w * hj).sum();
        let t2 = law.step(q, qd, q_d, qd_d, qdd_d);
        assert!((t2.network - want).abs() < 1e-18);
    }

    #[test]
    fn e_modification_converges_to_h_sgn_r_over_kappa() {
        // Constant inputs: h and r constant, Ŵ_{k+1} = (1 − ρ) Ŵ_k + dt Γ h r with
        // ρ = dt Γ κ |r|, so Ŵ_k = Ŵ* (1 − (1 − ρ)^k), Ŵ* = h sgn(r)/κ whatever Γ and |r|.
        let s = RbfnnSettings {
            gamma: 100.0,
            kappa: 1.0,
            ..RbfnnSettings::paper()
        };
        let mut law = LewisLaw::new(&s, DT);
        let (q, q_d): (f64, f64) = (0.0, -0.01);
        let r = 5.0 * (q_d - q);
        let rho = DT * 100.0 * 1.0 * r.abs();
        let h = gaussians(&[q_d - q, 0.0, q_d, 0.0, 0.0], &s.centres, s.width);
        for k in 1..=3000 {
            law.step(q, 0.0, q_d, 0.0, 0.0);
            if k == 10 || k == 100 || k == 3000 {
                for (w, hj) in law.weights().iter().zip(h) {
                    let star = -hj / 1.0;
                    let want = star * (1.0 - (1.0 - rho).powi(k));
                    assert!((w - want).abs() < 1e-12 * hj.max(1e-3), "{k}: {w} {want}");
                }
            }
        }
        // Bounded by ‖h‖/κ at every tick with the printed gains too.
        let mut law = LewisLaw::new(&RbfnnSettings::paper(), DT);
        let hn = h.iter().map(|x| x * x).sum::<f64>().sqrt();
        for _ in 0..20_000 {
            law.step(q, 0.0, q_d, 0.0, 0.0);
            assert!(law.weight_norm() <= hn / 0.01);
        }
    }

    #[test]
    fn feedback_and_robust_terms_are_dissipative_in_r() {
        // With no nominal model and Ŵ = 0 the law is τ = K_v r + γ_N sgn(r): τ r ≥ K_v r².
        let s = RbfnnSettings {
            d_d: 0.0,
            c_d: 0.0,
            g_d: 0.0,
            gamma: 0.0,
            ..RbfnnSettings::paper()
        };
        let mut law = LewisLaw::new(&s, DT);
        for i in -20..=20 {
            let e = 0.01 * i as f64;
            let t = law.step(0.0, 0.0, e, 0.0, 0.0);
            assert!(t.raw * t.r >= 50.0 * t.r * t.r);
            assert!((t.raw * t.r - (50.0 * t.r * t.r + 0.3 * t.r.abs())).abs() < 1e-12);
        }
    }

    #[test]
    fn printed_nominal_model_and_gain_saturate_the_torque() {
        // At rest on its reference the slave commands G_d cos 0 = 19.6 N·m: 39 × the limit.
        let mut s = RbfnnSlave::new(&RbfnnSettings::paper(), &Common::paper()).unwrap();
        let (t, _) = s.step(0.0, None).unwrap();
        assert_eq!(s.terms().nominal, 19.6);
        assert_eq!(s.terms().raw, 19.6);
        assert_eq!(t, 0.5);
        let (t, _) = s.step(0.0, Some(&fwd(0, 0.0))).unwrap();
        assert_eq!(t, 0.5);
        // Without G_d, K_v = 50 with γ_N = 0.3 reaches the 0.5 N·m limit at a filtered
        // error of (0.5 − 0.3)/50 = 0.004 rad/s.
        let s = RbfnnSettings {
            d_d: 0.0,
            g_d: 0.0,
            ..RbfnnSettings::paper()
        };
        let mut law = LewisLaw::new(&s, DT);
        let t = law.step(0.0, -0.004, 0.0, 0.0, 0.0);
        assert!((t.raw - 0.5).abs() < 1e-12);
        // And D_d = 1.8 turns a 1 rad/s² reference acceleration into 1.8 N·m.
        let s = RbfnnSettings {
            g_d: 0.0,
            ..RbfnnSettings::paper()
        };
        let mut law = LewisLaw::new(&s, DT);
        assert!((law.step(0.0, 0.0, 0.0, 0.0, 1.0).nominal - 1.8).abs() < 1e-15);
    }

    // --- the sides --------------------------------------------------------------------

    #[test]
    fn master_fills_its_packet_and_outputs_and_ignores_stale_packets() {
        let mut m = RbfnnMaster::new(&structure_only(), &Common::paper()).unwrap();
        assert!(m.outputs().q_hat.is_nan());
        let (t0, p0) = m.step(0.01, Some(&fb(3, 0.05))).unwrap();
        assert_eq!((p0.seq, p0.sent, p0.q, p0.qd), (0, 0.0, 0.01, 0.0));
        let o = *m.outputs();
        assert_eq!((o.t_e_recv, o.t_fb), (0.05, 0.05));
        assert!(o.m_hat.is_nan() && o.tau_hat.is_nan() && o.vim.t_ve.is_nan());
        // At rest, T̂_h = 0: the admittance accelerates away from the reflected torque,
        // q̈_d = −K_f T̂_e/M = −8 rad/s², and the law pushes the master after it.
        let (q_d, qd_d) = m.reference();
        assert!((qd_d - (-8.0 * DT)).abs() < 1e-15);
        assert!((q_d - (0.01 - 8.0 * DT * DT)).abs() < 1e-15);
        assert_eq!(p0.aux[0], q_d);
        assert_eq!(p0.aux[1], m.terms().r);
        assert_eq!(p0.aux[2], 0.0);
        assert!(t0 < 0.0);
        // A stale packet changes nothing; a fresher one replaces it.
        let (_, p1) = m.step(0.01, Some(&fb(2, 0.4))).unwrap();
        assert_eq!(m.outputs().t_e_recv, 0.05);
        assert_eq!((p1.seq, p1.sent), (1, DT));
        m.step(0.01, Some(&fb(4, 0.0))).unwrap();
        assert_eq!(m.outputs().t_e_recv, 0.0);
        assert_eq!(m.tick(), 3);
    }

    #[test]
    fn slave_echoes_sums_its_impulse_and_holds_before_the_first_packet() {
        let mut s = RbfnnSlave::new(&structure_only(), &Common::paper()).unwrap();
        let (t0, p0) = s.step(0.02, None).unwrap();
        assert!(p0.echo.is_none());
        assert!(s.outputs().q_ref.is_nan());
        // Holding its position: e = 0, no torque (no nominal model here).
        assert_eq!(t0, 0.0);
        let (t1, p1) = s.step(0.02, Some(&fwd(5, 0.03))).unwrap();
        let e = p1.echo.unwrap();
        assert_eq!((e.seq, e.q), (5, 0.03));
        // The first reference starts the filters at rest: no derivative spike.
        assert_eq!(s.outputs().qd_ref, 0.0);
        assert!((t1 - 0.5 * 5.0 * 0.01).abs() < 1e-12, "{t1}");
        let (_, p2) = s.step(0.02, Some(&fwd(4, 0.5))).unwrap();
        assert_eq!(p2.echo.unwrap().seq, 5);
        assert_eq!(s.outputs().q_ref, 0.03);
        assert!((p2.impulse - (t0 + t1) * DT).abs() < 1e-18);
        assert_eq!(p2.aux[0], 0.03);
        assert_eq!((p2.seq, p2.sent), (2, 2.0 * DT));
        assert!(s.outputs().m_hat.is_nan());
    }

    #[test]
    fn a_missing_reading_holds_the_estimates() {
        let mut s = RbfnnSlave::new(&RbfnnSettings::paper(), &Common::paper()).unwrap();
        s.step(0.0, Some(&fwd(0, 0.01))).unwrap();
        s.step(4.2e-4, None).unwrap();
        let (q, qd, te) = (s.outputs().q_hat, s.outputs().qd_hat, s.outputs().t_e_hat);
        let (t, p) = s.step(f64::NAN, None).unwrap();
        assert!(t.is_finite() && t.abs() <= 0.5);
        assert_eq!((p.q, p.qd, p.t_e), (q, qd, te));
        let mut m = RbfnnMaster::new(&RbfnnSettings::paper(), &Common::paper()).unwrap();
        let (t, p) = m.step(f64::NAN, None).unwrap();
        assert!(t.is_finite());
        assert_eq!((p.q, p.qd), (0.0, 0.0));
    }

    #[test]
    fn bad_packets_are_dropped_as_if_lost() {
        let mut s = RbfnnSlave::new(&RbfnnSettings::paper(), &Common::paper()).unwrap();
        let mut p = fwd(0, f64::NAN);
        s.step(0.0, Some(&p)).unwrap();
        assert!(s.rejected() > 0);
        p.q = 0.0;
        p.sent = f64::INFINITY;
        s.step(0.0, Some(&p)).unwrap();
        // Dropped as if lost: the ticks run, nothing is held.
        assert_eq!(s.rejected(), 2);
        assert_eq!(s.tick(), 2);
        assert!(s.held().is_none());
        let mut m = RbfnnMaster::new(&RbfnnSettings::paper(), &Common::paper()).unwrap();
        let mut p = fb(0, f64::NAN);
        m.step(0.0, Some(&p)).unwrap();
        assert!(m.rejected() > 0);
        p.t_e = 0.0;
        p.echo = Some(Echo {
            seq: 0,
            sent: 0.0,
            q: f64::NAN,
        });
        m.step(0.0, Some(&p)).unwrap();
        assert_eq!(m.rejected(), 2);
        assert_eq!(m.tick(), 2);
        assert!(m.held().is_none());
    }

    // --- closed loop ------------------------------------------------------------------

    /// One direction of a test channel: packets arrive after a delay of whole ticks (at
    /// least one: a packet sent this tick is read next tick); a tick's arrivals give the
    /// freshest.
    struct Link<P> {
        in_flight: Vec<(u64, u64, P)>,
    }

    impl<P: Copy> Link<P> {
        fn new() -> Self {
            Self {
                in_flight: Vec::new(),
            }
        }
        fn send(&mut self, k: u64, seq: u64, delay_ticks: u64, p: P) {
            self.in_flight.push((k + delay_ticks.max(1), seq, p));
        }
        fn receive(&mut self, k: u64) -> Option<P> {
            let mut best: Option<(u64, P)> = None;
            self.in_flight.retain(|&(at, seq, p)| {
                if at <= k {
                    if best.is_none_or(|(s, _)| seq > s) {
                        best = Some((seq, p));
                    }
                    false
                } else {
                    true
                }
            });
            best.map(|(_, p)| p)
        }
    }

    #[derive(Clone, Copy)]
    enum Delay {
        Ticks(u64),
        Uniform(f64, f64),
    }

    #[derive(Default)]
    struct Log {
        t: Vec<f64>,
        q_i: Vec<f64>,
        q_m: Vec<f64>,
        q_s: Vec<f64>,
        q_ref: Vec<f64>,
        t_m: Vec<f64>,
        t_s: Vec<f64>,
        t_h: Vec<f64>,
        t_e: Vec<f64>,
        t_h_hat: Vec<f64>,
        t_e_hat: Vec<f64>,
        w_s: Vec<f64>,
    }

    impl Log {
        fn window(&self, a: f64, b: f64) -> impl Iterator<Item = usize> + '_ {
            (0..self.t.len()).filter(move |&i| self.t[i] >= a && self.t[i] < b)
        }
        fn max_abs(&self, a: f64, b: f64, f: impl Fn(usize) -> f64) -> f64 {
            self.window(a, b).map(f).fold(0.0, |m, x| m.max(x.abs()))
        }
        fn mean(&self, a: f64, b: f64, f: impl Fn(usize) -> f64) -> f64 {
            let (s, n) = self
                .window(a, b)
                .fold((0.0, 0), |(s, n), i| (s + f(i), n + 1));
            s / n as f64
        }
        fn saturated(&self, a: f64, b: f64, x: &[f64]) -> f64 {
            self.mean(a, b, |i| if x[i].abs() >= 0.5 { 1.0 } else { 0.0 })
        }
    }

    /// The intent: rest, 0 → 0.45 rad over [0.5, 2] s, hold, back to 0 over [3.5, 5] s,
    /// rest to 6 s; contact with the 0.25 rad wall in about [1.3, 4.2] s.
    fn intent() -> Intent {
        Intent::Waypoints {
            times: vec![0.0, 0.5, 2.0, 3.5, 5.0, 6.0],
            positions: vec![0.0, 0.0, 0.45, 0.45, 0.0, 0.0],
        }
    }

    /// 6 s of the pair on the Phantom joints with the operator `K_h = 0.5`,
    /// `B_h = 0.02` and a wall of `k_e` at 0.25 rad.
    fn run(settings: &RbfnnSettings, delay: Delay, k_e: f64, seed: u64) -> Log {
        let common = Common::paper();
        let mut master = RbfnnMaster::new(settings, &common).unwrap();
        let mut slave = RbfnnSlave::new(settings, &common).unwrap();
        let mut dev_m = Device::new(DeviceSettings::phantom(), Rng::new(seed, 1), "m").unwrap();
        let mut dev_s = Device::new(DeviceSettings::phantom(), Rng::new(seed, 2), "s").unwrap();
        let mut rng = Rng::new(seed, 3);
        let op = Operator {
            k_h: 0.5,
            b_h: 0.02,
            intent: intent(),
        };
        let wall = Wall {
            position: 0.25,
            k_e,
            b_e: 0.0,
        };
        let (mut to_s, mut to_m) = (Link::new(), Link::new());
        let mut log = Log::default();
        let ticks = |rng: &mut Rng| match delay {
            Delay::Ticks(n) => n,
            Delay::Uniform(a, b) => (rng.uniform_in(a, b) / DT).round() as u64,
        };
        for k in 0..6000_u64 {
            let t = k as f64 * DT;
            let (tm, pf) = master
                .step(dev_m.measure(), to_m.receive(k).as_ref())
                .unwrap();
            let (ts, pb) = slave
                .step(dev_s.measure(), to_s.receive(k).as_ref())
                .unwrap();
            let d1 = ticks(&mut rng);
            to_s.send(k, pf.seq, d1, pf);
            let d2 = ticks(&mut rng);
            to_m.send(k, pb.seq, d2, pb);
            log.t.push(t);
            log.q_i.push(op.intent.position(t));
            log.q_m.push(dev_m.q());
            log.q_s.push(dev_s.q());
            log.q_ref.push(slave.outputs().q_ref);
            log.t_m.push(tm);
            log.t_s.push(ts);
            log.t_h.push(op.torque(t, dev_m.q(), dev_m.qd()));
            log.t_e.push(wall.torque(dev_s.q(), dev_s.qd()));
            log.t_h_hat.push(master.outputs().t_h_hat);
            log.t_e_hat.push(slave.outputs().t_e_hat);
            log.w_s.push(slave.law().weight_norm());
            dev_m.step(t, DT, tm, |t, q, qd| op.torque(t, q, qd));
            dev_s.step(t, DT, ts, |_, q, qd| -wall.torque(q, qd));
        }
        log
    }

    /// Peak-to-peak of `x` over `[a, b)`.
    fn ptp(l: &Log, a: f64, b: f64, x: &[f64]) -> f64 {
        let (lo, hi) = l.window(a, b).fold((f64::MAX, f64::MIN), |(lo, hi), i| {
            (lo.min(x[i]), hi.max(x[i]))
        });
        hi - lo
    }

    /// Free motion before and after contact, and the middle of the contact.
    const FREE: [(f64, f64); 2] = [(0.5, 1.2), (5.0, 6.0)];
    const CONTACT: (f64, f64) = (2.5, 3.5);

    #[test]
    fn paper_without_delay_tracks_free_motion_and_holds_the_wall() {
        let p = RbfnnSettings::paper();
        let l = run(&p, Delay::Ticks(1), 1.0, 0);
        for (a, b) in FREE {
            // The master follows the operator's intent within 0.025 rad (measured 0.016,
            // 0.019)...
            assert!(l.max_abs(a, b, |i| l.q_m[i] - l.q_i[i]) < 0.025);
            // ...and the slave leads its reference by G_d/(K_v Λ) = 0.078 rad: the
            // filtered-error feedback must balance G_d cos q (measured 0.077, 0.080).
            let lead = l.mean(a, b, |i| l.q_s[i] - l.q_ref[i]);
            assert!((lead - 19.6 / 250.0).abs() < 0.005, "{lead}");
        }
        // In contact: bounded (peak-to-peak 0.016 rad), the observer's T̂_e on T_e, and the
        // operator holding K_f T_e (0.0707 vs 0.8 × 0.0876 N·m).
        let (a, b) = CONTACT;
        assert!(ptp(&l, a, b, &l.q_s) < 0.03);
        assert!(ptp(&l, a, b, &l.q_m) < 0.03);
        let t_e = l.mean(a, b, |i| l.t_e[i]);
        assert!(t_e > 0.07, "{t_e}");
        assert!((l.mean(a, b, |i| l.t_e_hat[i]) - t_e).abs() < 0.003);
        assert!((l.mean(a, b, |i| l.t_h[i]) - 0.8 * t_e).abs() < 0.005);
        assert!(l.max_abs(0.0, 6.0, |i| l.q_s[i]) < 0.36);
        // What the printed gains do: the torque is at its limit on 98–99 % of the ticks
        // (a relay: K_v dt/M = 10), and the network hardly learns (‖Ŵ_s‖ = 0.014).
        assert!(l.saturated(0.0, 6.0, &l.t_m) > 0.95);
        assert!(l.saturated(0.0, 6.0, &l.t_s) > 0.95);
        assert!(l.w_s[l.w_s.len() - 1] < 0.05);
    }

    #[test]
    fn printed_gravity_term_is_what_puts_the_slave_ahead() {
        let g0 = RbfnnSettings {
            g_d: 0.0,
            ..RbfnnSettings::paper()
        };
        let l = run(&g0, Delay::Ticks(1), 1.0, 0);
        for (a, b) in FREE {
            // Lead 0.0019 and 0.0002 rad (against 0.078 with G_d = 19.6).
            assert!(l.mean(a, b, |i| l.q_s[i] - l.q_ref[i]).abs() < 0.005);
        }
        // Still a relay: K_v = 50 alone saturates 89 % of the ticks.
        assert!(l.saturated(0.0, 6.0, &l.t_s) > 0.8);
    }

    #[test]
    fn paper_degrades_with_the_papers_delays() {
        let p = RbfnnSettings::paper();
        let l = run(&p, Delay::Uniform(0.04, 0.2), 1.0, 0);
        // Free motion: the slave misses its held reference by up to 0.36 rad (0.088
        // without delay), the master the intent by up to 0.19 rad (0.016).
        let (a, b) = FREE[0];
        assert!(l.max_abs(a, b, |i| l.q_s[i] - l.q_ref[i]) > 0.2);
        assert!(l.max_abs(a, b, |i| l.q_m[i] - l.q_i[i]) > 0.1);
        // In contact the master swings over 0.47 rad peak to peak (0.016 without delay).
        let (a, b) = CONTACT;
        assert!(ptp(&l, a, b, &l.q_m) > 0.2);
        assert!(l.max_abs(0.0, 6.0, |i| l.q_m[i]) < 1.0);
    }

    #[test]
    fn structure_tracks_without_delay_and_reflection_destabilises_with_delay() {
        // The architecture with a plain low-gain law (no nominal model, no robust term):
        // the slave follows its reference within 0.003 rad, and reaches the intent in free
        // space; the contact holds without delay (0.021 rad peak to peak)...
        let so = structure_only();
        let l = run(&so, Delay::Ticks(1), 1.0, 0);
        for (a, b) in FREE {
            assert!(l.max_abs(a, b, |i| l.q_s[i] - l.q_ref[i]) < 0.005);
            assert!(l.max_abs(a, b, |i| l.q_m[i] - l.q_i[i]) < 0.025);
        }
        assert!(ptp(&l, CONTACT.0, CONTACT.1, &l.q_m) < 0.03);
        assert_eq!(l.saturated(0.0, 6.0, &l.t_s), 0.0);
        let free = run(&so, Delay::Ticks(1), 0.0, 0);
        assert!((free.mean(CONTACT.0, CONTACT.1, |i| free.q_s[i]) - 0.45).abs() < 0.002);
        // ...but direct force reflection with K_f K_e / K_h = 1.6 does not survive a
        // 55 ms delay: the contact swings over 1 rad peak to peak.
        let l = run(&so, Delay::Ticks(55), 1.0, 0);
        assert!(ptp(&l, CONTACT.0, CONTACT.1, &l.q_m) > 0.5);
    }
}
