//! Small dense linear algebra for the per-tick path, on nalgebra's static matrices.
//! Nothing here allocates.

use nalgebra::SMatrix;

/// Degree of the truncated Taylor series in [`expm_taylor`].
pub const TAYLOR_DEGREE: usize = 12;
/// [`expm_taylor`] halves its argument until the 1-norm is at most this.
pub const TAYLOR_THETA: f64 = 0.25;

/// Whether the symmetric matrix `p` (its lower triangle is read) is positive definite:
/// a Cholesky factorisation on the stack that stops at the first pivot that is not
/// positive (or not a number). `S³/6` multiply–adds, `S` square roots; no allocation
/// (nalgebra's factorisation, for `S > 8`).
///
/// Every loop runs over all `S` indices and skips the ones outside the triangle: with
/// fixed trip counts the compiler unrolls the loops whole and the skips vanish, where the
/// triangular loops (`for k in 0..j`) stayed loops and cost about three times the
/// instructions (`docs/performance.md`).
pub fn is_positive_definite<const S: usize>(p: &SMatrix<f64, S, S>) -> bool {
    if S > 8 {
        return p.cholesky().is_some();
    }
    // Column-major storage: entry (i, j) at i + S·j. The factor overwrites the copy's
    // lower triangle, column by column.
    let mut m = *p;
    let a = m.as_mut_slice();
    for j in 0..S {
        let mut d = a[j + S * j];
        for k in 0..S {
            if k < j {
                let l = a[j + S * k];
                d -= l * l;
            }
        }
        // Refuses a NaN pivot too.
        if d.is_nan() || d <= 0.0 {
            return false;
        }
        let ljj = d.sqrt();
        a[j + S * j] = ljj;
        let inv = 1.0 / ljj;
        for i in 0..S {
            if i > j {
                let mut v = a[i + S * j];
                for k in 0..S {
                    if k < j {
                        v -= a[i + S * k] * a[j + S * k];
                    }
                }
                a[i + S * j] = v * inv;
            }
        }
    }
    true
}

/// Whether every entry of `v` is finite (no NaN, no infinity), for the per-tick checks of
/// a state and its covariance (`m.as_slice()`): `x·0` is a zero for a finite `x` and NaN
/// otherwise, and a sum of them is zero exactly when all are; four running sums, no
/// branch per entry.
#[inline]
pub fn all_finite(v: &[f64]) -> bool {
    let mut acc = [0.0_f64; 4];
    let chunks = v.chunks_exact(4);
    let rest = chunks.remainder();
    for c in chunks {
        for i in 0..4 {
            acc[i] += c[i] * 0.0;
        }
    }
    let mut t = (acc[0] + acc[1]) + (acc[2] + acc[3]);
    for x in rest {
        t += x * 0.0;
    }
    t == 0.0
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

/// The scaling step of [`expm_taylor`] and [`expm_taylor_affine`]: the number `s` of
/// halvings (at most 64) that bring `‖m‖₁/2^s` to `TAYLOR_THETA` or below, and `m / 2^s`.
#[inline(always)]
fn taylor_scaling<const S: usize>(m: &SMatrix<f64, S, S>) -> (i32, SMatrix<f64, S, S>) {
    let mut nrm = norm1(m);
    let mut s = 0_i32;
    while nrm > TAYLOR_THETA && s < 64 {
        nrm *= 0.5;
        s += 1;
    }
    (s, m * 0.5_f64.powi(s))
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
    let (s, ms) = taylor_scaling(m);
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

/// [`expm_taylor`] of a matrix whose last row is zero (`[[A, b], [0, 0]]`, the
/// delay observer's augmented system): every power keeps the last row `[0 … 0 1]` of the
/// identity, so each product computes only the rows above it and skips the terms that
/// are exact zeros. Bit for bit [`expm_taylor`] on such a matrix (a unit test holds them
/// equal); `m`'s last row is not read.
pub fn expm_taylor_affine<const S: usize>(m: &SMatrix<f64, S, S>) -> SMatrix<f64, S, S> {
    let n = S - 1;
    let mut m = *m;
    for j in 0..S {
        m[(n, j)] = 0.0;
    }
    let (s, ms) = taylor_scaling(&m);
    let eye = SMatrix::<f64, S, S>::identity();
    let mut e = eye;
    let mut prod = eye;
    for k in (1..=TAYLOR_DEGREE).rev() {
        // ms's last row is zero: (ms e)'s is too, and e keeps the identity's.
        affine_top_mul(&ms, &e, &mut prod);
        let kf = k as f64;
        for j in 0..S {
            for i in 0..n {
                let one = if i == j { 1.0 } else { 0.0 };
                e[(i, j)] = one + prod[(i, j)] / kf;
            }
        }
    }
    for _ in 0..s {
        affine_top_mul(&e, &e, &mut prod);
        for j in 0..S {
            for i in 0..n {
                e[(i, j)] = prod[(i, j)];
            }
        }
    }
    e
}

/// `a · b` of two matrices whose last rows are `[0 … 0 1]` (that of `a` not read): the
/// rows above it into `out`, the terms that are exact zeros skipped.
#[inline(always)]
fn affine_top_mul<const S: usize>(
    a: &SMatrix<f64, S, S>,
    b: &SMatrix<f64, S, S>,
    out: &mut SMatrix<f64, S, S>,
) {
    let a = a.as_slice();
    let b = b.as_slice();
    let o = out.as_mut_slice();
    // Column-major: entry (i, j) at i + S·j.
    for j in 0..S {
        for i in 0..S - 1 {
            let mut v = a[i] * b[S * j];
            for k in 1..S - 1 {
                v += a[i + S * k] * b[k + S * j];
            }
            if j == S - 1 {
                v += a[i + S * (S - 1)];
            }
            o[i + S * j] = v;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn affine_exponential_is_the_taylor_exponential_bit_for_bit() {
        for (t, scale) in [(0.3, 0.01), (1.7, 0.2), (2.9, 3.0), (4.1, 40.0)] {
            let mut m =
                SMatrix::<f64, 4, 4>::from_fn(|i, j| ((i * 4 + j) as f64 * t).sin() * scale);
            for j in 0..4 {
                m[(3, j)] = 0.0;
            }
            let a = expm_taylor(&m);
            let b = expm_taylor_affine(&m);
            assert!(
                a.iter()
                    .zip(b.iter())
                    .all(|(x, y)| x.to_bits() == y.to_bits() || (*x == 0.0 && *y == 0.0)),
                "{a} {b}"
            );
        }
    }

    #[test]
    fn all_finite_finds_nan_and_infinities() {
        assert!(all_finite(&[0.0, -0.0, 1e308, -5e-324, f64::MAX]));
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            assert!(!all_finite(&[1.0, bad, 2.0]));
        }
        assert!(all_finite(&[]));
        for n in 1..12 {
            for at in 0..n {
                let mut v = vec![1.5; n];
                v[at] = f64::INFINITY;
                assert!(!all_finite(&v), "{n} {at}");
                v[at] = -f64::MAX;
                assert!(all_finite(&v), "{n} {at}");
            }
        }
    }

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
