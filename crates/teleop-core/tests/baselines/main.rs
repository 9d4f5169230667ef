//! The comparison controllers (`control::baselines`) on the simulated system: their unit
//! tests, and closed loops of the real [`System`] built from a [`Scenario`] (the
//! `paper_tuned` preset with the controller, the delays, the wall and the intent a test
//! names), one module per baseline. The figures of `docs/baselines/*.md` come from the
//! ignored `figures_for_the_docs` tests:
//! `cargo test -p teleop-core --test baselines -- --ignored --nocapture`.

mod cdob;
mod rbfnn;
mod tdpa;
mod wave;

use teleop_core::control::packet::{FeedbackPacket, ForwardPacket};
use teleop_core::scenario::{Controller as Which, DelayKind, Intent, IntentKind, Scenario};
use teleop_core::sim::system::{System, TickRecord};
use teleop_core::{Error, Result};

/// The tick of every test here, s.
pub const DT: f64 = 1e-3;

/// A slave packet of tick `seq`, sent at `seq·DT`, with nothing in it (the default's
/// zeros). Tests set the values they send with `..feedback(seq)`.
pub fn feedback(seq: u64) -> FeedbackPacket {
    FeedbackPacket {
        seq,
        sent: seq as f64 * DT,
        ..FeedbackPacket::default()
    }
}

/// A master packet of tick `seq` with nothing in it (as [`feedback`]).
pub fn forward(seq: u64) -> ForwardPacket {
    ForwardPacket {
        seq,
        sent: seq as f64 * DT,
        ..ForwardPacket::default()
    }
}

/// The field a configuration error names.
pub fn field_of<T: core::fmt::Debug>(r: Result<T>) -> String {
    match r {
        Err(Error::Config { field, .. }) => field,
        other => panic!("expected a config error, got {other:?}"),
    }
}

/// The delay of each packet, both directions.
#[derive(Debug, Clone, Copy)]
pub enum Delay {
    /// This many seconds; 0 is the channel's minimum, one tick.
    Constant(f64),
    /// The paper's i.i.d. `U[0.04, 0.2]` s.
    Paper,
}

/// The channels of the docs' figures: no delay, and the paper's on seeds 0, 1, 2.
pub const FIGURE_DELAYS: [(&str, Delay, u64); 4] = [
    ("none", Delay::Constant(0.0), 0),
    ("U0", Delay::Paper, 0),
    ("U1", Delay::Paper, 1),
    ("U2", Delay::Paper, 2),
];

/// `paper_tuned(seed)` running `controller` over `delay`, for `seconds`.
pub fn scenario(controller: Which, delay: Delay, seconds: f64, seed: u64) -> Scenario {
    let mut s = Scenario::paper_tuned(seed);
    s.controller = controller;
    s.duration = seconds;
    for ch in [&mut s.forward, &mut s.feedback] {
        match delay {
            Delay::Constant(v) => {
                ch.delay.kind = DelayKind::Constant;
                ch.delay.value = v;
            }
            Delay::Paper => ch.delay.kind = DelayKind::Uniform,
        }
    }
    s
}

/// Rest-to-rest moves of the operator's intent through `(times, positions)`.
pub fn waypoints(times: &[f64], positions: &[f64]) -> Intent {
    Intent {
        kind: IntentKind::Waypoints,
        times: times.to_vec(),
        positions: positions.to_vec(),
        ..Intent::default()
    }
}

/// Push 0 → `peak` over [0.5, 2] s, hold to 4 s, back to 0 over [4, 5.5] s, rest to 6 s:
/// with `peak = 0.45` the intent is past the 0.25 rad wall for about 3 s.
pub fn push(peak: f64) -> Intent {
    waypoints(
        &[0.0, 0.5, 2.0, 4.0, 5.5, 6.0],
        &[0.0, 0.0, peak, peak, 0.0, 0.0],
    )
}

/// What a run recorded.
pub struct Run {
    /// One record a tick.
    pub recs: Vec<TickRecord>,
    /// The wall's position, rad.
    pub wall: f64,
    /// The system after the last tick.
    pub sys: System,
}

/// Run `s` on the real system, calling `each` after every tick.
pub fn run(s: &Scenario, mut each: impl FnMut(&System)) -> Run {
    let mut sys = System::new(&s.to_system().unwrap()).unwrap();
    let mut recs = Vec::with_capacity(sys.ticks() as usize);
    for _ in 0..sys.ticks() {
        recs.push(sys.tick().unwrap());
        each(&sys);
    }
    Run {
        recs,
        wall: s.wall.position,
        sys,
    }
}

/// A column of a run.
pub type Col = fn(&TickRecord) -> f64;

impl Run {
    /// The values of `f` over the run.
    pub fn col(&self, f: Col) -> Vec<f64> {
        self.recs.iter().map(f).collect()
    }

    /// The records with `a ≤ t < b`.
    pub fn window(&self, a: f64, b: f64) -> impl Iterator<Item = &TickRecord> {
        self.recs.iter().filter(move |r| r.t >= a && r.t < b)
    }

    /// Largest `|f|` over `[a, b)`.
    pub fn max_abs(&self, a: f64, b: f64, f: impl Fn(&TickRecord) -> f64) -> f64 {
        self.window(a, b).fold(0.0, |m, r| m.max(f(r).abs()))
    }

    /// Mean of `f` over `[a, b)`.
    pub fn mean(&self, a: f64, b: f64, f: impl Fn(&TickRecord) -> f64) -> f64 {
        let (s, n) = self
            .window(a, b)
            .fold((0.0, 0), |(s, n), r| (s + f(r), n + 1));
        s / f64::from(n)
    }

    /// Peak to peak of `f` over `[a, b)`.
    pub fn ptp(&self, a: f64, b: f64, f: Col) -> f64 {
        let (lo, hi) = self.window(a, b).fold((f64::MAX, f64::MIN), |(lo, hi), r| {
            (lo.min(f(r)), hi.max(f(r)))
        });
        hi - lo
    }

    /// RMS of `q_s − q_m` over the ticks the slave is off the wall, rad.
    pub fn rms_free(&self) -> f64 {
        let (mut s, mut n) = (0.0, 0u32);
        for r in self.recs.iter().filter(|r| r.q_s < self.wall) {
            s += (r.q_s - r.q_m).powi(2);
            n += 1;
        }
        (s / f64::from(n.max(1))).sqrt()
    }

    /// Largest slave position, rad.
    pub fn max_q_s(&self) -> f64 {
        self.recs
            .iter()
            .fold(f64::NEG_INFINITY, |m, r| m.max(r.q_s))
    }

    /// Largest `|q|` of either joint, rad.
    pub fn max_q(&self) -> f64 {
        self.recs
            .iter()
            .fold(0.0, |m: f64, r| m.max(r.q_m.abs()).max(r.q_s.abs()))
    }

    /// Share of the ticks with the slave in the wall.
    pub fn contact_fraction(&self) -> f64 {
        self.recs.iter().filter(|r| r.contact == 1.0).count() as f64 / self.recs.len() as f64
    }

    /// Mean of `f` over the ticks in contact.
    pub fn mean_in_contact(&self, f: Col) -> f64 {
        let (s, n) = self
            .recs
            .iter()
            .filter(|r| r.contact == 1.0)
            .fold((0.0, 0u32), |(s, n), r| (s + f(r), n + 1));
        s / f64::from(n.max(1))
    }

    /// The figures every closed loop reports: tracking in free motion, the slave's reach,
    /// contact, the forces in contact and the chattering of both torques.
    pub fn summary(&self) -> String {
        format!(
            "rms_free {:.4} max_q_s {:.4} contact {:.2} T_e {:.4} T_h {:.4} chat {:.2} {:.2}",
            self.rms_free(),
            self.max_q_s(),
            self.contact_fraction(),
            self.mean_in_contact(|r| r.t_e),
            self.mean_in_contact(|r| r.t_h),
            self.chattering(|r| r.t_m_cmd),
            self.chattering(|r| r.t_s_cmd),
        )
    }

    /// Total variation of `f` per second (DESIGN's chattering), N·m/s for a torque.
    pub fn chattering(&self, f: Col) -> f64 {
        let x = self.col(f);
        let dt = self.recs[1].t - self.recs[0].t;
        x.windows(2).map(|w| (w[1] - w[0]).abs()).sum::<f64>() / (x.len() as f64 * dt)
    }

    /// Share of the ticks in `[a, b)` with `f` at the 0.5 N·m limit.
    pub fn saturated(&self, a: f64, b: f64, f: Col) -> f64 {
        self.mean(a, b, |r| if f(r).abs() >= 0.5 { 1.0 } else { 0.0 })
    }

    /// The slave's motion over the last second, and its final offset from the master,
    /// rad.
    pub fn settled(&self) -> (f64, f64) {
        let n = self.recs.len();
        let last = &self.recs[n - 1000..];
        let (lo, hi) = last.iter().fold((f64::MAX, f64::MIN), |(lo, hi), r| {
            (lo.min(r.q_s), hi.max(r.q_s))
        });
        (hi - lo, self.recs[n - 1].q_s - self.recs[n - 1].q_m)
    }
}
