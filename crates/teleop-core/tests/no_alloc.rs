//! Nothing on the per-tick path allocates, checked with a counting global allocator (this
//! test binary's own): the simulation's calls (`Channel::send/receive`,
//! `Device::step/measure`, `Operator::torque`, `Wall::torque`), `Ieaob::step`,
//! `DelayObserver::step` (every Padé order, and through its health check's recoveries),
//! the master and the slave ticks, the whole simulated system's tick with its scorer
//! (`sim::score::Scorer::push`), and the UDP link's encoding, MAC, decoding and receiving
//! (`net::auth::seal/open`, `net::link::Receiver`, `Link::send/poll` on 127.0.0.1). Each is
//! warmed up, the counter read, 10⁴ ticks run, and the counter must not have moved.

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use teleop_core::control::link::Controller;
use teleop_core::sim::channel::{Channel, ChannelSettings, DelayProcess, LossModel, Sequenced};
use teleop_core::sim::device::{Device, DeviceSettings};
use teleop_core::sim::rng::{self, Rng};
use teleop_core::sim::world::{Intent, Operator, Wall};

use nalgebra::Vector1;
use teleop_core::control::master::Master;
use teleop_core::control::packet::{FeedbackPacket, ForwardPacket};
use teleop_core::control::slave::Slave;
use teleop_core::estimation::delay_observer::{AnyDelayObserver, DelayObserverSettings};
use teleop_core::estimation::ieaob::{IeaobSettings, PhantomJoint1Ieaob, Side};
use teleop_core::model::PhantomJoint1;
use teleop_core::sim::scenarios::{direct, paper, paper_tuned};
use teleop_core::sim::system::{System as Teleop, SystemSettings};

const TICKS: u64 = 10_000;

/// Run `f` for `warm` ticks, then `TICKS` more, and return the allocations of the latter.
fn allocations_of(warm: u64, mut f: impl FnMut(u64)) -> u64 {
    for k in 0..warm {
        f(k);
    }
    let before = allocations();
    for k in warm..warm + TICKS {
        f(k);
    }
    allocations() - before
}

#[test]
fn ieaob_step_does_not_allocate() {
    let mut o = PhantomJoint1Ieaob::new(
        PhantomJoint1::default(),
        Side::Slave,
        IeaobSettings::phantom(Side::Slave, 1e-3),
    )
    .unwrap();
    let n = allocations_of(100, |k| {
        let t = k as f64 * 1e-3;
        o.step(&Vector1::new(0.1 * t.sin()), &Vector1::new(0.01 * t.cos()))
            .unwrap();
    });
    assert_eq!(n, 0);
}

/// Tick `k` of a sine `u` and its echo `y` from `hist.len()` ticks ago (0 before).
fn echo(hist: &mut [f64; 120], k: u64) -> (f64, f64) {
    let u = 0.3 * (k as f64 * 2e-3).sin();
    let i = k as usize % hist.len();
    let y = hist[i];
    hist[i] = u;
    (u, y)
}

#[test]
fn delay_observer_step_does_not_allocate() {
    for order in 1..=10 {
        let mut o = AnyDelayObserver::new(&DelayObserverSettings::new(order)).unwrap();
        let mut hist = [0.0_f64; 120];
        let n = allocations_of(500, |k| {
            let (u, y) = echo(&mut hist, k);
            // Jump the echo's delay now and then, so that re-acquisition runs too.
            let y = if (k / 3000) % 2 == 1 { y * 0.9 } else { y };
            o.step(u, y).unwrap();
        });
        assert_eq!(n, 0, "order {order}");
    }
}

#[test]
fn delay_observer_recovery_does_not_allocate() {
    // Bursts of absurd but plausible inputs (±1e6, the bound) blow the covariance up; the
    // health check recovers, from the bank's states or from the steady state.
    for (order, reacquire) in [(2, true), (2, false), (10, true)] {
        let mut s = DelayObserverSettings::new(order);
        s.reacquire = reacquire;
        let mut o = AnyDelayObserver::new(&s).unwrap();
        let mut hist = [0.0_f64; 120];
        let n = allocations_of(500, |k| {
            let (u, y) = echo(&mut hist, k);
            let (u, y) = if k % 2000 < 20 {
                let sign = if k % 2 == 0 { 1.0 } else { -1.0 };
                (1e6 * sign, -1e6 * sign)
            } else {
                (u, y)
            };
            o.step(u, y).unwrap();
        });
        assert_eq!(n, 0, "order {order}, reacquire {reacquire}");
        assert!(o.recoveries() > 0, "order {order}: the recovery ran");
    }
}

fn fb(k: u64, t_e: f64) -> FeedbackPacket {
    FeedbackPacket {
        seq: k,
        sent: k as f64 * 1e-3,
        q: 0.1 * (k as f64 * 1e-3).sin(),
        qd: 0.1 * (k as f64 * 1e-3).cos(),
        t_e,
        torque: 0.01,
        impulse: k as f64 * 1e-5,
        echo: Some(teleop_core::control::packet::Echo {
            seq: k.saturating_sub(100),
            sent: k.saturating_sub(100) as f64 * 1e-3,
            q: 0.1 * (k.saturating_sub(100) as f64 * 1e-3).sin(),
        }),
        aux: [0.0; 4],
        link_up: true,
    }
}

#[test]
fn master_tick_does_not_allocate() {
    for settings in [
        paper_tuned(0).master,
        paper(0).master,
        direct(paper_tuned(0)).master,
    ] {
        let mut m = Master::new(settings).unwrap();
        let n = allocations_of(500, |k| {
            let y = 0.1 * (k as f64 * 1e-3).sin();
            // A packet every 7 ticks, in contact half the time (the VIM's fit runs).
            let p = (k % 7 == 0).then(|| fb(k, if (k / 2000) % 2 == 1 { 0.05 } else { 0.0 }));
            m.step(y, p.as_ref()).unwrap();
        });
        assert_eq!(n, 0);
    }
}

#[test]
fn slave_tick_does_not_allocate() {
    let mut s = Slave::new(paper_tuned(0).slave).unwrap();
    let n = allocations_of(500, |k| {
        let p = (k % 5 == 0).then(|| ForwardPacket {
            seq: k,
            sent: k as f64 * 1e-3,
            q: 0.1 * (k as f64 * 1e-3).sin(),
            qd: 0.1 * (k as f64 * 1e-3).cos(),
            aux: [0.0; 4],
            link_up: true,
        });
        s.step(0.1 * (k as f64 * 1e-3 - 0.05).sin(), p.as_ref())
            .unwrap();
    });
    assert_eq!(n, 0);
}

/// The systems whose ticks are counted: the tuned A1 and the direct baseline, each long
/// enough (60 s) for the warm-up and the counted ticks.
fn long_systems() -> impl Iterator<Item = SystemSettings> {
    [paper_tuned(0), direct(paper_tuned(0))]
        .into_iter()
        .map(|mut s| {
            s.duration = 60.0;
            s
        })
}

#[test]
fn system_tick_does_not_allocate() {
    for s in long_systems() {
        let mut sys = Teleop::new(&s).unwrap();
        let n = allocations_of(1000, |_| {
            sys.tick().unwrap();
        });
        assert_eq!(n, 0);
    }
}

#[test]
fn system_tick_with_its_scorer_does_not_allocate() {
    use teleop_core::sim::score::{ScoreSettings, Scorer};
    for s in long_systems() {
        let mut sys = Teleop::new(&s).unwrap();
        let mut scorer = Scorer::new(&s, &ScoreSettings::default(), true).unwrap();
        let n = allocations_of(1000, |_| {
            let r = sys.tick().unwrap();
            scorer.push(&r, sys.fault().is_some());
        });
        assert_eq!(n, 0);
        assert!(scorer.finish().pos_rmse.is_finite());
    }
}

#[test]
fn system_tick_under_faults_does_not_allocate() {
    use teleop_core::sim::channel::LossModel;
    use teleop_core::sim::system::{SensorFault, SensorFaultKind};
    // Loss, duplication, corruption and an outage on both links, and every kind of sensor
    // fault, over ticks that go through the guard's every verdict, the safe states, the
    // blend back and the recoveries; the printed settings add the estimator trip and the
    // system's fault state.
    for settings in [paper_tuned(0), paper(0)] {
        let mut s = settings;
        s.duration = 12.0;
        for ch in [&mut s.forward, &mut s.feedback] {
            ch.loss = LossModel::Bernoulli { p: 0.3 };
            ch.duplicate = 0.1;
            ch.corrupt = 0.05;
            ch.outages = vec![(2.0, 3.0)];
        }
        s.master.safety.frozen_ticks = 20;
        s.slave.safety.frozen_ticks = 20;
        let fault = |start: f64, kind: SensorFaultKind| SensorFault {
            start,
            end: start + 0.3,
            kind,
        };
        s.master_sensor = vec![
            fault(4.0, SensorFaultKind::Nan),
            fault(5.0, SensorFaultKind::Offset(0.2)),
        ];
        s.slave_sensor = vec![
            fault(4.5, SensorFaultKind::Infinite),
            fault(5.5, SensorFaultKind::Frozen),
            fault(6.5, SensorFaultKind::Offset(10.0)),
        ];
        let mut sys = Teleop::new(&s).unwrap();
        let mut scorer = teleop_core::sim::score::Scorer::new(
            &s,
            &teleop_core::sim::score::ScoreSettings::default(),
            true,
        )
        .unwrap();
        let mut at = Vec::with_capacity(16);
        let n = allocations_of(1000, |k| {
            let before = allocations();
            let r = sys.tick().unwrap();
            scorer.push(&r, sys.fault().is_some());
            if allocations() != before && at.len() < 16 {
                at.push(k);
            }
        });
        assert_eq!(n, 0, "allocations at ticks {at:?} ({:?})", sys.fault());
    }
}

#[test]
fn net_encode_mac_decode_and_receive_do_not_allocate() {
    use teleop_core::net::auth::{open, seal, Key};
    use teleop_core::net::link::{LinkSettings, MasterLink, Receiver, SlaveLink};
    use teleop_core::net::wire::{Ids, MAX_LEN};
    let key = Key::new(&[7u8; 32]).unwrap();
    for k in [Some(&key), None] {
        // With the handshake: the datagrams have heard the receiver's own session, 5.
        let mut rx: Receiver<FeedbackPacket> =
            Receiver::new(k.cloned(), 0.5, true).unwrap().with_own(5);
        let ids = Ids {
            session: 99,
            heard: 5,
        };
        let n = allocations_of(100, |t| {
            let mut buf = [0u8; MAX_LEN];
            let len = seal(&fb(t, 0.01), ids, k, &mut buf);
            let d = open::<FeedbackPacket>(&buf[..len], k, true).unwrap();
            assert_eq!(d.packet.seq, t);
            rx.receive(&buf[..len], t as f64 * 1e-3).unwrap();
            // Refused ones too: a damaged datagram, a replay, a wrong size.
            buf[40] ^= 1;
            assert!(rx.receive(&buf[..len], t as f64 * 1e-3).is_err());
            buf[40] ^= 1;
            assert!(rx.receive(&buf[..len], t as f64 * 1e-3).is_err() == k.is_some());
            assert!(rx.receive(&buf[..len - 1], t as f64 * 1e-3).is_err());
        });
        assert_eq!(n, 0);
    }
    // A real link on loopback: send and poll (sockets made before counting).
    let local = "127.0.0.1:0".parse().unwrap();
    let mut m = MasterLink::new(&LinkSettings::new(local, local, 0.5), Some(key.clone())).unwrap();
    let mut s = SlaveLink::new(&LinkSettings::new(local, local, 0.5), Some(key)).unwrap();
    s.set_peer(m.local_addr().unwrap()).unwrap();
    m.set_peer(s.local_addr().unwrap()).unwrap();
    let n = allocations_of(100, |t| {
        let now = t as f64 * 1e-3;
        m.send(
            &ForwardPacket {
                seq: t,
                sent: now,
                ..ForwardPacket::default()
            },
            now,
        );
        s.send(&fb(t, 0.0), now);
        s.poll(now);
        m.poll(now);
    });
    assert_eq!(n, 0);
    assert!(m.rx_stats().packets_accepted > 0 && s.rx_stats().packets_accepted > 0);
}

thread_local! {
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

fn count() {
    let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
}

fn allocations() -> u64 {
    ALLOCATIONS.with(Cell::get)
}

struct Counting;

// SAFETY: every call is forwarded unchanged to the system allocator.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[derive(Debug, Clone, Copy)]
struct Packet {
    seq: u64,
    q: f64,
}

impl Sequenced for Packet {
    fn seq(&self) -> u64 {
        self.seq
    }
}

#[test]
fn per_tick_calls_do_not_allocate() {
    // The counter works.
    let probe = allocations();
    drop(std::hint::black_box(Vec::<u8>::with_capacity(16)));
    assert!(allocations() > probe);

    let dt = 1e-3;
    let delays = [
        DelayProcess::Uniform {
            low: 0.04,
            high: 0.2,
        },
        DelayProcess::Piecewise {
            times: vec![0.0, 1.0],
            delays: vec![0.05, 0.01],
        },
        DelayProcess::RandomWalk {
            initial: 0.1,
            sigma: 0.5,
            low: 0.04,
            high: 0.2,
        },
        DelayProcess::Trace {
            delays: vec![0.01, 0.03, 0.02],
        },
    ];
    for delay in delays {
        let settings = ChannelSettings {
            delay,
            loss: LossModel::GilbertElliott {
                p_good_to_bad: 0.01,
                p_bad_to_good: 0.1,
                loss_good: 0.01,
                loss_bad: 0.5,
            },
            duplicate: 0.2,
            outages: Vec::new(),
            corrupt: 0.0,
        };
        let mut forward: Channel<Packet> =
            Channel::new(&settings, dt, Rng::new(1, rng::STREAM_FORWARD), "forward").unwrap();
        let mut master = Device::new(
            DeviceSettings {
                noise_sigma: 1e-4,
                ..DeviceSettings::phantom()
            },
            Rng::new(1, rng::STREAM_MASTER_ENCODER),
            "master",
        )
        .unwrap();
        let mut slave = Device::new(
            DeviceSettings::phantom(),
            Rng::new(1, rng::STREAM_SLAVE_ENCODER),
            "slave",
        )
        .unwrap();
        let operator = Operator {
            k_h: 0.5,
            b_h: 0.02,
            intent: Intent::fig4(),
            release_at: None,
        };
        let wall = Wall {
            position: 0.25,
            k_e: 0.5,
            b_e: 0.01,
        };

        let before = allocations();
        let mut target = 0.0;
        for tick in 0..3000u64 {
            let t = tick as f64 * dt;
            let y = master.measure();
            forward.send(tick, Packet { seq: tick, q: y });
            if let Some(p) = forward.receive(tick) {
                target = p.q;
            }
            master.step(t, dt, 0.0, |ts, q, qd| operator.torque(ts, q, qd));
            let u = 0.5 * (target - slave.measure()) - 0.02 * slave.qd();
            slave.step(t, dt, u, |_, q, qd| -wall.torque(q, qd));
        }
        // Skipped ticks take the overdue path.
        for tick in (3000..6000u64).step_by(250) {
            forward.send(tick, Packet { seq: tick, q: 0.0 });
            forward.receive(tick);
        }
        let after = allocations();
        assert_eq!(after - before, 0, "{} allocations", after - before);
        assert!(forward.delivered() > 0);
        assert!(master.q() > 0.1);
    }
}

#[test]
fn net_nodes_and_the_real_time_loop_do_not_allocate_per_tick() {
    use teleop_core::net::rt::{Flow, LoopSettings, RtLoop};
    // A master and a slave over a keyed link on 127.0.0.1, emulation on, stepped in this
    // thread as fast as they go (the loop's sleeping is apart, below).
    let mut s = paper_tuned(0);
    s.duration = 10.2;
    let key = teleop_core::net::Key::new(&[3u8; 32]).unwrap();
    let (mut m, mut sl) =
        common::connected_nodes(&s, &common::loopback(), (Some(key.clone()), Some(key)));
    let n = allocations_of(100, |k| {
        let now = k as f64 * 1e-3;
        assert_eq!(m.tick(k, now, false), Flow::Continue);
        assert_eq!(sl.tick(k, now, false), Flow::Continue);
    });
    assert_eq!(n, 0, "{n} allocations");
    // With U[0.04, 0.2] s per packet most are overtaken on the emulated network and only
    // the freshest due is sent: some 10 % of the ticks.
    let (rm, rs) = (m.link().rx_stats(), sl.link().rx_stats());
    assert!(
        rm.packets_accepted > 500 && rs.packets_accepted > 500,
        "{rm:?} {rs:?}"
    );
    assert_eq!(rm.packets_rx, rm.packets_accepted);

    let mut rt = RtLoop::new(LoopSettings::new(1e-3)).unwrap();
    let mut at_10 = 0;
    let mut extra = 0;
    rt.run(None, 200, |k, _| {
        if k == 10 {
            at_10 = allocations();
        } else if k == 199 {
            extra = allocations() - at_10;
        }
        Flow::Continue
    });
    assert_eq!(extra, 0);
}
