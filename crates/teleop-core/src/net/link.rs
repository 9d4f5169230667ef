//! The UDP transport: one non-blocking [`UdpSocket`] per side, a datagram per packet.
//!
//! A [`Link`] sends its side's packets to the peer ([`Link::send`]) and, each tick, drains
//! the datagrams waiting ([`Link::poll`]): each is authenticated and decoded
//! ([`super::auth::open`]), let through the session rule and the anti-replay window
//! ([`SessionGate`]), and offered to a [`Held`], which keeps the freshest by sequence
//! number as the simulated receiver does. The socket-free part is a [`Receiver`], which
//! tests drive with byte slices. After construction nothing allocates: the datagrams are
//! encoded into and read from buffers on the stack.

use std::io::ErrorKind;
use std::marker::PhantomData;
use std::net::{SocketAddr, UdpSocket};

use super::auth::{open, requires_key, seal, session_id, Admitted, Key, SessionGate};
use super::wire::{Ids, Reject, RejectCounts, Wire, MAX_LEN};
use crate::control::packet::{FeedbackPacket, ForwardPacket, Held, Receipt};
use crate::{Error, Result};

/// What a receiver counted. Every datagram received is either accepted or rejected:
/// `packets_rx == packets_accepted + rejected.total()`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RxStats {
    /// Every datagram received.
    pub packets_rx: u64,
    /// Authenticated, decoded and of the stream (fresher than the packet held or not).
    pub packets_accepted: u64,
    /// Refused, per reason.
    pub rejected: RejectCounts,
}

/// The receiving half of a link, without a socket: the key, the session gate and the
/// freshest packet held. Allocates nothing.
#[derive(Debug, Clone)]
pub struct Receiver<P> {
    key: Option<Key>,
    aux: bool,
    gate: SessionGate,
    held: Held<P>,
    stats: RxStats,
    /// The session of the last datagram that was authenticated and well formed, taken or
    /// not: what this side says it has heard until it has a current session.
    seen: Option<u64>,
}

impl<P: Wire> Receiver<P> {
    /// A receiver checking MACs under `key` (and keeping an anti-replay window), or only
    /// CRCs without one; taking a new peer session after more than `t_max` (s) of
    /// silence; with `aux`, checking the packets' `aux` values for plausibility too.
    /// An [`Error::Config`] for `"t_max"` unless it is finite and > 0.
    pub fn new(key: Option<Key>, t_max: f64, aux: bool) -> Result<Self> {
        let gate = SessionGate::new(t_max, key.is_some())?;
        Ok(Self {
            key,
            aux,
            gate,
            held: Held::new(),
            stats: RxStats::default(),
            seen: None,
        })
    }

    /// This receiver, with the handshake: it takes a first or new peer session only from
    /// a datagram that has heard `own`, this side's session ([`SessionGate::with_own`]).
    /// A [`Link`]'s receiver always has it.
    pub fn with_own(mut self, own: u64) -> Self {
        self.gate = self.gate.with_own(own);
        self
    }

    /// The peer's session as this side has heard it, for the `heard` of the datagrams it
    /// sends: the current session, else the last one authenticated (taken or not), else
    /// 0.
    pub fn heard_id(&self) -> u64 {
        self.gate.current().or(self.seen).unwrap_or(0)
    }

    /// Take datagram `bytes`, received at `now` (s, monotonic): counted, then
    /// authenticated, decoded, let through the session gate and offered to the packet
    /// held. `Ok` with what the holder did with it ([`Receipt::Fresh`] or
    /// [`Receipt::Old`]), or the reason it was refused (and counted).
    pub fn receive(&mut self, bytes: &[u8], now: f64) -> core::result::Result<Receipt, Reject> {
        self.stats.packets_rx = self.stats.packets_rx.saturating_add(1);
        let r = self.take(bytes, now);
        match r {
            Ok(_) => self.stats.packets_accepted = self.stats.packets_accepted.saturating_add(1),
            Err(why) => self.stats.rejected.add(why),
        }
        r
    }

    fn take(&mut self, bytes: &[u8], now: f64) -> core::result::Result<Receipt, Reject> {
        let d = open::<P>(bytes, self.key.as_ref(), self.aux)?;
        self.seen = Some(d.session);
        let ids = Ids {
            session: d.session,
            heard: d.heard,
        };
        if self.gate.admit(ids, d.packet.seq(), now)? == Admitted::New {
            // A restarted peer numbers from scratch: its stream replaces the one held.
            self.held = Held::new();
        }
        let mut foreign = 0;
        match self.held.receive(&d.packet, self.aux, &mut foreign) {
            Receipt::Rejected => Err(Reject::Foreign),
            r => Ok(r),
        }
    }

    /// The freshest packet of the peer's current session, if any.
    pub fn held(&self) -> Option<&P> {
        self.held.as_ref()
    }

    /// What was counted.
    pub fn stats(&self) -> &RxStats {
        &self.stats
    }

    /// The peer's session gate (its current session, when last heard, session changes).
    pub fn gate(&self) -> &SessionGate {
        &self.gate
    }

    /// Whether datagrams are checked under a key.
    pub fn keyed(&self) -> bool {
        self.key.is_some()
    }
}

/// How a [`Link`] is set up. `Debug` and `Clone`: the key is passed apart.
#[derive(Debug, Clone, PartialEq)]
pub struct LinkSettings {
    /// The local address to bind (port 0: an ephemeral port, [`Link::local_addr`]).
    pub bind: SocketAddr,
    /// The peer's address, where every packet is sent.
    pub peer: SocketAddr,
    /// The silence, s, after which a new peer session is taken (the watchdog's `T_max`).
    pub t_max: f64,
    /// Check the packets' `aux` values for plausibility too (a controller that sends them).
    pub aux: bool,
    /// Allow a link without a key off the loopback addresses ([`requires_key`]).
    pub insecure: bool,
    /// Most datagrams one [`Link::poll`] reads (the rest wait for the next), so that a
    /// flood cannot hold a tick: 256 by default, ≥ 1.
    pub max_per_poll: usize,
}

impl LinkSettings {
    /// Bind `bind`, send to `peer`, `t_max` of silence before a new session; no `aux`
    /// check, not insecure, at most 256 datagrams per poll.
    pub fn new(bind: SocketAddr, peer: SocketAddr, t_max: f64) -> Self {
        Self {
            bind,
            peer,
            t_max,
            aux: false,
            insecure: false,
            max_per_poll: 256,
        }
    }
}

/// What a [`Link`] counted on its sending side.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct TxStats {
    /// Datagrams handed to the OS.
    pub packets_tx: u64,
    /// Datagrams dropped because the socket's buffer was full.
    pub tx_full: u64,
    /// Datagrams the OS refused for another reason (no route, for instance).
    pub tx_errors: u64,
    /// Receive errors other than "nothing waiting" (each ends that poll's draining).
    pub rx_errors: u64,
    /// When the last datagram was handed to the OS (s, the caller's clock; −∞ before).
    pub last_sent: f64,
}

/// What [`Link::send`] did with a packet.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sent {
    /// Handed to the OS.
    Sent,
    /// Dropped: the socket's send buffer is full.
    Full,
    /// Refused by the OS, of this kind.
    Failed(ErrorKind),
}

/// One side of the UDP link: sends `Tx` packets, receives `Rx` packets. See the module's
/// documentation.
#[derive(Debug)]
pub struct Link<Tx, Rx> {
    socket: UdpSocket,
    peer: SocketAddr,
    key: Option<Key>,
    session: u64,
    rx: Receiver<Rx>,
    tx: TxStats,
    max_per_poll: usize,
    insecure: bool,
    _tx: PhantomData<Tx>,
}

/// The master's link: sends forward packets, receives feedback.
pub type MasterLink = Link<ForwardPacket, FeedbackPacket>;

/// The slave's link: sends feedback, receives forward packets.
pub type SlaveLink = Link<FeedbackPacket, ForwardPacket>;

impl<Tx: Wire, Rx: Wire> Link<Tx, Rx> {
    /// Bind a non-blocking UDP socket to `settings.bind`, with a fresh random session id
    /// ([`session_id`]) and MACs under `key`. An [`Error::Config`]: for `"key_file"` if
    /// there is no key and either address is off loopback ([`requires_key`]) unless
    /// `insecure`; for `"t_max"` or `"max_per_poll"` if invalid; for `"bind"` if the
    /// socket cannot be bound or set non-blocking.
    pub fn new(settings: &LinkSettings, key: Option<Key>) -> Result<Self> {
        let s = settings;
        unkeyed_allowed(key.is_some(), s.insecure, &s.bind, &s.peer)?;
        if s.max_per_poll == 0 {
            return Err(Error::config("max_per_poll", 0, "must be ≥ 1"));
        }
        let session = session_id()?;
        let rx = Receiver::new(key.clone(), s.t_max, s.aux)?.with_own(session);
        let socket = UdpSocket::bind(s.bind)
            .and_then(|sock| sock.set_nonblocking(true).map(|()| sock))
            .map_err(|e| Error::config("bind", s.bind, e.to_string()))?;
        Ok(Self {
            socket,
            peer: s.peer,
            key,
            session,
            rx,
            tx: TxStats {
                last_sent: f64::NEG_INFINITY,
                ..TxStats::default()
            },
            max_per_poll: s.max_per_poll,
            insecure: s.insecure,
            _tx: PhantomData,
        })
    }

    /// Encode `packet` (with its MAC on a keyed link) into a buffer on the stack and send
    /// it to the peer, at `now` (s, the caller's monotonic clock). Never blocks, never
    /// allocates; a failure is counted and returned, not an error: the link is lossy.
    pub fn send(&mut self, packet: &Tx, now: f64) -> Sent {
        let mut buf = [0u8; MAX_LEN];
        let ids = Ids {
            session: self.session,
            heard: self.rx.heard_id(),
        };
        let n = seal(packet, ids, self.key.as_ref(), &mut buf);
        match self.socket.send_to(&buf[..n], self.peer) {
            Ok(_) => {
                self.tx.packets_tx = self.tx.packets_tx.saturating_add(1);
                self.tx.last_sent = now;
                Sent::Sent
            }
            Err(e) if e.kind() == ErrorKind::WouldBlock => {
                self.tx.tx_full = self.tx.tx_full.saturating_add(1);
                Sent::Full
            }
            Err(e) => {
                self.tx.tx_errors = self.tx.tx_errors.saturating_add(1);
                Sent::Failed(e.kind())
            }
        }
    }

    /// Read every datagram waiting (at most `max_per_poll`), at `now` (s, monotonic), each
    /// counted and accepted or rejected ([`Receiver::receive`]). The packet held if one of
    /// them was fresher than it (to hand to the controller this tick), else `None`. Never
    /// blocks, never allocates.
    pub fn poll(&mut self, now: f64) -> Option<Rx> {
        // One byte longer than any datagram of the format: a longer datagram is cut to
        // this, and refused for its size.
        let mut buf = [0u8; MAX_LEN + 1];
        let mut fresh = false;
        let mut read = 0;
        while read < self.max_per_poll {
            match self.socket.recv_from(&mut buf) {
                Ok((n, _from)) => {
                    read += 1;
                    let bytes = buf.get(..n).unwrap_or(&buf);
                    fresh |= self.rx.receive(bytes, now) == Ok(Receipt::Fresh);
                }
                Err(e) if e.kind() == ErrorKind::WouldBlock => break,
                Err(e) if e.kind() == ErrorKind::Interrupted => continue,
                Err(_) => {
                    self.tx.rx_errors = self.tx.rx_errors.saturating_add(1);
                    break;
                }
            }
        }
        if fresh {
            self.rx.held().copied()
        } else {
            None
        }
    }

    /// The freshest packet of the peer's current session, if any.
    pub fn held(&self) -> Option<&Rx> {
        self.rx.held()
    }

    /// The receiving side's counts.
    pub fn rx_stats(&self) -> &RxStats {
        self.rx.stats()
    }

    /// The sending side's counts.
    pub fn tx_stats(&self) -> &TxStats {
        &self.tx
    }

    /// The receiver (its session gate, whether it is keyed).
    pub fn receiver(&self) -> &Receiver<Rx> {
        &self.rx
    }

    /// This side's session id, sent in every datagram.
    pub fn session(&self) -> u64 {
        self.session
    }

    /// The local address bound (with the port the OS chose for port 0).
    pub fn local_addr(&self) -> Result<SocketAddr> {
        self.socket
            .local_addr()
            .map_err(|e| Error::config("bind", "local address", e.to_string()))
    }

    /// The peer's address.
    pub fn peer(&self) -> SocketAddr {
        self.peer
    }

    /// Send to `peer` from now on (two links on ephemeral ports learn each other's
    /// address after both are bound). The same [`Error::Config`] for `"key_file"` as
    /// [`Link::new`] if this link has no key and `peer` is off loopback.
    pub fn set_peer(&mut self, peer: SocketAddr) -> Result<()> {
        let bind = self.local_addr()?;
        unkeyed_allowed(self.key.is_some(), self.insecure, &bind, &peer)?;
        self.peer = peer;
        Ok(())
    }
}

/// Refuse a link without a key off the loopback addresses, unless `insecure`.
fn unkeyed_allowed(
    keyed: bool,
    insecure: bool,
    bind: &SocketAddr,
    peer: &SocketAddr,
) -> Result<()> {
    if keyed || insecure || !(requires_key(bind) || requires_key(peer)) {
        return Ok(());
    }
    Err(Error::config(
        "key_file",
        "none",
        format!(
            "a link bound to {bind} or talking to {peer} off the loopback addresses needs a \
             pre-shared key (or insecure)"
        ),
    ))
}
