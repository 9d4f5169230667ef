//! Checks of settings, each returning [`Error::Config`] that names the field and value.
//!
//! These run when an object is built or reconfigured, not on the per-tick path; [`spd`]
//! allocates one copy of its matrix, the others do not allocate unless they fail.

use nalgebra::{DMatrix, Dim, Matrix, RawStorage};

use crate::error::{Error, Result};

/// Relative tolerance of the symmetry check in [`spd`]: `|a_ij − a_ji| ≤ SYMMETRY_RTOL ·
/// max |a_kl|`.
pub const SYMMETRY_RTOL: f64 = 1e-12;

/// `[("a", s.a), ("b", s.b), ...]`: fields of `s` paired with their names as spelt, for a
/// loop that checks (or exports) several fields alike without stating each name twice.
///
/// ```
/// struct Gains { k_p: f64, k_v: f64 }
/// let g = Gains { k_p: 0.5, k_v: 5.0 };
/// assert_eq!(teleop_core::named_fields!(g, k_p, k_v), [("k_p", 0.5), ("k_v", 5.0)]);
/// ```
#[macro_export]
macro_rules! named_fields {
    ($s:expr, $($field:ident),+ $(,)?) => {
        [$((stringify!($field), $s.$field)),+]
    };
}

/// `"{prefix}.{name}"`, or `name` alone when the prefix is empty: the name of a field
/// of the table at `prefix`.
pub fn join(prefix: &str, name: &str) -> String {
    if prefix.is_empty() {
        name.to_string()
    } else {
        format!("{prefix}.{name}")
    }
}

/// `v` is finite (not NaN, not ±∞).
pub fn finite(field: &str, v: f64) -> Result<()> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(Error::config(field, v, "must be finite"))
    }
}

/// `v` is finite and `> 0`.
pub fn positive(field: &str, v: f64) -> Result<()> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(Error::config(field, v, "must be finite and > 0"))
    }
}

/// `v` is finite and `≥ 0`.
pub fn nonnegative(field: &str, v: f64) -> Result<()> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(Error::config(field, v, "must be finite and >= 0"))
    }
}

/// `v` is a torque limit: finite and `> 0`, or `+∞` for none.
pub fn torque_limit(field: &str, v: f64) -> Result<()> {
    if v == f64::INFINITY {
        Ok(())
    } else {
        positive(field, v)
    }
}

/// `p` is a probability: finite and in `[0, 1]`.
pub fn probability(field: &str, p: f64) -> Result<()> {
    if p.is_finite() && (0.0..=1.0).contains(&p) {
        Ok(())
    } else {
        Err(Error::config(field, p, "must be a probability in [0, 1]"))
    }
}

/// Every value of `xs` is finite; the error names the index (`"times[3]"`).
pub fn finite_each(field: &str, xs: &[f64]) -> Result<()> {
    for (i, &v) in xs.iter().enumerate() {
        finite(&format!("{field}[{i}]"), v)?;
    }
    Ok(())
}

/// `ts` is strictly increasing; the error names the first value that is not
/// (`"times[3]"`).
pub fn increasing(field: &str, ts: &[f64]) -> Result<()> {
    for i in 1..ts.len() {
        if ts[i] <= ts[i - 1] {
            return Err(Error::config(
                format!("{field}[{i}]"),
                ts[i],
                format!("must be > {field}[{}] = {}", i - 1, ts[i - 1]),
            ));
        }
    }
    Ok(())
}

/// `lo ≤ n ≤ hi` (an order, a number of joints, ...).
pub fn order_in(field: &str, n: usize, lo: usize, hi: usize) -> Result<()> {
    if (lo..=hi).contains(&n) {
        Ok(())
    } else {
        Err(Error::config(
            field,
            n,
            format!("must be an integer in {lo}..={hi}"),
        ))
    }
}

/// Both finite and `a < b` (e.g. `tau_min < tau_max`); the error names `field_a`.
pub fn less_than(field_a: &str, a: f64, field_b: &str, b: f64) -> Result<()> {
    finite(field_a, a)?;
    finite(field_b, b)?;
    if a < b {
        Ok(())
    } else {
        Err(Error::config(
            field_a,
            a,
            format!("must be < {field_b} = {b}"),
        ))
    }
}

/// Every entry of the diagonal `d` is finite and `≥ 0`; the error names the index
/// (`"q[3]"`).
pub fn diag_nonneg(field: &str, d: &[f64]) -> Result<()> {
    for (i, &v) in d.iter().enumerate() {
        if !(v.is_finite() && v >= 0.0) {
            return Err(Error::config(
                format!("{field}[{i}]"),
                v,
                "must be finite and >= 0",
            ));
        }
    }
    Ok(())
}

/// Every entry of the diagonal `d` is finite and `> 0`; the error names the index
/// (`"r[0]"`).
pub fn diag_positive(field: &str, d: &[f64]) -> Result<()> {
    for (i, &v) in d.iter().enumerate() {
        if !(v.is_finite() && v > 0.0) {
            return Err(Error::config(
                format!("{field}[{i}]"),
                v,
                "must be finite and > 0",
            ));
        }
    }
    Ok(())
}

/// `m` is square, finite, symmetric (relative to its largest entry, see
/// [`SYMMETRY_RTOL`]) and positive definite (its Cholesky factorisation exists).
///
/// Accepts any nalgebra matrix, fixed-size or dynamic. Allocates one `n × n` copy.
pub fn spd<R: Dim, C: Dim, S: RawStorage<f64, R, C>>(
    field: &str,
    m: &Matrix<f64, R, C, S>,
) -> Result<()> {
    spd_dense(field, square_copy(field, m)?)
}

/// As [`spd`], for an `n × n` matrix stored row-major in `data` (length `n²`).
pub fn spd_row_major(field: &str, data: &[f64], n: usize) -> Result<()> {
    if n == 0 || data.len() != n * n {
        return Err(Error::config(
            field,
            format!("{} values", data.len()),
            format!(
                "must hold n*n = {} values of a non-empty square matrix",
                n * n
            ),
        ));
    }
    spd_dense(field, DMatrix::from_row_slice(n, n, data))
}

fn spd_dense(field: &str, a: DMatrix<f64>) -> Result<()> {
    let n = a.nrows();
    finite_symmetric(field, &a)?;
    if a.cholesky().is_none() {
        return Err(Error::config(
            field,
            format!("{n}x{n} matrix"),
            "must be positive definite (Cholesky failed)",
        ));
    }
    Ok(())
}

/// A dynamic copy of `m`, refused unless it is square and non-empty.
fn square_copy<R: Dim, C: Dim, S: RawStorage<f64, R, C>>(
    field: &str,
    m: &Matrix<f64, R, C, S>,
) -> Result<DMatrix<f64>> {
    let (n, nc) = m.shape();
    if n != nc || n == 0 {
        return Err(Error::config(
            field,
            format!("{n}x{nc} matrix"),
            "must be a non-empty square matrix",
        ));
    }
    Ok(DMatrix::from_fn(n, n, |i, j| m[(i, j)]))
}

/// Every entry finite and the matrix symmetric; returns the largest absolute entry.
fn finite_symmetric(field: &str, a: &DMatrix<f64>) -> Result<f64> {
    let n = a.nrows();
    let mut scale = 0.0_f64;
    for i in 0..n {
        for j in 0..n {
            let v = a[(i, j)];
            if !v.is_finite() {
                return Err(Error::config(
                    format!("{field}[{i},{j}]"),
                    v,
                    "must be finite",
                ));
            }
            scale = scale.max(v.abs());
        }
    }
    for i in 0..n {
        for j in (i + 1)..n {
            if (a[(i, j)] - a[(j, i)]).abs() > SYMMETRY_RTOL * scale {
                return Err(Error::config(
                    format!("{field}[{i},{j}]"),
                    a[(i, j)],
                    format!("must equal {field}[{j},{i}] = {} (symmetric)", a[(j, i)]),
                ));
            }
        }
    }
    Ok(scale)
}

/// `m` is square, finite, symmetric (as in [`spd`]) and positive semi-definite: its
/// smallest eigenvalue is `≥ −n·ε·max|m_ij|` (a zero covariance is allowed).
///
/// Accepts any nalgebra matrix. Allocates one `n × n` copy and its eigen-decomposition.
pub fn psd<R: Dim, C: Dim, S: RawStorage<f64, R, C>>(
    field: &str,
    m: &Matrix<f64, R, C, S>,
) -> Result<()> {
    let a = square_copy(field, m)?;
    let n = a.nrows();
    let scale = finite_symmetric(field, &a)?;
    let eig_min = a.symmetric_eigenvalues().min();
    if eig_min < -(n as f64) * f64::EPSILON * scale {
        return Err(Error::config(
            field,
            format!("{n}x{n} matrix"),
            format!("must be positive semi-definite (smallest eigenvalue {eig_min:e})"),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::field_of;
    use nalgebra::Matrix2;

    #[test]
    fn finite_refuses_nan_and_inf() {
        assert!(finite("x", 0.0).is_ok());
        assert!(finite("x", -3.0).is_ok());
        assert_eq!(field_of(finite("x", f64::NAN)), "x");
        assert_eq!(field_of(finite("x", f64::NEG_INFINITY)), "x");
    }

    #[test]
    fn positive_and_nonnegative() {
        assert!(positive("tau", 1e-300).is_ok());
        assert_eq!(field_of(positive("tau", 0.0)), "tau");
        assert_eq!(field_of(positive("tau", f64::INFINITY)), "tau");
        assert!(nonnegative("r", 0.0).is_ok());
        assert_eq!(field_of(nonnegative("r", -1e-300)), "r");
        assert_eq!(field_of(nonnegative("r", f64::NAN)), "r");
    }

    #[test]
    fn order_in_is_inclusive() {
        assert!(order_in("order", 1, 1, 10).is_ok());
        assert!(order_in("order", 10, 1, 10).is_ok());
        assert_eq!(field_of(order_in("order", 0, 1, 10)), "order");
        let e = order_in("order", 11, 1, 10).unwrap_err();
        assert_eq!(
            e,
            Error::config("order", 11, "must be an integer in 1..=10")
        );
    }

    #[test]
    fn less_than_names_first_field() {
        assert!(less_than("tau_min", 0.01, "tau_max", 0.5).is_ok());
        let e = less_than("tau_min", 0.5, "tau_max", 0.5).unwrap_err();
        assert_eq!(e, Error::config("tau_min", 0.5, "must be < tau_max = 0.5"));
        assert_eq!(field_of(less_than("a", 0.0, "b", f64::NAN)), "b");
    }

    #[test]
    fn diagonals_name_the_index() {
        assert!(diag_nonneg("q", &[0.0, 1.0]).is_ok());
        assert_eq!(field_of(diag_nonneg("q", &[0.0, 1.0, 2.0, -1.0])), "q[3]");
        assert!(diag_positive("r", &[1e-9]).is_ok());
        assert_eq!(field_of(diag_positive("r", &[1.0, 0.0])), "r[1]");
        assert_eq!(field_of(diag_positive("r", &[f64::NAN])), "r[0]");
    }

    #[test]
    fn spd_accepts_spd_and_refuses_the_rest() {
        assert!(spd("p0", &Matrix2::new(2.0, 1.0, 1.0, 2.0)).is_ok());
        assert!(spd("p0", &DMatrix::<f64>::identity(6, 6)).is_ok());
        // Indefinite.
        assert_eq!(field_of(spd("p0", &Matrix2::new(1.0, 2.0, 2.0, 1.0))), "p0");
        // Not symmetric.
        assert_eq!(
            field_of(spd("p0", &Matrix2::new(2.0, 1.0, 1.1, 2.0))),
            "p0[0,1]"
        );
        // Asymmetry within the relative tolerance passes.
        assert!(spd("p0", &Matrix2::new(2.0, 1.0, 1.0 + 1e-15, 2.0)).is_ok());
        // Non-finite, non-square, empty.
        assert_eq!(
            field_of(spd("p0", &Matrix2::new(f64::NAN, 0.0, 0.0, 1.0))),
            "p0[0,0]"
        );
        assert_eq!(field_of(spd("p0", &DMatrix::<f64>::zeros(2, 3))), "p0");
        assert_eq!(field_of(spd("p0", &DMatrix::<f64>::zeros(0, 0))), "p0");
    }

    #[test]
    fn spd_row_major_checks_length() {
        assert!(spd_row_major("r", &[4.0, 1.0, 1.0, 3.0], 2).is_ok());
        assert_eq!(field_of(spd_row_major("r", &[4.0, 1.0, 1.0], 2)), "r");
        assert_eq!(
            field_of(spd_row_major("r", &[4.0, 1.0, 0.0, 3.0], 2)),
            "r[0,1]"
        );
    }
}
