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

use crate::control::baselines::{Common, SideModel};
use crate::control::link::{link_in_field, Controller, LinkEnd, MasterSide, SlaveSide};
use crate::control::master::MasterOutputs;
use crate::control::packet::{FeedbackPacket, ForwardPacket, Receipt};
use crate::control::slave::SlaveOutputs;
use crate::control::{clamp_torque, friction};
use crate::estimation::ieaob::Side;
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
        for (name, v) in crate::named_fields!(self, k_v, gamma_n, gamma, kappa) {
            validate::nonnegative(&format!("{prefix}.{name}"), v)?;
        }
        validate::positive(&format!("{prefix}.width"), self.width)?;
        for (i, row) in self.centres.iter().enumerate() {
            for (j, &c) in row.iter().enumerate() {
                validate::finite(&format!("{prefix}.centres[{i}][{j}]"), c)?;
            }
        }
        for (name, v) in crate::named_fields!(self, d_d, c_d, g_d) {
            validate::finite(&format!("{prefix}.{name}"), v)?;
        }
        for (name, v) in crate::named_fields!(
            self,
            velocity_cutoff,
            reference_cutoff,
            observer_cutoff,
            friction_eps
        ) {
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

/// One side's joint under A3's law: the velocity filter, the external-torque observer on
/// the side's model, the law under the side's torque limit, and what they last gave.
#[derive(Debug, Clone)]
struct LewisJoint {
    side: Side,
    torque_limit: f64,
    law: LewisLaw,
    vel: DirtyDerivative,
    dob: ExternalTorqueObserver,
    primed: bool,
    /// `q̂`, held while readings are missing.
    q: f64,
    /// `q̂̇`, held likewise.
    qd: f64,
    /// The external torque: `T̂_h` at the master, `T̂_e` at the slave (the observer's `d̂`
    /// with the side's sign, DESIGN §2), held likewise.
    t_ext: f64,
    /// The torque of the last tick.
    torque: f64,
    terms: LawTerms,
}

impl LewisJoint {
    /// The joint of `side`, its model `model`, at the tick `dt`, nothing read yet. Assumes
    /// `settings` valid.
    fn new(settings: &RbfnnSettings, side: Side, model: &SideModel, dt: f64) -> Self {
        Self {
            side,
            torque_limit: model.torque_limit,
            law: LewisLaw::new(settings, dt),
            vel: DirtyDerivative::new(settings.velocity_cutoff, dt),
            dob: ExternalTorqueObserver::new(
                settings.observer_cutoff,
                model.inertia,
                model.vv,
                model.vc,
                settings.friction_eps,
                dt,
            ),
            primed: false,
            q: 0.0,
            qd: 0.0,
            t_ext: 0.0,
            torque: 0.0,
            terms: LawTerms::nan(),
        }
    }

    /// Take the reading `y` (a missing one holds the estimates); whether it is the first
    /// one taken.
    fn read(&mut self, y: f64) -> bool {
        if !crate::control::filters::plausible_reading(y) {
            return false;
        }
        let first = !self.primed;
        if first {
            self.vel.reset(y);
            self.primed = true;
        }
        self.q = y;
        self.qd = self.vel.update(y);
        // The torque of the previous tick produced this tick's velocity.
        let d = self.dob.update(self.qd, self.torque);
        self.t_ext = match self.side {
            Side::Master => d,
            Side::Slave => -d,
        };
        first
    }

    /// The law's torque towards `(q_d, q̇_d, q̈_d)`, within the limit; `what` is the error
    /// when it is not finite.
    fn apply(&mut self, q_d: f64, qd_d: f64, qdd_d: f64, what: &'static str) -> Result<f64> {
        let terms = self.law.step(self.q, self.qd, q_d, qd_d, qdd_d);
        if !terms.raw.is_finite() {
            return Err(Error::numerical(what));
        }
        self.torque = clamp_torque(terms.raw, self.torque_limit);
        self.terms = terms;
        Ok(self.torque)
    }
}

/// The master side of A3: force reflection through an admittance reference tracked by the
/// law (see the [module documentation](self)).
#[derive(Debug, Clone)]
pub struct RbfnnMaster {
    link: LinkEnd<MasterSide>,
    k_f: f64,
    m_a: f64,
    b_a: f64,
    joint: LewisJoint,
    q_d: f64,
    qd_d: f64,
}

impl RbfnnMaster {
    /// Build a master, validating `settings` (errors name `"rbfnn.lambda_"`, ...) and
    /// `common` (`"common.dt"`, ...). Uses `common`'s tick, `K_f`, the master's model and
    /// torque limit.
    pub fn new(settings: &RbfnnSettings, common: &Common) -> Result<Self> {
        settings.validate("rbfnn")?;
        common.validate("common")?;
        Ok(Self {
            link: LinkEnd::new(common.dt, MasterOutputs::nan()),
            k_f: common.gains.k_f,
            m_a: common.master_inertia,
            b_a: settings.admittance_damping,
            joint: LewisJoint::new(settings, Side::Master, &common.master(), common.dt),
            q_d: 0.0,
            qd_d: 0.0,
        })
    }

    /// This tick's law terms (NaN before the first tick).
    pub fn terms(&self) -> &LawTerms {
        &self.joint.terms
    }

    /// The admittance reference `(q_d, q̇_d)` after this tick.
    pub fn reference(&self) -> (f64, f64) {
        (self.q_d, self.qd_d)
    }

    /// The law and its weights.
    pub fn law(&self) -> &LewisLaw {
        &self.joint.law
    }
}

impl Controller<MasterSide> for RbfnnMaster {
    /// One tick: `y` the encoder reading (NaN: missing, the estimates are held),
    /// `packet` the slave packet that arrived this tick, if any (one no fresher than the
    /// one held is ignored). Returns the torque, within the limit, and the packet to send.
    /// A packet holding a non-finite value is refused before anything changes.
    fn step(&mut self, y: f64, packet: Option<&FeedbackPacket>) -> Result<(f64, ForwardPacket)> {
        self.link.receive(packet, false);
        if self.joint.read(y) {
            // The admittance starts where the master is.
            self.q_d = y;
            self.qd_d = 0.0;
        }
        let (q, qd, t_h) = (self.joint.q, self.joint.qd, self.joint.t_ext);
        let t_e_recv = self.link.held.map_or(0.0, |p| p.t_e);
        // The admittance M q̈_d = T̂_h − K_f T̂_e,recv − B_a q̇_d [inferred], semi-implicit
        // Euler; its q̈_d is exact, not differenced.
        let qdd_d = (t_h - self.k_f * t_e_recv - self.b_a * self.qd_d) / self.m_a;
        self.qd_d += self.link.dt * qdd_d;
        self.q_d += self.link.dt * self.qd_d;
        let torque = self.joint.apply(
            self.q_d,
            self.qd_d,
            qdd_d,
            "rbfnn master torque is not finite",
        )?;
        self.link.out = MasterOutputs {
            q_hat: q,
            qd_hat: qd,
            t_h_hat: t_h,
            t_e_recv,
            t_fb: t_e_recv,
            torque,
            ..MasterOutputs::nan()
        };
        let terms = &self.joint.terms;
        let aux = [
            self.q_d,
            terms.r,
            terms.network,
            self.joint.law.weight_norm(),
        ];
        Ok((torque, self.link.send_forward(q, qd, aux)))
    }

    link_in_field!(MasterSide);
}

/// The slave side of A3: the law tracking the master position as received.
#[derive(Debug, Clone)]
pub struct RbfnnSlave {
    link: LinkEnd<SlaveSide>,
    joint: LewisJoint,
    ref_v: DirtyDerivative,
    ref_a: DirtyDerivative,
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
            joint: LewisJoint::new(settings, Side::Slave, &common.slave(), dt),
            ref_v: DirtyDerivative::new(settings.reference_cutoff, dt),
            ref_a: DirtyDerivative::new(settings.reference_cutoff, dt),
        })
    }

    /// This tick's law terms (NaN before the first tick).
    pub fn terms(&self) -> &LawTerms {
        &self.joint.terms
    }

    /// The law and its weights.
    pub fn law(&self) -> &LewisLaw {
        &self.joint.law
    }
}

impl Controller<SlaveSide> for RbfnnSlave {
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
        self.joint.read(y);
        let (q, qd, t_e) = (self.joint.q, self.joint.qd, self.joint.t_ext);
        let (q_d, qd_d, qdd_d) = match *self.link.held {
            None => (q, 0.0, 0.0),
            Some(p) => {
                // q_d = q̂_m(t − t1), held between packets; its derivatives by filtered
                // differences [inferred].
                let qd_d = self.ref_v.update(p.q);
                let qdd_d = self.ref_a.update(qd_d);
                (p.q, qd_d, qdd_d)
            }
        };
        let torque = self
            .joint
            .apply(q_d, qd_d, qdd_d, "rbfnn slave torque is not finite")?;
        let reference = self.link.held.map(|_| (q_d, qd_d));
        self.link.out = SlaveOutputs {
            q_hat: q,
            qd_hat: qd,
            t_e_hat: t_e,
            q_ref: reference.map_or(f64::NAN, |r| r.0),
            qd_ref: reference.map_or(f64::NAN, |r| r.1),
            torque,
            ..SlaveOutputs::nan()
        };
        let terms = &self.joint.terms;
        let aux = [q_d, terms.r, terms.network, self.joint.law.weight_norm()];
        let out = self.link.send_feedback((q, qd, t_e), torque, aux);
        Ok((torque, out))
    }

    link_in_field!(SlaveSide);
}
