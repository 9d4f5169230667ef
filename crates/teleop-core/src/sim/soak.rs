//! A soak test: a long run of the whole system that keeps no log, only running checks and
//! extremes, and a decimated sample every `every` ticks.
//!
//! [`simulate`](crate::sim::system::simulate) stores every tick (66 columns of `f64`:
//! 5 GB for 10⁷ ticks). [`soak`] runs the same [`System`] tick by tick and keeps
//!
//! - per tick: whether every value of the [`TickRecord`] is finite (the columns of
//!   [`NAN_BY_DESIGN`] may be NaN, never ±∞); whether the covariances of IEAOB_m, IEAOB_s
//!   and IEAOB_v are positive definite (a Cholesky factor exists) and symmetric (their
//!   relative asymmetry); the running extremes of the nine parameter estimates
//!   ([`PARAMS`]), of every covariance diagonal entry, of `|t_m|`, `|t_s|` (and how often
//!   they sat at the device's torque limit), of `|q_m|`, `|q_s|`; contact ticks and entries;
//! - every `every` ticks (from tick 0): the smallest and largest eigenvalue of each
//!   covariance (too slow for every tick) and one row of [`SAMPLE_NAMES`], in columns
//!   allocated before the loop.
//!
//! The loop allocates nothing. Only A1 has the observers to check: a comparison
//! controller is refused.

use nalgebra::SMatrix;

use crate::sim::system::{System, SystemSettings, TickRecord};
use crate::sim::world::Intent;
use crate::sim::{memory, scenarios, stop};
use crate::{Error, Result};

/// The [`TickRecord`] fields that are NaN by design where nothing is defined yet (a lost
/// packet; before the first packet or echo; the VIM's wall position before a wall is
/// identified): the same set as `teleop_asp.metrics.NAN_BY_DESIGN`. They may be NaN in a
/// healthy run, never ±∞.
pub const NAN_BY_DESIGN: [&str; 9] = [
    "t1_true",
    "t2_true",
    "t1_eff",
    "t2_eff",
    "rtt_eff",
    "q_m_recv",
    "qd_m_recv",
    "t_e_recv",
    "xc_hat",
];

/// The parameter estimates whose range [`SoakReport::params`] holds, in its order: each
/// observer's `M̂`, `v̂_v`, `v̂_c` (IEAOB_m, IEAOB_s, IEAOB_v).
pub const PARAMS: [&str; 9] = [
    "m_hat_m", "vv_hat_m", "vc_hat_m", "m_hat_s", "vv_hat_s", "vc_hat_s", "m_hat_v", "vv_hat_v",
    "vc_hat_v",
];

/// The observers whose covariance [`SoakReport::covariance`] describes, in its order.
pub const OBSERVERS: [&str; 3] = ["ieaob_m", "ieaob_s", "ieaob_v"];

/// The columns of [`SoakReport::samples`]: time and states, estimates, then each
/// covariance's smallest eigenvalue and largest diagonal entry (suffix `_m`, `_s`, `_v`
/// for IEAOB_m, IEAOB_s, IEAOB_v).
pub const SAMPLE_NAMES: [&str; 18] = [
    "t",
    "q_m",
    "q_s",
    "q_intent",
    "m_hat_m",
    "m_hat_s",
    "m_hat_v",
    "vv_hat_s",
    "vc_hat_s",
    "t_h_hat",
    "t_e_hat",
    "tau_hat",
    "p_min_eig_m",
    "p_min_eig_s",
    "p_min_eig_v",
    "p_max_diag_m",
    "p_max_diag_s",
    "p_max_diag_v",
];

/// Most ticks of one soak (as [`System::new`] allows).
pub const MAX_TICKS: u64 = 10_000_000_000;

/// The soak's repeating operator motion (DESIGN's trial motion): `0.45 sin(2π t / 5.5)`
/// rad, which crosses the 0.25 rad wall once a period.
pub fn soak_intent() -> Intent {
    Intent::Sine {
        amplitude: 0.45,
        period: 5.5,
        phase: 0.0,
        offset: 0.0,
    }
}

/// [`scenarios::paper_tuned`] with the operator following [`soak_intent`].
pub fn soak_settings(seed: u64) -> SystemSettings {
    let mut s = scenarios::paper_tuned(seed);
    s.operator.intent = soak_intent();
    s
}

/// The running minimum and maximum of a value (NaN ignored).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Range {
    /// The smallest value seen (`+∞` before any).
    pub min: f64,
    /// The largest value seen (`−∞` before any).
    pub max: f64,
}

impl Range {
    /// No value seen yet.
    pub const EMPTY: Range = Range {
        min: f64::INFINITY,
        max: f64::NEG_INFINITY,
    };

    /// Take `v` into account (a NaN is ignored).
    #[inline]
    pub fn add(&mut self, v: f64) {
        if v < self.min {
            self.min = v;
        }
        if v > self.max {
            self.max = v;
        }
    }
}

/// `*acc ← max(*acc, v)`, a NaN taken in and kept (a running maximum that must not hide
/// a NaN).
#[inline]
fn raise(acc: &mut f64, v: f64) {
    if v.is_nan() || v > *acc {
        *acc = v;
    }
}

/// What the soak saw of one observer's covariance `P` (6 × 6).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CovarianceStats {
    /// Ticks after which `P` had no Cholesky factor (not positive definite, or not finite).
    pub not_pd_ticks: u64,
    /// The first such tick.
    pub first_not_pd: Option<u64>,
    /// Largest relative asymmetry `max|P − Pᵀ| / max|P|` over all ticks.
    pub max_asymmetry: f64,
    /// Smallest eigenvalue of `P` over the sampled ticks (and the ticks it was not
    /// positive definite).
    pub min_eig: f64,
    /// Largest eigenvalue of `P` over the same ticks.
    pub max_eig: f64,
    /// Smallest eigenvalue of the correlation matrix `D^-½ P D^-½` (`D` the diagonal of
    /// `P`) over the sampled ticks: how close to singular `P` is independently of the
    /// states' units, computed to full relative accuracy even where `P`'s own smallest
    /// eigenvalue is below the rounding of its largest.
    pub min_corr_eig: f64,
    /// Range of each diagonal entry `P_ii` over all ticks, in the order of `X`
    /// (`q, q̇, M, v_v, v_c, T_ext`).
    pub diag: [Range; 6],
}

impl CovarianceStats {
    fn new() -> Self {
        Self {
            not_pd_ticks: 0,
            first_not_pd: None,
            max_asymmetry: 0.0,
            min_eig: f64::INFINITY,
            max_eig: f64::NEG_INFINITY,
            min_corr_eig: f64::INFINITY,
            diag: [Range::EMPTY; 6],
        }
    }

    /// The per-tick checks of `p` at tick `k`.
    #[inline]
    fn tick(&mut self, k: u64, p: &SMatrix<f64, 6, 6>) {
        let mut scale = 0.0_f64;
        let mut asym = 0.0_f64;
        for i in 0..6 {
            self.diag[i].add(p[(i, i)]);
            for j in 0..6 {
                scale = scale.max(p[(i, j)].abs());
                if j > i {
                    asym = asym.max((p[(i, j)] - p[(j, i)]).abs());
                }
            }
        }
        let rel = if scale > 0.0 { asym / scale } else { asym };
        raise(&mut self.max_asymmetry, rel);
        if p.cholesky().is_none() {
            self.not_pd_ticks += 1;
            self.first_not_pd.get_or_insert(k);
            self.eigen(p);
        }
    }

    /// The eigenvalue extremes of `p` (a sampled tick); returns the smallest.
    fn eigen(&mut self, p: &SMatrix<f64, 6, 6>) -> f64 {
        if !p.iter().all(|v| v.is_finite()) {
            self.min_eig = f64::NAN;
            return f64::NAN;
        }
        let e = p.symmetric_eigenvalues();
        let (lo, hi) = (e.min(), e.max());
        self.min_eig = self.min_eig.min(lo);
        self.max_eig = self.max_eig.max(hi);
        let d = p.diagonal();
        if d.iter().all(|&v| v > 0.0) {
            let s = d.map(|v| 1.0 / v.sqrt());
            let c = SMatrix::<f64, 6, 6>::from_fn(|i, j| p[(i, j)] * s[i] * s[j]);
            self.min_corr_eig = self.min_corr_eig.min(c.symmetric_eigenvalues().min());
        } else {
            self.min_corr_eig = self.min_corr_eig.min(0.0);
        }
        lo
    }

    /// The largest diagonal entry of `p`.
    fn max_diag(p: &SMatrix<f64, 6, 6>) -> f64 {
        p.diagonal().max()
    }
}

/// What a [`soak`] found.
#[derive(Debug, Clone)]
pub struct SoakReport {
    /// Ticks run.
    pub ticks: u64,
    /// Sampling interval, ticks.
    pub every: u64,
    /// Tick, s.
    pub dt: f64,
    /// Ticks with a value of the [`TickRecord`] that is ±∞, or NaN outside
    /// [`NAN_BY_DESIGN`].
    pub non_finite_ticks: u64,
    /// The first such tick and the first such column in it.
    pub first_non_finite: Option<(u64, &'static str)>,
    /// IEAOB_m's, IEAOB_s's and IEAOB_v's covariance ([`OBSERVERS`] order).
    pub covariance: [CovarianceStats; 3],
    /// Range of each estimate of [`PARAMS`], same order.
    pub params: [Range; 9],
    /// The master's and the slave's device torque limit, N·m.
    pub torque_limit: [f64; 2],
    /// Largest `|t_m|` and `|t_s|` commanded (before the device's saturation), N·m.
    pub max_abs_torque: [f64; 2],
    /// Ticks with `|t_m|`, `|t_s|` at the torque limit (saturated).
    pub saturated_ticks: [u64; 2],
    /// Largest `|q_m|` and `|q_s|`, rad.
    pub max_abs_q: [f64; 2],
    /// Largest `|q_m − q_s|`, rad.
    pub max_abs_q_err: f64,
    /// Ticks with the slave beyond the wall.
    pub contact_ticks: u64,
    /// Times the slave went beyond the wall.
    pub contact_entries: u64,
    /// The names of [`SoakReport::samples`]' columns ([`SAMPLE_NAMES`]).
    pub sample_names: &'static [&'static str],
    /// One column per name, one value per sampled tick (`k = 0, every, 2·every, ...`).
    pub samples: Vec<Vec<f64>>,
    /// The system's counters at the end ([`System::counters`]) and `fault_tick` (`-1`:
    /// none), as [`simulate`](crate::sim::system::simulate) returns them.
    pub counters: Vec<(&'static str, f64)>,
    /// The tick and error that stopped the controllers, if any.
    pub fault: Option<(u64, Error)>,
}

impl SoakReport {
    /// The counter `name`, if there is one.
    pub fn counter(&self, name: &str) -> Option<f64> {
        self.counters
            .iter()
            .find(|(n, _)| *n == name)
            .map(|&(_, v)| v)
    }

    /// The sample column `name`, if there is one.
    pub fn sample(&self, name: &str) -> Option<&[f64]> {
        self.sample_names
            .iter()
            .position(|n| *n == name)
            .and_then(|i| self.samples.get(i))
            .map(Vec::as_slice)
    }
}

/// Index of `name` in [`TickRecord::NAMES`].
fn column(name: &str) -> Result<usize> {
    TickRecord::NAMES
        .iter()
        .position(|n| *n == name)
        .ok_or_else(|| Error::numerical(format!("no tick record field {name:?}")))
}

/// Run the system of `settings` for `ticks` ticks (its own `duration` is ignored),
/// checking every tick and sampling every `every` ticks (see the [module
/// documentation](self)). A fault mid-run does not fail the call: it is in
/// [`SoakReport::fault`], and the controllers' NaN columns from that tick on (the system's
/// fault state) count as non-finite.
///
/// Errors: `ticks` not in `1..=`[`MAX_TICKS`] or `every == 0` ([`Error::Input`]); a
/// comparison controller in `settings` ([`Error::Input`] for `"settings"`); invalid
/// settings ([`Error::Config`]); the memory for the samples not available (reserved
/// fallibly before the first tick, [`memory::columns`]: [`Error::Input`] for `"every"`).
pub fn soak(settings: &SystemSettings, ticks: u64, every: u64) -> Result<SoakReport> {
    soak_with(settings, ticks, every, &mut stop::never)
}

/// [`soak`], asking `stop` every [`stop::STOP_EVERY`] ticks whether to stop: when it says
/// so, the soak ends with [`Error::Interrupted`].
pub fn soak_with(
    settings: &SystemSettings,
    ticks: u64,
    every: u64,
    stop: &mut dyn FnMut() -> bool,
) -> Result<SoakReport> {
    if !(1..=MAX_TICKS).contains(&ticks) {
        return Err(Error::input(
            "ticks",
            format!("must be between 1 and {MAX_TICKS}, got {ticks}"),
        ));
    }
    if every == 0 {
        return Err(Error::input("every", "must be >= 1, got 0"));
    }
    let mut run = settings.clone();
    run.duration = ticks as f64 * settings.dt;
    let mut sys = System::new(&run)?;
    if sys.master().a1().is_none() || sys.slave().a1().is_none() {
        return Err(Error::input(
            "settings",
            "the soak checks A1's observers: a comparison controller has none",
        ));
    }

    // Which columns must be finite, and where the tracked ones are.
    let mut may_be_nan = [false; TickRecord::NAMES.len()];
    for name in NAN_BY_DESIGN {
        may_be_nan[column(name)?] = true;
    }
    let mut param_idx = [0usize; 9];
    for (i, name) in param_idx.iter_mut().zip(PARAMS) {
        *i = column(name)?;
    }

    let n_samples = ticks.div_ceil(every);
    let mut samples = memory::columns(SAMPLE_NAMES.len(), n_samples).map_err(|bytes| {
        Error::input(
            "every",
            format!(
                "{n_samples} samples of {} columns need {}, which is not available",
                SAMPLE_NAMES.len(),
                memory::bytes_text(bytes)
            ),
        )
    })?;

    let torque_limit = [
        settings.master_device.torque_limit,
        settings.slave_device.torque_limit,
    ];
    let mut non_finite_ticks = 0u64;
    let mut first_non_finite = None;
    let mut covariance = [CovarianceStats::new(); 3];
    let mut params = [Range::EMPTY; 9];
    let mut max_abs_torque = [0.0_f64; 2];
    let mut saturated_ticks = [0u64; 2];
    let mut max_abs_q = [0.0_f64; 2];
    let mut max_abs_q_err = 0.0_f64;
    let mut contact_ticks = 0u64;
    let mut contact_entries = 0u64;
    let mut in_contact = false;

    for k in 0..ticks {
        stop::check(stop, k)?;
        let rec = sys.tick()?;
        let values = rec.values();

        if let Some(i) = values
            .iter()
            .zip(may_be_nan.iter())
            .position(|(v, &nan_ok)| v.is_infinite() || (v.is_nan() && !nan_ok))
        {
            non_finite_ticks += 1;
            first_non_finite.get_or_insert((k, TickRecord::NAMES[i]));
        }
        for (r, &i) in params.iter_mut().zip(param_idx.iter()) {
            r.add(values[i]);
        }
        // What the controllers commanded: the device would saturate anything above.
        for (side, t) in [rec.t_m_cmd, rec.t_s_cmd].into_iter().enumerate() {
            let a = t.abs();
            raise(&mut max_abs_torque[side], a);
            if a >= torque_limit[side] {
                saturated_ticks[side] += 1;
            }
        }
        for (side, q) in [rec.q_m, rec.q_s].into_iter().enumerate() {
            raise(&mut max_abs_q[side], q.abs());
        }
        raise(&mut max_abs_q_err, (rec.q_m - rec.q_s).abs());
        let contact = rec.contact == 1.0;
        if contact {
            contact_ticks += 1;
            if !in_contact {
                contact_entries += 1;
            }
        }
        in_contact = contact;

        let (Some(m), Some(s)) = (sys.master().a1(), sys.slave().a1()) else {
            return Err(Error::numerical("the A1 controllers disappeared"));
        };
        let ps = [m.observer().p(), s.observer().p(), m.vim().observer().p()];
        for (st, p) in covariance.iter_mut().zip(ps) {
            st.tick(k, p);
        }

        if k % every == 0 {
            let mut min_eig = [0.0; 3];
            let mut max_diag = [0.0; 3];
            for (i, (st, p)) in covariance.iter_mut().zip(ps).enumerate() {
                min_eig[i] = st.eigen(p);
                max_diag[i] = CovarianceStats::max_diag(p);
            }
            let row: [f64; SAMPLE_NAMES.len()] = [
                rec.t,
                rec.q_m,
                rec.q_s,
                rec.q_intent,
                rec.m_hat_m,
                rec.m_hat_s,
                rec.m_hat_v,
                rec.vv_hat_s,
                rec.vc_hat_s,
                rec.t_h_hat,
                rec.t_e_hat,
                rec.tau_hat,
                min_eig[0],
                min_eig[1],
                min_eig[2],
                max_diag[0],
                max_diag[1],
                max_diag[2],
            ];
            for (c, v) in samples.iter_mut().zip(row) {
                c.push(v);
            }
        }
    }

    let fault = sys.fault().cloned();
    let counters = sys.counters();
    Ok(SoakReport {
        ticks,
        every,
        dt: settings.dt,
        non_finite_ticks,
        first_non_finite,
        covariance,
        params,
        torque_limit,
        max_abs_torque,
        saturated_ticks,
        max_abs_q,
        max_abs_q_err,
        contact_ticks,
        contact_entries,
        sample_names: &SAMPLE_NAMES,
        samples,
        counters,
        fault,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::any::BaselineKind;
    use crate::control::baselines::wave::WaveSettings;

    #[test]
    fn a_short_soak_of_the_sine_motion_is_healthy() {
        let s = soak_settings(0);
        let r = soak(&s, 20_000, 1_000).expect("soak runs");
        assert_eq!(r.ticks, 20_000);
        assert!(r.fault.is_none(), "{:?}", r.fault);
        assert_eq!(r.non_finite_ticks, 0, "{:?}", r.first_non_finite);
        for (name, c) in OBSERVERS.iter().zip(&r.covariance) {
            assert_eq!(c.not_pd_ticks, 0, "{name}");
            assert!(c.min_eig > 0.0, "{name}: {}", c.min_eig);
            assert!(c.min_corr_eig > 0.0, "{name}: {}", c.min_corr_eig);
            assert!(c.max_asymmetry <= 1e-9, "{name}: {}", c.max_asymmetry);
            assert!(
                c.diag.iter().all(|d| d.min > 0.0 && d.max.is_finite()),
                "{name}"
            );
        }
        let (m_m, m_s) = (s.master_device.m, s.slave_device.m);
        for (name, r, m) in [
            ("m_hat_m", r.params[0], m_m),
            ("m_hat_s", r.params[3], m_s),
            ("m_hat_v", r.params[6], m_s),
        ] {
            assert!(r.min >= 0.5 * m && r.max <= 2.0 * m, "{name}: {r:?}");
        }
        for side in 0..2 {
            assert!(r.max_abs_torque[side] <= r.torque_limit[side]);
            assert!(r.max_abs_q[side] < 0.65, "{:?}", r.max_abs_q);
        }
        // 20 s of a 5.5 s period: the wall is met 4 times.
        assert!(r.contact_entries >= 3, "{}", r.contact_entries);
        assert_eq!(r.counter("fault_tick"), Some(-1.0));
        assert_eq!(r.counter("ticks"), Some(20_000.0));
        assert_eq!(r.samples.len(), SAMPLE_NAMES.len());
        let t = r.sample("t").expect("t sampled");
        assert_eq!(t.len(), 20);
        assert!((t[19] - 19.0).abs() < 1e-9);
        assert!(r.samples.iter().all(|c| c.len() == 20));
        assert!(r
            .sample("p_min_eig_s")
            .is_some_and(|c| c.iter().all(|&v| v > 0.0)));
    }

    #[test]
    fn the_soak_is_the_simulated_run() {
        // The same ticks as `simulate`: the sampled values equal the logged ones.
        let mut s = soak_settings(3);
        s.duration = 2.0;
        let log = crate::sim::system::simulate(&s).expect("runs");
        let r = soak(&s, 2_000, 500).expect("soak runs");
        for name in ["q_m", "q_s", "m_hat_s", "t_e_hat", "tau_hat"] {
            let i = TickRecord::NAMES
                .iter()
                .position(|n| *n == name)
                .expect("a field");
            let got = r.sample(name).expect("sampled");
            let want: Vec<f64> = log.columns[i].iter().step_by(500).copied().collect();
            assert_eq!(got, want.as_slice(), "{name}");
        }
        let m = TickRecord::NAMES
            .iter()
            .position(|n| *n == "m_hat_s")
            .expect("a field");
        let lo = log.columns[m].iter().copied().fold(f64::INFINITY, f64::min);
        assert_eq!(r.params[3].min, lo);
        assert_eq!(r.counters, log.counters);
    }

    #[test]
    fn bad_arguments_are_refused() {
        let s = soak_settings(0);
        let field = |r: Result<SoakReport>| match r {
            Err(Error::Input { field, .. }) => field,
            other => panic!("expected an input error, got {other:?}"),
        };
        assert_eq!(field(soak(&s, 0, 10)), "ticks");
        assert_eq!(field(soak(&s, MAX_TICKS + 1, 10)), "ticks");
        assert_eq!(field(soak(&s, 10, 0)), "every");
        let b = scenarios::with_baseline(s.clone(), BaselineKind::Wave(WaveSettings::paper()));
        assert_eq!(field(soak(&b, 10, 1)), "settings");
        let mut bad = s.clone();
        bad.dt = -1.0;
        assert!(matches!(soak(&bad, 10, 1), Err(Error::Config { .. })));
        // 10¹⁰ samples of 18 columns: 1.4 TB, refused before the first tick.
        assert_eq!(field(soak(&s, MAX_TICKS, 1)), "every");
    }

    #[test]
    fn a_stop_hook_ends_the_soak() {
        let s = soak_settings(0);
        let mut asked = 0;
        let r = soak_with(&s, MAX_TICKS, 1_000_000, &mut || {
            asked += 1;
            asked == 2
        });
        assert!(matches!(r, Err(Error::Interrupted)));
        assert_eq!(asked, 2);
    }
}
