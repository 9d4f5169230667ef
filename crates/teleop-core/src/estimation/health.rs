//! What every estimator checks of itself each tick (`docs/faults.md`, "Estimator
//! health"): its state and covariance finite, the covariance symmetric and positive
//! definite, and no variance beyond a bound. What "beyond a bound" means is the
//! estimator's own ([`crate::estimation::ieaob::Ieaob::check_health`],
//! [`crate::estimation::delay_observer::DelayObserver::check_health`]); the rest is here.
//! Nothing here allocates.

use nalgebra::{SMatrix, SVector};

/// Each variance may grow to this multiple of its bound's scale (for the IEAOB its
/// initial value `P₀`) before the health check calls the covariance unbounded.
pub const HEALTH_GROWTH: f64 = 1e8;

/// Largest relative asymmetry `max|P − Pᵀ| / max P_ii` the health check accepts.
pub const HEALTH_ASYMMETRY: f64 = 1e-9;

/// What a health check found wrong with an estimator's state or covariance.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HealthFault {
    /// A value of the state or of `P` is not finite.
    NonFinite,
    /// `P` is not symmetric.
    Asymmetric,
    /// `P` is not positive definite.
    Indefinite,
    /// A variance grew past its bound.
    Unbounded,
}

impl HealthFault {
    /// A name for logs and counters: `"non_finite"`, `"asymmetric"`, `"indefinite"`,
    /// `"unbounded"` (as the NumPy twins' `check_health`).
    pub fn as_str(self) -> &'static str {
        match self {
            HealthFault::NonFinite => "non_finite",
            HealthFault::Asymmetric => "asymmetric",
            HealthFault::Indefinite => "indefinite",
            HealthFault::Unbounded => "unbounded",
        }
    }
}

/// Whether a value of `x` or `p` is not finite.
#[inline]
pub fn non_finite<const S: usize>(x: &SVector<f64, S>, p: &SMatrix<f64, S, S>) -> bool {
    // One pass over the exponent bits, no branch per entry.
    !(crate::linalg::all_finite(x.as_slice()) && crate::linalg::all_finite(p.as_slice()))
}

/// For a finite `p`: [`HealthFault::Asymmetric`] beyond [`HEALTH_ASYMMETRY`] relative to
/// its largest variance, else [`HealthFault::Indefinite`] without a Cholesky factor
/// ([`crate::linalg::is_positive_definite`]), else `None`.
#[inline]
pub fn shape_fault<const S: usize>(p: &SMatrix<f64, S, S>) -> Option<HealthFault> {
    // Column-major: entry (i, j) at i + S·j. The scale is the largest variance: in a
    // covariance |P_ij| ≤ √(P_ii P_jj).
    let a = p.as_slice();
    let mut scale = 0.0_f64;
    let mut asym = 0.0_f64;
    for i in 0..S {
        scale = scale.max(a[i + S * i].abs());
        for j in (i + 1)..S {
            asym = asym.max((a[i + S * j] - a[j + S * i]).abs());
        }
    }
    if asym > HEALTH_ASYMMETRY * scale {
        return Some(HealthFault::Asymmetric);
    }
    if !crate::linalg::is_positive_definite(p) {
        return Some(HealthFault::Indefinite);
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix2, Vector2};

    #[test]
    fn finds_each_fault() {
        let x = Vector2::new(0.0, 1.0);
        let good = Matrix2::new(2.0, 1.0, 1.0, 2.0);
        assert!(!non_finite(&x, &good));
        assert_eq!(shape_fault(&good), None);
        assert!(non_finite(&Vector2::new(f64::NAN, 0.0), &good));
        assert!(non_finite(&x, &Matrix2::new(1.0, 0.0, 0.0, f64::INFINITY)));
        // Finite entries whose sum overflows are finite.
        assert!(!non_finite(&x, &Matrix2::new(1e308, 0.0, 0.0, 1e308)));
        assert_eq!(
            shape_fault(&Matrix2::new(2.0, 1.0, 1.1, 2.0)),
            Some(HealthFault::Asymmetric)
        );
        assert_eq!(
            shape_fault(&Matrix2::new(1.0, 2.0, 2.0, 1.0)),
            Some(HealthFault::Indefinite)
        );
        assert_eq!(HealthFault::Unbounded.as_str(), "unbounded");
    }
}
