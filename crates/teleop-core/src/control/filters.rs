//! The filters and observers the comparison controllers share: the fixed-gain joint
//! observer of `[q, q̇, d]` of the wave and TDPA baselines ([`JointObserver`]) and the
//! joint it watches under the side's torque limit ([`ObservedJoint`]), the test of a
//! usable reading ([`plausible_reading`]), and the bound on a drift correction's gain
//! ([`drift_gain_for_tick`]).

use crate::control::baselines::SideModel;
use crate::control::packet::PACKET_MAX;
use crate::control::{clamp_torque, friction};
use crate::{validate, Error, Result};

/// Settings of a [`JointObserver`].
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields)
)]
pub struct ObserverSettings {
    /// `ω_o`, rad/s (`> 0`): the three poles of the estimation error sit at
    /// `exp(−ω_o dt)`. *\[inferred\]* 80 rad/s: with the 4.2·10⁻⁴ rad encoder and the PD's
    /// `K_v = 5`, 150 rad/s made the TDPA slave's torque vary by 44 N·m/s, 80 rad/s by
    /// 14 N·m/s (A1's is 17), while 20–40 rad/s let the slave sink 0.17 rad into the wall
    /// before its `T̂_e` caught up (`docs/baselines/tdpa.md`).
    pub bandwidth: f64,
    /// Smoothing velocity of the modelled Coulomb friction's sign, rad/s (`> 0`; A1's
    /// observer uses `10⁻³`).
    pub eps: f64,
}

impl ObserverSettings {
    /// 80 rad/s, `ε = 10⁻³` rad/s.
    pub fn paper() -> Self {
        Self {
            bandwidth: 80.0,
            eps: 1e-3,
        }
    }

    /// Check the values; errors name `"{prefix}.bandwidth"`, `"{prefix}.eps"`.
    pub fn validate(&self, prefix: &str) -> Result<()> {
        validate::positive(&format!("{prefix}.bandwidth"), self.bandwidth)?;
        validate::positive(&format!("{prefix}.eps"), self.eps)
    }
}

/// The gains `[l₁, l₂, l₃]` that put the three error poles of a [`JointObserver`] at
/// `p = exp(−ω_o dt)`.
///
/// The error of the current-estimate observer evolves as `(I − L C) A`, `A` one tick of
/// the model `[q, q̇, d]` (`d` entering as `d/M`), `C = [1, 0, 0]`. Matching its
/// characteristic polynomial with `(z − p)³` gives `l₁ = 1 − p³`,
/// `l₂ = 3(1 − p)²(1 + p)/(2 dt)`, `l₃ = M (1 − p)³/dt²`.
pub fn observer_gains(bandwidth: f64, inertia: f64, dt: f64) -> [f64; 3] {
    let p = (-bandwidth * dt).exp();
    let c = 1.0 - p;
    [
        1.0 - p * p * p,
        3.0 * c * c * (1.0 + p) / (2.0 * dt),
        inertia * c * c * c / (dt * dt),
    ]
}

/// Whether an encoder reading is used: finite and within [`PACKET_MAX`] in magnitude.
/// Every baseline treats any other reading as missing, exactly like a NaN one (the
/// NumPy twins in `teleop_asp.reference.baselines` do the same).
pub fn plausible_reading(y: f64) -> bool {
    y.abs() <= PACKET_MAX
}

/// A fixed-gain observer of `[q, q̇, d]` on the model joint *\[inferred\]*: the baselines
/// have no IEAOB (A1's contribution), so they get the textbook estimator of position,
/// velocity and external torque (a disturbance observer) on the model that
/// [`Common`](crate::control::baselines::Common) gives them.
///
/// The model is `M q̈ + T_f(q̇) = u + d`: `d` is the external torque as it enters (37),
/// `+T_h` at the master and `−T_e` at the slave, constant over a tick; `T_f` is (23) with
/// the model's coefficients and the smooth sign `tanh(q̇/ε)`. The model inertia is the
/// side's model (the slave's 20 % low), so `d̂` also holds `−ΔM q̈`. The first plausible
/// reading sets `q̂`; a non-finite one, or one beyond [`PACKET_MAX`], skips the update,
/// leaving the prediction.
#[derive(Debug, Clone)]
pub struct JointObserver {
    m: f64,
    vv: f64,
    vc: f64,
    eps: f64,
    dt: f64,
    l: [f64; 3],
    x: [f64; 3],
    started: bool,
}

impl JointObserver {
    /// An observer of the joint `(inertia, vv, vc)` at the tick `dt`, at rest at 0 until
    /// its first reading. Errors name `"{prefix}.bandwidth"`, `"{prefix}.eps"`,
    /// `"{prefix}.inertia"`.
    pub fn new(
        settings: &ObserverSettings,
        inertia: f64,
        vv: f64,
        vc: f64,
        dt: f64,
        prefix: &str,
    ) -> Result<Self> {
        settings.validate(prefix)?;
        validate::positive(&format!("{prefix}.inertia"), inertia)?;
        validate::positive(&format!("{prefix}.dt"), dt)?;
        Ok(Self {
            m: inertia,
            vv,
            vc,
            eps: settings.eps,
            dt,
            l: observer_gains(settings.bandwidth, inertia, dt),
            x: [0.0; 3],
            started: false,
        })
    }

    /// Fuse the encoder reading `y` (skipped if not finite, or beyond [`PACKET_MAX`] in
    /// magnitude: no joint reads that, and such a reading would overflow what is sent).
    pub fn update(&mut self, y: f64) {
        if !plausible_reading(y) {
            return;
        }
        if !self.started {
            self.x[0] = y;
            self.started = true;
            return;
        }
        let e = y - self.x[0];
        self.x[0] += self.l[0] * e;
        self.x[1] += self.l[1] * e;
        self.x[2] += self.l[2] * e;
    }

    /// Predict over one tick with the torque `u` applied (exact for a constant
    /// acceleration).
    pub fn propagate(&mut self, u: f64) {
        let [q, qd, d] = self.x;
        let a = (u + d - friction(self.vv, self.vc, qd, self.eps)) / self.m;
        self.x[0] = q + self.dt * qd + 0.5 * self.dt * self.dt * a;
        self.x[1] = qd + self.dt * a;
    }

    /// `q̂`, rad.
    pub fn q(&self) -> f64 {
        self.x[0]
    }

    /// `q̂̇`, rad/s.
    pub fn qd(&self) -> f64 {
        self.x[1]
    }

    /// `d̂`, N·m: the external torque as it enters the model (`T̂_h`, or `−T̂_e`).
    pub fn d(&self) -> f64 {
        self.x[2]
    }

    /// The gains `[l₁, l₂, l₃]` ([`observer_gains`]).
    pub fn gains(&self) -> [f64; 3] {
        self.l
    }
}

/// One side's joint as the wave and TDPA baselines drive it: a [`JointObserver`] on the
/// side's model, and the torque limit every torque is clamped to before the observer is
/// propagated with it.
#[derive(Debug, Clone)]
pub struct ObservedJoint {
    observer: JointObserver,
    torque_limit: f64,
}

impl ObservedJoint {
    /// The observer of `side`'s model joint at the tick `dt`; errors as
    /// [`JointObserver::new`].
    pub fn new(
        settings: &ObserverSettings,
        side: &SideModel,
        dt: f64,
        prefix: &str,
    ) -> Result<Self> {
        Ok(Self {
            observer: JointObserver::new(settings, side.inertia, side.vv, side.vc, dt, prefix)?,
            torque_limit: side.torque_limit,
        })
    }

    /// Fuse the encoder reading `y` ([`JointObserver::update`]): `(q̂, q̂̇, d̂)`.
    pub fn read(&mut self, y: f64) -> (f64, f64, f64) {
        self.observer.update(y);
        (self.observer.q(), self.observer.qd(), self.observer.d())
    }

    /// The law's torque `raw` clamped to the limit, and the observer propagated with it;
    /// an error naming `what` if `raw` is not finite.
    pub fn apply(&mut self, raw: f64, what: &str) -> Result<f64> {
        if !raw.is_finite() {
            return Err(Error::numerical(format!("{what} torque is not finite")));
        }
        let torque = clamp_torque(raw, self.torque_limit);
        self.observer.propagate(torque);
        Ok(torque)
    }

    /// The observer.
    pub fn observer(&self) -> &JointObserver {
        &self.observer
    }
}

/// `gain·dt ≤ 1`: a correction that closes at most the whole gap in one tick.
pub fn drift_gain_for_tick(field: &str, gain: f64, dt: f64) -> Result<()> {
    if gain * dt > 1.0 {
        return Err(Error::config(
            field,
            gain,
            format!("must be <= 1/dt = {}", 1.0 / dt),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix3;

    const DT: f64 = 1e-3;

    #[test]
    fn observer_gains_put_a_triple_pole_at_exp_minus_bandwidth_dt() {
        let (m, w) = (4e-3, 80.0);
        let l = observer_gains(w, m, DT);
        let a = Matrix3::new(
            1.0,
            DT,
            DT * DT / (2.0 * m),
            0.0,
            1.0,
            DT / m,
            0.0,
            0.0,
            1.0,
        );
        let lc = Matrix3::new(l[0], 0.0, 0.0, l[1], 0.0, 0.0, l[2], 0.0, 0.0);
        let f = (Matrix3::identity() - lc) * a;
        let p = (-w * DT).exp();
        // det(zI − F) = z³ − tr z² + (Σ principal 2×2 minors) z − det = (z − p)³.
        let minors = f[(0, 0)] * f[(1, 1)] - f[(0, 1)] * f[(1, 0)] + f[(0, 0)] * f[(2, 2)]
            - f[(0, 2)] * f[(2, 0)]
            + f[(1, 1)] * f[(2, 2)]
            - f[(1, 2)] * f[(2, 1)];
        assert!((f.trace() - 3.0 * p).abs() < 1e-12, "{}", f.trace());
        assert!((minors - 3.0 * p * p).abs() < 1e-12, "{minors}");
        assert!((f.determinant() - p * p * p).abs() < 1e-12);
    }

    #[test]
    fn observer_recovers_a_constant_disturbance_exactly_in_steady_state() {
        // An exact model (no friction, no quantisation), a constant push d and a
        // constant motor torque: the plant's tick is the observer's own prediction, so
        // the error decays as p^k and the estimates become exact.
        let s = ObserverSettings::paper();
        let (m, d, u) = (5e-3, 0.03, -0.01);
        let mut o = JointObserver::new(&s, m, 0.0, 0.0, DT, "obs").unwrap();
        let (mut q, mut qd) = (0.1, 0.0);
        for _ in 0..2000 {
            o.update(q);
            o.propagate(u);
            let a = (u + d) / m;
            q += DT * qd + 0.5 * DT * DT * a;
            qd += DT * a;
        }
        o.update(q);
        assert!((o.d() - d).abs() < 1e-9, "{}", o.d());
        assert!((o.qd() - qd).abs() < 1e-9 * qd.abs(), "{} {qd}", o.qd());
        assert!((o.q() - q).abs() < 1e-12 * q.abs());
    }

    #[test]
    fn observer_error_decays_as_its_pole() {
        // From a known initial error, after k ticks the error is a polynomial in k times
        // p^k: at 80 rad/s, 100 ticks leave less than 1e-2 of it.
        let s = ObserverSettings::paper();
        let mut o = JointObserver::new(&s, 5e-3, 0.0, 0.0, DT, "obs").unwrap();
        o.update(0.0);
        for _ in 0..100 {
            o.propagate(0.0);
            o.update(0.01); // the joint sits at 0.01 rad
        }
        assert!((o.q() - 0.01).abs() < 1e-4, "{}", o.q());
        // A missing reading leaves the prediction.
        let x = o.x;
        o.update(f64::NAN);
        assert_eq!(o.x, x);
        // So does one beyond PACKET_MAX (as a NaN one); PACKET_MAX itself is used.
        for y in [
            1e200,
            -1.0542672475490862e307,
            f64::INFINITY,
            PACKET_MAX * 1.01,
        ] {
            o.update(y);
            assert_eq!(o.x, x, "{y}");
        }
        o.update(PACKET_MAX);
        assert_ne!(o.x, x);
    }
}
