//! Estimators: the Padé delay model (16–18), the delay observer (19–20) and the IEAOB
//! (13, 21–23), and the health check they share.

mod bank;
pub mod delay_observer;
pub mod health;
pub mod ieaob;
pub mod kalman;
pub mod pade;

/// Largest magnitude of a plausible input or measurement of a standalone estimator
/// (positions in rad, torques in N·m): `10⁶`, as a packet's
/// [`crate::control::packet::PACKET_MAX`]: far beyond any device, and far below what
/// overflows in a covariance (`10¹²` squared). An input `u` beyond it is refused
/// ([`crate::Error::Input`]), a measurement `y` beyond it skipped and counted, as a NaN
/// one.
pub const SIGNAL_MAX: f64 = 1e6;

/// Whether `v` is a plausible signal: finite and within [`SIGNAL_MAX`].
#[inline]
pub fn plausible(v: f64) -> bool {
    v.abs() <= SIGNAL_MAX
}
