//! A master and a slave exchanging packets over the paper's channel (i.i.d.
//! `U[0.04, 0.2] s` per packet each way, the receiver keeping the freshest: a new packet
//! every ~10 ticks), the master's encoder reading an operator-like motion and the slave's
//! following it: the inputs of the controller benchmarks, generated tick by tick (nothing
//! recorded, so a run can be as long as wanted without repeating sequence numbers).
//! `Exchange::constant()` uses a constant 55 ms each way instead: a packet every tick, the
//! VIM's observer's worst case.

use teleop_core::control::link::Controller;
use teleop_core::control::master::Master;
use teleop_core::control::packet::{FeedbackPacket, ForwardPacket};
use teleop_core::control::slave::Slave;
use teleop_core::sim::channel::{Channel, ChannelSettings, DelayProcess};
use teleop_core::sim::rng::{Rng, STREAM_FEEDBACK, STREAM_FORWARD};
use teleop_core::sim::scenarios::paper_tuned;

/// The pair and the network between them.
pub struct Exchange {
    pub master: Master,
    pub slave: Slave,
    to_slave: Channel<ForwardPacket>,
    to_master: Channel<FeedbackPacket>,
    k: u64,
}

impl Exchange {
    /// `paper_tuned`'s controllers, at rest, over the paper's channel.
    pub fn new() -> Self {
        Self::over(ChannelSettings::paper())
    }

    /// The same over a constant 55 ms each way.
    #[allow(dead_code)]
    pub fn constant() -> Self {
        let mut c = ChannelSettings::paper();
        c.delay = DelayProcess::Constant { delay: 0.055 };
        Self::over(c)
    }

    fn over(c: ChannelSettings) -> Self {
        let s = paper_tuned(0);
        Self {
            master: Master::new(s.master).unwrap(),
            slave: Slave::new(s.slave).unwrap(),
            to_slave: Channel::new(&c, 1e-3, Rng::new(0, STREAM_FORWARD), "forward").unwrap(),
            to_master: Channel::new(&c, 1e-3, Rng::new(0, STREAM_FEEDBACK), "feedback").unwrap(),
            k: 0,
        }
    }

    /// This tick's inputs: `(y_m, y_s, packet to the master, packet to the slave)`.
    pub fn inputs(&mut self) -> (f64, f64, Option<FeedbackPacket>, Option<ForwardPacket>) {
        let t = self.k as f64 * 1e-3;
        let w = 0.2 * std::f64::consts::TAU;
        // A push into the wall region and back every 5 s, quantised like the encoder.
        let q = |t: f64| 0.3 * (w * t).sin().max(-0.2);
        let quant = |x: f64| (x / 4.2e-4).round() * 4.2e-4;
        let pm = self.to_master.receive(self.k);
        let ps = self.to_slave.receive(self.k);
        (quant(q(t)), quant(q(t - 0.055)), pm, ps)
    }

    /// Hand over this tick's outgoing packets.
    pub fn sent(&mut self, f: ForwardPacket, b: FeedbackPacket) {
        self.to_slave.send(self.k, f);
        self.to_master.send(self.k, b);
        self.k += 1;
    }

    /// One tick of both, untimed.
    pub fn tick(&mut self) {
        let (y_m, y_s, pm, ps) = self.inputs();
        let (_, f) = self.master.step(y_m, pm.as_ref()).unwrap();
        let (_, b) = self.slave.step(y_s, ps.as_ref()).unwrap();
        self.sent(f, b);
    }
}
