//! A simulated 1-DOF haptic joint (a Phantom axis), eq. (37) of the paper:
//! `m q̈ + T_f = T + T_ext`, `T_f = v_c sgn(q̇) + v_v q̇`.
//!
//! The Coulomb part sticks (Karnopp's model): inside the velocity band
//! `|q̇| ≤ stiction_velocity` the joint stays at rest while the other forces stay within
//! `v_c`, and breaks away otherwise. Outside the band Coulomb friction opposes the motion
//! and may stop it but never reverse it within a substep.
//!
//! Each tick holds the saturated motor torque (zero-order hold) over `substeps` equal
//! substeps of semi-implicit Euler (`q̇ += h·q̈`, then `q += h·q̇`); the external torque is
//! re-evaluated at the start of every substep, so a stiff wall or an operator impedance
//! is integrated at the fine step. Nothing allocates.

use crate::sim::rng::Rng;
use crate::validate::{self, join};
use crate::{Error, Result};

/// Physical and sensing settings of one simulated joint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DeviceSettings {
    /// Inertia `m`, kg·m² (finite, `> 0`).
    pub m: f64,
    /// Viscous coefficient `v_v`, N·m·s/rad (finite, any sign: the paper's true value is
    /// negative).
    pub v_v: f64,
    /// Coulomb level `v_c`, N·m (finite, `≥ 0`).
    pub v_c: f64,
    /// Integration substeps per tick (`1..=1000`).
    pub substeps: u32,
    /// Half-width of Karnopp's stick band, rad/s (finite, `> 0`).
    pub stiction_velocity: f64,
    /// Encoder quantum, rad (finite, `≥ 0`; `0` is an exact encoder).
    pub encoder_resolution: f64,
    /// Standard deviation of additive encoder noise, rad (finite, `≥ 0`).
    pub noise_sigma: f64,
    /// Motor torque limit, N·m (`> 0`, `+∞` allowed).
    pub torque_limit: f64,
    /// Initial position, rad (finite).
    pub q0: f64,
    /// Initial velocity, rad/s (finite).
    pub qd0: f64,
}

impl DeviceSettings {
    /// The paper's Phantom joint (section IV.A): `m = 5·10⁻³`, `v_v = −1.5·10⁻³`,
    /// `v_c = 10⁻³`; 10 substeps; a stick band of `10⁻³ rad/s`; an encoder quantum of
    /// `4.2·10⁻⁴ rad` (the paper's 0.055 mm at a ~0.13 m lever); no noise; a 0.5 N·m
    /// torque limit; at rest at 0.
    pub fn phantom() -> Self {
        Self {
            m: 5e-3,
            v_v: -1.5e-3,
            v_c: 1e-3,
            substeps: 10,
            stiction_velocity: 1e-3,
            encoder_resolution: 4.2e-4,
            noise_sigma: 0.0,
            torque_limit: 0.5,
            q0: 0.0,
            qd0: 0.0,
        }
    }

    /// Checks every setting; errors name the field under `prefix` (e.g. `"{prefix}.m"`).
    pub fn validate(&self, prefix: &str) -> Result<()> {
        validate::positive(&join(prefix, "m"), self.m)?;
        validate::finite(&join(prefix, "v_v"), self.v_v)?;
        validate::nonnegative(&join(prefix, "v_c"), self.v_c)?;
        validate::order_in(&join(prefix, "substeps"), self.substeps as usize, 1, 1000)?;
        validate::positive(&join(prefix, "stiction_velocity"), self.stiction_velocity)?;
        validate::nonnegative(&join(prefix, "encoder_resolution"), self.encoder_resolution)?;
        validate::nonnegative(&join(prefix, "noise_sigma"), self.noise_sigma)?;
        if self.torque_limit.is_nan() || self.torque_limit <= 0.0 {
            return Err(Error::config(
                join(prefix, "torque_limit"),
                self.torque_limit,
                "must be > 0 (+inf allowed)",
            ));
        }
        validate::finite(&join(prefix, "q0"), self.q0)?;
        validate::finite(&join(prefix, "qd0"), self.qd0)
    }
}

/// A simulated joint: state, encoder and motor (see the [module documentation](self)).
#[derive(Debug, Clone)]
pub struct Device {
    settings: DeviceSettings,
    rng: Rng,
    q: f64,
    qd: f64,
    stuck: bool,
}

impl Device {
    /// A joint at `(q0, qd0)` whose encoder noise draws from `rng`. Validates `settings`.
    pub fn new(settings: DeviceSettings, rng: Rng, prefix: &str) -> Result<Self> {
        settings.validate(prefix)?;
        Ok(Self {
            settings,
            rng,
            q: settings.q0,
            qd: settings.qd0,
            stuck: false,
        })
    }

    /// The encoder reading: `q` rounded to the nearest multiple of `encoder_resolution`
    /// (exact when it is 0), plus `N(0, noise_sigma²)` when `noise_sigma > 0` (one normal
    /// draw per call then, none otherwise).
    pub fn measure(&mut self) -> f64 {
        let res = self.settings.encoder_resolution;
        let mut y = if res > 0.0 {
            (self.q / res).round() * res
        } else {
            self.q
        };
        if self.settings.noise_sigma > 0.0 {
            y += self.settings.noise_sigma * self.rng.normal();
        }
        y
    }

    /// `torque` clamped to `±torque_limit`; a NaN torque becomes `0.0` (the safe value).
    pub fn saturate(&self, torque: f64) -> f64 {
        if torque.is_nan() {
            0.0
        } else {
            let lim = self.settings.torque_limit;
            torque.clamp(-lim, lim)
        }
    }

    /// Advances one tick `[t, t + dt]` with the saturated motor `torque` held, in
    /// `substeps` equal substeps `h`. `external(t_sub, q, q̇)` is the external torque as it
    /// enters (37) (master: `+T_h`, slave: `−T_e`), evaluated at the start of each
    /// substep. Returns the applied (saturated) torque. A non-finite or non-positive `dt`
    /// leaves the state unchanged. Does not allocate.
    pub fn step<F: FnMut(f64, f64, f64) -> f64>(
        &mut self,
        t: f64,
        dt: f64,
        torque: f64,
        external: F,
    ) -> f64 {
        self.step_from(t, dt, torque, None, external)
    }

    /// [`Device::step`], the external torque of the first substep `first` when given: it
    /// must be what `external(t, q, q̇)` returns at the state the tick starts from (a
    /// caller that has just evaluated it there), and is then not evaluated again; the
    /// other substeps evaluate `external`.
    pub fn step_from<F: FnMut(f64, f64, f64) -> f64>(
        &mut self,
        t: f64,
        dt: f64,
        torque: f64,
        first: Option<f64>,
        mut external: F,
    ) -> f64 {
        let u = self.saturate(torque);
        if !(dt.is_finite() && dt > 0.0) {
            return u;
        }
        let s = self.settings;
        let n = s.substeps.max(1);
        let h = dt / f64::from(n);
        let mut first = first;
        for i in 0..n {
            let ext = match first.take() {
                Some(v) => v,
                None => external(t + f64::from(i) * h, self.q, self.qd),
            };
            self.substep(&s, h, u, ext);
        }
        u
    }

    /// One substep of length `h` with the motor torque `u` and the external torque `ext`.
    #[inline(always)]
    fn substep(&mut self, s: &DeviceSettings, h: f64, u: f64, ext: f64) {
        // Every force but Coulomb's.
        let f = u + ext - s.v_v * self.qd;
        if self.qd.abs() <= s.stiction_velocity {
            if f.abs() <= s.v_c {
                self.qd = 0.0;
                self.stuck = true;
                return;
            }
            let a = (f - s.v_c * f.signum()) / s.m;
            self.qd += h * a;
        } else {
            let a = (f - s.v_c * self.qd.signum()) / s.m;
            let next = self.qd + h * a;
            // Coulomb friction may stop the joint, never reverse it.
            self.qd = if next * self.qd < 0.0 { 0.0 } else { next };
        }
        self.stuck = false;
        self.q += h * self.qd;
    }

    /// Position, rad.
    pub fn q(&self) -> f64 {
        self.q
    }

    /// Velocity, rad/s.
    pub fn qd(&self) -> f64 {
        self.qd
    }

    /// Whether the last substep stuck (Karnopp); `false` before the first step.
    pub fn stuck(&self) -> bool {
        self.stuck
    }

    /// The settings the joint was built with.
    pub fn settings(&self) -> &DeviceSettings {
        &self.settings
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::field_of;
    use crate::sim::rng::STREAM_SLAVE_ENCODER;

    const DT: f64 = 1e-3;

    fn device(s: DeviceSettings) -> Device {
        Device::new(s, Rng::new(1, STREAM_SLAVE_ENCODER), "slave").unwrap()
    }

    fn no_ext(_: f64, _: f64, _: f64) -> f64 {
        0.0
    }

    #[test]
    fn a_given_first_external_torque_is_the_evaluated_one_bit_for_bit() {
        // A wall-like spring and an operator-like impedance, torques that stick, break
        // away and saturate: stepping with the first substep's torque given is stepping
        // with it evaluated.
        let s = DeviceSettings::phantom();
        let ext = |t: f64, q: f64, qd: f64| {
            if q > 0.01 {
                -(2.0 * (q - 0.01) + 0.005 * qd)
            } else {
                0.3 * ((1.7 * t).sin() * 0.05 - q) - 0.002 * qd
            }
        };
        let (mut a, mut b) = (device(s), device(s));
        for k in 0..3000 {
            let t = k as f64 * DT;
            let torque = match k % 11 {
                0 => 0.0,
                1 => 0.5 * s.v_c,
                2 => 2.0,
                _ => 0.004 * (3.1 * t).cos(),
            };
            let ta = a.step(t, DT, torque, ext);
            let first = ext(t, b.q(), b.qd());
            let tb = b.step_from(t, DT, torque, Some(first), ext);
            assert_eq!(ta.to_bits(), tb.to_bits(), "{k}");
            assert_eq!(a.q().to_bits(), b.q().to_bits(), "{k}");
            assert_eq!(a.qd().to_bits(), b.qd().to_bits(), "{k}");
            assert_eq!(a.stuck(), b.stuck(), "{k}");
        }
    }

    #[test]
    fn free_motion_under_constant_torque_matches_the_analytic_solution() {
        let s = DeviceSettings {
            v_v: 0.0,
            ..DeviceSettings::phantom()
        };
        let mut d = device(s);
        let torque = 0.01;
        let a = (torque - s.v_c) / s.m;
        let ticks = 1000;
        for k in 0..ticks {
            assert_eq!(d.step(k as f64 * DT, DT, torque, no_ext), torque);
        }
        let t = ticks as f64 * DT;
        let h = DT / f64::from(s.substeps);
        let n = f64::from(s.substeps) * ticks as f64;
        assert!((d.qd() - a * t).abs() < 1e-9 * a * t);
        // Semi-implicit Euler: q_n = a h² n(n+1)/2, i.e. ½at² + ½ a h t.
        assert!((d.q() - a * h * h * n * (n + 1.0) / 2.0).abs() < 1e-9);
        let err = (d.q() - 0.5 * a * t * t).abs();
        println!(
            "free motion: q {:.6} rad, analytic {:.6}, error {err:.2e}",
            d.q(),
            0.5 * a * t * t
        );
        assert!(err <= 0.5 * a * h * t * (1.0 + 1e-9));
        assert!(!d.stuck());
    }

    #[test]
    fn torque_below_coulomb_sticks_and_just_above_breaks_away() {
        let s = DeviceSettings::phantom();
        let mut d = device(s);
        for k in 0..2000 {
            d.step(k as f64 * DT, DT, 0.9 * s.v_c, no_ext);
            assert!(d.stuck());
            assert_eq!(d.q(), 0.0);
            assert_eq!(d.qd(), 0.0);
        }
        // The external torque counts too: together above v_c, the joint moves.
        let mut d = device(s);
        d.step(0.0, DT, 0.6 * s.v_c, |_, _, _| 0.6 * s.v_c);
        assert!(!d.stuck());
        assert!(d.qd() > 0.0);

        let mut d = device(s);
        for k in 0..1000 {
            d.step(k as f64 * DT, DT, -1.1 * s.v_c, no_ext);
        }
        assert!(!d.stuck());
        // a = −0.1 v_c / m = −0.02 rad/s², helped a little by the negative damping.
        assert!(d.qd() < -0.02 && d.qd() > -0.03, "{}", d.qd());
        assert!(d.q() < 0.0);
    }

    #[test]
    fn pd_control_settles_with_the_true_phantom_values() {
        let s = DeviceSettings::phantom();
        let mut d = device(s);
        let (kp, kd, target) = (0.5, 0.02, 0.3);
        let mut settled_at = None;
        for k in 0..5000 {
            let u = kp * (target - d.q()) - kd * d.qd();
            d.step(k as f64 * DT, DT, u, no_ext);
            if d.stuck() && settled_at.is_none() {
                settled_at = Some(k);
            }
            if !d.stuck() {
                settled_at = None;
            }
        }
        println!(
            "pd: final error {:.2e} rad, at rest since tick {settled_at:?}",
            d.q() - target
        );
        assert!(d.stuck());
        assert_eq!(d.qd(), 0.0);
        // Static error of at most v_c / kp.
        assert!((d.q() - target).abs() <= s.v_c / kp + 1e-9);
        assert!(settled_at.is_some_and(|k| k < 4000));
    }

    #[test]
    fn saturation_holds_and_nan_is_safe() {
        let mut d = device(DeviceSettings::phantom());
        assert_eq!(d.saturate(10.0), 0.5);
        assert_eq!(d.saturate(-10.0), -0.5);
        assert_eq!(d.saturate(f64::NEG_INFINITY), -0.5);
        assert_eq!(d.saturate(0.2), 0.2);
        assert_eq!(d.saturate(f64::NAN), 0.0);
        assert_eq!(d.step(0.0, DT, 3.0, no_ext), 0.5);
        // The applied acceleration is that of the saturated torque.
        let a = (0.5 - 1e-3) / 5e-3;
        assert!((d.qd() - a * DT).abs() < 0.01 * a * DT);
        let mut free = device(DeviceSettings {
            torque_limit: f64::INFINITY,
            ..DeviceSettings::phantom()
        });
        assert_eq!(free.saturate(1e6), 1e6);
        assert_eq!(free.step(0.0, DT, f64::NAN, no_ext), 0.0);
        assert_eq!(free.q(), 0.0);
    }

    #[test]
    fn encoder_reads_on_its_grid_and_noise_has_its_sigma() {
        let s = DeviceSettings::phantom();
        let mut d = device(s);
        let res = s.encoder_resolution;
        for k in 0..500 {
            d.step(k as f64 * DT, DT, 0.003, no_ext);
            let y = d.measure();
            let steps = y / res;
            assert!((steps - steps.round()).abs() < 1e-9);
            assert!((y - d.q()).abs() <= 0.5 * res * (1.0 + 1e-9));
        }
        assert!(d.q() > 10.0 * res);

        let exact = DeviceSettings {
            encoder_resolution: 0.0,
            q0: 0.123_456_789,
            ..s
        };
        assert_eq!(device(exact).measure(), 0.123_456_789);

        let sigma = 1e-3;
        let mut noisy = device(DeviceSettings {
            noise_sigma: sigma,
            ..exact
        });
        let n = 20_000;
        let (mut s1, mut s2) = (0.0, 0.0);
        for _ in 0..n {
            let e = noisy.measure() - 0.123_456_789;
            s1 += e;
            s2 += e * e;
        }
        let sd = (s2 / n as f64).sqrt();
        assert!((s1 / n as f64).abs() < 5.0 * sigma / (n as f64).sqrt());
        assert!((sd / sigma - 1.0).abs() < 5.0 * (0.5 / n as f64).sqrt());
    }

    #[test]
    fn dissipative_joint_loses_energy_and_stops_without_reversing() {
        let s = DeviceSettings {
            v_v: 2e-3,
            qd0: 1.0,
            ..DeviceSettings::phantom()
        };
        let mut d = device(s);
        let mut energy = 0.5 * s.m * d.qd() * d.qd();
        let mut stopped_at = None;
        for k in 0..5000 {
            d.step(k as f64 * DT, DT, 0.0, no_ext);
            let e = 0.5 * s.m * d.qd() * d.qd();
            assert!(e <= energy, "tick {k}: {e} > {energy}");
            assert!(d.qd() >= 0.0);
            energy = e;
            if d.qd() == 0.0 && stopped_at.is_none() {
                stopped_at = Some(k);
            }
        }
        // Exponential decay to v_c/v_v = 0.5 rad/s crossing, then Coulomb brings it to
        // rest: q̇(t) = (q̇0 + v_c/v_v) e^{−t v_v/m} − v_c/v_v hits 0 at
        // t = (m/v_v) ln(1 + q̇0 v_v / v_c) = 2.5 ln 3 ≈ 2.75 s.
        let want = (s.m / s.v_v) * (1.0 + s.qd0 * s.v_v / s.v_c).ln();
        let k = stopped_at.unwrap_or(usize::MAX) as f64 * DT;
        println!("dissipative stop at {k:.3} s, analytic {want:.3} s");
        assert!((k - want).abs() < 0.01, "{k} vs {want}");
        assert!(d.stuck());
        let q_end = d.q();
        let want_q = (s.m / s.v_v) * (s.qd0 + s.v_c / s.v_v) * (1.0 - (-want * s.v_v / s.m).exp())
            - s.v_c / s.v_v * want;
        assert!((q_end - want_q).abs() < 1e-3, "{q_end} vs {want_q}");
    }

    #[test]
    fn trajectory_converges_as_substeps_grow() {
        let run = |substeps| {
            let mut d = device(DeviceSettings {
                substeps,
                ..DeviceSettings::phantom()
            });
            for k in 0..1000 {
                let t = k as f64 * DT;
                d.step(
                    t,
                    DT,
                    0.01 * (core::f64::consts::TAU * t).sin(),
                    |_, q, qd| -0.2 * q - 0.001 * qd,
                );
            }
            d.q()
        };
        let (q10, q100, q1000) = (run(10), run(100), run(1000));
        println!("substeps: q(1 s) = {q10:.6} (10), {q100:.6} (100), {q1000:.6} (1000)");
        assert!(q10.abs() > 0.01);
        assert!((q10 - q100).abs() < 1e-3);
        assert!((q100 - q1000).abs() < (q10 - q100).abs().max(1e-6));
    }

    #[test]
    fn external_torque_is_sampled_at_substep_starts() {
        let mut d = device(DeviceSettings {
            substeps: 4,
            ..DeviceSettings::phantom()
        });
        let mut times = [0.0; 4];
        let mut i = 0;
        d.step(1.0, DT, 0.0, |t, _, _| {
            times[i] = t;
            i += 1;
            0.0
        });
        assert_eq!(i, 4);
        for (j, &t) in times.iter().enumerate() {
            assert!((t - (1.0 + j as f64 * DT / 4.0)).abs() < 1e-15);
        }
        // A bad dt changes nothing.
        d.step(0.0, f64::NAN, 0.3, no_ext);
        d.step(0.0, -1.0, 0.3, no_ext);
        assert_eq!((d.q(), d.qd()), (0.0, 0.0));
    }

    #[test]
    fn validation_accepts_negative_viscosity_and_names_fields() {
        let p = DeviceSettings::phantom();
        assert!(p.validate("master").is_ok());
        assert!(DeviceSettings {
            torque_limit: f64::INFINITY,
            ..p
        }
        .validate("master")
        .is_ok());
        let bad = |s: DeviceSettings| field_of(Device::new(s, Rng::new(0, 0), "master"));
        assert_eq!(bad(DeviceSettings { m: 0.0, ..p }), "master.m");
        assert_eq!(bad(DeviceSettings { v_v: f64::NAN, ..p }), "master.v_v");
        assert_eq!(bad(DeviceSettings { v_c: -1e-3, ..p }), "master.v_c");
        assert_eq!(bad(DeviceSettings { substeps: 0, ..p }), "master.substeps");
        assert_eq!(
            bad(DeviceSettings {
                substeps: 1001,
                ..p
            }),
            "master.substeps"
        );
        assert_eq!(
            bad(DeviceSettings {
                stiction_velocity: 0.0,
                ..p
            }),
            "master.stiction_velocity"
        );
        assert_eq!(
            bad(DeviceSettings {
                encoder_resolution: -1.0,
                ..p
            }),
            "master.encoder_resolution"
        );
        assert_eq!(
            bad(DeviceSettings {
                noise_sigma: f64::INFINITY,
                ..p
            }),
            "master.noise_sigma"
        );
        assert_eq!(
            bad(DeviceSettings {
                torque_limit: 0.0,
                ..p
            }),
            "master.torque_limit"
        );
        assert_eq!(
            bad(DeviceSettings {
                torque_limit: f64::NAN,
                ..p
            }),
            "master.torque_limit"
        );
        assert_eq!(
            bad(DeviceSettings {
                q0: f64::INFINITY,
                ..p
            }),
            "master.q0"
        );
        assert_eq!(bad(DeviceSettings { qd0: f64::NAN, ..p }), "master.qd0");
    }
}
