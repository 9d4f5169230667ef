//! The scores of a run, computed streaming, tick by tick, from the [`TickRecord`]s of a
//! [`crate::sim::system::System`] (`docs/metrics.md`): the twin of
//! `teleop_asp.metrics.compute`, so that a Monte-Carlo run need not keep its log.
//!
//! Memory is O(1) in the run's length except for what a score needs to look back:
//!
//! - the tracking errors compare the slave with the master as the slave held it, `d_k =
//!   round(t1_eff[k] / dt)` ticks old, so the scorer keeps the master's position and the
//!   operator's torque from the oldest tick a held packet can still refer to (a packet is
//!   never replaced by an older one, so that tick only advances): a ring of the network's
//!   age, grown (rarely, by doubling) only while no packet arrives;
//! - the oscillation score keeps a ring of its centred moving average's `2h + 2` ticks;
//! - the persistence-of-excitation Gram keeps one 4 × 4 sum per hop of the windows that
//!   are still open (`pe_window / pe_hop` of them).
//!
//! Every sum is compensated (Neumaier), so that it is as close to the exact sum as NumPy's
//! pairwise sums are; the moving average repeats NumPy's own sequential cumulative sum,
//! bit for bit.

use std::collections::VecDeque;

use core::fmt;

use faer::diag::Diag;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::evd::{self_adjoint_evd, self_adjoint_evd_scratch, ComputeEigenvectors};
use faer::{Mat, Par};
use nalgebra::Matrix4;

use crate::sim::system::{SystemSettings, TickRecord};
use crate::{validate, Result};

/// The settings of the scoring (`teleop_asp.metrics.compute`'s keyword arguments).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScoreSettings {
    /// `stable` requires `osc_rms` below this, rad.
    pub osc_threshold: f64,
    /// Length of a window of the persistence-of-excitation Gram, s.
    pub pe_window: f64,
    /// Spacing of the windows, s.
    pub pe_hop: f64,
    /// Smallest eigenvalue above which a window counts as excited.
    pub pe_tol: f64,
}

impl Default for ScoreSettings {
    fn default() -> Self {
        Self {
            osc_threshold: 0.02,
            pe_window: 1.0,
            pe_hop: 0.1,
            pe_tol: 1e-3,
        }
    }
}

impl ScoreSettings {
    /// Every setting finite and `> 0` (an [`Error::Config`](crate::Error::Config) naming it).
    pub fn validate(&self) -> Result<()> {
        validate::positive("osc_threshold", self.osc_threshold)?;
        validate::positive("pe_window", self.pe_window)?;
        validate::positive("pe_hop", self.pe_hop)?;
        validate::positive("pe_tol", self.pe_tol)
    }
}

/// `stable` requires both joints within this of the range of the intended motion, rad.
pub const MAX_EXCURSION: f64 = 0.2;
/// `admissible` allows the motors at their limits on at most this fraction of ticks.
pub const MAX_SATURATION: f64 = 0.2;
/// Length of the centred moving average of `osc_rms`, s.
pub const OSC_WINDOW: f64 = 0.2;
/// The scales of `benchmark_score`'s terms: `pos_rmse_free` (rad), `force_rmse_contact`
/// (N·m), `drag_free` (N·m).
pub const BENCHMARK_SCALES: [f64; 3] = [0.01, 0.01, 0.01];
/// The columns that are NaN by design where nothing is defined yet: `finite` lets them be
/// NaN, never ±∞.
pub const NAN_BY_DESIGN: &[&str] = &[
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
/// The sensor readings, inputs to the controllers: `finite` does not look at them.
pub const READINGS: &[&str] = &["q_m_meas", "q_s_meas"];

/// Every score of one run (`docs/metrics.md`). The three-valued scores are in the order
/// `[M, v_v, v_c]` (parameters) or `[m, s, v]` (observers: master, slave, VIM).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scores {
    /// RMS of `e_s` over the defined ticks, rad.
    pub pos_rmse: f64,
    /// The same over defined ticks out of contact, rad.
    pub pos_rmse_free: f64,
    /// The same over defined ticks in contact, rad.
    pub pos_rmse_contact: f64,
    /// RMS of `e_f` over defined contact ticks, N·m.
    pub force_rmse_contact: f64,
    /// `force_rmse_contact` over the RMS of `t_e` on the same ticks.
    pub force_rmse_contact_rel: f64,
    /// RMS of `t_h` over the ticks of `pos_rmse_free`, N·m.
    pub drag_free: f64,
    /// RMS of `t_h_hat − t_h`, N·m.
    pub t_h_est_rmse: f64,
    /// RMS of `t_e_hat − t_e`, N·m.
    pub t_e_est_rmse: f64,
    /// `mean(tau_hat) − mean(rtt_eff)` over the second half, s.
    pub tau_bias: f64,
    /// `mean(|tau_hat − rtt_eff|)` over the second half, s.
    pub tau_abs_err_mean: f64,
    /// The master IEAOB's relative parameter errors at the last tick.
    pub master_param_rel_err: [f64; 3],
    /// The slave IEAOB's.
    pub slave_param_rel_err: [f64; 3],
    /// The VIM's IEAOB's (against the slave).
    pub vim_param_rel_err: [f64; 3],
    /// `Σ T_m² dt`, N²·m²·s.
    pub effort_m: f64,
    /// `Σ T_s² dt`.
    pub effort_s: f64,
    /// `effort_m + effort_s`.
    pub effort: f64,
    /// Total variation of `T_m` per second, N·m/s.
    pub chattering_m: f64,
    /// The same of `T_s`.
    pub chattering_s: f64,
    /// `chattering_m + chattering_s`.
    pub chattering: f64,
    /// `max(|q_m|, |q_s|)`, rad.
    pub max_abs_q: f64,
    /// How far a joint leaves the range of the intended motion, rad.
    pub excursion: f64,
    /// RMS of `q` about its centred moving average over the second half (the larger of
    /// the two joints), rad.
    pub osc_rms: f64,
    /// No recorded output holds NaN (except by design) or ±∞.
    pub finite: bool,
    /// `finite`, `excursion` and `osc_rms` below their limits.
    pub stable: bool,
    /// Fraction of ticks with a commanded torque at or beyond its motor's limit.
    pub saturation: f64,
    /// `stable` and `saturation ≤ MAX_SATURATION`.
    pub admissible: bool,
    /// The benchmark's one number; `inf` unless admissible or when a term is NaN.
    pub benchmark_score: f64,
    /// Smallest eigenvalue of the windowed Gram over all windows, per observer.
    pub pe_min_eig_by_observer: [f64; 3],
    /// Fraction of the windows whose smallest eigenvalue exceeds `pe_tol`, per observer.
    pub pe_excited_fraction: [f64; 3],
    /// The smallest of `pe_min_eig_by_observer` (NaN if any is).
    pub pe_min_eig: f64,
}

/// A compensated (Neumaier) sum and the count of its terms.
#[derive(Debug, Clone, Copy, Default)]
struct Sum {
    s: f64,
    c: f64,
    n: u64,
}

impl Sum {
    #[inline]
    fn add(&mut self, x: f64) {
        let t = self.s + x;
        if self.s.abs() >= x.abs() {
            self.c += (self.s - t) + x;
        } else {
            self.c += (x - t) + self.s;
        }
        self.s = t;
        self.n += 1;
    }

    fn value(&self) -> f64 {
        if self.s.is_finite() {
            self.s + self.c
        } else {
            self.s
        }
    }

    /// `mean`, NaN without terms.
    fn mean(&self) -> f64 {
        if self.n == 0 {
            f64::NAN
        } else {
            self.value() / self.n as f64
        }
    }

    /// `sqrt(mean)` of a sum of squares: an RMS, NaN without terms.
    fn rms(&self) -> f64 {
        self.mean().sqrt()
    }
}

/// Round half to even, as NumPy's `rint` and Python's `round`.
#[inline]
fn rint(x: f64) -> f64 {
    x.round_ties_even()
}

/// The history of the master's position and the operator's torque from the oldest tick a
/// held packet may still refer to.
#[derive(Debug)]
struct History {
    /// `(q_m, t_h)` of ticks `start ..= start + len − 1`, the oldest at `head`.
    buf: Vec<(f64, f64)>,
    head: usize,
    len: usize,
    start: u64,
}

impl History {
    /// Room for `capacity` ticks, rounded up to a power of two (at least 16), so that an
    /// index wraps by a mask, not a division.
    fn new(capacity: usize) -> Self {
        Self {
            buf: vec![(0.0, 0.0); capacity.max(16).next_power_of_two()],
            head: 0,
            len: 0,
            start: 0,
        }
    }

    /// The slot of the `i`-th kept tick (the ring's length is a power of two).
    #[inline]
    fn slot(&self, i: usize) -> usize {
        (self.head + i) & (self.buf.len() - 1)
    }

    /// Append tick `start + len`, doubling the ring when full.
    fn push(&mut self, v: (f64, f64)) {
        if self.len == self.buf.len() {
            let mut grown = Vec::with_capacity(2 * self.buf.len());
            grown.extend((0..self.len).map(|i| self.buf[self.slot(i)]));
            grown.resize(2 * self.buf.len(), (0.0, 0.0));
            self.buf = grown;
            self.head = 0;
        }
        let i = self.slot(self.len);
        self.buf[i] = v;
        self.len += 1;
    }

    /// Forget the ticks before `tick`.
    fn keep_from(&mut self, tick: u64) {
        while self.start < tick && self.len > 0 {
            self.head = self.slot(1);
            self.len -= 1;
            self.start += 1;
        }
        if self.len == 0 && self.start < tick {
            self.start = tick;
        }
    }

    /// The values of `tick`, if still kept.
    fn get(&self, tick: u64) -> Option<(f64, f64)> {
        let off = tick.checked_sub(self.start)? as usize;
        (off < self.len).then(|| self.buf[self.slot(off)])
    }
}

/// `osc_rms` of one joint: NumPy's sequential cumulative sum, kept over the `2h + 2` ticks
/// a centred moving average needs.
#[derive(Debug)]
struct Oscillation {
    h: u64,
    first: u64,
    /// `c[i]` (the sum of the first `i` values) at `i mod len`.
    c: Vec<f64>,
    /// `x[i]` at `i mod len`.
    x: Vec<f64>,
    /// `j mod len` of the next tick `j` pushed (ticks come in order from 0).
    at: usize,
    cum: f64,
    sq: Sum,
}

impl Oscillation {
    fn new(h: u64, n: u64) -> Self {
        let first = (n / 2).max(h);
        // No tick has its whole window in the run: keep nothing (the score is NaN).
        let len = if first + h < n {
            (2 * h + 2) as usize
        } else {
            1
        };
        let c = vec![0.0; len];
        Self {
            h,
            first: if len == 1 { u64::MAX } else { first },
            c,
            x: vec![0.0; len],
            at: 0,
            cum: 0.0,
            sq: Sum::default(),
        }
    }

    /// Tick `j`'s value (ticks in order from 0). The ring's slots follow `j` by a counter,
    /// not a division each tick.
    #[inline]
    fn push(&mut self, j: u64, v: f64) {
        let len = self.c.len();
        let at = self.at;
        debug_assert_eq!(j % len as u64, at as u64);
        self.x[at] = v;
        self.cum += v;
        let next = if at + 1 == len { 0 } else { at + 1 };
        self.c[next] = self.cum;
        self.at = next;
        // Tick k = j − h has its whole window now: c[k + h + 1] − c[k − h].
        if let Some(k) = j.checked_sub(self.h) {
            if k >= self.first {
                // The slots of k = j − h and of k − h = j − 2h (2h < len here).
                let back = |d: usize| if at >= d { at - d } else { at + len - d };
                let h = self.h as usize;
                let lo = self.c[back(2 * h)];
                let mean = (self.cum - lo) / (2 * self.h + 1) as f64;
                let e = self.x[back(h)] - mean;
                self.sq.add(e * e);
            }
        }
    }
}

/// The upper triangle of a symmetric 4 × 4 sum, row by row.
type Tri = [f64; 10];

/// The windowed Gram of one observer's regressor rows, its windows summed from sums over
/// hops (`docs/metrics.md`, persistence of excitation).
#[derive(Debug)]
struct Excitation {
    eps: f64,
    sign: f64,
    dt: f64,
    tol: f64,
    /// Window and hop in ticks.
    w: u64,
    hop: u64,
    /// Whole hops in a window, and the ticks of the last partial one.
    q: usize,
    r: u64,
    /// The sum of the current hop, and of its first `r` ticks.
    cur: Tri,
    partial: Tri,
    /// The last `q` complete hops.
    blocks: VecDeque<Tri>,
    /// `k mod hop` of the next tick `k` pushed (ticks come in order from 0).
    off: u64,
    windows: u64,
    excited: u64,
    min_eig: f64,
    non_finite: bool,
    eig: SmallestEig,
}

/// The smallest eigenvalue of a symmetric 4×4 matrix by faer's self-adjoint eigensolver
/// (eigenvalues only, sequential), its matrix, eigenvalues and workspace allocated once:
/// a window's Gram matrix is scored without allocating.
struct SmallestEig {
    a: Mat<f64>,
    s: Diag<f64>,
    buf: MemBuffer,
}

impl fmt::Debug for SmallestEig {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("SmallestEig").finish_non_exhaustive()
    }
}

impl SmallestEig {
    fn new() -> Self {
        let req = self_adjoint_evd_scratch::<f64>(
            4,
            ComputeEigenvectors::No,
            Par::Seq,
            Default::default(),
        );
        Self {
            a: Mat::zeros(4, 4),
            s: Diag::zeros(4),
            buf: MemBuffer::new(req),
        }
    }

    /// The smallest eigenvalue of `m` (symmetric, finite); NaN if the solver does not
    /// converge.
    fn of(&mut self, m: &Matrix4<f64>) -> f64 {
        for j in 0..4 {
            for i in 0..4 {
                self.a[(i, j)] = m[(i, j)];
            }
        }
        let stack = MemStack::new(&mut self.buf);
        match self_adjoint_evd(
            self.a.as_ref(),
            self.s.as_mut(),
            None,
            Par::Seq,
            stack,
            Default::default(),
        ) {
            Ok(()) => {
                let d = self.s.column_vector();
                (0..4).map(|i| d[i]).fold(f64::INFINITY, f64::min)
            }
            Err(_) => f64::NAN,
        }
    }
}

impl Excitation {
    fn new(eps: f64, sign: f64, dt: f64, n: u64, s: &ScoreSettings) -> Self {
        // As metrics.windowed_gram: at most n + 1 ticks (a window longer than the run is as
        // good as any longer one).
        let ticks = |x: f64| rint((x / dt).min(n as f64 + 1.0)).max(1.0) as u64;
        let (w, hop) = (ticks(s.pe_window), ticks(s.pe_hop));
        let q = (w / hop) as usize;
        Self {
            eps,
            sign,
            dt,
            tol: s.pe_tol,
            w,
            hop,
            q,
            r: w % hop,
            cur: [0.0; 10],
            partial: [0.0; 10],
            blocks: VecDeque::with_capacity((q + 1).min(1 << 16)),
            off: 0,
            windows: 0,
            excited: 0,
            min_eig: f64::INFINITY,
            non_finite: false,
            eig: SmallestEig::new(),
        }
    }

    /// Tick `k`'s row from `M̂`, `q̈̂` and `q̇̂` (ticks in order from 0; the place in the
    /// hop follows `k` by a counter, not a division each tick).
    #[inline]
    fn push(&mut self, k: u64, m_hat: f64, qdd_hat: f64, qd_hat: f64) {
        let inv = 1.0 / m_hat;
        let f = [
            -qdd_hat * inv,
            -qd_hat * inv,
            -(qd_hat / self.eps).tanh() * inv,
            self.sign * inv,
        ];
        let mut i = 0;
        for a in 0..4 {
            for b in a..4 {
                self.cur[i] += f[a] * f[b];
                i += 1;
            }
        }
        let off = self.off;
        debug_assert_eq!(off, k % self.hop);
        // `(k + 1) mod hop`.
        let next = if off + 1 == self.hop { 0 } else { off + 1 };
        self.off = next;
        if off + 1 == self.r {
            self.partial = self.cur;
        }
        if off + 1 == self.hop {
            if self.blocks.len() == self.q {
                self.blocks.pop_front();
            }
            if self.q > 0 {
                self.blocks.push_back(self.cur);
            }
            self.cur = [0.0; 10];
        }
        // Window j = [j hop, j hop + w) ends with this tick: `k + 1 ≥ w` and
        // `k + 1 − w ≡ 0 (mod hop)`, that is `(k + 1) mod hop = w mod hop = r`.
        if k + 1 >= self.w && next == self.r {
            self.window();
        }
    }

    /// Score the window that just closed: the `q` hops kept and the partial sum.
    fn window(&mut self) {
        let mut g: Tri = if self.r > 0 { self.partial } else { [0.0; 10] };
        for b in &self.blocks {
            for (x, y) in g.iter_mut().zip(b) {
                *x += y;
            }
        }
        self.windows += 1;
        if self.non_finite {
            return;
        }
        let mut m = Matrix4::zeros();
        let mut i = 0;
        for a in 0..4 {
            for b in a..4 {
                let v = g[i] * self.dt;
                m[(a, b)] = v;
                m[(b, a)] = v;
                i += 1;
            }
        }
        if !m.iter().all(|v| v.is_finite()) {
            self.non_finite = true;
            return;
        }
        let smallest = self.eig.of(&m);
        if smallest.is_nan() {
            self.non_finite = true;
            return;
        }
        self.min_eig = self.min_eig.min(smallest);
        if smallest > self.tol {
            self.excited += 1;
        }
    }

    /// `(pe_min_eig, pe_excited_fraction)`: NaN if no window fits or one is not finite.
    fn result(&self) -> (f64, f64) {
        if self.windows == 0 || self.non_finite {
            return (f64::NAN, f64::NAN);
        }
        (
            self.min_eig.max(0.0),
            self.excited as f64 / self.windows as f64,
        )
    }
}

const N_FIELDS: usize = TickRecord::NAMES.len();

/// Which fields `finite` looks at, and how: those that must be neither NaN nor ±∞ by a
/// mask, those that may be NaN but not ±∞ by index (a few); the sensor readings not at all.
#[derive(Debug, Clone)]
struct Checks {
    /// All bits but the sign for a field that must be finite, else 0.
    finite: [u64; N_FIELDS],
    /// The fields that may be NaN but not ±∞.
    no_inf: Vec<usize>,
}

impl Checks {
    /// Whether some value of `values` fails its check. `x · 0` is `±0` for a finite `x`
    /// and NaN otherwise, so that the must-be-finite fields are tested together without a
    /// branch (in vector lanes): the scorer asks this every tick.
    #[inline]
    fn any_bad(&self, values: &[f64; N_FIELDS]) -> bool {
        let mut nan = 0u64;
        for (v, m) in values.iter().zip(&self.finite) {
            nan |= (v * 0.0).to_bits() & m;
        }
        nan != 0 || self.no_inf.iter().any(|&i| values[i].is_infinite())
    }
}

/// The streaming scorer of one run: [`Scorer::push`] each tick's record, then
/// [`Scorer::finish`].
#[derive(Debug)]
pub struct Scorer {
    n: u64,
    k: u64,
    dt: f64,
    duration: f64,
    a1: bool,
    settings: ScoreSettings,
    truths: [[f64; 3]; 3],
    limits: (f64, f64),
    checks: Checks,
    finite: bool,
    // tracking
    history: History,
    keep_all: bool,
    lost: bool,
    last_age: f64,
    pos: Sum,
    pos_free: Sum,
    pos_contact: Sum,
    force: Sum,
    t_e_contact: Sum,
    drag: Sum,
    // estimates
    t_h_est: Sum,
    t_e_est: Sum,
    tau: Sum,
    rtt: Sum,
    tau_abs: Sum,
    params: [f64; 9],
    // effort, chattering
    effort: (Sum, Sum),
    chatter: (Sum, Sum),
    prev_torque: (f64, f64),
    // stability
    max_abs: f64,
    any_nan_q: bool,
    any_nan_intent: bool,
    range_intent: (f64, f64),
    range_q: (f64, f64),
    osc: (Oscillation, Oscillation),
    saturated: u64,
    pe: [Excitation; 3],
}

impl Scorer {
    /// A scorer for a run of `system` (validated by `System::new`), `a1` when its
    /// controller is A1 or direct force reflection (which have the columns of
    /// [`crate::sim::system::Recorded::A1`]). An invalid `settings` is an
    /// [`Error::Config`](crate::Error::Config) naming it.
    pub fn new(system: &SystemSettings, settings: &ScoreSettings, a1: bool) -> Result<Self> {
        let n = crate::sim::system::run_ticks(system.dt, system.duration)? as u64;
        Self::with_ticks(system, settings, a1, n)
    }

    /// [`Scorer::new`] for a run of `n` ticks (a run's log read back: its own length, not
    /// the scenario's).
    pub fn with_ticks(
        system: &SystemSettings,
        settings: &ScoreSettings,
        a1: bool,
        n: u64,
    ) -> Result<Self> {
        settings.validate()?;
        let dt = system.dt;
        let keep = TickRecord::recorded_by(a1);
        let mut checks = Checks {
            finite: [0; N_FIELDS],
            no_inf: Vec::new(),
        };
        for i in keep {
            let name = TickRecord::NAMES[i];
            if READINGS.contains(&name) {
                continue;
            }
            if NAN_BY_DESIGN.contains(&name) {
                checks.no_inf.push(i);
            } else {
                checks.finite[i] = !(1 << 63);
            }
        }
        let truth = |d: &crate::sim::device::DeviceSettings| [d.m, d.v_v, d.v_c];
        let h = rint(OSC_WINDOW / (2.0 * dt)) as u64;
        // Room for the network's age: 1 s of ticks and the forward link's outages, more
        // only while no packet arrives for longer.
        let outages: f64 = system.forward.outages.iter().map(|(a, b)| b - a).sum();
        let history = ((1.0 + outages) / dt).min(f64::from(1u32 << 20)) as usize;
        Ok(Self {
            n,
            k: 0,
            dt,
            duration: system.duration,
            a1,
            settings: *settings,
            truths: [
                truth(&system.master_device),
                truth(&system.slave_device),
                truth(&system.slave_device),
            ],
            limits: (
                system.master_device.torque_limit,
                system.slave_device.torque_limit,
            ),
            checks,
            finite: true,
            history: History::new(history),
            keep_all: false,
            lost: false,
            last_age: f64::NAN,
            pos: Sum::default(),
            pos_free: Sum::default(),
            pos_contact: Sum::default(),
            force: Sum::default(),
            t_e_contact: Sum::default(),
            drag: Sum::default(),
            t_h_est: Sum::default(),
            t_e_est: Sum::default(),
            tau: Sum::default(),
            rtt: Sum::default(),
            tau_abs: Sum::default(),
            params: [f64::NAN; 9],
            effort: (Sum::default(), Sum::default()),
            chatter: (Sum::default(), Sum::default()),
            prev_torque: (f64::NAN, f64::NAN),
            max_abs: f64::NEG_INFINITY,
            any_nan_q: false,
            any_nan_intent: false,
            range_intent: (f64::INFINITY, f64::NEG_INFINITY),
            range_q: (f64::INFINITY, f64::NEG_INFINITY),
            osc: (Oscillation::new(h, n), Oscillation::new(h, n)),
            saturated: 0,
            pe: [
                Excitation::new(system.master.ieaob.eps, 1.0, dt, n, settings),
                Excitation::new(system.slave.ieaob.eps, -1.0, dt, n, settings),
                Excitation::new(system.master.ieaob_v.eps, -1.0, dt, n, settings),
            ],
        })
    }

    /// Keep the whole history of the master's position and the operator's torque (`n`
    /// ticks), not only what a held packet can still refer to: for a log read back, whose
    /// packet ages may be anything (a run built by hand), not those of a simulation.
    /// Call before the first [`Scorer::push`].
    pub fn keep_all_history(&mut self) {
        self.keep_all = true;
        self.history = History::new(usize::try_from(self.n).unwrap_or(usize::MAX).min(1 << 24));
    }

    /// Score the next tick's record; `faulted` once a controller fault holds the system
    /// (from the fault's own tick on: the ticks are scored with the last packet age
    /// defined before it). Allocates nothing, except to grow the history while no packet
    /// has arrived for longer than it holds.
    pub fn push(&mut self, r: &TickRecord, faulted: bool) {
        let k = self.k;
        self.k += 1;
        let n = self.n;

        // finite
        if self.finite && self.checks.any_bad(&r.values()) {
            self.finite = false;
        }

        // tracking against the master as the slave held it
        self.history.push((r.q_m, r.t_h));
        let age = if faulted {
            self.last_age
        } else {
            if r.t1_eff.is_finite() {
                self.last_age = r.t1_eff;
            }
            r.t1_eff
        };
        let dt = self.dt;
        let ok_age = age.is_finite() && age >= 0.0 && age < (n as f64 + 1.0) * dt;
        let src = if ok_age {
            let d = rint(age / dt) as u64;
            k.checked_sub(d)
        } else {
            None
        };
        if let Some(src) = src {
            if let Some((q_m_d, t_h_d)) = self.history.get(src) {
                let e_s = r.q_s - q_m_d;
                self.pos.add(e_s * e_s);
                if r.contact > 0.5 {
                    self.pos_contact.add(e_s * e_s);
                    let e_f = t_h_d - r.t_e;
                    self.force.add(e_f * e_f);
                    self.t_e_contact.add(r.t_e * r.t_e);
                } else {
                    self.pos_free.add(e_s * e_s);
                    self.drag.add(r.t_h * r.t_h);
                }
            } else {
                // A packet older than one held before: cannot happen in a simulated run
                // (a receiver keeps the freshest), and leaves the tracking scores NaN.
                self.lost = true;
            }
            if !self.keep_all {
                // No later tick refers further back than this one.
                self.history.keep_from(src);
            }
        } else if faulted && !age.is_finite() && !self.keep_all {
            // Held without an age: no later tick is defined.
            self.history.keep_from(k + 1);
        }

        // estimates
        let e = r.t_h_hat - r.t_h;
        self.t_h_est.add(e * e);
        let e = r.t_e_hat - r.t_e;
        self.t_e_est.add(e * e);
        if self.a1 {
            if k >= n / 2 && r.rtt_eff.is_finite() && !r.tau_hat.is_nan() {
                self.tau.add(r.tau_hat);
                self.rtt.add(r.rtt_eff);
                self.tau_abs.add((r.tau_hat - r.rtt_eff).abs());
            }
            self.params = [
                r.m_hat_m, r.vv_hat_m, r.vc_hat_m, r.m_hat_s, r.vv_hat_s, r.vc_hat_s, r.m_hat_v,
                r.vv_hat_v, r.vc_hat_v,
            ];
            self.pe[0].push(k, r.m_hat_m, r.qdd_hat_m, r.qd_m_hat);
            self.pe[1].push(k, r.m_hat_s, r.qdd_hat_s, r.qd_s_hat);
            self.pe[2].push(k, r.m_hat_v, r.qdd_hat_v, r.qd_hat_v);
        }

        // effort, chattering
        self.effort.0.add(r.t_m * r.t_m);
        self.effort.1.add(r.t_s * r.t_s);
        if k > 0 {
            self.chatter.0.add((r.t_m - self.prev_torque.0).abs());
            self.chatter.1.add((r.t_s - self.prev_torque.1).abs());
        }
        self.prev_torque = (r.t_m, r.t_s);

        // stability
        for q in [r.q_m, r.q_s] {
            if q.is_nan() {
                self.any_nan_q = true;
            } else {
                self.max_abs = self.max_abs.max(q.abs());
                self.range_q = (self.range_q.0.min(q), self.range_q.1.max(q));
            }
        }
        if r.q_intent.is_nan() {
            self.any_nan_intent = true;
        } else {
            self.range_intent = (
                self.range_intent.0.min(r.q_intent),
                self.range_intent.1.max(r.q_intent),
            );
        }
        self.osc.0.push(k, r.q_m);
        self.osc.1.push(k, r.q_s);
        // At or beyond the limit, or not a number: `!(|T| < limit)`.
        let below = |t: f64, limit: f64| t.abs() < limit;
        if !below(r.t_m_cmd, self.limits.0) || !below(r.t_s_cmd, self.limits.1) {
            self.saturated += 1;
        }
    }

    /// The scores of the ticks pushed (the whole run's once every tick is in).
    pub fn finish(&self) -> Scores {
        let tracked = |x: f64| if self.lost { f64::NAN } else { x };
        let f = tracked(self.force.rms());
        let te = self.t_e_contact.rms();
        let (tau_bias, tau_abs_err_mean) = if self.tau.n == 0 {
            (f64::NAN, f64::NAN)
        } else {
            (self.tau.mean() - self.rtt.mean(), self.tau_abs.mean())
        };
        let rel = |side: usize| -> [f64; 3] {
            let mut out = [f64::NAN; 3];
            for (i, o) in out.iter_mut().enumerate() {
                let truth = self.truths[side][i];
                if self.k > 0 && truth != 0.0 {
                    *o = (self.params[3 * side + i] - truth).abs() / truth.abs();
                }
            }
            out
        };
        let effort_m = self.effort.0.value() * self.dt;
        let effort_s = self.effort.1.value() * self.dt;
        let chattering_m = self.chatter.0.value() / self.duration;
        let chattering_s = self.chatter.1.value() / self.duration;
        let max_abs_q = if self.any_nan_q || self.k == 0 {
            f64::NAN
        } else {
            self.max_abs
        };
        let excursion = if self.any_nan_q || self.any_nan_intent || self.k == 0 {
            f64::NAN
        } else {
            let (lo, hi) = self.range_intent;
            0.0_f64.max(self.range_q.1 - hi).max(lo - self.range_q.0)
        };
        let osc = (self.osc.0.sq.rms(), self.osc.1.sq.rms());
        let osc_rms = if osc.0.is_nan() || osc.1.is_nan() {
            f64::NAN
        } else {
            osc.0.max(osc.1)
        };
        let stable =
            self.finite && excursion < MAX_EXCURSION && osc_rms < self.settings.osc_threshold;
        let saturation = if self.k == 0 {
            f64::NAN
        } else {
            self.saturated as f64 / self.k as f64
        };
        let admissible = stable && saturation <= MAX_SATURATION;
        let (pos_rmse_free, drag_free) = (tracked(self.pos_free.rms()), tracked(self.drag.rms()));
        let terms = [
            pos_rmse_free / BENCHMARK_SCALES[0],
            f / BENCHMARK_SCALES[1],
            drag_free / BENCHMARK_SCALES[2],
        ];
        let benchmark_score = if !admissible || terms.iter().any(|x| x.is_nan()) {
            f64::INFINITY
        } else {
            terms[0] + terms[1] + terms[2]
        };
        let mut by_obs = [f64::NAN; 3];
        let mut frac = [f64::NAN; 3];
        if self.a1 {
            for (i, p) in self.pe.iter().enumerate() {
                (by_obs[i], frac[i]) = p.result();
            }
        }
        let pe_min_eig = if by_obs.iter().any(|v| v.is_nan()) {
            f64::NAN
        } else {
            by_obs[0].min(by_obs[1]).min(by_obs[2])
        };
        Scores {
            pos_rmse: tracked(self.pos.rms()),
            pos_rmse_free,
            pos_rmse_contact: tracked(self.pos_contact.rms()),
            force_rmse_contact: f,
            force_rmse_contact_rel: if te > 0.0 { f / te } else { f64::NAN },
            drag_free,
            t_h_est_rmse: self.t_h_est.rms(),
            t_e_est_rmse: self.t_e_est.rms(),
            tau_bias,
            tau_abs_err_mean,
            master_param_rel_err: rel(0),
            slave_param_rel_err: rel(1),
            vim_param_rel_err: rel(2),
            effort_m,
            effort_s,
            effort: effort_m + effort_s,
            chattering_m,
            chattering_s,
            chattering: chattering_m + chattering_s,
            max_abs_q,
            excursion,
            osc_rms,
            finite: self.finite,
            stable,
            saturation,
            admissible,
            benchmark_score,
            pe_min_eig_by_observer: by_obs,
            pe_excited_fraction: frac,
            pe_min_eig,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::scenarios::paper_tuned;
    use crate::sim::system::{run_with, RunOptions};

    /// Every field of every kind against every kind of value: `any_bad` is the plain test
    /// (`!finite` for the must-be-finite fields, `±∞` for the NaN-by-design ones, the
    /// readings ignored), for A1's fields and a comparison controller's.
    #[test]
    fn the_finite_check_flags_exactly_the_bad_values() {
        let specials = [
            0.0,
            -0.0,
            1.5,
            -f64::MAX,
            f64::MIN_POSITIVE / 4.0,
            f64::NAN,
            -f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ];
        let s = paper_tuned(0);
        for a1 in [true, false] {
            let sc = Scorer::new(&s, &ScoreSettings::default(), a1).unwrap();
            let kept = TickRecord::recorded_by(a1);
            for i in 0..N_FIELDS {
                let name = TickRecord::NAMES[i];
                for &x in &specials {
                    let mut values = [1.0; N_FIELDS];
                    values[i] = x;
                    let want = kept.contains(&i)
                        && !READINGS.contains(&name)
                        && if NAN_BY_DESIGN.contains(&name) {
                            x.is_infinite()
                        } else {
                            !x.is_finite()
                        };
                    assert_eq!(sc.checks.any_bad(&values), want, "{name} = {x} (a1 {a1})");
                }
            }
        }
    }

    #[test]
    fn the_named_columns_are_columns() {
        for name in NAN_BY_DESIGN.iter().chain(READINGS) {
            assert!(TickRecord::NAMES.contains(name), "{name}");
        }
    }

    #[test]
    fn the_history_keeps_every_tick_still_referred_to_in_order() {
        let mut h = History::new(16);
        for k in 0..100u64 {
            h.push((k as f64, -(k as f64)));
            if k >= 40 {
                h.keep_from(k - 40);
            }
        }
        // Grown past its 16 and trimmed to the 41 ticks 59..=99.
        assert_eq!((h.start, h.len), (59, 41));
        assert_eq!(h.get(58), None);
        for k in 59..100u64 {
            assert_eq!(h.get(k), Some((k as f64, -(k as f64))));
        }
        assert_eq!(h.get(100), None);
    }

    #[test]
    fn the_moving_average_is_numpys() {
        // Against the direct formula on a signal with a jump: the same cumulative sum.
        let n = 1000u64;
        let h = 7u64;
        let x: Vec<f64> = (0..n)
            .map(|k| (k as f64 * 0.37).sin() + if k > 600 { 3.0 } else { 0.0 })
            .collect();
        let mut o = Oscillation::new(h, n);
        for (k, &v) in x.iter().enumerate() {
            o.push(k as u64, v);
        }
        let mut c = vec![0.0];
        for &v in &x {
            c.push(c.last().unwrap() + v);
        }
        let mut sq = 0.0;
        let mut count = 0;
        for k in (n / 2).max(h)..n - h {
            let k = k as usize;
            let mean = (c[k + h as usize + 1] - c[k - h as usize]) / (2 * h + 1) as f64;
            sq += (x[k] - mean).powi(2);
            count += 1;
        }
        assert_eq!(o.sq.n, count);
        let direct = (sq / count as f64).sqrt();
        assert!(
            (o.sq.rms() - direct).abs() <= 1e-14 * direct,
            "{}",
            o.sq.rms()
        );
        // A run too short for one window scores NaN.
        let mut short = Oscillation::new(h, 2 * h);
        for k in 0..2 * h {
            short.push(k, 1.0);
        }
        assert!(short.sq.rms().is_nan());
    }

    #[test]
    fn each_window_is_the_direct_sum_of_its_rows() {
        // Windows of 10 ticks every 4 (two whole hops and 2 ticks of a third), and every
        // 10, every 3 and every 25 (longer hops than the window).
        let dt = 0.01;
        let n = 103u64;
        let row = |k: u64| {
            let t = k as f64 * dt;
            (1.0 + 0.5 * t.sin(), (3.0 * t).cos(), 0.2 * (2.0 * t).sin())
        };
        for hop in [0.04, 0.1, 0.03, 0.25] {
            let s = ScoreSettings {
                pe_window: 0.1,
                pe_hop: hop,
                ..ScoreSettings::default()
            };
            let mut e = Excitation::new(0.05, -1.0, dt, n, &s);
            for k in 0..n {
                let (m, a, v) = row(k);
                e.push(k, m, a, v);
            }
            let (w, hp) = (10u64, (hop / dt).round() as u64);
            let mut smallest = f64::INFINITY;
            let mut windows = 0;
            let mut start = 0;
            while start + w <= n {
                let mut g = Matrix4::<f64>::zeros();
                for k in start..start + w {
                    let (m, a, v) = row(k);
                    let f =
                        nalgebra::Vector4::new(-a / m, -v / m, -(v / 0.05).tanh() / m, -1.0 / m);
                    g += f * f.transpose() * dt;
                }
                smallest = smallest.min(nalgebra::SymmetricEigen::new(g).eigenvalues.min());
                windows += 1;
                start += hp;
            }
            assert_eq!(e.windows, windows, "hop {hop}");
            let (got, _) = e.result();
            assert!(
                (got - smallest.max(0.0)).abs() <= 1e-12 * (1.0 + smallest.abs()),
                "hop {hop}: {got} {smallest}"
            );
        }
    }

    #[test]
    fn a_run_without_its_log_scores_as_one_with_it() {
        let mut s = paper_tuned(3);
        s.duration = 3.0;
        let opts = |record| RunOptions {
            record,
            scores: Some(ScoreSettings::default()),
        };
        let with = run_with(&s, &opts(true), &mut crate::sim::stop::never).unwrap();
        let without = run_with(&s, &opts(false), &mut crate::sim::stop::never).unwrap();
        assert!(without.names.is_empty() && without.columns.is_empty());
        assert_eq!(with.columns[0].len(), 3000);
        let (a, b) = (with.scores.unwrap(), without.scores.unwrap());
        // Bit for bit (NaN aside).
        assert_eq!(format!("{a:?}"), format!("{b:?}"));
        assert!(a.finite && a.stable && a.pos_rmse > 0.0 && a.pos_rmse < 0.05);
        // Bad settings are a config error naming them.
        let bad = RunOptions {
            record: false,
            scores: Some(ScoreSettings {
                pe_hop: 0.0,
                ..ScoreSettings::default()
            }),
        };
        match run_with(&s, &bad, &mut crate::sim::stop::never) {
            Err(crate::Error::Config { field, .. }) => assert_eq!(field, "pe_hop"),
            other => panic!("{:?}", other.map(|_| ())),
        }
    }
}

#[cfg(test)]
mod timing {
    use super::*;
    use crate::sim::scenarios::paper_tuned;
    use crate::sim::system::System;

    #[test]
    #[ignore]
    fn time_the_scorer() {
        let s = paper_tuned(0);
        let mut sys = System::new(&s).unwrap();
        let recs: Vec<_> = (0..sys.ticks()).map(|_| sys.tick().unwrap()).collect();
        for _ in 0..3 {
            let t = std::time::Instant::now();
            let mut sc = Scorer::new(&s, &ScoreSettings::default(), true).unwrap();
            for r in &recs {
                sc.push(r, false);
            }
            let out = sc.finish();
            eprintln!("{:?} per run ({})", t.elapsed(), out.pos_rmse);
        }
        let t = std::time::Instant::now();
        let mut sys = System::new(&s).unwrap();
        for _ in 0..sys.ticks() {
            std::hint::black_box(sys.tick().unwrap());
        }
        eprintln!("{:?} bare run", t.elapsed());
    }
}
