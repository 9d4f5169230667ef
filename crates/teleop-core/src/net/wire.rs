//! The wire format of the UDP link: a fixed-size, little-endian datagram per packet.
//!
//! Every datagram is a 40-byte header, the packet's payload, a CRC-32 of all that, and a
//! 16-byte tag (the truncated HMAC of [`super::auth`], zero on a link without a key):
//!
//! | offset | size | field | meaning |
//! |---:|---:|---|---|
//! | 0 | 4 | magic | `b"TASP"` ([`MAGIC`]) |
//! | 4 | 1 | version | [`VERSION`] (2) |
//! | 5 | 1 | kind | [`Kind::Forward`] (1) or [`Kind::Feedback`] (2) |
//! | 6 | 1 | flags | bit 0 `link_up`; bit 1 (feedback) an echo is present; others 0 |
//! | 7 | 1 | auth | [`AuthMode`]: 0 none, 1 HMAC-SHA256 truncated to 16 bytes |
//! | 8 | 8 | session | the sender's session id (u64) |
//! | 16 | 8 | heard | the receiver's session id as the sender last heard it (u64; 0: none) |
//! | 24 | 8 | seq | the packet's sequence number (u64) |
//! | 32 | 8 | sent | its send time on the sender's clock, s (f64) |
//!
//! then the payload ([`ForwardPacket`]: `q`, `qd`, `aux[4]`, 48 bytes; [`FeedbackPacket`]:
//! `q`, `qd`, `t_e`, `torque`, `impulse`, the echo's `seq` (u64), `sent` and `q`, `aux[4]`,
//! 96 bytes; each f64 as its IEEE-754 bits), the CRC-32/IEEE (u32) of every byte before
//! it, and the tag. A forward datagram is [`FORWARD_LEN`] = 108 bytes, a feedback one
//! [`FEEDBACK_LEN`] = 156. `docs/realtime.md` has the full tables. `heard` is the
//! handshake that keeps a recorded session from being replayed to a fresh receiver
//! ([`super::auth::SessionGate`]).
//!
//! Decoding ([`decode_forward`], [`decode_feedback`], [`Wire::read`]) checks, in this
//! order, the size, magic, version, kind, checksum and reserved bits, and then that the
//! packet is plausible ([`Sequenced::valid`]); each refusal is a [`Reject`], and a
//! [`RejectCounts`] keeps a count per reason. Nothing here allocates, and nothing panics
//! on any input.

use crate::control::packet::{Echo, FeedbackPacket, ForwardPacket, Sequenced, AUX};

/// The first four bytes of every datagram.
pub const MAGIC: [u8; 4] = *b"TASP";

/// The version of the wire format this code writes and reads (2: the header's `heard`).
pub const VERSION: u8 = 2;

/// Bytes of the header common to both kinds.
pub const HEADER_LEN: usize = 40;

/// Bytes of the checksum (CRC-32/IEEE, little-endian).
pub const CRC_LEN: usize = 4;

/// Bytes of the authentication tag at the end of every datagram.
pub const TAG_LEN: usize = 16;

/// Bytes of a forward datagram (master → slave).
pub const FORWARD_LEN: usize = HEADER_LEN + 8 * (2 + AUX) + CRC_LEN + TAG_LEN;

/// Bytes of a feedback datagram (slave → master).
pub const FEEDBACK_LEN: usize = HEADER_LEN + 8 * (8 + AUX) + CRC_LEN + TAG_LEN;

/// The largest datagram of the format: a buffer this long holds either kind.
pub const MAX_LEN: usize = FEEDBACK_LEN;

/// Flag bit: the sender's link is up (`link_up` of the packet).
const FLAG_LINK_UP: u8 = 1;
/// Flag bit: a feedback packet carries an echo.
const FLAG_ECHO: u8 = 2;

/// Which packet a datagram carries (byte 5).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Kind {
    /// A [`ForwardPacket`], master → slave.
    Forward = 1,
    /// A [`FeedbackPacket`], slave → master.
    Feedback = 2,
}

/// How a datagram is authenticated (byte 7).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum AuthMode {
    /// Not at all: the tag is zero, and only the CRC guards the datagram (loopback only).
    None = 0,
    /// HMAC-SHA256 under the pre-shared key, truncated to its first 16 bytes.
    HmacSha256 = 1,
}

/// Why a datagram was refused. The wire format's reasons come first, then the plausibility
/// check's, then the authentication's ([`super::auth`]) and the receiver's.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Reject {
    /// Not the length of the kind expected.
    Size,
    /// The first four bytes are not [`MAGIC`].
    Magic,
    /// A version other than [`VERSION`].
    Version,
    /// A kind other than the one expected (or unknown).
    Kind,
    /// The CRC-32 does not match.
    Checksum,
    /// A reserved bit is set, the auth byte is unknown, an absent echo's bytes or an
    /// unauthenticated datagram's tag are not zero.
    Malformed,
    /// The packet fails [`Sequenced::valid`]: a value not finite or out of range.
    Invalid,
    /// The MAC does not match (a wrong key, or a forged or damaged datagram), or the
    /// datagram's auth mode is not this link's (a keyed peer and one without a key).
    Mac,
    /// A sequence number already received inside the anti-replay window.
    Replay,
    /// A sequence number older than the anti-replay window.
    Stale,
    /// A session other than the peer's current one, before `t_max` of silence from it, or
    /// one of the peer's earlier sessions; or, on a link's receiver, a new session whose
    /// datagram has not heard the receiver's own (the handshake of
    /// [`super::auth::SessionGate`]).
    Session,
    /// Too far from the stream held ([`crate::control::packet::Held`]: behind by more than
    /// `SEQ_BEHIND` or ahead by more than `SEQ_AHEAD`) and not yet a run to resync on.
    Foreign,
}

impl Reject {
    /// Every reason, in the order of [`RejectCounts`].
    pub const ALL: [Reject; 12] = [
        Reject::Size,
        Reject::Magic,
        Reject::Version,
        Reject::Kind,
        Reject::Checksum,
        Reject::Malformed,
        Reject::Invalid,
        Reject::Mac,
        Reject::Replay,
        Reject::Stale,
        Reject::Session,
        Reject::Foreign,
    ];

    /// The reason's name in logs and `realtime.json` (`"size"`, `"mac"`...).
    pub fn name(self) -> &'static str {
        match self {
            Reject::Size => "size",
            Reject::Magic => "magic",
            Reject::Version => "version",
            Reject::Kind => "kind",
            Reject::Checksum => "checksum",
            Reject::Malformed => "malformed",
            Reject::Invalid => "invalid",
            Reject::Mac => "mac",
            Reject::Replay => "replay",
            Reject::Stale => "stale",
            Reject::Session => "session",
            Reject::Foreign => "foreign",
        }
    }

    fn index(self) -> usize {
        self as usize
    }
}

impl core::fmt::Display for Reject {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}

/// A count of refused datagrams per [`Reject`] reason. Allocates nothing.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RejectCounts {
    counts: [u64; Reject::ALL.len()],
}

impl RejectCounts {
    /// All zero.
    pub fn new() -> Self {
        Self::default()
    }

    /// Count one datagram refused for `reason`.
    pub fn add(&mut self, reason: Reject) {
        let c = &mut self.counts[reason.index()];
        *c = c.saturating_add(1);
    }

    /// Datagrams refused for `reason`.
    pub fn get(&self, reason: Reject) -> u64 {
        self.counts[reason.index()]
    }

    /// Datagrams refused for any reason.
    pub fn total(&self) -> u64 {
        self.counts.iter().fold(0u64, |a, &c| a.saturating_add(c))
    }

    /// Each reason with its count, in the order of [`Reject::ALL`].
    pub fn iter(&self) -> impl Iterator<Item = (Reject, u64)> + '_ {
        Reject::ALL.iter().map(move |&r| (r, self.get(r)))
    }
}

/// A decoded datagram: the packet and what the header says of its sender.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Decoded<P> {
    /// The sender's session id.
    pub session: u64,
    /// The receiver's session id as the sender last heard it (0: none yet).
    pub heard: u64,
    /// How the sender authenticated it (checked by [`super::auth::open`]).
    pub auth: AuthMode,
    /// The packet, plausible ([`Sequenced::valid`]).
    pub packet: P,
}

/// The two session ids of a datagram's header.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Ids {
    /// The sender's own session id.
    pub session: u64,
    /// The receiver's session id as the sender last heard it (0: none yet).
    pub heard: u64,
}

/// A packet with a wire encoding: [`ForwardPacket`] and [`FeedbackPacket`].
pub trait Wire: Sequenced {
    /// The kind byte of its datagrams.
    const KIND: Kind;
    /// The length of its datagrams, bytes.
    const LEN: usize;

    /// Write its datagram, with the header's session ids `ids` and the `auth` byte, into
    /// the first [`Wire::LEN`] bytes of `out`, tag zero (the checksum covers every byte
    /// before it); returns [`Wire::LEN`].
    fn write(&self, ids: Ids, auth: AuthMode, out: &mut [u8; MAX_LEN]) -> usize;

    /// Decode a datagram of this kind (see the module's documentation for the checks;
    /// with `aux`, the controller-specific values are checked for plausibility too).
    fn read(bytes: &[u8], aux: bool) -> Result<Decoded<Self>, Reject>;
}

/// CRC-32/IEEE (reflected, polynomial `0xEDB88320`, initial and final XOR `0xFFFFFFFF`,
/// the CRC of zlib, Ethernet and PNG) of `bytes`: `crc32(b"123456789") == 0xCBF43926`.
/// Table-driven, the table built at compile time.
pub fn crc32(bytes: &[u8]) -> u32 {
    !bytes.iter().fold(!0u32, |c, &b| {
        CRC_TABLE[usize::from((c as u8) ^ b)] ^ (c >> 8)
    })
}

const CRC_TABLE: [u32; 256] = {
    let mut t = [0u32; 256];
    let mut i = 0;
    while i < 256 {
        let mut c = i as u32;
        let mut k = 0;
        while k < 8 {
            c = if c & 1 != 0 {
                0xEDB8_8320 ^ (c >> 1)
            } else {
                c >> 1
            };
            k += 1;
        }
        t[i] = c;
        i += 1;
    }
    t
};

/// Writes little-endian fields at increasing offsets of an exact-length datagram.
struct Writer<'a> {
    buf: &'a mut [u8],
    at: usize,
}

impl Writer<'_> {
    fn bytes(&mut self, b: &[u8]) {
        self.buf[self.at..self.at + b.len()].copy_from_slice(b);
        self.at += b.len();
    }

    fn u64(&mut self, v: u64) {
        self.bytes(&v.to_le_bytes());
    }

    fn f64(&mut self, v: f64) {
        self.u64(v.to_bits());
    }
}

/// Reads little-endian fields at increasing offsets of a datagram already checked to be
/// of its kind's length.
struct Reader<'a> {
    buf: &'a [u8],
    at: usize,
}

impl Reader<'_> {
    fn u64(&mut self) -> u64 {
        let mut b = [0u8; 8];
        b.copy_from_slice(&self.buf[self.at..self.at + 8]);
        self.at += 8;
        u64::from_le_bytes(b)
    }

    fn f64(&mut self) -> f64 {
        f64::from_bits(self.u64())
    }
}

/// Write the header of a `len`-byte datagram of `kind` into `buf[..len]` and return a
/// writer positioned at the payload.
fn header<'a>(
    buf: &'a mut [u8],
    kind: Kind,
    flags: u8,
    auth: AuthMode,
    ids: Ids,
    seq: u64,
    sent: f64,
) -> Writer<'a> {
    let mut w = Writer { buf, at: 0 };
    w.bytes(&MAGIC);
    w.bytes(&[VERSION, kind as u8, flags, auth as u8]);
    w.u64(ids.session);
    w.u64(ids.heard);
    w.u64(seq);
    w.f64(sent);
    w
}

/// Put the checksum after the payload and zero the tag.
fn seal_crc(w: Writer<'_>) {
    let len = w.buf.len();
    let crc_at = len - TAG_LEN - CRC_LEN;
    debug_assert_eq!(w.at, crc_at, "payload length");
    let crc = crc32(&w.buf[..crc_at]);
    w.buf[crc_at..crc_at + CRC_LEN].copy_from_slice(&crc.to_le_bytes());
    w.buf[len - TAG_LEN..].fill(0);
}

/// The header of a datagram checked for size, magic, version, kind and checksum, and a
/// reader positioned at its payload.
struct Checked<'a> {
    flags: u8,
    auth: AuthMode,
    ids: Ids,
    seq: u64,
    sent: f64,
    payload: Reader<'a>,
}

fn check(bytes: &[u8], kind: Kind, len: usize) -> Result<Checked<'_>, Reject> {
    if bytes.len() != len {
        return Err(Reject::Size);
    }
    if bytes[..4] != MAGIC {
        return Err(Reject::Magic);
    }
    if bytes[4] != VERSION {
        return Err(Reject::Version);
    }
    if bytes[5] != kind as u8 {
        return Err(Reject::Kind);
    }
    let crc_at = len - TAG_LEN - CRC_LEN;
    let mut crc = [0u8; CRC_LEN];
    crc.copy_from_slice(&bytes[crc_at..crc_at + CRC_LEN]);
    if crc32(&bytes[..crc_at]) != u32::from_le_bytes(crc) {
        return Err(Reject::Checksum);
    }
    let auth = match bytes[7] {
        0 => AuthMode::None,
        1 => AuthMode::HmacSha256,
        _ => return Err(Reject::Malformed),
    };
    if auth == AuthMode::None && bytes[len - TAG_LEN..].iter().any(|&b| b != 0) {
        return Err(Reject::Malformed);
    }
    let mut r = Reader { buf: bytes, at: 8 };
    let ids = Ids {
        session: r.u64(),
        heard: r.u64(),
    };
    let (seq, sent) = (r.u64(), r.f64());
    Ok(Checked {
        flags: bytes[6],
        auth,
        ids,
        seq,
        sent,
        payload: r,
    })
}

fn write_forward(p: &ForwardPacket, ids: Ids, auth: AuthMode, buf: &mut [u8]) {
    let flags = if p.link_up { FLAG_LINK_UP } else { 0 };
    let mut w = header(buf, Kind::Forward, flags, auth, ids, p.seq, p.sent);
    w.f64(p.q);
    w.f64(p.qd);
    p.aux.iter().for_each(|&a| w.f64(a));
    seal_crc(w);
}

fn read_forward(bytes: &[u8], aux: bool) -> Result<Decoded<ForwardPacket>, Reject> {
    let mut c = check(bytes, Kind::Forward, FORWARD_LEN)?;
    if c.flags & !FLAG_LINK_UP != 0 {
        return Err(Reject::Malformed);
    }
    let r = &mut c.payload;
    let (q, qd) = (r.f64(), r.f64());
    let mut a = [0.0; AUX];
    a.iter_mut().for_each(|v| *v = r.f64());
    let packet = ForwardPacket {
        seq: c.seq,
        sent: c.sent,
        q,
        qd,
        aux: a,
        link_up: c.flags & FLAG_LINK_UP != 0,
    };
    plausible(packet, c.ids, c.auth, aux)
}

fn write_feedback(p: &FeedbackPacket, ids: Ids, auth: AuthMode, buf: &mut [u8]) {
    let flags =
        if p.link_up { FLAG_LINK_UP } else { 0 } | if p.echo.is_some() { FLAG_ECHO } else { 0 };
    let mut w = header(buf, Kind::Feedback, flags, auth, ids, p.seq, p.sent);
    for v in [p.q, p.qd, p.t_e, p.torque, p.impulse] {
        w.f64(v);
    }
    // An absent echo is written as zeros, and must read as zeros.
    let e = p.echo.unwrap_or(Echo {
        seq: 0,
        sent: 0.0,
        q: 0.0,
    });
    w.u64(e.seq);
    w.f64(e.sent);
    w.f64(e.q);
    p.aux.iter().for_each(|&a| w.f64(a));
    seal_crc(w);
}

fn read_feedback(bytes: &[u8], aux: bool) -> Result<Decoded<FeedbackPacket>, Reject> {
    let mut c = check(bytes, Kind::Feedback, FEEDBACK_LEN)?;
    if c.flags & !(FLAG_LINK_UP | FLAG_ECHO) != 0 {
        return Err(Reject::Malformed);
    }
    let r = &mut c.payload;
    let (q, qd, t_e, torque, impulse) = (r.f64(), r.f64(), r.f64(), r.f64(), r.f64());
    let (e_seq, e_sent_bits, e_q_bits) = (r.u64(), r.u64(), r.u64());
    let echo = if c.flags & FLAG_ECHO != 0 {
        Some(Echo {
            seq: e_seq,
            sent: f64::from_bits(e_sent_bits),
            q: f64::from_bits(e_q_bits),
        })
    } else if (e_seq | e_sent_bits | e_q_bits) != 0 {
        return Err(Reject::Malformed);
    } else {
        None
    };
    let mut a = [0.0; AUX];
    a.iter_mut().for_each(|v| *v = r.f64());
    let packet = FeedbackPacket {
        seq: c.seq,
        sent: c.sent,
        q,
        qd,
        t_e,
        torque,
        impulse,
        echo,
        aux: a,
        link_up: c.flags & FLAG_LINK_UP != 0,
    };
    plausible(packet, c.ids, c.auth, aux)
}

fn plausible<P: Sequenced>(
    packet: P,
    ids: Ids,
    auth: AuthMode,
    aux: bool,
) -> Result<Decoded<P>, Reject> {
    if packet.valid(aux) {
        Ok(Decoded {
            session: ids.session,
            heard: ids.heard,
            auth,
            packet,
        })
    } else {
        Err(Reject::Invalid)
    }
}

/// Encode `p` with the header's session ids `ids` and the `auth` byte into `out`, tag
/// zero ([`super::auth::seal`] fills it in on a keyed link).
pub fn encode_forward(p: &ForwardPacket, ids: Ids, auth: AuthMode, out: &mut [u8; FORWARD_LEN]) {
    write_forward(p, ids, auth, out);
}

/// Decode a forward datagram (the tag is not checked here: [`super::auth::open`] does);
/// with `aux`, the `aux` values are checked for plausibility too.
pub fn decode_forward(bytes: &[u8], aux: bool) -> Result<Decoded<ForwardPacket>, Reject> {
    read_forward(bytes, aux)
}

/// Encode `p` with the header's session ids `ids` and the `auth` byte into `out`, tag zero.
pub fn encode_feedback(p: &FeedbackPacket, ids: Ids, auth: AuthMode, out: &mut [u8; FEEDBACK_LEN]) {
    write_feedback(p, ids, auth, out);
}

/// Decode a feedback datagram (the tag is not checked here); with `aux`, the `aux` values
/// are checked for plausibility too.
pub fn decode_feedback(bytes: &[u8], aux: bool) -> Result<Decoded<FeedbackPacket>, Reject> {
    read_feedback(bytes, aux)
}

impl Wire for ForwardPacket {
    const KIND: Kind = Kind::Forward;
    const LEN: usize = FORWARD_LEN;

    fn write(&self, ids: Ids, auth: AuthMode, out: &mut [u8; MAX_LEN]) -> usize {
        write_forward(self, ids, auth, &mut out[..FORWARD_LEN]);
        FORWARD_LEN
    }

    fn read(bytes: &[u8], aux: bool) -> Result<Decoded<Self>, Reject> {
        read_forward(bytes, aux)
    }
}

impl Wire for FeedbackPacket {
    const KIND: Kind = Kind::Feedback;
    const LEN: usize = FEEDBACK_LEN;

    fn write(&self, ids: Ids, auth: AuthMode, out: &mut [u8; MAX_LEN]) -> usize {
        write_feedback(self, ids, auth, &mut out[..FEEDBACK_LEN]);
        FEEDBACK_LEN
    }

    fn read(bytes: &[u8], aux: bool) -> Result<Decoded<Self>, Reject> {
        read_feedback(bytes, aux)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc32_is_the_ieee_crc() {
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
        assert_eq!(crc32(b""), 0);
        assert_eq!(
            crc32(b"The quick brown fox jumps over the lazy dog"),
            0x414F_A339
        );
    }

    #[test]
    fn sizes() {
        assert_eq!((FORWARD_LEN, FEEDBACK_LEN, MAX_LEN), (108, 156, 156));
    }

    #[test]
    fn reasons_are_indexed_in_order() {
        for (i, r) in Reject::ALL.iter().enumerate() {
            assert_eq!(r.index(), i);
        }
        let mut c = RejectCounts::new();
        c.add(Reject::Mac);
        c.add(Reject::Mac);
        c.add(Reject::Size);
        assert_eq!(
            (c.get(Reject::Mac), c.get(Reject::Size), c.total()),
            (2, 1, 3)
        );
        assert_eq!(c.iter().filter(|&(_, n)| n > 0).count(), 2);
    }
}
