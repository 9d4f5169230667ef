//! One side of the teleoperator as a process of its own: its controller, its device
//! backend and its end of the UDP link, run by the real-time loop.
//!
//! Each tick `k` (time `t = k·dt` from the run's epoch) a [`Node`]:
//! 1. reads the encoder ([`Backend::read`]);
//! 2. drains the link ([`Link::poll`]): the peer's freshest packet if a fresher one came;
//! 3. steps the controller ([`Controller::step`]), which gives the torque and the packet;
//! 4. sends the packet: at once, or, with emulation, through the scenario's channel model
//!    for this direction ([`Channel`], the simulation's own code on the tick clock): the
//!    packet is put on the channel at `k`, and each tick the packet the channel delivers
//!    (the freshest due by then, as the simulated receiver would keep) is sent;
//! 5. writes the torque ([`Backend::write`]) and records the side's columns of
//!    [`TickRecord`] (preallocated for the run).
//!
//! A controller's error stops it for good, as in the simulation: the device is held from
//! its encoder ([`Limited::hold`]) and nothing is sent. A stop request (the caller's
//! flag: SIGINT or SIGTERM in the CLI), and the end of the run, ramp the torque from the
//! controller's to the hold over the scenario's `safety.ramp`, send nothing more, release
//! the device and return the log. A peer silent for `t_max` puts the controller in its
//! own safe state (its watchdog), which the events record. A restarted peer (a new
//! session, taken after more than `t_max` of silence, [`super::auth::SessionGate`]) is
//! taken at once: the link and the controller forget the old stream's packet and
//! sequence window ([`Controller::new_session`]; the event `"peer_session"`), and the
//! side leaves its safe state as soon as the new stream's packets arrive.
//!
//! Phase: the slave's tick `k` falls half a tick after the master's (`NodeSide::PHASE`).
//! A forward packet the master's emulator delivers at its tick `k` is then taken by the
//! slave at its tick `k`, and a feedback packet the slave's delivers at `k` by the master
//! at `k + 1`, whatever the order in which the scheduler wakes the two processes, as long
//! as each wakes within half a tick of its release. With the same seed, two nodes on the
//! real clock are thus the simulated system with one tick more feedback delay (exactly,
//! when stepped in lockstep: `tests/net_node.rs`); woken in a random order instead, each
//! packet would take a random extra tick.
//!
//! Times: the packets' send times are `k·dt` on the sender's own tick clock. Two nodes
//! given the same epoch on one host (`CLOCK_MONOTONIC` is shared by its processes) have
//! the same tick clock, so the ages a receiver logs (`t1_eff`, `t2_eff`) are one-way
//! delays; across hosts they hold the difference of the clocks too, unless the clocks are
//! synchronised (PTP). The round trip (`rtt_eff`, the delay observer's input) is on the
//! master's clock alone and needs no synchronisation.

use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, Ordering};

use super::backend::{Backend, SimJoint, Truth};
use super::link::{Link, LinkSettings, RxStats, TxStats};
use super::rt::{Flow, LoopSettings, LoopStats, RtLoop};
use super::wire::Wire;
use super::Key;
use crate::control::any::{BaselineKind, Limited, MasterController, SlaveController};
use crate::control::link::{Controller, MasterSide, Side, SlaveSide};
use crate::control::master::MasterOutputs;
use crate::control::slave::SlaveOutputs;
use crate::sim::channel::{Channel, ChannelSettings};
use crate::sim::memory;
use crate::sim::rng::{Rng, STREAM_FEEDBACK, STREAM_FORWARD};
use crate::sim::system::{
    run_ticks, safe_event, Event, SensorFault, System, SystemSettings, TickRecord,
};
use crate::{validate, Error, Result};

/// The columns of [`TickRecord`] the master records (the rest are the slave's).
pub const MASTER_COLUMNS: &[&str] = &[
    "t",
    "q_intent",
    "q_m",
    "qd_m",
    "q_m_meas",
    "q_m_hat",
    "qd_m_hat",
    "t_h",
    "t_h_hat",
    "t_e_recv",
    "t_ve",
    "t_ve_delayed",
    "t_fb",
    "t_sliding",
    "sigma",
    "t_m",
    "t1_true",
    "t2_eff",
    "rtt_eff",
    "tau_hat",
    "m_hat_m",
    "vv_hat_m",
    "vc_hat_m",
    "m_sd_m",
    "vv_sd_m",
    "vc_sd_m",
    "m_hat_v",
    "vv_hat_v",
    "vc_hat_v",
    "m_sd_v",
    "vv_sd_v",
    "vc_sd_v",
    "qdd_hat_m",
    "qdd_hat_v",
    "qd_hat_v",
    "q_v",
    "qd_v",
    "ke_hat",
    "xc_hat",
    "be_hat",
    "safe_m",
    "t_m_cmd",
];

/// The columns of [`TickRecord`] the slave records (`t` too, on its own tick clock).
pub const SLAVE_COLUMNS: &[&str] = &[
    "t",
    "q_s",
    "qd_s",
    "q_s_meas",
    "q_s_hat",
    "qd_s_hat",
    "q_m_recv",
    "qd_m_recv",
    "t_e",
    "t_e_hat",
    "t_s",
    "t2_true",
    "t1_eff",
    "m_hat_s",
    "vv_hat_s",
    "vc_hat_s",
    "m_sd_s",
    "vv_sd_s",
    "vc_sd_s",
    "qdd_hat_s",
    "contact",
    "safe_s",
    "t_s_cmd",
];

/// Most events a node keeps (the rest are counted, [`NodeStats::events_dropped`]).
pub const MAX_EVENTS: usize = 4096;

/// How a node runs, beyond its scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct NodeSettings {
    /// The local address to bind.
    pub bind: SocketAddr,
    /// The peer's address.
    pub peer: SocketAddr,
    /// Pass each packet sent through the scenario's channel model (on by default).
    pub emulate: bool,
    /// Allow a link without a key off the loopback addresses.
    pub insecure: bool,
    /// The epoch of tick 0, s of [`super::rt::monotonic`] (give both sides the same one); `None`:
    /// when the loop starts.
    pub start_at: Option<f64>,
    /// Spin this long before each release, s (0: none, the default).
    pub spin: f64,
    /// Ask for `SCHED_FIFO` and locked memory.
    pub realtime: bool,
    /// Most datagrams read a tick (256 by default).
    pub max_per_poll: usize,
}

impl NodeSettings {
    /// Bind `bind`, talk to `peer`; emulation on, no spinning, not real-time, not
    /// insecure, the epoch when the loop starts.
    pub fn new(bind: SocketAddr, peer: SocketAddr) -> Self {
        Self {
            bind,
            peer,
            emulate: true,
            insecure: false,
            start_at: None,
            spin: 0.0,
            realtime: false,
            max_per_poll: 256,
        }
    }
}

/// The counts of a side's emulated channel.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ChannelCounts {
    /// Packets put on the channel.
    pub sent: u64,
    /// Copies lost.
    pub lost: u64,
    /// Packets duplicated.
    pub duplicated: u64,
    /// Packets delivered (and so sent on the socket).
    pub delivered: u64,
    /// Arrivals not fresher than one delivered before (not sent).
    pub stale: u64,
    /// Copies lost to an outage.
    pub outage_lost: u64,
    /// Copies corrupted.
    pub corrupted: u64,
}

/// What a node measured and counted.
#[derive(Debug, Clone, PartialEq)]
pub struct NodeStats {
    /// The real-time loop's measures (ticks run, the ramp's included).
    pub timing: LoopStats,
    /// The link's receiving counts.
    pub rx: RxStats,
    /// The link's sending counts.
    pub tx: TxStats,
    /// The address bound.
    pub local_addr: SocketAddr,
    /// The peer's address.
    pub peer: SocketAddr,
    /// Whether the link is keyed.
    pub keyed: bool,
    /// The emulated channel's counts, with emulation.
    pub channel: Option<ChannelCounts>,
    /// Ticks recorded.
    pub ticks_recorded: u64,
    /// The tick at which a stop was asked for, if one was.
    pub stop_tick: Option<u64>,
    /// Events beyond [`MAX_EVENTS`], not kept.
    pub events_dropped: u64,
    /// The device backend's name.
    pub backend: &'static str,
}

/// A node's log: its columns, events, fault and counts.
#[derive(Debug, Clone)]
pub struct NodeLog {
    /// `"master"` or `"slave"`.
    pub side: &'static str,
    /// Column names (those of the side's list the controller has, in [`TickRecord`]
    /// order).
    pub names: Vec<&'static str>,
    /// One column per name, each of [`NodeStats::ticks_recorded`] values.
    pub columns: Vec<Vec<f64>>,
    /// Safe-state entries and exits, the fault, the stop; in order.
    pub events: Vec<Event>,
    /// The tick and error that stopped the controller, if any.
    pub fault: Option<(u64, Error)>,
    /// What was measured and counted.
    pub stats: NodeStats,
}

/// What a node's tick hands to its side's record.
#[derive(Debug, Clone, Copy)]
pub struct TickInputs {
    /// The tick's time, s.
    pub t: f64,
    /// The encoder reading.
    pub y: f64,
    /// The plant's truth, from a simulated backend.
    pub truth: Option<Truth>,
    /// The torque commanded.
    pub cmd: f64,
    /// The torque applied.
    pub applied: f64,
    /// The emulated delay drawn for the packet sent this tick (NaN: lost, none sent, or
    /// no emulation).
    pub true_delay: f64,
    /// Whether the controller ran this tick (not stopped by a fault or a stop request).
    pub live: bool,
}

/// A side a node can run: [`MasterSide`] or [`SlaveSide`].
pub trait NodeSide: Side {
    /// Its controller (behind the soft limits, [`Limited`]).
    type Ctl: core::fmt::Debug;
    /// `"master"` or `"slave"`.
    const NAME: &'static str;
    /// The columns it records.
    const COLUMNS: &'static [&'static str];
    /// The channel stream of the packets it sends (as the simulated system's).
    const STREAM: u64;
    /// Where its ticks fall after the epoch, in ticks: 0 at the master, ½ at the slave,
    /// so that each side takes the other's packets at a tick fixed by the tick clock,
    /// not by which process the scheduler wakes first (see the module documentation).
    const PHASE: f64;
    /// Its controller from the settings.
    fn controller(s: &SystemSettings) -> Result<Limited<Self::Ctl>>;
    /// Its simulated joint from the settings.
    fn joint(s: &SystemSettings) -> Result<SimJoint>;
    /// The sensor faults injected into its encoder (the simulated joint's).
    fn sensor(s: &SystemSettings) -> &[SensorFault];
    /// The channel of the packets it sends.
    fn outgoing(s: &SystemSettings) -> &ChannelSettings;
    /// The record of a tick: its columns set, the others NaN.
    fn record(i: &TickInputs, ctl: &Limited<Self::Ctl>) -> TickRecord;
    /// Its safe-state code this tick (as `safe_m`/`safe_s`), NaN without a watchdog.
    fn safe(ctl: &Limited<Self::Ctl>) -> f64;
}

fn truth_or_nan(t: Option<Truth>) -> Truth {
    t.unwrap_or(Truth {
        q: f64::NAN,
        qd: f64::NAN,
        external: f64::NAN,
        intent: f64::NAN,
        contact: f64::NAN,
    })
}

impl NodeSide for MasterSide {
    type Ctl = MasterController;
    const NAME: &'static str = "master";
    const COLUMNS: &'static [&'static str] = MASTER_COLUMNS;
    const STREAM: u64 = STREAM_FORWARD;
    const PHASE: f64 = 0.0;

    fn controller(s: &SystemSettings) -> Result<Limited<MasterController>> {
        crate::control::any::AnyMaster::new(s.master.clone(), s.baseline.as_ref())
    }

    fn joint(s: &SystemSettings) -> Result<SimJoint> {
        SimJoint::master(s)
    }

    fn sensor(s: &SystemSettings) -> &[SensorFault] {
        &s.master_sensor
    }

    fn outgoing(s: &SystemSettings) -> &ChannelSettings {
        &s.forward
    }

    fn record(i: &TickInputs, ctl: &Limited<MasterController>) -> TickRecord {
        let nan = MasterOutputs::nan();
        let mo = if i.live { ctl.outputs() } else { &nan };
        let held = if i.live { ctl.held() } else { None };
        let tr = truth_or_nan(i.truth);
        TickRecord {
            t: i.t,
            q_intent: tr.intent,
            q_m: tr.q,
            qd_m: tr.qd,
            q_m_meas: i.y,
            t_h: tr.external,
            t_m: i.applied,
            t1_true: i.true_delay,
            t2_eff: held.map_or(f64::NAN, |p| i.t - p.sent),
            rtt_eff: held.and_then(|p| p.echo).map_or(f64::NAN, |e| i.t - e.sent),
            safe_m: if i.live { mo.safe } else { 4.0 },
            t_m_cmd: i.cmd,
            ..TickRecord::nan()
        }
        .with_master(mo)
    }

    fn safe(ctl: &Limited<MasterController>) -> f64 {
        ctl.outputs().safe
    }
}

impl NodeSide for SlaveSide {
    type Ctl = SlaveController;
    const NAME: &'static str = "slave";
    const COLUMNS: &'static [&'static str] = SLAVE_COLUMNS;
    const STREAM: u64 = STREAM_FEEDBACK;
    const PHASE: f64 = 0.5;

    fn controller(s: &SystemSettings) -> Result<Limited<SlaveController>> {
        crate::control::any::AnySlave::new(s.slave.clone(), s.baseline.as_ref())
    }

    fn joint(s: &SystemSettings) -> Result<SimJoint> {
        SimJoint::slave(s)
    }

    fn sensor(s: &SystemSettings) -> &[SensorFault] {
        &s.slave_sensor
    }

    fn outgoing(s: &SystemSettings) -> &ChannelSettings {
        &s.feedback
    }

    fn record(i: &TickInputs, ctl: &Limited<SlaveController>) -> TickRecord {
        let nan = SlaveOutputs::nan();
        let so = if i.live { ctl.outputs() } else { &nan };
        let held = if i.live { ctl.held() } else { None };
        let tr = truth_or_nan(i.truth);
        TickRecord {
            t: i.t,
            q_s: tr.q,
            qd_s: tr.qd,
            q_s_meas: i.y,
            t_e: tr.external,
            t_s: i.applied,
            t2_true: i.true_delay,
            t1_eff: held.map_or(f64::NAN, |p| i.t - p.sent),
            contact: tr.contact,
            safe_s: if i.live { so.safe } else { 4.0 },
            t_s_cmd: i.cmd,
            ..TickRecord::nan()
        }
        .with_slave(so)
    }

    fn safe(ctl: &Limited<SlaveController>) -> f64 {
        ctl.outputs().safe
    }
}

/// One side run tick by tick (see the module documentation): [`Node::tick`] is what the
/// real-time loop calls; it allocates nothing.
#[derive(Debug)]
pub struct Node<S: NodeSide, B: Backend>
where
    S::Tx: Wire,
    S::Rx: Wire,
{
    dt: f64,
    ticks: u64,
    ramp_ticks: u64,
    start_at: Option<f64>,
    ctl: Limited<S::Ctl>,
    backend: B,
    link: Link<S::Tx, S::Rx>,
    channel: Option<Channel<S::Tx>>,
    keep: Vec<usize>,
    names: Vec<&'static str>,
    columns: Vec<Vec<f64>>,
    events: Vec<Event>,
    events_dropped: u64,
    fault: Option<(u64, Error)>,
    /// The tick the ramp to the hold began and the torque it starts from.
    stopping: Option<(u64, f64)>,
    stop_tick: Option<u64>,
    last_cmd: f64,
    last_safe: f64,
    recorded: u64,
    /// The peer's session changes the controller has been told of.
    sessions: u64,
    done: bool,
}

impl<S: NodeSide, B: Backend> Node<S, B>
where
    S::Tx: Wire,
    S::Rx: Wire,
    Limited<S::Ctl>: Controller<S>,
{
    /// A node of side `S` for the system `s` (validated as the simulated system's), with
    /// the link of `node` under `key`, driving `backend`; its log preallocated for the
    /// run's `round(duration/dt)` ticks. Errors: the settings' ([`Error::Config`] naming
    /// the field), the link's ([`Link::new`]: `"bind"`, `"key_file"`), `"duration"` when
    /// the log does not fit in memory, `"spin"`, `"start_at"`.
    pub fn new(
        s: &SystemSettings,
        node: &NodeSettings,
        key: Option<Key>,
        backend: B,
    ) -> Result<Self> {
        // Every check of a simulated run, then this side's parts.
        System::new(s)?;
        let ticks = run_ticks(s.dt, s.duration)? as u64;
        if let Some(t) = node.start_at {
            validate::positive("start_at", t)?;
        }
        let ctl = S::controller(s)?;
        let a1 = s.baseline.is_none();
        let aux = matches!(
            s.baseline.as_ref().map(|b| &b.kind),
            Some(BaselineKind::Wave(_) | BaselineKind::Tdpa(_))
        );
        let mut ls = LinkSettings::new(node.bind, node.peer, s.master.safety.t_max);
        ls.aux = aux;
        ls.insecure = node.insecure;
        ls.max_per_poll = node.max_per_poll;
        let link = Link::new(&ls, key)?;
        let channel = if node.emulate {
            Some(Channel::new(
                S::outgoing(s),
                s.dt,
                Rng::new(s.seed, S::STREAM),
                if S::NAME == "master" {
                    "forward"
                } else {
                    "feedback"
                },
            )?)
        } else {
            None
        };
        let keep: Vec<usize> = TickRecord::recorded_by(a1)
            .into_iter()
            .filter(|&i| S::COLUMNS.contains(&TickRecord::NAMES[i]))
            .collect();
        let names: Vec<&'static str> = keep.iter().map(|&i| TickRecord::NAMES[i]).collect();
        let columns = memory::columns(names.len(), ticks).map_err(|bytes| {
            Error::config(
                "duration",
                s.duration,
                format!(
                    "the log of {ticks} ticks x {} columns needs {}, which is not available",
                    names.len(),
                    memory::bytes_text(bytes)
                ),
            )
        })?;
        let ramp_ticks = ((s.master.safety.ramp / s.dt).round() as u64).max(1);
        Ok(Self {
            dt: s.dt,
            ticks,
            ramp_ticks,
            start_at: node.start_at,
            ctl,
            backend,
            link,
            channel,
            keep,
            names,
            columns,
            events: Vec::with_capacity(MAX_EVENTS),
            events_dropped: 0,
            fault: None,
            stopping: None,
            stop_tick: None,
            last_cmd: 0.0,
            last_safe: 0.0,
            recorded: 0,
            sessions: 0,
            done: false,
        })
    }

    /// The ticks of the run (recorded), without the ramp after its end.
    pub fn ticks(&self) -> u64 {
        self.ticks
    }

    /// The most ticks the loop runs: the run's and the ramp after it.
    pub fn max_ticks(&self) -> u64 {
        self.ticks + self.ramp_ticks
    }

    /// The address bound.
    pub fn local_addr(&self) -> Result<SocketAddr> {
        self.link.local_addr()
    }

    /// Send to `peer` from now on (two nodes on ephemeral ports, made before either
    /// runs, learn each other's address); [`Link::set_peer`]'s errors.
    pub fn set_peer(&mut self, peer: SocketAddr) -> Result<()> {
        self.link.set_peer(peer)
    }

    /// The device backend.
    pub fn backend(&self) -> &B {
        &self.backend
    }

    /// The link.
    pub fn link(&self) -> &Link<S::Tx, S::Rx> {
        &self.link
    }

    /// Whether the node has finished (its ramp done, the device released).
    pub fn done(&self) -> bool {
        self.done
    }

    fn event(&mut self, tick: u64, side: &'static str, what: &'static str) {
        if self.events.len() < MAX_EVENTS {
            self.events.push(Event { tick, side, what });
        } else {
            self.events_dropped = self.events_dropped.saturating_add(1);
        }
    }

    /// Tick `k`, at `now` (s since the epoch, for the link's session rule); `stop`: a stop
    /// was asked for. [`Flow::Stop`] once the ramp after a stop or the run's end is done.
    /// Allocates nothing.
    pub fn tick(&mut self, k: u64, now: f64, stop: bool) -> Flow {
        if self.done {
            return Flow::Stop;
        }
        let t = k as f64 * self.dt;
        let y = self.backend.read(t);
        let truth = self.backend.truth(t);
        let fresh = self.link.poll(now);
        let sessions = self.link.receiver().gate().changes();
        if sessions != self.sessions {
            // The peer restarted (a new session, authenticated, after more than t_max of
            // silence): its stream numbers from 0, and the controller takes it at once.
            self.sessions = sessions;
            self.ctl.new_session();
            self.event(k, S::NAME, "peer_session");
        }
        if self.stopping.is_none() && (stop || k >= self.ticks) {
            if k < self.ticks {
                self.stop_tick = Some(k);
                self.event(k, S::NAME, "stop");
            }
            let from = if self.last_cmd.is_finite() {
                self.last_cmd
            } else {
                0.0
            };
            self.stopping = Some((k, from));
        }
        let mut tx = None;
        let cmd = if let Some((k0, from)) = self.stopping {
            let hold = self.ctl.hold(y);
            let a = ((k - k0 + 1) as f64 / self.ramp_ticks as f64).min(1.0);
            from + a * (hold - from)
        } else if self.fault.is_some() {
            self.ctl.hold(y)
        } else {
            match self.ctl.step(y, fresh.as_ref()) {
                Ok((u, p)) => {
                    tx = Some(p);
                    u
                }
                Err(e) => {
                    self.fault = Some((k, e));
                    self.event(k, "system", "fault");
                    self.ctl.hold(y)
                }
            }
        };
        let mut true_delay = f64::NAN;
        match &mut self.channel {
            Some(ch) => {
                if let Some(p) = tx {
                    ch.send(k, p);
                    true_delay = ch.last_true_delay();
                }
                // The packets already on the emulated network still arrive after a stop.
                if let Some(p) = ch.receive(k) {
                    self.link.send(&p, now);
                }
            }
            None => {
                if let Some(p) = tx {
                    self.link.send(&p, now);
                }
            }
        }
        let applied = self.backend.write(t, cmd);
        self.last_cmd = cmd;
        let live = self.fault.is_none() && self.stopping.is_none();
        if live {
            let code = S::safe(&self.ctl);
            let before = self.last_safe;
            if code.is_finite() {
                if (code == 0.0) != (before == 0.0) {
                    self.event(k, S::NAME, safe_event(code));
                }
                self.last_safe = code;
            }
        }
        if k < self.ticks {
            let rec = S::record(
                &TickInputs {
                    t,
                    y,
                    truth,
                    cmd,
                    applied,
                    true_delay,
                    live,
                },
                &self.ctl,
            );
            let values = rec.values();
            for (c, &i) in self.columns.iter_mut().zip(&self.keep) {
                if c.len() < c.capacity() {
                    c.push(values[i]);
                }
            }
            self.recorded += 1;
        }
        if let Some((k0, _)) = self.stopping {
            if k + 1 >= k0 + self.ramp_ticks {
                self.backend.release();
                self.done = true;
                return Flow::Stop;
            }
        }
        Flow::Continue
    }

    /// The log, with the loop's measures `timing`.
    pub fn finish(mut self, timing: LoopStats) -> NodeLog {
        self.backend.release();
        let local_addr = self.link.local_addr().unwrap_or(self.link.peer());
        let channel = self.channel.as_ref().map(|c| ChannelCounts {
            sent: c.sent(),
            lost: c.lost(),
            duplicated: c.duplicated(),
            delivered: c.delivered(),
            stale: c.stale(),
            outage_lost: c.outage_lost(),
            corrupted: c.corrupted(),
        });
        let n = self.recorded as usize;
        for c in &mut self.columns {
            c.truncate(n);
        }
        NodeLog {
            side: S::NAME,
            names: self.names,
            columns: self.columns,
            events: self.events,
            fault: self.fault,
            stats: NodeStats {
                timing,
                rx: *self.link.rx_stats(),
                tx: *self.link.tx_stats(),
                local_addr,
                peer: self.link.peer(),
                keyed: self.link.receiver().keyed(),
                channel,
                ticks_recorded: self.recorded,
                stop_tick: self.stop_tick,
                events_dropped: self.events_dropped,
                backend: self.backend.name(),
            },
        }
    }

    /// Run the node on the calling thread at its tick until the run and its ramp are
    /// done, or `stop` is set and the ramp after it is done; the loop's settings from
    /// `spin` and `realtime` of `node` (the node's own were fixed at construction).
    pub fn run(mut self, loop_settings: LoopSettings, stop: &AtomicBool) -> Result<NodeLog> {
        let mut rt = RtLoop::new(loop_settings)?;
        let epoch = self.start_at.map(|e| e + S::PHASE * self.dt);
        let max = self.max_ticks();
        rt.run(epoch, max, |k, now| {
            self.tick(k, now, stop.load(Ordering::Relaxed))
        });
        let timing = rt.stats().clone();
        Ok(self.finish(timing))
    }
}

/// The loop settings of a node of `s` with `node`'s spinning and real-time request.
pub fn loop_settings(s: &SystemSettings, node: &NodeSettings) -> LoopSettings {
    let mut l = LoopSettings::new(s.dt);
    l.spin = node.spin;
    l.realtime = node.realtime;
    l
}

/// Run side `S` of `s` with `backend` (see [`Node`]) until the end or `stop`.
pub fn run_side<S: NodeSide, B: Backend>(
    s: &SystemSettings,
    node: &NodeSettings,
    key: Option<Key>,
    backend: B,
    stop: &AtomicBool,
) -> Result<NodeLog>
where
    S::Tx: Wire,
    S::Rx: Wire,
    Limited<S::Ctl>: Controller<S>,
{
    let ls = loop_settings(s, node);
    ls.validate()?;
    Node::<S, B>::new(s, node, key, backend)?.run(ls, stop)
}

/// Run the master of `s` on the simulated joint with its operator, over the link of
/// `node` (see [`Node`]), until the run's end or `stop`.
pub fn run_master(
    s: &SystemSettings,
    node: &NodeSettings,
    key: Option<Key>,
    stop: &AtomicBool,
) -> Result<NodeLog> {
    run_side::<MasterSide, _>(s, node, key, SimJoint::master(s)?, stop)
}

/// Run the slave of `s` on the simulated joint against its wall, over the link of `node`
/// (see [`Node`]), until the run's end or `stop`.
pub fn run_slave(
    s: &SystemSettings,
    node: &NodeSettings,
    key: Option<Key>,
    stop: &AtomicBool,
) -> Result<NodeLog> {
    run_side::<SlaveSide, _>(s, node, key, SimJoint::slave(s)?, stop)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_two_sides_record_every_column_between_them() {
        for name in TickRecord::NAMES {
            let m = MASTER_COLUMNS.contains(name);
            let s = SLAVE_COLUMNS.contains(name);
            if *name == "t" {
                assert!(m && s);
            } else {
                assert!(m != s, "{name}: master {m}, slave {s}");
            }
        }
        for name in MASTER_COLUMNS.iter().chain(SLAVE_COLUMNS) {
            assert!(TickRecord::NAMES.contains(name), "{name}");
        }
    }
}
