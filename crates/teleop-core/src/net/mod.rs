//! Master and slave as two processes over UDP (issue 16): the wire format of their
//! packets ([`wire`]), the keyed MAC, anti-replay window and session rule that
//! authenticate them ([`auth`]), and the non-blocking socket that carries them ([`link`]).
//! `docs/realtime.md` describes the datagrams byte by byte.
//!
//! Nothing on the per-tick path allocates, and no input, however damaged or forged,
//! panics or reaches a controller undecoded: it is refused with a [`wire::Reject`] reason
//! and counted.

pub mod auth;
pub mod link;
pub mod wire;

pub use auth::{load_key, requires_key, Key};
pub use link::{Link, LinkSettings, MasterLink, Receiver, SlaveLink};
pub use wire::{Reject, RejectCounts};
