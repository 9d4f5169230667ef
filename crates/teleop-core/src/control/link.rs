//! What every controller of one side shares: its end of the link ([`LinkEnd`]: the
//! freshest packet held, what was dropped, the ticks done, the outputs of the last one) and
//! the interface a loop drives it through ([`Controller`]).

use crate::control::packet::{Echo, FeedbackPacket, ForwardPacket, Held, Receipt, Sequenced, AUX};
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

impl<O> LinkEnd<FeedbackPacket, O> {
    /// A master's packet of this tick, `(q, q̇)` and `aux`, numbered and stamped with the
    /// tick, which is then done.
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

impl<O> LinkEnd<ForwardPacket, O> {
    /// A slave's packet of this tick: `(q, q̇)`, `t_e`, the `torque` applied, `impulse`
    /// (`∫T_s dt` before this tick, which then takes `torque·dt` more), `aux`, and the
    /// echo of the master packet held; numbered and stamped with the tick, which is then
    /// done.
    pub fn send_feedback(
        &mut self,
        (q, qd, t_e): (f64, f64, f64),
        torque: f64,
        impulse: &mut f64,
        aux: [f64; AUX],
    ) -> FeedbackPacket {
        let p = FeedbackPacket {
            seq: self.tick,
            sent: self.sent(),
            q,
            qd,
            t_e,
            torque,
            impulse: *impulse,
            echo: self.held.map(|h| Echo {
                seq: h.seq,
                sent: h.sent,
                q: h.q,
            }),
            aux,
            link_up: true,
        };
        *impulse += torque * self.dt;
        self.tick += 1;
        p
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
