//! One direction of the simulated network (DESIGN §4).
//!
//! The sender puts one packet on the link per tick ([`Channel::send`]); each packet gets a
//! delay from a [`DelayProcess`], may be lost ([`LossModel`]) and may be sent twice (the
//! copy with its own delay sample, so copies and packets overtake each other). The
//! receiver ([`Channel::receive`]) keeps the *freshest* packet by sequence number and
//! holds it while nothing newer arrives; anything older that arrives later is *stale* and
//! dropped. The age of the packet held is the effective delay.
//!
//! # Timing
//!
//! A packet sent at tick `k` with delay `d` becomes receivable at tick
//! `k + max(1, ⌈d/dt − 10⁻⁹⌉)`: never in the tick it was sent (the `10⁻⁹` absorbs the
//! rounding of `d/dt`, so a delay of exactly `25·dt` takes 25 ticks).
//!
//! # Randomness
//!
//! The [`Rng`] given to [`Channel::new`] is forked into three streams: the delay of each
//! original packet, the loss draws (and the Gilbert–Elliott chain), and the duplication
//! draws (with the copies' delays). Each stream consumes a fixed number of draws per
//! [`Channel::send`], whatever happens to the packet, so the delay sequence depends only
//! on the delay process and the rng: the same delays are seen whatever the packet
//! contents, the loss model or the duplication rate.
//!
//! # Storage
//!
//! A ring of `⌈max_delay/dt⌉ + 2` slots, one per arrival tick (index `arrival mod cap`),
//! is allocated by [`Channel::new`]; since only the freshest packet matters, each slot
//! holds only the highest-sequence packet arriving at its tick and counts the others
//! (they are stale). Nothing allocates per tick.

use crate::sim::rng::Rng;
use crate::validate::{self, join, probability};
use crate::{Error, Result};

pub use crate::control::packet::Sequenced;

/// How the delay of each packet is drawn, in seconds.
#[derive(Debug, Clone, PartialEq)]
pub enum DelayProcess {
    /// Every packet takes `delay`.
    Constant {
        /// Delay, s (finite, `≥ 0`).
        delay: f64,
    },
    /// Independent uniform delays on `[low, high]`, one per packet (and per copy).
    Uniform {
        /// Smallest delay, s (finite, `≥ 0`).
        low: f64,
        /// Largest delay, s (finite, `≥ low`).
        high: f64,
    },
    /// `delays[i]` for a packet sent at a time in `[times[i], times[i+1])`; the last value
    /// holds after `times[last]`.
    Piecewise {
        /// Start times of the pieces, s: `times[0] == 0`, strictly increasing.
        times: Vec<f64>,
        /// Delay of each piece, s (finite, `≥ 0`), as many as `times`.
        delays: Vec<f64>,
    },
    /// A reflected random walk stepped once per sent packet:
    /// `d ← reflect(d + sigma·√dt·N(0,1))` into `[low, high]`, then the packet takes `d`
    /// (so the first packet already takes one step from `initial`).
    RandomWalk {
        /// Starting value, s (in `[low, high]`).
        initial: f64,
        /// Diffusion, s/√s (finite, `≥ 0`).
        sigma: f64,
        /// Lower reflecting bound, s (finite, `≥ 0`).
        low: f64,
        /// Upper reflecting bound, s (finite, `≥ low`).
        high: f64,
    },
    /// Independent delays from a Pareto law truncated to `[low, high]` (a heavy tail with
    /// a bound, Assumption 1): `P(d > x) ∝ (low/x)^alpha − (low/high)^alpha`, drawn by
    /// inverting its distribution, `d = low·(1 − u·(1 − (low/high)^alpha))^(−1/alpha)` for
    /// `u` uniform on `[0, 1)`. A smaller `alpha` is a heavier tail.
    Pareto {
        /// Smallest delay, s (finite, `> 0`: the propagation floor).
        low: f64,
        /// Largest delay, s (finite, `≥ low`).
        high: f64,
        /// Tail index (finite, `> 0`).
        alpha: f64,
    },
    /// A variable transport delay `y(t) = u(t − τ(t))`: a reflected random walk `w` on
    /// `[low, high]` (as [`DelayProcess::RandomWalk`], from `initial`) smoothed by a
    /// first-order lag of time constant `smoothing`, `τ ← τ + (1 − e^(−dt/smoothing))·(w − τ)`,
    /// stepped once per sent packet; every packet (and its copy) takes `τ`. Since
    /// `|Δτ| < dt·(high − low)/smoothing ≤ dt` per tick, send time plus delay increases
    /// strictly from packet to packet: packets never overtake one another.
    Transport {
        /// Starting value of the walk and of `τ`, s (in `[low, high]`).
        initial: f64,
        /// Diffusion of the walk, s/√s (finite, `≥ 0`).
        sigma: f64,
        /// Lower reflecting bound, s (finite, `≥ 0`).
        low: f64,
        /// Upper reflecting bound, s (finite, `≥ low`).
        high: f64,
        /// Time constant of the lag, s (finite, `≥ high − low` and `> 0`).
        smoothing: f64,
    },
    /// A recorded delay per send tick (`delays[k]` for tick `k`); the last value holds
    /// past the end.
    Trace {
        /// Delays, s (non-empty, finite, `≥ 0`).
        delays: Vec<f64>,
    },
}

/// Which packets are lost. Loss is drawn per transmitted copy.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LossModel {
    /// Nothing is lost.
    None,
    /// Each copy is lost independently with probability `p`.
    Bernoulli {
        /// Loss probability, in `[0, 1]`.
        p: f64,
    },
    /// A two-state (good/bad) Markov chain, starting good, stepped once per
    /// [`Channel::send`] after the packet's loss is drawn with the current state's
    /// probability. Mean loss rate `π_good·loss_good + π_bad·loss_bad` with
    /// `π_bad = p_good_to_bad / (p_good_to_bad + p_bad_to_good)`.
    GilbertElliott {
        /// Probability per packet of going from good to bad, in `[0, 1]`.
        p_good_to_bad: f64,
        /// Probability per packet of going from bad to good, in `[0, 1]`.
        p_bad_to_good: f64,
        /// Loss probability in the good state, in `[0, 1]`.
        loss_good: f64,
        /// Loss probability in the bad state, in `[0, 1]`.
        loss_bad: f64,
    },
}

/// Settings of one direction of the network.
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelSettings {
    /// How each packet's delay is drawn.
    pub delay: DelayProcess,
    /// Which packets are lost.
    pub loss: LossModel,
    /// Probability that a packet is sent twice (the copy has its own delay sample and its
    /// own loss draw), in `[0, 1]`.
    pub duplicate: f64,
    /// Outages: every packet sent at a time `t` with `start ≤ t < end` for one of these
    /// `(start, end)` windows (s, finite, `start < end`) is lost, whatever the loss model
    /// (counted in [`Channel::lost`] and [`Channel::outage_lost`]).
    pub outages: Vec<(f64, f64)>,
    /// Probability that a copy that gets through arrives corrupted
    /// ([`Sequenced::corrupted`]: a payload value NaN, infinite or far out of range), in
    /// `[0, 1]`.
    pub corrupt: f64,
}

/// Largest ring a channel may allocate (`⌈max_delay/dt⌉ + 2` slots).
pub const MAX_RING_SLOTS: usize = 1 << 24;

/// `low ≤ high`, both already known finite; the error names `low`.
fn ordered(prefix: &str, low: f64, high: f64) -> Result<()> {
    if low <= high {
        Ok(())
    } else {
        Err(Error::config(
            join(prefix, "low"),
            low,
            format!("must be <= {} = {high}", join(prefix, "high")),
        ))
    }
}

/// `smoothing ≥ high − low` (all known finite): a transport delay then falls slower than
/// time passes; the error names `smoothing`.
pub(crate) fn order_preserved(prefix: &str, low: f64, high: f64, smoothing: f64) -> Result<()> {
    if smoothing >= high - low {
        Ok(())
    } else {
        Err(Error::config(
            join(prefix, "smoothing"),
            smoothing,
            format!(
                "must be >= high - low = {} s, or the delay may fall faster than time \
                 passes and packets overtake one another",
                high - low
            ),
        ))
    }
}

/// `d = low·(1 − u·(1 − (low/high)^alpha))^(−1/alpha)`: the Pareto law truncated to
/// `[low, high]` at the quantile `u ∈ [0, 1)`.
fn bounded_pareto(u: f64, low: f64, high: f64, alpha: f64) -> f64 {
    let tail = (low / high).powf(alpha);
    (low * (1.0 - u * (1.0 - tail)).powf(-1.0 / alpha)).clamp(low, high)
}

/// A non-empty list of finite, non-negative delays; the error names the index.
fn delay_list(field: &str, delays: &[f64]) -> Result<()> {
    if delays.is_empty() {
        return Err(Error::config(field, "0 values", "must not be empty"));
    }
    validate::diag_nonneg(field, delays)
}

/// `x` reflected into `[low, high]` (folded as often as needed).
fn reflect(x: f64, low: f64, high: f64) -> f64 {
    let w = high - low;
    if w.is_nan() || w <= 0.0 || !x.is_finite() {
        return low;
    }
    let y = (x - low).rem_euclid(2.0 * w);
    let y = if y > w { 2.0 * w - y } else { y };
    (low + y).clamp(low, high)
}

impl DelayProcess {
    fn validate(&self, prefix: &str) -> Result<()> {
        match self {
            DelayProcess::Constant { delay } => {
                validate::nonnegative(&join(prefix, "delay"), *delay)
            }
            DelayProcess::Uniform { low, high } => {
                validate::nonnegative(&join(prefix, "low"), *low)?;
                validate::nonnegative(&join(prefix, "high"), *high)?;
                ordered(prefix, *low, *high)
            }
            DelayProcess::Piecewise { times, delays } => {
                let tf = join(prefix, "times");
                if times.is_empty() {
                    return Err(Error::config(tf, "0 values", "must not be empty"));
                }
                if delays.len() != times.len() {
                    return Err(Error::config(
                        join(prefix, "delays"),
                        format!("{} values", delays.len()),
                        format!("must have as many values as {tf} ({})", times.len()),
                    ));
                }
                if times[0] != 0.0 {
                    return Err(Error::config(format!("{tf}[0]"), times[0], "must be 0"));
                }
                for i in 1..times.len() {
                    let t = times[i];
                    if !(t.is_finite() && t > times[i - 1]) {
                        return Err(Error::config(
                            format!("{tf}[{i}]"),
                            t,
                            format!("must be finite and > {tf}[{}] = {}", i - 1, times[i - 1]),
                        ));
                    }
                }
                delay_list(&join(prefix, "delays"), delays)
            }
            DelayProcess::RandomWalk {
                initial,
                sigma,
                low,
                high,
            } => {
                validate::nonnegative(&join(prefix, "low"), *low)?;
                validate::nonnegative(&join(prefix, "high"), *high)?;
                ordered(prefix, *low, *high)?;
                validate::nonnegative(&join(prefix, "sigma"), *sigma)?;
                if !(initial.is_finite() && *low <= *initial && *initial <= *high) {
                    return Err(Error::config(
                        join(prefix, "initial"),
                        initial,
                        format!("must be finite and in [low, high] = [{low}, {high}]"),
                    ));
                }
                Ok(())
            }
            DelayProcess::Pareto { low, high, alpha } => {
                validate::positive(&join(prefix, "low"), *low)?;
                validate::nonnegative(&join(prefix, "high"), *high)?;
                ordered(prefix, *low, *high)?;
                validate::positive(&join(prefix, "alpha"), *alpha)
            }
            DelayProcess::Transport {
                initial,
                sigma,
                low,
                high,
                smoothing,
            } => {
                DelayProcess::RandomWalk {
                    initial: *initial,
                    sigma: *sigma,
                    low: *low,
                    high: *high,
                }
                .validate(prefix)?;
                validate::positive(&join(prefix, "smoothing"), *smoothing)?;
                order_preserved(prefix, *low, *high, *smoothing)
            }
            DelayProcess::Trace { delays } => delay_list(&join(prefix, "delays"), delays),
        }
    }

    /// The largest delay the process can produce, s.
    fn max_delay(&self) -> f64 {
        match self {
            DelayProcess::Constant { delay } => *delay,
            DelayProcess::Uniform { high, .. }
            | DelayProcess::RandomWalk { high, .. }
            | DelayProcess::Pareto { high, .. }
            | DelayProcess::Transport { high, .. } => *high,
            DelayProcess::Piecewise { delays, .. } | DelayProcess::Trace { delays } => {
                delays.iter().copied().fold(0.0, f64::max)
            }
        }
    }
}

impl LossModel {
    fn validate(&self, prefix: &str) -> Result<()> {
        match *self {
            LossModel::None => Ok(()),
            LossModel::Bernoulli { p } => probability(&join(prefix, "p"), p),
            LossModel::GilbertElliott {
                p_good_to_bad,
                p_bad_to_good,
                loss_good,
                loss_bad,
            } => {
                probability(&join(prefix, "p_good_to_bad"), p_good_to_bad)?;
                probability(&join(prefix, "p_bad_to_good"), p_bad_to_good)?;
                probability(&join(prefix, "loss_good"), loss_good)?;
                probability(&join(prefix, "loss_bad"), loss_bad)
            }
        }
    }
}

impl ChannelSettings {
    /// The paper's link (section IV.A): i.i.d. `U[0.04, 0.2] s`, no loss, no duplicates.
    pub fn paper() -> Self {
        Self {
            delay: DelayProcess::Uniform {
                low: 0.04,
                high: 0.2,
            },
            loss: LossModel::None,
            duplicate: 0.0,
            outages: Vec::new(),
            corrupt: 0.0,
        }
    }

    /// Checks every setting; errors name the field under `prefix`, e.g.
    /// `"{prefix}.delay.low"`, `"{prefix}.delay.times[2]"`, `"{prefix}.loss.p"`,
    /// `"{prefix}.duplicate"`, `"{prefix}.outages[1]"`, `"{prefix}.corrupt"`.
    pub fn validate(&self, prefix: &str) -> Result<()> {
        self.delay.validate(&join(prefix, "delay"))?;
        self.loss.validate(&join(prefix, "loss"))?;
        probability(&join(prefix, "duplicate"), self.duplicate)?;
        for (i, &(a, b)) in self.outages.iter().enumerate() {
            if !(a.is_finite() && b.is_finite() && a < b) {
                return Err(Error::config(
                    format!("{}[{i}]", join(prefix, "outages")),
                    format!("[{a}, {b}]"),
                    "must be a finite window [start, end] with start < end",
                ));
            }
        }
        probability(&join(prefix, "corrupt"), self.corrupt)
    }

    /// The largest delay the delay process can produce, s (for valid settings).
    pub fn max_delay(&self) -> f64 {
        self.delay.max_delay()
    }
}

/// One ring slot: the best packet arriving at tick `arrival` and how many others did.
#[derive(Debug, Clone, Copy)]
struct Slot<T> {
    arrival: u64,
    packet: Option<T>,
    /// Further arrivals merged into this slot (all stale).
    extra: u64,
}

impl<T: Sequenced> Slot<T> {
    const EMPTY: Self = Slot {
        arrival: 0,
        packet: None,
        extra: 0,
    };

    /// Merges `packet` (arriving at `arrival`, carrying `extra` merged arrivals) into the
    /// slot, keeping the higher sequence number (and its arrival tick).
    fn merge(&mut self, arrival: u64, packet: T, extra: u64) {
        match self.packet {
            None => {
                self.arrival = arrival;
                self.packet = Some(packet);
                self.extra = extra;
            }
            Some(held) => {
                self.extra = self.extra.saturating_add(extra).saturating_add(1);
                if packet.seq() > held.seq() {
                    self.arrival = arrival;
                    self.packet = Some(packet);
                }
            }
        }
    }

    /// Empties the slot, returning its packet and its number of arrivals.
    fn take(&mut self) -> Option<(T, u64)> {
        let p = self.packet.take()?;
        let n = self.extra.saturating_add(1);
        self.extra = 0;
        Some((p, n))
    }
}

/// One direction of the network: see the [module documentation](self).
#[derive(Debug, Clone)]
pub struct Channel<T: Sequenced> {
    settings: ChannelSettings,
    dt: f64,
    delay_rng: Rng,
    loss_rng: Rng,
    dup_rng: Rng,
    corrupt_rng: Rng,
    /// Current value of the random walk, s.
    walk: f64,
    /// Current value of a transport delay, s.
    transport: f64,
    /// Gilbert–Elliott state: `true` when bad.
    bad: bool,
    /// Current piece of a piecewise process.
    piece: usize,
    ring: Vec<Slot<T>>,
    /// Packets whose ring slot was needed before they were received (the receiver
    /// skipped ticks), or that were sent due at a tick already received.
    overdue: Slot<T>,
    /// The lowest arrival tick not yet collected by [`Channel::receive`].
    next_due: u64,
    freshest: Option<T>,
    last_true_delay: f64,
    sent: u64,
    lost: u64,
    duplicated: u64,
    delivered: u64,
    stale: u64,
    outage_lost: u64,
    corrupted: u64,
}

/// Stream ids of the forks of a channel's rng.
const FORK_DELAY: u64 = 0xD1;
const FORK_LOSS: u64 = 0x105;
const FORK_DUP: u64 = 0xD0B;
const FORK_CORRUPT: u64 = 0xC0DE;

impl<T: Sequenced> Channel<T> {
    /// A channel with tick `dt` (s, finite `> 0`, named `"{prefix}.dt"`), drawing from
    /// `rng`. Validates `settings` and preallocates the ring of `⌈max_delay/dt⌉ + 2`
    /// slots (refused, naming `"{prefix}.delay"`, beyond [`MAX_RING_SLOTS`] or when the
    /// memory is not available: it is reserved fallibly).
    pub fn new(settings: &ChannelSettings, dt: f64, mut rng: Rng, prefix: &str) -> Result<Self> {
        settings.validate(prefix)?;
        validate::positive(&join(prefix, "dt"), dt)?;
        let max_delay = settings.max_delay();
        let ticks = (max_delay / dt).ceil();
        if !(ticks.is_finite() && ticks + 2.0 <= MAX_RING_SLOTS as f64) {
            return Err(Error::config(
                join(prefix, "delay"),
                format!("max delay {max_delay} s at dt {dt} s"),
                format!("needs more than {MAX_RING_SLOTS} ticks of buffer"),
            ));
        }
        let cap = ticks as usize + 2;
        let mut ring = Vec::new();
        ring.try_reserve_exact(cap).map_err(|_| {
            Error::config(
                join(prefix, "delay"),
                format!("max delay {max_delay} s at dt {dt} s"),
                format!("its ring of {cap} slots does not fit in memory"),
            )
        })?;
        ring.resize(cap, Slot::EMPTY);
        let walk = match settings.delay {
            DelayProcess::RandomWalk { initial, .. } | DelayProcess::Transport { initial, .. } => {
                initial
            }
            _ => 0.0,
        };
        let delay_rng = rng.fork(FORK_DELAY);
        let loss_rng = rng.fork(FORK_LOSS);
        let dup_rng = rng.fork(FORK_DUP);
        let corrupt_rng = rng.fork(FORK_CORRUPT);
        Ok(Self {
            settings: settings.clone(),
            dt,
            delay_rng,
            loss_rng,
            dup_rng,
            corrupt_rng,
            walk,
            transport: walk,
            bad: false,
            piece: 0,
            ring,
            overdue: Slot::EMPTY,
            next_due: 0,
            freshest: None,
            last_true_delay: f64::NAN,
            sent: 0,
            lost: 0,
            duplicated: 0,
            delivered: 0,
            stale: 0,
            outage_lost: 0,
            corrupted: 0,
        })
    }

    /// The settings the channel was built with.
    pub fn settings(&self) -> &ChannelSettings {
        &self.settings
    }

    /// Puts `packet` on the link at tick `tick` (ticks non-decreasing from call to call).
    ///
    /// Draws its delay (advancing the delay process once), whether it is duplicated (the
    /// copy with its own delay), and the loss of each copy (stepping a Gilbert–Elliott
    /// chain once). Records [`Channel::last_true_delay`]: the smallest delay of the
    /// copies not lost, `NaN` when all are lost. Does not allocate.
    pub fn send(&mut self, tick: u64, packet: T) {
        let dt = self.dt;
        let sqrt_dt = dt.sqrt();
        self.sent = self.sent.saturating_add(1);

        // Delay stream: the original's delay; the copy's from the duplication stream.
        // Every stream consumes the same number of draws per call.
        let dup_u = self.dup_rng.uniform();
        let (delay, copy_delay) = match &self.settings.delay {
            DelayProcess::Constant { delay } => (*delay, *delay),
            DelayProcess::Uniform { low, high } => (
                self.delay_rng.uniform_in(*low, *high),
                self.dup_rng.uniform_in(*low, *high),
            ),
            DelayProcess::Piecewise { times, delays } => {
                let t = tick as f64 * dt;
                if times.get(self.piece).is_some_and(|&t0| t < t0) {
                    self.piece = 0;
                }
                while times.get(self.piece + 1).is_some_and(|&t1| t >= t1) {
                    self.piece += 1;
                }
                let d = delays.get(self.piece).copied().unwrap_or(0.0);
                (d, d)
            }
            DelayProcess::RandomWalk {
                sigma, low, high, ..
            } => {
                let step = sigma * sqrt_dt;
                let z = self.delay_rng.normal();
                let zc = self.dup_rng.normal();
                let prev = self.walk;
                self.walk = reflect(prev + step * z, *low, *high);
                (self.walk, reflect(prev + step * zc, *low, *high))
            }
            DelayProcess::Pareto { low, high, alpha } => (
                bounded_pareto(self.delay_rng.uniform(), *low, *high, *alpha),
                bounded_pareto(self.dup_rng.uniform(), *low, *high, *alpha),
            ),
            DelayProcess::Transport {
                sigma,
                low,
                high,
                smoothing,
                ..
            } => {
                let z = self.delay_rng.normal();
                self.walk = reflect(self.walk + sigma * sqrt_dt * z, *low, *high);
                let lag = -(-dt / smoothing).exp_m1();
                self.transport =
                    (self.transport + lag * (self.walk - self.transport)).clamp(*low, *high);
                (self.transport, self.transport)
            }
            DelayProcess::Trace { delays } => {
                let i = usize::try_from(tick)
                    .unwrap_or(usize::MAX)
                    .min(delays.len().saturating_sub(1));
                let d = delays.get(i).copied().unwrap_or(0.0);
                (d, d)
            }
        };
        let duplicated = dup_u < self.settings.duplicate;

        // Loss stream.
        let (lost, copy_lost) = match self.settings.loss {
            LossModel::None => (false, false),
            LossModel::Bernoulli { p } => (self.loss_rng.bernoulli(p), self.loss_rng.bernoulli(p)),
            LossModel::GilbertElliott {
                p_good_to_bad,
                p_bad_to_good,
                loss_good,
                loss_bad,
            } => {
                let p = if self.bad { loss_bad } else { loss_good };
                let l = (self.loss_rng.bernoulli(p), self.loss_rng.bernoulli(p));
                let flip = if self.bad {
                    p_bad_to_good
                } else {
                    p_good_to_bad
                };
                if self.loss_rng.bernoulli(flip) {
                    self.bad = !self.bad;
                }
                l
            }
        };

        // An outage loses every copy; the streams above were drawn all the same.
        let t_send = tick as f64 * dt;
        let out = self
            .settings
            .outages
            .iter()
            .any(|&(a, b)| a <= t_send && t_send < b);
        let (lost, copy_lost) = if out {
            self.outage_lost = self
                .outage_lost
                .saturating_add(if duplicated { 2 } else { 1 });
            (true, true)
        } else {
            (lost, copy_lost)
        };
        // Corruption stream: two draws per call, whatever happens.
        let (c0, c1) = (self.corrupt_rng.next_u64(), self.corrupt_rng.next_u64());
        let corrupt = self.settings.corrupt;
        let damage = |p: T, draw: u64, n: &mut u64| {
            // The top 53 bits decide whether, the low bits how.
            if ((draw >> 11) as f64) * (1.0 / (1u64 << 53) as f64) < corrupt {
                *n = n.saturating_add(1);
                p.corrupted(draw)
            } else {
                p
            }
        };
        let mut true_delay = f64::NAN;
        if lost {
            self.lost = self.lost.saturating_add(1);
        } else {
            let p = damage(packet, c0, &mut self.corrupted);
            self.enqueue(tick, delay, p);
            true_delay = delay;
        }
        if duplicated {
            self.duplicated = self.duplicated.saturating_add(1);
            if copy_lost {
                self.lost = self.lost.saturating_add(1);
            } else {
                let p = damage(packet, c1, &mut self.corrupted);
                self.enqueue(tick, copy_delay, p);
                true_delay = if true_delay.is_nan() {
                    copy_delay
                } else {
                    true_delay.min(copy_delay)
                };
            }
        }
        self.last_true_delay = true_delay;
    }

    /// Schedules one copy of `packet`, sent at `tick` with delay `delay`.
    fn enqueue(&mut self, tick: u64, delay: f64, packet: T) {
        let k = (delay / self.dt - 1e-9).ceil();
        let k = if k >= 1.0 { k as u64 } else { 1 };
        let arrival = tick.saturating_add(k);
        if arrival < self.next_due {
            // Due at a tick already collected: hand it to the next receive.
            self.overdue.merge(arrival, packet, 0);
            return;
        }
        let cap = self.ring.len() as u64;
        let Some(slot) = self.ring.get_mut((arrival % cap) as usize) else {
            return;
        };
        if slot.packet.is_some() && slot.arrival != arrival {
            // The receiver skipped ticks and the slot still holds an earlier arrival
            // (with non-decreasing send ticks it is always the earlier one).
            if slot.arrival < arrival {
                let old_arrival = slot.arrival;
                let old_extra = slot.extra;
                if let Some(old) = slot.packet.take() {
                    self.overdue.merge(old_arrival, old, old_extra);
                }
                slot.extra = 0;
                slot.merge(arrival, packet, 0);
            } else {
                self.overdue.merge(arrival, packet, 0);
            }
        } else {
            slot.merge(arrival, packet, 0);
        }
    }

    /// Collects every packet due at a tick `≤ tick` (ticks increasing from call to call;
    /// gaps are fine). Returns the one with the highest sequence number if it is fresher
    /// than the freshest delivered so far (it becomes the freshest), else `None`. Every
    /// other arrival collected counts as stale. Does not allocate.
    pub fn receive(&mut self, tick: u64) -> Option<T> {
        let mut best: Option<T> = None;
        let mut arrivals: u64 = 0;
        let mut collect = |slot: &mut Slot<T>| {
            if slot.packet.is_some() && slot.arrival <= tick {
                if let Some((p, n)) = slot.take() {
                    arrivals = arrivals.saturating_add(n);
                    if best.is_none_or(|b| p.seq() > b.seq()) {
                        best = Some(p);
                    }
                }
            }
        };
        collect(&mut self.overdue);
        if tick >= self.next_due {
            let cap = self.ring.len() as u64;
            let span = (tick - self.next_due).saturating_add(1);
            if span >= cap {
                self.ring.iter_mut().for_each(&mut collect);
            } else {
                for a in self.next_due..=tick {
                    if let Some(slot) = self.ring.get_mut((a % cap) as usize) {
                        collect(slot);
                    }
                }
            }
            self.next_due = tick.saturating_add(1);
        }
        let best = best?;
        if self.freshest.is_none_or(|f| best.seq() > f.seq()) {
            self.freshest = Some(best);
            self.delivered = self.delivered.saturating_add(1);
            self.stale = self.stale.saturating_add(arrivals.saturating_sub(1));
            Some(best)
        } else {
            self.stale = self.stale.saturating_add(arrivals);
            None
        }
    }

    /// The freshest packet delivered so far (held while nothing newer arrives).
    pub fn freshest(&self) -> Option<&T> {
        self.freshest.as_ref()
    }

    /// The true delay of the last packet sent, s: the smallest delay of its copies not
    /// lost; `NaN` when it was lost (or before the first send).
    pub fn last_true_delay(&self) -> f64 {
        self.last_true_delay
    }

    /// Packets sent ([`Channel::send`] calls).
    pub fn sent(&self) -> u64 {
        self.sent
    }

    /// Copies lost (originals and duplicates).
    pub fn lost(&self) -> u64 {
        self.lost
    }

    /// Packets sent twice.
    pub fn duplicated(&self) -> u64 {
        self.duplicated
    }

    /// Packets delivered: arrivals that became the freshest.
    pub fn delivered(&self) -> u64 {
        self.delivered
    }

    /// Arrivals discarded because they were not fresher than the freshest held.
    pub fn stale(&self) -> u64 {
        self.stale
    }

    /// Copies lost to an outage (also counted in [`Channel::lost`]).
    pub fn outage_lost(&self) -> u64 {
        self.outage_lost
    }

    /// Copies that got through corrupted.
    pub fn corrupted(&self) -> u64 {
        self.corrupted
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::field_of;
    use crate::sim::rng::{STREAM_FEEDBACK, STREAM_FORWARD};

    #[derive(Debug, Clone, Copy, PartialEq)]
    struct Pkt {
        seq: u64,
        value: f64,
    }

    impl Sequenced for Pkt {
        fn seq(&self) -> u64 {
            self.seq
        }
    }

    fn pkt(seq: u64) -> Pkt {
        Pkt {
            seq,
            value: seq as f64 * 0.5,
        }
    }

    const DT: f64 = 1e-3;

    fn settings(delay: DelayProcess) -> ChannelSettings {
        ChannelSettings {
            delay,
            loss: LossModel::None,
            duplicate: 0.0,
            outages: Vec::new(),
            corrupt: 0.0,
        }
    }

    fn channel(s: &ChannelSettings, seed: u64) -> Channel<Pkt> {
        Channel::new(s, DT, Rng::new(seed, STREAM_FORWARD), "forward").unwrap()
    }

    /// Receives far in the future so every packet in flight arrives.
    fn flush(ch: &mut Channel<Pkt>, tick: u64) {
        ch.receive(tick + 1_000_000);
    }

    #[test]
    fn constant_delay_delivers_exactly_d_over_dt_later() {
        for (d, ticks) in [
            (0.025, 25u64),
            (0.0255, 26),
            (0.0, 1),
            (1e-3, 1),
            (0.04, 40),
        ] {
            let mut ch = channel(&settings(DelayProcess::Constant { delay: d }), 1);
            assert_eq!(ch.ring.len(), (d / DT).ceil() as usize + 2);
            for tick in 0..300u64 {
                ch.send(tick, pkt(tick));
                assert_eq!(ch.last_true_delay(), d);
                let got = ch.receive(tick);
                if tick >= ticks {
                    assert_eq!(got, Some(pkt(tick - ticks)), "d {d} tick {tick}");
                } else {
                    assert_eq!(got, None);
                }
            }
            assert_eq!(ch.stale(), 0);
            assert_eq!(ch.delivered(), 300 - ticks);
        }
    }

    #[test]
    fn uniform_delay_effective_delay_is_about_55_ms() {
        let s = ChannelSettings::paper();
        let mut ch = channel(&s, 2024);
        let (mut age_sum, mut n) = (0.0, 0u64);
        let mut true_sum = 0.0;
        for tick in 0..20_000u64 {
            ch.send(tick, pkt(tick));
            let d = ch.last_true_delay();
            assert!((0.04..=0.2).contains(&d));
            true_sum += d;
            ch.receive(tick);
            if tick >= 250 {
                let f = ch.freshest().unwrap();
                age_sum += (tick - f.seq) as f64 * DT;
                n += 1;
            }
        }
        let mean_age = age_sum / n as f64;
        let mean_true = true_sum / 20_000.0;
        println!(
            "mean effective delay {:.2} ms, mean true delay {:.2} ms",
            mean_age * 1e3,
            mean_true * 1e3
        );
        assert!((0.045..=0.065).contains(&mean_age), "{mean_age}");
        assert!((mean_true - 0.12).abs() < 0.003, "{mean_true}");
        assert!(ch.stale() > 0);
    }

    #[test]
    fn bernoulli_loss_rate() {
        let mut s = ChannelSettings::paper();
        s.loss = LossModel::Bernoulli { p: 0.2 };
        let mut ch = channel(&s, 5);
        let n = 50_000u64;
        let mut nan = 0u64;
        for tick in 0..n {
            ch.send(tick, pkt(tick));
            if ch.last_true_delay().is_nan() {
                nan += 1;
            }
            ch.receive(tick);
        }
        assert_eq!(ch.lost(), nan);
        let rate = ch.lost() as f64 / n as f64;
        let sigma = (0.2 * 0.8 / n as f64).sqrt();
        println!("bernoulli loss rate {rate:.4} (p 0.2, sigma {sigma:.4})");
        assert!((rate - 0.2).abs() < 5.0 * sigma, "{rate}");
        flush(&mut ch, n);
        assert_eq!(ch.delivered() + ch.stale(), n - ch.lost());
    }

    #[test]
    fn gilbert_elliott_mean_loss_is_stationary_value() {
        let (pgb, pbg, lg, lb) = (0.01, 0.1, 0.01, 0.5);
        let mut s = settings(DelayProcess::Constant { delay: 0.01 });
        s.loss = LossModel::GilbertElliott {
            p_good_to_bad: pgb,
            p_bad_to_good: pbg,
            loss_good: lg,
            loss_bad: lb,
        };
        let mut ch = channel(&s, 77);
        let n = 200_000u64;
        let mut run = 0u64;
        let mut max_run = 0u64;
        for tick in 0..n {
            ch.send(tick, pkt(tick));
            if ch.last_true_delay().is_nan() {
                run += 1;
                max_run = max_run.max(run);
            } else {
                run = 0;
            }
        }
        let pi_b = pgb / (pgb + pbg);
        let pi_g = 1.0 - pi_b;
        let mean = pi_g * lg + pi_b * lb;
        // Variance of the mean of a Markov-modulated Bernoulli sequence: the state's
        // autocorrelation decays as λ^k, λ = 1 − pgb − pbg.
        let lam = 1.0 - pgb - pbg;
        let var1 = mean * (1.0 - mean) + 2.0 * (lb - lg).powi(2) * pi_g * pi_b * lam / (1.0 - lam);
        let sigma = (var1 / n as f64).sqrt();
        let rate = ch.lost() as f64 / n as f64;
        println!("gilbert-elliott loss rate {rate:.4} (stationary {mean:.4}, sigma {sigma:.4}), longest burst {max_run}");
        assert!((rate - mean).abs() < 5.0 * sigma, "{rate} vs {mean}");
        // Bursty: far longer runs than i.i.d. loss at the same mean would give.
        assert!(max_run >= 5);
    }

    #[test]
    fn duplicates_never_deliver_older_and_freshest_never_decreases() {
        let mut s = ChannelSettings::paper();
        s.duplicate = 0.5;
        s.loss = LossModel::Bernoulli { p: 0.1 };
        let mut ch = channel(&s, 11);
        let n = 20_000u64;
        let mut last: Option<u64> = None;
        for tick in 0..n {
            ch.send(tick, pkt(tick));
            if let Some(p) = ch.receive(tick) {
                assert!(last.is_none_or(|l| p.seq > l));
                assert_eq!(p.value, p.seq as f64 * 0.5);
                last = Some(p.seq);
            }
            assert_eq!(ch.freshest().map(|f| f.seq), last);
        }
        let rate = ch.duplicated() as f64 / n as f64;
        assert!(
            (rate - 0.5).abs() < 5.0 * (0.25 / n as f64).sqrt(),
            "{rate}"
        );
        flush(&mut ch, n);
        assert_eq!(
            ch.delivered() + ch.stale(),
            ch.sent() + ch.duplicated() - ch.lost()
        );
        assert!(ch.stale() > ch.duplicated() / 2);
    }

    #[test]
    fn gaps_between_receives_lose_nothing() {
        let mut s = ChannelSettings::paper();
        s.duplicate = 0.3;
        let mut ch = channel(&s, 3);
        let mut reference = channel(&s, 3);
        let n = 5_000u64;
        let mut last = 0;
        for tick in 0..n {
            ch.send(tick, pkt(tick));
            reference.send(tick, pkt(tick));
            reference.receive(tick);
            // Receive only every 333 ticks (longer than the ring).
            if tick % 333 == 0 {
                ch.receive(tick);
                assert_eq!(ch.freshest(), reference.freshest(), "tick {tick}");
                if let Some(f) = ch.freshest() {
                    assert!(f.seq >= last);
                    last = f.seq;
                }
            }
        }
        flush(&mut ch, n);
        flush(&mut reference, n);
        assert_eq!(ch.freshest(), reference.freshest());
        assert_eq!(ch.delivered() + ch.stale(), ch.sent() + ch.duplicated());
    }

    #[test]
    fn same_rng_gives_same_delays_whatever_contents_or_loss() {
        let s = ChannelSettings::paper();
        let mut lossy = s.clone();
        lossy.loss = LossModel::Bernoulli { p: 0.5 };
        lossy.duplicate = 0.2;
        let mut a: Channel<Pkt> = Channel::new(&s, DT, Rng::new(8, STREAM_FEEDBACK), "f").unwrap();
        let mut b: Channel<Pkt> = Channel::new(&s, DT, Rng::new(8, STREAM_FEEDBACK), "f").unwrap();
        let mut c: Channel<Pkt> =
            Channel::new(&lossy, DT, Rng::new(8, STREAM_FEEDBACK), "f").unwrap();
        let mut other: Channel<Pkt> =
            Channel::new(&s, DT, Rng::new(8, STREAM_FORWARD), "f").unwrap();
        let (mut differ, mut same, mut dups) = (0, 0, 0);
        for tick in 0..2000u64 {
            a.send(tick, pkt(tick));
            b.send(
                tick,
                Pkt {
                    seq: tick,
                    value: -1.0,
                },
            );
            c.send(tick, pkt(tick));
            other.send(tick, pkt(tick));
            assert_eq!(a.last_true_delay(), b.last_true_delay());
            // Without a copy, loss only hides the original's delay; a copy is seen
            // only through its own (duplication-stream) delay.
            let dc = c.last_true_delay();
            if c.duplicated() == dups {
                assert!(dc.is_nan() || dc == a.last_true_delay());
                same += usize::from(!dc.is_nan());
            }
            dups = c.duplicated();
            if other.last_true_delay() != a.last_true_delay() {
                differ += 1;
            }
        }
        assert!(differ > 1990);
        assert!(same > 600, "{same}");
    }

    #[test]
    fn piecewise_follows_its_definition() {
        let s = settings(DelayProcess::Piecewise {
            times: vec![0.0, 0.5, 1.0],
            delays: vec![0.01, 0.08, 0.03],
        });
        let mut ch = channel(&s, 1);
        assert_eq!(s.max_delay(), 0.08);
        for tick in 0..2000u64 {
            ch.send(tick, pkt(tick));
            let t = tick as f64 * DT;
            let want = if t < 0.5 {
                0.01
            } else if t < 1.0 {
                0.08
            } else {
                0.03
            };
            assert_eq!(ch.last_true_delay(), want, "tick {tick}");
            ch.receive(tick);
        }
        // After the switch to 0.03 s the packets sent before (at 0.08 s) are overtaken:
        // packet 1000 arrives at 1030, before 999 (at 1079), which is then stale.
        assert!(ch.stale() > 0);
    }

    #[test]
    fn trace_follows_its_definition_and_holds_the_last() {
        let delays = vec![0.005, 0.02, 0.0, 0.013];
        let s = settings(DelayProcess::Trace {
            delays: delays.clone(),
        });
        let mut ch = channel(&s, 1);
        for tick in 0..10u64 {
            ch.send(tick, pkt(tick));
            let want = delays[(tick as usize).min(3)];
            assert_eq!(ch.last_true_delay(), want);
        }
        assert_eq!(s.max_delay(), 0.02);
    }

    #[test]
    fn pareto_follows_its_truncated_law() {
        // Known answer: the empirical distribution against the closed-form
        // F(x) = (1 − (L/x)^α) / (1 − (L/H)^α), and the mean against
        // E[d] = α L^α (H^(1−α) − L^(1−α)) / ((1 − α)(1 − (L/H)^α)).
        let (low, high, alpha) = (0.04, 0.4, 1.2);
        let s = settings(DelayProcess::Pareto { low, high, alpha });
        assert_eq!(s.max_delay(), high);
        let mut ch = channel(&s, 9);
        let n = 100_000u64;
        let probes = [0.045, 0.06, 0.1, 0.2, 0.3];
        let mut below = [0u64; 5];
        let mut sum = 0.0;
        for tick in 0..n {
            ch.send(tick, pkt(tick));
            let d = ch.last_true_delay();
            assert!((low..=high).contains(&d), "{d}");
            sum += d;
            for (b, &x) in below.iter_mut().zip(&probes) {
                *b += u64::from(d <= x);
            }
            ch.receive(tick);
        }
        let tail = (low / high).powf(alpha);
        for (&b, &x) in below.iter().zip(&probes) {
            let f = (1.0 - (low / x).powf(alpha)) / (1.0 - tail);
            let got = b as f64 / n as f64;
            // Binomial σ ≤ 0.0016 at n = 10⁵: 5σ.
            assert!((got - f).abs() < 0.008, "F({x}) = {got}, want {f}");
        }
        let mean = alpha * low.powf(alpha) * (high.powf(1.0 - alpha) - low.powf(1.0 - alpha))
            / ((1.0 - alpha) * (1.0 - tail));
        assert!(
            (sum / n as f64 / mean - 1.0).abs() < 0.01,
            "{} vs {mean}",
            sum / n as f64
        );
        // Heavy tail, bounded: the extremes are reached.
        assert_eq!(bounded_pareto(0.0, low, high, alpha), low);
        assert!((bounded_pareto(1.0 - 1e-16, low, high, alpha) - high).abs() < 1e-9);
    }

    #[test]
    fn transport_delay_is_smooth_bounded_and_keeps_the_order() {
        // A wide, fast walk smoothed at exactly the limit smoothing = high − low: τ stays in
        // range, never falls by a tick per tick, and every arrival is in send order.
        let (low, high) = (0.04, 0.2);
        let s = settings(DelayProcess::Transport {
            initial: 0.12,
            sigma: 0.2,
            low,
            high,
            smoothing: high - low,
        });
        let mut ch = channel(&s, 5);
        let n = 20_000u64;
        let mut prev = 0.12;
        let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
        let mut max_fall = 0.0f64;
        let (mut last_arrival, mut same_tick) = (0u64, 0u64);
        for tick in 0..n {
            ch.send(tick, pkt(tick));
            let d = ch.last_true_delay();
            assert!((low..=high).contains(&d));
            assert!(
                d - prev > -DT * (high - low) / (high - low),
                "tick {tick}: {prev} → {d}"
            );
            max_fall = max_fall.max(prev - d);
            (lo, hi) = (lo.min(d), hi.max(d));
            prev = d;
            // Its arrival tick, as the channel schedules it: never before the last one's.
            let arrival = tick + ((d / DT - 1e-9).ceil() as u64).max(1);
            assert!(arrival >= last_arrival, "tick {tick} overtakes");
            same_tick += u64::from(arrival == last_arrival && arrival < n);
            last_arrival = arrival;
            ch.receive(tick);
        }
        // Explores the range; falls at most (1 − e^(−dt/T))·(high − low) < dt per tick.
        assert!(lo < 0.07 && hi > 0.17, "[{lo}, {hi}]");
        assert!(max_fall < DT, "{max_fall}");
        // Nothing overtook: the only arrivals not delivered are those superseded by a newer
        // one due in the same tick (where τ fell across a tick boundary).
        assert_eq!(ch.stale(), same_tick);
        assert!(same_tick < n / 10, "{same_tick}");

        // With no diffusion it is the constant `initial`, as a transport delay must be.
        let s = settings(DelayProcess::Transport {
            initial: 0.1,
            sigma: 0.0,
            low,
            high,
            smoothing: 1.0,
        });
        let mut ch = channel(&s, 5);
        for tick in 0..100 {
            ch.send(tick, pkt(tick));
            assert_eq!(ch.last_true_delay(), 0.1);
        }
    }

    #[test]
    fn random_walk_stays_in_range_and_diffuses_as_defined() {
        let walk = |initial, sigma, low, high| {
            channel(
                &settings(DelayProcess::RandomWalk {
                    initial,
                    sigma,
                    low,
                    high,
                }),
                4,
            )
        };
        // Wide bounds: reflection is rare, increments are N(0, σ²dt).
        let sigma = 0.01;
        let mut ch = walk(0.5, sigma, 0.0, 1.0);
        let n = 20_000u64;
        let mut prev = 0.5;
        let (mut s1, mut s2) = (0.0, 0.0);
        for tick in 0..n {
            ch.send(tick, pkt(tick));
            let d = ch.last_true_delay();
            assert!((0.0..=1.0).contains(&d));
            let inc = d - prev;
            s1 += inc;
            s2 += inc * inc;
            prev = d;
        }
        let var = s2 / n as f64 - (s1 / n as f64).powi(2);
        let want = sigma * sigma * DT;
        // Sample variance of n normals: relative σ √(2/n) = 1 %.
        assert!(
            (var / want - 1.0).abs() < 5.0 * (2.0 / n as f64).sqrt(),
            "{var} vs {want}"
        );

        // Strong diffusion in a narrow band: always reflected back inside.
        let mut ch = walk(0.05, 5.0, 0.04, 0.2);
        let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
        for tick in 0..20_000u64 {
            ch.send(tick, pkt(tick));
            let d = ch.last_true_delay();
            assert!((0.04..=0.2).contains(&d), "{d}");
            lo = lo.min(d);
            hi = hi.max(d);
            ch.receive(tick);
        }
        assert!(lo < 0.045 && hi > 0.195);

        // A degenerate band is a constant.
        let mut ch = walk(0.03, 1.0, 0.03, 0.03);
        ch.send(0, pkt(0));
        assert_eq!(ch.last_true_delay(), 0.03);
    }

    #[test]
    fn reflect_folds_into_the_band() {
        assert_eq!(reflect(0.5, 0.0, 1.0), 0.5);
        assert!((reflect(1.2, 0.0, 1.0) - 0.8).abs() < 1e-12);
        assert!((reflect(-0.3, 0.0, 1.0) - 0.3).abs() < 1e-12);
        assert!((reflect(2.3, 0.0, 1.0) - 0.3).abs() < 1e-12);
        assert_eq!(reflect(f64::NAN, 0.1, 1.0), 0.1);
    }

    #[test]
    fn validation_errors_name_the_field() {
        let bad = |delay, loss, duplicate| {
            let s = ChannelSettings {
                delay,
                loss,
                duplicate,
                outages: Vec::new(),
                corrupt: 0.0,
            };
            field_of(Channel::<Pkt>::new(&s, DT, Rng::new(0, 0), "forward"))
        };
        let none = LossModel::None;
        assert_eq!(
            bad(DelayProcess::Constant { delay: -0.1 }, none, 0.0),
            "forward.delay.delay"
        );
        assert_eq!(
            bad(DelayProcess::Constant { delay: f64::NAN }, none, 0.0),
            "forward.delay.delay"
        );
        assert_eq!(
            bad(
                DelayProcess::Uniform {
                    low: 0.3,
                    high: 0.2
                },
                none,
                0.0
            ),
            "forward.delay.low"
        );
        assert_eq!(
            bad(
                DelayProcess::Uniform {
                    low: 0.1,
                    high: f64::INFINITY
                },
                none,
                0.0
            ),
            "forward.delay.high"
        );
        assert_eq!(
            bad(
                DelayProcess::Piecewise {
                    times: vec![],
                    delays: vec![]
                },
                none,
                0.0
            ),
            "forward.delay.times"
        );
        assert_eq!(
            bad(
                DelayProcess::Piecewise {
                    times: vec![0.0, 1.0],
                    delays: vec![0.1]
                },
                none,
                0.0
            ),
            "forward.delay.delays"
        );
        assert_eq!(
            bad(
                DelayProcess::Piecewise {
                    times: vec![0.1, 1.0],
                    delays: vec![0.1, 0.1]
                },
                none,
                0.0
            ),
            "forward.delay.times[0]"
        );
        assert_eq!(
            bad(
                DelayProcess::Piecewise {
                    times: vec![0.0, 1.0, 1.0],
                    delays: vec![0.1; 3]
                },
                none,
                0.0
            ),
            "forward.delay.times[2]"
        );
        assert_eq!(
            bad(
                DelayProcess::Piecewise {
                    times: vec![0.0, 1.0],
                    delays: vec![0.1, -1.0]
                },
                none,
                0.0
            ),
            "forward.delay.delays[1]"
        );
        assert_eq!(
            bad(DelayProcess::Trace { delays: vec![] }, none, 0.0),
            "forward.delay.delays"
        );
        assert_eq!(
            bad(
                DelayProcess::Trace {
                    delays: vec![0.0, f64::NAN]
                },
                none,
                0.0
            ),
            "forward.delay.delays[1]"
        );
        let rw = |initial, sigma, low, high| DelayProcess::RandomWalk {
            initial,
            sigma,
            low,
            high,
        };
        assert_eq!(
            bad(rw(0.1, -1.0, 0.0, 0.2), none, 0.0),
            "forward.delay.sigma"
        );
        assert_eq!(
            bad(rw(0.3, 1.0, 0.0, 0.2), none, 0.0),
            "forward.delay.initial"
        );
        assert_eq!(bad(rw(0.1, 1.0, 0.3, 0.2), none, 0.0), "forward.delay.low");
        let pareto = |low, high, alpha| DelayProcess::Pareto { low, high, alpha };
        assert_eq!(bad(pareto(0.0, 0.2, 1.5), none, 0.0), "forward.delay.low");
        assert_eq!(bad(pareto(0.3, 0.2, 1.5), none, 0.0), "forward.delay.low");
        assert_eq!(
            bad(pareto(0.04, 0.2, 0.0), none, 0.0),
            "forward.delay.alpha"
        );
        let transport = |initial, smoothing| DelayProcess::Transport {
            initial,
            sigma: 0.1,
            low: 0.04,
            high: 0.2,
            smoothing,
        };
        assert_eq!(bad(transport(0.3, 1.0), none, 0.0), "forward.delay.initial");
        assert_eq!(
            bad(transport(0.1, 0.0), none, 0.0),
            "forward.delay.smoothing"
        );
        // Faster than the band allows: packets could overtake one another.
        assert_eq!(
            bad(transport(0.1, 0.15), none, 0.0),
            "forward.delay.smoothing"
        );
        assert!(settings(transport(0.1, 0.16)).validate("").is_ok());
        let ok = DelayProcess::Constant { delay: 0.1 };
        assert_eq!(
            bad(ok.clone(), LossModel::Bernoulli { p: 1.5 }, 0.0),
            "forward.loss.p"
        );
        let ge = LossModel::GilbertElliott {
            p_good_to_bad: 0.1,
            p_bad_to_good: -0.1,
            loss_good: 0.0,
            loss_bad: 1.0,
        };
        assert_eq!(bad(ok.clone(), ge, 0.0), "forward.loss.p_bad_to_good");
        assert_eq!(bad(ok.clone(), none, f64::NAN), "forward.duplicate");
        let s = settings(ok.clone());
        assert_eq!(
            field_of(Channel::<Pkt>::new(&s, 0.0, Rng::new(0, 0), "forward")),
            "forward.dt"
        );
        assert_eq!(
            field_of(Channel::<Pkt>::new(&s, -1.0, Rng::new(0, 0), "")),
            "dt"
        );
        let huge = settings(DelayProcess::Constant { delay: 1e9 });
        assert_eq!(
            field_of(Channel::<Pkt>::new(&huge, 1e-3, Rng::new(0, 0), "fb")),
            "fb.delay"
        );
        assert!(s.validate("x").is_ok());
        assert_eq!(
            field_of(settings(DelayProcess::Constant { delay: -1.0 }).validate("")),
            "delay.delay"
        );
    }

    #[test]
    fn lost_packets_report_nan_and_are_never_delivered() {
        let mut s = settings(DelayProcess::Constant { delay: 0.005 });
        s.loss = LossModel::Bernoulli { p: 1.0 };
        let mut ch = channel(&s, 1);
        for tick in 0..100u64 {
            ch.send(tick, pkt(tick));
            assert!(ch.last_true_delay().is_nan());
            assert_eq!(ch.receive(tick), None);
        }
        assert_eq!(ch.lost(), 100);
        assert_eq!(ch.delivered(), 0);
        assert!(ch.freshest().is_none());
    }
}
