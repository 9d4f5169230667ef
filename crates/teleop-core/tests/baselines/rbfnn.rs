//! A3, the RBF network (`control::baselines::rbfnn`): the law and its pieces, the sides,
//! and closed loops of 6 s with one push into the wall.

use teleop_core::control::any::SlaveController;
use teleop_core::control::baselines::rbfnn::*;
use teleop_core::control::baselines::Common;
use teleop_core::control::friction;
use teleop_core::control::link::Controller;
use teleop_core::control::packet::{Echo, FeedbackPacket, ForwardPacket};
use teleop_core::scenario::Controller as Which;

use crate::{feedback, field_of, forward, run, scenario, waypoints, Delay, Run, DT};

fn fb(seq: u64, t_e: f64) -> FeedbackPacket {
    FeedbackPacket {
        t_e,
        ..feedback(seq)
    }
}

fn fwd(seq: u64, q: f64) -> ForwardPacket {
    ForwardPacket { q, ..forward(seq) }
}

/// The printed law with the nominal model, the robust term and the network's
/// adaptation off and a low `K_v`: a plain filtered-error PD, for tests of the
/// surrounding structure only (never a comparison setting).
fn structure_only() -> RbfnnSettings {
    RbfnnSettings {
        k_v: 0.5,
        gamma_n: 0.0,
        d_d: 0.0,
        c_d: 0.0,
        g_d: 0.0,
        ..RbfnnSettings::paper()
    }
}

// --- settings ---------------------------------------------------------------------

#[test]
fn paper_settings_are_the_printed_values() {
    let s = RbfnnSettings::paper();
    assert_eq!(
        (s.lambda, s.k_v, s.gamma_n, s.gamma, s.kappa, s.width),
        (5.0, 50.0, 0.3, 2.5, 0.01, 0.2)
    );
    assert_eq!((s.d_d, s.c_d, s.g_d), (1.8, 0.0, 19.6));
    for row in &s.centres {
        for (c, v) in row.iter().zip([-1.5, -1.0, -0.5, 0.0, 0.5, 1.0, 1.5]) {
            assert!((c - 0.1 * v).abs() < 1e-16);
        }
    }
    assert!(s.validate("rbfnn").is_ok());
}

#[test]
fn validation_names_the_field() {
    let p = RbfnnSettings::paper();
    let bad = |f: &dyn Fn(&mut RbfnnSettings)| {
        let mut s = p;
        f(&mut s);
        field_of(s.validate("a3"))
    };
    assert_eq!(bad(&|s| s.lambda = 0.0), "a3.lambda_");
    assert_eq!(bad(&|s| s.k_v = -1.0), "a3.k_v");
    assert_eq!(bad(&|s| s.gamma_n = f64::NAN), "a3.gamma_n");
    assert_eq!(bad(&|s| s.gamma = -2.5), "a3.gamma");
    assert_eq!(bad(&|s| s.kappa = f64::INFINITY), "a3.kappa");
    assert_eq!(bad(&|s| s.width = 0.0), "a3.width");
    assert_eq!(bad(&|s| s.centres[2][3] = f64::NAN), "a3.centres[2][3]");
    assert_eq!(bad(&|s| s.g_d = f64::INFINITY), "a3.g_d");
    assert_eq!(bad(&|s| s.velocity_cutoff = 0.0), "a3.velocity_cutoff");
    assert_eq!(bad(&|s| s.reference_cutoff = -1.0), "a3.reference_cutoff");
    assert_eq!(bad(&|s| s.observer_cutoff = 0.0), "a3.observer_cutoff");
    assert_eq!(bad(&|s| s.friction_eps = 0.0), "a3.friction_eps");
    assert_eq!(
        bad(&|s| s.admittance_damping = -0.1),
        "a3.admittance_damping"
    );
    // The sides name the settings "rbfnn" and the shared values "common".
    let mut s = p;
    s.width = -0.2;
    assert_eq!(
        field_of(RbfnnMaster::new(&s, &Common::paper())),
        "rbfnn.width"
    );
    let mut c = Common::paper();
    c.dt = 0.0;
    assert_eq!(field_of(RbfnnMaster::new(&p, &c)), "common.dt");
    let mut c = Common::paper();
    c.slave_torque_limit = 0.0;
    assert_eq!(
        field_of(RbfnnSlave::new(&p, &c)),
        "common.slave_torque_limit"
    );
}

// --- pieces -----------------------------------------------------------------------

#[test]
fn sign_is_zero_at_zero() {
    assert_eq!(sgn(0.0), 0.0);
    assert_eq!(sgn(-0.0), 0.0);
    assert_eq!(sgn(f64::NAN), 0.0);
    assert_eq!(sgn(1e-300), 1.0);
    assert_eq!(sgn(-3.0), -1.0);
}

#[test]
fn gaussians_match_known_values() {
    let c = &PAPER_CENTRES;
    // At z = 0: ‖c_j‖² = 5 c_j², h_j = exp(−125 c_j²).
    let h = gaussians(&[0.0; INPUTS], c, 0.2);
    let want = [2.8125, 1.25, 0.3125, 0.0, 0.3125, 1.25, 2.8125].map(|x: f64| (-x).exp());
    for (a, b) in h.iter().zip(want) {
        assert!((a - b).abs() < 1e-15, "{a} {b}");
    }
    // At the last centre: that unit is 1, its neighbour exp(−5·0.05²/0.04).
    let h = gaussians(&[0.15; INPUTS], c, 0.2);
    assert!((h[6] - 1.0).abs() < 1e-15);
    assert!((h[5] - (-0.3125_f64).exp()).abs() < 1e-15);
    // A velocity error of 0.5 rad/s alone leaves every unit below exp(−(0.35/0.2)²).
    let h = gaussians(&[0.0, 0.5, 0.0, 0.0, 0.0], c, 0.2);
    assert!(h
        .iter()
        .all(|&x| x <= (-(0.35_f64 / 0.2).powi(2)).exp() + 1e-15));
}

#[test]
fn filtered_difference_has_the_first_order_step_and_ramp_responses() {
    let cutoff = 200.0;
    let tau = 1.0 / cutoff;
    let a = tau / (tau + DT);
    // Ramp of slope 2 rad/s: v_k = 2 (1 − a^k), converging to the slope.
    let mut d = DirtyDerivative::new(cutoff, DT);
    d.reset(0.0);
    for k in 1..=200 {
        let v = d.update(2.0 * DT * k as f64);
        assert!((v - 2.0 * (1.0 - a.powi(k))).abs() < 1e-12, "{k}: {v}");
    }
    assert!((d.value() - 2.0).abs() < 1e-12);
    // Unit step: a spike 1/(τ + dt) decaying by a per tick.
    let mut d = DirtyDerivative::new(cutoff, DT);
    d.reset(0.0);
    let v0 = d.update(1.0);
    assert!((v0 - 1.0 / (tau + DT)).abs() < 1e-12);
    let v1 = d.update(1.0);
    assert!((v1 - a * v0).abs() < 1e-12);
}

#[test]
fn observer_recovers_a_constant_disturbance_exactly_in_steady_state() {
    let (m, vv, vc) = (5e-3, -1.5e-3, 1e-3);
    // At constant velocity v: M·0 + T_f(v) = T + d.
    let (v, t) = (0.3, 0.02);
    let d = friction(vv, vc, v, 1e-3) - t;
    let mut o = ExternalTorqueObserver::new(200.0, m, vv, vc, 1e-3, DT);
    for _ in 0..2000 {
        o.update(v, t);
    }
    assert!((o.estimate() - d).abs() < 1e-14, "{} {d}", o.estimate());
    // Under constant acceleration a (no friction): d = M a − T, exact as well.
    let (acc, t) = (4.0, -0.01);
    let mut o = ExternalTorqueObserver::new(200.0, m, 0.0, 0.0, 1e-3, DT);
    let mut est = 0.0;
    for k in 0..2000 {
        est = o.update(acc * DT * k as f64, t);
    }
    assert!((est - (m * acc - t)).abs() < 1e-12, "{est}");
    // First-order lag: after one time constant of a step, 1 − 1/(1 + g dt)^5.
    let mut o = ExternalTorqueObserver::new(200.0, m, 0.0, 0.0, 1e-3, DT);
    for _ in 0..5 {
        est = o.update(0.0, -1.0);
    }
    assert!((est - (1.0 - 1.2_f64.powi(-5))).abs() < 1e-12, "{est}");
}

#[test]
fn law_matches_a_hand_computation() {
    let s = RbfnnSettings::paper();
    let mut law = LewisLaw::new(&s, DT);
    let (q, qd, q_d, qd_d, qdd_d) = (0.1, 0.2, 0.13, 0.1, 0.3);
    let t = law.step(q, qd, q_d, qd_d, qdd_d);
    let (e, ed) = (0.03, -0.1);
    let r = ed + 5.0 * e;
    assert!((t.e - e).abs() < 1e-15 && (t.ed - ed).abs() < 1e-15);
    assert!((t.r - r).abs() < 1e-15);
    assert_eq!(t.network, 0.0);
    let nominal = 1.8 * (qdd_d + 5.0 * ed) + 19.6 * q.cos();
    assert!((t.nominal - nominal).abs() < 1e-14);
    assert!((t.feedback - 50.0 * r).abs() < 1e-14);
    assert_eq!(t.robust, 0.3);
    assert!((t.raw - (nominal + 50.0 * r + 0.3)).abs() < 1e-13);
    // The first update from Ŵ = 0 is dt Γ h r.
    let h = gaussians(&[e, ed, q_d, qd_d, qdd_d], &s.centres, 0.2);
    for (w, hj) in law.weights().iter().zip(h) {
        assert!((w - DT * 2.5 * hj * r).abs() < 1e-18);
    }
    // The second tick's network output is Σ Ŵ_j h_j.
    let want: f64 = law.weights().iter().zip(h).map(|(w, hj)| w * hj).sum();
    let t2 = law.step(q, qd, q_d, qd_d, qdd_d);
    assert!((t2.network - want).abs() < 1e-18);
}

#[test]
fn e_modification_converges_to_h_sgn_r_over_kappa() {
    // Constant inputs: h and r constant, Ŵ_{k+1} = (1 − ρ) Ŵ_k + dt Γ h r with
    // ρ = dt Γ κ |r|, so Ŵ_k = Ŵ* (1 − (1 − ρ)^k), Ŵ* = h sgn(r)/κ whatever Γ and |r|.
    let s = RbfnnSettings {
        gamma: 100.0,
        kappa: 1.0,
        ..RbfnnSettings::paper()
    };
    let mut law = LewisLaw::new(&s, DT);
    let (q, q_d): (f64, f64) = (0.0, -0.01);
    let r = 5.0 * (q_d - q);
    let rho = DT * 100.0 * 1.0 * r.abs();
    let h = gaussians(&[q_d - q, 0.0, q_d, 0.0, 0.0], &s.centres, s.width);
    for k in 1..=3000 {
        law.step(q, 0.0, q_d, 0.0, 0.0);
        if k == 10 || k == 100 || k == 3000 {
            for (w, hj) in law.weights().iter().zip(h) {
                let star = -hj / 1.0;
                let want = star * (1.0 - (1.0 - rho).powi(k));
                assert!((w - want).abs() < 1e-12 * hj.max(1e-3), "{k}: {w} {want}");
            }
        }
    }
    // Bounded by ‖h‖/κ at every tick with the printed gains too.
    let mut law = LewisLaw::new(&RbfnnSettings::paper(), DT);
    let hn = h.iter().map(|x| x * x).sum::<f64>().sqrt();
    for _ in 0..20_000 {
        law.step(q, 0.0, q_d, 0.0, 0.0);
        assert!(law.weight_norm() <= hn / 0.01);
    }
}

#[test]
fn feedback_and_robust_terms_are_dissipative_in_r() {
    // With no nominal model and Ŵ = 0 the law is τ = K_v r + γ_N sgn(r): τ r ≥ K_v r².
    let s = RbfnnSettings {
        d_d: 0.0,
        c_d: 0.0,
        g_d: 0.0,
        gamma: 0.0,
        ..RbfnnSettings::paper()
    };
    let mut law = LewisLaw::new(&s, DT);
    for i in -20..=20 {
        let e = 0.01 * i as f64;
        let t = law.step(0.0, 0.0, e, 0.0, 0.0);
        assert!(t.raw * t.r >= 50.0 * t.r * t.r);
        assert!((t.raw * t.r - (50.0 * t.r * t.r + 0.3 * t.r.abs())).abs() < 1e-12);
    }
}

#[test]
fn printed_nominal_model_and_gain_saturate_the_torque() {
    // At rest on its reference the slave commands G_d cos 0 = 19.6 N·m: 39 × the limit.
    let mut s = RbfnnSlave::new(&RbfnnSettings::paper(), &Common::paper()).unwrap();
    let (t, _) = s.step(0.0, None).unwrap();
    assert_eq!(s.terms().nominal, 19.6);
    assert_eq!(s.terms().raw, 19.6);
    assert_eq!(t, 0.5);
    let (t, _) = s.step(0.0, Some(&fwd(0, 0.0))).unwrap();
    assert_eq!(t, 0.5);
    // Without G_d, K_v = 50 with γ_N = 0.3 reaches the 0.5 N·m limit at a filtered
    // error of (0.5 − 0.3)/50 = 0.004 rad/s.
    let s = RbfnnSettings {
        d_d: 0.0,
        g_d: 0.0,
        ..RbfnnSettings::paper()
    };
    let mut law = LewisLaw::new(&s, DT);
    let t = law.step(0.0, -0.004, 0.0, 0.0, 0.0);
    assert!((t.raw - 0.5).abs() < 1e-12);
    // And D_d = 1.8 turns a 1 rad/s² reference acceleration into 1.8 N·m.
    let s = RbfnnSettings {
        g_d: 0.0,
        ..RbfnnSettings::paper()
    };
    let mut law = LewisLaw::new(&s, DT);
    assert!((law.step(0.0, 0.0, 0.0, 0.0, 1.0).nominal - 1.8).abs() < 1e-15);
}

// --- the sides --------------------------------------------------------------------

#[test]
fn master_fills_its_packet_and_outputs_and_ignores_stale_packets() {
    let mut m = RbfnnMaster::new(&structure_only(), &Common::paper()).unwrap();
    assert!(m.outputs().q_hat.is_nan());
    let (t0, p0) = m.step(0.01, Some(&fb(3, 0.05))).unwrap();
    assert_eq!((p0.seq, p0.sent, p0.q, p0.qd), (0, 0.0, 0.01, 0.0));
    let o = *m.outputs();
    assert_eq!((o.t_e_recv, o.t_fb), (0.05, 0.05));
    assert!(o.m_hat.is_nan() && o.tau_hat.is_nan() && o.vim.t_ve.is_nan());
    // At rest, T̂_h = 0: the admittance accelerates away from the reflected torque,
    // q̈_d = −K_f T̂_e/M = −8 rad/s², and the law pushes the master after it.
    let (q_d, qd_d) = m.reference();
    assert!((qd_d - (-8.0 * DT)).abs() < 1e-15);
    assert!((q_d - (0.01 - 8.0 * DT * DT)).abs() < 1e-15);
    assert_eq!(p0.aux[0], q_d);
    assert_eq!(p0.aux[1], m.terms().r);
    assert_eq!(p0.aux[2], 0.0);
    assert!(t0 < 0.0);
    // A stale packet changes nothing; a fresher one replaces it.
    let (_, p1) = m.step(0.01, Some(&fb(2, 0.4))).unwrap();
    assert_eq!(m.outputs().t_e_recv, 0.05);
    assert_eq!((p1.seq, p1.sent), (1, DT));
    m.step(0.01, Some(&fb(4, 0.0))).unwrap();
    assert_eq!(m.outputs().t_e_recv, 0.0);
    assert_eq!(m.tick(), 3);
}

#[test]
fn slave_echoes_sums_its_impulse_and_holds_before_the_first_packet() {
    let mut s = RbfnnSlave::new(&structure_only(), &Common::paper()).unwrap();
    let (t0, p0) = s.step(0.02, None).unwrap();
    assert!(p0.echo.is_none());
    assert!(s.outputs().q_ref.is_nan());
    // Holding its position: e = 0, no torque (no nominal model here).
    assert_eq!(t0, 0.0);
    let (t1, p1) = s.step(0.02, Some(&fwd(5, 0.03))).unwrap();
    let e = p1.echo.unwrap();
    assert_eq!((e.seq, e.q), (5, 0.03));
    // The first reference starts the filters at rest: no derivative spike.
    assert_eq!(s.outputs().qd_ref, 0.0);
    assert!((t1 - 0.5 * 5.0 * 0.01).abs() < 1e-12, "{t1}");
    let (_, p2) = s.step(0.02, Some(&fwd(4, 0.5))).unwrap();
    assert_eq!(p2.echo.unwrap().seq, 5);
    assert_eq!(s.outputs().q_ref, 0.03);
    assert!((p2.impulse - (t0 + t1) * DT).abs() < 1e-18);
    assert_eq!(p2.aux[0], 0.03);
    assert_eq!((p2.seq, p2.sent), (2, 2.0 * DT));
    assert!(s.outputs().m_hat.is_nan());
}

#[test]
fn a_missing_reading_holds_the_estimates() {
    let mut s = RbfnnSlave::new(&RbfnnSettings::paper(), &Common::paper()).unwrap();
    s.step(0.0, Some(&fwd(0, 0.01))).unwrap();
    s.step(4.2e-4, None).unwrap();
    let (q, qd, te) = (s.outputs().q_hat, s.outputs().qd_hat, s.outputs().t_e_hat);
    let (t, p) = s.step(f64::NAN, None).unwrap();
    assert!(t.is_finite() && t.abs() <= 0.5);
    assert_eq!((p.q, p.qd, p.t_e), (q, qd, te));
    let mut m = RbfnnMaster::new(&RbfnnSettings::paper(), &Common::paper()).unwrap();
    let (t, p) = m.step(f64::NAN, None).unwrap();
    assert!(t.is_finite());
    assert_eq!((p.q, p.qd), (0.0, 0.0));
}

#[test]
fn bad_packets_are_dropped_as_if_lost() {
    let mut s = RbfnnSlave::new(&RbfnnSettings::paper(), &Common::paper()).unwrap();
    let mut p = fwd(0, f64::NAN);
    s.step(0.0, Some(&p)).unwrap();
    assert!(s.rejected() > 0);
    p.q = 0.0;
    p.sent = f64::INFINITY;
    s.step(0.0, Some(&p)).unwrap();
    // Dropped as if lost: the ticks run, nothing is held.
    assert_eq!(s.rejected(), 2);
    assert_eq!(s.tick(), 2);
    assert!(s.held().is_none());
    let mut m = RbfnnMaster::new(&RbfnnSettings::paper(), &Common::paper()).unwrap();
    let mut p = fb(0, f64::NAN);
    m.step(0.0, Some(&p)).unwrap();
    assert!(m.rejected() > 0);
    p.t_e = 0.0;
    p.echo = Some(Echo {
        seq: 0,
        sent: 0.0,
        q: f64::NAN,
    });
    m.step(0.0, Some(&p)).unwrap();
    assert_eq!(m.rejected(), 2);
    assert_eq!(m.tick(), 2);
    assert!(m.held().is_none());
}
// --- closed loop ------------------------------------------------------------------------

/// 6 s of A3 with `settings` over `delay`, the wall's stiffness `k_e`: rest, 0 → 0.45 rad
/// over [0.5, 2] s, hold, back to 0 over [3.5, 5] s, rest; contact with the 0.25 rad
/// wall in about [1.3, 4.2] s. With the slave's weight norm at the end.
fn a3(settings: &RbfnnSettings, delay: Delay, k_e: f64, seed: u64) -> (Run, f64) {
    let mut s = scenario(Which::A3, delay, 6.0, seed);
    s.a3 = *settings;
    s.wall.k_e = k_e;
    s.operator.intent = waypoints(
        &[0.0, 0.5, 2.0, 3.5, 5.0, 6.0],
        &[0.0, 0.0, 0.45, 0.45, 0.0, 0.0],
    );
    let r = run(&s, |_| {});
    let w = match r.sys.slave().controller() {
        SlaveController::Rbfnn(sl) => sl.law().weight_norm(),
        _ => panic!("not A3"),
    };
    (r, w)
}

/// Free motion before and after contact, and the middle of the contact.
const FREE: [(f64, f64); 2] = [(0.5, 1.2), (5.0, 6.0)];
const CONTACT: (f64, f64) = (2.5, 3.5);
const NONE: Delay = Delay::Constant(0.0);

fn report(name: &str, l: &Run, w: f64) {
    let (a, b) = CONTACT;
    eprintln!(
        "rbfnn {name}: free |q_m − q_i| {:.4} {:.4}, slave lead {:.4} {:.4} (max {:.4}), contact ptp q_m {:.4} q_s {:.4}, T_e {:.4} T̂_e {:.4} T_h {:.4}, max q_s {:.3} q_m {:.3}, saturated {:.3} {:.3}, ‖W_s‖ {:.4}",
        l.max_abs(FREE[0].0, FREE[0].1, |r| r.q_m - r.q_intent),
        l.max_abs(FREE[1].0, FREE[1].1, |r| r.q_m - r.q_intent),
        l.mean(FREE[0].0, FREE[0].1, |r| r.q_s - r.q_m_recv),
        l.mean(FREE[1].0, FREE[1].1, |r| r.q_s - r.q_m_recv),
        l.max_abs(FREE[0].0, FREE[0].1, |r| r.q_s - r.q_m_recv),
        l.ptp(a, b, |r| r.q_m),
        l.ptp(a, b, |r| r.q_s),
        l.mean(a, b, |r| r.t_e),
        l.mean(a, b, |r| r.t_e_hat),
        l.mean(a, b, |r| r.t_h),
        l.max_abs(0.0, 6.0, |r| r.q_s),
        l.max_abs(0.0, 6.0, |r| r.q_m),
        l.saturated(0.0, 6.0, |r| r.t_m_cmd),
        l.saturated(0.0, 6.0, |r| r.t_s_cmd),
        w,
    );
}

#[test]
fn paper_without_delay_tracks_free_motion_and_holds_the_wall() {
    let (l, w) = a3(&RbfnnSettings::paper(), NONE, 1.0, 0);
    report("paper, no delay", &l, w);
    for (a, b) in FREE {
        // The master follows the operator's intent within 0.025 rad (measured 0.016,
        // 0.021)...
        assert!(l.max_abs(a, b, |r| r.q_m - r.q_intent) < 0.025);
        // ...and the slave leads its reference by G_d/(K_v Λ) = 0.078 rad: the
        // filtered-error feedback must balance G_d cos q (measured 0.077, 0.081).
        let lead = l.mean(a, b, |r| r.q_s - r.q_m_recv);
        assert!((lead - 19.6 / 250.0).abs() < 0.005, "{lead}");
    }
    // In contact: bounded (peak to peak 0.010 rad master, 0.014 slave), the observer's
    // T̂_e on T_e (0.0846 vs 0.0863 N·m), and the operator holding K_f T_e (0.0692 vs
    // 0.8 × 0.0863 N·m); the slave at most 0.344 rad.
    let (a, b) = CONTACT;
    assert!(l.ptp(a, b, |r| r.q_s) < 0.03);
    assert!(l.ptp(a, b, |r| r.q_m) < 0.03);
    let t_e = l.mean(a, b, |r| r.t_e);
    assert!(t_e > 0.07, "{t_e}");
    assert!((l.mean(a, b, |r| r.t_e_hat) - t_e).abs() < 0.003);
    assert!((l.mean(a, b, |r| r.t_h) - 0.8 * t_e).abs() < 0.005);
    assert!(l.max_abs(0.0, 6.0, |r| r.q_s) < 0.36);
    // What the printed gains do: the torque is at its limit on 98–99 % of the ticks
    // (a relay: K_v dt/M = 10), and the network hardly learns (‖Ŵ_s‖ = 0.021).
    assert!(l.saturated(0.0, 6.0, |r| r.t_m_cmd) > 0.95);
    assert!(l.saturated(0.0, 6.0, |r| r.t_s_cmd) > 0.95);
    assert!(w < 0.05, "{w}");
}

#[test]
fn printed_gravity_term_is_what_puts_the_slave_ahead() {
    let g0 = RbfnnSettings {
        g_d: 0.0,
        ..RbfnnSettings::paper()
    };
    let (l, w) = a3(&g0, NONE, 1.0, 0);
    report("G_d = 0, no delay", &l, w);
    for (a, b) in FREE {
        // Lead 0.0019 and 0.0005 rad (against 0.078 with G_d = 19.6).
        assert!(l.mean(a, b, |r| r.q_s - r.q_m_recv).abs() < 0.005);
    }
    // Still a relay: K_v = 50 alone saturates 90 % of the ticks.
    assert!(l.saturated(0.0, 6.0, |r| r.t_s_cmd) > 0.8);
}

#[test]
fn paper_degrades_with_the_papers_delays() {
    let (l, w) = a3(&RbfnnSettings::paper(), Delay::Paper, 1.0, 0);
    report("paper, U", &l, w);
    // Free motion: the slave misses its held reference by up to 0.149 rad (0.088
    // without delay), the master the intent by up to 0.068 rad (0.016).
    let (a, b) = FREE[0];
    assert!(l.max_abs(a, b, |r| r.q_s - r.q_m_recv) > 0.12);
    assert!(l.max_abs(a, b, |r| r.q_m - r.q_intent) > 0.04);
    // In contact the master swings over 0.42 rad peak to peak (0.010 without delay),
    // and stays bounded (measured |q_m| ≤ 0.575 rad).
    let (a, b) = CONTACT;
    assert!(l.ptp(a, b, |r| r.q_m) > 0.2);
    assert!(l.max_abs(0.0, 6.0, |r| r.q_m) < 0.8);
    assert!(l.sys.fault().is_none());
    // Measured ‖Ŵ_s‖ 0.010.
    assert!(w < 0.05, "{w}");
}

#[test]
fn structure_tracks_without_delay_and_reflection_destabilises_with_delay() {
    // The architecture with a plain low-gain law (no nominal model, no robust term):
    // the slave follows its reference within 0.003 rad, and reaches the intent in free
    // space; the contact holds without delay (0.013 rad peak to peak), no tick
    // saturated...
    let so = structure_only();
    let (l, w) = a3(&so, NONE, 1.0, 0);
    report("plain law, no delay", &l, w);
    for (a, b) in FREE {
        assert!(l.max_abs(a, b, |r| r.q_s - r.q_m_recv) < 0.005);
        assert!(l.max_abs(a, b, |r| r.q_m - r.q_intent) < 0.025);
    }
    assert!(l.ptp(CONTACT.0, CONTACT.1, |r| r.q_m) < 0.03);
    assert_eq!(l.saturated(0.0, 6.0, |r| r.t_s_cmd), 0.0);
    let (free, _) = a3(&so, NONE, 0.0, 0);
    assert!((free.mean(CONTACT.0, CONTACT.1, |r| r.q_s) - 0.45).abs() < 0.002);
    // ...but direct force reflection with K_f K_e / K_h = 1.6 does not survive a
    // 55 ms delay: the contact swings over 1 rad peak to peak (measured 1.02).
    let (l, w) = a3(&so, Delay::Constant(0.055), 1.0, 0);
    report("plain law, 55 ms", &l, w);
    assert!(l.ptp(CONTACT.0, CONTACT.1, |r| r.q_m) > 0.5);
}
