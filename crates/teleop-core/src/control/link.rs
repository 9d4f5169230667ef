//! What every controller of one side shares: its end of the link ([`LinkEnd`]: the
//! freshest packet held, what was dropped, the ticks done, the outputs of the last one) and
//! the interface a loop drives it through ([`Controller`]).

use crate::control::packet::{Held, Receipt, Sequenced};
use crate::Result;

/// One side's end of the link (see the module documentation).
#[derive(Debug, Clone)]
pub struct LinkEnd<P, O> {
    /// The freshest packet received (its sequence window, [`Held`]).
    pub held: Held<P>,
    /// Packets dropped: implausible, or foreign to the stream held.
    pub rejected: u64,
    /// Ticks done; the sequence number of the next packet sent.
    pub tick: u64,
    /// The tick, s.
    pub dt: f64,
    /// What the last tick computed, for logging.
    pub out: O,
}

impl<P: Sequenced, O> LinkEnd<P, O> {
    /// Nothing received, no tick done, `out` the outputs before the first.
    pub fn new(dt: f64, out: O) -> Self {
        Self {
            held: Held::new(),
            rejected: 0,
            tick: 0,
            dt,
            out,
        }
    }

    /// Take `packet`, if any (with `aux`, its controller-specific values checked too);
    /// whether it is fresh (held now).
    pub fn receive(&mut self, packet: Option<&P>, aux: bool) -> bool {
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

/// A master or a slave: what a loop (the simulated system, or a real 1 kHz loop) calls.
pub trait Controller {
    /// The packets it receives.
    type Rx: Sequenced;
    /// The packets it sends.
    type Tx;
    /// What a tick computed (NaN where the controller has no such value).
    type Outputs;

    /// One tick: `y` the encoder reading, `packet` a packet that arrived this tick, if any.
    /// The torque to apply and the packet to send.
    fn step(&mut self, y: f64, packet: Option<&Self::Rx>) -> Result<(f64, Self::Tx)>;

    /// Its end of the link.
    fn link(&self) -> &LinkEnd<Self::Rx, Self::Outputs>;

    /// This tick's outputs.
    fn outputs(&self) -> &Self::Outputs {
        &self.link().out
    }

    /// The freshest packet held.
    fn held(&self) -> Option<&Self::Rx> {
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
