//! The improved extended active observer (IEAOB), eqs. (3), (13), (21)–(23).
//!
//! A continuous–discrete extended Kalman filter over
//! `X = [q (N), q̇ (N), θ (P), v_v (N), v_c (N), T_ext (N)]`, `S = 5N + P`, for any
//! [`RobotModel`], with the measurement `Y = q + η` (3b). Per tick ([`Ieaob::step`]):
//!
//! 1. measurement update in Joseph form ([`joseph_update`](crate::estimation::kalman::joseph_update)), the innovation covariance
//!    Cholesky-factored; then `θ` is projected back into its valid set (inertia floor);
//! 2. (beyond the paper) a two-sided CUSUM test on each joint's normalised innovation;
//!    when it fires, an unexplained force has appeared: the variances of that joint's
//!    `q`, `q̇` and `T_ext` are re-opened (see `docs/ieaob.md`);
//! 3. propagation over the tick with the torque held (zero-order hold): one classical
//!    Runge–Kutta step of `Ẋ = f(X, u)` and of the transition matrix `Φ̇ = FΦ`, then
//!    `P ← ΦPΦᵀ + ½dt(ΦQ_cΦᵀ + Q_c)`: the Riccati equation (13b) without its measurement
//!    term (which step 1 replaces), solved over the tick ([`Ieaob::predict`]).
//!
//! `f` puts the acceleration in row 2 (DESIGN §3.1):
//! `q̈ = M⁻¹(−V q̇ − g − T_f + u ± T_ext)`, with `T_f = v_c ∘ tanh(q̇/ε) + v_v ∘ q̇` (2), the
//! sign smoothed by `tanh` in `f` and in its Jacobian alike, so `F` is the Jacobian of the
//! model actually propagated.
//!
//! `q` (the settings' `Q`) is the variance added per tick, so `Q_c = Q/dt` in the ODE;
//! `r` is the variance of one measurement (rad²).
//!
//! The state size is checked at compile time:
//!
//! ```compile_fail
//! use teleop_core::estimation::ieaob::{Ieaob, IeaobSettings, Side};
//! use teleop_core::model::PhantomJoint1;
//! // S = 5 is not 5·1 + 1: refused when the constructor is instantiated.
//! let s = IeaobSettings::<1, 5> {
//!     dt: 1e-3,
//!     x0: nalgebra::SVector::zeros(),
//!     q: nalgebra::SMatrix::zeros(),
//!     r: nalgebra::SMatrix::identity(),
//!     p0: nalgebra::SMatrix::identity(),
//!     eps: 1e-3,
//!     jump: None,
//!     learn_gate: None,
//!     contact_q_t: None,
//! };
//! let _ = Ieaob::<PhantomJoint1, 1, 1, 5>::new(PhantomJoint1::default(), Side::Slave, s);
//! ```

use core::fmt;
use core::str::FromStr;

use nalgebra::{SMatrix, SVector};

use crate::estimation::kalman::{joseph_update_selector, symmetrize};
use crate::estimation::{health, plausible, SIGNAL_MAX};
use crate::model::{PhantomJoint1, RobotModel};
use crate::{validate, Error, Result};

/// Which device an observer watches: the sign with which the external torque enters (1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Side {
    /// The master (1a): `+T_h`.
    Master,
    /// The slave (1b), and the VIM's virtual slave (11): `−T_e`.
    Slave,
}

impl Side {
    /// `+1` for the master, `−1` for the slave.
    pub fn sign(self) -> f64 {
        match self {
            Side::Master => 1.0,
            Side::Slave => -1.0,
        }
    }

    /// `"master"` or `"slave"`.
    pub fn as_str(self) -> &'static str {
        match self {
            Side::Master => "master",
            Side::Slave => "slave",
        }
    }
}

impl fmt::Display for Side {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for Side {
    type Err = Error;

    fn from_str(s: &str) -> Result<Self> {
        match s {
            "master" => Ok(Side::Master),
            "slave" => Ok(Side::Slave),
            _ => Err(Error::config("side", s, "must be 'master' or 'slave'")),
        }
    }
}

/// Settings of the force-jump detector (beyond the paper; `docs/ieaob.md`).
///
/// Per joint `j`, with the normalised innovation `e = ν_j / √S_jj` (`S_jj = P_jj + R_jj`
/// of the prior): `g⁺ ← max(0, g⁺ + e − drift)`, `g⁻ ← max(0, g⁻ − e − drift)`. When
/// either exceeds `threshold`, the detector fires: `P[q_j]`, `P[q̇_j]`, `P[T_j]` grow by
/// `var_q`, `var_qd`, `var_t`, both statistics restart at zero and stay there for
/// `refractory` ticks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JumpSettings {
    /// CUSUM drift `k` (in units of the innovation's standard deviation), `≥ 0`.
    pub drift: f64,
    /// CUSUM threshold `h`, `> 0`.
    pub threshold: f64,
    /// Variance added to `P[q_j, q_j]` on a detection, rad².
    pub var_q: f64,
    /// Variance added to `P[q̇_j, q̇_j]` on a detection, (rad/s)².
    pub var_qd: f64,
    /// Variance added to `P[T_j, T_j]` on a detection, (N·m)².
    pub var_t: f64,
    /// Ticks after a detection during which the statistics are held at zero.
    pub refractory: u32,
}

impl Default for JumpSettings {
    /// `drift 0.5`, `threshold 10` (a false alarm every ~70 s of white innovations),
    /// `var_q 1e-6`, `var_qd 1e-2`, `var_t 1e-4`, `refractory 200`.
    fn default() -> Self {
        Self {
            drift: 0.5,
            threshold: 10.0,
            var_q: 1e-6,
            var_qd: 1e-2,
            var_t: 1e-4,
            refractory: 200,
        }
    }
}

impl JumpSettings {
    fn validate(&self) -> Result<()> {
        validate::nonnegative("cusum_drift", self.drift)?;
        validate::positive("cusum_threshold", self.threshold)?;
        validate::nonnegative("jump_var_q", self.var_q)?;
        validate::nonnegative("jump_var_qd", self.var_qd)?;
        validate::nonnegative("jump_var_t", self.var_t)
    }
}

/// Settings of an [`Ieaob`] with `N` joints and `S` states.
#[derive(Debug, Clone, PartialEq)]
pub struct IeaobSettings<const N: usize, const S: usize> {
    /// Tick, s (`> 0`).
    pub dt: f64,
    /// Initial estimate `X̂₀` (finite, `θ` valid for the model).
    pub x0: SVector<f64, S>,
    /// Process-noise covariance, the variance added **per tick** (`Q_c = q/dt`); PSD.
    pub q: SMatrix<f64, S, S>,
    /// Measurement covariance, the variance of one position sample (rad²); SPD.
    pub r: SMatrix<f64, N, N>,
    /// Initial covariance `P₀`; SPD.
    pub p0: SMatrix<f64, S, S>,
    /// Smoothing velocity `ε` of the Coulomb sign `tanh(q̇/ε)`, rad/s (`> 0`).
    pub eps: f64,
    /// The force-jump detector, or `None` (the paper's filter).
    pub jump: Option<JumpSettings>,
    /// Beyond the paper: learn `θ`, `v_v`, `v_c` only while every `|T̂_ext|` is below this
    /// (N·m); at or above it the measurement update holds them (a Schmidt update; `0`
    /// holds them always, the ablation's `no_param_learning`). A wall
    /// pushing back with a torque that follows the joint's own motion is not the random
    /// walk the observer assumes, and the parameters would absorb the difference
    /// (`docs/ieaob.md`). `None`: always learn (the paper's filter).
    pub learn_gate: Option<f64>,
    /// Beyond the paper: the per-tick variance of each `T_ext` while the parameters are
    /// held (by the gate or by the caller), in place of its entry of `q`. In free motion
    /// the external torque is zero and steady, and a small `Q_T` lets the friction be
    /// identified; against a wall it moves with the joint, and needs a larger one.
    /// `None`: `q` throughout.
    pub contact_q_t: Option<f64>,
}

/// Largest `dt·λ` of one RK4 step of the propagation (see [`Ieaob::substeps`]).
pub const RK4_STEP: f64 = 0.5;
/// Most RK4 substeps in one tick.
pub const MAX_SUBSTEPS: usize = 50;

/// Default smoothing velocity of the Coulomb sign, rad/s.
pub const DEFAULT_EPS: f64 = 1e-3;

/// Section IV.A's `X̂₀` of the master (its model exact).
pub const PHANTOM_X0_MASTER: [f64; 6] = [0.0, 0.0, 5.0e-3, -1.5e-3, 1.0e-3, 0.0];
/// Section IV.A's `X̂₀` of the slave (its model 20 % low).
pub const PHANTOM_X0_SLAVE: [f64; 6] = [0.0, 0.0, 4.0e-3, -1.2e-3, 0.8e-3, 0.0];
/// Tuned per-tick process-noise variances of `[q, q̇, M, v_v, v_c, T_ext]`.
pub const PHANTOM_Q_DEFAULT: [f64; 6] = [1e-14, 1e-10, 1e-20, 1e-20, 1e-20, 1e-12];
/// Tuned measurement variance: `σ = 10⁻⁴ rad`, about an encoder's quantisation noise.
pub const PHANTOM_R_DEFAULT: f64 = 1e-8;
/// Tuned initial covariance.
pub const PHANTOM_P0_DEFAULT: [f64; 6] = [1e-8, 1e-6, 1e-6, 1e-6, 1e-6, 1e-4];
/// Section IV.A's printed `Q`.
pub const PHANTOM_Q_PAPER: [f64; 6] = [1e-7, 1e-7, 1e-7, 1e-7, 1e-7, 1e-6];
/// Section IV.A's printed `R`.
pub const PHANTOM_R_PAPER: f64 = 1e-4;
/// Section IV.A's printed `P₀`.
pub const PHANTOM_P0_PAPER: [f64; 6] = [1e-6, 1e-6, 1e-6, 1e-6, 1e-6, 1e-4];

impl IeaobSettings<1, 6> {
    /// The tuned defaults for a 1-DOF Phantom joint on `side` (`docs/ieaob.md`): section
    /// IV.A's `X̂₀`, [`PHANTOM_Q_DEFAULT`], [`PHANTOM_R_DEFAULT`], [`PHANTOM_P0_DEFAULT`],
    /// [`DEFAULT_EPS`], the detector on with [`JumpSettings::default`].
    pub fn phantom(side: Side, dt: f64) -> Self {
        Self::phantom_with(
            side,
            dt,
            (PHANTOM_Q_DEFAULT, PHANTOM_R_DEFAULT, PHANTOM_P0_DEFAULT),
            Some(JumpSettings::default()),
        )
    }

    /// Section IV.A as printed (`Q`, `R`, `P₀`, `X̂₀` of `side`), the detector off.
    pub fn phantom_paper(side: Side, dt: f64) -> Self {
        Self::phantom_with(
            side,
            dt,
            (PHANTOM_Q_PAPER, PHANTOM_R_PAPER, PHANTOM_P0_PAPER),
            None,
        )
    }

    /// A Phantom joint's observer on `side` with the diagonals of `Q` and `P₀` and the
    /// variance `R` given, the jump detector `jump`, [`DEFAULT_EPS`], no learning gate.
    fn phantom_with(
        side: Side,
        dt: f64,
        (q, r, p0): ([f64; 6], f64, [f64; 6]),
        jump: Option<JumpSettings>,
    ) -> Self {
        Self {
            dt,
            x0: Self::x0_of(side),
            q: SMatrix::from_diagonal(&SVector::from(q)),
            r: SMatrix::<f64, 1, 1>::new(r),
            p0: SMatrix::from_diagonal(&SVector::from(p0)),
            eps: DEFAULT_EPS,
            jump,
            learn_gate: None,
            contact_q_t: None,
        }
    }

    fn x0_of(side: Side) -> SVector<f64, 6> {
        SVector::from(match side {
            Side::Master => PHANTOM_X0_MASTER,
            Side::Slave => PHANTOM_X0_SLAVE,
        })
    }
}

/// The IEAOB of one device: robot model `R` with `N` joints and `P` parameters, `S = 5N + P`
/// states.
#[derive(Debug, Clone)]
pub struct Ieaob<R, const N: usize, const P: usize, const S: usize> {
    model: R,
    side: Side,
    dt: f64,
    eps: f64,
    qc: Noise<S>,
    qc_contact: Noise<S>,
    r: SMatrix<f64, N, N>,
    h: SMatrix<f64, N, S>,
    jump: Option<JumpSettings>,
    learn_gate: Option<f64>,
    st: FilterState<N, S>,
    x0: SVector<f64, S>,
    p0: SMatrix<f64, S, S>,
    /// The health check's bound on each variance, `HEALTH_GROWTH·P₀ᵢᵢ`.
    p_bound: SVector<f64, S>,
    recoveries: u64,
    /// The smooth sign at the last posterior (see [`SignMemo`]).
    sign: SignMemo<N>,
    /// The first RK4 stage of the next propagation, computed ahead by
    /// [`Ieaob::acceleration_ahead`], with the state and torque it was computed at.
    ahead: Option<Ahead<N, S>>,
    /// Whether `st.x` and `st.p` are those the last propagation checked finite (and
    /// stored), untouched since: the health check need not check them again.
    checked_finite: bool,
}

pub use crate::estimation::health::{HealthFault, HEALTH_ASYMMETRY, HEALTH_GROWTH};

/// The IEAOB of the 1-DOF Phantom joint (37): `X = [q, q̇, M, v_v, v_c, T_ext]`.
pub type PhantomJoint1Ieaob = Ieaob<PhantomJoint1, 1, 1, 6>;

impl<R: RobotModel<N, P>, const N: usize, const P: usize, const S: usize> Ieaob<R, N, P, S> {
    const STATE_SIZE_OK: () = assert!(S == 5 * N + P, "Ieaob needs S = 5N + P");

    /// Index of `q̇` in `X`.
    pub const QD: usize = N;
    /// Index of `θ` in `X`.
    pub const THETA: usize = 2 * N;
    /// Index of `v_v` in `X`.
    pub const VV: usize = 2 * N + P;
    /// Index of `v_c` in `X`.
    pub const VC: usize = 3 * N + P;
    /// Index of `T_ext` in `X`.
    pub const TEXT: usize = 4 * N + P;

    /// Build an observer, validating every setting; errors name the field
    /// (`"dt"`, `"x0[2]"`, `"q[5]"`, `"r"`, `"p0[1]"`, `"eps"`, `"cusum_threshold"`, ...).
    pub fn new(model: R, side: Side, settings: IeaobSettings<N, S>) -> Result<Self> {
        #[allow(clippy::let_unit_value)]
        let () = Self::STATE_SIZE_OK;
        let IeaobSettings {
            dt,
            x0,
            q,
            r,
            p0,
            eps,
            jump,
            learn_gate,
            contact_q_t,
        } = settings;
        validate::positive("dt", dt)?;
        for (i, v) in x0.iter().enumerate() {
            if !v.is_finite() {
                return Err(Error::config(format!("x0[{i}]"), v, "must be finite"));
            }
        }
        let theta: SVector<f64, P> = x0.fixed_rows::<P>(Self::THETA).into_owned();
        if let Some((i, reason)) = model.invalid_theta(&theta) {
            let k = Self::THETA + i;
            return Err(Error::config(format!("x0[{k}]"), x0[k], reason));
        }
        validate::diag_nonneg("q", q.diagonal().as_slice())?;
        validate::psd("q", &q)?;
        if let Some(v) = (q / dt).iter().find(|v| !v.is_finite()) {
            return Err(Error::config(
                "q",
                v,
                format!("q/dt must be finite (dt = {dt}): the per-tick variance is too large"),
            ));
        }
        if N == 1 {
            validate::positive("r", r[(0, 0)])?;
        } else {
            validate::diag_positive("r", r.diagonal().as_slice())?;
        }
        validate::spd("r", &r)?;
        validate::diag_positive("p0", p0.diagonal().as_slice())?;
        validate::spd("p0", &p0)?;
        validate::positive("eps", eps)?;
        if let Some(j) = &jump {
            j.validate()?;
        }
        if let Some(g) = learn_gate {
            validate::nonnegative("learn_gate", g)?;
        }
        let mut q_contact = q;
        if let Some(v) = contact_q_t {
            validate::nonnegative("contact_q_t", v)?;
            for j in 0..N {
                let k = Self::TEXT + j;
                q_contact[(k, k)] = v;
            }
            validate::psd("contact_q_t", &q_contact)?;
        }
        let mut h = SMatrix::<f64, N, S>::zeros();
        for j in 0..N {
            h[(j, j)] = 1.0;
        }
        let p_bound = SVector::<f64, S>::from_fn(|i, _| HEALTH_GROWTH * p0[(i, i)]);
        let qd0: [f64; N] = core::array::from_fn(|j| x0[Self::QD + j]);
        Ok(Self {
            model,
            side,
            dt,
            eps,
            qc: Noise::new(q / dt),
            qc_contact: Noise::new(q_contact / dt),
            r,
            h,
            jump,
            learn_gate,
            st: FilterState {
                x: x0,
                p: p0,
                g_pos: SVector::zeros(),
                g_neg: SVector::zeros(),
                hold: [0; N],
                detections: 0,
                skipped: 0,
                held: 0,
                holding: false,
                nis: 0.0,
            },
            x0,
            p0,
            p_bound,
            recoveries: 0,
            sign: SignMemo {
                qd: qd0.map(f64::to_bits),
                tanh: qd0.map(|v| (v / eps).tanh()),
            },
            ahead: None,
            checked_finite: false,
        })
    }

    /// The smooth Coulomb sign `tanh(v/ε)` of joint `j` at the velocity `v`, as the model
    /// uses it: for the friction a controller feeds forward at the observer's velocity
    /// estimate, whose sign the observer has at hand. The value remembered at the last
    /// posterior's velocity is used when `v` is that velocity, bit for bit; any other is
    /// computed.
    ///
    /// # Panics
    ///
    /// If `j ≥ N` (there is no such joint).
    #[inline]
    pub fn smooth_sign(&self, j: usize, v: f64) -> f64 {
        if v.to_bits() == self.sign.qd[j] {
            self.sign.tanh[j]
        } else {
            (v / self.eps).tanh()
        }
    }

    /// Remember the smooth sign at the current estimate's velocities.
    fn remember_sign(&mut self) {
        for j in 0..N {
            let v = self.st.x[Self::QD + j];
            if v.to_bits() != self.sign.qd[j] {
                self.sign.qd[j] = v.to_bits();
                self.sign.tanh[j] = (v / self.eps).tanh();
            }
        }
    }

    /// The rigid-body and friction terms at `(x, u)` and the acceleration `q̈` of (22a).
    fn dynamics(&self, x: &SVector<f64, S>, u: &SVector<f64, N>) -> Result<Dynamics<N, P>> {
        let q: SVector<f64, N> = x.fixed_rows::<N>(0).into_owned();
        let qd: SVector<f64, N> = x.fixed_rows::<N>(Self::QD).into_owned();
        let th: SVector<f64, P> = x.fixed_rows::<P>(Self::THETA).into_owned();
        let vv: SVector<f64, N> = x.fixed_rows::<N>(Self::VV).into_owned();
        let vc: SVector<f64, N> = x.fixed_rows::<N>(Self::VC).into_owned();
        let t: SVector<f64, N> = x.fixed_rows::<N>(Self::TEXT).into_owned();
        let tanh = SVector::<f64, N>::from_fn(|j, _| self.smooth_sign(j, qd[j]));
        // (23) with the smooth sign.
        let tf = vc.component_mul(&tanh) + vv.component_mul(&qd);
        let b = u + t * self.side.sign()
            - self.model.coriolis_torque(&q, &qd, &th)
            - self.model.gravity(&q, &th)
            - tf;
        let m = self.model.inertia(&q, &th);
        let chol = m
            .cholesky()
            .ok_or_else(|| Error::numerical("inertia matrix is not positive definite"))?;
        let a = chol.solve(&b);
        Ok(Dynamics {
            q,
            qd,
            th,
            vv,
            vc,
            tanh,
            chol,
            a,
        })
    }

    /// `f(X, u)` of (22a) (acceleration in row 2) and its Jacobian `F` (22b), with the
    /// smooth sign. Fails if `M(q, θ)` is not positive definite.
    pub fn f_and_jacobian(
        &self,
        x: &SVector<f64, S>,
        u: &SVector<f64, N>,
    ) -> Result<(SVector<f64, S>, SMatrix<f64, S, S>)> {
        let (f, f2) = self.f_and_rows(x, u)?;
        Ok((f, jacobian_of::<N, S>(&f2)))
    }

    /// [`Ieaob::f_and_jacobian`] with only the Jacobian's rows `N..2N` (the `q̈` rows): its
    /// rows `0..N` are `[0 I 0 …]` and the rest zero, whatever the state.
    fn f_and_rows(
        &self,
        x: &SVector<f64, S>,
        u: &SVector<f64, N>,
    ) -> Result<(SVector<f64, S>, SMatrix<f64, N, S>)> {
        let Dynamics {
            q,
            qd,
            th,
            vv,
            vc,
            tanh,
            chol,
            a,
        } = self.dynamics(x, u)?;
        let sign = self.side.sign();

        let mut f = SVector::<f64, S>::zeros();
        f.fixed_rows_mut::<N>(0).copy_from(&qd);
        f.fixed_rows_mut::<N>(Self::QD).copy_from(&a);

        let sech2 = tanh.map(|v| 1.0 - v * v);
        let dtf_dqd = vv + vc.component_mul(&sech2) / self.eps;
        // (22b), row 2.
        let f21 = -chol.solve(
            &(self.model.d_inertia_a_dq(&q, &th, &a)
                + self.model.d_coriolis_dq(&q, &qd, &th)
                + self.model.d_gravity_dq(&q, &th)),
        );
        let f22 = -chol
            .solve(&(self.model.d_coriolis_dqd(&q, &qd, &th) + SMatrix::from_diagonal(&dtf_dqd)));
        let f23 = -chol.solve(
            &(self.model.d_inertia_a_dtheta(&q, &th, &a)
                + self.model.d_coriolis_dtheta(&q, &qd, &th)
                + self.model.d_gravity_dtheta(&q, &th)),
        );
        let f24 = -chol.solve(&SMatrix::<f64, N, N>::from_diagonal(&qd));
        let f25 = -chol.solve(&SMatrix::<f64, N, N>::from_diagonal(&tanh));
        let f26 = chol.solve(&SMatrix::<f64, N, N>::identity()) * sign;

        let mut f2 = SMatrix::<f64, N, S>::zeros();
        f2.fixed_view_mut::<N, N>(0, 0).copy_from(&f21);
        f2.fixed_view_mut::<N, N>(0, Self::QD).copy_from(&f22);
        f2.fixed_view_mut::<N, P>(0, Self::THETA).copy_from(&f23);
        f2.fixed_view_mut::<N, N>(0, Self::VV).copy_from(&f24);
        f2.fixed_view_mut::<N, N>(0, Self::VC).copy_from(&f25);
        f2.fixed_view_mut::<N, N>(0, Self::TEXT).copy_from(&f26);
        Ok((f, f2))
    }

    /// Propagate `(x, P)` over one tick with `u` held, the discretisation of (13b) in
    /// `docs/ieaob.md`: per (sub)step of length `h`, one classical RK4 step of
    /// `Ẋ = f(X, u)` together with the transition matrix `Φ̇ = F(X) Φ`, `Φ(0) = I` (`F`
    /// re-evaluated at each stage, so `Φ` is that of the trajectory actually taken), then
    /// `P ← Φ P Φᵀ + ½ h (Φ Q_c Φᵀ + Q_c)`: the exact solution of the Riccati equation
    /// without its measurement term, `P(h) = Φ P Φᵀ + ∫ Φ Q_c Φᵀ`, with the integral by the
    /// trapezoid rule. A congruence plus a PSD term, so `P` stays symmetric positive
    /// (semi-)definite whatever the step, which a Runge–Kutta step of `Ṗ = FP + PFᵀ + Q_c`
    /// does not guarantee. One step per tick unless the `(q, q̇)` block of `F` is stiff (a
    /// tiny `M̂` or a sharp smooth sign): then [`substeps`](Self::substeps) equal substeps.
    /// Allocates nothing.
    pub fn predict(
        &self,
        x: &SVector<f64, S>,
        p: &SMatrix<f64, S, S>,
        u: &SVector<f64, N>,
    ) -> Result<(SVector<f64, S>, SMatrix<f64, S, S>)> {
        self.predict_in(x, p, u, self.st.holding, self.dt, None)
    }

    /// [`Ieaob::predict`] over `span` seconds (a whole number of ticks) with the process
    /// noise of the regime `holding` (see [`IeaobSettings::contact_q_t`]).
    fn predict_in(
        &self,
        x: &SVector<f64, S>,
        p: &SMatrix<f64, S, S>,
        u: &SVector<f64, N>,
        holding: bool,
        span: f64,
        first: Option<Stage<N, S>>,
    ) -> Result<(SVector<f64, S>, SMatrix<f64, S, S>)> {
        // The Jacobian at the start serves twice: for the number of substeps and as the
        // first stage of the first of them. `first`, when given, is `f_and_rows(x, u)`.
        let first = match first {
            Some(f) => f,
            None => self.f_and_rows(x, u)?,
        };
        let n = substeps_of_rows::<N, S>(&first.1, span)?;
        let dt = span / n as f64;
        let h = 0.5 * dt;
        let w = dt / 6.0;
        let qc = if holding { &self.qc_contact } else { &self.qc };
        let mut x = *x;
        let mut p = *p;
        for i in 0..n {
            // Stages of Φ̇ = FΦ from Φ = I: D1 = F1, D2 = F2 (I + h D1), ... Every F is zero
            // below its first 2N rows (22b), so every D is, and Φ − I: the products use
            // only those rows (`stage`, `congruence_top`), bit for bit the dense ones.
            let (k1, f1) = if i == 0 {
                first
            } else {
                self.f_and_rows(&x, u)?
            };
            let d1 = jacobian_of::<N, S>(&f1);
            let (k2, f2) = self.f_and_rows(&(x + k1 * h), u)?;
            let d2 = stage::<N, S>(&f2, &d1, h);
            let (k3, f3) = self.f_and_rows(&(x + k2 * h), u)?;
            let d3 = stage::<N, S>(&f3, &d2, h);
            let (k4, f4) = self.f_and_rows(&(x + k3 * dt), u)?;
            let d4 = stage::<N, S>(&f4, &d3, dt);
            x += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * w;
            let mut g = SMatrix::<f64, S, S>::zeros();
            for c in 0..S {
                for r in 0..2 * N {
                    g[(r, c)] = (d1[(r, c)] + d2[(r, c)] * 2.0 + d3[(r, c)] * 2.0 + d4[(r, c)]) * w;
                }
            }
            // (13b) over the step: Φ P Φᵀ + ½h(Φ Q_c Φᵀ + Q_c), Φ = I + G.
            let noise = if qc.diagonal {
                congruence_top_diagonal::<N, S>(&g, &qc.m)
            } else {
                congruence_top::<N, S>(&g, &qc.m)
            };
            p = congruence_top::<N, S>(&g, &p) + (noise + qc.m) * h;
        }
        symmetrize(&mut p);
        Ok((x, p))
    }

    /// RK4 substeps of the tick from `(x, u)`: `⌈dt·λ / 0.5⌉` clamped to
    /// `1..=`[`MAX_SUBSTEPS`], `λ` the largest absolute row sum of the `(q, q̇)` block of `F`
    /// (a bound on its eigenvalues). With the Phantom's values `dt·λ ≈ 0.2`: one step.
    pub fn substeps(&self, x: &SVector<f64, S>, u: &SVector<f64, N>) -> Result<usize> {
        let (_, fj) = self.f_and_jacobian(x, u)?;
        substeps_of::<N, S>(&fj, self.dt)
    }

    /// One tick of an observer on its own: fuse the measurement `y` of this tick, then
    /// propagate over the tick with the torque `u`, then check its health
    /// ([`Ieaob::check_health`]: a fault is recovered from, counted in
    /// [`Ieaob::recoveries`]). Returns the estimate for the next tick (the new
    /// [`Ieaob::x`]). (A controller calls [`Ieaob::update`] and [`Ieaob::propagate`]
    /// instead, with its own screening and health check around them.)
    ///
    /// A measurement with an entry that is NaN, infinite or beyond the plausibility bound
    /// [`SIGNAL_MAX`] is not fused (counted in [`Ieaob::skipped`]); the propagation still
    /// runs. Such a `u` is an [`Error::Input`] for `"u"`; a numerical failure is an
    /// [`Error::Numerical`]; in both cases the observer is left as it was. Allocates
    /// nothing unless it fails.
    pub fn step(&mut self, y: &SVector<f64, N>, u: &SVector<f64, N>) -> Result<&SVector<f64, S>> {
        check_u(u)?;
        if let Some(v) = u.iter().find(|v| !plausible(**v)) {
            return Err(Error::input(
                "u",
                format!("must be within +-{SIGNAL_MAX:e} (the plausibility bound), got {v:e}"),
            ));
        }
        let y = y.map(|v| if plausible(v) { v } else { f64::NAN });
        let before = self.st;
        self.fuse(&y, false)?;
        let predicted = self
            .predict_in(&self.st.x, &self.st.p, u, self.st.holding, self.dt, None)
            .and_then(|(x, p)| check_finite(&x, &p).map(|()| (x, p)));
        match predicted {
            Ok((x_new, p_new)) => {
                self.st.x = x_new;
                self.st.p = p_new;
                self.checked_finite = true;
            }
            Err(e) => {
                self.st = before;
                return Err(e);
            }
        }
        self.check_health();
        Ok(&self.st.x)
    }

    /// The first half of [`Ieaob::step`]: fuse the measurement `y` of this tick (and run
    /// the jump detector), leaving the posterior `X̂_k|k` in [`Ieaob::x`]. A controller
    /// calls this, computes its torque from the posterior, then [`Ieaob::propagate`]s with
    /// that torque. A non-finite `y` is skipped and counted. On error the observer is left
    /// as it was. Allocates nothing unless it fails.
    pub fn update(&mut self, y: &SVector<f64, N>) -> Result<&SVector<f64, S>> {
        self.update_holding(y, false)
    }

    /// [`Ieaob::update`], holding the parameters `θ`, `v_v`, `v_c` this time if
    /// `hold_parameters` (as the learning gate does; counted in [`Ieaob::held`]): for a
    /// caller that knows better than the observer when the external torque is not a random
    /// walk (the VIM, told by the slave that it is in contact).
    pub fn update_holding(
        &mut self,
        y: &SVector<f64, N>,
        hold_parameters: bool,
    ) -> Result<&SVector<f64, S>> {
        self.fuse(y, hold_parameters)?;
        Ok(&self.st.x)
    }

    /// The second half of [`Ieaob::step`]: propagate `(X̂, P)` over one tick with the
    /// torque `u` held. Errors as [`Ieaob::step`]; on error the observer is left as it was.
    pub fn propagate(&mut self, u: &SVector<f64, N>) -> Result<&SVector<f64, S>> {
        self.propagate_ticks(u, 1)
    }

    /// [`Ieaob::propagate`] over `ticks` ticks at once with `u` held (`ticks ≥ 1`; the
    /// substeps follow the span, and the process noise is the same `ticks·q`): for an
    /// observer that catches up with data arriving in bursts, as the VIM's does.
    pub fn propagate_ticks(&mut self, u: &SVector<f64, N>, ticks: u32) -> Result<&SVector<f64, S>> {
        check_u(u)?;
        if ticks == 0 {
            return Err(Error::input("ticks", "must be >= 1"));
        }
        let span = self.dt * f64::from(ticks);
        // The first stage computed ahead, if it was computed at this very state and torque.
        let first = self
            .ahead
            .take()
            .filter(|a| same_bits(&a.x, &self.st.x) && same_bits(&a.u, u))
            .map(|a| a.stage);
        let (x_new, p_new) =
            self.predict_in(&self.st.x, &self.st.p, u, self.st.holding, span, first)?;
        check_finite(&x_new, &p_new)?;
        self.st.x = x_new;
        self.st.p = p_new;
        self.checked_finite = true;
        Ok(&self.st.x)
    }

    /// The acceleration `q̈` of the observer's model (row 2 of (22a)) at its current
    /// estimate with torque `u`: what Theorem 1's `F23` is evaluated with.
    pub fn acceleration(&self, u: &SVector<f64, N>) -> Result<SVector<f64, N>> {
        Ok(self.dynamics(&self.st.x, u)?.a)
    }

    /// [`Ieaob::acceleration`] for a torque `u` the observer is then propagated with: the
    /// acceleration is the first RK4 stage's, which is computed here and kept for the next
    /// [`Ieaob::propagate`] (used only if the estimate and the torque are still, bit for
    /// bit, those it was computed at). The same value, and the same error, as
    /// [`Ieaob::acceleration`].
    pub fn acceleration_ahead(&mut self, u: &SVector<f64, N>) -> Result<SVector<f64, N>> {
        self.ahead = None;
        let stage = self.f_and_rows(&self.st.x, u)?;
        let a = stage.0.fixed_rows::<N>(Self::QD).into_owned();
        self.ahead = Some(Ahead {
            x: self.st.x,
            u: *u,
            stage,
        });
        Ok(a)
    }

    /// Fuse `y` into the filter state, in place: every check that can fail comes first
    /// (the update itself leaves `x` and `P` as they were when it fails), so on error the
    /// observer is left as it was.
    fn fuse(&mut self, y: &SVector<f64, N>, hold_parameters: bool) -> Result<()> {
        self.checked_finite = false;
        // A skipped measurement keeps the regime it was in.
        let mut holding = self.st.holding || hold_parameters;
        let fused = y.iter().all(|v| v.is_finite());
        let mut e = SVector::<f64, N>::zeros();
        if fused {
            let st = &self.st;
            let nu = y - self.h * st.x;
            for j in 0..N {
                e[j] = nu[j] / (st.p[(j, j)] + self.r[(j, j)]).sqrt();
            }
            // Hold while any external torque is estimated, and while the jump detector
            // fires or rests after firing (the onset of a contact, before T̂ has risen:
            // the firing tick has the largest innovation of all).
            let fires = |j: usize| {
                self.jump.as_ref().is_some_and(|js| {
                    st.hold[j] == 0
                        && ((st.g_pos[j] + e[j] - js.drift).max(0.0) > js.threshold
                            || (st.g_neg[j] - e[j] - js.drift).max(0.0) > js.threshold)
                })
            };
            let hold = hold_parameters
                || self.learn_gate.is_some_and(|g| {
                    (0..N).any(|j| st.x[Self::TEXT + j].abs() >= g || st.hold[j] > 0 || fires(j))
                });
            let mut upd = [true; S];
            if hold {
                for u in upd.iter_mut().take(Self::TEXT).skip(Self::THETA) {
                    *u = false;
                }
            }
            let st = &mut self.st;
            st.nis = joseph_update_selector(&mut st.x, &mut st.p, &nu, &self.r, &upd)?;
            holding = hold;
            if hold {
                st.held += 1;
            }
            let mut th: SVector<f64, P> = st.x.fixed_rows::<P>(Self::THETA).into_owned();
            self.model.project(&mut th);
            st.x.fixed_rows_mut::<P>(Self::THETA).copy_from(&th);
        } else {
            self.st.skipped += 1;
        }
        let st = &mut self.st;
        st.holding = holding;

        if let Some(js) = &self.jump {
            for j in 0..N {
                if st.hold[j] > 0 {
                    st.hold[j] -= 1;
                } else if fused {
                    st.g_pos[j] = (st.g_pos[j] + e[j] - js.drift).max(0.0);
                    st.g_neg[j] = (st.g_neg[j] - e[j] - js.drift).max(0.0);
                    if st.g_pos[j] > js.threshold || st.g_neg[j] > js.threshold {
                        // A jump of T_ext at an unknown recent tick, which has already
                        // moved q̇ and q: re-open the three.
                        st.p[(j, j)] += js.var_q;
                        st.p[(Self::QD + j, Self::QD + j)] += js.var_qd;
                        st.p[(Self::TEXT + j, Self::TEXT + j)] += js.var_t;
                        st.g_pos[j] = 0.0;
                        st.g_neg[j] = 0.0;
                        st.hold[j] = js.refractory;
                        st.detections += 1;
                    }
                }
            }
        }
        self.remember_sign();
        Ok(())
    }

    /// Check the estimator's health: `X̂` and `P` finite, `P` symmetric (to
    /// [`HEALTH_ASYMMETRY`]), positive definite (it has a Cholesky factor) and bounded (no
    /// variance above [`HEALTH_GROWTH`]·`P₀`). On a fault, [`Ieaob::recover`] and return
    /// it. A controller calls this once per tick; it allocates nothing.
    pub fn check_health(&mut self) -> Option<HealthFault> {
        let fault = self.health();
        if fault.is_some() {
            self.recover();
        }
        fault
    }

    fn health(&self) -> Option<HealthFault> {
        // (The propagation that stored `x` and `P` found them finite already.)
        if !self.checked_finite && health::non_finite(&self.st.x, &self.st.p) {
            return Some(HealthFault::NonFinite);
        }
        for i in 0..S {
            if self.st.p[(i, i)] > self.p_bound[i] {
                return Some(HealthFault::Unbounded);
            }
        }
        health::shape_fault(&self.st.p)
    }

    /// The documented recovery from a health fault or a failed update: `P ← P₀` (the
    /// observer is as unsure as at the start, and re-learns), `X̂` kept but any
    /// non-finite entry (which no update commits) reset to `X̂₀`'s and the parameters
    /// projected into the model's valid set, the jump detector's statistics cleared.
    /// Counted in [`Ieaob::recoveries`].
    pub fn recover(&mut self) {
        self.checked_finite = false;
        self.st.p = self.p0;
        for (v, v0) in self.st.x.iter_mut().zip(self.x0.iter()) {
            if !v.is_finite() {
                *v = *v0;
            }
        }
        let mut th: SVector<f64, P> = self.st.x.fixed_rows::<P>(Self::THETA).into_owned();
        self.model.project(&mut th);
        self.st.x.fixed_rows_mut::<P>(Self::THETA).copy_from(&th);
        self.st.g_pos = SVector::zeros();
        self.st.g_neg = SVector::zeros();
        self.recoveries += 1;
    }

    /// Re-acquire after the measurement guard judged the observer lost (too many
    /// readings in a row failed its χ² gate): the position and velocity variances are
    /// re-opened to `P₀`'s plus the innovation `ν` squared (position) and `(ν/dt)²`
    /// (velocity), each at most `10⁻²·`[`HEALTH_GROWTH`] times its `P₀`, with their
    /// correlations cleared, so that the next update believes the reading. Counted in
    /// [`Ieaob::recoveries`].
    pub fn reacquire(&mut self, nu: &SVector<f64, N>) {
        self.checked_finite = false;
        for j in 0..N {
            for &i in &[j, Self::QD + j] {
                for k in 0..S {
                    if k != i {
                        self.st.p[(i, k)] = 0.0;
                        self.st.p[(k, i)] = 0.0;
                    }
                }
            }
            // Each capped at a hundredth of the health bound, so that the check does not
            // take the re-acquisition for a runaway covariance.
            let nu2 = nu[j] * nu[j];
            let cap = |i: usize| 1e-2 * HEALTH_GROWTH * self.p0[(i, i)];
            self.st.p[(j, j)] = (self.p0[(j, j)] + nu2).min(cap(j));
            let qd = Self::QD + j;
            self.st.p[(qd, qd)] = (self.p0[(qd, qd)] + nu2 / (self.dt * self.dt)).min(cap(qd));
        }
        self.recoveries += 1;
    }

    /// Recoveries and re-acquisitions so far ([`Ieaob::recover`], [`Ieaob::reacquire`]).
    pub fn recoveries(&self) -> u64 {
        self.recoveries
    }

    /// The measurement covariance `R`.
    pub fn r(&self) -> &SMatrix<f64, N, N> {
        &self.r
    }

    /// The state estimate `X̂` (after the last [`Ieaob::step`], the prediction for the
    /// next tick).
    pub fn x(&self) -> &SVector<f64, S> {
        &self.st.x
    }

    /// Its covariance `P` (symmetric).
    pub fn p(&self) -> &SMatrix<f64, S, S> {
        &self.st.p
    }

    /// How many measurements were skipped as non-finite.
    pub fn skipped(&self) -> u64 {
        self.st.skipped
    }

    /// How many measurement updates held the parameters (see
    /// [`IeaobSettings::learn_gate`]).
    pub fn held(&self) -> u64 {
        self.st.held
    }

    /// Whether the last update held the parameters (and the propagation uses
    /// [`IeaobSettings::contact_q_t`]).
    pub fn holding(&self) -> bool {
        self.st.holding
    }

    /// The learning gate, N·m, `None` when parameters are always learnt.
    pub fn learn_gate(&self) -> Option<f64> {
        self.learn_gate
    }

    /// How many times the force-jump detector fired (all joints).
    pub fn detections(&self) -> u64 {
        self.st.detections
    }

    /// The detector's statistics `(g⁺, g⁻)`, one entry per joint.
    pub fn cusum(&self) -> (&SVector<f64, N>, &SVector<f64, N>) {
        (&self.st.g_pos, &self.st.g_neg)
    }

    /// Normalised innovation squared of the last fused measurement (0 before any).
    pub fn nis(&self) -> f64 {
        self.st.nis
    }

    /// The side (sign of `T_ext`).
    pub fn side(&self) -> Side {
        self.side
    }

    /// The tick, s.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// The smoothing velocity of the Coulomb sign, rad/s.
    pub fn eps(&self) -> f64 {
        self.eps
    }

    /// The detector's settings, `None` when it is off.
    pub fn jump(&self) -> Option<&JumpSettings> {
        self.jump.as_ref()
    }

    /// The robot model.
    pub fn model(&self) -> &R {
        &self.model
    }
}

/// A process-noise intensity `Q_c`, and whether it is diagonal (the usual case, whose
/// congruence has a cheaper exact form).
#[derive(Debug, Clone, Copy)]
struct Noise<const S: usize> {
    m: SMatrix<f64, S, S>,
    diagonal: bool,
}

impl<const S: usize> Noise<S> {
    fn new(m: SMatrix<f64, S, S>) -> Self {
        let diagonal = (0..S).all(|i| (0..S).all(|j| i == j || m[(i, j)] == 0.0));
        Self { m, diagonal }
    }
}

/// `f(X, u)` and the Jacobian's rows `N..2N` at one state ([`Ieaob::f_and_rows`]).
type Stage<const N: usize, const S: usize> = (SVector<f64, S>, SMatrix<f64, N, S>);

/// A first RK4 stage computed ahead ([`Ieaob::acceleration_ahead`]) at `(x, u)`.
#[derive(Debug, Clone, Copy)]
struct Ahead<const N: usize, const S: usize> {
    x: SVector<f64, S>,
    u: SVector<f64, N>,
    stage: Stage<N, S>,
}

/// The smooth sign `tanh(q̇_j/ε)` at the velocities of the last posterior, keyed on their
/// bits: a function of `q̇` alone, which a controller's tick evaluates at the posterior up
/// to three times (the model acceleration, the friction fed forward, the first RK4
/// stage). Whatever the key, the value is the one `tanh` gives.
#[derive(Debug, Clone, Copy)]
struct SignMemo<const N: usize> {
    qd: [u64; N],
    tanh: [f64; N],
}

/// Whether `a` and `b` hold the same floats, bit for bit.
fn same_bits<const R: usize>(a: &SVector<f64, R>, b: &SVector<f64, R>) -> bool {
    a.iter()
        .zip(b.iter())
        .all(|(u, v)| u.to_bits() == v.to_bits())
}

/// What [`Ieaob::f_and_jacobian`] needs of the model at one state.
struct Dynamics<const N: usize, const P: usize> {
    q: SVector<f64, N>,
    qd: SVector<f64, N>,
    th: SVector<f64, P>,
    vv: SVector<f64, N>,
    vc: SVector<f64, N>,
    tanh: SVector<f64, N>,
    chol: nalgebra::Cholesky<f64, nalgebra::Const<N>>,
    a: SVector<f64, N>,
}

/// The substeps of a tick for the Jacobian `fj` (see [`Ieaob::substeps`]).
fn substeps_of<const N: usize, const S: usize>(fj: &SMatrix<f64, S, S>, dt: f64) -> Result<usize> {
    let mut lam = 0.0_f64;
    for i in 0..2 * N {
        let row: f64 = (0..2 * N).map(|j| fj[(i, j)].abs()).sum();
        lam = lam.max(row);
    }
    substeps_for(lam, dt)
}

/// The substeps for the bound `lam` on the `(q, q̇)` block's eigenvalues.
fn substeps_for(lam: f64, dt: f64) -> Result<usize> {
    if !lam.is_finite() {
        return Err(Error::numerical("Jacobian is not finite"));
    }
    let n = (dt * lam / RK4_STEP).ceil();
    Ok(if n <= 1.0 {
        1
    } else if n >= MAX_SUBSTEPS as f64 {
        MAX_SUBSTEPS
    } else {
        n as usize
    })
}

/// [`substeps_of`] from the Jacobian's rows `N..2N` alone (its rows `0..N` are
/// `[0 I 0 …]`, whose `(q, q̇)` row sums are exactly 1): the same number.
fn substeps_of_rows<const N: usize, const S: usize>(
    f2: &SMatrix<f64, N, S>,
    dt: f64,
) -> Result<usize> {
    let mut lam = 0.0_f64;
    for i in 0..2 * N {
        let row: f64 = if i < N {
            (0..2 * N)
                .map(|j| if j == N + i { 1.0_f64 } else { 0.0 })
                .sum()
        } else {
            (0..2 * N).map(|j| f2[(i - N, j)].abs()).sum()
        };
        lam = lam.max(row);
    }
    substeps_for(lam, dt)
}

/// The whole Jacobian from its rows `N..2N` (see [`Ieaob::f_and_jacobian`]).
fn jacobian_of<const N: usize, const S: usize>(f2: &SMatrix<f64, N, S>) -> SMatrix<f64, S, S> {
    let mut fj = SMatrix::<f64, S, S>::zeros();
    for j in 0..N {
        fj[(j, N + j)] = 1.0;
    }
    fj.fixed_rows_mut::<N>(N).copy_from(f2);
    fj
}

/// The next RK4 stage product `F (I + c D)`, for the Jacobian `F` given by its rows `N..2N`
/// (`f2`; rows `0..N` are `[0 I 0 …]`, the rest zero) and a stage product `D` zero below
/// its first `2N` rows. Bit for bit [`mul_top`]`(F, I + c D)`: every term left out is an
/// exact zero (`I + c D` is the identity below those rows), the others are summed in the
/// dense product's order.
fn stage<const N: usize, const S: usize>(
    f2: &SMatrix<f64, N, S>,
    d: &SMatrix<f64, S, S>,
    c: f64,
) -> SMatrix<f64, S, S> {
    let m = |k: usize, col: usize| -> f64 {
        let e = if k == col { 1.0 } else { 0.0 };
        e + d[(k, col)] * c
    };
    let mut out = SMatrix::<f64, S, S>::zeros();
    for col in 0..S {
        for j in 0..N {
            out[(j, col)] = m(N + j, col);
        }
        for i in 0..N {
            let mut s = f2[(i, 0)] * m(0, col);
            for k in 1..2 * N {
                s += f2[(i, k)] * m(k, col);
            }
            if col >= 2 * N {
                s += f2[(i, col)];
            }
            out[(N + i, col)] = s;
        }
    }
    out
}

/// [`congruence_top`] for a diagonal `Q`: `G Q` is `G` scaled by columns and `A` is `Q`
/// below its first `2N` rows, so `A Gᵀ` has one term there. Bit for bit the general one
/// (the terms left out are exact zeros).
fn congruence_top_diagonal<const N: usize, const S: usize>(
    g: &SMatrix<f64, S, S>,
    q: &SMatrix<f64, S, S>,
) -> SMatrix<f64, S, S> {
    let mut a = *q;
    for c in 0..S {
        for r in 0..2 * N {
            a[(r, c)] = q[(r, c)] + g[(r, c)] * q[(c, c)];
        }
    }
    let mut b = a;
    for r in 0..2 * N {
        for i in 0..S {
            let v = if i < 2 * N {
                let mut s = a[(i, 0)] * g[(r, 0)];
                for k in 1..S {
                    s += a[(i, k)] * g[(r, k)];
                }
                s
            } else {
                a[(i, i)] * g[(r, i)]
            };
            b[(i, r)] += v;
        }
    }
    b
}

/// `F M` for an `F` that is zero below its first `2N` rows (the IEAOB's Jacobian and the
/// products of it): the reference that [`stage`] is held to, bit for bit.
#[cfg(test)]
fn mul_top<const N: usize, const S: usize>(
    f: &SMatrix<f64, S, S>,
    m: &SMatrix<f64, S, S>,
) -> SMatrix<f64, S, S> {
    let mut out = SMatrix::<f64, S, S>::zeros();
    out.fixed_rows_mut::<N>(0)
        .copy_from(&(f.fixed_rows::<N>(0) * m));
    out.fixed_rows_mut::<N>(N)
        .copy_from(&(f.fixed_rows::<N>(N) * m));
    out
}

/// `(I + G) P (I + G)ᵀ` for a `G` that is zero below its first `2N` rows:
/// `A = P + G P` changes only those rows of `P`, `A + A Gᵀ` only those columns of `A`.
#[inline(always)]
fn congruence_top<const N: usize, const S: usize>(
    g: &SMatrix<f64, S, S>,
    p: &SMatrix<f64, S, S>,
) -> SMatrix<f64, S, S> {
    let mut a = *p;
    for r in [0, N] {
        let top = g.fixed_rows::<N>(r) * p;
        let mut rows = a.fixed_rows_mut::<N>(r);
        rows += top;
    }
    let mut b = a;
    for r in [0, N] {
        let left = a * g.fixed_rows::<N>(r).transpose();
        let mut cols = b.fixed_columns_mut::<N>(r);
        cols += left;
    }
    b
}

/// What an observer's ticks change: the estimate, its covariance, the jump detector and the
/// counts (`fuse` updates it in place; `step` keeps a copy to put back if it fails).
#[derive(Debug, Clone, Copy)]
struct FilterState<const N: usize, const S: usize> {
    x: SVector<f64, S>,
    p: SMatrix<f64, S, S>,
    g_pos: SVector<f64, N>,
    g_neg: SVector<f64, N>,
    hold: [u32; N],
    detections: u64,
    skipped: u64,
    held: u64,
    holding: bool,
    nis: f64,
}

fn check_u<const N: usize>(u: &SVector<f64, N>) -> Result<()> {
    match u.iter().find(|v| !v.is_finite()) {
        Some(v) => Err(Error::input("u", format!("must be finite, got {v}"))),
        None => Ok(()),
    }
}

fn check_finite<const S: usize>(x: &SVector<f64, S>, p: &SMatrix<f64, S, S>) -> Result<()> {
    if !(crate::linalg::all_finite(x.as_slice()) && crate::linalg::all_finite(p.as_slice())) {
        return Err(Error::numerical("propagation produced a non-finite value"));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::field_of;
    use nalgebra::{Vector1, Vector6};

    fn slave() -> PhantomJoint1Ieaob {
        Ieaob::new(
            PhantomJoint1::default(),
            Side::Slave,
            IeaobSettings::phantom(Side::Slave, 1e-3),
        )
        .unwrap()
    }

    #[test]
    fn structured_products_equal_the_dense_ones() {
        // F zero below its first 2N rows (N = 1): rows 0 and 1 only.
        let mut f = SMatrix::<f64, 6, 6>::zeros();
        for j in 0..6 {
            f[(0, j)] = (j as f64 * 0.7).sin();
            f[(1, j)] = (j as f64 * 1.3 + 0.2).cos() * 3.0;
        }
        let m = SMatrix::<f64, 6, 6>::from_fn(|i, j| ((i * 6 + j) as f64 * 0.37).sin());
        let p = m * m.transpose() + SMatrix::identity();
        let dense = f * m;
        let top = mul_top::<1, 6>(&f, &m);
        assert!((dense - top).abs().max() < 1e-14);
        let phi = SMatrix::<f64, 6, 6>::identity() + f;
        let dense = phi * p * phi.transpose();
        let top = congruence_top::<1, 6>(&f, &p);
        assert!((dense - top).abs().max() < 1e-13 * dense.abs().max());
    }

    #[test]
    fn stage_and_diagonal_congruence_are_the_structured_products_bit_for_bit() {
        let obs = slave();
        let x = SVector::<f64, 6>::from_column_slice(&[0.1, -0.3, 4.5e-3, -1.1e-3, 0.9e-3, 0.02]);
        let u = Vector1::new(0.05);
        let (_, f2) = obs.f_and_rows(&x, &u).unwrap();
        let (_, fj) = obs.f_and_jacobian(&x, &u).unwrap();
        assert_eq!(jacobian_of::<1, 6>(&f2), fj);
        let (_, g2) = obs.f_and_rows(&(x * 0.9), &u).unwrap();
        let eye = SMatrix::<f64, 6, 6>::identity();
        for c in [5e-4, 1e-3] {
            let dense = mul_top::<1, 6>(&jacobian_of::<1, 6>(&g2), &(eye + fj * c));
            assert_eq!(stage::<1, 6>(&g2, &fj, c), dense);
            let d2 = stage::<1, 6>(&g2, &fj, c);
            let dense = mul_top::<1, 6>(&fj, &(eye + d2 * c));
            assert_eq!(stage::<1, 6>(&f2, &d2, c), dense);
        }
        let g = (fj + stage::<1, 6>(&g2, &fj, 1e-3) * 2.0) * 1e-3;
        let q = SMatrix::<f64, 6, 6>::from_diagonal(&SVector::from_column_slice(&[
            1e-11, 1e-7, 1e-17, 0.0, 1e-17, 1e-9,
        ]));
        assert_eq!(
            congruence_top_diagonal::<1, 6>(&g, &q),
            congruence_top::<1, 6>(&g, &q)
        );
        assert!(Noise::new(q).diagonal);
        let mut q2 = q;
        q2[(0, 1)] = 1e-12;
        assert!(!Noise::new(q2).diagonal);
        assert_eq!(
            substeps_of_rows::<1, 6>(&f2, 1e-3).unwrap(),
            substeps_of::<1, 6>(&fj, 1e-3).unwrap()
        );
    }

    /// Whether two observers hold the same estimate and covariance, bit for bit.
    fn same_state(a: &PhantomJoint1Ieaob, b: &PhantomJoint1Ieaob) -> bool {
        let bits = |m: &[f64]| m.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        bits(a.x().as_slice()) == bits(b.x().as_slice())
            && bits(a.p().as_slice()) == bits(b.p().as_slice())
    }

    #[test]
    fn remembered_sign_and_stage_ahead_are_the_computed_ones_bit_for_bit() {
        // A controller's tick: fuse, the acceleration at the posterior, propagate. `a`
        // uses what the observer remembers (the smooth sign, the first stage computed
        // ahead); `b` computes everything afresh (its memory spoilt before each use).
        let mut a = slave();
        let mut b = slave();
        let eps = a.eps();
        let fresh = |o: &mut PhantomJoint1Ieaob| {
            o.sign.qd = [f64::NAN.to_bits() ^ 1];
            o.ahead = None;
        };
        for k in 0..400 {
            let t = k as f64 * 1e-3;
            // Varied readings and torques, exact zeros and a skipped reading among them.
            let y = match k % 97 {
                13 => f64::NAN,
                29 => 0.0,
                _ => 0.2 * (3.0 * t).sin() + 1e-4 * ((k * 7919) % 13) as f64,
            };
            let u = Vector1::new(if k % 31 == 0 {
                0.0
            } else {
                0.05 * (5.0 * t).cos()
            });
            a.update(&Vector1::new(y)).unwrap();
            b.update(&Vector1::new(y)).unwrap();
            fresh(&mut b);
            assert!(same_state(&a, &b), "{k}: update");
            let qd = a.x()[1];
            for v in [qd, -qd, 0.0, -0.0, 1e-3, qd * 0.5] {
                assert_eq!(a.smooth_sign(0, v).to_bits(), (v / eps).tanh().to_bits());
            }
            let (vv, vc) = (a.x()[3], a.x()[4]);
            assert_eq!(
                crate::control::observer_friction(&a, vv, vc, qd).to_bits(),
                crate::control::friction(vv, vc, qd, eps).to_bits()
            );
            let qdd_a = a.acceleration_ahead(&u).unwrap();
            let qdd_b = b.acceleration(&u).unwrap();
            assert_eq!(qdd_a[0].to_bits(), qdd_b[0].to_bits(), "{k}: acceleration");
            // Every few ticks the torque changes after the acceleration: not used ahead.
            let u2 = if k % 5 == 0 {
                Vector1::new(u[0] + 1e-3)
            } else {
                u
            };
            a.propagate(&u2).unwrap();
            fresh(&mut b);
            b.propagate(&u2).unwrap();
            assert!(same_state(&a, &b), "{k}: propagate");
            // The health check that skips the finite check finds what the full one finds.
            let mut c = a.clone();
            c.checked_finite = false;
            let want = c.check_health();
            assert_eq!(a.check_health(), want, "{k}: health");
            assert_eq!(b.check_health(), want, "{k}: health");
            assert!(same_state(&a, &c) && same_state(&b, &c), "{k}: recovery");
        }
        // The stage ahead is not used once the estimate has moved.
        let u = Vector1::new(0.01);
        a.acceleration_ahead(&u).unwrap();
        a.update(&Vector1::new(0.3)).unwrap();
        b.update(&Vector1::new(0.3)).unwrap();
        a.propagate(&u).unwrap();
        fresh(&mut b);
        b.propagate(&u).unwrap();
        assert!(same_state(&a, &b));
    }

    #[test]
    fn contact_process_noise_applies_while_holding() {
        let mut s = IeaobSettings::phantom(Side::Slave, 1e-3);
        s.learn_gate = Some(1e-3);
        s.contact_q_t = Some(1e-6);
        s.x0[5] = 0.01;
        let mut o = Ieaob::new(PhantomJoint1::default(), Side::Slave, s.clone()).unwrap();
        o.update(&Vector1::new(0.0)).unwrap();
        assert!(o.holding());
        let before = o.p()[(5, 5)];
        o.propagate(&Vector1::new(0.0)).unwrap();
        // T_ext is a random walk: its variance grows by exactly its per-tick q.
        assert!((o.p()[(5, 5)] - before - 1e-6).abs() < 1e-12);
        // Below the gate: the ordinary q.
        s.x0[5] = 0.0;
        let mut o = Ieaob::new(PhantomJoint1::default(), Side::Slave, s).unwrap();
        o.update(&Vector1::new(0.0)).unwrap();
        assert!(!o.holding());
        let before = o.p()[(5, 5)];
        o.propagate(&Vector1::new(0.0)).unwrap();
        assert!((o.p()[(5, 5)] - before - PHANTOM_Q_DEFAULT[5]).abs() < 1e-15);
    }

    #[test]
    fn propagating_ticks_at_once_is_propagating_them_one_by_one() {
        let mut a = slave();
        for k in 0..100 {
            let y = Vector1::new(1e-4 * k as f64);
            a.step(&y, &Vector1::new(0.002)).unwrap();
        }
        let mut b = a.clone();
        let u = Vector1::new(0.003);
        for _ in 0..10 {
            a.propagate(&u).unwrap();
        }
        b.propagate_ticks(&u, 10).unwrap();
        // The same ODE in fewer RK4 steps (each with dt·λ ≤ RK4_STEP): they differ by the
        // truncation error only.
        for i in 0..6 {
            let scale = a.x()[i].abs().max(1e-9);
            let d = (a.x()[i] - b.x()[i]).abs();
            assert!(d < 1e-4 * scale, "x[{i}]: {} vs {}", a.x()[i], b.x()[i]);
        }
        assert!((a.p() - b.p()).abs().max() < 1e-4 * a.p().abs().max());
        assert!(b.propagate_ticks(&Vector1::new(0.0), 0).is_err());
    }

    #[test]
    fn update_then_propagate_is_step() {
        let mut a = slave();
        let mut b = slave();
        for k in 0..200 {
            let y = Vector1::new(0.01 * (k as f64 * 0.01).sin());
            let u = Vector1::new(0.002 * (k as f64 * 0.03).cos());
            a.step(&y, &u).unwrap();
            b.update(&y).unwrap();
            b.propagate(&u).unwrap();
        }
        assert_eq!(a.x(), b.x());
        assert_eq!(a.p(), b.p());
    }

    #[test]
    fn learning_gate_holds_the_parameters_under_an_external_torque() {
        let mut s = IeaobSettings::phantom(Side::Slave, 1e-3);
        s.learn_gate = Some(1e-3);
        s.x0[5] = 0.01;
        let mut o = Ieaob::new(PhantomJoint1::default(), Side::Slave, s).unwrap();
        let th = o.x().fixed_rows::<3>(2).into_owned();
        let p = o.p().fixed_view::<3, 3>(2, 2).into_owned();
        o.update(&Vector1::new(1e-3)).unwrap();
        assert_eq!(o.x().fixed_rows::<3>(2).into_owned(), th);
        assert_eq!(o.p().fixed_view::<3, 3>(2, 2).into_owned(), p);
        assert_eq!(o.held(), 1);
        // Without an estimated torque the parameters move again.
        let mut o = slave();
        o.update(&Vector1::new(1e-3)).unwrap();
        assert_eq!(o.held(), 0);
    }

    #[test]
    fn side_parses_and_signs() {
        assert_eq!("master".parse::<Side>().unwrap().sign(), 1.0);
        assert_eq!("slave".parse::<Side>().unwrap().sign(), -1.0);
        assert_eq!(field_of("left".parse::<Side>()), "side");
        assert_eq!(Side::Slave.to_string(), "slave");
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        for side in [Side::Master, Side::Slave] {
            let obs = Ieaob::new(
                PhantomJoint1::default(),
                side,
                IeaobSettings::phantom(side, 1e-3),
            )
            .unwrap();
            for &qd in &[0.3, -2e-4, 1.7e-3, 0.0] {
                let x = Vector6::new(0.1, qd, 4.5e-3, -1.3e-3, 0.9e-3, 0.015);
                let u = Vector1::new(0.07);
                let (_, fj) = obs.f_and_jacobian(&x, &u).unwrap();
                for k in 0..6 {
                    let hk = 1e-6 * x[k].abs().max(1e-4);
                    let mut xp = x;
                    let mut xm = x;
                    xp[k] += hk;
                    xm[k] -= hk;
                    let fp = obs.f_and_jacobian(&xp, &u).unwrap().0;
                    let fm = obs.f_and_jacobian(&xm, &u).unwrap().0;
                    for i in 0..6 {
                        let fd = (fp[i] - fm[i]) / (2.0 * hk);
                        let scale = fj.row(i).abs().max().max(1.0);
                        assert!(
                            (fd - fj[(i, k)]).abs() < 1e-6 * scale,
                            "F[{i},{k}] = {} vs finite difference {fd} (qd {qd}, {side})",
                            fj[(i, k)]
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn health_faults_are_found_and_recovered_from() {
        let mut obs = slave();
        assert_eq!(obs.check_health(), None);
        let p0 = obs.p0;
        type Spoil = fn(&mut SMatrix<f64, 6, 6>);
        let cases: [(Spoil, HealthFault); 4] = [
            (|p| p[(5, 0)] += 1e-3, HealthFault::Asymmetric),
            (
                |p| {
                    p[(1, 1)] = -1.0;
                },
                HealthFault::Indefinite,
            ),
            (|p| p[(5, 5)] = 1e6, HealthFault::Unbounded),
            (|p| p[(2, 3)] = f64::NAN, HealthFault::NonFinite),
        ];
        for (i, (spoil, fault)) in cases.into_iter().enumerate() {
            obs.st.x[4] = 2.0e-3;
            obs.st.x[2] = -1.0; // an inertia below the floor, projected back
            spoil(&mut obs.st.p);
            assert_eq!(obs.check_health(), Some(fault));
            assert_eq!(obs.st.p, p0);
            assert_eq!(obs.st.x[4], 2.0e-3, "the estimate is kept");
            assert!(obs.st.x[2] >= obs.model().m_min());
            assert_eq!(obs.recoveries(), i as u64 + 1);
            assert_eq!(obs.check_health(), None);
        }
    }

    #[test]
    fn reacquiring_believes_the_next_reading() {
        let mut obs = slave();
        let y = Vector1::new(0.1);
        obs.reacquire(&y);
        assert_eq!(obs.st.p[(0, 1)], 0.0);
        obs.update(&y).unwrap();
        assert!((obs.x()[0] - 0.1).abs() < 1e-3, "{}", obs.x()[0]);
        assert!(obs.p().cholesky().is_some());
        // The re-opened covariance is no health fault, then or after a propagation.
        assert_eq!(obs.check_health(), None);
        obs.propagate(&Vector1::new(0.0)).unwrap();
        assert_eq!(obs.check_health(), None);
        assert_eq!(obs.recoveries(), 1);
    }

    #[test]
    fn covariance_stays_symmetric_positive_definite() {
        let mut obs = slave();
        let mut q = 0.0_f64;
        for k in 0..3000 {
            let t = k as f64 * 1e-3;
            let u = Vector1::new(0.05 * (7.0 * t).sin());
            let y = Vector1::new(q + 1e-4 * ((k * 7919 % 101) as f64 / 50.0 - 1.0));
            obs.step(&y, &u).unwrap();
            q = 0.2 * (3.0 * t).sin();
            let p = obs.p();
            assert_eq!(p, &p.transpose());
            assert!(p.cholesky().is_some(), "P not PD at tick {k}");
        }
        assert!(obs.x().iter().all(|v| v.is_finite()));
    }

    #[test]
    fn inertia_floor_holds_after_a_wild_update() {
        let mut s = IeaobSettings::phantom(Side::Slave, 1e-3);
        // A huge prior variance on M and a strong correlation with q: one update sends M̂
        // far below zero without the projection.
        s.p0[(2, 2)] = 1.0;
        s.p0[(0, 0)] = 1.0;
        s.p0[(0, 2)] = 0.99;
        s.p0[(2, 0)] = 0.99;
        let m = PhantomJoint1::new(2e-4).unwrap();
        let mut obs = Ieaob::new(m, Side::Slave, s).unwrap();
        obs.step(&Vector1::new(-1.0), &Vector1::new(0.0)).unwrap();
        assert_eq!(obs.x()[2], 2e-4);
    }

    #[test]
    fn nan_measurement_is_skipped_and_nan_torque_refused() {
        let mut obs = slave();
        let x0 = *obs.x();
        obs.step(&Vector1::new(f64::NAN), &Vector1::new(0.01))
            .unwrap();
        assert_eq!(obs.skipped(), 1);
        assert!(obs.x().iter().all(|v| v.is_finite()));
        // Pure propagation: the position follows the torque, nothing was fused.
        assert!(obs.x()[1] != x0[1]);
        let before = obs.clone();
        let e = obs.step(&Vector1::new(0.0), &Vector1::new(f64::INFINITY));
        assert!(matches!(e, Err(Error::Input { ref field, .. }) if field == "u"));
        assert_eq!(obs.x(), before.x());
        assert_eq!(obs.p(), before.p());
        assert_eq!(obs.skipped(), 1);
    }

    #[test]
    fn a_standalone_step_screens_its_inputs_and_checks_its_health() {
        let mut obs = slave();
        for k in 0..200 {
            let t = k as f64 * 1e-3;
            obs.step(&Vector1::new(0.1 * t.sin()), &Vector1::new(0.0))
                .unwrap();
        }
        let before = obs.clone();
        for u in [1e300, -1e7, SIGNAL_MAX * 1.000_001] {
            let e = obs.step(&Vector1::new(0.0), &Vector1::new(u));
            assert!(
                matches!(e, Err(Error::Input { ref field, .. }) if field == "u"),
                "{u}"
            );
        }
        assert_eq!((obs.x(), obs.p()), (before.x(), before.p()));
        // A reading beyond the bound is skipped as a NaN one.
        for y in [1e300, -1e200, SIGNAL_MAX * 1.000_001] {
            obs.step(&Vector1::new(y), &Vector1::new(0.0)).unwrap();
        }
        assert_eq!(obs.skipped(), before.skipped() + 3);
        assert!(obs.x().iter().all(|v| v.abs() < 1.0), "{:?}", obs.x());
        // A covariance spoilt behind its back is recovered from by the next step.
        assert_eq!(obs.recoveries(), 0);
        obs.st.p[(5, 5)] = 1e150;
        obs.step(&Vector1::new(0.0), &Vector1::new(0.0)).unwrap();
        assert_eq!(obs.recoveries(), 1);
        assert!(obs.p().iter().all(|v| v.is_finite()) && obs.p()[(5, 5)] < 1.0);
    }

    #[test]
    fn settings_are_validated_with_field_names() {
        let mk = |f: &dyn Fn(&mut IeaobSettings<1, 6>)| {
            let mut s = IeaobSettings::phantom(Side::Slave, 1e-3);
            f(&mut s);
            Ieaob::new(PhantomJoint1::default(), Side::Slave, s).map(|_| ())
        };
        assert!(mk(&|_| {}).is_ok());
        assert_eq!(field_of(mk(&|s| s.dt = 0.0)), "dt");
        assert_eq!(field_of(mk(&|s| s.x0[4] = f64::NAN)), "x0[4]");
        assert_eq!(field_of(mk(&|s| s.x0[2] = -1e-3)), "x0[2]");
        assert_eq!(field_of(mk(&|s| s.q[(5, 5)] = -1e-9)), "q[5]");
        assert_eq!(
            field_of(mk(&|s| {
                s.q[(0, 1)] = 1.0;
                s.q[(1, 0)] = 1.0;
            })),
            "q"
        );
        assert_eq!(field_of(mk(&|s| s.q[(0, 1)] = 1.0)), "q[0,1]");
        assert_eq!(field_of(mk(&|s| s.r[(0, 0)] = 0.0)), "r");
        assert_eq!(field_of(mk(&|s| s.p0[(1, 1)] = 0.0)), "p0[1]");
        assert_eq!(
            field_of(mk(&|s| {
                s.p0[(0, 1)] = 1.0;
                s.p0[(1, 0)] = 1.0;
            })),
            "p0"
        );
        assert_eq!(field_of(mk(&|s| s.eps = -1.0)), "eps");
        assert_eq!(
            field_of(mk(&|s| s.jump = Some(JumpSettings {
                threshold: 0.0,
                ..JumpSettings::default()
            }))),
            "cusum_threshold"
        );
        assert_eq!(
            field_of(mk(&|s| s.jump = Some(JumpSettings {
                var_t: -1.0,
                ..JumpSettings::default()
            }))),
            "jump_var_t"
        );
    }

    #[test]
    fn detector_fires_on_a_force_step_and_not_before() {
        // A joint at rest, then a constant external torque of 0.02 N·m from tick 500 on:
        // an exact simulation of the observer's own model (M = 4e-3 as the slave's x0).
        let mut obs = slave();
        let (m, vv) = (4.0e-3, -1.2e-3);
        let (mut q, mut qd) = (0.0_f64, 0.0_f64);
        for k in 0..1500 {
            let te = if k >= 500 { 0.02 } else { 0.0 };
            // Hold the joint near the origin with a PD; the slave sign: −T_e.
            let u = -2.0 * q - 0.1 * qd;
            obs.step(&Vector1::new(q), &Vector1::new(u)).unwrap();
            for _ in 0..10 {
                let a = (u - te - 0.8e-3 * (qd / 1e-3).tanh() - vv * qd) / m;
                q += 1e-4 * qd;
                qd += 1e-4 * a;
            }
            if k == 499 {
                assert_eq!(obs.detections(), 0);
            }
        }
        assert!(obs.detections() >= 1);
        assert!((obs.x()[5] - 0.02).abs() < 2e-3, "T̂_e = {}", obs.x()[5]);
    }

    #[test]
    fn paper_settings_are_the_printed_ones() {
        let s = IeaobSettings::phantom_paper(Side::Master, 1e-3);
        assert_eq!(s.q[(5, 5)], 1e-6);
        assert_eq!(s.r[(0, 0)], 1e-4);
        assert_eq!(s.p0[(5, 5)], 1e-4);
        assert_eq!(s.x0[2], 5e-3);
        assert!(s.jump.is_none());
        let s = IeaobSettings::phantom_paper(Side::Slave, 1e-3);
        assert_eq!(s.x0[2], 4e-3);
        assert!(Ieaob::new(PhantomJoint1::default(), Side::Slave, s).is_ok());
    }
}
