//! Stopping a long call early. [`simulate_with`](crate::sim::system::simulate_with),
//! [`simulate_many_with`](crate::sim::system::simulate_many_with) and
//! [`soak_with`](crate::sim::soak::soak_with) take a hook that says whether to stop; when it
//! does, the call ends with [`Error::Interrupted`]. The core knows nothing of signals: the
//! Python binding's hook checks for Ctrl-C (`teleop-py`'s `interrupt.rs`).
//!
//! A run asks its hook every [`STOP_EVERY`] ticks, so the hook costs nothing per tick
//! and a stop is seen within [`STOP_EVERY`] ticks (0.1 ms of a typical run, a few ms of
//! the slowest, a 10 000-model delay-observer bank). A batch's workers share a flag;
//! the calling thread waits for them, calling its own hook every [`POLL_INTERVAL`] and
//! raising the flag when told to stop.

use std::time::Duration;

use crate::{Error, Result};

/// A run asks its stop hook every this many ticks.
pub const STOP_EVERY: u64 = 64;

/// The calling thread of a batch calls its stop hook this often while its workers run.
pub const POLL_INTERVAL: Duration = Duration::from_millis(20);

/// A stop hook that never stops.
pub fn never() -> bool {
    false
}

/// At tick `k`, ask `stop` if it is its turn ([`STOP_EVERY`]): [`Error::Interrupted`] when
/// it says stop.
#[inline]
pub fn check(stop: &mut dyn FnMut() -> bool, k: u64) -> Result<()> {
    if k.is_multiple_of(STOP_EVERY) && stop() {
        Err(Error::Interrupted)
    } else {
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_hook_is_asked_every_stop_every_ticks() {
        let mut asked = Vec::new();
        let mut hook = || {
            asked.push(());
            false
        };
        for k in 0..(3 * STOP_EVERY) {
            check(&mut hook, k).unwrap();
        }
        assert_eq!(asked.len(), 3);
        let mut yes = || true;
        assert_eq!(check(&mut yes, 1), Ok(()));
        assert_eq!(check(&mut yes, STOP_EVERY), Err(Error::Interrupted));
        assert!(!never());
    }
}
