//! End-to-end runs of the simulated system: A1 on the paper's experiment, direct force
//! reflection beside it, reproducibility.

use teleop_core::sim::scenarios::{direct, paper_tuned};
use teleop_core::sim::system::{simulate, RunLog, SystemSettings};

fn col<'a>(log: &'a RunLog, name: &str) -> &'a [f64] {
    let i = log.names.iter().position(|n| *n == name).unwrap();
    &log.columns[i]
}

fn max_abs(x: &[f64]) -> f64 {
    x.iter().fold(0.0_f64, |m, v| m.max(v.abs()))
}

fn short(mut s: SystemSettings, duration: f64) -> SystemSettings {
    s.duration = duration;
    s
}

#[test]
fn a1_tracks_and_identifies_the_slave() {
    for seed in [0, 1] {
        let s = paper_tuned(seed);
        let log = simulate(&s).unwrap();
        assert!(log.fault.is_none(), "seed {seed}: {:?}", log.fault);
        for c in &log.columns {
            assert!(c.iter().all(|v| v.is_finite() || v.is_nan()));
        }
        assert!(max_abs(col(&log, "q_m")) < 0.6, "seed {seed}");
        assert!(max_abs(col(&log, "q_s")) < 0.6, "seed {seed}");
        let n = col(&log, "t").len();
        // M and v_c within 5 %; v_v is not identified that well in 18 s (its own standard
        // deviation is about 8 %, docs/scenarios.md): within 3 of them.
        let truth = [
            ("m_hat_s", "m_sd_s", s.slave_device.m, 0.05),
            ("vv_hat_s", "vv_sd_s", s.slave_device.v_v, 0.2),
            ("vc_hat_s", "vc_sd_s", s.slave_device.v_c, 0.05),
        ];
        for (name, sd, v, tol) in truth {
            let err = (col(&log, name)[n - 1] - v).abs();
            let sd = col(&log, sd)[n - 1];
            assert!(
                err / v.abs() < tol,
                "seed {seed}: {name} off by {}",
                err / v.abs()
            );
            assert!(err < 3.0 * sd, "seed {seed}: {name} off by {err}, sd {sd}");
        }
        // τ̂ against the effective round trip over the second half.
        let (tau, rtt) = (col(&log, "tau_hat"), col(&log, "rtt_eff"));
        let (mut st, mut sr, mut k) = (0.0, 0.0, 0.0);
        for i in n / 2..n {
            if rtt[i].is_finite() {
                st += tau[i];
                sr += rtt[i];
                k += 1.0;
            }
        }
        let bias = (st - sr) / k;
        assert!(bias.abs() < 0.01, "seed {seed}: tau bias {bias}");
    }
}

#[test]
fn direct_force_reflection_fails_where_a1_holds() {
    // K_e = 1 N·m/rad against an operator of K_h = 0.5 over U[0.04, 0.2] s each way.
    let s = paper_tuned(0);
    let a1 = simulate(&s).unwrap();
    let dfr = simulate(&direct(s)).unwrap();
    assert!(max_abs(col(&a1, "q_m")) < 0.6);
    assert!(a1.fault.is_none());
    // Direct reflection oscillates until a joint would leave the working range (1 rad):
    // the soft limits stop both sides, and the devices are held within 0.3 rad past it.
    assert!(
        matches!(
            dfr.fault,
            Some((
                _,
                teleop_core::Error::Safety {
                    why: teleop_core::error::Safety::SoftLimit { .. },
                    ..
                }
            ))
        ),
        "{:?}",
        dfr.fault
    );
    for name in ["q_m", "q_s"] {
        assert!(
            max_abs(col(&dfr, name)) < 1.3,
            "{name}: {}",
            max_abs(col(&dfr, name))
        );
    }
}

#[test]
fn runs_are_reproducible_and_controllers_share_the_network() {
    let s = short(paper_tuned(7), 2.0);
    let a = simulate(&s).unwrap();
    let b = simulate(&s).unwrap();
    // Bit for bit (NaN marks undefined values, and NaN != NaN).
    let bits = |l: &RunLog| -> Vec<Vec<u64>> {
        l.columns
            .iter()
            .map(|c| c.iter().map(|v| v.to_bits()).collect())
            .collect()
    };
    assert_eq!(bits(&a), bits(&b));
    let d = simulate(&direct(s.clone())).unwrap();
    for name in ["t1_true", "t2_true"] {
        let (x, y) = (col(&a, name), col(&d, name));
        assert!(x
            .iter()
            .zip(y)
            .all(|(p, q)| p == q || (p.is_nan() && q.is_nan())));
    }
    let other = simulate(&short(paper_tuned(8), 2.0)).unwrap();
    assert_ne!(col(&a, "t1_true"), col(&other, "t1_true"));
}

#[test]
fn effective_round_trip_is_the_echo_age() {
    // With constant delays the echo is exactly t1 + t2 old once the pipe is full.
    let mut s = short(paper_tuned(0), 1.0);
    use teleop_core::sim::channel::DelayProcess;
    s.forward.delay = DelayProcess::Constant { delay: 0.03 };
    s.feedback.delay = DelayProcess::Constant { delay: 0.05 };
    let log = simulate(&s).unwrap();
    let rtt = col(&log, "rtt_eff");
    assert!(rtt[..79].iter().all(|v| v.is_nan()));
    for v in &rtt[100..] {
        assert!((v - 0.08).abs() < 1e-9, "{v}");
    }
}

#[test]
fn many_runs_on_threads_equal_the_runs_one_by_one() {
    use teleop_core::sim::system::simulate_many;
    let settings: Vec<_> = (0..5).map(|s| short(paper_tuned(s), 0.5)).collect();
    let many = simulate_many(&settings, 2);
    assert_eq!(many.len(), 5);
    for (s, m) in settings.iter().zip(&many) {
        let one = simulate(s).unwrap();
        let m = m.as_ref().unwrap();
        for (a, b) in one.columns.iter().zip(&m.columns) {
            assert!(a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits()));
        }
    }
    assert!(simulate_many(&[], 2).is_empty());
}

#[test]
fn every_comparison_controller_runs_on_the_same_network() {
    use teleop_core::control::any::BaselineKind;
    use teleop_core::control::baselines::cdob::CdobSettings;
    use teleop_core::control::baselines::rbfnn::RbfnnSettings;
    use teleop_core::control::baselines::tdpa::TdpaSettings;
    use teleop_core::control::baselines::wave::WaveSettings;
    use teleop_core::sim::scenarios::with_baseline;
    let base = short(paper_tuned(3), 3.0);
    let a1 = simulate(&base).unwrap();
    for kind in [
        BaselineKind::Cdob(CdobSettings::paper()),
        BaselineKind::Rbfnn(RbfnnSettings::paper()),
        BaselineKind::Wave(WaveSettings::paper()),
        BaselineKind::Tdpa(TdpaSettings::paper()),
    ] {
        let log = simulate(&with_baseline(base.clone(), kind)).unwrap();
        assert!(log.fault.is_none(), "{kind:?}: {:?}", log.fault);
        // The same delays drawn, whatever the controller.
        for name in ["t1_true", "t2_true"] {
            let (x, y) = (col(&a1, name), col(&log, name));
            assert!(x.iter().zip(y).all(|(p, q)| p.to_bits() == q.to_bits()));
        }
        // The plant moved and stayed finite; the A1-only estimates are not recorded.
        assert!(col(&log, "q_s").iter().all(|v| v.is_finite()));
        assert!(max_abs(col(&log, "q_m")) > 0.05);
        assert!(!log.names.contains(&"tau_hat") && log.names.len() == 30);
        assert!(col(&log, "t_m")
            .iter()
            .all(|v| v.is_finite() && v.abs() <= 0.5));
    }
}

#[test]
fn the_masters_delay_observer_needs_no_recovery_on_the_papers_experiment() {
    // Its health check runs every tick (docs/delay_observer.md); on the experiment, tuned
    // or as printed (until the estimator trip stops the printed controllers), it never
    // fires: the check changes nothing where nothing is wrong.
    use teleop_core::sim::scenarios::paper;
    use teleop_core::sim::system::System;
    for s in [paper_tuned(0), paper_tuned(3), paper(0)] {
        let mut sys = System::new(&s).unwrap();
        for _ in 0..sys.ticks() {
            sys.tick().unwrap();
            if sys.fault().is_some() {
                break;
            }
        }
        let m = sys.master().a1().expect("A1");
        assert_eq!(m.delay_observer().recoveries(), 0);
    }
}

#[test]
fn the_predictor_settings_do_what_they_say() {
    use teleop_core::control::master::DelaySource;
    let base = short(paper_tuned(3), 4.0);
    let run = |f: &dyn Fn(&mut SystemSettings)| {
        let mut s = base.clone();
        f(&mut s);
        simulate(&s).unwrap()
    };
    // A fixed round trip is held on every tick.
    let fixed = run(&|s| {
        s.master.predictor.delay = DelaySource::Fixed;
        s.master.predictor.fixed_delay = 0.07;
    });
    assert!(col(&fixed, "tau_hat").iter().all(|&t| t == 0.07));
    // The timestamp's round trip is the echo's age: the effective round trip itself.
    let stamp = run(&|s| s.master.predictor.delay = DelaySource::Timestamp);
    let (tau, rtt) = (col(&stamp, "tau_hat"), col(&stamp, "rtt_eff"));
    let echoed = rtt.iter().filter(|r| r.is_finite()).count();
    assert!(echoed > 3600, "{echoed}");
    for (t, r) in tau.iter().zip(rtt).filter(|(_, r)| r.is_finite()) {
        assert!((t - r).abs() < 1e-12, "{t} vs {r}");
    }
    // Without the Smith correction the master feeds back what it received.
    let off = run(&|s| s.master.predictor.enabled = false);
    assert_eq!(col(&off, "t_fb"), col(&off, "t_e_recv"));
    assert!(col(&off, "t_sliding").iter().any(|&v| v != 0.0));
    // Without the environment model the VIM predicts no contact torque.
    let free = run(&|s| s.master.vim.environment = false);
    assert!(col(&free, "t_ve").iter().all(|&v| v == 0.0));
    assert!(col(&simulate(&base).unwrap(), "t_ve")
        .iter()
        .any(|&v| v != 0.0));
    // A held round trip outside the observer's clamp is refused by name.
    let mut bad = base.clone();
    bad.master.predictor.fixed_delay = 0.6;
    let e = simulate(&bad).unwrap_err().to_string();
    assert!(e.contains("predictor.fixed_delay"), "{e}");
}
