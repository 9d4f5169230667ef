//! A2, the CDOB (`control::baselines::cdob`): the filters and observers, the sides, and
//! closed loops on the Fig. 4 intent.

use std::collections::VecDeque;

use teleop_core::control::baselines::cdob::*;
use teleop_core::control::baselines::Common;
use teleop_core::control::friction;
use teleop_core::control::link::Controller;
use teleop_core::control::packet::{FeedbackPacket, ForwardPacket};
use teleop_core::error::Safety;
use teleop_core::scenario::{Controller as Which, Scenario};
use teleop_core::Error;

use crate::{feedback, field_of, forward, run, scenario, Delay, DT};

// --- pieces -------------------------------------------------------------------------

#[test]
fn low_pass_step_response_is_the_backward_euler_geometric_sequence() {
    let g = 25.0;
    let mut lp = LowPass::new(g, DT, 0.0).unwrap();
    for k in 1..=400 {
        let y = lp.step(1.0);
        let exact = 1.0 - (1.0 + g * DT).powi(-k);
        assert!((y - exact).abs() < 1e-14, "k {k}: {y} vs {exact}");
    }
    // 400 ticks = 10 time constants: within 5e-5 of the input.
    assert!((lp.value() - 1.0).abs() < 6e-5);
    assert_eq!(field_of(LowPass::new(0.0, DT, 0.0)), "g");
    assert_eq!(field_of(LowPass::new(1.0, f64::NAN, 0.0)), "dt");
    assert_eq!(field_of(LowPass::new(1.0, DT, f64::INFINITY)), "y0");
}

#[test]
fn pseudo_derivative_of_a_ramp_and_across_missing_readings() {
    let (g, r) = (200.0, 0.3);
    let mut pd = PseudoDerivative::new(g, DT).unwrap();
    let mut gapped = PseudoDerivative::new(g, DT).unwrap();
    let a = 1.0 + g * DT;
    for k in 0..50 {
        let y = r * k as f64 * DT;
        let (q, v) = pd.update(y);
        assert_eq!(q, y);
        // v_k = r (1 − (1 + g dt)^−k): the ramp's slope through the first-order lag.
        let exact = r * (1.0 - a.powi(-k));
        assert!((v - exact).abs() < 1e-13, "k {k}: {v} vs {exact}");
        // Readings 10, 11 and 12 missing: held, then the increment is spread.
        let yg = if (10..13).contains(&k) { f64::NAN } else { y };
        let (qg, vg) = gapped.update(yg);
        if (10..13).contains(&k) {
            assert_eq!(qg, r * 9.0 * DT);
            assert!((vg - r * (1.0 - a.powi(-9))).abs() < 1e-13);
        } else if k == 13 {
            // One filter step with the mean slope: the value tick 10 would have had.
            assert!((vg - r * (1.0 - a.powi(-10))).abs() < 1e-13, "{vg}");
        }
    }
    // Before any valid reading: zero, and the first one sets q without a step.
    let mut p = PseudoDerivative::new(g, DT).unwrap();
    assert_eq!(p.update(f64::NAN), (0.0, 0.0));
    assert_eq!(p.update(0.7), (0.7, 0.0));
    assert_eq!(field_of(PseudoDerivative::new(-1.0, DT)), "g");
}

/// The nominal plant `J_n q̈ = τ − d`, one exact tick (the torque held over it).
fn plant(v: &mut f64, torque: f64, d: f64, j: f64) {
    *v += DT * (torque - d) / j;
}

#[test]
fn dob_recovers_a_constant_disturbance_exactly_in_steady_state() {
    let (j, d) = (5e-3, 0.03);
    let mut dob = DisturbanceObserver::new(25.0, j, DT).unwrap();
    let (mut v, mut torque) = (0.0, 0.0);
    for _ in 0..2000 {
        // τ = J_n·0 + τ̂_dis: the DOB alone holds the joint against d.
        let est = dob.estimate(torque, v, 0.0);
        torque = est;
        plant(&mut v, torque, d, j);
    }
    assert!((dob.value() - d).abs() < 1e-14, "{}", dob.value());
    // A constant disturbance leaves the DOB-controlled joint a constant velocity
    // error (type 0 in velocity: the position loop's job), −d/(J_n g) continuous,
    // −d(1 + g dt)/(J_n g) with backward Euler.
    let v_inf = -d * (1.0 + 25.0 * DT) / (j * 25.0);
    assert!((v - v_inf).abs() < 1e-12 * v_inf.abs(), "{v} vs {v_inf}");
    assert_eq!(field_of(DisturbanceObserver::new(25.0, 0.0, DT)), "j_n");
}

#[test]
fn rtob_removes_the_modelled_friction_and_returns_the_external_torque() {
    // A joint at constant velocity against an external torque and its own friction,
    // modelled exactly: the RTOB returns the external torque alone, the DOB the sum.
    let (j, vv, vc, eps) = (4e-3, -1.2e-3, 0.8e-3, 1e-3);
    let (v, t_ext) = (0.2, 0.05);
    let t_f = friction(vv, vc, v, eps);
    let mut rtob = DisturbanceObserver::new(50.0, j, DT).unwrap();
    let mut dob = DisturbanceObserver::new(25.0, j, DT).unwrap();
    for _ in 0..3000 {
        rtob.estimate(t_ext + t_f, v, t_f);
        dob.estimate(t_ext + t_f, v, 0.0);
    }
    assert!((rtob.value() - t_ext).abs() < 1e-13, "{}", rtob.value());
    assert!((dob.value() - (t_ext + t_f)).abs() < 1e-13);
}

#[test]
fn cdob_removes_a_constant_lag_exactly_in_steady_state() {
    // A virtual slave at constant velocity r; the received state is it D ticks late.
    // d = r·D·dt, so q̃ → q_v: the delay is gone at low frequency.
    let (r, lag) = (0.4, 80_u32);
    let mut ob = NetworkDisturbanceObserver::new(25.0, DT).unwrap();
    ob.advance(0.1);
    ob.drive(r / DT);
    ob.advance(0.1);
    ob.drive(0.0);
    let mut last = (0.0, 0.0, 0.0, 0.0);
    for _ in 0..1000 {
        let (q_v, v_v) = ob.advance(0.0);
        last = ob.correct(q_v - r * f64::from(lag) * DT, v_v);
        assert_eq!(v_v, r);
    }
    let (q_v, _) = ob.state();
    let (q_t, v_t, d_q, d_v) = last;
    assert!((d_q - r * f64::from(lag) * DT).abs() < 1e-12, "{d_q}");
    assert!((q_t - q_v).abs() < 1e-12);
    assert!(d_v.abs() < 1e-15 && (v_t - r).abs() < 1e-15);
}

/// A networked PD loop: controller here, double integrator `ẍ = u` behind a forward
/// delay of `t1` ticks, its state back after `t2`; with the CDOB the controller acts
/// on `x̃`. Returns the worst deviation of `x(t)` from the undelayed loop's response
/// delayed by `t1`, and the final `x`.
fn networked_step(cdob: Option<f64>, t1: usize, t2: usize) -> (f64, f64) {
    let (k_p, k_v) = (100.0, 20.0);
    let mut ob = NetworkDisturbanceObserver::new(cdob.unwrap_or(1.0), DT).unwrap();
    let mut fwd: VecDeque<f64> = VecDeque::from(vec![0.0; t1]);
    let mut back: VecDeque<(f64, f64)> = VecDeque::from(vec![(0.0, 0.0); t2]);
    let (mut x, mut v, mut xi, mut vi) = (0.0, 0.0, 0.0, 0.0);
    let mut ideal = Vec::new();
    let mut worst = 0.0_f64;
    for k in 0..3000 {
        let (q_rx, v_rx) = back.front().copied().unwrap();
        ob.advance(0.0);
        let (qt, vt) = match cdob {
            Some(_) => {
                let (a, b, _, _) = ob.correct(q_rx, v_rx);
                (a, b)
            }
            None => (q_rx, v_rx),
        };
        let u = k_p * (1.0 - qt) - k_v * vt;
        ob.drive(u);
        fwd.push_back(u);
        v += DT * fwd.pop_front().unwrap();
        x += DT * v;
        back.push_back((x, v));
        back.pop_front();
        // The same loop with no delay, the reference.
        vi += DT * (k_p * (1.0 - xi) - k_v * vi);
        xi += DT * vi;
        ideal.push(xi);
        let reference = if k >= t1 { ideal[k - t1] } else { 0.0 };
        worst = worst.max((x - reference).abs());
    }
    (worst, x)
}

#[test]
fn cdob_takes_the_delay_out_of_a_networked_loop() {
    // 50 + 50 ms around a 10 rad/s loop: unstable as it is.
    let (dev, x) = networked_step(None, 50, 50);
    assert!(dev > 1e3 && x.abs() > 1e3, "{dev} {x}");
    // With the CDOB at the printed-inferred 25 rad/s: stable, settled, close to the
    // undelayed response (BASELINES' Y/R with Q = 25/(s+25)).
    let (dev, x) = networked_step(Some(25.0), 50, 50);
    assert!(dev < 0.16 && (x - 1.0).abs() < 0.02, "{dev} {x}");
    // As Q → 1 the delay leaves the characteristic equation: Y/R → C G e^{−sT}/(1+C G).
    let (dev, _) = networked_step(Some(1000.0), 50, 50);
    assert!(dev < 4e-3, "{dev}");
    let (dev, _) = networked_step(Some(1e5), 50, 50);
    assert!(dev < 1e-4, "{dev}");
}

// --- settings -----------------------------------------------------------------------

#[test]
fn settings_errors_name_their_fields() {
    let ok = CdobSettings::paper();
    assert!(ok.validate("a2").is_ok());
    type Edit = fn(&mut CdobSettings);
    let cases: [(Edit, &str); 7] = [
        (|s| s.g_d = 0.0, "a2.g_d"),
        (|s| s.g_reac = -1.0, "a2.g_reac"),
        (|s| s.g_c = f64::NAN, "a2.g_c"),
        (|s| s.g_v = f64::INFINITY, "a2.g_v"),
        (|s| s.friction_eps = 0.0, "a2.friction_eps"),
        (|s| s.j_f = Some(0.0), "a2.j_f"),
        (|s| s.j_f = Some(f64::NAN), "a2.j_f"),
    ];
    for (set, name) in cases {
        let mut s = ok;
        set(&mut s);
        assert_eq!(field_of(s.validate("a2")), name);
        assert_eq!(
            field_of(CdobMaster::new(&s, &Common::paper())),
            name.replace("a2", "cdob")
        );
        assert_eq!(
            field_of(CdobSlave::new(&s, &Common::paper())),
            name.replace("a2", "cdob")
        );
    }
    let mut c = Common::paper();
    c.dt = 0.0;
    assert_eq!(field_of(CdobMaster::new(&ok, &c)), "common.dt");
    let mut c = Common::paper();
    c.slave_torque_limit = -0.5;
    assert_eq!(
        field_of(CdobSlave::new(&ok, &c)),
        "common.slave_torque_limit"
    );
    let mut c = Common::paper();
    c.gains.k_f = 0.0;
    assert_eq!(field_of(CdobMaster::new(&ok, &c)), "common.gains.k_f");
}

// --- master and slave ---------------------------------------------------------------

fn fb(seq: u64, q: f64, qd: f64, t_e: f64) -> FeedbackPacket {
    FeedbackPacket {
        q,
        qd,
        t_e,
        ..feedback(seq)
    }
}

fn fwd(seq: u64, q: f64, qd: f64, t_h: f64) -> ForwardPacket {
    ForwardPacket {
        q,
        qd,
        aux: [t_h, 0.0, 0.0, 0.0],
        ..forward(seq)
    }
}

#[test]
fn master_at_rest_renders_the_received_torque_through_the_force_channel() {
    let c = Common::paper();
    let mut m = CdobMaster::new(&CdobSettings::paper(), &c).unwrap();
    let (t0, p0) = m.step(0.0, Some(&fb(0, 0.0, 0.0, 0.02))).unwrap();
    // At rest, T̂_h = 0, no position error: τ = J_m·½·K_f(0 − T̂_e)/J_f = −0.4 T̂_e.
    assert!((t0 - (-0.4 * 0.02)).abs() < 1e-15, "{t0}");
    let o = *m.outputs();
    assert_eq!((o.t_e_recv, o.t_fb, o.t_h_hat), (0.02, 0.02, 0.0));
    assert!(o.m_hat.is_nan() && o.tau_hat.is_nan() && o.sigma.is_nan());
    assert_eq!((p0.seq, p0.sent, p0.q, p0.qd), (0, 0.0, 0.0, 0.0));
    assert_eq!(p0.aux, [0.0, 0.0, 0.0, 0.0]);
    // A stale packet changes nothing; a fresher one is taken.
    m.step(0.0, Some(&fb(0, 0.0, 0.0, 0.4))).unwrap();
    assert_eq!(m.outputs().t_e_recv, 0.02);
    let (_, p2) = m.step(0.0, Some(&fb(5, 0.0, 0.0, 0.03))).unwrap();
    assert_eq!(m.held().map(|p| p.seq), Some(5));
    assert_eq!((p2.seq, p2.sent), (2, 2.0 * DT));
    assert_eq!(m.tick(), 3);
}

#[test]
fn master_feels_the_operator_through_its_rtob() {
    // The master held still by its DOB against a constant operator torque T_h:
    // T̂_h = −τ̂_reac → T_h (no friction at rest), and the law asks ½K_f T̂_h/J_f.
    let c = Common {
        master_vv: 0.0,
        master_vc: 0.0,
        ..Common::paper()
    };
    let mut m = CdobMaster::new(&CdobSettings::paper(), &c).unwrap();
    let t_h = 0.04;
    let mut torque = 0.0;
    let mut v = 0.0_f64;
    let mut q = 0.0_f64;
    for k in 0..3000 {
        let (t, _) = m.step(q, Some(&fb(k, q, v, 0.0))).unwrap();
        torque = t;
        // The true master: M q̈ = T_m + T_h (no friction here).
        v += DT * (torque + t_h) / 5e-3;
        q += DT * v;
    }
    let o = *m.outputs();
    // The sum of reaction torques goes to zero only through the slave; alone, the
    // master accelerates at ½ K_f T̂_h / J_f = 3.2 rad/s² with T̂_h = T_h.
    assert!((o.t_h_hat - t_h).abs() < 2e-3 * t_h, "{}", o.t_h_hat);
    let acc = (torque + t_h) / 5e-3;
    assert!((acc - 0.5 * 0.8 * t_h / 5e-3).abs() < 0.02, "{acc}");
}

#[test]
fn slave_law_echo_impulse_and_limit() {
    let c = Common::paper();
    let mut s = CdobSlave::new(&CdobSettings::paper(), &c).unwrap();
    let (t0, p0) = s.step(0.0, None).unwrap();
    assert_eq!(t0, 0.0);
    assert!(p0.echo.is_none());
    assert!(s.outputs().q_ref.is_nan());
    // At rest: ẍ_ref = ½[K_f T̂_h,rx/J_f + K_p e + K_v ė], τ = J_s ẍ_ref + τ̂_dis.
    let (t1, p1) = s.step(0.0, Some(&fwd(0, 0.01, 0.02, 0.05))).unwrap();
    let acc = 0.5 * (0.8 * 0.05 / 5e-3 + 0.5 * 0.01 + 5.0 * 0.02);
    assert!((p1.aux[0] - acc).abs() < 1e-12);
    assert!((t1 - (4e-3 * acc + p1.aux[1])).abs() < 1e-15);
    assert_eq!(p1.echo.map(|e| (e.seq, e.q)), Some((0, 0.01)));
    assert_eq!(p1.impulse, 0.0);
    let (t2, p2) = s.step(0.0, Some(&fwd(1, 0.0, 0.0, 100.0))).unwrap();
    assert_eq!(t2, 0.5);
    assert!((p2.impulse - (t0 + t1) * DT).abs() < 1e-18);
    // Older packet ignored; the echo stays the freshest.
    let (_, p3) = s.step(0.0, Some(&fwd(0, 0.3, 0.0, 0.0))).unwrap();
    assert_eq!(p3.echo.map(|e| e.seq), Some(1));
    assert_eq!(p3.seq, 3);
}

#[test]
fn missing_readings_and_bad_packets() {
    let c = Common::paper();
    let mut s = CdobSlave::new(&CdobSettings::paper(), &c).unwrap();
    let mut m = CdobMaster::new(&CdobSettings::paper(), &c).unwrap();
    for k in 0..20 {
        let y = if k % 3 == 0 {
            f64::NAN
        } else {
            1e-3 * k as f64
        };
        let (ts, _) = s.step(y, Some(&fwd(k, 0.05, 0.1, 0.02))).unwrap();
        let (tm, _) = m.step(y, Some(&fb(k, 0.0, 0.0, 0.01))).unwrap();
        assert!(ts.is_finite() && tm.is_finite());
    }
    // A NaN reading holds the estimate.
    let q = s.outputs().q_hat;
    s.step(f64::NAN, None).unwrap();
    assert_eq!(s.outputs().q_hat, q);
    let tick = s.tick();
    s.step(0.0, Some(&fwd(99, 0.0, 0.0, f64::NAN))).unwrap();
    // Dropped as if lost: the tick runs on the packet held.
    assert_eq!(s.rejected(), 1);
    assert_eq!(s.tick(), tick + 1);
    assert!(s.held().is_some_and(|p| p.seq == 19));
    let tick = m.tick();
    m.step(0.0, Some(&fb(99, f64::INFINITY, 0.0, 0.0))).unwrap();
    assert_eq!(m.rejected(), 1);
    assert_eq!(m.tick(), tick + 1);
    assert!(m.held().is_some_and(|p| p.seq == 19));
}
// --- closed loop ------------------------------------------------------------------------

/// What a closed-loop run of A2 measured.
#[derive(Debug, Default)]
struct Measured {
    /// |q_s − q_m,rx| in free motion (slave and the master sample it holds both short
    /// of the wall), max and mean, rad.
    free_max: f64,
    free_mean: f64,
    /// Fraction of ticks in contact.
    contact: f64,
    /// |T_h − T_e| in contact, mean and max, N·m.
    force_mean: f64,
    force_max: f64,
    /// Σ T̂_e / Σ T_e over contact (the estimate's scale).
    te_scale: f64,
    /// Mean |T̂_h − T_h|, N·m.
    th_err: f64,
    /// Deepest penetration, rad.
    depth: f64,
    /// Largest |q| of either joint, rad.
    q_max: f64,
    /// Total variation of both commanded torques, N·m.
    tv: f64,
    /// Fraction of ticks with a torque at its limit.
    saturated: f64,
    /// When the soft limits stopped the run (a joint about to leave the working range), s.
    stopped: Option<f64>,
}

/// A2 on the Fig. 4 intent (three pushes 0 → 0.45 rad), 18 s, over `delay`.
fn trial(delay: Delay) -> Scenario {
    scenario(Which::A2, delay, 18.0, 0)
}

fn simulate(s: &Scenario) -> Measured {
    let r = run(s, |_| {});
    let wall = s.wall.position;
    let mut m = Measured {
        stopped: match r.sys.fault() {
            Some((
                k,
                Error::Safety {
                    why: Safety::SoftLimit { .. },
                    ..
                },
            )) => Some(*k as f64 * s.dt),
            _ => None,
        },
        ..Measured::default()
    };
    let (mut n_free, mut n_contact, mut sum_te_hat, mut sum_te) = (0u32, 0u32, 0.0, 0.0);
    let (mut prev_m, mut prev_s) = (0.0_f64, 0.0_f64);
    let n = r.recs.len();
    for x in &r.recs {
        if x.q_s < wall && x.q_m_recv < wall {
            let e = (x.q_s - x.q_m_recv).abs();
            m.free_max = m.free_max.max(e);
            m.free_mean += e;
            n_free += 1;
        }
        if x.contact == 1.0 {
            let e = (x.t_h - x.t_e).abs();
            m.force_mean += e;
            m.force_max = m.force_max.max(e);
            sum_te += x.t_e;
            sum_te_hat += x.t_e_hat;
            n_contact += 1;
        }
        m.th_err += (x.t_h_hat - x.t_h).abs();
        m.depth = m.depth.max(x.q_s - wall);
        m.q_max = m.q_max.max(x.q_m.abs()).max(x.q_s.abs());
        m.tv += (x.t_m_cmd - prev_m).abs() + (x.t_s_cmd - prev_s).abs();
        if x.t_m_cmd.abs() >= 0.5 || x.t_s_cmd.abs() >= 0.5 {
            m.saturated += 1.0;
        }
        (prev_m, prev_s) = (x.t_m_cmd, x.t_s_cmd);
    }
    m.free_mean /= f64::from(n_free.max(1));
    m.force_mean /= f64::from(n_contact.max(1));
    m.contact = f64::from(n_contact) / n as f64;
    m.te_scale = sum_te_hat / sum_te;
    m.th_err /= n as f64;
    m.saturated /= n as f64;
    m
}

/// `s` run with the CDOB and without it (the rest of A2 as it is), both printed under
/// `what`.
fn with_and_without(mut s: Scenario, what: &str) -> (Measured, Measured) {
    let with = simulate(&s);
    s.a2.cdob = false;
    let without = simulate(&s);
    eprintln!("cdob {what}: with {with:?}\n without {without:?}");
    (with, without)
}

const NONE: Delay = Delay::Constant(0.0);
const C120: Delay = Delay::Constant(0.12);

#[test]
fn without_delay_it_tracks_free_motion() {
    let mut t = trial(NONE);
    t.wall.position = 10.0;
    let m = simulate(&t);
    eprintln!("cdob free, no delay: {m:?}");
    // Measured 0.040 / 0.012 rad: the master's DOB lets the operator's torque through
    // above g_d, so the master runs ahead, and K_p/K_v = 0.1 s⁻¹ closes the gap slowly.
    assert!(m.free_max < 0.045 && m.free_mean < 0.014, "{m:?}");
    // Measured: no saturated tick, total variation 60.5 N·m.
    assert!(m.saturated == 0.0 && m.tv < 70.0, "{m:?}");
    // T̂_h from the RTOB, mean error measured 3.4e-3 N·m.
    assert!(m.th_err < 4e-3, "{m:?}");
}

#[test]
fn without_delay_it_is_stable_against_the_wall() {
    let m = simulate(&trial(NONE));
    eprintln!("cdob wall, no delay: {m:?}");
    // Contact about 61 % of the time (the Fig. 4 windows); measured: |q| ≤ 0.409 rad,
    // penetration 0.053 rad, |T_h − T_e| 4.5e-3 N·m on average and 0.048 at most, no
    // saturation.
    assert!((0.55..0.65).contains(&m.contact), "{m:?}");
    assert!(
        m.q_max < 0.44 && m.depth < 0.06 && m.saturated == 0.0,
        "{m:?}"
    );
    assert!(m.force_mean < 5.5e-3 && m.force_max < 0.06, "{m:?}");
    // The RTOB's scale in contact: the 20 %-low model leaves it within 1 % here
    // (measured 1.008).
    assert!((m.te_scale - 1.0).abs() < 0.02, "{m:?}");
    // Stiffer walls stay stable too: the slave's DOB takes the wall as a disturbance.
    let mut t = trial(Delay::Paper);
    t.wall.k_e = 50.0;
    let m = simulate(&t);
    eprintln!("cdob wall K_e = 50, U: {m:?}");
    // Measured: |q| ≤ 0.429 rad, penetration 6.6 mrad, no saturation.
    assert!(
        m.q_max < 0.45 && m.depth < 0.008 && m.saturated == 0.0,
        "{m:?}"
    );
}

#[test]
fn delay_degrades_force_tracking_and_the_paper_channel_stays_stable() {
    let none = simulate(&trial(NONE));
    let c120 = simulate(&trial(C120));
    let paper = simulate(&trial(Delay::Paper));
    eprintln!("cdob force: none {none:?}\n 120 ms {c120:?}\n U {paper:?}");
    // Measured 4.5e-3 → 1.10e-2 N·m at 120 ms each way (×2.4), 6.8e-3 on
    // U[0.04, 0.2] (×1.5).
    assert!(c120.force_mean > 2.0 * none.force_mean, "{c120:?}");
    assert!(paper.force_mean > 1.3 * none.force_mean, "{paper:?}");
    // Measured |q| ≤ 0.441 and 0.428 rad, no saturation, free error at most 0.133 and
    // 0.153 rad.
    for m in [&c120, &paper] {
        assert!(m.q_max < 0.47 && m.saturated == 0.0, "{m:?}");
        assert!(m.free_max < 0.17, "{m:?}");
    }
}

#[test]
fn cdob_restores_free_motion_tracking_under_delay_with_stiff_position_gains() {
    // Ohnishi-like gains (30 rad/s) over 120 ms each way, in free space: the plain
    // four-channel law oscillates; with the CDOB the master closes on the virtual slave.
    let mut t = trial(C120);
    t.gains.k_p = 900.0;
    t.gains.k_v = 60.0;
    t.wall.position = 10.0;
    let (with, without) = with_and_without(t, "stiff gains, 120 ms");
    // Measured 0.0095 vs 0.54 rad, the latter growing until the soft limits stopped it.
    assert!(with.free_max < 0.012 && with.stopped.is_none(), "{with:?}");
    assert!(without.free_max > 0.4, "{without:?}");
    // At the printed gains the loop is too slow (5 rad/s) for the delay to matter, and
    // the CDOB changes little: measured a mean of 0.0434 vs 0.0409 rad on the paper's
    // channel.
    let (with, without) = with_and_without(trial(Delay::Paper), "printed gains, U");
    assert!(
        (with.free_mean - without.free_mean).abs() < 0.01,
        "{with:?} {without:?}"
    );
}

#[test]
fn cdob_costs_force_tracking_in_contact() {
    // The virtual slave knows no wall: in contact the master's position channel closes
    // on a slave that is not blocked, and only the delayed force holds the operator.
    let mut t = trial(C120);
    t.gains.k_p = 100.0;
    t.gains.k_v = 20.0;
    let (with, without) = with_and_without(t, "contact, K_p = 100");
    // Measured 0.056 vs 0.0094 N·m.
    assert!(
        with.force_mean > 4.0 * without.force_mean,
        "{with:?} {without:?}"
    );
}

#[test]
fn torque_dimension_gains_track_tightly_but_break_under_delay() {
    // K_p, K_v read as A1's torque gains: a 1000 rad/s differential velocity loop.
    let mut t = trial(NONE);
    t.a2.gain_dimension = GainDimension::Torque;
    let m = simulate(&t);
    eprintln!("cdob torque gains, no delay: {m:?}");
    // Measured: free motion within 2.0e-3 rad, but each encoder count kicks the
    // torque by ~0.2 N·m (total variation 2.7e3 N·m in 18 s).
    assert!(m.free_max < 2.5e-3 && m.tv > 2000.0, "{m:?}");
    // On the paper's channel: a growing oscillation, which the soft limits stop when a
    // joint is about to leave the working range (measured: stopped 3.2 s into the run,
    // |q| = 0.93 rad).
    let mut t = trial(Delay::Paper);
    t.a2.gain_dimension = GainDimension::Torque;
    let m = simulate(&t);
    eprintln!("cdob torque gains, U: {m:?}");
    assert!(m.stopped.is_some() && m.q_max > 0.8, "{m:?}");
}
