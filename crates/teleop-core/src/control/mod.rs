//! The controllers of A1 (section III): the master law (24a) with the adaptive Smith
//! predictor (7) and the sliding-mode term (33)–(36), the slave law (24b), and the virtual
//! internal model (11)–(15) that feeds the predictor.
//!
//! [`master::Master`] and [`slave::Slave`] are separate objects with the per-tick API a real
//! 1 kHz loop calls: `step(measured_position, packet_in) -> (torque, packet_out)`, the
//! packets being the plain structs of [`packet`]. Nothing here knows about the simulated
//! plant or network (`crate::sim`).

pub mod any;
pub mod asp;
pub mod baselines;
pub mod filters;
pub mod limits;
pub mod link;
pub mod master;
pub mod packet;
pub mod safety;
pub mod slave;
pub mod smc;
pub mod vim;

use crate::{validate, Result};

/// The gains of the position and force controllers (25): `C_p(s) = K_v s + K_p`,
/// `C_f(s) = K_f`.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields)
)]
pub struct Gains {
    /// Position gain `K_p`, N·m/rad (`≥ 0`).
    pub k_p: f64,
    /// Velocity gain `K_v`, N·m·s/rad (`≥ 0`).
    pub k_v: f64,
    /// Force gain `K_f` (dimensionless, `> 0`).
    pub k_f: f64,
}

impl Gains {
    /// Section IV.A: `K_p = 0.5`, `K_v = 5`, `K_f = 0.8`.
    pub const PAPER: Gains = Gains {
        k_p: 0.5,
        k_v: 5.0,
        k_f: 0.8,
    };

    /// Check the gains; errors name `"{prefix}.k_p"` and so on.
    pub fn validate(&self, prefix: &str) -> Result<()> {
        validate::nonnegative(&format!("{prefix}.k_p"), self.k_p)?;
        validate::nonnegative(&format!("{prefix}.k_v"), self.k_v)?;
        validate::positive(&format!("{prefix}.k_f"), self.k_f)
    }
}

/// Estimated friction (23) with the observer's smooth sign: `v̂_c tanh(q̇/ε) + v̂_v q̇`.
///
/// The same smoothing as the IEAOB's model, so that the friction fed forward is the one
/// the observer identified.
pub fn friction(vv: f64, vc: f64, qd: f64, eps: f64) -> f64 {
    friction_of_sign(vv, vc, qd, (qd / eps).tanh())
}

/// (23) with the smooth sign `sign = tanh(q̇/ε)` given.
fn friction_of_sign(vv: f64, vc: f64, qd: f64, sign: f64) -> f64 {
    vc * sign + vv * qd
}

/// [`friction`] at the velocity `qd` with the smoothing of `ieaob`, its smooth sign taken
/// from the observer ([`Ieaob::smooth_sign`](crate::estimation::ieaob::Ieaob::smooth_sign),
/// which has it at hand for its own velocity estimate): the same value.
pub(crate) fn observer_friction(
    ieaob: &crate::estimation::ieaob::PhantomJoint1Ieaob,
    vv: f64,
    vc: f64,
    qd: f64,
) -> f64 {
    friction_of_sign(vv, vc, qd, ieaob.smooth_sign(0, qd))
}

/// Standard deviations of a 1-DOF IEAOB's parameter estimates `[M̂, v̂_v, v̂_c]`, from
/// the diagonal of its covariance.
pub fn param_sd(p: &nalgebra::SMatrix<f64, 6, 6>) -> [f64; 3] {
    [p[(2, 2)].sqrt(), p[(3, 3)].sqrt(), p[(4, 4)].sqrt()]
}

/// `x` clamped to `±limit`.
pub(crate) fn clamp_torque(x: f64, limit: f64) -> f64 {
    x.clamp(-limit, limit)
}
