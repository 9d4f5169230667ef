//! Wave variables (`control::baselines::wave`): the ends' identities, the receiver's four
//! steps, the sides, and closed loops with the energy bookkeeping checked every tick.

use teleop_core::control::any::{MasterController, SlaveController};
use teleop_core::control::baselines::wave::*;
use teleop_core::control::baselines::Common;
use teleop_core::control::link::Controller;
use teleop_core::control::packet::{FeedbackPacket, ForwardPacket};
use teleop_core::scenario::{Controller as Which, Scenario};
use teleop_core::sim::system::System;

use crate::{feedback, field_of, forward, push, run, scenario, Delay, Run, DT, FIGURE_DELAYS};

#[test]
fn a_huge_reading_is_missing_and_the_packet_stays_finite() {
    // Master(wave).step(0); step(1e200) once sent an inf; TDPA's master does the same
    // with its JointObserver. Both now behave exactly as for a NaN reading.
    let s = bare(0, 0.0, 0.0, false);
    let mut huge = WaveMaster::new(&s, &Common::paper()).unwrap();
    let mut nan = WaveMaster::new(&s, &Common::paper()).unwrap();
    for y in [0.0, 1e200, 1.0542672475490862e307, -1e7] {
        let (t, p) = huge.step(y, None).unwrap();
        let y_nan = if y == 0.0 { 0.0 } else { f64::NAN };
        assert_eq!((t, p), nan.step(y_nan, None).unwrap(), "{y}");
        assert!(p.q.is_finite() && p.qd.is_finite() && p.aux.iter().all(|a| a.is_finite()));
    }
}

#[test]
fn the_ends_satisfy_the_wave_power_identity() {
    for &(b, qd, v) in &[(0.1, 0.3, -0.2), (2.0, -1.0, 0.7), (0.01, 0.0, 0.05)] {
        let (tau, u) = wave_master_force(b, qd, v);
        assert!(
            (qd * tau - 0.5 * (u * u - v * v)).abs() < 1e-12,
            "{b} {qd} {v}"
        );
        // And the definitions: u = (bq̇ + τ)/√(2b), v = (bq̇ − τ)/√(2b).
        assert!((v - (b * qd - tau) / (2.0 * b).sqrt()).abs() < 1e-12);
    }
    for &(b, u, q_sd, q, qd) in &[(0.1, 0.2, 0.3, 0.25, 0.1), (1.0, -0.5, 0.0, 0.1, -2.0)] {
        let (tau, qd_sd, v) = wave_decode_slave(b, 0.5, 5.0, u, q_sd, q, qd);
        assert!((qd_sd * tau - 0.5 * (u * u - v * v)).abs() < 1e-12);
        // The servo law holds at the decoded reference.
        let pd = 5.0 * (qd_sd - qd) + 0.5 * (q_sd - q);
        assert!((tau - pd).abs() < 1e-12, "{tau} {pd}");
    }
}

#[test]
fn a_static_contact_force_crosses_the_channel_unchanged() {
    // Slave at rest, its servo stretched by e: the stationary wave u = K_p e/√(2b)
    // leaves q̇_sd = 0, returns v = −τ/√(2b), and the master at rest reads τ_m = τ_s.
    let (b, e) = (0.1_f64, 0.08);
    let s = (2.0 * b).sqrt();
    let u = 0.5 * e / s;
    let (tau_s, qd_sd, v) = wave_decode_slave(b, 0.5, 5.0, u, 0.3 + e, 0.3, 0.0);
    assert!((tau_s - 0.04).abs() < 1e-15);
    assert!(qd_sd.abs() < 1e-15);
    let (tau_m, u_m) = wave_master_force(b, 0.0, v);
    assert!((tau_m - tau_s).abs() < 1e-15 && (u_m - u).abs() < 1e-15);
}

fn bare(window: usize, cutoff: f64, drift: f64, limit: bool) -> WaveSettings {
    WaveSettings {
        rate_window: window,
        filter_cutoff: cutoff,
        drift_gain: drift,
        energy_limit: limit,
        ..WaveSettings::paper()
    }
}

fn held(k: u64, w: f64, integral: f64, energy: f64) -> Option<HeldWave> {
    Some(HeldWave {
        sent: k as f64 * DT,
        w,
        integral,
        energy,
    })
}

#[test]
fn the_wave_filter_has_the_backward_euler_step_response() {
    let wc = 30.0;
    let mut r = WaveReceiver::new(&bare(0, wc, 0.0, false), DT);
    let g = 1.0 / (1.0 + wc * DT);
    for k in 1..=200 {
        let out = r.step(held(0, 1.0, 0.0, 0.0));
        assert!((out - (1.0 - g.powi(k))).abs() < 1e-12, "{k} {out}");
    }
    assert!(r.scale() == 1.0);
}

#[test]
fn the_wave_filter_never_adds_energy() {
    let mut r = WaveReceiver::new(&bare(0, 30.0, 0.0, false), DT);
    let mut rng = teleop_core::sim::rng::Rng::new(3, 0);
    let (mut e_in, mut e_out) = (0.0, 0.0);
    for _ in 0..5000 {
        let w = rng.uniform_in(-1.0, 1.0);
        let out = r.step(held(0, w, 0.0, 0.0));
        e_in += w * w;
        e_out += out * out;
        assert!(e_out <= e_in);
    }
    // A random input loses most of its energy above 30 rad/s.
    assert!(e_out < 0.1 * e_in, "{e_out} {e_in}");
}

#[test]
fn rate_scaling_replays_each_arrivals_energy_in_one_tick() {
    // Packets every 10 ticks, each 10 ticks newer: 1 − Ṫ = 10 on the arrival tick and
    // 0 in between, so the wave is √10·w once and then 0; the energy put out is the
    // energy of the ten ticks the arrival covers.
    let mut r = WaveReceiver::new(&bare(1, 0.0, 0.0, false), DT);
    let w = 0.3;
    let mut e_out = 0.0;
    for k in 0..100u64 {
        let s = (k / 10) * 10;
        let out = r.step(held(s, w, 0.0, 0.0));
        if k == 0 {
            // The first packet: no interval to read a rate from yet.
            assert_eq!(out, w);
        } else if k % 10 == 0 {
            assert!((out - 10f64.sqrt() * w).abs() < 1e-9, "{k} {out}");
        } else {
            assert_eq!(out, 0.0, "{k}");
        }
        if k >= 10 {
            e_out += 0.5 * out * out * DT;
        }
    }
    assert!((e_out - 0.5 * w * w * 90.0 * DT).abs() < 1e-12);
    // Over a window of 5 ticks the same arrivals read 1 − Ṫ = 10/5 on the arrival
    // tick, then the window slides over the hold.
    let mut r = WaveReceiver::new(&bare(5, 0.0, 0.0, false), DT);
    let outs: Vec<f64> = (0..30u64)
        .map(|k| r.step(held((k / 10) * 10, 1.0, 0.0, 0.0)))
        .collect();
    assert!((outs[10] - 2f64.sqrt()).abs() < 1e-12 && (outs[14] - 2f64.sqrt()).abs() < 1e-12);
    assert_eq!(outs[15], 0.0);
}

#[test]
fn the_energy_limit_caps_the_wave_at_what_was_sent() {
    let mut r = WaveReceiver::new(&bare(0, 0.0, 0.0, true), DT);
    // Sent: 1e-4 J. The held wave of 1 would put out 5e-4 J per tick.
    let out = r.step(held(0, 1.0, 0.0, 1e-4));
    assert!((out - (2.0 * 1e-4 / DT).sqrt()).abs() < 1e-12, "{out}");
    assert!((r.energy() - 1e-4).abs() < 1e-18);
    // Nothing left (to rounding): nothing out, until more arrives.
    assert!(r.step(held(0, 1.0, 0.0, 1e-4)).abs() < 1e-6);
    let out = r.step(held(1, -1.0, 0.0, 1e-3));
    assert_eq!(out, -1.0);
}

#[test]
fn drift_correction_puts_out_what_the_sender_integrated() {
    // A held wave of 0 with a sender's integral of 0.01: the correction λ·(W − ∫out)
    // decays as (1 − λ dt)^k, and ∫out converges to W.
    let lambda = 5.0;
    let mut r = WaveReceiver::new(&bare(0, 0.0, lambda, false), DT);
    let first = r.step(held(0, 0.0, 0.01, 0.0));
    assert!((first - lambda * 0.01).abs() < 1e-15);
    for _ in 0..3000 {
        r.step(held(0, 0.0, 0.01, 0.0));
    }
    assert!((r.integral() - 0.01).abs() < 1e-8, "{}", r.integral());
}

#[test]
fn settings_errors_name_their_fields() {
    let c = Common::paper();
    let ok = WaveSettings::paper();
    assert!(WaveMaster::new(&ok, &c).is_ok() && WaveSlave::new(&ok, &c).is_ok());
    let bad = |f: fn(&mut WaveSettings)| {
        let mut s = ok;
        f(&mut s);
        field_of(WaveMaster::new(&s, &c))
    };
    assert_eq!(bad(|s| s.b = 0.0), "wave.b");
    assert_eq!(
        bad(|s| s.rate_window = MAX_RATE_WINDOW + 1),
        "wave.rate_window"
    );
    assert_eq!(bad(|s| s.filter_cutoff = -1.0), "wave.filter_cutoff");
    assert_eq!(bad(|s| s.drift_gain = f64::NAN), "wave.drift_gain");
    assert_eq!(bad(|s| s.drift_gain = 1001.0), "wave.drift_gain");
    assert_eq!(
        bad(|s| s.observer.bandwidth = 0.0),
        "wave.observer.bandwidth"
    );
    assert_eq!(bad(|s| s.observer.eps = f64::INFINITY), "wave.observer.eps");
    let mut c2 = c;
    c2.dt = 0.0;
    assert_eq!(field_of(WaveSlave::new(&ok, &c2)), "common.dt");
    let mut s = ok;
    s.b = -1.0;
    assert_eq!(field_of(s.validate("baseline.wave")), "baseline.wave.b");
}

fn fb(seq: u64, v: f64) -> FeedbackPacket {
    FeedbackPacket {
        aux: [v, v * DT, 0.5 * v * v * DT, 0.0],
        ..feedback(seq)
    }
}

#[test]
fn the_master_holds_the_freshest_packet_and_refuses_bad_ones() {
    let s = bare(0, 0.0, 0.0, false);
    let mut m = WaveMaster::new(&s, &Common::paper()).unwrap();
    let (t0, p0) = m.step(0.0, None).unwrap();
    assert_eq!((t0, p0.seq, p0.sent), (0.0, 0, 0.0));
    // At rest a returning wave v gives τ_m = −√(2b) v, T_m = √(2b) v.
    let (t1, _) = m.step(0.0, Some(&fb(5, 0.1))).unwrap();
    assert!((t1 - (0.2f64).sqrt() * 0.1).abs() < 1e-15, "{t1}");
    // An older packet is ignored: the wave held is still 0.1.
    m.step(0.0, Some(&fb(3, -0.1))).unwrap();
    assert_eq!(m.held().map(|h| h.seq), Some(5));
    assert_eq!(m.end().receiver().out(), 0.1);
    let mut bad = fb(9, 0.0);
    bad.aux[2] = f64::NAN;
    m.step(0.0, Some(&bad)).unwrap();
    assert_eq!(m.rejected(), 1);
    assert_eq!(m.tick(), 4);
    // A missing reading leaves a finite torque; a huge wave is clamped.
    let (t, p) = m.step(f64::NAN, Some(&fb(10, 100.0))).unwrap();
    assert_eq!(t, 0.5);
    assert!(p.q.is_finite() && p.qd.is_finite());
    let o = m.outputs();
    assert!((o.t_fb - (0.1 * o.qd_hat - (0.2f64).sqrt() * 100.0)).abs() < 1e-12);
    assert!(m.outputs().m_hat.is_nan());
}

#[test]
fn the_slave_echoes_and_sends_its_impulse_and_energies() {
    let s = bare(0, 0.0, 0.0, false);
    let mut sl = WaveSlave::new(&s, &Common::paper()).unwrap();
    let fw = |seq: u64, u: f64| ForwardPacket {
        q: 0.01,
        aux: [u, 0.0, 1.0, 0.0],
        ..forward(seq)
    };
    let (t0, p0) = sl.step(0.0, None).unwrap();
    assert_eq!((t0, p0.impulse), (0.0, 0.0));
    assert!(p0.echo.is_none());
    let (t1, p1) = sl.step(0.0, Some(&fw(4, 0.05))).unwrap();
    // At rest on its reference: τ_s = K_v √(2b) u/b/(1 + K_v/b).
    let want = 5.0 * (0.2f64).sqrt() * 0.05 / 0.1 / 51.0;
    assert!((t1 - want).abs() < 1e-15, "{t1} {want}");
    assert_eq!(p1.echo.map(|e| e.seq), Some(4));
    let (_, p2) = sl.step(0.0, Some(&fw(2, 9.0))).unwrap();
    assert_eq!(p2.echo.map(|e| e.seq), Some(4));
    assert!((p2.impulse - t1 * DT).abs() < 1e-18);
    assert_eq!(p2.aux[3], p2.torque);
    assert!((p2.aux[2] - sl.end().sender().energy()).abs() < 1e-18);
}
/// The wave ends of `sys`.
fn ends(sys: &System) -> (&WaveMaster, &WaveSlave) {
    match (sys.master().controller(), sys.slave().controller()) {
        (MasterController::Wave(m), SlaveController::Wave(s)) => (m, s),
        _ => panic!("not the wave baseline"),
    }
}

/// `s` run with each receiver's output energy compared, every tick, with what its
/// sender sent (not yet all delivered); the lowest margin, J.
fn run_passive(s: &Scenario) -> (Run, f64) {
    let mut worst = f64::INFINITY;
    let r = run(s, |sys| {
        let (m, s) = ends(sys);
        let slack = (m.end().sender().energy() - s.end().receiver().energy())
            .min(s.end().sender().energy() - m.end().receiver().energy());
        worst = worst.min(slack);
    });
    (r, worst)
}

/// The wave baseline with `settings` over `delay` for `seconds`, the intent `peak`.
fn waves(settings: WaveSettings, delay: Delay, peak: f64, seconds: f64) -> Scenario {
    let mut s = scenario(Which::Wave, delay, seconds, 0);
    s.wave = settings;
    s.operator.intent = push(peak);
    s
}

fn report(name: &str, r: &Run, worst: f64) {
    eprintln!(
        "wave {name}: {} slack {:.2e} max|q| {:.3}",
        r.summary(),
        worst,
        r.max_q(),
    );
}

#[test]
fn without_delay_it_tracks_free_motion_and_is_stable_against_the_wall() {
    let none = Delay::Constant(0.0);
    // Free motion 0 → 0.2 rad and back, the wall never reached.
    let (r, worst) = run_passive(&waves(WaveSettings::paper(), none, 0.2, 6.0));
    report("free, no delay", &r, worst);
    // Measured: the slave reaches 0.2045 rad, RMS 0.6 mrad behind the master; the
    // energy out never above the energy sent (lowest margin 0).
    assert!(r.sys.fault().is_none() && worst >= -1e-15, "{worst}");
    assert!(r.max_q_s() < 0.25 && r.max_q_s() > 0.15, "{}", r.max_q_s());
    let rms = r.rms_free();
    assert!(rms < 2e-3, "free-motion RMS {rms}");
    // Into the wall (K_e = 1).
    let (r, worst) = run_passive(&waves(WaveSettings::paper(), none, 0.45, 8.0));
    report("wall, no delay", &r, worst);
    assert!(r.sys.fault().is_none() && worst >= -1e-15, "{worst}");
    let (te, th) = (r.mean_in_contact(|r| r.t_e), r.mean_in_contact(|r| r.t_h));
    // Measured: in contact 42 % of the ticks, the slave at most 0.326 rad.
    assert!(r.contact_fraction() > 0.35, "{}", r.contact_fraction());
    assert!(r.max_q_s() < 0.36, "{}", r.max_q_s());
    // The operator feels the wall: in contact T_h ≈ T_e (measured 46.2 and 48.9 mN·m).
    assert!((th - te).abs() < 0.15 * te, "{th} {te}");
    // At rest at the end, not oscillating: measured spread 1.3 mrad over the last
    // second, final offset −19 mrad.
    let (spread, end) = r.settled();
    eprintln!("wave no delay: last-second spread {spread:.2e}, final offset {end:.4}");
    assert!(spread < 0.005 && end.abs() < 0.05, "{spread} {end}");
}

#[test]
fn with_the_papers_delays_it_stays_stable_and_passive_and_tracks_worse() {
    let (free0, _) = run_passive(&waves(
        WaveSettings::paper(),
        Delay::Constant(0.0),
        0.2,
        6.0,
    ));
    let (free, _) = run_passive(&waves(WaveSettings::paper(), Delay::Paper, 0.2, 6.0));
    eprintln!(
        "wave free: rms U {:.4}, no delay {:.4}",
        free.rms_free(),
        free0.rms_free()
    );
    // Measured RMS 9.9 mrad against 0.6 mrad.
    assert!(
        free.rms_free() > 5.0 * free0.rms_free(),
        "{} {}",
        free.rms_free(),
        free0.rms_free()
    );
    let (r, worst) = run_passive(&waves(WaveSettings::paper(), Delay::Paper, 0.45, 12.0));
    report("wall, U", &r, worst);
    // Measured: the slave at most 0.317 rad, either joint at most 0.400 rad; settled by
    // 12 s (spread 0.3 µrad over the last second, final offset −11 mrad).
    assert!(r.sys.fault().is_none());
    assert!(r.max_q_s() < 0.35, "{}", r.max_q_s());
    assert!(r.max_q() < 0.5, "{}", r.max_q());
    let (spread, end) = r.settled();
    eprintln!("wave delayed: last-second spread {spread:.2e}, final offset {end:.4}");
    assert!(spread < 1e-3 && end.abs() < 0.03, "{spread} {end}");
    assert!(worst >= -1e-15, "{worst}");
}

/// The figures of `docs/baselines/wave.md`: `cargo test -p teleop-core --test baselines
/// wave -- --ignored --nocapture`.
#[test]
#[ignore = "prints the figures of the docs; about a minute"]
fn figures_for_the_docs() {
    let p = WaveSettings::paper;
    let variants = [
        ("defaults", p()),
        (
            "no scaling",
            WaveSettings {
                rate_window: 0,
                ..p()
            },
        ),
        (
            "no filter",
            WaveSettings {
                filter_cutoff: 0.0,
                ..p()
            },
        ),
        (
            "no drift correction",
            WaveSettings {
                drift_gain: 0.0,
                ..p()
            },
        ),
        (
            "no energy limit",
            WaveSettings {
                energy_limit: false,
                ..p()
            },
        ),
        ("plain (none of the four)", bare(0, 0.0, 0.0, false)),
        ("b = 0.03", WaveSettings { b: 0.03, ..p() }),
        ("b = 0.3", WaveSettings { b: 0.3, ..p() }),
    ];
    for k_e in [1.0, 3.0, 10.0] {
        for (name, delay, seed) in FIGURE_DELAYS {
            for (v, settings) in &variants {
                if k_e != 1.0 && *v != "defaults" {
                    continue;
                }
                let mut s = scenario(Which::Wave, delay, 18.0, seed);
                s.wave = *settings;
                s.wall.k_e = k_e;
                let (r, worst) = run_passive(&s);
                report(&format!("fig4 K_e={k_e} delay={name} {v}"), &r, worst);
            }
        }
    }
}
