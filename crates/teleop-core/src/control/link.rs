//! What every controller of one side shares: the side it is on ([`Side`]: the packets it
//! takes and sends, what it logs), its end of the link ([`LinkEnd`]: the freshest packet
//! held, what was dropped, the ticks done, the outputs of the last one, the torque impulse
//! a slave reports) and the interface a loop drives it through ([`Controller`]).

use crate::control::master::MasterOutputs;
use crate::control::packet::{Echo, FeedbackPacket, ForwardPacket, Held, Receipt, Sequenced, AUX};
use crate::control::slave::SlaveOutputs;
use crate::Result;

/// One side of the link: the packets a controller there receives and sends, and what its
/// tick computes ([`MasterSide`], [`SlaveSide`]: types with no values, that only name
/// these).
pub trait Side: 'static {
    /// The packets it receives.
    type Rx: Sequenced + core::fmt::Debug;
    /// The packets it sends.
    type Tx;
    /// What a tick computed, for logging (NaN where the controller has no such value).
    type Outputs: core::fmt::Debug + Clone;
}

/// The master's side: it receives [`FeedbackPacket`]s, sends [`ForwardPacket`]s and logs
/// [`MasterOutputs`].
#[derive(Debug, Clone, Copy)]
pub enum MasterSide {}

impl Side for MasterSide {
    type Rx = FeedbackPacket;
    type Tx = ForwardPacket;
    type Outputs = MasterOutputs;
}

/// The slave's side: it receives [`ForwardPacket`]s, sends [`FeedbackPacket`]s and logs
/// [`SlaveOutputs`].
#[derive(Debug, Clone, Copy)]
pub enum SlaveSide {}

impl Side for SlaveSide {
    type Rx = ForwardPacket;
    type Tx = FeedbackPacket;
    type Outputs = SlaveOutputs;
}

/// One side's end of the link (see the module documentation).
#[derive(Debug, Clone)]
pub struct LinkEnd<S: Side> {
    /// The freshest packet received (its sequence window, [`Held`]).
    pub held: Held<S::Rx>,
    /// Packets dropped: implausible, or foreign to the stream held.
    pub rejected: u64,
    /// Ticks done; the sequence number of the next packet sent.
    pub tick: u64,
    /// The tick, s.
    pub dt: f64,
    /// What the last tick computed, for logging.
    pub out: S::Outputs,
    /// The torque impulse `Σ T·dt` of the ticks sent so far, which a slave's packets carry
    /// ([`LinkEnd::send_feedback`]; 0 at a master).
    pub impulse: f64,
}

impl<S: Side> LinkEnd<S> {
    /// Nothing received, no tick done, `out` the outputs before the first.
    pub fn new(dt: f64, out: S::Outputs) -> Self {
        Self {
            held: Held::new(),
            rejected: 0,
            tick: 0,
            dt,
            out,
            impulse: 0.0,
        }
    }

    /// Take `packet`, if any (with `aux`, its controller-specific values checked too);
    /// whether it is fresh (held now).
    pub fn receive(&mut self, packet: Option<&S::Rx>, aux: bool) -> bool {
        packet.is_some_and(|p| self.held.receive(p, aux, &mut self.rejected) == Receipt::Fresh)
    }

    /// Count one packet dropped by the controller's own check.
    pub fn reject(&mut self) {
        self.rejected = self.rejected.saturating_add(1);
    }

    /// The send time of this tick's packet, s (the sender's clock).
    pub fn sent(&self) -> f64 {
        self.tick as f64 * self.dt
    }
}

impl LinkEnd<MasterSide> {
    /// A master's packet of this tick, `(q, q̇)` and `aux`, numbered and stamped with the
    /// tick, which is then done; the link up (A1 sets its watchdog's).
    pub fn send_forward(&mut self, q: f64, qd: f64, aux: [f64; AUX]) -> ForwardPacket {
        let p = ForwardPacket {
            seq: self.tick,
            sent: self.sent(),
            q,
            qd,
            aux,
            link_up: true,
        };
        self.tick += 1;
        p
    }
}

impl LinkEnd<SlaveSide> {
    /// A slave's packet of this tick: `(q, q̇)`, `t_e`, the `torque` applied, the impulse
    /// (`∫T_s dt` before this tick, which then takes `torque·dt` more), `aux`, and the
    /// echo of the master packet held; numbered and stamped with the tick, which is then
    /// done; the link up (A1 sets its watchdog's).
    pub fn send_feedback(
        &mut self,
        (q, qd, t_e): (f64, f64, f64),
        torque: f64,
        aux: [f64; AUX],
    ) -> FeedbackPacket {
        let p = FeedbackPacket {
            seq: self.tick,
            sent: self.sent(),
            q,
            qd,
            t_e,
            torque,
            impulse: self.impulse,
            echo: self.held.map(|h| Echo {
                seq: h.seq,
                sent: h.sent,
                q: h.q,
            }),
            aux,
            link_up: true,
        };
        self.impulse += torque * self.dt;
        self.tick += 1;
        p
    }
}

/// [`Controller::link`] and [`Controller::link_mut`] of a controller that keeps its
/// [`LinkEnd<$side>`](LinkEnd) in a field `link`: every one but the dispatchers, written
/// once here (inside the `impl Controller<$side> for ...` block).
macro_rules! link_in_field {
    ($side:ty) => {
        fn link(&self) -> &$crate::control::link::LinkEnd<$side> {
            &self.link
        }

        fn link_mut(&mut self) -> &mut $crate::control::link::LinkEnd<$side> {
            &mut self.link
        }
    };
}
pub(crate) use link_in_field;

/// A controller of side `S` (a master, [`MasterSide`], or a slave, [`SlaveSide`]): what a
/// loop (the simulated system, or a real 1 kHz loop) calls.
pub trait Controller<S: Side> {
    /// One tick: `y` the encoder reading, `packet` a packet that arrived this tick, if any.
    /// The torque to apply and the packet to send.
    fn step(&mut self, y: f64, packet: Option<&S::Rx>) -> Result<(f64, S::Tx)>;

    /// Its end of the link.
    fn link(&self) -> &LinkEnd<S>;

    /// Its end of the link, to change.
    fn link_mut(&mut self) -> &mut LinkEnd<S>;

    /// The peer started a new authenticated session (a restarted process, its sequence
    /// numbers from 0: the UDP link's session rule, [`crate::net::auth::SessionGate`]):
    /// forget what is held of the old stream, so that the new one is taken at once
    /// ([`Held::restart`]). A controller that keeps more of the peer's stream (the VIM's
    /// last packet) forgets that too. Never called by the simulated system.
    fn new_session(&mut self) {
        self.link_mut().held.restart();
    }

    /// This tick's outputs.
    fn outputs(&self) -> &S::Outputs {
        &self.link().out
    }

    /// The freshest packet held.
    fn held(&self) -> Option<&S::Rx> {
        self.link().held.as_ref()
    }

    /// Packets dropped.
    fn rejected(&self) -> u64 {
        self.link().rejected
    }

    /// Ticks done.
    fn tick(&self) -> u64 {
        self.link().tick
    }
}
