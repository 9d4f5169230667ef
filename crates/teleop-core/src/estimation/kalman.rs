//! Kalman-filter building blocks shared by the observers: the measurement update in
//! Joseph form with a factored innovation covariance.
//!
//! Everything here works on nalgebra's static matrices and allocates nothing.

use nalgebra::{SMatrix, SVector};

use crate::linalg::all_finite;
use crate::{Error, Result};

/// Replace `p` by its symmetric part `(P + Pᵀ)/2`, in place.
pub fn symmetrize<const S: usize>(p: &mut SMatrix<f64, S, S>) {
    for i in 0..S {
        for j in (i + 1)..S {
            let m = 0.5 * (p[(i, j)] + p[(j, i)]);
            p[(i, j)] = m;
            p[(j, i)] = m;
        }
    }
}

/// Fuse one measurement into `(x, P)`.
///
/// `S = H P Hᵀ + R` is Cholesky-factored (never inverted), `K = P Hᵀ S⁻¹`,
/// `x ← x + K ν`, `P ← (I − K H) P (I − K H)ᵀ + K R Kᵀ`, then symmetrised (Joseph form:
/// the covariance stays symmetric positive semi-definite whatever the rounding of `K`).
///
/// Returns the normalised innovation squared `νᵀ S⁻¹ ν`. Fails with
/// [`Error::Numerical`] (leaving `x` and `P` untouched) when `S` is not positive definite
/// or the result is not finite. Allocates nothing (on failure, the error's message does).
pub fn joseph_update<const S: usize, const M: usize>(
    x: &mut SVector<f64, S>,
    p: &mut SMatrix<f64, S, S>,
    innovation: &SVector<f64, M>,
    h: &SMatrix<f64, M, S>,
    r: &SMatrix<f64, M, M>,
) -> Result<f64> {
    joseph_update_partial(x, p, innovation, h, r, &[true; S])
}

/// [`joseph_update`] with some states held: the gain's rows where `update[i]` is `false`
/// are set to zero (a Schmidt or "consider" update). Those states keep their estimate and
/// variance, while their correlations with the updated states are carried correctly; the
/// Joseph form is exact for any gain, so `P` stays symmetric positive semi-definite.
/// Returns the normalised innovation squared.
pub fn joseph_update_partial<const S: usize, const M: usize>(
    x: &mut SVector<f64, S>,
    p: &mut SMatrix<f64, S, S>,
    innovation: &SVector<f64, M>,
    h: &SMatrix<f64, M, S>,
    r: &SMatrix<f64, M, M>,
    update: &[bool; S],
) -> Result<f64> {
    let pht = *p * h.transpose();
    let (k, nis) = gain(h * pht + r, &pht, innovation, update)?;
    // The Joseph form (I − KH) P (I − KH)ᵀ + K R Kᵀ, with I − KH the identity less a
    // rank-M matrix: A = P − K (H P), then A (I − KH)ᵀ = A − (A Hᵀ) Kᵀ. The same product,
    // in O(M S²) instead of O(S³).
    let a = *p - k * (h * *p);
    let p_new = a - (a * h.transpose()) * k.transpose() + k * r * k.transpose();
    commit(x, p, k, innovation, p_new, nis)
}

/// The gain `K = P Hᵀ S⁻¹` (its rows zeroed where `update` is false) and the normalised
/// innovation squared, from `S = H P Hᵀ + R` and `P Hᵀ`: the first half of both updates.
fn gain<const S: usize, const M: usize>(
    s: SMatrix<f64, M, M>,
    pht: &SMatrix<f64, S, M>,
    innovation: &SVector<f64, M>,
    update: &[bool; S],
) -> Result<(SMatrix<f64, S, M>, f64)> {
    let chol = s
        .cholesky()
        .ok_or_else(|| Error::numerical("innovation covariance is not positive definite"))?;
    let mut k = chol.solve(&pht.transpose()).transpose();
    for (i, &u) in update.iter().enumerate() {
        if !u {
            k.row_mut(i).fill(0.0);
        }
    }
    let z = chol
        .l_dirty()
        .solve_lower_triangular(innovation)
        .ok_or_else(|| Error::numerical("singular Cholesky factor"))?;
    Ok((k, z.norm_squared()))
}

/// The last step of both updates: `P` symmetrised, `x + K·innovation`, both kept only if
/// every value (and the NIS) is finite.
fn commit<const S: usize, const M: usize>(
    x: &mut SVector<f64, S>,
    p: &mut SMatrix<f64, S, S>,
    k: SMatrix<f64, S, M>,
    innovation: &SVector<f64, M>,
    mut p_new: SMatrix<f64, S, S>,
    nis: f64,
) -> Result<f64> {
    symmetrize(&mut p_new);
    let x_new = *x + k * innovation;
    if !nis.is_finite() || !all_finite(x_new.as_slice()) || !all_finite(p_new.as_slice()) {
        return Err(Error::numerical(
            "measurement update produced a non-finite value",
        ));
    }
    *x = x_new;
    *p = p_new;
    Ok(nis)
}

/// [`joseph_update_partial`] for the measurement matrix `H = [I_M 0]` (the first `M` states
/// measured, as the IEAOB's position readings are), without forming `H`: every product by
/// `H` is a selection of rows or columns, so only the terms that are not exact zeros are
/// computed, in the dense products' order. Bit for bit the general update with that `H`
/// (a unit test holds them equal), in a fraction of its work. Allocates nothing.
pub fn joseph_update_selector<const S: usize, const M: usize>(
    x: &mut SVector<f64, S>,
    p: &mut SMatrix<f64, S, S>,
    innovation: &SVector<f64, M>,
    r: &SMatrix<f64, M, M>,
    update: &[bool; S],
) -> Result<f64> {
    // P Hᵀ: the first M columns of P; S = H P Hᵀ + R.
    let pht: SMatrix<f64, S, M> = p.fixed_columns::<M>(0).into_owned();
    let (k, nis) = gain(pht.fixed_rows::<M>(0) + r, &pht, innovation, update)?;
    // A = P − K (H P), H P the first M rows of P.
    let mut a = *p;
    for j in 0..S {
        for i in 0..S {
            let mut v = k[(i, 0)] * p[(0, j)];
            for m in 1..M {
                v += k[(i, m)] * p[(m, j)];
            }
            a[(i, j)] -= v;
        }
    }
    // K R.
    let mut kr = SMatrix::<f64, S, M>::zeros();
    for m in 0..M {
        for i in 0..S {
            let mut v = k[(i, 0)] * r[(0, m)];
            for l in 1..M {
                v += k[(i, l)] * r[(l, m)];
            }
            kr[(i, m)] = v;
        }
    }
    // A − (A Hᵀ) Kᵀ + (K R) Kᵀ, A Hᵀ the first M columns of A.
    let mut p_new = SMatrix::<f64, S, S>::zeros();
    for j in 0..S {
        for i in 0..S {
            let mut ak = a[(i, 0)] * k[(j, 0)];
            let mut rk = kr[(i, 0)] * k[(j, 0)];
            for m in 1..M {
                ak += a[(i, m)] * k[(j, m)];
                rk += kr[(i, m)] * k[(j, m)];
            }
            p_new[(i, j)] = a[(i, j)] - ak + rk;
        }
    }
    commit(x, p, k, innovation, p_new, nis)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix1, Matrix2, Vector1, Vector2};

    /// Whether `a` and `b` hold the same floats, bit for bit.
    fn same_bits(a: &[f64], b: &[f64]) -> bool {
        a.len() == b.len() && a.iter().zip(b).all(|(u, v)| u.to_bits() == v.to_bits())
    }

    /// One scalar state `N(x, p)` updated by the measurement `1` of it (`H = 1`) with
    /// variance `r`: the estimate and variance after, and what [`joseph_update`] returned.
    fn scalar_update(x: f64, p: f64, r: f64) -> (f64, f64, Result<f64>) {
        let mut x = Vector1::new(x);
        let mut p = Matrix1::new(p);
        let nis = joseph_update(
            &mut x,
            &mut p,
            &Vector1::new(1.0),
            &Matrix1::new(1.0),
            &Matrix1::new(r),
        );
        (x[0], p[(0, 0)], nis)
    }

    #[test]
    fn selector_update_is_the_general_update_bit_for_bit() {
        use nalgebra::{Matrix6, Vector6};
        let m = Matrix6::from_fn(|i, j| ((i * 6 + j) as f64 * 0.37).sin());
        let p = m * m.transpose() * 1e-3 + Matrix6::identity() * 1e-6;
        let x = Vector6::from_fn(|i, _| (i as f64 * 0.9).cos());
        let mut h = SMatrix::<f64, 1, 6>::zeros();
        h[(0, 0)] = 1.0;
        let r = Matrix1::new(1e-8);
        let nu = Vector1::new(3e-4);
        for upd in [[true; 6], [true, true, false, false, false, true]] {
            let (mut x1, mut p1, mut x2, mut p2) = (x, p, x, p);
            let a = joseph_update_partial(&mut x1, &mut p1, &nu, &h, &r, &upd).unwrap();
            let b = joseph_update_selector(&mut x2, &mut p2, &nu, &r, &upd).unwrap();
            assert_eq!(a.to_bits(), b.to_bits());
            assert!(same_bits(x1.as_slice(), x2.as_slice()));
            assert!(same_bits(p1.as_slice(), p2.as_slice()));
        }
        // Two readings.
        let mut h2 = SMatrix::<f64, 2, 6>::zeros();
        h2[(0, 0)] = 1.0;
        h2[(1, 1)] = 1.0;
        let r2 = Matrix2::new(1e-8, 1e-10, 1e-10, 2e-8);
        let nu2 = Vector2::new(3e-4, -1e-3);
        let (mut x1, mut p1, mut x2, mut p2) = (x, p, x, p);
        let a = joseph_update_partial(&mut x1, &mut p1, &nu2, &h2, &r2, &[true; 6]).unwrap();
        let b = joseph_update_selector(&mut x2, &mut p2, &nu2, &r2, &[true; 6]).unwrap();
        assert_eq!(a.to_bits(), b.to_bits());
        assert!(same_bits(x1.as_slice(), x2.as_slice()));
        assert!(same_bits(p1.as_slice(), p2.as_slice()));
    }

    #[test]
    fn partial_update_with_all_states_is_the_full_update() {
        let h = nalgebra::SMatrix::<f64, 1, 2>::new(1.0, 0.0);
        let (mut x1, mut p1) = (Vector2::new(1.0, -1.0), Matrix2::new(2.0, 0.5, 0.5, 1.0));
        let (mut x2, mut p2) = (x1, p1);
        let nu = Vector1::new(0.3);
        let r = Matrix1::new(0.1);
        joseph_update(&mut x1, &mut p1, &nu, &h, &r).unwrap();
        joseph_update_partial(&mut x2, &mut p2, &nu, &h, &r, &[true, true]).unwrap();
        assert_eq!(x1, x2);
        assert_eq!(p1, p2);
        // Holding state 1: its estimate and variance do not move.
        let (mut x3, mut p3) = (Vector2::new(1.0, -1.0), Matrix2::new(2.0, 0.5, 0.5, 1.0));
        joseph_update_partial(&mut x3, &mut p3, &nu, &h, &r, &[true, false]).unwrap();
        assert_eq!(x3[1], -1.0);
        assert_eq!(p3[(1, 1)], 1.0);
        assert!(p3[(0, 0)] < 2.0);
        assert!(p3.symmetric_eigenvalues().min() > 0.0);
    }

    #[test]
    fn scalar_update_matches_textbook() {
        // Prior N(0, 4), measurement 1 with variance 1: posterior mean 0.8, variance 0.8.
        let (x, p, nis) = scalar_update(0.0, 4.0, 1.0);
        let nis = nis.unwrap();
        assert!((x - 0.8).abs() < 1e-15);
        assert!((p - 0.8).abs() < 1e-15);
        assert!((nis - 0.2).abs() < 1e-15);
    }

    #[test]
    fn partial_observation_keeps_symmetry_and_shrinks_covariance() {
        let mut x = Vector2::new(1.0, -1.0);
        let mut p = Matrix2::new(2.0, 0.5, 0.5, 1.0);
        let p0 = p;
        let h = nalgebra::SMatrix::<f64, 1, 2>::new(1.0, 0.0);
        joseph_update(&mut x, &mut p, &Vector1::new(0.3), &h, &Matrix1::new(0.1)).unwrap();
        assert_eq!(p[(0, 1)], p[(1, 0)]);
        assert!(p[(0, 0)] < p0[(0, 0)] && p[(1, 1)] < p0[(1, 1)]);
        assert!(p.cholesky().is_some());
    }

    #[test]
    fn indefinite_innovation_covariance_is_an_error_and_leaves_state() {
        let (x, p, e) = scalar_update(2.0, 1.0, -5.0);
        assert!(matches!(e, Err(Error::Numerical { .. })));
        assert_eq!(x, 2.0);
        assert_eq!(p, 1.0);
    }
}
