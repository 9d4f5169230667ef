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

/// Largest step of sequence number behind the one held that a receiver takes as a late
/// packet of the same stream (a duplicate, or overtaken): `1000` packets, one second at
/// 1 kHz. A packet further behind is *foreign*: the peer restarted, or the one held was
/// forged ([`Held`]).
pub const SEQ_BEHIND: u64 = 1000;

/// Largest step of sequence number ahead of the one held that a receiver takes as fresher:
/// `2²⁴` packets, 4.7 hours at 1 kHz, so that a stream resumes at once after any outage
/// the watchdog sees. A packet further ahead is *foreign*: one forged or damaged sequence
/// number (`2⁶⁴ − 1`) would otherwise stand above every genuine packet for good.
pub const SEQ_AHEAD: u64 = 1 << 24;

/// Consecutive foreign packets, each at most [`SEQ_BEHIND`] ahead of the one before, after
/// which a receiver resynchronises on them: a peer that restarted (its sequence from 0),
/// or a genuine stream behind a forged packet that got through (`10`, 10 ms at 1 kHz).
pub const RESYNC_RUN: u32 = 10;

/// What a receiver did with a packet ([`Held::receive`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Receipt {
    /// Fresher than the one held: it is held now.
    Fresh,
    /// No fresher than the one held (a duplicate, or overtaken): ignored.
    Old,
    /// Implausible ([`Sequenced::valid`]), or foreign (its sequence number more than
    /// [`SEQ_BEHIND`] behind or [`SEQ_AHEAD`] ahead of the one held): dropped and counted.
    Rejected,
}

/// The freshest packet a receiver holds, every controller's: a packet replaces it when
/// its sequence number is higher, by at most [`SEQ_AHEAD`]; one at most [`SEQ_BEHIND`]
/// lower is late and ignored; an implausible one is dropped as if lost; a *foreign* one
/// (further either way) is dropped too, and a run of [`RESYNC_RUN`] consistent foreign
/// packets resynchronises the receiver on them. It dereferences to the `Option<P>` held.
/// Allocates nothing.
#[derive(Debug, Clone, Copy)]
pub struct Held<P> {
    packet: Option<P>,
    /// The last foreign sequence number and the run of consistent ones ending with it.
    candidate: Option<(u64, u32)>,
    foreign: u64,
    resyncs: u64,
    restarts: u64,
}

impl<P> Default for Held<P> {
    fn default() -> Self {
        Self {
            packet: None,
            candidate: None,
            foreign: 0,
            resyncs: 0,
            restarts: 0,
        }
    }
}

impl<P> core::ops::Deref for Held<P> {
    type Target = Option<P>;

    fn deref(&self) -> &Option<P> {
        &self.packet
    }
}

impl<P: Sequenced> Held<P> {
    /// Nothing held yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Take `p` (see the type's documentation): an implausible packet (with `aux`, its
    /// controller-specific values checked too) or a foreign one is counted in `rejected`.
    pub fn receive(&mut self, p: &P, aux: bool, rejected: &mut u64) -> Receipt {
        if !p.valid(aux) {
            *rejected = rejected.saturating_add(1);
            return Receipt::Rejected;
        }
        let Some(h) = &self.packet else {
            self.packet = Some(*p);
            return Receipt::Fresh;
        };
        let (s, held) = (p.seq(), h.seq());
        if s > held && s - held <= SEQ_AHEAD {
            self.packet = Some(*p);
            self.candidate = None;
            return Receipt::Fresh;
        }
        if s <= held && held - s <= SEQ_BEHIND {
            return Receipt::Old;
        }
        // Foreign: beyond the window of the stream held.
        self.foreign = self.foreign.saturating_add(1);
        let run = match self.candidate {
            Some((c, n)) if s > c && s - c <= SEQ_BEHIND => n + 1,
            _ => 1,
        };
        if run >= RESYNC_RUN {
            self.packet = Some(*p);
            self.candidate = None;
            self.resyncs += 1;
            return Receipt::Fresh;
        }
        self.candidate = Some((s, run));
        *rejected = rejected.saturating_add(1);
        Receipt::Rejected
    }

    /// Forget the packet held and any run of foreign packets (the counts are kept): the
    /// peer started a new session (a restarted process numbering from 0, which the
    /// link's session rule has authenticated, [`crate::net::auth::SessionGate`]), so its
    /// next packet is fresh whatever its sequence number.
    pub fn restart(&mut self) {
        self.packet = None;
        self.candidate = None;
        self.restarts = self.restarts.saturating_add(1);
    }

    /// Times the receiver was restarted on a new peer session ([`Held::restart`]).
    pub fn restarts(&self) -> u64 {
        self.restarts
    }

    /// Packets dropped as foreign (each also counted in the receiver's `rejected`).
    pub fn foreign(&self) -> u64 {
        self.foreign
    }

    /// Times the receiver resynchronised on a run of foreign packets.
    pub fn resyncs(&self) -> u64 {
        self.resyncs
    }
}

/// `p` refused unless [`Sequenced::valid`]: an [`Error::Input`] for `"packet"` naming its
/// `kind`.
fn checked<P: Sequenced>(p: &P, aux: bool, kind: &str) -> Result<()> {
    if p.valid(aux) {
        Ok(())
    } else {
        Err(Error::input(
            "packet",
            format!("{kind} packet holds a non-finite or out-of-range value"),
        ))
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

impl Default for ForwardPacket {
    /// Tick 0, sent at 0, the master at rest at 0, no `aux`, the link up.
    fn default() -> Self {
        Self {
            seq: 0,
            sent: 0.0,
            q: 0.0,
            qd: 0.0,
            aux: [0.0; AUX],
            link_up: true,
        }
    }
}

impl Sequenced for ForwardPacket {
    fn seq(&self) -> u64 {
        self.seq
    }

    /// What [`ForwardPacket::check`] tests, without building an error (no allocation:
    /// a receiver runs it every tick).
    fn valid(&self, aux: bool) -> bool {
        let aux_ok = !aux || self.aux.iter().all(|&a| plausible(a));
        plausible(self.q) && plausible(self.qd) && self.sent.is_finite() && aux_ok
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
    /// Refuse a packet whose `q`, `qd` or `sent` is not finite or beyond [`PACKET_MAX`]
    /// (and, with `aux`, any of its `aux` values): an [`Error::Input`] for `"packet"`.
    pub fn check(&self, aux: bool) -> Result<()> {
        checked(self, aux, "forward")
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

impl Default for FeedbackPacket {
    /// Tick 0, sent at 0, the slave at rest at 0 with no torque, nothing to echo, no
    /// `aux`, the link up.
    fn default() -> Self {
        Self {
            seq: 0,
            sent: 0.0,
            q: 0.0,
            qd: 0.0,
            t_e: 0.0,
            torque: 0.0,
            impulse: 0.0,
            echo: None,
            aux: [0.0; AUX],
            link_up: true,
        }
    }
}

impl Sequenced for FeedbackPacket {
    fn seq(&self) -> u64 {
        self.seq
    }

    /// What [`FeedbackPacket::check`] tests, without building an error.
    fn valid(&self, aux: bool) -> bool {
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
    /// Refuse a packet holding a non-finite value, or one beyond [`PACKET_MAX`], in `q`,
    /// `qd`, `t_e`, `torque`, `sent` or its echo (and, with `aux`, in `aux`), or an
    /// `impulse` beyond [`IMPULSE_MAX`]: an [`Error::Input`] for `"packet"`.
    pub fn check(&self, aux: bool) -> Result<()> {
        checked(self, aux, "feedback")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fwd(seq: u64) -> ForwardPacket {
        ForwardPacket {
            seq,
            sent: seq as f64 * 1e-3,
            ..ForwardPacket::default()
        }
    }

    #[test]
    fn the_freshest_packet_of_the_stream_is_held() {
        let (mut h, mut rejected) = (Held::new(), 0);
        assert_eq!(h.receive(&fwd(5), false, &mut rejected), Receipt::Fresh);
        assert_eq!(h.receive(&fwd(3), false, &mut rejected), Receipt::Old);
        assert_eq!(h.receive(&fwd(5), false, &mut rejected), Receipt::Old);
        assert_eq!(
            h.receive(&fwd(5 + SEQ_AHEAD), false, &mut rejected),
            Receipt::Fresh
        );
        assert_eq!(
            h.receive(&fwd(5 + SEQ_AHEAD - SEQ_BEHIND), false, &mut rejected),
            Receipt::Old
        );
        let mut bad = fwd(SEQ_AHEAD + 6);
        bad.q = f64::NAN;
        assert_eq!(h.receive(&bad, false, &mut rejected), Receipt::Rejected);
        assert_eq!(
            (h.map(|p| p.seq), rejected, h.foreign()),
            (Some(5 + SEQ_AHEAD), 1, 0)
        );
    }

    #[test]
    fn one_forged_sequence_number_does_not_stop_the_stream() {
        // Issue 11: a packet with seq 2^64 − 1 stood above every genuine packet for good.
        let (mut h, mut rejected) = (Held::new(), 0);
        h.receive(&fwd(10), false, &mut rejected);
        assert_eq!(
            h.receive(&fwd(u64::MAX), false, &mut rejected),
            Receipt::Rejected
        );
        for s in 11..100 {
            assert_eq!(h.receive(&fwd(s), false, &mut rejected), Receipt::Fresh);
        }
        assert_eq!((h.foreign(), h.resyncs(), rejected), (1, 0, 1));
        // Forged first: the genuine stream resynchronises after RESYNC_RUN packets.
        let (mut h, mut rejected) = (Held::new(), 0);
        h.receive(&fwd(u64::MAX - 7), false, &mut rejected);
        for s in 0..u64::from(RESYNC_RUN) {
            let r = h.receive(&fwd(s), false, &mut rejected);
            let last = s + 1 == u64::from(RESYNC_RUN);
            assert_eq!(
                r,
                if last {
                    Receipt::Fresh
                } else {
                    Receipt::Rejected
                },
                "{s}"
            );
        }
        assert_eq!((h.map(|p| p.seq), h.resyncs()), (Some(9), 1));
        assert_eq!(h.receive(&fwd(10), false, &mut rejected), Receipt::Fresh);
    }

    #[test]
    fn a_restarted_peer_or_a_long_outage_resynchronises() {
        let (mut h, mut rejected) = (Held::new(), 0);
        h.receive(&fwd(50_000), false, &mut rejected);
        // The peer restarts from 0, interleaved with a stale packet of the old stream:
        // the run of consistent foreign packets is unbroken by it (it is Old).
        for s in 0..u64::from(RESYNC_RUN) - 1 {
            assert_eq!(h.receive(&fwd(s), false, &mut rejected), Receipt::Rejected);
            assert_eq!(h.receive(&fwd(49_990), false, &mut rejected), Receipt::Old);
        }
        assert_eq!(h.receive(&fwd(9), false, &mut rejected), Receipt::Fresh);
        // Back after an hour of silence: fresh at once.
        assert_eq!(
            h.receive(&fwd(3_600_009), false, &mut rejected),
            Receipt::Fresh
        );
        // A forged packet within the window ahead gets through, and the genuine stream,
        // now foreign, resynchronises after 10 packets.
        h.receive(&fwd(10_000_000), false, &mut rejected);
        for s in 3_600_010..3_600_020 {
            h.receive(&fwd(s), false, &mut rejected);
        }
        assert_eq!((h.map(|p| p.seq), h.resyncs()), (Some(3_600_019), 2));
        // Two forged packets far apart are no run.
        h.receive(&fwd(1 << 40), false, &mut rejected);
        h.receive(&fwd(1 << 50), false, &mut rejected);
        assert_eq!(h.resyncs(), 2);
    }

    #[test]
    fn a_new_session_is_taken_at_once() {
        let (mut h, mut rejected) = (Held::new(), 0);
        h.receive(&fwd(50_000), false, &mut rejected);
        h.receive(&fwd(0), false, &mut rejected);
        assert_eq!(h.foreign(), 1);
        h.restart();
        assert!(h.is_none());
        assert_eq!(h.receive(&fwd(0), false, &mut rejected), Receipt::Fresh);
        assert_eq!(h.receive(&fwd(1), false, &mut rejected), Receipt::Fresh);
        assert_eq!((h.restarts(), h.resyncs(), h.foreign()), (1, 0, 1));
    }
}
