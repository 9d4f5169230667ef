//! Robot models: the rigid-body terms of (1) and the partial derivatives that the
//! IEAOB's Jacobian (22b) needs.
//!
//! A model with `N` joints and `P` inertial parameters `θ` gives `M(q, θ)`, the
//! Coriolis/centripetal torque `V(q, q̇, θ) q̇` and `g(q, θ)`. Friction (2) is common to all
//! models and lives in the observer, whose states include its coefficients.
//!
//! Everything here works on nalgebra's static matrices and allocates nothing.

use nalgebra::{SMatrix, SVector};

use crate::{validate, Result};

/// The rigid-body part of a manipulator model, eq. (1) without friction.
///
/// Derivatives are of the torques, with the acceleration `a` held fixed where it appears
/// (`∂(M(q, θ) a)/∂q`), which is how (22b) uses them:
/// `F21 = −M⁻¹(∂(M a)/∂q + ∂(V q̇)/∂q + ∂g/∂q)` at `a = q̈`.
pub trait RobotModel<const N: usize, const P: usize> {
    /// Inertia matrix `M(q, θ)`, symmetric positive definite for a valid `θ` (Property 1).
    fn inertia(&self, q: &SVector<f64, N>, theta: &SVector<f64, P>) -> SMatrix<f64, N, N>;

    /// Coriolis/centripetal torque `V(q, q̇, θ) q̇`.
    fn coriolis_torque(
        &self,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
        theta: &SVector<f64, P>,
    ) -> SVector<f64, N>;

    /// Gravity torque `g(q, θ)`.
    fn gravity(&self, q: &SVector<f64, N>, theta: &SVector<f64, P>) -> SVector<f64, N>;

    /// `∂(M(q, θ) a)/∂q` at fixed `a`.
    fn d_inertia_a_dq(
        &self,
        q: &SVector<f64, N>,
        theta: &SVector<f64, P>,
        a: &SVector<f64, N>,
    ) -> SMatrix<f64, N, N>;

    /// `∂(M(q, θ) a)/∂θ` at fixed `a`.
    fn d_inertia_a_dtheta(
        &self,
        q: &SVector<f64, N>,
        theta: &SVector<f64, P>,
        a: &SVector<f64, N>,
    ) -> SMatrix<f64, N, P>;

    /// `∂(V q̇)/∂q`.
    fn d_coriolis_dq(
        &self,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
        theta: &SVector<f64, P>,
    ) -> SMatrix<f64, N, N>;

    /// `∂(V q̇)/∂q̇`.
    fn d_coriolis_dqd(
        &self,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
        theta: &SVector<f64, P>,
    ) -> SMatrix<f64, N, N>;

    /// `∂(V q̇)/∂θ`.
    fn d_coriolis_dtheta(
        &self,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
        theta: &SVector<f64, P>,
    ) -> SMatrix<f64, N, P>;

    /// `∂g/∂q`.
    fn d_gravity_dq(&self, q: &SVector<f64, N>, theta: &SVector<f64, P>) -> SMatrix<f64, N, N>;

    /// `∂g/∂θ`.
    fn d_gravity_dtheta(&self, q: &SVector<f64, N>, theta: &SVector<f64, P>) -> SMatrix<f64, N, P>;

    /// Move `θ` back into the valid set (e.g. floor the inertia), in place. Called after
    /// every measurement update: a Kalman update can push an estimate anywhere.
    fn project(&self, theta: &mut SVector<f64, P>);

    /// The first entry of `θ` that is not valid, with the reason, or `None`.
    fn invalid_theta(&self, theta: &SVector<f64, P>) -> Option<(usize, &'static str)>;
}

/// The first actuated joint of a Phantom, eq. (37): `M q̈ + T_f = T ± T_ext`.
///
/// `N = 1`, `P = 1`, `θ = [M]`; no Coriolis or gravity term (the other joints are locked
/// at zero, section IV.A). The inertia estimate is floored at `m_min`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PhantomJoint1 {
    m_min: f64,
}

impl PhantomJoint1 {
    /// Default floor of the inertia estimate, kg·m² (0.2 % of the Phantom's 5·10⁻³).
    pub const DEFAULT_M_MIN: f64 = 1e-5;

    /// A joint whose inertia estimate is kept `≥ m_min` (finite, `> 0`).
    pub fn new(m_min: f64) -> Result<Self> {
        validate::positive("m_min", m_min)?;
        Ok(Self { m_min })
    }

    /// The floor of the inertia estimate.
    pub fn m_min(&self) -> f64 {
        self.m_min
    }
}

impl Default for PhantomJoint1 {
    fn default() -> Self {
        Self {
            m_min: Self::DEFAULT_M_MIN,
        }
    }
}

type V1 = SVector<f64, 1>;
type M1 = SMatrix<f64, 1, 1>;

impl RobotModel<1, 1> for PhantomJoint1 {
    fn inertia(&self, _q: &V1, theta: &V1) -> M1 {
        M1::new(theta[0])
    }

    fn coriolis_torque(&self, _q: &V1, _qd: &V1, _theta: &V1) -> V1 {
        V1::zeros()
    }

    fn gravity(&self, _q: &V1, _theta: &V1) -> V1 {
        V1::zeros()
    }

    fn d_inertia_a_dq(&self, _q: &V1, _theta: &V1, _a: &V1) -> M1 {
        M1::zeros()
    }

    fn d_inertia_a_dtheta(&self, _q: &V1, _theta: &V1, a: &V1) -> M1 {
        // ∂(M a)/∂M = a.
        M1::new(a[0])
    }

    fn d_coriolis_dq(&self, _q: &V1, _qd: &V1, _theta: &V1) -> M1 {
        M1::zeros()
    }

    fn d_coriolis_dqd(&self, _q: &V1, _qd: &V1, _theta: &V1) -> M1 {
        M1::zeros()
    }

    fn d_coriolis_dtheta(&self, _q: &V1, _qd: &V1, _theta: &V1) -> M1 {
        M1::zeros()
    }

    fn d_gravity_dq(&self, _q: &V1, _theta: &V1) -> M1 {
        M1::zeros()
    }

    fn d_gravity_dtheta(&self, _q: &V1, _theta: &V1) -> M1 {
        M1::zeros()
    }

    fn project(&self, theta: &mut V1) {
        // `max` also replaces a NaN by the floor; the observer refuses non-finite results
        // before they get here anyway.
        theta[0] = theta[0].max(self.m_min);
    }

    fn invalid_theta(&self, theta: &V1) -> Option<(usize, &'static str)> {
        if theta[0].is_finite() && theta[0] >= self.m_min {
            None
        } else {
            Some((0, "inertia must be finite and >= m_min"))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Error;

    #[test]
    fn floor_keeps_inertia_positive() {
        let m = PhantomJoint1::new(1e-4).unwrap();
        let mut th = V1::new(-3e-3);
        m.project(&mut th);
        assert_eq!(th[0], 1e-4);
        let mut th = V1::new(5e-3);
        m.project(&mut th);
        assert_eq!(th[0], 5e-3);
        assert!(m.invalid_theta(&V1::new(5e-3)).is_none());
        assert_eq!(m.invalid_theta(&V1::new(5e-5)).map(|e| e.0), Some(0));
        assert!(m.invalid_theta(&V1::new(f64::NAN)).is_some());
    }

    #[test]
    fn m_min_is_validated() {
        assert!(matches!(
            PhantomJoint1::new(0.0),
            Err(Error::Config { ref field, .. }) if field == "m_min"
        ));
        assert!(PhantomJoint1::new(f64::INFINITY).is_err());
        assert_eq!(
            PhantomJoint1::default().m_min(),
            PhantomJoint1::DEFAULT_M_MIN
        );
    }

    #[test]
    fn inertia_derivative_matches_finite_difference() {
        let m = PhantomJoint1::default();
        let q = V1::new(0.1);
        let a = V1::new(7.0);
        let th = V1::new(5e-3);
        let h = 1e-9;
        let fd = (m.inertia(&q, &V1::new(th[0] + h)) * a - m.inertia(&q, &V1::new(th[0] - h)) * a)
            / (2.0 * h);
        let an = m.d_inertia_a_dtheta(&q, &th, &a);
        assert!((fd[(0, 0)] - an[(0, 0)]).abs() < 1e-6 * a[0]);
    }
}
