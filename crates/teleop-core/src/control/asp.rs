//! The adaptive Smith predictor (7) at the master, as DESIGN §3.3 reads (24a):
//! `T_fb(t) = T̂_ve(t) + T̂_e,received(t) − T̂_ve(t − τ̂(t))`.
//!
//! The VIM's prediction `T̂_ve` is undelayed; the slave's estimate arrives a feedback delay
//! late and answers master motion a round trip old, so it is compared with the prediction
//! delayed by the *estimated* round trip `τ̂` ((9)–(10): the delay leaves the loop when the
//! model and the delay estimate are right). `τ̂` is rarely a whole number of ticks: the
//! [`DelayLine`] interpolates linearly between stored samples.

use crate::{validate, Error, Result};

/// Most samples a [`DelayLine`] holds (`⌈max_delay/dt⌉ + 2`): 2²⁴, 128 MiB, as the
/// channel's `MAX_RING_SLOTS`: the longest round trip the delay observer allows
/// (`delay_observer::MAX_TAU`, 60 s) at a tick down to 3.6 µs.
pub const MAX_LINE_SLOTS: usize = 1 << 24;

/// A fixed-capacity history of one signal, read at fractional delays.
#[derive(Debug, Clone)]
pub struct DelayLine {
    buf: Vec<f64>,
    head: usize,
    dt: f64,
}

impl DelayLine {
    /// A line holding at least `max_delay` seconds at tick `dt`, filled with `initial`
    /// (the signal's value before the first push). Allocates once, here, fallibly: more
    /// than [`MAX_LINE_SLOTS`] samples, or a history that does not fit in memory, is an
    /// [`Error::Config`] for `"max_delay"`.
    pub fn new(max_delay: f64, dt: f64, initial: f64) -> Result<Self> {
        validate::positive("dt", dt)?;
        validate::nonnegative("max_delay", max_delay)?;
        validate::finite("initial", initial)?;
        let refuse =
            |why: String| Error::config("max_delay", format!("{max_delay} s at dt {dt} s"), why);
        // In floating point, so that no cast can wrap or saturate.
        let ticks = (max_delay / dt).ceil();
        if !(ticks.is_finite() && ticks + 2.0 <= MAX_LINE_SLOTS as f64) {
            return Err(refuse(format!(
                "needs more than {MAX_LINE_SLOTS} samples of history"
            )));
        }
        let n = ticks as usize + 2;
        let mut buf = Vec::new();
        buf.try_reserve_exact(n)
            .map_err(|_| refuse(format!("its {n} samples of history do not fit in memory")))?;
        buf.resize(n, initial);
        Ok(Self { buf, head: 0, dt })
    }

    /// Store this tick's value (the newest, at delay 0).
    pub fn push(&mut self, v: f64) {
        self.head = (self.head + 1) % self.buf.len();
        self.buf[self.head] = v;
    }

    /// The value `delay` seconds ago, linearly interpolated between ticks; a negative (or
    /// NaN) delay reads the newest value, one beyond the capacity the oldest.
    pub fn at(&self, delay: f64) -> f64 {
        let n = self.buf.len();
        // `max` maps NaN to 0: the newest value, so a Smith correction with an unknown
        // delay is no correction.
        let d = (delay / self.dt).max(0.0);
        let max = (n - 1) as f64;
        if d >= max {
            return self.buf[(self.head + 1) % n];
        }
        let i = d.floor();
        let frac = d - i;
        let i = i as usize;
        let a = self.buf[(self.head + n - i) % n];
        let b = self.buf[(self.head + n - i - 1) % n];
        a + frac * (b - a)
    }

    /// The longest delay that can be read exactly, s.
    pub fn capacity(&self) -> f64 {
        (self.buf.len() - 1) as f64 * self.dt
    }
}

/// The fed-back torque of the Smith predictor (DESIGN §3.3).
pub fn smith_feedback(t_ve: f64, t_e_received: f64, t_ve_delayed: f64) -> f64 {
    t_ve + t_e_received - t_ve_delayed
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_whole_and_fractional_delays() {
        let mut l = DelayLine::new(0.01, 1e-3, 0.0).unwrap();
        for k in 0..20 {
            l.push(k as f64);
        }
        assert_eq!(l.at(0.0), 19.0);
        assert!((l.at(3e-3) - 16.0).abs() < 1e-12);
        assert!((l.at(3.25e-3) - 15.75).abs() < 1e-9);
        // Beyond the capacity: the oldest sample held.
        let oldest = l.at(1.0);
        assert_eq!(oldest, l.at(l.capacity()));
        assert!(l.at(-1.0) == 19.0);
        assert!(l.at(f64::NAN) == 19.0);
    }

    #[test]
    fn a_history_beyond_its_bound_is_refused_not_wrapped() {
        // (1.8e16/1e-3) + 2 once overflowed the allocation (a panic); beyond usize::MAX
        // the cast saturated and the + 2 wrapped to a line of 1 sample.
        for (max_delay, dt) in [
            (1e9, 1e-3),
            (1.8e16, 1e-3),
            (1e300, 1e-3),
            (60.0, 1e-300),
            (f64::MAX, 1e-3),
        ] {
            assert!(
                matches!(
                    DelayLine::new(max_delay, dt, 0.0),
                    Err(Error::Config { ref field, .. }) if field == "max_delay"
                ),
                "{max_delay} at {dt}"
            );
        }
        let l = DelayLine::new(60.0, 1e-3, 0.0).unwrap();
        assert!(l.capacity() >= 60.0);
        let top = (MAX_LINE_SLOTS - 2) as f64;
        assert!(DelayLine::new(top, 1.0, 0.0).is_ok());
        assert!(DelayLine::new(top + 1.0, 1.0, 0.0).is_err());
    }

    #[test]
    fn holds_the_initial_value_before_history() {
        let mut l = DelayLine::new(0.1, 1e-3, 0.5).unwrap();
        l.push(1.0);
        assert_eq!(l.at(0.05), 0.5);
        assert!((l.at(0.5e-3) - 0.75).abs() < 1e-12);
    }

    #[test]
    fn exact_model_and_delay_cancel_the_delayed_feedback() {
        // When T̂_e arrives exactly τ late and τ̂ = τ, T_fb is the undelayed prediction.
        let dt = 1e-3;
        let tau = 0.0834;
        let mut l = DelayLine::new(0.5, dt, 0.0).unwrap();
        // Smooth: linear interpolation of a fractional delay errs by ~ f''·dt²/8.
        let f = |t: f64| 1.5 + (3.0 * t).sin();
        for k in 0..2000 {
            let t = k as f64 * dt;
            l.push(f(t));
            let received = if t >= tau { f(t - tau) } else { 0.0 };
            let fb = smith_feedback(f(t), received, l.at(tau));
            if t > 0.2 {
                assert!((fb - f(t)).abs() < 1e-5, "t {t}: {fb} vs {}", f(t));
            }
        }
    }
}
