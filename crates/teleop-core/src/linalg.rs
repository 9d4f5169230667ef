//! Small dense linear algebra for the per-tick path, on nalgebra's static matrices.
//! Nothing here allocates.

use nalgebra::SMatrix;

/// Degree of the truncated Taylor series in [`expm_taylor`].
pub const TAYLOR_DEGREE: usize = 12;
/// [`expm_taylor`] halves its argument until the 1-norm is at most this.
pub const TAYLOR_THETA: f64 = 0.25;

/// Whether the symmetric matrix `p` (its lower triangle is read) is positive definite:
/// a Cholesky factorisation on a stack copy that stops at the first pivot that is not
/// positive (or not a number). `S³/6` multiply–adds, `S` square roots; no allocation
/// (nalgebra's factorisation, for `S > 8`).
pub fn is_positive_definite<const S: usize>(p: &SMatrix<f64, S, S>) -> bool {
    // Column-major storage: entry (i, j) at i + S·j. The factor overwrites the copy's
    // lower triangle, column by column.
    let mut a = [0.0_f64; 64];
    if S > 8 {
        return p.cholesky().is_some();
    }
    let src = p.as_slice();
    a[..S * S].copy_from_slice(src);
    for j in 0..S {
        let mut d = a[j + S * j];
        for k in 0..j {
            let l = a[j + S * k];
            d -= l * l;
        }
        // Refuses a NaN pivot too.
        if d.is_nan() || d <= 0.0 {
            return false;
        }
        let ljj = d.sqrt();
        a[j + S * j] = ljj;
        let inv = 1.0 / ljj;
        for i in (j + 1)..S {
            let mut v = a[i + S * j];
            for k in 0..j {
                v -= a[i + S * k] * a[j + S * k];
            }
            a[i + S * j] = v * inv;
        }
    }
    true
}

/// 1-norm (largest absolute column sum) of a square matrix.
pub fn norm1<const S: usize>(m: &SMatrix<f64, S, S>) -> f64 {
    let mut nrm = 0.0_f64;
    for j in 0..S {
        let mut col = 0.0;
        for i in 0..S {
            col += m[(i, j)].abs();
        }
        nrm = nrm.max(col);
    }
    nrm
}

/// Matrix exponential by a degree-[`TAYLOR_DEGREE`] Taylor series with scaling and
/// squaring: `m` is halved `s` times until `‖m‖₁/2^s ≤ TAYLOR_THETA` (truncation error
/// below `0.25¹³/13! ≈ 2·10⁻¹⁸` relative), the series is evaluated in Horner form and the
/// result squared `s` times (at most 64).
///
/// Meant for the small, well-scaled matrices of the per-tick path (the delay observer's
/// `[[A₁, B₁], [0, 0]]·dt/τ` has a 1-norm well below 1), where it costs `TAYLOR_DEGREE`
/// products; [`crate::estimation::pade::expm`] is the general-purpose routine.
pub fn expm_taylor<const S: usize>(m: &SMatrix<f64, S, S>) -> SMatrix<f64, S, S> {
    let mut nrm = norm1(m);
    let mut s = 0_i32;
    while nrm > TAYLOR_THETA && s < 64 {
        nrm *= 0.5;
        s += 1;
    }
    let ms = m * 0.5_f64.powi(s);
    let eye = SMatrix::<f64, S, S>::identity();
    let mut e = eye;
    for k in (1..=TAYLOR_DEGREE).rev() {
        e = eye + (ms * e) / (k as f64);
    }
    for _ in 0..s {
        e = e * e;
    }
    e
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn positive_definiteness_agrees_with_nalgebras_cholesky() {
        let mut p = SMatrix::<f64, 3, 3>::new(4.0, 1.0, 0.5, 1.0, 3.0, 0.2, 0.5, 0.2, 2.0);
        assert!(is_positive_definite(&p) && p.cholesky().is_some());
        p[(2, 2)] = -0.1;
        assert!(!is_positive_definite(&p) && p.cholesky().is_none());
        p[(2, 2)] = f64::NAN;
        assert!(!is_positive_definite(&p));
        // Singular: a zero pivot is not positive.
        let q = SMatrix::<f64, 2, 2>::new(1.0, 1.0, 1.0, 1.0);
        assert!(!is_positive_definite(&q));
    }
    use nalgebra::{DMatrix, Matrix2, Matrix3};

    #[test]
    fn rotation_generator_exponentiates_to_rotation() {
        let t = 0.7_f64;
        let m = Matrix2::new(0.0, -t, t, 0.0);
        let e = expm_taylor(&m);
        let want = Matrix2::new(t.cos(), -t.sin(), t.sin(), t.cos());
        assert!((e - want).norm() < 1e-15);
    }

    #[test]
    fn agrees_with_general_expm_on_large_norm() {
        let m = Matrix3::new(-3.0, 1.5, 0.2, 0.0, -12.0, 4.0, 1.0, 0.5, -0.3);
        let e = expm_taylor(&m);
        let d = crate::estimation::pade::expm(&DMatrix::from_fn(3, 3, |i, j| m[(i, j)])).unwrap();
        let rel = (DMatrix::from_fn(3, 3, |i, j| e[(i, j)]) - &d).norm() / d.norm();
        assert!(rel < 1e-12, "relative difference {rel}");
    }
}
