//! The Padé model of a pure delay, eqs. (16)–(18), in state space, its exact derivative
//! with respect to the delay `τ`, and its zero-order-hold discretisation.
//!
//! Two realisations of the same transfer function are offered (see [`Realization`]):
//! the paper's controllable canonical form (18), and a τ-scaled form whose states all have
//! the units of the input `u` (DESIGN §3.6), which is the one a Kalman filter should use.
//!
//! Everything here allocates (`DMatrix`); it is meant for set-up and for tests, not the
//! per-tick path.

use core::str::FromStr;

use nalgebra::{DMatrix, DVector};

use crate::error::{Error, Result};
use crate::validate;

/// Highest Padé order accepted. Beyond it `c_n` falls below `1e-12` and the paper's
/// realisation has entries of order `τ⁻ⁿ / c_n`, far outside what `f64` handles well.
pub const MAX_ORDER: usize = 10;

/// The coefficients `c_0, …, c_n` of (16), `c_k = (2n−k)! n! / ((2n)! k! (n−k)!)`.
///
/// The paper prints `2n!`; it means `(2n)!` (DESIGN §3.2). Computed by the ratio
/// `c_{k+1}/c_k = (n−k) / ((2n−k)(k+1))` from `c_0 = 1`, so no factorial is formed.
/// Returns `n + 1` values; `order` must be in `1..=MAX_ORDER`.
pub fn pade_coefficients(order: usize) -> Result<Vec<f64>> {
    validate::order_in("order", order, 1, MAX_ORDER)?;
    let n = order;
    let mut c = Vec::with_capacity(n + 1);
    let mut ck = 1.0_f64;
    c.push(ck);
    for k in 0..n {
        ck *= (n - k) as f64 / (((2 * n - k) * (k + 1)) as f64); // (16)
        c.push(ck);
    }
    Ok(c)
}

/// Which state-space realisation of (16) to build.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Realization {
    /// Eq. (18) as printed: controllable canonical form in the paper's states `x`.
    Paper,
    /// The same transfer function in the states `w_i = (c_0/c_n) τ^{i−1−n} x_i`, each with
    /// the units of `u`: `A = A₁/τ`, `B = B₁/τ`, `C = C₁` constant, `D = (−1)ⁿ`.
    Scaled,
}

impl Realization {
    /// Its name as accepted by [`FromStr`]: `"paper"` or `"scaled"`.
    pub fn name(self) -> &'static str {
        match self {
            Realization::Paper => "paper",
            Realization::Scaled => "scaled",
        }
    }
}

impl FromStr for Realization {
    type Err = Error;

    /// `"paper"` or `"scaled"`; anything else is an [`Error::Config`] on `"realization"`.
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "paper" => Ok(Realization::Paper),
            "scaled" => Ok(Realization::Scaled),
            _ => Err(Error::config(
                "realization",
                format!("{s:?}"),
                "must be \"paper\" or \"scaled\"",
            )),
        }
    }
}

/// A continuous-time single-input single-output system `ẋ = A x + B u`, `y = C x + D u`.
#[derive(Debug, Clone, PartialEq)]
pub struct ContinuousSs {
    /// State matrix `A`, `n × n`.
    pub a: DMatrix<f64>,
    /// Input vector `B`, length `n`.
    pub b: DVector<f64>,
    /// Output vector `C` (the row `Cᵀ` stored as a column), length `n`.
    pub c: DVector<f64>,
    /// Feedthrough `D`.
    pub d: f64,
}

/// A discrete-time system `x⁺ = A_d x + B_d u`, `y = C x + D u`, sampled every `dt`.
#[derive(Debug, Clone, PartialEq)]
pub struct DiscreteSs {
    /// State matrix `A_d`, `n × n`.
    pub ad: DMatrix<f64>,
    /// Input vector `B_d`, length `n`.
    pub bd: DVector<f64>,
    /// Output vector `C`, length `n` (unchanged by the zero-order hold).
    pub c: DVector<f64>,
    /// Feedthrough `D` (unchanged by the zero-order hold).
    pub d: f64,
    /// Sampling period in seconds.
    pub dt: f64,
}

/// `(−1)^k`.
fn sign(k: usize) -> f64 {
    if k.is_multiple_of(2) {
        1.0
    } else {
        -1.0
    }
}

fn check(tau: f64, order: usize) -> Result<Vec<f64>> {
    let c = pade_coefficients(order)?;
    validate::positive("tau", tau)?;
    Ok(c)
}

/// `ss` itself, or an [`Error::Config`] on `tau` when one of its entries is not finite:
/// the entries grow as `τ⁻ⁿ` (paper) or `τ⁻¹`, `τ⁻²` (scaled, derivatives), so a tiny
/// `τ` overflows them (`pade_ss(1e-50, 10)`, `pade_ss_dtau(1e-200, 1)`).
fn finite_in_tau(ss: ContinuousSs, tau: f64, order: usize, what: &str) -> Result<ContinuousSs> {
    let finite =
        ss.a.iter()
            .chain(ss.b.iter())
            .chain(ss.c.iter())
            .all(|v| v.is_finite())
            && ss.d.is_finite();
    if finite {
        Ok(ss)
    } else {
        Err(Error::config(
            "tau",
            format!("{tau:e}"),
            format!("too small for order {order}: {what} would not be finite in f64"),
        ))
    }
}

/// The order-`n` Padé approximation of `e^{−τ s}` (16) as a state-space system.
///
/// [`Realization::Paper`] is (18): `A` has ones on the superdiagonal and last row
/// `−c_k/(c_n τ^{n−k})`, `B = e_n`, `C_k = ((−1)^k − (−1)^n) c_k/(c_n τ^{n−k})`,
/// `D = (−1)^n` (k = 0..n−1). [`Realization::Scaled`] is the same transfer function in
/// states of the units of `u`. `tau` must be finite and `> 0`, `order` in `1..=MAX_ORDER`;
/// a `tau` so small that an entry overflows (`τ⁻ⁿ/c_n` beyond `f64::MAX`) is an
/// [`Error::Config`] on `"tau"`.
pub fn pade_ss(tau: f64, order: usize, realization: Realization) -> Result<ContinuousSs> {
    let c = check(tau, order)?;
    let n = order;
    let cn = c[n];
    let d = sign(n);
    let mut a = DMatrix::zeros(n, n);
    let mut b = DVector::zeros(n);
    let mut cv = DVector::zeros(n);
    match realization {
        Realization::Paper => {
            for i in 0..n - 1 {
                a[(i, i + 1)] = 1.0;
            }
            for k in 0..n {
                let ak = c[k] / (cn * tau.powi((n - k) as i32));
                a[(n - 1, k)] = -ak; // (18) last row of A
                cv[k] = (sign(k) - d) * ak; // (18) C
            }
            b[n - 1] = 1.0; // (18) B = e_n
        }
        Realization::Scaled => {
            // T A T⁻¹, T B, C T⁻¹ with T = diag((c_0/c_n) τ^{i−1−n}): see docs/pade.md.
            for i in 0..n - 1 {
                a[(i, i + 1)] = 1.0 / tau;
            }
            for k in 0..n {
                a[(n - 1, k)] = -c[k] / (cn * tau);
                cv[k] = (sign(k) - d) * c[k] / c[0];
            }
            b[n - 1] = c[0] / (cn * tau);
        }
    }
    finite_in_tau(
        ContinuousSs { a, b, c: cv, d },
        tau,
        n,
        "the model's entries",
    )
}

/// The exact derivatives `(∂A/∂τ, ∂B/∂τ, ∂C/∂τ, ∂D/∂τ = 0)` of [`pade_ss`], returned in a
/// [`ContinuousSs`] whose fields hold the derivatives.
///
/// Paper: `∂A_{n,k}/∂τ = (n−k) c_k/(c_n τ^{n−k+1})`, `∂B = 0`, `∂C_k = −(n−k) C_k/τ`.
/// Scaled: `∂A = −A/τ`, `∂B = −B/τ`, `∂C = 0`. Refuses `tau` as [`pade_ss`] does, here
/// when a derivative overflows.
pub fn pade_ss_dtau(tau: f64, order: usize, realization: Realization) -> Result<ContinuousSs> {
    let c = check(tau, order)?;
    let n = order;
    let cn = c[n];
    let d = sign(n);
    let mut da = DMatrix::zeros(n, n);
    let mut db = DVector::zeros(n);
    let mut dc = DVector::zeros(n);
    match realization {
        Realization::Paper => {
            for k in 0..n {
                let m = (n - k) as f64;
                // d/dτ of c_k/(c_n τ^{n−k}) is −(n−k) c_k/(c_n τ^{n−k+1}).
                let dak = -m * c[k] / (cn * tau.powi((n - k + 1) as i32));
                da[(n - 1, k)] = -dak;
                dc[k] = (sign(k) - d) * dak;
            }
        }
        Realization::Scaled => {
            let tau2 = tau * tau;
            for i in 0..n - 1 {
                da[(i, i + 1)] = -1.0 / tau2;
            }
            for k in 0..n {
                da[(n - 1, k)] = c[k] / (cn * tau2);
            }
            db[n - 1] = -c[0] / (cn * tau2);
        }
    }
    let ds = ContinuousSs {
        a: da,
        b: db,
        c: dc,
        d: 0.0,
    };
    finite_in_tau(ds, tau, n, "the derivatives")
}

/// Zero-order-hold discretisation: `[[A_d, B_d], [0, 1]] = exp([[A, B], [0, 0]] dt)`.
///
/// The exponential is [`expm`] (scaling and squaring with the degree-13 Padé
/// approximant). `dt` must be finite and `> 0`, and small enough that `A dt` and `B dt`
/// are finite (else an [`Error::Config`] on `"dt"`); `A` must be square with `B` and `C` of
/// matching length.
pub fn c2d_zoh(ss: &ContinuousSs, dt: f64) -> Result<DiscreteSs> {
    validate::positive("dt", dt)?;
    let n = ss.a.nrows();
    if ss.a.ncols() != n || ss.b.len() != n || ss.c.len() != n {
        return Err(Error::input(
            "ss",
            format!(
                "expected A (n, n), B (n,), C (n,); got A {:?}, B ({},), C ({},)",
                ss.a.shape(),
                ss.b.len(),
                ss.c.len()
            ),
        ));
    }
    let mut m = DMatrix::zeros(n + 1, n + 1);
    m.view_mut((0, 0), (n, n)).copy_from(&(&ss.a * dt));
    m.view_mut((0, n), (n, 1)).copy_from(&(&ss.b * dt));
    if m.iter().any(|v| !v.is_finite()) {
        return Err(Error::config(
            "dt",
            format!("{dt:e}"),
            "too large for this system: A dt or B dt would not be finite in f64",
        ));
    }
    let e = expm(&m)?;
    Ok(DiscreteSs {
        ad: e.view((0, 0), (n, n)).into_owned(),
        bd: e.view((0, n), (n, 1)).column(0).into_owned(),
        c: ss.c.clone(),
        d: ss.d,
        dt,
    })
}

/// Coefficients `b_0..b_13` of the degree-13 Padé approximant of `e^x` (Higham 2005).
const PADE13: [f64; 14] = [
    64_764_752_532_480_000.0,
    32_382_376_266_240_000.0,
    7_771_770_303_897_600.0,
    1_187_353_796_428_800.0,
    129_060_195_264_000.0,
    10_559_470_521_600.0,
    670_442_572_800.0,
    33_522_128_640.0,
    1_323_241_920.0,
    40_840_800.0,
    960_960.0,
    16_380.0,
    182.0,
    1.0,
];

/// `θ_13` of Higham (2005): the largest 1-norm for which the degree-13 approximant meets
/// unit roundoff in double precision without scaling.
const THETA13: f64 = 5.371_920_351_148_152;

/// Diagonal balancing by powers of two (the scaling step of LAPACK's `dgebal`, without
/// permutations): returns `(B, d)` with `B = D⁻¹ M D`, `D = diag(d)`, so that every row and
/// column of `B` off the diagonal has a comparable 1-norm. Exact in floating point.
///
/// The paper's realisation (18) has entries from `1` to `τ⁻ⁿ/c_n` (up to 10⁴¹); balanced,
/// its 1-norm falls by as many orders and the exponential needs few squarings.
pub fn balance(m: &DMatrix<f64>) -> (DMatrix<f64>, DVector<f64>) {
    const RADIX: f64 = 2.0;
    const FACTOR: f64 = 0.95;
    // Keep every scale within 2^±500 so that no product can overflow.
    const F_MAX: f64 = 3.273_390_607_896_142e150; // 2^500
    const MAX_SWEEPS: usize = 200;
    let n = m.nrows();
    let mut b = m.clone();
    let mut d = DVector::from_element(n, 1.0);
    for _ in 0..MAX_SWEEPS {
        let mut converged = true;
        for i in 0..n {
            let mut c = 0.0;
            let mut r = 0.0;
            for j in 0..n {
                if j != i {
                    c += b[(j, i)].abs();
                    r += b[(i, j)].abs();
                }
            }
            if c == 0.0 || r == 0.0 {
                continue;
            }
            let s = c + r;
            let mut f = 1.0;
            let mut g = r / RADIX;
            while c < g && f < F_MAX && d[i] * f < F_MAX {
                f *= RADIX;
                c *= RADIX * RADIX;
            }
            g = r * RADIX;
            while c >= g && f > 1.0 / F_MAX && d[i] * f > 1.0 / F_MAX {
                f /= RADIX;
                c /= RADIX * RADIX;
            }
            if (c + r) / f < FACTOR * s {
                converged = false;
                d[i] *= f;
                for j in 0..n {
                    b[(i, j)] /= f;
                    b[(j, i)] *= f;
                }
            }
        }
        if converged {
            break;
        }
    }
    (b, d)
}

/// The matrix exponential by scaling and squaring with the degree-13 Padé approximant
/// (Higham 2005, always degree 13), after [`balance`]: `exp(M) = D exp(D⁻¹ M D) D⁻¹`.
///
/// `m` must be square and finite. Allocates.
pub fn expm(m: &DMatrix<f64>) -> Result<DMatrix<f64>> {
    let n = m.nrows();
    if m.ncols() != n {
        return Err(Error::input(
            "m",
            format!("expected a square matrix, got {:?}", m.shape()),
        ));
    }
    if m.iter().any(|v| !v.is_finite()) {
        return Err(Error::input("m", "must be finite"));
    }
    let (b, d) = balance(m);
    let mut e = expm_unbalanced(&b)?;
    for j in 0..n {
        for i in 0..n {
            e[(i, j)] *= d[i] / d[j];
        }
    }
    if e.iter().any(|v| !v.is_finite()) {
        return Err(Error::numerical("expm: the result overflowed"));
    }
    Ok(e)
}

fn expm_unbalanced(m: &DMatrix<f64>) -> Result<DMatrix<f64>> {
    let n = m.nrows();
    let norm1 = m
        .column_iter()
        .map(|col| col.iter().map(|v| v.abs()).sum::<f64>())
        .fold(0.0_f64, f64::max);
    let s = if norm1 > THETA13 {
        (norm1 / THETA13).log2().ceil().max(0.0) as i32
    } else {
        0
    };
    let a = m * 2.0_f64.powi(-s);
    let ident = DMatrix::<f64>::identity(n, n);
    let b = &PADE13;
    let a2 = &a * &a;
    let a4 = &a2 * &a2;
    let a6 = &a2 * &a4;
    let u_inner = &a6 * (&a6 * b[13] + &a4 * b[11] + &a2 * b[9])
        + &a6 * b[7]
        + &a4 * b[5]
        + &a2 * b[3]
        + &ident * b[1];
    let u = &a * u_inner;
    let v = &a6 * (&a6 * b[12] + &a4 * b[10] + &a2 * b[8])
        + &a6 * b[6]
        + &a4 * b[4]
        + &a2 * b[2]
        + &ident * b[0];
    let p = &v + &u;
    let q = &v - &u;
    let mut r = q
        .lu()
        .solve(&p)
        .ok_or_else(|| Error::numerical("expm: the Padé denominator V − U is singular"))?;
    for _ in 0..s {
        r = &r * &r;
    }
    if r.iter().any(|v| !v.is_finite()) {
        return Err(Error::numerical("expm: the result overflowed"));
    }
    Ok(r)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Complex;

    type C64 = Complex<f64>;

    /// `H(s) = C (sI − A)⁻¹ B + D`.
    fn freq_resp(ss: &ContinuousSs, s: C64) -> C64 {
        let n = ss.a.nrows();
        let m = DMatrix::<C64>::from_fn(n, n, |i, j| {
            let diag = if i == j { s } else { C64::new(0.0, 0.0) };
            diag - C64::new(ss.a[(i, j)], 0.0)
        });
        let b = DVector::<C64>::from_fn(n, |i, _| C64::new(ss.b[i], 0.0));
        let x = m.lu().solve(&b).unwrap();
        let mut y = C64::new(ss.d, 0.0);
        for i in 0..n {
            y += C64::new(ss.c[i], 0.0) * x[i];
        }
        y
    }

    /// (16) evaluated directly from its polynomials.
    fn pade_tf(tau: f64, order: usize, s: C64) -> C64 {
        let c = pade_coefficients(order).unwrap();
        let (mut num, mut den) = (C64::new(0.0, 0.0), C64::new(0.0, 0.0));
        for (k, ck) in c.iter().enumerate() {
            let term = (s * tau).powi(k as i32) * *ck;
            num += term * sign(k);
            den += term;
        }
        num / den
    }

    fn rel_norm(a: &DMatrix<f64>, b: &DMatrix<f64>) -> f64 {
        (a - b).norm() / a.norm().max(b.norm()).max(f64::MIN_POSITIVE)
    }

    const TAUS: [f64; 5] = [1e-3, 0.02, 0.12, 0.5, 2.0];

    #[test]
    fn coefficients_match_factorial_formula() {
        fn fact(k: usize) -> f64 {
            (1..=k).map(|i| i as f64).product()
        }
        for n in 1..=MAX_ORDER {
            let c = pade_coefficients(n).unwrap();
            assert_eq!(c.len(), n + 1);
            for (k, ck) in c.iter().enumerate() {
                let exact = fact(2 * n - k) * fact(n) / (fact(2 * n) * fact(k) * fact(n - k));
                assert!((ck - exact).abs() <= 1e-14 * exact, "n={n} k={k}");
            }
        }
        // Order 2: 1, 1/2, 1/12.
        let c2 = pade_coefficients(2).unwrap();
        assert_eq!(c2[0], 1.0);
        assert!((c2[1] - 0.5).abs() < 1e-16 && (c2[2] - 1.0 / 12.0).abs() < 1e-16);
    }

    #[test]
    fn invalid_settings_are_config_errors() {
        for n in [0, MAX_ORDER + 1] {
            assert!(matches!(
                pade_coefficients(n),
                Err(Error::Config { ref field, .. }) if field == "order"
            ));
            assert!(matches!(
                pade_ss(0.1, n, Realization::Paper),
                Err(Error::Config { ref field, .. }) if field == "order"
            ));
        }
        for tau in [0.0, -0.1, f64::NAN, f64::INFINITY] {
            for r in [Realization::Paper, Realization::Scaled] {
                assert!(matches!(
                    pade_ss(tau, 2, r),
                    Err(Error::Config { ref field, .. }) if field == "tau"
                ));
                assert!(matches!(
                    pade_ss_dtau(tau, 2, r),
                    Err(Error::Config { ref field, .. }) if field == "tau"
                ));
            }
        }
        // Tiny delays whose entries overflow: refused on tau, never inf/NaN.
        for (tau, n, r) in [
            (1e-320, 2, Realization::Paper),
            (1e-50, 10, Realization::Paper),
            (1e-320, 2, Realization::Scaled),
        ] {
            assert!(matches!(
                pade_ss(tau, n, r),
                Err(Error::Config { ref field, .. }) if field == "tau"
            ));
        }
        // The scaled entries only grow as 1/tau: still finite there.
        assert!(pade_ss(1e-50, 10, Realization::Scaled).is_ok());
        for (tau, n) in [(1e-200, 1), (1e-150, 2)] {
            assert!(matches!(
                pade_ss_dtau(tau, n, Realization::Paper),
                Err(Error::Config { ref field, .. }) if field == "tau"
            ));
        }
        let ss = pade_ss(0.1, 2, Realization::Paper).unwrap();
        for dt in [0.0, -1e-3, f64::NAN, 1e308] {
            assert!(matches!(
                c2d_zoh(&ss, dt),
                Err(Error::Config { ref field, .. }) if field == "dt"
            ));
        }
        assert!(matches!(
            "Paper".parse::<Realization>(),
            Err(Error::Config { ref field, .. }) if field == "realization"
        ));
        assert_eq!(
            "scaled".parse::<Realization>().unwrap(),
            Realization::Scaled
        );
    }

    #[test]
    fn both_realizations_have_the_transfer_function_of_16() {
        for n in 1..=MAX_ORDER {
            for tau in TAUS {
                let p = pade_ss(tau, n, Realization::Paper).unwrap();
                let s = pade_ss(tau, n, Realization::Scaled).unwrap();
                for w in [0.0, 0.1, 1.0, 3.0, 10.0, 30.0] {
                    let sj = C64::new(0.0, w / tau);
                    let h = pade_tf(tau, n, sj);
                    let hs = freq_resp(&s, sj);
                    assert!((hs - h).norm() < 1e-10, "scaled n={n} tau={tau} w={w}");
                    // The paper's form is badly scaled; allow more at high order/small τ.
                    let hp = freq_resp(&p, sj);
                    assert!((hp - h).norm() < 1e-6, "paper n={n} tau={tau} w={w}");
                }
            }
        }
    }

    #[test]
    fn unit_dc_gain_and_all_pass() {
        for n in 1..=MAX_ORDER {
            for tau in TAUS {
                let ss = pade_ss(tau, n, Realization::Scaled).unwrap();
                assert!((freq_resp(&ss, C64::new(0.0, 0.0)).re - 1.0).abs() < 1e-12);
                for w in [0.01, 0.5, 2.0, 7.0, 50.0] {
                    let h = freq_resp(&ss, C64::new(0.0, w / tau));
                    assert!((h.norm() - 1.0).abs() < 1e-10, "n={n} tau={tau} w={w}");
                }
            }
        }
    }

    #[test]
    fn scaled_states_are_the_paper_states_times_t() {
        // w = T x with T = diag((c_0/c_n) τ^{i−1−n}): A_w = T A T⁻¹, B_w = T B, C_w = C T⁻¹.
        for n in 1..=6 {
            let tau: f64 = 0.3;
            let c = pade_coefficients(n).unwrap();
            let t = DMatrix::from_diagonal(&DVector::from_fn(n, |i, _| {
                c[0] / c[n] * tau.powi(i as i32 - n as i32)
            }));
            let tinv = t.clone().try_inverse().unwrap();
            let p = pade_ss(tau, n, Realization::Paper).unwrap();
            let s = pade_ss(tau, n, Realization::Scaled).unwrap();
            assert!(rel_norm(&(&t * &p.a * &tinv), &s.a) < 1e-13);
            assert!((&t * &p.b - &s.b).norm() < 1e-13 * s.b.norm());
            assert!((tinv.transpose() * &p.c - &s.c).norm() < 1e-13 * s.c.norm());
            assert_eq!(p.d, s.d);
        }
    }

    #[test]
    fn derivatives_match_central_differences() {
        for r in [Realization::Paper, Realization::Scaled] {
            for n in 1..=MAX_ORDER {
                for tau in [0.05, 0.12, 0.7] {
                    let h = 1e-6 * tau;
                    let hi = pade_ss(tau + h, n, r).unwrap();
                    let lo = pade_ss(tau - h, n, r).unwrap();
                    let d = pade_ss_dtau(tau, n, r).unwrap();
                    let fa = (&hi.a - &lo.a) / (2.0 * h);
                    let fb = (&hi.b - &lo.b) / (2.0 * h);
                    let fc = (&hi.c - &lo.c) / (2.0 * h);
                    let tol = 1e-7;
                    assert!(rel_norm(&fa, &d.a) < tol, "{r:?} n={n} tau={tau} A");
                    assert!((&fb - &d.b).norm() <= tol * fb.norm().max(1e-300));
                    assert!((&fc - &d.c).norm() <= tol * fc.norm().max(1e-300));
                    assert_eq!(d.d, 0.0);
                }
            }
        }
    }

    #[test]
    fn expm_of_known_matrices() {
        let z = DMatrix::<f64>::zeros(3, 3);
        assert_eq!(expm(&z).unwrap(), DMatrix::identity(3, 3));
        // Rotation generator: exp([[0, -θ], [θ, 0]]) = [[cos θ, −sin θ], [sin θ, cos θ]].
        for th in [0.1, 1.0, 10.0, 100.0] {
            let m = DMatrix::from_row_slice(2, 2, &[0.0, -th, th, 0.0]);
            let e = expm(&m).unwrap();
            let want = DMatrix::from_row_slice(2, 2, &[th.cos(), -th.sin(), th.sin(), th.cos()]);
            assert!(rel_norm(&e, &want) < 1e-12 * th.max(1.0), "th={th}");
        }
        // Nilpotent: exp([[0, 1], [0, 0]]) = [[1, 1], [0, 1]].
        let m = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 0.0]);
        let e = expm(&m).unwrap();
        assert!(rel_norm(&e, &DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 0.0, 1.0])) < 1e-15);
        assert!(expm(&DMatrix::zeros(2, 3)).is_err());
        assert!(expm(&DMatrix::from_element(2, 2, f64::NAN)).is_err());
    }

    #[test]
    fn zoh_of_first_order_is_analytic() {
        // Order 1, scaled: a = −2/τ, b = 2/τ: A_d = e^{−2dt/τ}, B_d = 1 − e^{−2dt/τ}.
        let tau = 0.1;
        let dt = 1e-3;
        let ss = pade_ss(tau, 1, Realization::Scaled).unwrap();
        let dss = c2d_zoh(&ss, dt).unwrap();
        let e = (-2.0 * dt / tau).exp();
        assert!((dss.ad[(0, 0)] - e).abs() < 1e-15);
        assert!((dss.bd[0] - (1.0 - e)).abs() < 1e-15);
        assert_eq!(dss.c, ss.c);
        assert_eq!(dss.d, ss.d);
        assert_eq!(dss.dt, dt);
    }

    #[test]
    fn zoh_commutes_with_the_state_scaling() {
        // Discretising the paper's form equals transforming the discretised scaled form.
        for n in 1..=4 {
            let (tau, dt): (f64, f64) = (0.2, 1e-3);
            let c = pade_coefficients(n).unwrap();
            let t = DMatrix::from_diagonal(&DVector::from_fn(n, |i, _| {
                c[0] / c[n] * tau.powi(i as i32 - n as i32)
            }));
            let tinv = t.clone().try_inverse().unwrap();
            let dp = c2d_zoh(&pade_ss(tau, n, Realization::Paper).unwrap(), dt).unwrap();
            let ds = c2d_zoh(&pade_ss(tau, n, Realization::Scaled).unwrap(), dt).unwrap();
            assert!(rel_norm(&(&tinv * &ds.ad * &t), &dp.ad) < 1e-10, "n={n}");
            let bd = &tinv * &ds.bd;
            assert!((bd - &dp.bd).norm() < 1e-10 * dp.bd.norm(), "n={n}");
        }
    }

    #[test]
    fn zoh_satisfies_its_defining_identities() {
        // A B_d = (A_d − I) B (B_d = ∫ e^{Aσ} dσ B), and A_d(2 dt) = A_d(dt)².
        for r in [Realization::Paper, Realization::Scaled] {
            for n in 1..=MAX_ORDER {
                for (tau, dt) in [(0.1, 1e-3), (0.02, 1e-2), (1.0, 1e-4)] {
                    let ss = pade_ss(tau, n, r).unwrap();
                    let d1 = c2d_zoh(&ss, dt).unwrap();
                    let d2 = c2d_zoh(&ss, 2.0 * dt).unwrap();
                    let i_n = DMatrix::<f64>::identity(n, n);
                    let lhs = &ss.a * &d1.bd;
                    let rhs = (&d1.ad - &i_n) * &ss.b;
                    let scale = ss.a.norm() * d1.bd.norm() + rhs.norm();
                    let e1 = (lhs - rhs).norm() / scale;
                    let e2 = rel_norm(&(&d1.ad * &d1.ad), &d2.ad);
                    assert!(e1 < 1e-12, "{r:?} n={n} tau={tau} dt={dt}: {e1:e}");
                    assert!(e2 < 1e-12, "{r:?} n={n} tau={tau} dt={dt}: {e2:e}");
                }
            }
        }
    }
}
