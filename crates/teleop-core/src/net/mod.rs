//! Master and slave as two processes over UDP (issue 16): the wire format of their
//! packets ([`wire`]), the keyed MAC, anti-replay window and session rule that
//! authenticate them ([`auth`]), the non-blocking socket that carries them ([`link`]),
//! the real-time loop that runs a side at its tick ([`rt`]), the device backends it
//! drives ([`backend`]; a Touch/Phantom through OpenHaptics, [`openhaptics`]) and the side as a whole ([`node`]). `docs/realtime.md` describes
//! the datagrams byte by byte, the loop's timing and the emulation.
//!
//! Nothing on the per-tick path allocates, and no input, however damaged or forged,
//! panics or reaches a controller undecoded: it is refused with a [`wire::Reject`] reason
//! and counted.

pub mod auth;
pub mod backend;
pub mod link;
pub mod node;
pub mod openhaptics;
pub mod rt;
pub mod wire;

pub use auth::{load_key, requires_key, Key};
pub use link::{Link, LinkSettings, MasterLink, Receiver, SlaveLink};
pub use node::{run_master, run_slave, NodeLog, NodeSettings};
pub use wire::{Reject, RejectCounts};
