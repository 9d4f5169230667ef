//! The packets master and slave exchange: plain `Copy` structs, one per tick each way.
//!
//! Times are seconds on the sender's clock (`seq · dt` in the simulation). The slave
//! returns, with its own data, the last master sample it received ([`Echo`]): the master's
//! delay observer reads the round trip from it (DESIGN §3.6), and its age on the master's
//! own clock is the effective round trip, with no need for synchronised clocks.

use crate::{Error, Result};

/// A packet with a sequence number: a receiver keeps the highest seen.
pub trait Sequenced: Copy {
    /// The packet's sequence number (typically its send tick).
    fn seq(&self) -> u64;

    /// Whether the payload is plausible: every value finite (with `aux`, the
    /// controller-specific values too) and no magnitude above [`PACKET_MAX`]. A receiver
    /// drops a packet that is not, and counts it. Every packet is, by default.
    fn valid(&self, _aux: bool) -> bool {
        true
    }

    /// A copy with its payload damaged as a corrupting link would (the simulated
    /// channel's `corrupt`): `draw` (uniform 64 bits) picks the value and what it becomes
    /// (NaN, ±∞ or a finite value far out of range). The header (sequence number, send
    /// time) is left alone: a transport checksum guards it. Unchanged by default.
    fn corrupted(&self, _draw: u64) -> Self {
        *self
    }
}

/// Largest magnitude of any value a plausible packet carries (positions in rad,
/// velocities in rad/s, torques in N·m): `10⁶`, far beyond any device and far below what
/// breaks the arithmetic.
pub const PACKET_MAX: f64 = 1e6;

/// Largest magnitude of a plausible torque impulse `Σ T_s·dt`, N·m·s: `10⁹`, 63 years at
/// a torque of 0.5 N·m (the impulse grows with the run, so [`PACKET_MAX`] would not do).
pub const IMPULSE_MAX: f64 = 1e9;

/// Keep `p` in `held` if it is fresher (a higher sequence number) than what is held, as
/// every controller's receiver does. Returns whether it was kept.
pub fn hold_freshest<P: Sequenced>(held: &mut Option<P>, p: &P) -> bool {
    let fresher = held.is_none_or(|h| p.seq() > h.seq());
    if fresher {
        *held = Some(*p);
    }
    fresher
}

/// What a receiver did with a packet ([`receive`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Receipt {
    /// Fresher than the one held: it is held now.
    Fresh,
    /// No fresher than the one held: ignored.
    Old,
    /// Implausible ([`Sequenced::valid`]): dropped and counted.
    Rejected,
}

/// The receiver of every controller: drop `p` if it is not [`Sequenced::valid`]
/// (counting it in `rejected`), else [`hold_freshest`]. A corrupted packet never stops a
/// controller; it is as if it had been lost.
pub fn receive<P: Sequenced>(
    held: &mut Option<P>,
    p: &P,
    aux: bool,
    rejected: &mut u64,
) -> Receipt {
    if !p.valid(aux) {
        *rejected = rejected.saturating_add(1);
        Receipt::Rejected
    } else if hold_freshest(held, p) {
        Receipt::Fresh
    } else {
        Receipt::Old
    }
}

/// `packet` if it is plausible ([`Sequenced::valid`]); an implausible one is counted in
/// `rejected` and dropped, as if it had been lost.
pub fn screen<'a, P: Sequenced>(
    packet: Option<&'a P>,
    aux: bool,
    rejected: &mut u64,
) -> Option<&'a P> {
    let p = packet?;
    if p.valid(aux) {
        Some(p)
    } else {
        *rejected = rejected.saturating_add(1);
        None
    }
}

/// `v` is finite and within [`PACKET_MAX`].
fn plausible(v: f64) -> bool {
    v.abs() <= PACKET_MAX
}

/// What a corruption `draw` makes of a value: NaN, +∞, −∞ or `±10¹²`.
fn damaged(draw: u64) -> f64 {
    match (draw >> 8) % 5 {
        0 => f64::NAN,
        1 => f64::INFINITY,
        2 => f64::NEG_INFINITY,
        3 => 1e12,
        _ => -1e12,
    }
}

/// Master → slave.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForwardPacket {
    /// Sequence number (the master's tick).
    pub seq: u64,
    /// Send time, s (master clock).
    pub sent: f64,
    /// Master position estimate `q̂_m`, rad.
    pub q: f64,
    /// Master velocity estimate `q̂̇_m`, rad/s (the slave's PD acts on the velocity error,
    /// DESIGN §3.4).
    pub qd: f64,
    /// What a controller other than A1 sends besides (a wave variable, a port energy...);
    /// zero for A1.
    pub aux: [f64; AUX],
    /// The sender has heard its peer within `T_max` (A1's link watchdog,
    /// [`crate::control::safety`]): `false` tells the receiver that the other direction is
    /// down, so that both sides go to their safe state. Always `true` from the baselines.
    pub link_up: bool,
}

/// Number of controller-specific values a packet carries ([`ForwardPacket::aux`]).
pub const AUX: usize = 4;

impl Sequenced for ForwardPacket {
    fn seq(&self) -> u64 {
        self.seq
    }

    fn valid(&self, aux: bool) -> bool {
        self.plausible(aux)
    }

    fn corrupted(&self, draw: u64) -> Self {
        let mut p = *self;
        let v = damaged(draw);
        match draw % 3 {
            0 => p.q = v,
            1 => p.qd = v,
            _ => p.aux[((draw >> 4) % AUX as u64) as usize] = v,
        }
        p
    }
}

impl ForwardPacket {
    /// What [`ForwardPacket::check`] tests, without building an error (no allocation:
    /// a receiver runs it every tick).
    fn plausible(&self, aux: bool) -> bool {
        let aux_ok = !aux || self.aux.iter().all(|&a| plausible(a));
        plausible(self.q) && plausible(self.qd) && self.sent.is_finite() && aux_ok
    }

    /// Refuse a packet whose `q`, `qd` or `sent` is not finite or beyond [`PACKET_MAX`]
    /// (and, with `aux`, any of its `aux` values): an [`Error::Input`] for `"packet"`.
    pub fn check(&self, aux: bool) -> Result<()> {
        if self.plausible(aux) {
            Ok(())
        } else {
            Err(Error::input(
                "packet",
                "forward packet holds a non-finite or out-of-range value",
            ))
        }
    }
}

/// The master sample a slave echoes back.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Echo {
    /// Sequence number of the echoed [`ForwardPacket`].
    pub seq: u64,
    /// Its send time, s (master clock).
    pub sent: f64,
    /// Its position, rad.
    pub q: f64,
}

/// Slave → master.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FeedbackPacket {
    /// Sequence number (the slave's tick).
    pub seq: u64,
    /// Send time, s (slave clock).
    pub sent: f64,
    /// Slave position estimate `q̂_s`, rad.
    pub q: f64,
    /// Slave velocity estimate `q̂̇_s`, rad/s.
    pub qd: f64,
    /// Estimated environment torque `T̂_e`, N·m.
    pub t_e: f64,
    /// The slave's control torque `T_s` of this tick, N·m.
    pub torque: f64,
    /// The slave's torque impulse `Σ T_s·dt` over the ticks before this one, N·m·s. The
    /// receiver keeps only the freshest packet, so the master sees the slave every few
    /// ticks; the difference of two impulses gives the mean torque between them, which
    /// is what the VIM's observer needs to follow the slave across the gap.
    pub impulse: f64,
    /// The freshest master sample the slave held, `None` before the first arrived.
    pub echo: Option<Echo>,
    /// What a controller other than A1 sends besides; zero for A1.
    pub aux: [f64; AUX],
    /// The sender has heard its peer within `T_max` (see [`ForwardPacket::link_up`]).
    pub link_up: bool,
}

impl Sequenced for FeedbackPacket {
    fn seq(&self) -> u64 {
        self.seq
    }

    fn valid(&self, aux: bool) -> bool {
        self.plausible(aux)
    }

    fn corrupted(&self, draw: u64) -> Self {
        let mut p = *self;
        let v = damaged(draw);
        match draw % 6 {
            0 => p.q = v,
            1 => p.qd = v,
            2 => p.t_e = v,
            3 => p.torque = v,
            4 => match p.echo.as_mut() {
                Some(e) => e.q = v,
                None => p.impulse = v,
            },
            _ => p.aux[((draw >> 4) % AUX as u64) as usize] = v,
        }
        p
    }
}

impl FeedbackPacket {
    /// What [`FeedbackPacket::check`] tests, without building an error.
    fn plausible(&self, aux: bool) -> bool {
        let echo_ok = self
            .echo
            .is_none_or(|e| plausible(e.q) && e.sent.is_finite());
        let aux_ok = !aux || self.aux.iter().all(|&a| plausible(a));
        plausible(self.q)
            && plausible(self.qd)
            && plausible(self.t_e)
            && plausible(self.torque)
            && self.impulse.abs() <= IMPULSE_MAX
            && self.sent.is_finite()
            && echo_ok
            && aux_ok
    }

    /// Refuse a packet holding a non-finite value, or one beyond [`PACKET_MAX`], in `q`,
    /// `qd`, `t_e`, `torque`, `sent` or its echo (and, with `aux`, in `aux`), or an
    /// `impulse` beyond [`IMPULSE_MAX`]: an [`Error::Input`] for `"packet"`.
    pub fn check(&self, aux: bool) -> Result<()> {
        if self.plausible(aux) {
            Ok(())
        } else {
            Err(Error::input(
                "packet",
                "feedback packet holds a non-finite or out-of-range value",
            ))
        }
    }
}
