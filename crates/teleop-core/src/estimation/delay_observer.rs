//! The round-trip delay observer: the Padé model (16)–(18) and an active observer (19)–(20),
//! read as DESIGN §3.6 reads them, plus a change detector and a model bank that re-acquire
//! the delay after a jump.
//!
//! The master sends its position `u` forward; the slave echoes the last master sample it
//! received, so the echo is `y(t) = u(t − τ)`. The delay is modelled by the order-`n` Padé
//! approximant in the *scaled* realisation ([`Realization::Scaled`]): states `w` in the
//! units of `u`, `A = A₁/τ`, `B = B₁/τ`, `C = C₁`, `D = (−1)ⁿ`. An extended Kalman filter
//! estimates `x = [w; τ]` with `τ` a random walk (eq. 19 with `S = 1`). Per tick:
//!
//! 1. fuse the echo `y_k = C₁ w + D u_k` (Joseph form, [`joseph_update`]);
//! 2. average the normalised innovation squared; when the average exceeds a threshold the
//!    model no longer fits (the delay jumped): re-acquire `τ` from a bank of fixed-delay
//!    Padé models run beside the filter on the same input, refined by a parabola through
//!    the best model's neighbours, and reset the covariance;
//! 3. clamp `τ` to `[τ_min, τ_max]` (Assumption 1);
//! 4. propagate over the tick with `u_k` held: `w⁺ = A_d(τ) w + B_d(τ) u_k`, where `A_d`
//!    and `B_d` come from one exponential of `[[A₁, B₁], [0, 0]]·dt/τ`, and the Jacobian's
//!    last column uses `∂A_d/∂τ = −(h/τ) A₁ A_d`, `∂B_d/∂τ = −(h/τ) A_d B₁` (`h = dt/τ`);
//! 5. check its health ([`DelayObserver::check_health`]) and recover from a fault.
//!
//! Its inputs are screened as a controller's are (`docs/faults.md`): a `u` beyond the
//! plausibility bound [`SIGNAL_MAX`] is refused, a `y` beyond it skipped and counted; and
//! the health check mends what an absurd input within the bound does to the covariance, so
//! that no input leaves the observer non-finite or unbounded for good.
//!
//! [`DelayObserver`] is generic over the state size `S = n + 1` so that the tick works on
//! static matrices and allocates nothing; [`AnyDelayObserver`] picks `S` from a run-time
//! order. The NumPy twin is `teleop_asp.reference.delay_observer`.

use nalgebra::{DMatrix, SMatrix, SVector};

use crate::estimation::bank::Bank;
use crate::estimation::health::{self, HealthFault, HEALTH_GROWTH};
use crate::estimation::kalman::{joseph_update, symmetrize};
use crate::estimation::pade::{pade_ss, Realization, MAX_ORDER};
use crate::estimation::{plausible, SIGNAL_MAX};
use crate::linalg::expm_taylor_affine;
use crate::{validate, Error, Result};

/// Most models in the re-acquisition bank ([`DelayObserverSettings::bank_size`]); as
/// `teleop_asp.scenario.MAX_BANK_SIZE` and the NumPy twin. The bank is allocated up
/// front, so a larger one is refused rather than allowed to exhaust memory.
pub const MAX_BANK_SIZE: usize = 10_000;

/// Largest [`DelayObserverSettings::tau_max`], s: 60 s, as `teleop_asp.scenario.MAX_TAU`.
/// `τ` is a round trip: the Earth–Moon round trip is 2.6 s, one through a geostationary
/// satellite 0.5 s, and a force loop closed over a minute is no longer bilateral
/// teleoperation. The bound is what keeps the buffers sized by `τ_max` physical: the
/// Smith predictor's history holds `τ_max/dt` samples (60 000, 480 kB, at 1 ms), which a
/// `τ_max` of `10⁹` s would make 8 TB.
pub const MAX_TAU: f64 = 60.0;

/// Every setting of a [`DelayObserver`]. [`DelayObserverSettings::new`] gives the defaults.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields)
)]
pub struct DelayObserverSettings {
    /// Padé order `n`, `1..=10`.
    pub order: usize,
    /// Tick in seconds (not in a scenario file: the scenario's `dt`).
    #[cfg_attr(feature = "serde", serde(skip))]
    pub dt: f64,
    /// Initial delay estimate (s), within `[tau_min, tau_max]`.
    pub tau0: f64,
    /// Lower bound of the estimate (s), `> 0`.
    pub tau_min: f64,
    /// Upper bound of the estimate (s), `> tau_min`, at most [`MAX_TAU`].
    pub tau_max: f64,
    /// Process-noise covariance added per tick on `[w; τ]`, `(n+1) × (n+1)`, symmetric
    /// positive semi-definite (`w` in the units of `u`, `τ` in s). A scenario file states
    /// its diagonal.
    #[cfg_attr(feature = "serde", serde(with = "crate::scenario::diagonal"))]
    pub q: DMatrix<f64>,
    /// Variance of one echo measurement (units of `u` squared), `> 0`.
    pub r: f64,
    /// Initial covariance, `(n+1) × (n+1)`, symmetric positive definite. A scenario file
    /// states its diagonal.
    #[cfg_attr(feature = "serde", serde(with = "crate::scenario::diagonal"))]
    pub p0: DMatrix<f64>,
    /// Enable the change detector and the model bank.
    pub reacquire: bool,
    /// Number of fixed-delay models, evenly spaced on `[tau_min, tau_max]`,
    /// `3..=`[`MAX_BANK_SIZE`].
    pub bank_size: usize,
    /// Time constant (s) of the bank's exponentially weighted squared output errors, `≥ dt`.
    pub bank_window: f64,
    /// Time constant (s) of the averaged normalised innovation squared, `≥ dt`.
    pub detect_window: f64,
    /// Re-acquire when that average exceeds this (it averages 1 when the model fits), `> 0`.
    pub detect_threshold: f64,
    /// Time (s) after a re-acquisition during which no other is made, `≥ 0`.
    pub holdoff: f64,
}

impl DelayObserverSettings {
    /// The defaults for Padé order `order`: `dt = 1 ms`, `τ₀ = 0.1 s` on `[0.01, 0.5] s`,
    /// `q = 10⁻¹⁰·I`, `r = 10⁻⁶` (1 mrad noise), `p0 = 10⁻²·I`, re-acquisition on with 50
    /// models, 20 ms windows, threshold 4 and a 30 ms hold-off. See `docs/delay_observer.md`.
    pub fn new(order: usize) -> Self {
        let s = order + 1;
        Self {
            order,
            dt: 1e-3,
            tau0: 0.1,
            tau_min: 0.01,
            tau_max: 0.5,
            q: DMatrix::from_diagonal_element(s, s, 1e-10),
            r: 1e-6,
            p0: DMatrix::from_diagonal_element(s, s, 1e-2),
            reacquire: true,
            bank_size: 50,
            bank_window: 0.02,
            detect_window: 0.02,
            detect_threshold: 4.0,
            holdoff: 0.03,
        }
    }

    /// The settings printed in section IV.A: order 2, `R_t = 10⁻⁴`,
    /// `Q_t = diag(10⁻⁷, 10⁻⁷, 10⁻⁶)`, `P_t0 = diag(10⁻⁶, 10⁻⁶, 10⁻⁴)`, no re-acquisition.
    /// The printed initial delay 0 lies outside every valid range; it is read as `tau_min`.
    pub fn paper(dt: f64) -> Self {
        let mut s = Self::new(2);
        s.dt = dt;
        s.tau0 = s.tau_min;
        s.q = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![1e-7, 1e-7, 1e-6]));
        s.r = 1e-4;
        s.p0 = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![1e-6, 1e-6, 1e-4]));
        s.reacquire = false;
        s
    }

    /// Check every setting; the error names the first invalid field and its value.
    pub fn validate(&self) -> Result<()> {
        validate::order_in("order", self.order, 1, MAX_ORDER)?;
        let s = self.order + 1;
        validate::positive("dt", self.dt)?;
        validate::positive("tau_min", self.tau_min)?;
        validate::positive("tau_max", self.tau_max)?;
        if self.tau_max > MAX_TAU {
            return Err(Error::config(
                "tau_max",
                self.tau_max,
                format!("must be <= {MAX_TAU} s (MAX_TAU: a round trip; Earth-Moon is 2.6 s)"),
            ));
        }
        validate::less_than("tau_min", self.tau_min, "tau_max", self.tau_max)?;
        validate::finite("tau0", self.tau0)?;
        if !(self.tau_min..=self.tau_max).contains(&self.tau0) {
            return Err(Error::config(
                "tau0",
                self.tau0,
                format!(
                    "must lie in [tau_min, tau_max] = [{}, {}]",
                    self.tau_min, self.tau_max
                ),
            ));
        }
        validate::positive("r", self.r)?;
        check_shape("q", &self.q, s)?;
        validate::psd("q", &self.q)?;
        check_shape("p0", &self.p0, s)?;
        validate::spd("p0", &self.p0)?;
        if !(3..=MAX_BANK_SIZE).contains(&self.bank_size) {
            return Err(Error::config(
                "bank_size",
                self.bank_size,
                format!("must be an integer in 3..={MAX_BANK_SIZE}"),
            ));
        }
        validate::positive("bank_window", self.bank_window)?;
        at_least_dt("bank_window", self.bank_window, self.dt)?;
        validate::positive("detect_window", self.detect_window)?;
        at_least_dt("detect_window", self.detect_window, self.dt)?;
        validate::positive("detect_threshold", self.detect_threshold)?;
        validate::nonnegative("holdoff", self.holdoff)?;
        Ok(())
    }
}

fn check_shape(field: &str, m: &DMatrix<f64>, s: usize) -> Result<()> {
    if m.nrows() != s || m.ncols() != s {
        return Err(Error::config(
            field,
            format!("{}x{} matrix", m.nrows(), m.ncols()),
            format!("must be {s}x{s} (order + 1)"),
        ));
    }
    Ok(())
}

fn at_least_dt(field: &str, v: f64, dt: f64) -> Result<()> {
    if v < dt {
        return Err(Error::config(field, v, format!("must be >= dt = {dt}")));
    }
    Ok(())
}

/// The delay observer with state size `S = order + 1` (see the module documentation).
#[derive(Debug, Clone)]
pub struct DelayObserver<const S: usize> {
    settings: DelayObserverSettings,
    /// `A₁` in the top-left `n × n` block, zeros elsewhere.
    a1: SMatrix<f64, S, S>,
    /// `B₁` in the first `n` entries, 0 last.
    b1: SVector<f64, S>,
    /// `C₁` in the first `n` entries, 0 last (so `Cᵀx` ignores `τ`).
    c1: SVector<f64, S>,
    d: f64,
    q: SMatrix<f64, S, S>,
    p0: SMatrix<f64, S, S>,
    /// `−A₁⁻¹B₁` in the first `n` entries: the Padé states in steady state for a unit
    /// input held (their echo is then the input, the approximant's DC gain being 1).
    w_ss: SVector<f64, S>,
    /// The health check's bounds: the variance of `τ`, and of the predicted echo `C₁ᵀw`.
    tau_var_max: f64,
    echo_var_max: f64,
    x: SVector<f64, S>,
    p: SMatrix<f64, S, S>,
    alpha: f64,
    beta: f64,
    holdoff_ticks: u64,
    cool: u64,
    nis_avg: f64,
    skipped: u64,
    reacquisitions: u64,
    recoveries: u64,
    spacing: f64,
    grid: Vec<f64>,
    /// The re-acquisition bank: one model per `grid` delay.
    bank: Bank,
}

impl<const S: usize> DelayObserver<S> {
    /// Build from validated settings; `settings.order + 1` must equal `S`.
    pub fn new(settings: &DelayObserverSettings) -> Result<Self> {
        settings.validate()?;
        let n = settings.order;
        if n + 1 != S {
            return Err(Error::config(
                "order",
                n,
                format!("this observer is built for order {}", S.saturating_sub(1)),
            ));
        }
        let ss = pade_ss(1.0, n, Realization::Scaled)?;
        let mut a1 = SMatrix::<f64, S, S>::zeros();
        let mut b1 = SVector::<f64, S>::zeros();
        let mut c1 = SVector::<f64, S>::zeros();
        for i in 0..n {
            for j in 0..n {
                a1[(i, j)] = ss.a[(i, j)];
            }
            b1[i] = ss.b[i];
            c1[i] = ss.c[i];
        }
        let q = SMatrix::<f64, S, S>::from_fn(|i, j| settings.q[(i, j)]);
        let p = SMatrix::<f64, S, S>::from_fn(|i, j| settings.p0[(i, j)]);
        let g =
            ss.a.clone()
                .lu()
                .solve(&(-&ss.b))
                .ok_or_else(|| Error::numerical("the Padé realisation's A is singular"))?;
        let mut w_ss = SVector::<f64, S>::zeros();
        for i in 0..n {
            w_ss[i] = g[i];
        }
        let range = settings.tau_max - settings.tau_min;
        let tau_var_max = HEALTH_GROWTH * p[(n, n)].max(range * range);
        let echo_var_max = HEALTH_GROWTH * c1.dot(&(p * c1)).max(settings.r);
        let mut x = SVector::<f64, S>::zeros();
        x[n] = settings.tau0;
        let k = settings.bank_size;
        let spacing = (settings.tau_max - settings.tau_min) / (k - 1) as f64;
        let grid: Vec<f64> = (0..k)
            .map(|j| {
                // As numpy.linspace: exact end points.
                if j == k - 1 {
                    settings.tau_max
                } else {
                    settings.tau_min + j as f64 * spacing
                }
            })
            .collect();
        let exps: Vec<SMatrix<f64, S, S>> = grid
            .iter()
            .map(|&tau| affine_exponential(&a1, &b1, settings.dt, tau))
            .collect();
        Ok(Self {
            settings: settings.clone(),
            a1,
            b1,
            c1,
            d: ss.d,
            q,
            p0: p,
            w_ss,
            tau_var_max,
            echo_var_max,
            x,
            p,
            alpha: settings.dt / settings.detect_window,
            beta: settings.dt / settings.bank_window,
            holdoff_ticks: (settings.holdoff / settings.dt).round() as u64,
            cool: 0,
            nis_avg: 1.0,
            skipped: 0,
            reacquisitions: 0,
            recoveries: 0,
            spacing,
            grid,
            bank: Bank::new(&exps),
        })
    }

    /// `exp([[A₁, B₁], [0, 0]]·dt/τ)`: `A_d` top-left, `B_d` in the last column.
    fn exponential(&self, tau: f64) -> SMatrix<f64, S, S> {
        affine_exponential(&self.a1, &self.b1, self.settings.dt, tau)
    }

    /// One tick: fuse the echo `y` received now, then propagate with the position `u` sent
    /// now, then check the observer's health ([`Self::check_health`]; a fault is
    /// recovered from and counted in [`Self::recoveries`]). A `y` that is not finite or
    /// beyond [`SIGNAL_MAX`] skips the update and is counted ([`Self::skipped`]); such a
    /// `u` is an [`Error::Input`] and leaves the observer untouched. Returns the delay
    /// estimate (s), within `[tau_min, tau_max]`. Allocates nothing unless it fails.
    pub fn step(&mut self, u: f64, y: f64) -> Result<f64> {
        if !u.is_finite() {
            return Err(Error::input("u", format!("must be finite, got {u}")));
        }
        if !plausible(u) {
            return Err(Error::input(
                "u",
                format!("must be within +-{SIGNAL_MAX:e} (the plausibility bound), got {u:e}"),
            ));
        }
        let n = S - 1;
        if plausible(y) {
            if self.settings.reacquire {
                let c1: [f64; S] = self.c1.into();
                self.bank.score::<S>(&c1, self.d, u, y, self.beta);
            }
            let h = self.c1.transpose();
            let nu = SVector::<f64, 1>::new(y - (self.c1.dot(&self.x) + self.d * u));
            let r = SMatrix::<f64, 1, 1>::new(self.settings.r);
            match joseph_update(&mut self.x, &mut self.p, &nu, &h, &r) {
                Ok(nis) => {
                    self.nis_avg = (1.0 - self.alpha) * self.nis_avg + self.alpha * nis;
                    if self.cool > 0 {
                        self.cool -= 1;
                    } else if self.settings.reacquire
                        && self.nis_avg > self.settings.detect_threshold
                    {
                        self.reacquire_now();
                    }
                }
                // Cannot happen with r > 0 and P kept symmetric PSD; if it does, the
                // measurement is dropped like a non-finite one.
                Err(_) => self.skipped += 1,
            }
        } else {
            self.skipped += 1;
        }
        self.x[n] = self.x[n].clamp(self.settings.tau_min, self.settings.tau_max);
        if self.settings.reacquire {
            self.bank.advance::<S>(u);
        }
        self.predict(u);
        self.check_health(u);
        Ok(self.x[n])
    }

    /// Check the observer's health: `x` and `P` finite, `P` symmetric and positive
    /// definite ([`health`]), and bounded: the variance of `τ` at most
    /// [`HEALTH_GROWTH`] times the larger of its `P₀` and `(τ_max − τ_min)²`, and that of
    /// the predicted echo, `C₁ᵀPC₁`, at most [`HEALTH_GROWTH`] times the larger of its
    /// value under `P₀` and `r`. (Not each Padé state's variance: in the companion form
    /// those grow by up to 10¹⁹ over `P₀` in a healthy run at order 10,
    /// `docs/delay_observer.md`.) On a fault, [`Self::recover`] with the input `u` held
    /// and return it. [`Self::step`] calls this every tick; it allocates nothing.
    pub fn check_health(&mut self, u: f64) -> Option<HealthFault> {
        let fault = self.health();
        if fault.is_some() {
            self.recover(u);
        }
        fault
    }

    fn health(&self) -> Option<HealthFault> {
        if health::non_finite(&self.x, &self.p) {
            return Some(HealthFault::NonFinite);
        }
        let n = S - 1;
        if self.p[(n, n)] > self.tau_var_max || self.c1.dot(&(self.p * self.c1)) > self.echo_var_max
        {
            return Some(HealthFault::Unbounded);
        }
        health::shape_fault(&self.p)
    }

    /// The recovery from a health fault: `P ← P₀`; `τ̂` kept (clamped; `τ₀` if it is not
    /// finite); the Padé states reset to ones consistent with the input `u` held now: the
    /// bank's model nearest `τ̂` (it has followed the same input at that delay) when the
    /// bank runs, else the steady state `−A₁⁻¹B₁u` (whose echo is `u`); the change
    /// detector's average reset. Counted in [`Self::recoveries`]. Allocates nothing.
    pub fn recover(&mut self, u: f64) {
        let n = S - 1;
        let (lo, hi) = (self.settings.tau_min, self.settings.tau_max);
        let tau = if self.x[n].is_finite() {
            self.x[n].clamp(lo, hi)
        } else {
            self.settings.tau0
        };
        let u = if u.is_finite() { u } else { 0.0 };
        let last = self.grid.len() - 1;
        // `as` saturates; the index is within the grid for any finite τ̂ in its clamp.
        let j = (((tau - lo) / self.spacing).round() as usize).min(last);
        let bank = self.settings.reacquire && self.bank.finite(j);
        for i in 0..n {
            self.x[i] = if bank {
                self.bank.state(j, i)
            } else {
                self.w_ss[i] * u
            };
        }
        self.x[n] = tau;
        self.p = self.p0;
        self.nis_avg = 1.0;
        self.bank.clear_non_finite_costs();
        self.recoveries += 1;
    }

    /// Re-acquire `τ` from the bank: best model, parabola through its neighbours' costs.
    fn reacquire_now(&mut self) {
        let n = S - 1;
        let jc = self.bank.costs();
        let mut j = 0;
        for i in 1..jc.len() {
            if jc[i] < jc[j] {
                j = i;
            }
        }
        let mut tau = self.grid[j];
        if j > 0 && j + 1 < jc.len() {
            let (a, b, c) = (jc[j - 1], jc[j], jc[j + 1]);
            let den = a - 2.0 * b + c;
            if den > 0.0 {
                tau += 0.5 * (a - c) / den * self.spacing;
            }
        }
        for i in 0..n {
            self.x[i] = self.bank.state(j, i);
        }
        self.x[n] = tau;
        self.p = SMatrix::<f64, S, S>::zeros();
        for i in 0..n {
            self.p[(i, i)] = self.settings.r;
        }
        self.p[(n, n)] = self.spacing * self.spacing;
        self.nis_avg = 1.0;
        self.cool = self.holdoff_ticks;
        self.reacquisitions += 1;
    }

    /// (19)–(20) propagation over one tick with `u` held.
    fn predict(&mut self, u: f64) {
        let n = S - 1;
        let tau = self.x[n];
        let h = self.settings.dt / tau;
        let e = self.exponential(tau);
        let mut w = self.x;
        w[n] = 0.0;
        let ad_w = e * w;
        let ad_b1u = e * (self.b1 * u);
        let dcol = (self.a1 * ad_w + ad_b1u) * (-(h / tau));
        let mut f = e;
        for i in 0..n {
            f[(i, n)] = dcol[i];
        }
        let mut z = self.x;
        z[n] = u;
        let mut x_new = e * z;
        x_new[n] = tau;
        self.x = x_new;
        let mut p = f * self.p * f.transpose() + self.q;
        symmetrize(&mut p);
        self.p = p;
    }

    /// The delay estimate `τ̂` (s).
    pub fn tau(&self) -> f64 {
        self.x[S - 1]
    }
    /// The state estimate `[w; τ]`.
    pub fn x(&self) -> &SVector<f64, S> {
        &self.x
    }
    /// Its covariance.
    pub fn p(&self) -> &SMatrix<f64, S, S> {
        &self.p
    }
    /// The settings it was built with.
    pub fn settings(&self) -> &DelayObserverSettings {
        &self.settings
    }
    /// Measurements skipped (not finite or beyond [`SIGNAL_MAX`], or a failed update).
    pub fn skipped(&self) -> u64 {
        self.skipped
    }
    /// Recoveries from a health fault ([`Self::check_health`]) so far.
    pub fn recoveries(&self) -> u64 {
        self.recoveries
    }
    /// Re-acquisitions made so far.
    pub fn reacquisitions(&self) -> u64 {
        self.reacquisitions
    }
    /// The averaged normalised innovation squared the change detector watches.
    pub fn nis_avg(&self) -> f64 {
        self.nis_avg
    }
}

/// `exp([[A₁, B₁], [0, 0]]·dt/τ)` (`A₁` top-left, `B₁` in the last column, zeros below):
/// `A_d` top-left and `B_d` in the last column of the result.
fn affine_exponential<const S: usize>(
    a1: &SMatrix<f64, S, S>,
    b1: &SVector<f64, S>,
    dt: f64,
    tau: f64,
) -> SMatrix<f64, S, S> {
    let h = dt / tau;
    let mut m = a1 * h;
    let n = S - 1;
    for i in 0..n {
        m[(i, n)] = b1[i] * h;
    }
    expm_taylor_affine(&m)
}

/// A [`DelayObserver`] whose order is chosen at run time (1 to 10).
///
/// Its size is that of the largest variant (order 10, about 2 kB); it is built once per
/// observer, and boxing the variants would only add an indirection to every tick.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
pub enum AnyDelayObserver {
    /// Order 1.
    O1(DelayObserver<2>),
    /// Order 2.
    O2(DelayObserver<3>),
    /// Order 3.
    O3(DelayObserver<4>),
    /// Order 4.
    O4(DelayObserver<5>),
    /// Order 5.
    O5(DelayObserver<6>),
    /// Order 6.
    O6(DelayObserver<7>),
    /// Order 7.
    O7(DelayObserver<8>),
    /// Order 8.
    O8(DelayObserver<9>),
    /// Order 9.
    O9(DelayObserver<10>),
    /// Order 10.
    O10(DelayObserver<11>),
}

macro_rules! each {
    ($self:expr, $o:ident => $body:expr) => {
        match $self {
            AnyDelayObserver::O1($o) => $body,
            AnyDelayObserver::O2($o) => $body,
            AnyDelayObserver::O3($o) => $body,
            AnyDelayObserver::O4($o) => $body,
            AnyDelayObserver::O5($o) => $body,
            AnyDelayObserver::O6($o) => $body,
            AnyDelayObserver::O7($o) => $body,
            AnyDelayObserver::O8($o) => $body,
            AnyDelayObserver::O9($o) => $body,
            AnyDelayObserver::O10($o) => $body,
        }
    };
}

impl AnyDelayObserver {
    /// Build the observer of order `settings.order`.
    pub fn new(settings: &DelayObserverSettings) -> Result<Self> {
        settings.validate()?;
        Ok(match settings.order {
            1 => Self::O1(DelayObserver::new(settings)?),
            2 => Self::O2(DelayObserver::new(settings)?),
            3 => Self::O3(DelayObserver::new(settings)?),
            4 => Self::O4(DelayObserver::new(settings)?),
            5 => Self::O5(DelayObserver::new(settings)?),
            6 => Self::O6(DelayObserver::new(settings)?),
            7 => Self::O7(DelayObserver::new(settings)?),
            8 => Self::O8(DelayObserver::new(settings)?),
            9 => Self::O9(DelayObserver::new(settings)?),
            _ => Self::O10(DelayObserver::new(settings)?),
        })
    }
    /// See [`DelayObserver::step`].
    pub fn step(&mut self, u: f64, y: f64) -> Result<f64> {
        each!(self, o => o.step(u, y))
    }
    /// See [`DelayObserver::tau`].
    pub fn tau(&self) -> f64 {
        each!(self, o => o.tau())
    }
    /// The state estimate `[w; τ]`, copied (allocates).
    pub fn x_vec(&self) -> Vec<f64> {
        each!(self, o => o.x().iter().copied().collect())
    }
    /// The covariance, copied row-major (allocates).
    pub fn p_row_major(&self) -> Vec<f64> {
        each!(self, o => o.p().transpose().iter().copied().collect())
    }
    /// See [`DelayObserver::settings`].
    pub fn settings(&self) -> &DelayObserverSettings {
        each!(self, o => o.settings())
    }
    /// See [`DelayObserver::skipped`].
    pub fn skipped(&self) -> u64 {
        each!(self, o => o.skipped())
    }
    /// See [`DelayObserver::reacquisitions`].
    pub fn reacquisitions(&self) -> u64 {
        each!(self, o => o.reacquisitions())
    }
    /// See [`DelayObserver::recoveries`].
    pub fn recoveries(&self) -> u64 {
        each!(self, o => o.recoveries())
    }
    /// See [`DelayObserver::nis_avg`].
    pub fn nis_avg(&self) -> f64 {
        each!(self, o => o.nis_avg())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::field_of;

    /// `y_k = u_{k−d}` for a 0.2 Hz sine of 0.3 rad, delay `d` ticks, a little
    /// deterministic "noise".
    fn run(obs: &mut AnyDelayObserver, d: usize, ticks: usize) -> f64 {
        let dt = 1e-3;
        let u = |k: usize| 0.3 * (2.0 * std::f64::consts::PI * 0.2 * k as f64 * dt).sin();
        let mut tau = 0.0;
        for k in 0..ticks {
            let y = if k >= d { u(k - d) } else { 0.0 } + 1e-4 * ((k * 7919 % 13) as f64 - 6.0);
            tau = obs.step(u(k), y).unwrap();
        }
        tau
    }

    #[test]
    fn constant_delay_is_found_for_every_order() {
        for order in 1..=10 {
            let mut obs = AnyDelayObserver::new(&DelayObserverSettings::new(order)).unwrap();
            let tau = run(&mut obs, 120, 3000);
            assert!((tau - 0.12).abs() < 2e-3, "order {order}: tau {tau}");
            assert!(obs.x_vec().iter().all(|v| v.is_finite()));
        }
    }

    #[test]
    fn covariance_stays_symmetric_positive_definite() {
        let mut obs = DelayObserver::<3>::new(&DelayObserverSettings::new(2)).unwrap();
        for k in 0..3000 {
            let u = (k as f64 * 1e-3).sin();
            let y = if k > 100 {
                ((k - 100) as f64 * 1e-3).sin()
            } else {
                0.0
            };
            obs.step(u, y).unwrap();
            let p = obs.p();
            assert_eq!(*p, p.transpose());
            assert!(p.cholesky().is_some(), "tick {k}");
        }
    }

    #[test]
    fn non_finite_inputs_are_handled() {
        let mut obs = DelayObserver::<3>::new(&DelayObserverSettings::new(2)).unwrap();
        let before = obs.x;
        assert!(matches!(obs.step(f64::NAN, 0.0), Err(Error::Input { .. })));
        assert_eq!(obs.x, before);
        obs.step(0.1, f64::INFINITY).unwrap();
        obs.step(0.1, f64::NAN).unwrap();
        assert_eq!(obs.skipped(), 2);
        assert!(obs.x.iter().all(|v| v.is_finite()));
    }

    /// The echo of a 0.2 Hz sine of 0.3 rad through a delay of `d(k)` ticks at tick `k`,
    /// with a little deterministic "noise".
    fn echo(k: usize, d: usize) -> (f64, f64) {
        let u = |k: usize| 0.3 * (2.0 * std::f64::consts::PI * 0.2 * k as f64 * 1e-3).sin();
        let y = if k >= d { u(k - d) } else { 0.0 } + 1e-4 * ((k * 7919 % 13) as f64 - 6.0);
        (u(k), y)
    }

    #[test]
    fn tau_max_is_a_round_trip_of_at_most_a_minute() {
        let mut s = DelayObserverSettings::new(2);
        s.tau_max = MAX_TAU;
        assert!(s.validate().is_ok());
        for tau_max in [60.000_001, 1e6, 1e9, 1e15, 1.8e16, 1e300] {
            s.tau_max = tau_max;
            assert!(
                matches!(s.validate(), Err(Error::Config { ref field, .. }) if field == "tau_max"),
                "{tau_max}"
            );
        }
    }

    #[test]
    fn implausible_inputs_are_refused_or_skipped() {
        let mut obs = DelayObserver::<3>::new(&DelayObserverSettings::new(2)).unwrap();
        for k in 0..500 {
            let (u, y) = echo(k, 100);
            obs.step(u, y).unwrap();
        }
        let (x, p) = (obs.x, obs.p);
        for u in [1e300, -1e200, SIGNAL_MAX * 1.000_001, f64::MAX] {
            assert!(
                matches!(obs.step(u, 0.0), Err(Error::Input { ref field, .. }) if field == "u"),
                "{u}"
            );
        }
        assert_eq!(
            (obs.x, obs.p),
            (x, p),
            "a refused u leaves the state as it was"
        );
        let skipped = obs.skipped();
        for y in [1e300, -1e200, SIGNAL_MAX * 1.000_001] {
            obs.step(0.1, y).unwrap();
        }
        assert_eq!(obs.skipped(), skipped + 3);
        // The bound itself is plausible.
        obs.step(SIGNAL_MAX, SIGNAL_MAX).unwrap();
        obs.step(-SIGNAL_MAX, 0.0).unwrap();
        assert_eq!(obs.skipped(), skipped + 3);
        assert!(obs.x.iter().chain(obs.p.iter()).all(|v| v.is_finite()));
    }

    #[test]
    fn the_steady_state_echo_is_the_input() {
        fn check<const S: usize>(order: usize) {
            let obs = DelayObserver::<S>::new(&DelayObserverSettings::new(order)).unwrap();
            let echo = obs.c1.dot(&obs.w_ss) + obs.d;
            assert!((echo - 1.0).abs() < 1e-9, "order {order}: {echo}");
        }
        check::<2>(1);
        check::<3>(2);
        check::<6>(5);
        check::<11>(10);
    }

    /// Train at a 240-tick round trip, spoil the observer with `spoil`, then move the delay
    /// to 80 ticks: the fault must be found (`want`: by the health check the step ends
    /// with, `None`: by a step) and recovered from, and the estimate must get to the new
    /// delay (within the 2 ms of a constant delay).
    fn recovers_from<const S: usize>(
        order: usize,
        want: Option<HealthFault>,
        spoil: impl Fn(&mut DelayObserver<S>),
    ) {
        for reacquire in [true, false] {
            let mut s = DelayObserverSettings::new(order);
            s.reacquire = reacquire;
            let mut obs = DelayObserver::<S>::new(&s).unwrap();
            let mut k = 0;
            while k < 10_000 {
                let (u, y) = echo(k, 240);
                obs.step(u, y).unwrap();
                k += 1;
            }
            assert!((obs.tau() - 0.24).abs() < 2e-3, "trained: {}", obs.tau());
            spoil(&mut obs);
            let (u, y) = echo(k, 240);
            match want {
                Some(fault) => assert_eq!(obs.check_health(u), Some(fault)),
                None => {
                    obs.step(u, y).unwrap();
                    k += 1;
                }
            }
            let why = format!("order {order}, reacquire {reacquire}, {want:?}");
            assert_eq!(obs.recoveries(), 1, "{why}");
            assert!(obs.x.iter().chain(obs.p.iter()).all(|v| v.is_finite()));
            assert_eq!(obs.p, obs.p0, "{why}");
            let end = k + 20_000;
            while k < end {
                let (u, y) = echo(k, 80);
                obs.step(u, y).unwrap();
                k += 1;
            }
            assert!((obs.tau() - 0.08).abs() < 2e-3, "{why}: tau {}", obs.tau());
            assert_eq!(obs.recoveries(), 1, "{why}: no further fault");
        }
    }

    #[test]
    fn a_spoilt_covariance_is_recovered_from() {
        use HealthFault::*;
        // What a step(1e300, 0) left before the inputs were bounded: P infinite.
        recovers_from::<3>(2, None, |o| o.p *= f64::INFINITY);
        recovers_from::<3>(2, None, |o| o.p *= 1e150);
        recovers_from::<2>(1, None, |o| o.p *= f64::INFINITY);
        recovers_from::<6>(5, None, |o| o.p *= 1e150);
        // Each fault the check finds.
        recovers_from::<3>(2, Some(NonFinite), |o| o.p[(0, 1)] = f64::NAN);
        recovers_from::<3>(2, Some(NonFinite), |o| o.x[0] = f64::NAN);
        recovers_from::<3>(2, Some(NonFinite), |o| o.x[2] = f64::INFINITY);
        recovers_from::<3>(2, Some(Unbounded), |o| o.p[(2, 2)] = 1e150);
        recovers_from::<3>(2, Some(Unbounded), |o| o.p[(1, 1)] = 1e150);
        // w₀ is not in the echo at order 2 (C₁ = [0, −1]); the propagation mixes it in.
        recovers_from::<3>(2, None, |o| o.p[(0, 0)] = 1e150);
        recovers_from::<3>(2, Some(Asymmetric), |o| o.p[(1, 0)] += 1e-3);
        recovers_from::<3>(2, Some(Indefinite), |o| o.p = -o.p);
    }

    #[test]
    fn a_healthy_run_needs_no_recovery() {
        for order in 1..=10 {
            let mut obs = AnyDelayObserver::new(&DelayObserverSettings::new(order)).unwrap();
            for k in 0..6000 {
                let (u, y) = echo(k, if k < 3000 { 240 } else { 80 });
                obs.step(u, y).unwrap();
            }
            assert_eq!(obs.recoveries(), 0, "order {order}");
        }
        let mut obs = AnyDelayObserver::new(&DelayObserverSettings::paper(1e-3)).unwrap();
        for k in 0..6000 {
            let (u, y) = echo(k, 120);
            obs.step(u, y).unwrap();
        }
        assert_eq!(obs.recoveries(), 0, "paper");
    }

    #[test]
    fn invalid_settings_name_the_field() {
        let field = |s: &DelayObserverSettings| field_of(AnyDelayObserver::new(s));
        assert_eq!(field(&DelayObserverSettings::new(11)), "order");
        // Each change to order 2's valid settings, and the field its error names.
        type Change = fn(&mut DelayObserverSettings);
        let cases: [(Change, &str); 7] = [
            (|s| s.dt = 0.0, "dt"),
            (|s| s.tau_min = 0.6, "tau_min"),
            (|s| s.q[(1, 1)] = -1.0, "q"),
            (|s| s.p0 = DMatrix::zeros(3, 3), "p0"),
            (|s| s.p0 = DMatrix::identity(2, 2), "p0"),
            (|s| s.r = f64::NAN, "r"),
            (|s| s.tau0 = 1.0, "tau0"),
        ];
        for (change, name) in cases {
            let mut s = DelayObserverSettings::new(2);
            change(&mut s);
            assert_eq!(field(&s), name);
        }
        let mut s = DelayObserverSettings::new(2);
        s.bank_size = 2;
        assert_eq!(field(&s), "bank_size");
        s.bank_size = MAX_BANK_SIZE + 1;
        assert_eq!(field(&s), "bank_size");
        s.bank_size = usize::MAX;
        assert_eq!(field(&s), "bank_size");
        s.bank_size = MAX_BANK_SIZE;
        assert!(s.validate().is_ok());
        assert!(DelayObserver::<4>::new(&DelayObserverSettings::new(2)).is_err());
    }
}
