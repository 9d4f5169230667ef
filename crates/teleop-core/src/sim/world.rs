//! The world around the devices: the operator holding the master and the wall the slave
//! touches.
//!
//! The operator is an impedance (a spring `k_h` and a damper `b_h`) pulling the master
//! towards an intended motion ([`Intent`]); the wall is a unilateral spring–damper that
//! pushes the slave back when it goes past `position` and never pulls it.

use crate::validate::{self, join};
use crate::{Error, Result};

/// The motion the operator intends, rad, as a function of time.
#[derive(Debug, Clone, PartialEq)]
pub enum Intent {
    /// `offset + amplitude·sin(2π t / period + phase)`.
    Sine {
        /// Amplitude, rad (finite).
        amplitude: f64,
        /// Period, s (finite, `> 0`).
        period: f64,
        /// Phase, rad (finite).
        phase: f64,
        /// Offset, rad (finite).
        offset: f64,
    },
    /// Rest-to-rest smoothstep moves between waypoints: `positions[0]` before
    /// `times[0]`, the last position after the last time, and between consecutive
    /// waypoints `p0 + (p1 − p0)(3s² − 2s³)`, `s = (t − t0)/(t1 − t0)` (C¹: the velocity
    /// is continuous and zero at every waypoint).
    Waypoints {
        /// Times, s (finite, strictly increasing, at least one).
        times: Vec<f64>,
        /// Positions, rad (finite, as many as `times`).
        positions: Vec<f64>,
    },
    /// A recorded motion sampled every `dt` from `t = 0`: linear interpolation, the ends
    /// held; the velocity is the slope of the current segment (0 outside).
    Trace {
        /// Sample period, s (finite, `> 0`).
        dt: f64,
        /// Positions, rad (finite, at least one).
        positions: Vec<f64>,
    },
}

/// `values` is non-empty and finite; the errors name `field` or `field[i]`.
fn finite_list(field: &str, values: &[f64]) -> Result<()> {
    if values.is_empty() {
        return Err(Error::config(field, "0 values", "must not be empty"));
    }
    validate::finite_each(field, values)
}

impl Intent {
    /// The intent of the `paper` scenario: three rest-to-rest pushes from 0 to 0.45 rad and
    /// back in 18 s, above the 0.25 rad wall during about [1.45, 4.15], [6.15, 10.95] and
    /// [12.8, 16.5] s (the contact windows of the paper's Fig. 4).
    pub fn fig4() -> Self {
        Intent::Waypoints {
            times: vec![
                0.0, 0.65, 2.15, 3.6, 4.8, 5.4, 6.8, 10.4, 11.6, 12.0, 13.4, 15.9, 17.1, 18.0,
            ],
            positions: vec![
                0.0, 0.0, 0.45, 0.45, 0.0, 0.0, 0.45, 0.45, 0.0, 0.0, 0.45, 0.45, 0.0, 0.0,
            ],
        }
    }

    /// The intended position at time `t`, rad (`NaN` for an empty, invalid intent).
    pub fn position(&self, t: f64) -> f64 {
        match self {
            Intent::Sine {
                amplitude,
                period,
                phase,
                offset,
            } => offset + amplitude * (core::f64::consts::TAU * t / period + phase).sin(),
            Intent::Waypoints { times, positions } => waypoint_state(times, positions, t).0,
            Intent::Trace { dt, positions } => match trace_segment(*dt, positions.len(), t) {
                TraceAt::Empty => f64::NAN,
                TraceAt::First => positions.first().copied().unwrap_or(f64::NAN),
                TraceAt::Last => positions.last().copied().unwrap_or(f64::NAN),
                TraceAt::Inside(i, s) => match (positions.get(i), positions.get(i + 1)) {
                    (Some(&p0), Some(&p1)) => p0 + (p1 - p0) * s,
                    _ => f64::NAN,
                },
            },
        }
    }

    /// `(position, velocity)` at `t`, as [`Intent::position`] and [`Intent::velocity`] with
    /// one search of the waypoints (the operator evaluates both at every substep).
    pub fn state(&self, t: f64) -> (f64, f64) {
        self.state_near(t, &mut 0)
    }

    /// [`Intent::state`], the waypoints searched from the segment `*hint` on, which is left
    /// at the segment `t` fell in: for times that move forward a little at a time, as a
    /// run's substeps do, one or two comparisons instead of a binary search. The segment
    /// is the same whatever the hint (the times increase strictly), and so are the values.
    pub fn state_near(&self, t: f64, hint: &mut usize) -> (f64, f64) {
        match self {
            Intent::Waypoints { times, positions } => {
                waypoint_at(times, positions, t, waypoint_segment_near(times, t, hint))
            }
            _ => (self.position(t), self.velocity(t)),
        }
    }

    /// The intended velocity at time `t`, rad/s (analytic; `0` where the position is held).
    pub fn velocity(&self, t: f64) -> f64 {
        match self {
            Intent::Sine {
                amplitude,
                period,
                phase,
                ..
            } => {
                let w = core::f64::consts::TAU / period;
                amplitude * w * (w * t + phase).cos()
            }
            Intent::Waypoints { times, positions } => waypoint_state(times, positions, t).1,
            Intent::Trace { dt, positions } => match trace_segment(*dt, positions.len(), t) {
                TraceAt::Empty => f64::NAN,
                TraceAt::First | TraceAt::Last => 0.0,
                TraceAt::Inside(i, _) => match (positions.get(i), positions.get(i + 1)) {
                    (Some(&p0), Some(&p1)) => (p1 - p0) / dt,
                    _ => f64::NAN,
                },
            },
        }
    }

    /// Checks the intent; errors name the field under `prefix` (e.g.
    /// `"{prefix}.times[3]"`, `"{prefix}.period"`).
    pub fn validate(&self, prefix: &str) -> Result<()> {
        match self {
            Intent::Sine {
                amplitude,
                period,
                phase,
                offset,
            } => {
                validate::finite(&join(prefix, "amplitude"), *amplitude)?;
                validate::positive(&join(prefix, "period"), *period)?;
                validate::finite(&join(prefix, "phase"), *phase)?;
                validate::finite(&join(prefix, "offset"), *offset)
            }
            Intent::Waypoints { times, positions } => {
                let tf = join(prefix, "times");
                finite_list(&tf, times)?;
                if positions.len() != times.len() {
                    return Err(Error::config(
                        join(prefix, "positions"),
                        format!("{} values", positions.len()),
                        format!("must have as many values as {tf} ({})", times.len()),
                    ));
                }
                validate::increasing(&tf, times)?;
                finite_list(&join(prefix, "positions"), positions)
            }
            Intent::Trace { dt, positions } => {
                validate::positive(&join(prefix, "dt"), *dt)?;
                finite_list(&join(prefix, "positions"), positions)
            }
        }
    }
}

/// `(position, velocity)` of rest-to-rest moves through `(times, positions)` at `t`: a
/// smoothstep between neighbouring waypoints, held before the first and after the last
/// (`NaN` for an empty, invalid intent).
fn waypoint_state(times: &[f64], positions: &[f64], t: f64) -> (f64, f64) {
    waypoint_at(times, positions, t, waypoint_segment(times, t))
}

fn waypoint_at(times: &[f64], positions: &[f64], t: f64, segment: Segment) -> (f64, f64) {
    match segment {
        Segment::Before => (positions.first().copied().unwrap_or(f64::NAN), 0.0),
        Segment::After => (positions.last().copied().unwrap_or(f64::NAN), 0.0),
        Segment::Inside(i) => {
            let (Some(&t0), Some(&t1), Some(&p0), Some(&p1)) = (
                times.get(i),
                times.get(i + 1),
                positions.get(i),
                positions.get(i + 1),
            ) else {
                return (f64::NAN, f64::NAN);
            };
            let s = (t - t0) / (t1 - t0);
            (
                p0 + (p1 - p0) * s * s * (3.0 - 2.0 * s),
                (p1 - p0) * 6.0 * s * (1.0 - s) / (t1 - t0),
            )
        }
    }
}

/// Where `t` falls among waypoint times.
enum Segment {
    Before,
    After,
    /// Between `times[i]` and `times[i + 1]`.
    Inside(usize),
}

fn waypoint_segment(times: &[f64], t: f64) -> Segment {
    match (times.first(), times.last()) {
        (Some(&first), Some(&last)) => {
            if t.is_nan() || t <= first {
                Segment::Before
            } else if t >= last {
                Segment::After
            } else {
                // First index with times[i] > t, ≥ 1 since times[0] < t.
                let j = times.partition_point(|&x| x <= t);
                Segment::Inside(j.saturating_sub(1))
            }
        }
        _ => Segment::Before,
    }
}

/// [`waypoint_segment`], trying the segment `*hint` and the next before a binary search,
/// and leaving in `*hint` the segment found.
fn waypoint_segment_near(times: &[f64], t: f64, hint: &mut usize) -> Segment {
    let first = times.first().copied().unwrap_or(f64::NAN);
    for j in [*hint, hint.saturating_add(1)] {
        if let (Some(&a), Some(&b)) = (times.get(j), times.get(j.saturating_add(1))) {
            // Then `times[0] < t < times[last]`, as `waypoint_segment` has for `Inside`.
            if first < t && a <= t && t < b {
                *hint = j;
                return Segment::Inside(j);
            }
        }
    }
    let segment = waypoint_segment(times, t);
    if let Segment::Inside(j) = segment {
        *hint = j;
    }
    segment
}

/// Where `t` falls in a trace of `n` samples every `dt`.
enum TraceAt {
    Empty,
    First,
    Last,
    /// In segment `i` at fraction `s ∈ [0, 1)`.
    Inside(usize, f64),
}

fn trace_segment(dt: f64, n: usize, t: f64) -> TraceAt {
    if n == 0 {
        return TraceAt::Empty;
    }
    if t.is_nan() || t <= 0.0 || n == 1 {
        return TraceAt::First;
    }
    let x = t / dt;
    let last = (n - 1) as f64;
    if x.is_nan() || x >= last {
        return TraceAt::Last;
    }
    let i = x.floor();
    TraceAt::Inside(i as usize, x - i)
}

/// The operator: an impedance pulling the master towards the intended motion,
/// `T_h = k_h (q_i(t) − q) + b_h (q̇_i(t) − q̇)`, until the hand lets go at `release_at`
/// (then `T_h = 0`: hands off).
#[derive(Debug, Clone, PartialEq)]
pub struct Operator {
    /// Stiffness of the hand, N·m/rad (finite, `≥ 0`).
    pub k_h: f64,
    /// Damping of the hand, N·m·s/rad (finite, `≥ 0`).
    pub b_h: f64,
    /// The intended motion.
    pub intent: Intent,
    /// When the hand lets go of the master, s (finite, `≥ 0`); `None`: never.
    pub release_at: Option<f64>,
}

impl Operator {
    /// The torque the hand applies to the master at time `t` and state `(q, q̇)`, N·m:
    /// zero from `release_at` on.
    pub fn torque(&self, t: f64, q: f64, qd: f64) -> f64 {
        self.torque_near(t, q, qd, &mut 0)
    }

    /// [`Operator::torque`], the intent evaluated by [`Intent::state_near`] with `hint`.
    pub fn torque_near(&self, t: f64, q: f64, qd: f64, hint: &mut usize) -> f64 {
        if self.release_at.is_some_and(|r| t >= r) {
            return 0.0;
        }
        let (q_i, qd_i) = self.intent.state_near(t, hint);
        self.k_h * (q_i - q) + self.b_h * (qd_i - qd)
    }

    /// Checks the settings; errors name `"{prefix}.k_h"`, `"{prefix}.b_h"`,
    /// `"{prefix}.release_at"` or `"{prefix}.intent.…"`.
    pub fn validate(&self, prefix: &str) -> Result<()> {
        validate::nonnegative(&join(prefix, "k_h"), self.k_h)?;
        validate::nonnegative(&join(prefix, "b_h"), self.b_h)?;
        if let Some(r) = self.release_at {
            validate::nonnegative(&join(prefix, "release_at"), r)?;
        }
        self.intent.validate(&join(prefix, "intent"))
    }
}

/// A unilateral wall at `position`: when `q > position`,
/// `T_e = max(0, k_e (q − position) + b_e q̇)`, else 0. It pushes back, never pulls (the
/// damper cannot hold a slave that leaves fast).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields)
)]
pub struct Wall {
    /// Where contact starts, rad (finite).
    pub position: f64,
    /// Stiffness, N·m/rad (finite, `≥ 0`).
    pub k_e: f64,
    /// Damping, N·m·s/rad (finite, `≥ 0`).
    pub b_e: f64,
}

impl Wall {
    /// The torque the wall exerts on the slave, N·m (`≥ 0`; it enters (37) as `−T_e`).
    pub fn torque(&self, q: f64, qd: f64) -> f64 {
        if self.in_contact(q) {
            let f = self.k_e * (q - self.position) + self.b_e * qd;
            if f > 0.0 {
                f
            } else {
                0.0
            }
        } else {
            0.0
        }
    }

    /// Whether the slave at `q` is in contact (`q > position`).
    pub fn in_contact(&self, q: f64) -> bool {
        q > self.position
    }

    /// Checks the settings; errors name `"{prefix}.position"`, `"{prefix}.k_e"`,
    /// `"{prefix}.b_e"`.
    pub fn validate(&self, prefix: &str) -> Result<()> {
        validate::finite(&join(prefix, "position"), self.position)?;
        validate::nonnegative(&join(prefix, "k_e"), self.k_e)?;
        validate::nonnegative(&join(prefix, "b_e"), self.b_e)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::field_of;

    /// The central difference of the position and the analytic velocity agree.
    fn check_velocity(intent: &Intent, t0: f64, t1: f64, tol: f64) {
        let h = 1e-6;
        let n = 4000;
        for k in 0..=n {
            let t = t0 + (t1 - t0) * k as f64 / n as f64;
            let fd = (intent.position(t + h) - intent.position(t - h)) / (2.0 * h);
            let v = intent.velocity(t);
            assert!((fd - v).abs() < tol, "t {t}: fd {fd} vs {v}");
        }
    }

    #[test]
    fn smoothstep_velocity_is_the_derivative_of_position() {
        let w = Intent::Waypoints {
            times: vec![0.5, 1.0, 2.5, 3.0],
            positions: vec![0.1, -0.3, 0.4, 0.4],
        };
        assert!(w.validate("op.intent").is_ok());
        // At a waypoint the central difference straddles two parabolas: its error is
        // |a|·h/4 ≤ 2.4e-6 here (a = 6Δp/Δt²); elsewhere it is O(h²).
        check_velocity(&w, -1.0, 4.0, 1e-5);
        check_velocity(&Intent::fig4(), 0.0, 18.5, 1e-5);
        assert_eq!(w.position(0.0), 0.1);
        assert_eq!(w.position(1.0), -0.3);
        assert_eq!(w.position(10.0), 0.4);
        assert_eq!(w.velocity(1.0), 0.0);
        assert!((w.position(0.75) - (-0.1)).abs() < 1e-15);
        // Peak velocity at mid-segment: 1.5 Δp / Δt.
        assert!((w.velocity(0.75) - 1.5 * -0.4 / 0.5).abs() < 1e-12);

        let s = Intent::Sine {
            amplitude: 0.3,
            period: 2.0,
            phase: 0.4,
            offset: 0.1,
        };
        check_velocity(&s, 0.0, 5.0, 1e-6);
        assert!((s.position(0.0) - (0.1 + 0.3 * 0.4f64.sin())).abs() < 1e-15);

        let single = Intent::Waypoints {
            times: vec![1.0],
            positions: vec![0.2],
        };
        assert!(single.validate("x").is_ok());
        assert_eq!(single.position(-5.0), 0.2);
        assert_eq!(single.position(5.0), 0.2);
        assert_eq!(single.velocity(1.0), 0.0);
    }

    #[test]
    fn trace_interpolates_linearly_and_holds_the_ends() {
        let tr = Intent::Trace {
            dt: 0.1,
            positions: vec![0.0, 0.2, 0.1],
        };
        assert!(tr.validate("x").is_ok());
        assert_eq!(tr.position(-1.0), 0.0);
        assert!((tr.position(0.05) - 0.1).abs() < 1e-12);
        assert!((tr.position(0.15) - 0.15).abs() < 1e-12);
        assert_eq!(tr.position(0.2), 0.1);
        assert_eq!(tr.position(7.0), 0.1);
        assert!((tr.velocity(0.05) - 2.0).abs() < 1e-12);
        assert!((tr.velocity(0.15) + 1.0).abs() < 1e-12);
        assert_eq!(tr.velocity(0.3), 0.0);
        assert_eq!(tr.velocity(-0.3), 0.0);
    }

    #[test]
    fn validation_names_the_field() {
        let wp = |times: Vec<f64>, positions: Vec<f64>| {
            field_of(Intent::Waypoints { times, positions }.validate("operator.intent"))
        };
        assert_eq!(wp(vec![], vec![]), "operator.intent.times");
        assert_eq!(wp(vec![0.0, 1.0], vec![0.0]), "operator.intent.positions");
        assert_eq!(
            wp(vec![0.0, 1.0, 1.0], vec![0.0; 3]),
            "operator.intent.times[2]"
        );
        assert_eq!(
            wp(vec![0.0, 2.0, 1.0], vec![0.0; 3]),
            "operator.intent.times[2]"
        );
        assert_eq!(
            wp(vec![0.0, f64::NAN], vec![0.0; 2]),
            "operator.intent.times[1]"
        );
        assert_eq!(
            wp(vec![0.0, 1.0], vec![0.0, f64::INFINITY]),
            "operator.intent.positions[1]"
        );
        assert!(Intent::fig4().validate("operator.intent").is_ok());
        let sine = |period| Intent::Sine {
            amplitude: 0.1,
            period,
            phase: 0.0,
            offset: 0.0,
        };
        assert_eq!(field_of(sine(0.0).validate("i")), "i.period");
        assert_eq!(
            field_of(
                Intent::Trace {
                    dt: 0.1,
                    positions: vec![]
                }
                .validate("i")
            ),
            "i.positions"
        );
        assert_eq!(
            field_of(
                Intent::Trace {
                    dt: -0.1,
                    positions: vec![0.0]
                }
                .validate("i")
            ),
            "i.dt"
        );
        let op = Operator {
            k_h: 0.5,
            b_h: -0.02,
            intent: sine(1.0),
            release_at: None,
        };
        assert_eq!(field_of(op.validate("operator")), "operator.b_h");
        let op = Operator {
            k_h: 0.5,
            b_h: 0.02,
            intent: sine(-1.0),
            release_at: None,
        };
        assert_eq!(field_of(op.validate("operator")), "operator.intent.period");
        let op = Operator {
            k_h: 0.5,
            b_h: 0.02,
            intent: sine(1.0),
            release_at: Some(-1.0),
        };
        assert_eq!(field_of(op.validate("operator")), "operator.release_at");
        let wall = Wall {
            position: 0.25,
            k_e: -1.0,
            b_e: 0.0,
        };
        assert_eq!(field_of(wall.validate("wall")), "wall.k_e");
        let wall = Wall {
            position: f64::NAN,
            k_e: 1.0,
            b_e: 0.0,
        };
        assert_eq!(field_of(wall.validate("wall")), "wall.position");
    }

    #[test]
    fn invalid_intents_do_not_panic() {
        let empty = Intent::Waypoints {
            times: vec![],
            positions: vec![],
        };
        assert!(empty.position(1.0).is_nan());
        assert_eq!(empty.velocity(1.0), 0.0);
        let short = Intent::Waypoints {
            times: vec![0.0, 1.0, 2.0],
            positions: vec![0.0],
        };
        assert!(short.position(1.5).is_nan());
        assert!(Intent::Trace {
            dt: 0.1,
            positions: vec![]
        }
        .position(0.3)
        .is_nan());
    }

    #[test]
    fn operator_is_a_spring_damper_towards_the_intent() {
        let op = Operator {
            k_h: 0.5,
            b_h: 0.02,
            intent: Intent::Sine {
                amplitude: 0.45,
                period: 5.5,
                phase: 0.0,
                offset: 0.0,
            },
            release_at: None,
        };
        let t = 0.7;
        let want = 0.5 * (op.intent.position(t) - 0.1) + 0.02 * (op.intent.velocity(t) - 0.3);
        assert_eq!(op.torque(t, 0.1, 0.3), want);
        assert!(op.validate("operator").is_ok());
        // hands off: the same hand up to its release, nothing from it on
        let released = Operator {
            release_at: Some(t),
            ..op.clone()
        };
        assert_eq!(
            released.torque(t - 1e-3, 0.1, 0.3),
            op.torque(t - 1e-3, 0.1, 0.3)
        );
        assert_eq!(released.torque(t, 0.1, 0.3), 0.0);
        assert_eq!(released.torque(t + 5.0, 0.1, 0.3), 0.0);
        assert!(released.validate("operator").is_ok());
    }

    #[test]
    fn wall_pushes_but_never_pulls() {
        let wall = Wall {
            position: 0.25,
            k_e: 1.0,
            b_e: 0.05,
        };
        assert!(wall.validate("wall").is_ok());
        assert_eq!(wall.torque(0.2, 5.0), 0.0);
        assert_eq!(wall.torque(0.25, 5.0), 0.0);
        assert!(!wall.in_contact(0.25));
        assert!(wall.in_contact(0.2501));
        assert!((wall.torque(0.35, 0.0) - 0.1).abs() < 1e-15);
        assert!((wall.torque(0.35, 1.0) - 0.15).abs() < 1e-15);
        // Leaving fast: the damper would pull, the wall gives 0 instead.
        assert_eq!(wall.torque(0.26, -10.0), 0.0);
        for i in 0..200 {
            for j in 0..200 {
                let q = 0.2 + i as f64 * 1e-3;
                let qd = -20.0 + j as f64 * 0.2;
                assert!(wall.torque(q, qd) >= 0.0);
            }
        }
    }

    #[test]
    fn state_is_position_and_velocity() {
        let i = Intent::fig4();
        let mut t = -0.5;
        let mut hint = 0;
        while t < 19.0 {
            assert_eq!(i.state(t), (i.position(t), i.velocity(t)), "t {t}");
            assert_eq!(i.state_near(t, &mut hint), i.state(t), "t {t}");
            t += 0.0137;
        }
        // Any hint, backwards in time, exactly at the waypoints.
        for (k, &t) in [17.1, 0.65, 5.4, 18.0, 0.0, 12.0, 3.0, -1.0, f64::NAN]
            .iter()
            .enumerate()
        {
            for start in [0, 3, 12, 13, 40, usize::MAX] {
                let mut hint = start;
                let (a, b) = i.state_near(t, &mut hint);
                let (c, d) = i.state(t);
                assert_eq!(
                    (a.to_bits(), b.to_bits()),
                    (c.to_bits(), d.to_bits()),
                    "{k}"
                );
            }
        }
    }

    #[test]
    fn fig4_intent_crosses_the_wall_three_times() {
        let i = Intent::fig4();
        let above = |t: f64| i.position(t) > 0.25;
        let windows = [(1.5, 4.1), (6.3, 10.9), (12.8, 16.4)];
        let outside = [(0.0, 1.4), (4.3, 6.0), (11.1, 12.6), (16.6, 18.0)];
        let mut t = 0.0;
        let mut crossings = 0;
        let mut prev = above(0.0);
        while t <= 18.0 {
            let a = above(t);
            if a != prev {
                crossings += 1;
                println!("fig4 intent crosses 0.25 rad at {t:.3} s");
            }
            prev = a;
            if windows.iter().any(|&(lo, hi)| (lo..=hi).contains(&t)) {
                assert!(a, "t {t}");
            }
            if outside.iter().any(|&(lo, hi)| (lo..=hi).contains(&t)) {
                assert!(!a, "t {t}");
            }
            t += 1e-3;
        }
        assert_eq!(crossings, 6);
        assert_eq!(i.position(18.0), 0.0);
    }
}
