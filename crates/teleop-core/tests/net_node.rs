//! Master and slave nodes on two threads over a real UDP link on 127.0.0.1, each at its
//! tick on the real clock (`teleop_core::net::node`): they exchange packets and the slave
//! follows the master; under different keys nothing passes and both go to their safe
//! states.

mod common;

use std::sync::atomic::AtomicBool;

use teleop_core::control::link::SlaveSide;
use teleop_core::net::backend::SimJoint;
use teleop_core::net::node::{loop_settings, Node, NodeLog, NodeSettings};
use teleop_core::net::rt::monotonic;
use teleop_core::net::{Key, Reject};
use teleop_core::sim::scenarios::paper_tuned;
use teleop_core::sim::system::SystemSettings;

fn column<'a>(log: &'a NodeLog, name: &str) -> &'a [f64] {
    let i = log.names.iter().position(|n| *n == name).unwrap();
    &log.columns[i]
}

/// Both sides of `s` on threads from a common epoch, under `keys` (master's, slave's).
fn pair(s: &SystemSettings, keys: (Option<Key>, Option<Key>)) -> (NodeLog, NodeLog) {
    let mut node = common::loopback();
    node.start_at = Some(monotonic() + 0.05);
    let (m, sl) = common::connected_nodes(s, &node, keys);
    let ls = loop_settings(s, &node);
    let never = AtomicBool::new(false);
    std::thread::scope(|scope| {
        let a = scope.spawn(|| m.run(ls, &never).unwrap());
        let b = scope.spawn(|| sl.run(ls, &never).unwrap());
        (a.join().unwrap(), b.join().unwrap())
    })
}

#[test]
fn two_nodes_on_the_real_clock_reproduce_the_simulated_run() {
    let mut s = paper_tuned(0);
    s.duration = 1.5;
    let (m, sl) = pair(&s, (None, None));
    assert_eq!(m.stats.ticks_recorded, 1500);
    assert_eq!(sl.stats.ticks_recorded, 1500);
    assert!(m.fault.is_none() && sl.fault.is_none());
    assert!(m.events.is_empty(), "{:?}", m.events);
    assert!(sl.events.is_empty(), "{:?}", sl.events);
    for log in [&m, &sl] {
        let rx = &log.stats.rx;
        assert!(rx.packets_accepted > 100, "{rx:?}");
        // Only the handshake's: the first datagrams, sent before their sender had heard
        // this side, are refused as `session` (about a round trip of them).
        let handshake = rx.rejected.get(Reject::Session);
        assert_eq!(rx.packets_rx, rx.packets_accepted + handshake, "{rx:?}");
        assert!(handshake <= 5, "{rx:?}");
        // The run and the ramp after it.
        assert_eq!(log.stats.timing.ticks, 1600);
        assert!(log.stats.timing.period.quantile_us(0.5).unwrap() < 1500.0);
    }
    // The slave follows the master within a few tens of mrad, as in the simulation.
    let (q_m, q_s) = (column(&m, "q_m"), column(&sl, "q_s"));
    let worst = q_m
        .iter()
        .zip(q_s)
        .skip(300)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(worst < 0.05, "{worst}");
    // One-way ages on the shared tick clock: the emulated U[0.04, 0.2] s and a tick or two.
    let t1 = column(&sl, "t1_eff");
    let held: Vec<f64> = t1.iter().copied().filter(|v| v.is_finite()).collect();
    let mean = held.iter().sum::<f64>() / held.len() as f64;
    assert!((0.04..0.1).contains(&mean), "{mean}");
}

#[test]
fn different_keys_exchange_nothing_and_both_sides_go_safe() {
    let mut s = paper_tuned(0);
    s.duration = 0.6;
    let keys = (
        Some(Key::new(&[1u8; 32]).unwrap()),
        Some(Key::new(&[2u8; 32]).unwrap()),
    );
    let (m, sl) = pair(&s, keys);
    for log in [&m, &sl] {
        let rx = &log.stats.rx;
        assert_eq!(rx.packets_accepted, 0);
        assert!(rx.packets_rx > 0);
        assert_eq!(rx.rejected.total(), rx.packets_rx);
        assert_eq!(
            rx.rejected.get(teleop_core::net::Reject::Mac),
            rx.packets_rx
        );
        let safe = log
            .events
            .iter()
            .find(|e| e.what.starts_with("safe:"))
            .unwrap_or_else(|| panic!("{:?}", log.events));
        // t_max = 0.25 s of silence from the start.
        assert!((250..=253).contains(&safe.tick), "{safe:?}");
    }
}

#[test]
fn nodes_in_lockstep_are_the_simulated_system_with_a_tick_more_feedback_delay() {
    use teleop_core::net::rt::{Flow, LoopStats};
    use teleop_core::sim::channel::DelayProcess;
    use teleop_core::sim::system::simulate;
    let mut s = paper_tuned(0);
    s.duration = 5.0;
    let (mut m, mut sl) = common::connected_nodes(&s, &common::loopback(), (None, None));
    for k in 0..m.max_ticks() {
        let now = k as f64 * s.dt;
        let a = m.tick(k, now, false);
        // Loopback delivers at once; give the kernel a moment all the same.
        std::thread::yield_now();
        let b = sl.tick(k, now, false);
        if a == Flow::Stop && b == Flow::Stop {
            break;
        }
    }
    let (m, sl) = (m.finish(LoopStats::new()), sl.finish(LoopStats::new()));
    // The master polls before the slave sends at the same tick: a feedback packet
    // delivered by the slave's emulator at tick k reaches the master's controller at k+1.
    let mut shifted = s.clone();
    shifted.feedback.delay = DelayProcess::Uniform {
        low: 0.041,
        high: 0.201,
    };
    let sim = simulate(&shifted).unwrap();
    let col = |name: &str| {
        let i = sim.names.iter().position(|n| *n == name).unwrap();
        &sim.columns[i]
    };
    for (log, names) in [
        (&m, ["q_m", "t_m", "tau_hat"]),
        (&sl, ["q_s", "t_s", "t_e_hat"]),
    ] {
        for name in names {
            let worst = column(log, name)
                .iter()
                .zip(col(name))
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            assert!(worst < 1e-9, "{name}: {worst}");
        }
    }
}

#[test]
fn a_restarted_slave_is_taken_at_once_and_tracking_resumes() {
    // Issue 16: a slave stopped and started again (a fresh session, numbering from 0, on
    // the same port) after more than t_max of silence, while the operator still rests
    // (the motion starts at 0.7 s, so the new slave starts where the master is). Without
    // the controller forgetting the old stream, the new packets 0..100 would be "old" to
    // the master's sequence window (and to its VIM) for 0.1 s, and its packets 0..1000
    // after a longer first run. Stepped in lockstep: deterministic.
    use teleop_core::net::rt::{Flow, LoopStats};
    let mut s = paper_tuned(0);
    s.duration = 2.5;
    let (mut m, sl) = common::connected_nodes(&s, &common::loopback(), (None, None));
    let slave_addr = sl.local_addr().unwrap();
    let (stop_at, restart_at) = (100u64, 650u64);
    let mut first = Some(sl);
    let mut first_log = None;
    let mut second: Option<Node<SlaveSide, SimJoint>> = None;
    let mut s2 = s.clone();
    s2.duration = 2.0;
    for k in 0..m.max_ticks() {
        let now = k as f64 * s.dt;
        let a = m.tick(k, now, false);
        std::thread::yield_now();
        if let Some(n) = first.as_mut() {
            if n.tick(k, now, k >= stop_at) == Flow::Stop {
                // The process ends: its socket closes.
                first_log = first.take().map(|n| n.finish(LoopStats::new()));
            }
        }
        if k == restart_at {
            let bind = NodeSettings::new(slave_addr, m.local_addr().unwrap());
            second = Some(
                Node::<SlaveSide, _>::new(&s2, &bind, None, SimJoint::slave(&s2).unwrap()).unwrap(),
            );
        }
        let b = match second.as_mut() {
            Some(n) if k >= restart_at => {
                let k2 = k - restart_at;
                n.tick(k2, k2 as f64 * s.dt, false)
            }
            _ => Flow::Continue,
        };
        if a == Flow::Stop && (b == Flow::Stop || k > restart_at + 2000) {
            break;
        }
    }
    let first_log = first_log.expect("the first slave stopped");
    assert_eq!(first_log.stats.stop_tick, Some(stop_at));
    let m = m.finish(LoopStats::new());
    let sl2 = second.unwrap().finish(LoopStats::new());
    assert!(m.fault.is_none() && sl2.fault.is_none());
    let find = |what: &str| {
        m.events
            .iter()
            .find(|e| e.what == what)
            .unwrap_or_else(|| panic!("{what}: {:?}", m.events))
            .tick
    };
    let (safe, session, resume) = (find("safe:silence"), find("peer_session"), find("resume"));
    // Silence from the first slave's last packet (its ramp, the emulated delay), then
    // the new session with the second's first packet (40 ms of emulated delay at least),
    // and the master resumes on it.
    assert!(safe > stop_at && safe < restart_at, "{:?}", m.events);
    assert!(
        session > restart_at + 30 && session < restart_at + 250,
        "{session}"
    );
    assert!(resume >= session && resume <= session + 2, "{:?}", m.events);
    assert_eq!(m.events.len(), 3, "{:?}", m.events);
    let safe_m = column(&m, "safe_m");
    assert!(safe_m[resume as usize..].iter().all(|&v| v == 0.0));
    // The master hears the new slave: round trips on its own clock within the emulated
    // U[0.04, 0.2] s each way.
    let rtt = column(&m, "rtt_eff");
    let late: Vec<f64> = rtt[resume as usize + 10..]
        .iter()
        .copied()
        .filter(|v| v.is_finite())
        .collect();
    assert!(late.len() > 1000, "{}", late.len());
    assert!(late.iter().all(|&v| (0.07..0.45).contains(&v)), "{late:?}");
    // The second slave follows the master's motion (its tick k2 is the master's
    // k2 + 650): in free motion (to 1.5 s, before the wall) both joints are those of the
    // unbroken simulated run within 2 mrad; in contact, where the restarted slave's
    // emulated delays are drawn afresh (its channel's stream starts again), the gap
    // stays bounded.
    let sim = teleop_core::sim::system::simulate(&s).unwrap();
    let sim_col = |name: &str| &sim.columns[sim.names.iter().position(|n| *n == name).unwrap()];
    let (q_m, q_s) = (column(&m, "q_m"), column(&sl2, "q_s"));
    let (sim_m, sim_s) = (sim_col("q_m"), sim_col("q_s"));
    for k in 750..1500 {
        let k2 = k - restart_at as usize;
        assert!(
            (q_m[k] - sim_m[k]).abs() < 2e-3,
            "{k}: {} {}",
            q_m[k],
            sim_m[k]
        );
        assert!(
            (q_s[k2] - sim_s[k]).abs() < 2e-3,
            "{k}: {} {}",
            q_s[k2],
            sim_s[k]
        );
    }
    let worst = q_s
        .iter()
        .enumerate()
        .skip(100)
        .filter_map(|(k2, q)| q_m.get(k2 + restart_at as usize).map(|r| (q - r).abs()))
        .fold(0.0, f64::max);
    assert!(worst < 0.15, "{worst}");
    // The new slave hears the master say it hears nothing (its link_up) until the master
    // has heard it back: in its safe state until then, a round trip after its start.
    let whats: Vec<&str> = sl2.events.iter().map(|e| e.what).collect();
    assert_eq!(whats, ["safe:peer_silent", "resume"], "{:?}", sl2.events);
    assert!(sl2.events[1].tick < 450, "{:?}", sl2.events);
    assert_eq!(m.stats.rx.rejected.total(), 0, "{:?}", m.stats.rx);
}
