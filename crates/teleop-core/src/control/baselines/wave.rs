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

use crate::control::baselines::{Common, SideModel};
use crate::control::filters::{
    drift_gain_for_tick, JointObserver, ObservedJoint, ObserverSettings,
};
use crate::control::link::{link_in_field, Controller, LinkEnd, MasterSide, SlaveSide};
use crate::control::master::MasterOutputs;
use crate::control::packet::{FeedbackPacket, ForwardPacket};
use crate::control::slave::SlaveOutputs;
use crate::{validate, Result};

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
    link: LinkEnd<MasterSide>,
    b: f64,
    end: WaveEnd,
    q0: f64,
    impulse: f64,
}

/// What both ends of the wave-variable baseline hold: the side's observed joint, the
/// sender of the outgoing wave (`u` at the master, `v` at the slave) and the receiver of
/// the incoming one.
#[derive(Debug, Clone)]
pub struct WaveEnd {
    joint: ObservedJoint,
    sender: WaveSender,
    receiver: WaveReceiver,
}

impl WaveEnd {
    /// Build one end from the settings, after checking `common` and `settings` (errors
    /// name `"common.…"` or `"wave.…"`).
    fn new(settings: &WaveSettings, common: &Common, side: SideModel) -> Result<Self> {
        common.validate("common")?;
        settings.validate_for("wave", common.dt)?;
        Ok(Self {
            joint: ObservedJoint::new(&settings.observer, &side, common.dt, "wave.observer")?,
            sender: WaveSender::new(common.dt),
            receiver: WaveReceiver::new(settings, common.dt),
        })
    }

    /// This tick's estimates `(q̂, q̂̇, d̂)` from the reading `y`, and the incoming wave
    /// from the packet held (its send time and aux slots), if any.
    fn read(&mut self, y: f64, held: Option<(f64, [f64; 4])>) -> ((f64, f64, f64), f64) {
        let estimates = self.joint.read(y);
        let wave = self
            .receiver
            .step(held.map(|(sent, aux)| held_wave(sent, &aux)));
        (estimates, wave)
    }

    /// The joint observer.
    pub fn observer(&self) -> &JointObserver {
        self.joint.observer()
    }

    /// The receiver of the incoming wave.
    pub fn receiver(&self) -> &WaveReceiver {
        &self.receiver
    }

    /// The sender of the outgoing wave.
    pub fn sender(&self) -> &WaveSender {
        &self.sender
    }
}

impl WaveMaster {
    /// Build the master end; errors name `"common.…"` or `"wave.…"`.
    pub fn new(settings: &WaveSettings, common: &Common) -> Result<Self> {
        let end = WaveEnd::new(settings, common, common.master())?;
        Ok(Self {
            link: LinkEnd::new(common.dt, MasterOutputs::nan()),
            b: settings.b,
            end,
            q0: f64::NAN,
            impulse: 0.0,
        })
    }

    /// Its joint observer, the sender of `u` and the receiver of the returning wave `v`.
    pub fn end(&self) -> &WaveEnd {
        &self.end
    }
}

impl Controller<MasterSide> for WaveMaster {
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
        let ((q, qd, d), v) = self.end.read(y, self.link.held.map(|h| (h.sent, h.aux)));
        let (tau, u) = wave_master_force(self.b, qd, v);
        // The channel resists the master with τ_m: the motor applies −τ_m.
        let torque = self.end.joint.apply(-tau, "wave master")?;
        let a = self.end.sender.send(u);
        if self.q0.is_nan() {
            self.q0 = q;
        }
        self.impulse += tau * self.link.dt;
        let w_int = (self.b * (q - self.q0) + self.impulse) / (2.0 * self.b).sqrt();
        self.link.out = MasterOutputs {
            q_hat: q,
            qd_hat: qd,
            t_h_hat: d,
            t_e_recv: self.link.held.map_or(0.0, |h| h.t_e),
            t_fb: tau,
            torque,
            ..MasterOutputs::nan()
        };
        let pkt = self.link.send_forward(q, qd, [a[0], w_int, a[2], tau]);
        Ok((torque, pkt))
    }

    link_in_field!(MasterSide);
}

/// The slave end of the wave-variable baseline.
#[derive(Debug, Clone)]
pub struct WaveSlave {
    link: LinkEnd<SlaveSide>,
    b: f64,
    k_p: f64,
    k_v: f64,
    end: WaveEnd,
    q_sd: f64,
}

impl WaveSlave {
    /// Build the slave end (the servo's gains are `common.gains`' `K_p`, `K_v`); errors
    /// name `"common.…"` or `"wave.…"`.
    pub fn new(settings: &WaveSettings, common: &Common) -> Result<Self> {
        let end = WaveEnd::new(settings, common, common.slave())?;
        Ok(Self {
            link: LinkEnd::new(common.dt, SlaveOutputs::nan()),
            b: settings.b,
            k_p: common.gains.k_p,
            k_v: common.gains.k_v,
            end,
            q_sd: f64::NAN,
        })
    }

    /// Its joint observer, the sender of `v` and the receiver of the incoming wave `u`.
    pub fn end(&self) -> &WaveEnd {
        &self.end
    }
}

impl Controller<SlaveSide> for WaveSlave {
    /// One tick: `y` the encoder reading, `packet` a master packet that arrived this
    /// tick, if any. Returns the torque and the packet to send. Before the first master
    /// packet the wave is 0 and the servo holds where the slave started.
    fn step(&mut self, y: f64, packet: Option<&ForwardPacket>) -> Result<(f64, FeedbackPacket)> {
        self.link.receive(packet, true);
        let ((q, qd, d), u) = self.end.read(y, self.link.held.map(|h| (h.sent, h.aux)));
        if self.q_sd.is_nan() {
            self.q_sd = q;
        }
        let (tau, qd_sd, v) = wave_decode_slave(self.b, self.k_p, self.k_v, u, self.q_sd, q, qd);
        let torque = self.end.joint.apply(tau, "wave slave")?;
        let a = self.end.sender.send(v);
        let t_e = -d;
        self.link.out = SlaveOutputs {
            q_hat: q,
            qd_hat: qd,
            t_e_hat: t_e,
            q_ref: self.q_sd,
            qd_ref: qd_sd,
            torque,
            ..SlaveOutputs::nan()
        };
        let aux = [a[0], a[1], a[2], tau];
        let pkt = self.link.send_feedback((q, qd, t_e), torque, aux);
        self.q_sd += self.link.dt * qd_sd;
        Ok((torque, pkt))
    }

    link_in_field!(SlaveSide);
}
