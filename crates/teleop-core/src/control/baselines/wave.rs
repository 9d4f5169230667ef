//! Wave variables (Niemeyer and Slotine), over the packet channel, and the joint observer
//! that this baseline and [`super::tdpa`] share.
//!
//! **The waves.** Power into the channel at each end is `q̇ τ = ½(u² − v²)`, `u` the wave
//! travelling towards the slave, `v` the one travelling back:
//!
//! * the master sends `u_m = (b q̂̇_m + τ_m)/√(2b)` and reads `τ_m = b q̂̇_m − √(2b) v_m`,
//!   `τ_m` the force with which the channel resists the master; its motor applies
//!   `T_m = −τ_m` (`M q̈ + T_f = T_m + T_h`, DESIGN §2);
//! * the slave decodes `u_s` into the velocity reference `q̇_sd = (√(2b) u_s − τ_s)/b` of a
//!   PD servo `τ_s = K_v (q̇_sd − q̂̇_s) + K_p (q_sd − q̂_s)` (both equations at once: the
//!   servo force is the wave force) and returns `v_s = (b q̇_sd − τ_s)/√(2b)`; its motor
//!   applies `T_s = τ_s`.
//!
//! Then `q̇_m τ_m = ½(u_m² − v_m²)` enters the channel at the master and
//! `q̇_sd τ_s = ½(u_s² − v_s²)` leaves it at the slave: with `u_s(t) = u_m(t − T)` and
//! `v_m(t) = v_s(t − T)`, what leaves never exceeds what entered, for any constant `T`.
//!
//! **Over a packet channel** the receiver holds the freshest packet and rebuilds its wave
//! each tick ([`WaveReceiver`]): `√(1 − Ṫ)` scaling with `Ṫ` read from the held packets'
//! send times, a passive low-pass ("wave filtering"), a drift correction on the wave
//! integral, and an energy limit that keeps the output wave energy below the energy
//! sent. See `docs/baselines/wave.md` for every choice and what the tests measured.
//!
//! Aux slots: forward `[u_m, ∫u_m dt, ∫½u_m² dt, τ_m]`, feedback
//! `[v_s, ∫v_s dt, ∫½v_s² dt, τ_s]` (the integrals over the sender's ticks up to and
//! including this one; the master's wave integral is the one its position implies, see
//! [`WaveMaster::step`]).

use crate::control::baselines::Common;
use crate::control::clamp_torque;
use crate::control::filters::{drift_gain_for_tick, JointObserver, ObserverSettings};
use crate::control::link::{Controller, LinkEnd};
use crate::control::master::MasterOutputs;
use crate::control::packet::{Echo, FeedbackPacket, ForwardPacket};
use crate::control::slave::SlaveOutputs;
use crate::{validate, Error, Result};

/// Largest [`WaveSettings::rate_window`], ticks (the receiver keeps that many send times).
pub const MAX_RATE_WINDOW: usize = 100_000;

// --- waves ---------------------------------------------------------------------------------

/// Settings of the wave-variable baseline. Nothing here is printed in the paper: every
/// value is *\[inferred\]* (`docs/baselines/wave.md` gives the measurements behind them).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields)
)]
pub struct WaveSettings {
    /// Wave impedance `b`, N·m·s/rad (`> 0`). *\[inferred\]* 0.1: the operator feels about
    /// `2bT ≈ 0.011 kg·m²` of extra inertia at the mean effective delay (twice the
    /// master's), the wall through a compliance of about `T/b`, and the slave follows
    /// with the time constant `M/b = 50 ms`. 0.05–0.2 measured alike; 0.3 chattered.
    pub b: f64,
    /// Ticks over which `Ṫ` is read from the held packets' send times for the
    /// `√(1 − Ṫ)` scaling (`0`: no scaling; at most [`MAX_RATE_WINDOW`]). *\[inferred\]* 1:
    /// the literal rate, which replays each arrival's energy in one tick.
    pub rate_window: usize,
    /// Cut-off of the low-pass on each received wave, rad/s (`≥ 0`; `0`: none).
    /// *\[inferred\]* 30 rad/s.
    pub filter_cutoff: f64,
    /// Gain `λ` of the drift correction on the wave integral, 1/s (`≥ 0`, `λ dt ≤ 1`;
    /// `0`: none). *\[inferred\]* 5/s.
    pub drift_gain: f64,
    /// Never put out more wave energy than was sent (the passivity guarantee for any
    /// delay, loss or reordering). *\[inferred\]* on.
    pub energy_limit: bool,
    /// The joint observer of both ends.
    pub observer: ObserverSettings,
}

impl WaveSettings {
    /// The defaults: `b = 0.1`, `Ṫ` per tick, a 30 rad/s filter, `λ = 5/s`, the energy
    /// limit on, the observer at 80 rad/s.
    pub fn paper() -> Self {
        Self {
            b: 0.1,
            rate_window: 1,
            filter_cutoff: 30.0,
            drift_gain: 5.0,
            energy_limit: true,
            observer: ObserverSettings::paper(),
        }
    }

    /// Check the values; errors name `"{prefix}.b"`, `"{prefix}.rate_window"`,
    /// `"{prefix}.filter_cutoff"`, `"{prefix}.drift_gain"`, `"{prefix}.observer.…"`.
    pub fn validate(&self, prefix: &str) -> Result<()> {
        validate::positive(&format!("{prefix}.b"), self.b)?;
        validate::order_in(
            &format!("{prefix}.rate_window"),
            self.rate_window,
            0,
            MAX_RATE_WINDOW,
        )?;
        validate::nonnegative(&format!("{prefix}.filter_cutoff"), self.filter_cutoff)?;
        validate::nonnegative(&format!("{prefix}.drift_gain"), self.drift_gain)?;
        self.observer.validate(&format!("{prefix}.observer"))
    }

    /// [`validate`](Self::validate), and `drift_gain·dt ≤ 1` at the tick `dt`.
    pub fn validate_for(&self, prefix: &str, dt: f64) -> Result<()> {
        self.validate(prefix)?;
        drift_gain_for_tick(&format!("{prefix}.drift_gain"), self.drift_gain, dt)
    }
}

/// The running integral and energy of the waves one end sends.
#[derive(Debug, Clone)]
pub struct WaveSender {
    dt: f64,
    integral: f64,
    energy: f64,
}

impl WaveSender {
    /// Nothing sent yet.
    pub fn new(dt: f64) -> Self {
        Self {
            dt,
            integral: 0.0,
            energy: 0.0,
        }
    }

    /// Account for the wave `w` sent this tick; returns `[w, ∫w dt, ∫½w² dt, 0]`.
    pub fn send(&mut self, w: f64) -> [f64; 4] {
        self.integral += w * self.dt;
        self.energy += 0.5 * w * w * self.dt;
        [w, self.integral, self.energy, 0.0]
    }

    /// `∫½w² dt` sent so far, N·m·rad (J).
    pub fn energy(&self) -> f64 {
        self.energy
    }
}

/// What a receiver reads from the packet it holds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeldWave {
    /// The packet's send time, s.
    pub sent: f64,
    /// Its wave.
    pub w: f64,
    /// The sender's wave integral up to it.
    pub integral: f64,
    /// The sender's wave energy up to it, J.
    pub energy: f64,
}

/// Rebuilds a wave from the freshest packet held, one tick at a time.
///
/// Per tick, with `(s, w, W, E)` the held packet's send time, wave, wave integral and
/// wave energy:
///
/// 1. `√(1 − Ṫ)` scaling (Niemeyer and Slotine): the held packet's send time advances by
///    `(1 − Ṫ) dt` per tick, so `1 − Ṫ̂ = (s_k − s_{k−N})/(N dt)` over the last
///    `N = rate_window` ticks (fewer at the start; no scaling for `N = 0`). With the
///    freshest-packet hold, `N = 1` gives 0 between arrivals and `√(Δs/dt)` on one, the
///    energy of the `Δs` the arrival covers;
/// 2. the low-pass `y += α (x − y)`, `α = ω dt/(1 + ω dt)` (backward Euler: its gain is at
///    most 1 at every frequency, so it never adds wave energy);
/// 3. the drift correction `+ λ (W − ∫w_out dt)`: what the sender integrated and this end
///    has not put out (the scaling, the filter and the limit all lose some);
/// 4. the energy limit `|w_out| ≤ √(2 (E − ∫½w_out² dt)/dt)`.
#[derive(Debug, Clone)]
pub struct WaveReceiver {
    dt: f64,
    window: usize,
    filter: bool,
    alpha: f64,
    drift_gain: f64,
    energy_limit: bool,
    sent_hist: Vec<f64>,
    head: usize,
    pushed: bool,
    intervals: usize,
    filtered: f64,
    integral: f64,
    energy: f64,
    scale: f64,
    out: f64,
}

impl WaveReceiver {
    /// A receiver that has held nothing yet. Allocates the `rate_window + 1` send times
    /// here, never per tick. Assumes `settings` validated.
    pub fn new(settings: &WaveSettings, dt: f64) -> Self {
        let wc = settings.filter_cutoff;
        Self {
            dt,
            window: settings.rate_window,
            filter: wc > 0.0,
            alpha: wc * dt / (1.0 + wc * dt),
            drift_gain: settings.drift_gain,
            energy_limit: settings.energy_limit,
            sent_hist: vec![0.0; settings.rate_window + 1],
            head: 0,
            pushed: false,
            intervals: 0,
            filtered: 0.0,
            integral: 0.0,
            energy: 0.0,
            scale: f64::NAN,
            out: 0.0,
        }
    }

    /// One tick with the held packet's wave, `None` before the first: returns the wave
    /// put out (0 before the first packet).
    pub fn step(&mut self, held: Option<HeldWave>) -> f64 {
        let Some(h) = held else {
            self.out = 0.0;
            return 0.0;
        };
        // (1) √(1 − Ṫ).
        let mut scale = 1.0;
        if self.window > 0 {
            let n = self.sent_hist.len();
            self.head = (self.head + 1) % n;
            self.sent_hist[self.head] = h.sent;
            if self.intervals < self.window && self.pushed {
                self.intervals += 1;
            }
            self.pushed = true;
            if self.intervals > 0 {
                let oldest = self.sent_hist[(self.head + n - self.intervals) % n];
                let rate = (h.sent - oldest) / (self.intervals as f64 * self.dt);
                scale = rate.max(0.0).sqrt();
            }
        }
        self.scale = scale;
        let x = scale * h.w;
        // (2) a passive low-pass.
        let mut out = if self.filter {
            self.filtered += self.alpha * (x - self.filtered);
            self.filtered
        } else {
            x
        };
        // (3) drift.
        out += self.drift_gain * (h.integral - self.integral);
        // (4) never more energy out than in.
        if self.energy_limit {
            let budget = (h.energy - self.energy).max(0.0);
            let w_max = (2.0 * budget / self.dt).sqrt();
            out = out.clamp(-w_max, w_max);
        }
        self.integral += out * self.dt;
        self.energy += 0.5 * out * out * self.dt;
        self.out = out;
        out
    }

    /// The last `√(1 − Ṫ̂)` (NaN before the first packet; 1 without scaling).
    pub fn scale(&self) -> f64 {
        self.scale
    }

    /// `∫w_out dt` put out so far.
    pub fn integral(&self) -> f64 {
        self.integral
    }

    /// `∫½w_out² dt` put out so far, J.
    pub fn energy(&self) -> f64 {
        self.energy
    }

    /// The wave put out this tick.
    pub fn out(&self) -> f64 {
        self.out
    }
}

/// The master end: `τ_m = b q̇_m − √(2b) v_m`, `u_m = (b q̇_m + τ_m)/√(2b)`; returns
/// `(τ_m, u_m)`.
pub fn wave_master_force(b: f64, qd: f64, v: f64) -> (f64, f64) {
    let s = (2.0 * b).sqrt();
    let tau = b * qd - s * v;
    (tau, (b * qd + tau) / s)
}

/// The slave end: the PD servo on the decoded reference solved with the decoding,
/// `τ_s = [K_v (√(2b) u_s/b − q̇_s) + K_p (q_sd − q_s)]/(1 + K_v/b)`, then
/// `q̇_sd = (√(2b) u_s − τ_s)/b` and `v_s = (b q̇_sd − τ_s)/√(2b)`; returns
/// `(τ_s, q̇_sd, v_s)`.
pub fn wave_decode_slave(
    b: f64,
    k_p: f64,
    k_v: f64,
    u: f64,
    q_sd: f64,
    q: f64,
    qd: f64,
) -> (f64, f64, f64) {
    let s = (2.0 * b).sqrt();
    let tau = (k_v * (s * u / b - qd) + k_p * (q_sd - q)) / (1.0 + k_v / b);
    let qd_sd = (s * u - tau) / b;
    (tau, qd_sd, (b * qd_sd - tau) / s)
}

fn held_wave(sent: f64, aux: &[f64; 4]) -> HeldWave {
    HeldWave {
        sent,
        w: aux[0],
        integral: aux[1],
        energy: aux[2],
    }
}

/// The master end of the wave-variable baseline.
#[derive(Debug, Clone)]
pub struct WaveMaster {
    link: LinkEnd<FeedbackPacket, MasterOutputs>,
    b: f64,
    torque_limit: f64,
    observer: JointObserver,
    sender: WaveSender,
    receiver: WaveReceiver,
    q0: f64,
    impulse: f64,
}

impl WaveMaster {
    /// Build the master end; errors name `"common.…"` or `"wave.…"`.
    pub fn new(settings: &WaveSettings, common: &Common) -> Result<Self> {
        common.validate("common")?;
        settings.validate_for("wave", common.dt)?;
        Ok(Self {
            b: settings.b,
            link: LinkEnd::new(common.dt, MasterOutputs::nan()),
            torque_limit: common.master_torque_limit,
            observer: JointObserver::new(
                &settings.observer,
                common.master_inertia,
                common.master_vv,
                common.master_vc,
                common.dt,
                "wave.observer",
            )?,
            sender: WaveSender::new(common.dt),
            receiver: WaveReceiver::new(settings, common.dt),
            q0: f64::NAN,
            impulse: 0.0,
        })
    }

    /// The joint observer.
    pub fn observer(&self) -> &JointObserver {
        &self.observer
    }

    /// The receiver of the returning wave `v`.
    pub fn receiver(&self) -> &WaveReceiver {
        &self.receiver
    }

    /// The sender of `u`.
    pub fn sender(&self) -> &WaveSender {
        &self.sender
    }
}

impl Controller for WaveMaster {
    type Rx = FeedbackPacket;
    type Tx = ForwardPacket;
    type Outputs = MasterOutputs;

    /// One tick: `y` the encoder reading (NaN: the observer's prediction stands),
    /// `packet` a slave packet that arrived this tick, if any (one no fresher than the
    /// one held is ignored). Returns the torque and the packet to send.
    ///
    /// The wave integral sent (aux slot 1) is the one the master's *position* implies,
    /// `∫u dt = (b (q̂_m − q̂_m(0)) + ∫τ_m dt)/√(2b)` *\[inferred\]*, not `Σ u dt`: the
    /// integral of the velocity estimate wanders from the position estimate, and the
    /// slave's drift correction steers its reference towards this one (Niemeyer and
    /// Slotine send wave integrals so that position, not only velocity, gets across).
    fn step(&mut self, y: f64, packet: Option<&FeedbackPacket>) -> Result<(f64, ForwardPacket)> {
        self.link.receive(packet, true);
        self.observer.update(y);
        let (q, qd, d) = (self.observer.q(), self.observer.qd(), self.observer.d());
        let v = self
            .receiver
            .step(self.link.held.map(|h| held_wave(h.sent, &h.aux)));
        let (tau, u) = wave_master_force(self.b, qd, v);
        // The channel resists the master with τ_m: the motor applies −τ_m.
        let raw = -tau;
        if !raw.is_finite() {
            return Err(Error::numerical("wave master torque is not finite"));
        }
        let torque = clamp_torque(raw, self.torque_limit);
        self.observer.propagate(torque);
        let a = self.sender.send(u);
        if self.q0.is_nan() {
            self.q0 = q;
        }
        self.impulse += tau * self.link.dt;
        let w_int = (self.b * (q - self.q0) + self.impulse) / (2.0 * self.b).sqrt();
        let mut out = MasterOutputs::nan();
        out.q_hat = q;
        out.qd_hat = qd;
        out.t_h_hat = d;
        out.t_e_recv = self.link.held.map_or(0.0, |h| h.t_e);
        out.t_fb = tau;
        out.torque = torque;
        self.link.out = out;
        let pkt = ForwardPacket {
            seq: self.link.tick,
            sent: self.link.sent(),
            q,
            qd,
            aux: [a[0], w_int, a[2], tau],
            link_up: true,
        };
        self.link.tick += 1;
        Ok((torque, pkt))
    }

    fn link(&self) -> &LinkEnd<FeedbackPacket, MasterOutputs> {
        &self.link
    }
}

/// The slave end of the wave-variable baseline.
#[derive(Debug, Clone)]
pub struct WaveSlave {
    link: LinkEnd<ForwardPacket, SlaveOutputs>,
    b: f64,
    k_p: f64,
    k_v: f64,
    torque_limit: f64,
    observer: JointObserver,
    sender: WaveSender,
    receiver: WaveReceiver,
    q_sd: f64,
    impulse: f64,
}

impl WaveSlave {
    /// Build the slave end (the servo's gains are `common.gains`' `K_p`, `K_v`); errors
    /// name `"common.…"` or `"wave.…"`.
    pub fn new(settings: &WaveSettings, common: &Common) -> Result<Self> {
        common.validate("common")?;
        settings.validate_for("wave", common.dt)?;
        Ok(Self {
            b: settings.b,
            k_p: common.gains.k_p,
            k_v: common.gains.k_v,
            link: LinkEnd::new(common.dt, SlaveOutputs::nan()),
            torque_limit: common.slave_torque_limit,
            observer: JointObserver::new(
                &settings.observer,
                common.slave_inertia,
                common.slave_vv,
                common.slave_vc,
                common.dt,
                "wave.observer",
            )?,
            sender: WaveSender::new(common.dt),
            receiver: WaveReceiver::new(settings, common.dt),
            q_sd: f64::NAN,
            impulse: 0.0,
        })
    }

    /// The joint observer.
    pub fn observer(&self) -> &JointObserver {
        &self.observer
    }

    /// The receiver of the incoming wave `u`.
    pub fn receiver(&self) -> &WaveReceiver {
        &self.receiver
    }

    /// The sender of `v`.
    pub fn sender(&self) -> &WaveSender {
        &self.sender
    }
}

impl Controller for WaveSlave {
    type Rx = ForwardPacket;
    type Tx = FeedbackPacket;
    type Outputs = SlaveOutputs;

    /// One tick: `y` the encoder reading, `packet` a master packet that arrived this
    /// tick, if any. Returns the torque and the packet to send. Before the first master
    /// packet the wave is 0 and the servo holds where the slave started.
    fn step(&mut self, y: f64, packet: Option<&ForwardPacket>) -> Result<(f64, FeedbackPacket)> {
        self.link.receive(packet, true);
        self.observer.update(y);
        let (q, qd, d) = (self.observer.q(), self.observer.qd(), self.observer.d());
        if self.q_sd.is_nan() {
            self.q_sd = q;
        }
        let u = self
            .receiver
            .step(self.link.held.map(|h| held_wave(h.sent, &h.aux)));
        let (tau, qd_sd, v) = wave_decode_slave(self.b, self.k_p, self.k_v, u, self.q_sd, q, qd);
        if !tau.is_finite() {
            return Err(Error::numerical("wave slave torque is not finite"));
        }
        let torque = clamp_torque(tau, self.torque_limit);
        self.observer.propagate(torque);
        let a = self.sender.send(v);
        let t_e = -d;
        let mut out = SlaveOutputs::nan();
        out.q_hat = q;
        out.qd_hat = qd;
        out.t_e_hat = t_e;
        out.q_ref = self.q_sd;
        out.qd_ref = qd_sd;
        out.torque = torque;
        self.link.out = out;
        let pkt = FeedbackPacket {
            seq: self.link.tick,
            sent: self.link.sent(),
            q,
            qd,
            t_e,
            torque,
            impulse: self.impulse,
            echo: self.link.held.map(|h| Echo {
                seq: h.seq,
                sent: h.sent,
                q: h.q,
            }),
            aux: [a[0], a[1], a[2], tau],
            link_up: true,
        };
        self.q_sd += self.link.dt * qd_sd;
        self.impulse += torque * self.link.dt;
        self.link.tick += 1;
        Ok((torque, pkt))
    }

    fn link(&self) -> &LinkEnd<ForwardPacket, SlaveOutputs> {
        &self.link
    }
}

/// A closed loop for the baselines' tests: the simulation's Phantom joints
/// ([`crate::sim::device`]), its operator and wall ([`crate::sim::world`]), and a channel
/// of per-packet delays with the freshest-packet hold.
#[cfg(test)]
pub(crate) mod testbed {
    use crate::control::packet::{FeedbackPacket, ForwardPacket};
    use crate::sim::device::{Device, DeviceSettings};
    use crate::sim::rng::Rng;
    use crate::sim::world::{Intent, Operator, Wall};
    use crate::Result;

    /// A master–slave pair under test.
    pub(crate) trait Pair {
        /// The master's tick.
        fn master(&mut self, y: f64, p: Option<&FeedbackPacket>) -> Result<(f64, ForwardPacket)>;
        /// The slave's tick.
        fn slave(&mut self, y: f64, p: Option<&ForwardPacket>) -> Result<(f64, FeedbackPacket)>;
        /// Called after both ticks (checks of invariants).
        fn check(&mut self, _k: u64) {}
    }

    /// Per-packet delay of both directions.
    #[derive(Debug, Clone, Copy)]
    pub(crate) enum Delay {
        /// This many ticks (0: the slave gets the master's packet the same tick, the
        /// master the slave's the next).
        Fixed(u64),
        /// i.i.d. `U[lo, hi]` s, rounded up to ticks, seeded.
        Uniform(f64, f64, u64),
    }

    struct Channel<T> {
        delay: Delay,
        rng: Rng,
        queue: Vec<(u64, T)>,
    }

    impl<T: Copy> Channel<T> {
        fn new(delay: Delay, stream: u64) -> Self {
            let seed = match delay {
                Delay::Uniform(_, _, s) => s,
                Delay::Fixed(_) => 0,
            };
            Self {
                delay,
                rng: Rng::new(seed, stream),
                queue: Vec::new(),
            }
        }

        fn send(&mut self, k: u64, p: T) {
            let d = match self.delay {
                Delay::Fixed(d) => d,
                Delay::Uniform(lo, hi, _) => (self.rng.uniform_in(lo, hi) / 1e-3).ceil() as u64,
            };
            self.queue.push((k + d, p));
        }

        /// Every packet due by `k`, the freshest by `seq` first-come (the controller
        /// ignores the others anyway).
        fn receive(&mut self, k: u64, seq: impl Fn(&T) -> u64) -> Option<T> {
            let mut best: Option<T> = None;
            self.queue.retain(|(due, p)| {
                if *due <= k {
                    if best.is_none_or(|b| seq(p) > seq(&b)) {
                        best = Some(*p);
                    }
                    false
                } else {
                    true
                }
            });
            best
        }
    }

    /// What a run recorded, one entry a tick.
    #[derive(Debug, Default)]
    pub(crate) struct Trace {
        pub q_i: Vec<f64>,
        pub q_m: Vec<f64>,
        pub q_s: Vec<f64>,
        pub t_m: Vec<f64>,
        pub t_s: Vec<f64>,
        pub t_h: Vec<f64>,
        pub t_e: Vec<f64>,
    }

    /// The wall of the paper's experiment as DESIGN §5 picks it.
    pub(crate) const WALL: f64 = 0.25;

    impl Trace {
        /// RMS of `q_s − q_m` over the ticks the slave is off the wall, rad.
        pub fn rms_free(&self) -> f64 {
            let (mut s, mut n) = (0.0, 0usize);
            for (a, b) in self.q_s.iter().zip(&self.q_m) {
                if *a < WALL {
                    s += (a - b) * (a - b);
                    n += 1;
                }
            }
            (s / n.max(1) as f64).sqrt()
        }

        /// Largest slave position, rad.
        pub fn max_q_s(&self) -> f64 {
            self.q_s.iter().copied().fold(f64::NEG_INFINITY, f64::max)
        }

        /// Mean of `x` over the ticks in contact.
        pub fn mean_in_contact(&self, x: &[f64]) -> f64 {
            let (mut s, mut n) = (0.0, 0usize);
            for (a, v) in self.q_s.iter().zip(x) {
                if *a > WALL {
                    s += v;
                    n += 1;
                }
            }
            s / n.max(1) as f64
        }

        /// Share of the ticks in contact.
        pub fn contact_fraction(&self) -> f64 {
            self.q_s.iter().filter(|q| **q > WALL).count() as f64 / self.q_s.len() as f64
        }

        /// Total variation of `x` per second (DESIGN's chattering).
        pub fn chattering(x: &[f64]) -> f64 {
            x.windows(2).map(|w| (w[1] - w[0]).abs()).sum::<f64>() / (x.len() as f64 * 1e-3)
        }
    }

    /// Push 0 → `peak` over [0.5, 2] s, hold to 4 s, back to 0 over [4, 5.5] s, rest to
    /// 6 s: with `peak = 0.45` the master's intent crosses the wall for about 3 s.
    pub(crate) fn push(peak: f64) -> Intent {
        Intent::Waypoints {
            times: vec![0.0, 0.5, 2.0, 4.0, 5.5, 6.0],
            positions: vec![0.0, 0.0, peak, peak, 0.0, 0.0],
        }
    }

    /// Run `pair` for `seconds` with the operator (`K_h = 0.5`, `B_h = 0.02`) following
    /// `intent` and a wall of stiffness `k_e` at [`WALL`].
    pub(crate) fn run(
        pair: &mut impl Pair,
        delay: Delay,
        intent: Intent,
        k_e: f64,
        seconds: f64,
    ) -> Result<Trace> {
        let dt = 1e-3;
        let mut master = Device::new(DeviceSettings::phantom(), Rng::new(1, 1), "master")?;
        let mut slave = Device::new(DeviceSettings::phantom(), Rng::new(1, 2), "slave")?;
        let op = Operator {
            k_h: 0.5,
            b_h: 0.02,
            intent,
        };
        let wall = Wall {
            position: WALL,
            k_e,
            b_e: 0.0,
        };
        let mut fwd: Channel<ForwardPacket> = Channel::new(delay, 11);
        let mut fb: Channel<FeedbackPacket> = Channel::new(delay, 12);
        let mut tr = Trace::default();
        let n = (seconds / dt).round() as u64;
        for k in 0..n {
            let t = k as f64 * dt;
            let (y_m, y_s) = (master.measure(), slave.measure());
            let fb_in = fb.receive(k, |p| p.seq);
            let (t_m, pf) = pair.master(y_m, fb_in.as_ref())?;
            fwd.send(k, pf);
            let fwd_in = fwd.receive(k, |p| p.seq);
            let (t_s, pb) = pair.slave(y_s, fwd_in.as_ref())?;
            fb.send(k, pb);
            pair.check(k);
            tr.q_i.push(op.intent.position(t));
            tr.q_m.push(master.q());
            tr.q_s.push(slave.q());
            tr.t_m.push(t_m);
            tr.t_s.push(t_s);
            tr.t_h.push(op.torque(t, master.q(), master.qd()));
            tr.t_e.push(wall.torque(slave.q(), slave.qd()));
            master.step(t, dt, t_m, |ts, q, qd| op.torque(ts, q, qd));
            slave.step(t, dt, t_s, |_, q, qd| -wall.torque(q, qd));
        }
        Ok(tr)
    }
}

#[cfg(test)]
mod tests {
    use super::testbed::{push, run, Delay, Pair, Trace};
    use super::*;

    const DT: f64 = 1e-3;

    fn field_of<T: core::fmt::Debug>(r: Result<T>) -> String {
        match r {
            Err(Error::Config { field, .. }) => field,
            other => panic!("expected a config error, got {other:?}"),
        }
    }

    #[test]
    fn a_huge_reading_is_missing_and_the_packet_stays_finite() {
        // Master(wave).step(0); step(1e200) once sent an inf; TDPA's master does the same
        // with its JointObserver. Both now behave exactly as for a NaN reading.
        let s = bare(0, 0.0, 0.0, false);
        let mut huge = WaveMaster::new(&s, &Common::paper()).unwrap();
        let mut nan = WaveMaster::new(&s, &Common::paper()).unwrap();
        for y in [0.0, 1e200, 1.0542672475490862e307, -1e7] {
            let (t, p) = huge.step(y, None).unwrap();
            let y_nan = if y == 0.0 { 0.0 } else { f64::NAN };
            assert_eq!((t, p), nan.step(y_nan, None).unwrap(), "{y}");
            assert!(p.q.is_finite() && p.qd.is_finite() && p.aux.iter().all(|a| a.is_finite()));
        }
    }

    #[test]
    fn the_ends_satisfy_the_wave_power_identity() {
        for &(b, qd, v) in &[(0.1, 0.3, -0.2), (2.0, -1.0, 0.7), (0.01, 0.0, 0.05)] {
            let (tau, u) = wave_master_force(b, qd, v);
            assert!(
                (qd * tau - 0.5 * (u * u - v * v)).abs() < 1e-12,
                "{b} {qd} {v}"
            );
            // And the definitions: u = (bq̇ + τ)/√(2b), v = (bq̇ − τ)/√(2b).
            assert!((v - (b * qd - tau) / (2.0 * b).sqrt()).abs() < 1e-12);
        }
        for &(b, u, q_sd, q, qd) in &[(0.1, 0.2, 0.3, 0.25, 0.1), (1.0, -0.5, 0.0, 0.1, -2.0)] {
            let (tau, qd_sd, v) = wave_decode_slave(b, 0.5, 5.0, u, q_sd, q, qd);
            assert!((qd_sd * tau - 0.5 * (u * u - v * v)).abs() < 1e-12);
            // The servo law holds at the decoded reference.
            let pd = 5.0 * (qd_sd - qd) + 0.5 * (q_sd - q);
            assert!((tau - pd).abs() < 1e-12, "{tau} {pd}");
        }
    }

    #[test]
    fn a_static_contact_force_crosses_the_channel_unchanged() {
        // Slave at rest, its servo stretched by e: the stationary wave u = K_p e/√(2b)
        // leaves q̇_sd = 0, returns v = −τ/√(2b), and the master at rest reads τ_m = τ_s.
        let (b, e) = (0.1_f64, 0.08);
        let s = (2.0 * b).sqrt();
        let u = 0.5 * e / s;
        let (tau_s, qd_sd, v) = wave_decode_slave(b, 0.5, 5.0, u, 0.3 + e, 0.3, 0.0);
        assert!((tau_s - 0.04).abs() < 1e-15);
        assert!(qd_sd.abs() < 1e-15);
        let (tau_m, u_m) = wave_master_force(b, 0.0, v);
        assert!((tau_m - tau_s).abs() < 1e-15 && (u_m - u).abs() < 1e-15);
    }

    fn bare(window: usize, cutoff: f64, drift: f64, limit: bool) -> WaveSettings {
        WaveSettings {
            rate_window: window,
            filter_cutoff: cutoff,
            drift_gain: drift,
            energy_limit: limit,
            ..WaveSettings::paper()
        }
    }

    fn held(k: u64, w: f64, integral: f64, energy: f64) -> Option<HeldWave> {
        Some(HeldWave {
            sent: k as f64 * DT,
            w,
            integral,
            energy,
        })
    }

    #[test]
    fn the_wave_filter_has_the_backward_euler_step_response() {
        let wc = 30.0;
        let mut r = WaveReceiver::new(&bare(0, wc, 0.0, false), DT);
        let g = 1.0 / (1.0 + wc * DT);
        for k in 1..=200 {
            let out = r.step(held(0, 1.0, 0.0, 0.0));
            assert!((out - (1.0 - g.powi(k))).abs() < 1e-12, "{k} {out}");
        }
        assert!(r.scale() == 1.0);
    }

    #[test]
    fn the_wave_filter_never_adds_energy() {
        let mut r = WaveReceiver::new(&bare(0, 30.0, 0.0, false), DT);
        let mut rng = crate::sim::rng::Rng::new(3, 0);
        let (mut e_in, mut e_out) = (0.0, 0.0);
        for _ in 0..5000 {
            let w = rng.uniform_in(-1.0, 1.0);
            let out = r.step(held(0, w, 0.0, 0.0));
            e_in += w * w;
            e_out += out * out;
            assert!(e_out <= e_in);
        }
        // A random input loses most of its energy above 30 rad/s.
        assert!(e_out < 0.1 * e_in, "{e_out} {e_in}");
    }

    #[test]
    fn rate_scaling_replays_each_arrivals_energy_in_one_tick() {
        // Packets every 10 ticks, each 10 ticks newer: 1 − Ṫ = 10 on the arrival tick and
        // 0 in between, so the wave is √10·w once and then 0; the energy put out is the
        // energy of the ten ticks the arrival covers.
        let mut r = WaveReceiver::new(&bare(1, 0.0, 0.0, false), DT);
        let w = 0.3;
        let mut e_out = 0.0;
        for k in 0..100u64 {
            let s = (k / 10) * 10;
            let out = r.step(held(s, w, 0.0, 0.0));
            if k == 0 {
                // The first packet: no interval to read a rate from yet.
                assert_eq!(out, w);
            } else if k % 10 == 0 {
                assert!((out - 10f64.sqrt() * w).abs() < 1e-9, "{k} {out}");
            } else {
                assert_eq!(out, 0.0, "{k}");
            }
            if k >= 10 {
                e_out += 0.5 * out * out * DT;
            }
        }
        assert!((e_out - 0.5 * w * w * 90.0 * DT).abs() < 1e-12);
        // Over a window of 5 ticks the same arrivals read 1 − Ṫ = 10/5 on the arrival
        // tick, then the window slides over the hold.
        let mut r = WaveReceiver::new(&bare(5, 0.0, 0.0, false), DT);
        let outs: Vec<f64> = (0..30u64)
            .map(|k| r.step(held((k / 10) * 10, 1.0, 0.0, 0.0)))
            .collect();
        assert!((outs[10] - 2f64.sqrt()).abs() < 1e-12 && (outs[14] - 2f64.sqrt()).abs() < 1e-12);
        assert_eq!(outs[15], 0.0);
    }

    #[test]
    fn the_energy_limit_caps_the_wave_at_what_was_sent() {
        let mut r = WaveReceiver::new(&bare(0, 0.0, 0.0, true), DT);
        // Sent: 1e-4 J. The held wave of 1 would put out 5e-4 J per tick.
        let out = r.step(held(0, 1.0, 0.0, 1e-4));
        assert!((out - (2.0 * 1e-4 / DT).sqrt()).abs() < 1e-12, "{out}");
        assert!((r.energy() - 1e-4).abs() < 1e-18);
        // Nothing left (to rounding): nothing out, until more arrives.
        assert!(r.step(held(0, 1.0, 0.0, 1e-4)).abs() < 1e-6);
        let out = r.step(held(1, -1.0, 0.0, 1e-3));
        assert_eq!(out, -1.0);
    }

    #[test]
    fn drift_correction_puts_out_what_the_sender_integrated() {
        // A held wave of 0 with a sender's integral of 0.01: the correction λ·(W − ∫out)
        // decays as (1 − λ dt)^k, and ∫out converges to W.
        let lambda = 5.0;
        let mut r = WaveReceiver::new(&bare(0, 0.0, lambda, false), DT);
        let first = r.step(held(0, 0.0, 0.01, 0.0));
        assert!((first - lambda * 0.01).abs() < 1e-15);
        for _ in 0..3000 {
            r.step(held(0, 0.0, 0.01, 0.0));
        }
        assert!((r.integral() - 0.01).abs() < 1e-8, "{}", r.integral());
    }

    #[test]
    fn settings_errors_name_their_fields() {
        let c = Common::paper();
        let ok = WaveSettings::paper();
        assert!(WaveMaster::new(&ok, &c).is_ok() && WaveSlave::new(&ok, &c).is_ok());
        let bad = |f: fn(&mut WaveSettings)| {
            let mut s = ok;
            f(&mut s);
            field_of(WaveMaster::new(&s, &c))
        };
        assert_eq!(bad(|s| s.b = 0.0), "wave.b");
        assert_eq!(
            bad(|s| s.rate_window = MAX_RATE_WINDOW + 1),
            "wave.rate_window"
        );
        assert_eq!(bad(|s| s.filter_cutoff = -1.0), "wave.filter_cutoff");
        assert_eq!(bad(|s| s.drift_gain = f64::NAN), "wave.drift_gain");
        assert_eq!(bad(|s| s.drift_gain = 1001.0), "wave.drift_gain");
        assert_eq!(
            bad(|s| s.observer.bandwidth = 0.0),
            "wave.observer.bandwidth"
        );
        assert_eq!(bad(|s| s.observer.eps = f64::INFINITY), "wave.observer.eps");
        let mut c2 = c;
        c2.dt = 0.0;
        assert_eq!(field_of(WaveSlave::new(&ok, &c2)), "common.dt");
        let mut s = ok;
        s.b = -1.0;
        assert_eq!(field_of(s.validate("baseline.wave")), "baseline.wave.b");
    }

    fn fb(seq: u64, v: f64) -> FeedbackPacket {
        FeedbackPacket {
            seq,
            sent: seq as f64 * DT,
            q: 0.0,
            qd: 0.0,
            t_e: 0.0,
            torque: 0.0,
            impulse: 0.0,
            echo: None,
            aux: [v, v * DT, 0.5 * v * v * DT, 0.0],
            link_up: true,
        }
    }

    #[test]
    fn the_master_holds_the_freshest_packet_and_refuses_bad_ones() {
        let s = bare(0, 0.0, 0.0, false);
        let mut m = WaveMaster::new(&s, &Common::paper()).unwrap();
        let (t0, p0) = m.step(0.0, None).unwrap();
        assert_eq!((t0, p0.seq, p0.sent), (0.0, 0, 0.0));
        // At rest a returning wave v gives τ_m = −√(2b) v, T_m = √(2b) v.
        let (t1, _) = m.step(0.0, Some(&fb(5, 0.1))).unwrap();
        assert!((t1 - (0.2f64).sqrt() * 0.1).abs() < 1e-15, "{t1}");
        // An older packet is ignored: the wave held is still 0.1.
        m.step(0.0, Some(&fb(3, -0.1))).unwrap();
        assert_eq!(m.held().map(|h| h.seq), Some(5));
        assert_eq!(m.receiver().out(), 0.1);
        let mut bad = fb(9, 0.0);
        bad.aux[2] = f64::NAN;
        m.step(0.0, Some(&bad)).unwrap();
        assert_eq!(m.rejected(), 1);
        assert_eq!(m.tick(), 4);
        // A missing reading leaves a finite torque; a huge wave is clamped.
        let (t, p) = m.step(f64::NAN, Some(&fb(10, 100.0))).unwrap();
        assert_eq!(t, 0.5);
        assert!(p.q.is_finite() && p.qd.is_finite());
        let o = m.outputs();
        assert!((o.t_fb - (0.1 * o.qd_hat - (0.2f64).sqrt() * 100.0)).abs() < 1e-12);
        assert!(m.outputs().m_hat.is_nan());
    }

    #[test]
    fn the_slave_echoes_and_sends_its_impulse_and_energies() {
        let s = bare(0, 0.0, 0.0, false);
        let mut sl = WaveSlave::new(&s, &Common::paper()).unwrap();
        let fw = |seq: u64, u: f64| ForwardPacket {
            seq,
            sent: seq as f64 * DT,
            q: 0.01,
            qd: 0.0,
            aux: [u, 0.0, 1.0, 0.0],
            link_up: true,
        };
        let (t0, p0) = sl.step(0.0, None).unwrap();
        assert_eq!((t0, p0.impulse), (0.0, 0.0));
        assert!(p0.echo.is_none());
        let (t1, p1) = sl.step(0.0, Some(&fw(4, 0.05))).unwrap();
        // At rest on its reference: τ_s = K_v √(2b) u/b/(1 + K_v/b).
        let want = 5.0 * (0.2f64).sqrt() * 0.05 / 0.1 / 51.0;
        assert!((t1 - want).abs() < 1e-15, "{t1} {want}");
        assert_eq!(p1.echo.map(|e| e.seq), Some(4));
        let (_, p2) = sl.step(0.0, Some(&fw(2, 9.0))).unwrap();
        assert_eq!(p2.echo.map(|e| e.seq), Some(4));
        assert!((p2.impulse - t1 * DT).abs() < 1e-18);
        assert_eq!(p2.aux[3], p2.torque);
        assert!((p2.aux[2] - sl.sender().energy()).abs() < 1e-18);
    }

    /// The wave pair with its energy bookkeeping checked every tick.
    struct Waves {
        m: WaveMaster,
        s: WaveSlave,
        limit: bool,
        worst: f64,
    }

    impl Waves {
        fn new(settings: WaveSettings) -> Self {
            let c = Common::paper();
            Self {
                m: WaveMaster::new(&settings, &c).unwrap(),
                s: WaveSlave::new(&settings, &c).unwrap(),
                limit: settings.energy_limit,
                worst: f64::INFINITY,
            }
        }
    }

    impl Pair for Waves {
        fn master(&mut self, y: f64, p: Option<&FeedbackPacket>) -> Result<(f64, ForwardPacket)> {
            self.m.step(y, p)
        }
        fn slave(&mut self, y: f64, p: Option<&ForwardPacket>) -> Result<(f64, FeedbackPacket)> {
            self.s.step(y, p)
        }
        fn check(&mut self, _k: u64) {
            // Each receiver's output energy against what its sender sent (not yet all
            // delivered): never more, with the limit on.
            let slack = (self.m.sender().energy() - self.s.receiver().energy())
                .min(self.s.sender().energy() - self.m.receiver().energy());
            self.worst = self.worst.min(slack);
            if self.limit {
                assert!(slack >= -1e-15, "{slack}");
            }
        }
    }

    /// The slave's motion over the last second, and its final offset from the master.
    fn settled(tr: &Trace) -> (f64, f64) {
        let n = tr.q_s.len();
        let last = &tr.q_s[n - 1000..];
        let spread = last.iter().copied().fold(f64::NEG_INFINITY, f64::max)
            - last.iter().copied().fold(f64::INFINITY, f64::min);
        (spread, tr.q_s[n - 1] - tr.q_m[n - 1])
    }

    #[test]
    fn without_delay_it_tracks_free_motion_and_is_stable_against_the_wall() {
        // Free motion 0 → 0.2 rad and back, the wall never reached.
        let mut w = Waves::new(WaveSettings::paper());
        let tr = run(&mut w, Delay::Fixed(0), push(0.2), 1.0, 6.0).unwrap();
        assert!(
            tr.max_q_s() < 0.25 && tr.max_q_s() > 0.15,
            "{}",
            tr.max_q_s()
        );
        let rms = tr.rms_free();
        assert!(rms < 0.012, "free-motion RMS {rms}");
        // Into the wall (K_e = 1).
        let mut w = Waves::new(WaveSettings::paper());
        let tr = run(&mut w, Delay::Fixed(0), push(0.45), 1.0, 8.0).unwrap();
        let (te, th) = (tr.mean_in_contact(&tr.t_e), tr.mean_in_contact(&tr.t_h));
        eprintln!(
            "wave no delay: rms_free {:.4} max_q_s {:.4} contact {:.2} T_e {:.4} T_h {:.4} chat {:.2} {:.2}",
            tr.rms_free(),
            tr.max_q_s(),
            tr.contact_fraction(),
            te,
            th,
            Trace::chattering(&tr.t_m),
            Trace::chattering(&tr.t_s)
        );
        assert!(tr.contact_fraction() > 0.4, "{}", tr.contact_fraction());
        assert!(tr.max_q_s() < 0.36, "{}", tr.max_q_s());
        // The operator feels the wall: in contact T_h ≈ T_e.
        assert!((th - te).abs() < 0.2 * te, "{th} {te}");
        // At rest at the end, not oscillating.
        let (spread, end) = settled(&tr);
        eprintln!("wave no delay: last-second spread {spread:.2e}, final offset {end:.4}");
        assert!(spread < 0.005 && end.abs() < 0.05, "{spread} {end}");
    }

    #[test]
    fn with_the_papers_delays_it_stays_stable_and_passive_and_tracks_worse() {
        let mut w0 = Waves::new(WaveSettings::paper());
        let free0 = run(&mut w0, Delay::Fixed(0), push(0.2), 1.0, 6.0).unwrap();
        let mut w = Waves::new(WaveSettings::paper());
        let free = run(&mut w, Delay::Uniform(0.04, 0.2, 7), push(0.2), 1.0, 6.0).unwrap();
        assert!(
            free.rms_free() > 1.5 * free0.rms_free(),
            "{} {}",
            free.rms_free(),
            free0.rms_free()
        );
        let mut w = Waves::new(WaveSettings::paper());
        let tr = run(&mut w, Delay::Uniform(0.04, 0.2, 7), push(0.45), 1.0, 12.0).unwrap();
        eprintln!(
            "wave U[0.04,0.2]: rms_free {:.4} (free-only run {:.4}, no delay {:.4}) max_q_s {:.4} contact {:.2} T_e {:.4} T_h {:.4} chat {:.2} {:.2} slack {:.3e}",
            tr.rms_free(),
            free.rms_free(),
            free0.rms_free(),
            tr.max_q_s(),
            tr.contact_fraction(),
            tr.mean_in_contact(&tr.t_e),
            tr.mean_in_contact(&tr.t_h),
            Trace::chattering(&tr.t_m),
            Trace::chattering(&tr.t_s),
            w.worst
        );
        assert!(tr.max_q_s() < 0.4, "{}", tr.max_q_s());
        assert!(tr.q_m.iter().chain(&tr.q_s).all(|q| q.abs() < 1.0));
        let (spread, end) = settled(&tr);
        eprintln!("wave delayed: last-second spread {spread:.2e}, final offset {end:.4}");
        assert!(spread < 0.005 && end.abs() < 0.05, "{spread} {end}");
        assert!(w.worst >= -1e-15);
    }

    /// The figures of `docs/baselines/wave.md`: `cargo test -p teleop-core --lib
    /// control::baselines::wave -- --ignored --nocapture`.
    #[test]
    #[ignore = "prints the figures of the docs; a few seconds"]
    fn figures_for_the_docs() {
        use crate::sim::world::Intent;
        let variants = [
            ("defaults", WaveSettings::paper()),
            (
                "no scaling",
                WaveSettings {
                    rate_window: 0,
                    ..WaveSettings::paper()
                },
            ),
            (
                "no filter",
                WaveSettings {
                    filter_cutoff: 0.0,
                    ..WaveSettings::paper()
                },
            ),
            (
                "no drift correction",
                WaveSettings {
                    drift_gain: 0.0,
                    ..WaveSettings::paper()
                },
            ),
            (
                "no energy limit",
                WaveSettings {
                    energy_limit: false,
                    ..WaveSettings::paper()
                },
            ),
            ("plain (none of the four)", bare(0, 0.0, 0.0, false)),
            (
                "b = 0.03",
                WaveSettings {
                    b: 0.03,
                    ..WaveSettings::paper()
                },
            ),
            (
                "b = 0.3",
                WaveSettings {
                    b: 0.3,
                    ..WaveSettings::paper()
                },
            ),
        ];
        for k_e in [1.0, 3.0, 10.0] {
            for (name, delay) in [
                ("none", Delay::Fixed(0)),
                ("U0", Delay::Uniform(0.04, 0.2, 0)),
                ("U1", Delay::Uniform(0.04, 0.2, 1)),
                ("U2", Delay::Uniform(0.04, 0.2, 2)),
            ] {
                for (v, s) in &variants {
                    if k_e != 1.0 && *v != "defaults" {
                        continue;
                    }
                    let mut w = Waves::new(*s);
                    let tr = run(&mut w, delay, Intent::fig4(), k_e, 18.0).unwrap();
                    eprintln!(
                        "wave fig4 K_e={k_e} delay={name} {v}: rms_free {:.4} max_q_s {:.4} contact {:.2} T_e {:.4} T_h {:.4} chat {:.2} {:.2} slack {:.2e} max|q| {:.3}",
                        tr.rms_free(),
                        tr.max_q_s(),
                        tr.contact_fraction(),
                        tr.mean_in_contact(&tr.t_e),
                        tr.mean_in_contact(&tr.t_h),
                        Trace::chattering(&tr.t_m),
                        Trace::chattering(&tr.t_s),
                        w.worst,
                        tr.q_m.iter().chain(&tr.q_s).fold(0.0_f64, |a, q| a.max(q.abs()))
                    );
                }
            }
        }
    }
}
