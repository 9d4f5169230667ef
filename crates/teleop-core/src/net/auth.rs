//! Authentication of the UDP link: a keyed MAC on every datagram, an anti-replay window
//! over sequence numbers, and the rule by which a restarted peer's new session is taken.
//!
//! **MAC.** With a pre-shared key ([`load_key`]), every datagram ends in the first 16
//! bytes of HMAC-SHA256 (RFC 2104, FIPS 180-4; truncation to 128 bits as RFC 2104 §5 and
//! RFC 4868 allow) of every byte before the tag: header, payload and CRC. The receiver
//! checks it before decoding anything, in constant time ([`Key::verify`]). The key's
//! HMAC state (the hashed inner and outer pads) is computed once, when the key is loaded,
//! and copied on the stack for each datagram: nothing allocates.
//!
//! **Replay.** Each session's sequence numbers pass a 64-packet sliding window
//! ([`ReplayWindow`], after RFC 4303 §3.4.3): a number seen already inside the window, or
//! older than it, is refused ([`Reject::Replay`], [`Reject::Stale`]). It is kept only on a
//! keyed link: without a MAC anyone can forge any sequence number, and one forged high
//! number would shut the window on the genuine stream (the receiver's
//! [`crate::control::packet::Held`] guards an unkeyed link against that instead).
//!
//! **Sessions.** Each process draws a random 64-bit session id from the OS
//! ([`session_id`]) and sends it in every datagram, under the MAC. A receiver takes the
//! first session it hears; a different one ([`SessionGate`]) only after more than `t_max`
//! of silence from the current session (the watchdog's broken connection, so a restarted
//! peer resumes), and never one it has left ([`RETIRED`] are remembered). A recorded
//! stream cannot be replayed: its own session's packets fail the window, and an earlier
//! session is retired or, while the current one talks, refused.
//!
//! **Handshake.** Every datagram also carries the receiver's session id as its sender last
//! heard it (the header's `heard`, 0 before it has heard any). A link's gate knows its own
//! session ([`SessionGate::with_own`]) and takes a first or new session only from a
//! datagram that has heard it: proof, under the MAC, that the sender is alive now and
//! talking to this process. A recording of an earlier run carries an earlier session of
//! this side and is refused ([`Reject::Session`]), even by a receiver that has not yet
//! heard the genuine peer. Two fresh sides find each other in about a round trip: each
//! sends the session of the last authenticated datagram it has heard
//! (`Receiver::heard_id` in `link.rs`), which the other then sees echoed.
//!
//! Without a key the link checks only the CRC (and the session rule), and
//! [`requires_key`] says where that is allowed: loopback addresses only.

use std::io::Read;
use std::net::SocketAddr;
use std::path::Path;

use hmac::{Hmac, KeyInit, Mac};
use sha2::Sha256;

use super::wire::{AuthMode, Decoded, Ids, Reject, Wire, MAX_LEN, TAG_LEN};
use crate::{Error, Result};

/// Fewest bytes a key file may hold: 16 (128 bits).
pub const KEY_MIN: usize = 16;

/// Most bytes a key file may hold: 4096 (a longer file is not a key; HMAC hashes any key
/// longer than 64 bytes down to 32 anyway).
pub const KEY_MAX: usize = 4096;

/// Packets of the anti-replay window.
pub const REPLAY_WINDOW: u64 = 64;

/// Earlier sessions of the peer a [`SessionGate`] remembers, and refuses: 8.
pub const RETIRED: usize = 8;

/// A pre-shared key, held as its precomputed HMAC-SHA256 state. Its `Debug` shows nothing
/// of it, and no error names it.
#[derive(Clone)]
pub struct Key {
    mac: Hmac<Sha256>,
}

impl core::fmt::Debug for Key {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str("Key(<redacted>)")
    }
}

impl Key {
    /// A key of `bytes`, at least [`KEY_MIN`] and at most [`KEY_MAX`] of them; an
    /// [`Error::Config`] for `"key"` otherwise (saying only how long it was).
    pub fn new(bytes: &[u8]) -> Result<Self> {
        if bytes.len() < KEY_MIN || bytes.len() > KEY_MAX {
            return Err(Error::config(
                "key",
                format!("{} bytes", bytes.len()),
                format!("a key has {KEY_MIN} to {KEY_MAX} bytes"),
            ));
        }
        // HMAC takes a key of any length: this cannot fail, but is not unwrapped.
        let mac = <Hmac<Sha256> as KeyInit>::new_from_slice(bytes)
            .map_err(|_| Error::config("key", "", "refused by HMAC"))?;
        Ok(Self { mac })
    }

    /// The tag of `msg`: the first [`TAG_LEN`] bytes of HMAC-SHA256 under the key.
    pub fn tag(&self, msg: &[u8]) -> [u8; TAG_LEN] {
        let mut m = self.mac.clone();
        m.update(msg);
        let full = m.finalize().into_bytes();
        let mut t = [0u8; TAG_LEN];
        t.copy_from_slice(&full[..TAG_LEN]);
        t
    }

    /// Whether `tag` is the tag of `msg`, compared in constant time (a tag of any other
    /// length than [`TAG_LEN`] is refused).
    pub fn verify(&self, msg: &[u8], tag: &[u8]) -> bool {
        if tag.len() != TAG_LEN {
            return false;
        }
        let mut m = self.mac.clone();
        m.update(msg);
        m.verify_truncated_left(tag).is_ok()
    }
}

/// The key in the file at `path`: its bytes exactly as they are (a trailing newline is
/// part of the key: both sides must use the same file), [`KEY_MIN`] to [`KEY_MAX`] of
/// them. An [`Error::Config`] for `"key_file"` naming the path when it cannot be read or
/// has the wrong length; the key's bytes are never in it, and the buffer read is wiped.
///
/// On Unix the file must be its owner's alone, as `ssh` requires of a private key: a key
/// that the group or others may read (or write) is refused before a byte is read, with the
/// mode in the message (`chmod 600` it). Whoever can read the key can command the robot.
pub fn load_key(path: impl AsRef<Path>) -> Result<Key> {
    let path = path.as_ref();
    let shown = path.display();
    let mut buf = Vec::with_capacity(KEY_MAX + 1);
    let cannot = |e: std::io::Error| unreadable(&shown, &e);
    let read = std::fs::File::open(path).map_err(cannot).and_then(|f| {
        owner_only(&f, &shown)?;
        f.take(KEY_MAX as u64 + 1)
            .read_to_end(&mut buf)
            .map_err(cannot)
    });
    let key = read.and_then(|n| {
        if n < KEY_MIN {
            Err(Error::config(
                "key_file",
                &shown,
                format!("holds {n} bytes; a key has at least {KEY_MIN}"),
            ))
        } else if n > KEY_MAX {
            Err(Error::config(
                "key_file",
                &shown,
                format!("holds more than {KEY_MAX} bytes; a key has at most that"),
            ))
        } else {
            Key::new(&buf).map_err(|e| e.prefixed("key_file"))
        }
    });
    wipe(&mut buf);
    key
}

/// The error for a key file that cannot be opened, inspected or read (the I/O error's kind
/// only: no bytes of the file).
fn unreadable(shown: &std::path::Display<'_>, e: &std::io::Error) -> Error {
    Error::config("key_file", shown, format!("cannot be read: {}", e.kind()))
}

/// Refuse a key file whose permissions let anyone but its owner read or write it.
#[cfg(unix)]
fn owner_only(f: &std::fs::File, shown: &std::path::Display<'_>) -> Result<()> {
    use std::os::unix::fs::PermissionsExt;
    let mode = f
        .metadata()
        .map_err(|e| unreadable(shown, &e))?
        .permissions()
        .mode();
    if mode & 0o077 != 0 {
        return Err(Error::config(
            "key_file",
            shown,
            format!(
                "may be read or written by others (mode {:o}); a key must be its owner's \
                 alone: chmod 600 it",
                mode & 0o777
            ),
        ));
    }
    Ok(())
}

/// Elsewhere the file's access is the OS's (no Unix mode to check).
#[cfg(not(unix))]
fn owner_only(_: &std::fs::File, _: &std::path::Display<'_>) -> Result<()> {
    Ok(())
}

/// Overwrite `buf` with zeros in a way the optimiser keeps.
fn wipe(buf: &mut [u8]) {
    for b in buf.iter_mut() {
        // SAFETY: `b` is a valid, aligned, exclusive reference to a byte.
        unsafe { core::ptr::write_volatile(b, 0) };
    }
    core::sync::atomic::compiler_fence(core::sync::atomic::Ordering::SeqCst);
}

/// Whether a link bound to or talking to `addr` needs a key: `false` only for loopback
/// addresses (`127.0.0.0/8`, `::1`, and `::ffff:127.x.y.z`).
pub fn requires_key(addr: &SocketAddr) -> bool {
    !addr.ip().to_canonical().is_loopback()
}

/// A fresh random session id from the OS's generator (`getrandom(2)` on Linux, through
/// the `getrandom` crate, which also serves macOS and Windows): 64 bits, so that two
/// processes' ids differ but with probability 2⁻⁶⁴. An [`Error::Input`] for
/// `"session_id"` if the OS gives none.
pub fn session_id() -> Result<u64> {
    getrandom::u64()
        .map_err(|e| Error::input("session_id", format!("the OS gave no random bytes: {e}")))
}

/// The datagram of `p` with the header's session ids `ids` into `out`, its tag computed
/// under `key` (the auth byte set to HMAC-SHA256), or zero without a key; returns its
/// length, [`Wire::LEN`]. Allocates nothing.
pub fn seal<P: Wire>(p: &P, ids: Ids, key: Option<&Key>, out: &mut [u8; MAX_LEN]) -> usize {
    let mode = if key.is_some() {
        AuthMode::HmacSha256
    } else {
        AuthMode::None
    };
    let n = p.write(ids, mode, out);
    if let Some(k) = key {
        let tag = k.tag(&out[..n - TAG_LEN]);
        out[n - TAG_LEN..n].copy_from_slice(&tag);
    }
    n
}

/// The packet in datagram `bytes`, authenticated then decoded: with `key`, its size and
/// then its MAC are checked before anything else is read ([`Reject::Size`],
/// [`Reject::Mac`]); then the wire format's checks ([`Wire::read`]); and the datagram's
/// auth byte must be this link's mode ([`Reject::Mac`] if not: a keyed peer and one
/// without a key exchange nothing). Allocates nothing.
pub fn open<P: Wire>(
    bytes: &[u8],
    key: Option<&Key>,
    aux: bool,
) -> core::result::Result<Decoded<P>, Reject> {
    if bytes.len() != P::LEN {
        return Err(Reject::Size);
    }
    let mode = match key {
        Some(k) => {
            let (msg, tag) = bytes.split_at(P::LEN - TAG_LEN);
            if !k.verify(msg, tag) {
                return Err(Reject::Mac);
            }
            AuthMode::HmacSha256
        }
        None => AuthMode::None,
    };
    let d = P::read(bytes, aux)?;
    if d.auth != mode {
        return Err(Reject::Mac);
    }
    Ok(d)
}

/// A 64-packet anti-replay window over one session's sequence numbers (RFC 4303 §3.4.3):
/// the highest number taken and a bitmap of the 64 numbers ending with it. Allocates
/// nothing.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ReplayWindow {
    top: Option<u64>,
    /// Bit `i`: number `top − i` was taken.
    seen: u64,
}

impl ReplayWindow {
    /// Nothing taken yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Whether `seq` would be taken: [`Reject::Replay`] if taken already,
    /// [`Reject::Stale`] if [`REPLAY_WINDOW`] or more behind the highest taken.
    pub fn check(&self, seq: u64) -> core::result::Result<(), Reject> {
        let Some(top) = self.top else { return Ok(()) };
        if seq > top {
            return Ok(());
        }
        let behind = top - seq;
        if behind >= REPLAY_WINDOW {
            Err(Reject::Stale)
        } else if self.seen & (1u64 << behind) != 0 {
            Err(Reject::Replay)
        } else {
            Ok(())
        }
    }

    /// Take `seq` if [`ReplayWindow::check`] allows it, sliding the window when it is the
    /// highest yet.
    pub fn admit(&mut self, seq: u64) -> core::result::Result<(), Reject> {
        self.check(seq)?;
        match self.top {
            Some(top) if seq <= top => self.seen |= 1u64 << (top - seq),
            Some(top) => {
                let ahead = seq - top;
                self.seen = if ahead >= REPLAY_WINDOW {
                    1
                } else {
                    (self.seen << ahead) | 1
                };
                self.top = Some(seq);
            }
            None => {
                self.top = Some(seq);
                self.seen = 1;
            }
        }
        Ok(())
    }

    /// The highest sequence number taken, if any.
    pub fn top(&self) -> Option<u64> {
        self.top
    }
}

/// What a [`SessionGate`] did with a datagram it let through.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Admitted {
    /// The first session heard: taken.
    First,
    /// The current session.
    Same,
    /// A new session after more than `t_max` of silence from the current one (the peer
    /// restarted): taken, the old one retired. The receiver starts its stream anew.
    New,
}

/// The peer's session and, on a keyed link, its anti-replay window: which authenticated
/// datagrams belong to the stream (see the module's documentation). Times are seconds of
/// a monotonic clock, passed in by the caller. Allocates nothing.
#[derive(Debug, Clone)]
pub struct SessionGate {
    t_max: f64,
    replay: bool,
    /// This side's own session: a first or new session is taken only from a datagram
    /// that has heard it. `None`: no handshake (a receiver tested on its own).
    own: Option<u64>,
    current: Option<u64>,
    last_heard: f64,
    window: ReplayWindow,
    retired: [u64; RETIRED],
    n_retired: usize,
    changes: u64,
}

impl SessionGate {
    /// A gate that takes a new session after more than `t_max` (s, finite and > 0) of
    /// silence, with an anti-replay window if `replay` (a keyed link). An
    /// [`Error::Config`] for `"t_max"` otherwise.
    pub fn new(t_max: f64, replay: bool) -> Result<Self> {
        if !(t_max.is_finite() && t_max > 0.0) {
            return Err(Error::config("t_max", t_max, "must be finite and > 0"));
        }
        Ok(Self {
            t_max,
            replay,
            own: None,
            current: None,
            last_heard: f64::NEG_INFINITY,
            window: ReplayWindow::new(),
            retired: [0; RETIRED],
            n_retired: 0,
            changes: 0,
        })
    }

    /// This gate, with the handshake: a first or new session is taken only from a
    /// datagram whose `heard` is `own`, this side's session (see the module's
    /// documentation).
    pub fn with_own(mut self, own: u64) -> Self {
        self.own = Some(own);
        self
    }

    /// Let through, at `now`, an authenticated datagram of session `ids.session` numbered
    /// `seq`, or refuse it: [`Reject::Session`] for another session than the current one
    /// within `t_max` of the current one's last datagram taken, for a retired session, or
    /// (with [`SessionGate::with_own`]) for a first or new session whose `ids.heard` is
    /// not this side's own; [`Reject::Replay`] or [`Reject::Stale`] from the window. Only
    /// a datagram let through counts as hearing the peer (a replayed one does not keep a
    /// session alive).
    pub fn admit(
        &mut self,
        ids: Ids,
        seq: u64,
        now: f64,
    ) -> core::result::Result<Admitted, Reject> {
        let session = ids.session;
        let how = match self.current {
            None => Admitted::First,
            Some(c) if c == session => Admitted::Same,
            Some(c) => {
                let retired = self.retired[..self.n_retired].contains(&session);
                // NaN times compare false: such a datagram is refused.
                let silent = now - self.last_heard > self.t_max;
                if retired || !silent {
                    return Err(Reject::Session);
                }
                if self.own.is_some_and(|o| o != ids.heard) {
                    return Err(Reject::Session);
                }
                self.retire(c);
                Admitted::New
            }
        };
        if how == Admitted::First && self.own.is_some_and(|o| o != ids.heard) {
            return Err(Reject::Session);
        }
        if how != Admitted::Same {
            self.current = Some(session);
            self.window = ReplayWindow::new();
        }
        if self.replay {
            self.window.admit(seq)?;
        }
        self.last_heard = now;
        if how == Admitted::New {
            self.changes = self.changes.saturating_add(1);
        }
        Ok(how)
    }

    fn retire(&mut self, session: u64) {
        if self.n_retired < RETIRED {
            self.retired[self.n_retired] = session;
            self.n_retired += 1;
        } else {
            self.retired.rotate_left(1);
            self.retired[RETIRED - 1] = session;
        }
    }

    /// The peer's current session, if one was heard.
    pub fn current(&self) -> Option<u64> {
        self.current
    }

    /// When the current session's last datagram was let through (−∞ before any).
    pub fn last_heard(&self) -> f64 {
        self.last_heard
    }

    /// Times a new session was taken ([`Admitted::New`]).
    pub fn changes(&self) -> u64 {
        self.changes
    }

    /// The silence, s, after which a new session is taken.
    pub fn t_max(&self) -> f64 {
        self.t_max
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hmac_sha256_matches_rfc_4231_case_2() {
        // RFC 4231 test case 2 uses a 4-byte key, shorter than a key file may hold: the
        // state is built directly to check the primitive.
        let mut m = <Hmac<Sha256> as KeyInit>::new_from_slice(b"Jefe").unwrap();
        m.update(b"what do ya want for nothing?");
        let t = m.finalize().into_bytes();
        assert_eq!(
            t[..16],
            [
                0x5b, 0xdc, 0xc1, 0x46, 0xbf, 0x60, 0x75, 0x4e, 0x6a, 0x04, 0x24, 0x26, 0x08, 0x95,
                0x75, 0xc7
            ]
        );
        // RFC 4231 test case 1: a 20-byte key.
        let k = Key::new(&[0x0b; 20]).unwrap();
        assert_eq!(
            k.tag(b"Hi There"),
            [
                0xb0, 0x34, 0x4c, 0x61, 0xd8, 0xdb, 0x38, 0x53, 0x5c, 0xa8, 0xaf, 0xce, 0xaf, 0x0b,
                0xf1, 0x2b
            ]
        );
        assert!(k.verify(b"Hi There", &k.tag(b"Hi There")));
        assert!(!k.verify(b"Hi there", &k.tag(b"Hi There")));
        assert!(!k.verify(b"Hi There", &k.tag(b"Hi There")[..8]));
    }

    #[test]
    fn window_slides() {
        let mut w = ReplayWindow::new();
        assert_eq!(w.admit(100), Ok(()));
        assert_eq!(w.admit(100), Err(Reject::Replay));
        // The window is 37..=100.
        assert_eq!(w.admit(36), Err(Reject::Stale));
        assert_eq!(w.admit(37), Ok(()));
        assert_eq!(w.admit(37), Err(Reject::Replay));
        assert_eq!(w.admit(99), Ok(()));
        assert_eq!(w.admit(102), Ok(()));
        // Now 39..=102: 38 fell out (102 − 38 = 64).
        assert_eq!(w.check(38), Err(Reject::Stale));
        assert_eq!(w.check(39), Ok(()));
        assert_eq!(w.check(100), Err(Reject::Replay));
        assert_eq!(w.check(101), Ok(()));
        assert_eq!(w.admit(u64::MAX), Ok(()));
        assert_eq!(w.check(102), Err(Reject::Stale));
        assert_eq!(w.top(), Some(u64::MAX));
    }

    #[test]
    fn requires_key_only_off_loopback() {
        for a in [
            "127.0.0.1:1",
            "127.8.9.1:5",
            "[::1]:7",
            "[::ffff:127.0.0.1]:9",
        ] {
            assert!(!requires_key(&a.parse().unwrap()), "{a}");
        }
        for a in [
            "0.0.0.0:1",
            "192.168.1.2:3",
            "[::]:4",
            "10.0.0.1:80",
            "[fe80::1]:2",
        ] {
            assert!(requires_key(&a.parse().unwrap()), "{a}");
        }
    }

    #[test]
    fn key_debug_shows_nothing() {
        let k = Key::new(b"0123456789abcdef-secret").unwrap();
        assert_eq!(format!("{k:?}"), "Key(<redacted>)");
        let e = Key::new(b"short-secret").unwrap_err().to_string();
        assert!(!e.contains("short-secret"), "{e}");
        assert!(Key::new(&[0; KEY_MAX + 1]).is_err());
    }
}
