//! TDPA (`control::baselines::tdpa`): the passivity observers and controllers, the sides,
//! and closed loops with both observers watched every tick.

use teleop_core::control::any::{MasterController, SlaveController};
use teleop_core::control::baselines::tdpa::*;
use teleop_core::control::baselines::Common;
use teleop_core::control::link::Controller;
use teleop_core::control::packet::{FeedbackPacket, ForwardPacket};
use teleop_core::scenario::{Controller as Which, Scenario};
use teleop_core::sim::system::System;

use crate::{feedback, field_of, forward, push, run, scenario, Delay, Run, DT, FIGURE_DELAYS};

#[test]
fn the_observer_splits_power_into_input_and_output() {
    let mut p = PortEnergy::default();
    // Energy in at the master: no PC.
    assert_eq!(impedance_pc(&mut p, 0.1, 0.5, DT, true), (0.1, 0.0));
    assert!((p.e_in - 0.05 * DT).abs() < 1e-18 && p.e_out == 0.0);
    // Out, within what came in from the remote side: no PC.
    p.e_remote_in = 1e-3;
    assert_eq!(impedance_pc(&mut p, 0.1, -0.5, DT, true), (0.1, 0.0));
    assert!((p.e_out - 0.05 * DT).abs() < 1e-18);
    assert!((p.w() - (1e-3 - 5e-5)).abs() < 1e-18);
}

#[test]
fn the_impedance_pc_dissipates_exactly_the_deficit() {
    let mut p = PortEnergy {
        e_remote_in: 2e-5,
        ..Default::default()
    };
    // 5e-5 J would leave; 2e-5 J are available.
    let (f, v) = (0.1, -0.5);
    let (f_pc, alpha) = impedance_pc(&mut p, f, v, DT, true);
    assert!((alpha - 3e-5 / (0.25 * DT)).abs() < 1e-12, "{alpha}");
    assert!((f_pc - (f + alpha * v)).abs() < 1e-15);
    // It renders a force between 0 and f: −F'v·dt = 2e-5.
    assert!((-f_pc * v * DT - 2e-5).abs() < 1e-18 && f_pc > 0.0 && f_pc < f);
    assert!((p.e_pc - 3e-5).abs() < 1e-18);
    assert!(p.w().abs() < 1e-18, "{}", p.w());
    // Nothing available: the force is 0, all of it dissipated.
    let (f_pc, _) = impedance_pc(&mut p, f, v, DT, true);
    assert!(f_pc.abs() < 1e-12, "{f_pc}");
    // With the PC off the PO goes negative.
    let (f_off, _) = impedance_pc(&mut p, f, v, DT, false);
    assert_eq!(f_off, f);
    assert!(p.w() < -4e-5);
}

#[test]
fn the_admittance_pc_dissipates_exactly_the_deficit() {
    let mut p = PortEnergy {
        e_remote_in: 1e-5,
        ..Default::default()
    };
    let (f, v) = (0.2, 0.3); // 6e-5 J would leave into the wall
    let (v_pc, beta) = admittance_pc(&mut p, f, v, DT, true);
    assert!((beta - (-5e-5) / (0.04 * DT)).abs() < 1e-9, "{beta}");
    assert!((f * v_pc * DT - 1e-5).abs() < 1e-18 && v_pc > 0.0 && v_pc < v);
    assert!((p.e_pc - 5e-5).abs() < 1e-18 && p.w().abs() < 1e-18);
    // Energy coming back from the environment is input, never limited.
    assert_eq!(admittance_pc(&mut p, f, -v, DT, true), (-v, 0.0));
    assert!((p.e_in - 6e-5 * 1.0).abs() < 1e-18);
}

#[test]
fn settings_errors_name_their_fields() {
    let c = Common::paper();
    let ok = TdpaSettings::paper();
    assert!(TdpaMaster::new(&ok, &c).is_ok() && TdpaSlave::new(&ok, &c).is_ok());
    let mut s = ok;
    s.drift_gain = -1.0;
    assert_eq!(field_of(TdpaSlave::new(&s, &c)), "tdpa.drift_gain");
    s.drift_gain = 2000.0;
    assert_eq!(field_of(TdpaMaster::new(&s, &c)), "tdpa.drift_gain");
    let mut s = ok;
    s.observer.bandwidth = f64::NAN;
    assert_eq!(field_of(TdpaMaster::new(&s, &c)), "tdpa.observer.bandwidth");
    assert_eq!(
        field_of(s.validate("baseline")),
        "baseline.observer.bandwidth"
    );
    let mut c2 = c;
    c2.gains.k_f = 0.0;
    assert_eq!(field_of(TdpaMaster::new(&ok, &c2)), "common.gains.k_f");
    c2 = c;
    c2.slave_torque_limit = -1.0;
    assert_eq!(
        field_of(TdpaSlave::new(&ok, &c2)),
        "common.slave_torque_limit"
    );
}

fn fb(seq: u64, t_e: f64, e_in: f64) -> FeedbackPacket {
    FeedbackPacket {
        t_e,
        aux: [e_in, 0.0, 0.0, 0.0],
        ..feedback(seq)
    }
}

#[test]
fn the_master_renders_the_scaled_force_and_holds_the_freshest() {
    let mut m = TdpaMaster::new(&TdpaSettings::paper(), &Common::paper()).unwrap();
    m.step(0.0, None).unwrap();
    let (t, p) = m.step(0.0, Some(&fb(4, 0.05, 0.0))).unwrap();
    // At rest the port carries no power: the force is rendered as received, ×K_f.
    assert!((t - (-0.8 * 0.05)).abs() < 1e-15, "{t}");
    assert_eq!(p.aux, [0.0, 0.0, 0.0, 0.0]);
    m.step(0.0, Some(&fb(2, 0.5, 0.0))).unwrap();
    assert_eq!(m.outputs().t_e_recv, 0.05);
    m.step(0.0, Some(&fb(9, f64::INFINITY, 0.0))).unwrap();
    assert!(m.rejected() > 0);
    let (t, _) = m.step(f64::NAN, Some(&fb(10, 5.0, 0.0))).unwrap();
    assert!(t == -0.5 || t.abs() < 0.5, "{t}");
    assert_eq!(m.tick(), 5);
}

#[test]
fn the_slave_tracks_the_master_sample_and_reports_its_energies() {
    let mut s = TdpaSlave::new(&TdpaSettings::paper(), &Common::paper()).unwrap();
    let (t0, p0) = s.step(0.0, None).unwrap();
    assert_eq!(t0, 0.0);
    assert!(p0.echo.is_none());
    let fw = ForwardPacket {
        q: 0.01,
        qd: 0.02,
        ..forward(3)
    };
    let (t1, p1) = s.step(0.0, Some(&fw)).unwrap();
    // No force yet: the PD on the master's sample.
    assert!((t1 - (0.5 * 0.01 + 5.0 * 0.02)).abs() < 1e-12, "{t1}");
    assert_eq!(s.outputs().q_ref, 0.01);
    assert_eq!(p1.echo.map(|e| e.seq), Some(3));
    assert_eq!(p1.aux, [0.0, 0.0, 0.0, 0.0]);
    assert_eq!(s.drift(), 0.0);
}
/// A restarted peer (the UDP link's new session) counts its energies from zero: both
/// sides start their accounts again, and the new stream is taken from its first packet.
#[test]
fn a_new_session_starts_the_energy_accounts_again() {
    let mut m = TdpaMaster::new(&TdpaSettings::paper(), &Common::paper()).unwrap();
    // The master moves against the slave's force: energy leaves the network at the
    // master's port, more than the slave says it put in.
    for k in 1..200u64 {
        m.step(1e-3 * k as f64, Some(&fb(k, 0.3, 1e-6))).unwrap();
    }
    assert!(
        m.port().e_out > 0.0 && m.port().e_remote_in > 0.0,
        "{:?}",
        m.port()
    );
    m.new_session();
    assert_eq!(*m.port(), PortEnergy::default());
    assert!(m.held().is_none());
    // The new slave's first packet, numbered from 0, is taken and read against zeros.
    m.step(0.2, Some(&fb(0, 0.0, 2e-7))).unwrap();
    assert_eq!(m.held().map(|p| p.seq), Some(0));
    assert_eq!(m.port().e_remote_in, 2e-7);

    let mut s = TdpaSlave::new(&TdpaSettings::paper(), &Common::paper()).unwrap();
    for k in 1..200u64 {
        let fw = ForwardPacket {
            q: 1e-3 * k as f64,
            qd: 1.0,
            aux: [1e-5 * k as f64, 0.0, 0.0, 0.0],
            ..forward(k)
        };
        s.step(0.0, Some(&fw)).unwrap();
    }
    assert!(s.port().e_remote_in > 0.0, "{:?}", s.port());
    let drift = s.drift();
    s.new_session();
    assert_eq!(*s.port(), PortEnergy::default());
    assert!(s.held().is_none());
    assert_eq!(s.drift(), drift);
    let (_, p) = s.step(0.0, Some(&forward(0))).unwrap();
    assert_eq!(p.echo.map(|e| e.seq), Some(0));
}

/// The TDPA sides of `sys`.
fn sides(sys: &System) -> (&TdpaMaster, &TdpaSlave) {
    match (sys.master().controller(), sys.slave().controller()) {
        (MasterController::Tdpa(m), SlaveController::Tdpa(s)) => (m, s),
        _ => panic!("not the TDPA baseline"),
    }
}

/// A run with the lowest PO of each side over it, J.
struct Watched {
    r: Run,
    w_min: [f64; 2],
}

impl Watched {
    fn ports(&self) -> (PortEnergy, PortEnergy) {
        let (m, s) = sides(&self.r.sys);
        (*m.port(), *s.port())
    }

    fn drift(&self) -> f64 {
        sides(&self.r.sys).1.drift()
    }

    fn report(&self, name: &str) {
        let (r, (m, s)) = (&self.r, self.ports());
        eprintln!(
            "tdpa {name}: {} W_min {:.2e} {:.2e} E_pc {:.3e} {:.3e} E_in {:.3e} {:.3e} max|q| {:.3}",
            r.summary(),
            self.w_min[0],
            self.w_min[1],
            m.e_pc,
            s.e_pc,
            m.e_in,
            s.e_in,
            r.max_q(),
        );
    }
}

fn watched(s: &Scenario) -> Watched {
    let mut w_min = [f64::INFINITY; 2];
    let r = run(s, |sys| {
        let (m, s) = sides(sys);
        w_min[0] = w_min[0].min(m.port().w());
        w_min[1] = w_min[1].min(s.port().w());
    });
    Watched { r, w_min }
}

fn tdpa(settings: TdpaSettings, delay: Delay, peak: f64, seconds: f64, seed: u64) -> Scenario {
    let mut s = scenario(Which::Tdpa, delay, seconds, seed);
    s.tdpa = settings;
    s.operator.intent = push(peak);
    s
}

#[test]
fn without_delay_the_pcs_act_on_a_sliver_of_the_energy() {
    // The system's channel takes at least a tick each way, so the two ports see their
    // (force, velocity) pairs two ticks apart and each PO learns of the other side's
    // input late: both PCs act, on a small share of the energy that crossed.
    let none = Delay::Constant(0.0);
    let t = watched(&tdpa(TdpaSettings::paper(), none, 0.2, 6.0, 0));
    t.report("free, no delay");
    let (m, s) = t.ports();
    // Measured RMS 0.4 mrad.
    assert!(t.r.rms_free() < 2e-3, "{}", t.r.rms_free());
    // Only the observer's noise and model error in F: measured 0.18 % (master) and
    // 0.25 % (slave) of the energy the operator put in.
    assert!(
        m.e_pc < 5e-3 * m.e_in && s.e_pc < 5e-3 * m.e_in,
        "{m:?} {s:?}"
    );
    assert!(t.w_min[0] > -1e-15 && t.w_min[1] > -1e-15, "{:?}", t.w_min);
    let t = watched(&tdpa(TdpaSettings::paper(), none, 0.45, 8.0, 0));
    t.report("wall, no delay");
    let (m, s) = t.ports();
    // Measured 1.4 % (master) and 1.9 % (slave) of the energy the operator put in.
    assert!(
        m.e_pc < 0.03 * m.e_in && s.e_pc < 0.03 * m.e_in,
        "{m:?} {s:?}"
    );
    assert!(t.w_min[0] > -1e-15 && t.w_min[1] > -1e-15, "{:?}", t.w_min);
    // The offset the slave's PC leaves, pulled back: measured 2.7e-5 rad at the end.
    assert!(t.drift().abs() < 1e-3, "{}", t.drift());
    let r = &t.r;
    // Measured: in contact 42 % of the ticks, the slave at most 0.331 rad.
    assert!(
        r.contact_fraction() > 0.35 && r.max_q_s() < 0.36,
        "{} {}",
        r.contact_fraction(),
        r.max_q_s()
    );
    // The operator feels K_f of the wall: measured T_h 43.3 mN·m, 0.8 T_e 46.0 mN·m.
    let (te, th) = (r.mean_in_contact(|r| r.t_e), r.mean_in_contact(|r| r.t_h));
    assert!((th - 0.8 * te).abs() < 0.15 * te, "{th} {te}");
    // Measured final offset −21 mrad.
    let (_, end) = r.settled();
    assert!(end.abs() < 0.04, "{end}");
}

#[test]
fn with_delay_the_observer_never_goes_negative_and_the_loop_holds() {
    for delay in [Delay::Constant(0.055), Delay::Paper] {
        // The PCs off: plain position–force reflection, the POs only watching.
        let off_settings = TdpaSettings {
            passivity_control: false,
            ..TdpaSettings::paper()
        };
        let off = watched(&tdpa(off_settings, delay, 0.45, 8.0, 0));
        off.report(&format!("{delay:?}, PCs off"));
        let on = watched(&tdpa(TdpaSettings::paper(), delay, 0.45, 8.0, 0));
        on.report(&format!("{delay:?}, PCs on"));
        // Without the PCs the network generates energy: the POs go negative by
        // tenths of a J (measured −0.64 and −0.099 J at 55 ms, −0.61 and −0.10 J on
        // U[0.04, 0.2] s) and the slave bounces deep into the wall (0.668, 0.660 rad).
        assert!(
            off.w_min[0] < -0.05 && off.w_min[1] < -0.05,
            "{:?}",
            off.w_min
        );
        assert!(off.r.max_q_s() > 0.5, "{}", off.r.max_q_s());
        // With them the POs stay non-negative to rounding (measured −2e-19 J), and the
        // slave stays near the wall (measured 0.291 and 0.297 rad, |q| ≤ 0.40).
        assert!(
            on.w_min[0] > -1e-15 && on.w_min[1] > -1e-15,
            "{:?}",
            on.w_min
        );
        let (m, s) = on.ports();
        assert!(m.e_pc > 0.0 && s.e_pc > 0.0);
        assert!(on.r.sys.fault().is_none());
        assert!(on.r.max_q_s() < 0.33, "{}", on.r.max_q_s());
        assert!(on.r.max_q() < 0.5, "{}", on.r.max_q());
    }
}

#[test]
fn the_drift_pull_brings_the_reference_back_in_free_motion() {
    // The PC holds the reference back in contact; λ = 1/s returns it afterwards.
    let run_with = |lambda: f64| {
        let settings = TdpaSettings {
            drift_gain: lambda,
            ..TdpaSettings::paper()
        };
        watched(&tdpa(settings, Delay::Paper, 0.45, 10.0, 3)).drift()
    };
    let (none, pulled) = (run_with(0.0), run_with(1.0));
    eprintln!("tdpa drift at 10 s: λ = 0: {none:.4} rad, λ = 1/s: {pulled:.4} rad");
    // Measured −64.9 mrad without the pull, 0.1 mrad with it.
    assert!(none.abs() > 0.03, "{none}");
    assert!(pulled.abs() < 0.05 * none.abs(), "{pulled} {none}");
}

/// The figures of `docs/baselines/tdpa.md`: `cargo test -p teleop-core --test baselines
/// tdpa -- --ignored --nocapture`.
#[test]
#[ignore = "prints the figures of the docs; about a minute"]
fn figures_for_the_docs() {
    for k_e in [1.0, 3.0, 10.0] {
        for (name, delay, seed) in FIGURE_DELAYS {
            for pc in [true, false] {
                let mut s = scenario(Which::Tdpa, delay, 18.0, seed);
                s.tdpa.passivity_control = pc;
                s.wall.k_e = k_e;
                watched(&s).report(&format!("fig4 K_e={k_e} delay={name} pc={pc}"));
            }
        }
    }
}
