//! The whole simulated system: two Phantom joints, the operator, the wall, the two channel
//! directions and a master–slave controller pair, run tick by tick in one call.
//!
//! Order within tick `k` (time `t = k·dt`):
//! 1. both encoders are read;
//! 2. the master takes the freshest feedback packet that arrived by `t` and computes its
//!    torque and forward packet, which is sent;
//! 3. the slave does the same with the forward channel;
//! 4. both devices integrate over `[t, t + dt]` with the torques held, the operator and
//!    the wall evaluated at every substep;
//! 5. one [`TickRecord`] is stored.
//!
//! A fault (a controller's error that its own recoveries could not mend, or a soft limit
//! of [`crate::control::limits`]: a joint that would leave its working range) stops both
//! controllers: from that tick both devices are held (`AnyMaster::hold`, `AnySlave::hold`:
//! the master damped, the slave holding its position, either braking at the working range,
//! from consistent encoder readings only; `docs/faults.md`), the controllers' columns are
//! NaN, and [`RunLog::fault`] says when and why. Sensor faults ([`SensorFault`]) are injected into the encoder
//! readings before the controllers see them.

use crate::control::any::{AnyMaster, AnySlave, Baseline};
use crate::control::link::Controller;
use crate::control::master::{MasterOutputs, MasterSettings};
use crate::control::packet::{FeedbackPacket, ForwardPacket};
use crate::control::slave::{SlaveOutputs, SlaveSettings};
use crate::sim::channel::{Channel, ChannelSettings};
use crate::sim::device::{Device, DeviceSettings};
use crate::sim::rng::{
    Rng, STREAM_FEEDBACK, STREAM_FORWARD, STREAM_MASTER_ENCODER, STREAM_SLAVE_ENCODER,
};
use crate::sim::score::{ScoreSettings, Scorer, Scores};
use crate::sim::world::{Operator, Wall};
use crate::sim::{memory, stop};
use crate::{validate, Error, Result};

/// Everything a run needs.
#[derive(Debug, Clone)]
pub struct SystemSettings {
    /// Tick, s.
    pub dt: f64,
    /// Length of the run, s.
    pub duration: f64,
    /// Seed of every random stream (channel delays and losses, encoder noise).
    pub seed: u64,
    /// The master device.
    pub master_device: DeviceSettings,
    /// The slave device.
    pub slave_device: DeviceSettings,
    /// The operator holding the master.
    pub operator: Operator,
    /// The wall the slave meets.
    pub wall: Wall,
    /// Master → slave.
    pub forward: ChannelSettings,
    /// Slave → master.
    pub feedback: ChannelSettings,
    /// The master controller.
    pub master: MasterSettings,
    /// The slave controller.
    pub slave: SlaveSettings,
    /// A comparison controller in place of A1's `master` and `slave`, or `None`.
    pub baseline: Option<Baseline>,
    /// Faults injected into the master's encoder readings.
    pub master_sensor: Vec<SensorFault>,
    /// Faults injected into the slave's encoder readings.
    pub slave_sensor: Vec<SensorFault>,
}

/// What a faulty sensor reads instead of the encoder.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SensorFaultKind {
    /// NaN.
    Nan,
    /// `+∞`.
    Infinite,
    /// The last reading before the fault, repeated.
    Frozen,
    /// The reading plus `offset` rad (a glitch: far out of range, or a jump the χ² gate
    /// should catch).
    Offset(f64),
}

/// A sensor fault over the ticks with `start ≤ t < end` (s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorFault {
    /// Start, s (finite).
    pub start: f64,
    /// End, s (finite, `> start`).
    pub end: f64,
    /// What the sensor reads meanwhile.
    pub kind: SensorFaultKind,
}

impl SensorFault {
    fn validate(&self, field: &str) -> Result<()> {
        validate::finite(&format!("{field}.start"), self.start)?;
        validate::finite(&format!("{field}.end"), self.end)?;
        if self.end <= self.start {
            return Err(Error::config(
                format!("{field}.end"),
                self.end,
                "must be > start",
            ));
        }
        if let SensorFaultKind::Offset(v) = self.kind {
            validate::finite(&format!("{field}.offset"), v)?;
        }
        Ok(())
    }
}

/// One device's encoder as its controller reads it: the reading, unless one of its sensor
/// faults is active. The simulated system and a node's simulated joint
/// ([`crate::net::backend::SimJoint`]) read through it alike.
#[derive(Debug, Clone)]
pub(crate) struct Sensor {
    faults: Vec<SensorFault>,
    /// The last reading before a fault.
    frozen: f64,
}

impl Sensor {
    /// A sensor with `faults`, each checked (errors name `"{field}[i].start"`, ...).
    pub(crate) fn new(faults: &[SensorFault], field: &str) -> Result<Self> {
        for (i, f) in faults.iter().enumerate() {
            f.validate(&format!("{field}[{i}]"))?;
        }
        Ok(Self {
            faults: faults.to_vec(),
            frozen: 0.0,
        })
    }

    /// What the controller reads at `t` of the encoder's reading `y`: `y` unless a fault
    /// is active (the first one of the list active at `t`). Allocates nothing.
    pub(crate) fn read(&mut self, t: f64, y: f64) -> f64 {
        match self.faults.iter().find(|f| f.start <= t && t < f.end) {
            None => {
                self.frozen = y;
                y
            }
            Some(f) => match f.kind {
                SensorFaultKind::Nan => f64::NAN,
                SensorFaultKind::Infinite => f64::INFINITY,
                SensorFaultKind::Frozen => self.frozen,
                SensorFaultKind::Offset(v) => y + v,
            },
        }
    }
}

/// Something that happened in a run: a side entering or leaving its safe state, or the
/// fault that stopped the controllers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Event {
    /// The tick.
    pub tick: u64,
    /// `"master"`, `"slave"` or `"system"`.
    pub side: &'static str,
    /// `"safe:silence"`, `"safe:peer_silent"`, `"safe:sensor"`, `"resume"` or `"fault"`.
    pub what: &'static str,
}

/// Which runs record a column of [`TickRecord`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Recorded {
    /// Every run: the plant, the network, and what every controller has (its position,
    /// velocity and torque estimates, the reference it follows, its torque).
    Always,
    /// Only a run of A1 (or direct force reflection): its observers' parameters, the
    /// delay estimate, the VIM, the sliding term and the watchdogs' safe states. A
    /// comparison controller has none of them, and its run leaves them out.
    A1,
}

macro_rules! recorded {
    () => {
        Recorded::Always
    };
    (a1) => {
        Recorded::A1
    };
}

macro_rules! record {
    ($($(#[$doc:meta])* $name:ident $(: $group:ident)?),* $(,)?) => {
        /// Every logged signal of one tick (SI units). NaN marks a value not defined yet
        /// (e.g. the round trip before the first echo) or after a fault.
        #[derive(Debug, Clone, Copy, PartialEq)]
        pub struct TickRecord {
            $($(#[$doc])* pub $name: f64,)*
        }

        impl TickRecord {
            /// The field names, in [`TickRecord::values`] order.
            pub const NAMES: &'static [&'static str] = &[$(stringify!($name)),*];

            /// Which runs record each field, in [`TickRecord::NAMES`] order.
            pub const RECORDED: &'static [Recorded] = &[$(recorded!($($group)?)),*];

            /// The values, in [`TickRecord::NAMES`] order.
            pub fn values(&self) -> [f64; Self::NAMES.len()] {
                [$(self.$name),*]
            }

            /// The indices of the fields a run records ([`TickRecord::RECORDED`]): all of
            /// them for A1 (`a1`), those of [`Recorded::Always`] for a comparison
            /// controller.
            pub fn recorded_by(a1: bool) -> Vec<usize> {
                (0..Self::NAMES.len())
                    .filter(|&i| a1 || Self::RECORDED[i] == Recorded::Always)
                    .collect()
            }

            /// The record of these values, in [`TickRecord::NAMES`] order (the inverse of
            /// [`TickRecord::values`]).
            pub fn from_values(v: &[f64; Self::NAMES.len()]) -> Self {
                let mut it = v.iter().copied();
                Self { $($name: it.next().unwrap_or(f64::NAN),)* }
            }

            /// A record of NaN.
            pub fn nan() -> Self {
                Self { $($name: f64::NAN,)* }
            }
        }
    };
}

record! {
    /// Time, s.
    t,
    /// The operator's intended position, rad.
    q_intent,
    /// True master position, rad.
    q_m,
    /// True master velocity, rad/s.
    qd_m,
    /// True slave position, rad.
    q_s,
    /// True slave velocity, rad/s.
    qd_s,
    /// Master encoder reading.
    q_m_meas,
    /// Slave encoder reading.
    q_s_meas,
    /// `q̂_m`.
    q_m_hat,
    /// `q̂̇_m`.
    qd_m_hat,
    /// `q̂_s`.
    q_s_hat,
    /// `q̂̇_s`.
    qd_s_hat,
    /// The master position held at the slave.
    q_m_recv,
    /// The master velocity held at the slave.
    qd_m_recv,
    /// True operator torque `T_h`, N·m.
    t_h,
    /// True environment torque `T_e` (≥ 0 pushing back), N·m.
    t_e,
    /// `T̂_h`.
    t_h_hat,
    /// `T̂_e`.
    t_e_hat,
    /// `T̂_e` as held at the master.
    t_e_recv,
    /// The VIM's `T̂_ve(t)`.
    t_ve: a1,
    /// `T̂_ve(t − τ̂)`.
    t_ve_delayed: a1,
    /// The torque fed back, `T_fb`.
    t_fb,
    /// `T_sliding`.
    t_sliding: a1,
    /// The sliding variable `σ`.
    sigma: a1,
    /// Applied master torque.
    t_m,
    /// Applied slave torque.
    t_s,
    /// Delay drawn for the forward packet sent this tick (NaN if lost), s.
    t1_true,
    /// Delay drawn for the feedback packet sent this tick (NaN if lost), s.
    t2_true,
    /// Age of the freshest forward packet held at the slave, s.
    t1_eff,
    /// Age of the freshest feedback packet held at the master, s.
    t2_eff,
    /// Age of the master sample echoed in that packet: the effective round trip, s.
    rtt_eff,
    /// `τ̂`.
    tau_hat: a1,
    /// `M̂_m`.
    m_hat_m: a1,
    /// `v̂_vm`.
    vv_hat_m: a1,
    /// `v̂_cm`.
    vc_hat_m: a1,
    /// Standard deviation of `M̂_m` (from IEAOB_m's covariance).
    m_sd_m: a1,
    /// Standard deviation of `v̂_vm`.
    vv_sd_m: a1,
    /// Standard deviation of `v̂_cm`.
    vc_sd_m: a1,
    /// `M̂_s`.
    m_hat_s: a1,
    /// `v̂_vs`.
    vv_hat_s: a1,
    /// `v̂_cs`.
    vc_hat_s: a1,
    /// Standard deviation of `M̂_s`.
    m_sd_s: a1,
    /// Standard deviation of `v̂_vs`.
    vv_sd_s: a1,
    /// Standard deviation of `v̂_cs`.
    vc_sd_s: a1,
    /// `M̂_v`.
    m_hat_v: a1,
    /// `v̂_vv`.
    vv_hat_v: a1,
    /// `v̂_cv`.
    vc_hat_v: a1,
    /// Standard deviation of `M̂_v`.
    m_sd_v: a1,
    /// Standard deviation of `v̂_vv`.
    vv_sd_v: a1,
    /// Standard deviation of `v̂_cv`.
    vc_sd_v: a1,
    /// IEAOB_m's model acceleration.
    qdd_hat_m: a1,
    /// IEAOB_s's model acceleration.
    qdd_hat_s: a1,
    /// IEAOB_v's model acceleration.
    qdd_hat_v: a1,
    /// IEAOB_v's velocity estimate.
    qd_hat_v: a1,
    /// Virtual slave position.
    q_v: a1,
    /// Virtual slave velocity.
    qd_v: a1,
    /// Identified wall stiffness.
    ke_hat: a1,
    /// Identified contact position (NaN until identified).
    xc_hat: a1,
    /// Identified wall damping.
    be_hat: a1,
    /// 1 when the true slave is beyond the wall.
    contact,
    /// The master's safe state: 0 normal, 1 silence, 2 the slave hears nothing, 3 sensor
    /// lost, 4 the system's fault state (NaN in the record of a controller without a
    /// watchdog, whose run leaves the column out; its fault is in the run's events).
    safe_m: a1,
    /// The slave's safe state, coded as `safe_m`.
    safe_s: a1,
    /// The torque the master controller commanded (or the system in its fault state),
    /// before the device's own saturation, N·m.
    t_m_cmd,
    /// The torque commanded to the slave, N·m.
    t_s_cmd,
}

impl TickRecord {
    /// This record with the master controller's outputs: its estimates, the torques it
    /// composes, the VIM's, the delay estimate (the columns the simulated system and a
    /// master node log alike).
    pub(crate) fn with_master(self, mo: &MasterOutputs) -> Self {
        let v = &mo.vim;
        Self {
            q_m_hat: mo.q_hat,
            qd_m_hat: mo.qd_hat,
            t_h_hat: mo.t_h_hat,
            t_e_recv: mo.t_e_recv,
            t_ve: v.t_ve,
            t_ve_delayed: mo.t_ve_delayed,
            t_fb: mo.t_fb,
            t_sliding: mo.t_sliding,
            sigma: mo.sigma,
            tau_hat: mo.tau_hat,
            m_hat_m: mo.m_hat,
            vv_hat_m: mo.vv_hat,
            vc_hat_m: mo.vc_hat,
            m_sd_m: mo.param_sd[0],
            vv_sd_m: mo.param_sd[1],
            vc_sd_m: mo.param_sd[2],
            m_hat_v: v.m_hat,
            vv_hat_v: v.vv_hat,
            vc_hat_v: v.vc_hat,
            m_sd_v: v.param_sd[0],
            vv_sd_v: v.param_sd[1],
            vc_sd_v: v.param_sd[2],
            qdd_hat_m: mo.qdd_hat,
            qdd_hat_v: v.qdd_hat,
            qd_hat_v: v.qd_hat,
            q_v: v.q_v,
            qd_v: v.qd_v,
            ke_hat: v.ke_hat,
            xc_hat: v.xc_hat,
            be_hat: v.be_hat,
            ..self
        }
    }

    /// This record with the slave controller's outputs: its estimates and the master
    /// sample it holds (the columns the simulated system and a slave node log alike).
    pub(crate) fn with_slave(self, so: &SlaveOutputs) -> Self {
        Self {
            q_s_hat: so.q_hat,
            qd_s_hat: so.qd_hat,
            q_m_recv: so.q_ref,
            qd_m_recv: so.qd_ref,
            t_e_hat: so.t_e_hat,
            m_hat_s: so.m_hat,
            vv_hat_s: so.vv_hat,
            vc_hat_s: so.vc_hat,
            m_sd_s: so.param_sd[0],
            vv_sd_s: so.param_sd[1],
            vc_sd_s: so.param_sd[2],
            qdd_hat_s: so.qdd_hat,
            ..self
        }
    }
}

/// A run's signals, one column per [`TickRecord`] field, and its counters.
#[derive(Debug, Clone)]
pub struct RunLog {
    /// Column names: those of [`TickRecord::NAMES`] the controller has
    /// ([`TickRecord::recorded_by`]), in that order.
    pub names: Vec<&'static str>,
    /// One column per name, each of the run's length.
    pub columns: Vec<Vec<f64>>,
    /// Event counters: `(name, value)`.
    pub counters: Vec<(&'static str, f64)>,
    /// The tick and error that stopped the controllers, if any.
    pub fault: Option<(u64, Error)>,
    /// Safe-state entries and exits and the fault, in order.
    pub events: Vec<Event>,
    /// The run's scores, if they were asked for ([`RunOptions::scores`]).
    pub scores: Option<Scores>,
}

/// What a run keeps: its log, its scores, or both.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunOptions {
    /// Record the log's columns (`false`: [`RunLog::names`] and [`RunLog::columns`] are
    /// empty and the run's memory does not grow with its length).
    pub record: bool,
    /// Score the run as it goes ([`crate::sim::score`]) with these settings.
    pub scores: Option<ScoreSettings>,
}

impl RunOptions {
    /// The log and no scores: what [`simulate`] keeps.
    pub const RECORD: Self = Self {
        record: true,
        scores: None,
    };
}

impl Default for RunOptions {
    fn default() -> Self {
        Self::RECORD
    }
}

/// The system: plant, world, network and controllers.
pub struct System {
    dt: f64,
    ticks: u64,
    k: u64,
    master_dev: Device,
    slave_dev: Device,
    operator: Operator,
    /// The waypoint segment the operator's intent was last evaluated in
    /// ([`Intent::state_near`](crate::sim::world::Intent::state_near)).
    intent_hint: usize,
    wall: Wall,
    forward: Channel<ForwardPacket>,
    feedback: Channel<FeedbackPacket>,
    master: AnyMaster,
    slave: AnySlave,
    master_sensor: Sensor,
    slave_sensor: Sensor,
    /// The tick and error that stopped the controllers: from then on both devices are
    /// held (`AnyMaster::hold`, `AnySlave::hold`).
    fault: Option<(u64, Error)>,
    /// Tests only: the tick at which the controllers report a fault.
    #[cfg(test)]
    inject_fault_at: Option<u64>,
}

impl System {
    /// Build a system, validating every setting.
    pub fn new(s: &SystemSettings) -> Result<Self> {
        let ticks = run_ticks(s.dt, s.duration)?;
        s.operator.validate("operator")?;
        s.wall.validate("wall")?;
        let master_sensor = Sensor::new(&s.master_sensor, "master_sensor")?;
        let slave_sensor = Sensor::new(&s.slave_sensor, "slave_sensor")?;
        let sys = Self {
            dt: s.dt,
            ticks: ticks as u64,
            k: 0,
            master_dev: Device::new(
                s.master_device,
                Rng::new(s.seed, STREAM_MASTER_ENCODER),
                "master_device",
            )?,
            slave_dev: Device::new(
                s.slave_device,
                Rng::new(s.seed, STREAM_SLAVE_ENCODER),
                "slave_device",
            )?,
            operator: s.operator.clone(),
            intent_hint: 0,
            wall: s.wall,
            forward: Channel::new(
                &s.forward,
                s.dt,
                Rng::new(s.seed, STREAM_FORWARD),
                "forward",
            )?,
            feedback: Channel::new(
                &s.feedback,
                s.dt,
                Rng::new(s.seed, STREAM_FEEDBACK),
                "feedback",
            )?,
            master: AnyMaster::new(s.master.clone(), s.baseline.as_ref())?,
            slave: AnySlave::new(s.slave.clone(), s.baseline.as_ref())?,
            master_sensor,
            slave_sensor,
            fault: None,
            #[cfg(test)]
            inject_fault_at: None,
        };
        check_start(s)?;
        Ok(sys)
    }

    /// Number of ticks of the run.
    pub fn ticks(&self) -> u64 {
        self.ticks
    }

    /// One tick (see the module documentation). Allocates nothing. A controller's error
    /// does not fail the tick: the system goes to its fault state ([`System::fault`]) and
    /// runs in it from that tick on.
    pub fn tick(&mut self) -> Result<TickRecord> {
        let k = self.k;
        let t = k as f64 * self.dt;
        let (q_m, qd_m) = (self.master_dev.q(), self.master_dev.qd());
        let (q_s, qd_s) = (self.slave_dev.q(), self.slave_dev.qd());
        let y_m = self.master_sensor.read(t, self.master_dev.measure());
        let y_s = self.slave_sensor.read(t, self.slave_dev.measure());

        let fb_in = self.feedback.receive(k);
        let (t_m_cmd, t_s_cmd) = if self.fault.is_some() {
            (self.master.hold(y_m), self.slave.hold(y_s))
        } else {
            match self.controllers(k, y_m, y_s, fb_in.as_ref()) {
                Ok(tt) => tt,
                Err(e) => {
                    // Both devices are held from this very tick.
                    self.fault = Some((k, e));
                    (self.master.hold(y_m), self.slave.hold(y_s))
                }
            }
        };

        let hint = &mut self.intent_hint;
        let t_h = self.operator.torque_near(t, q_m, qd_m, hint);
        let t_e = self.wall.torque(q_s, qd_s);
        let op = &self.operator;
        let wall = &self.wall;
        // The first substep starts from (t, q, q̇), where the torques were just evaluated.
        let t_m = self
            .master_dev
            .step_from(t, self.dt, t_m_cmd, Some(t_h), |ts, q, qd| {
                op.torque_near(ts, q, qd, hint)
            });
        let t_s = self
            .slave_dev
            .step_from(t, self.dt, t_s_cmd, Some(-t_e), |_, q, qd| {
                -wall.torque(q, qd)
            });

        let nan_m = MasterOutputs::nan();
        let nan_s = SlaveOutputs::nan();
        let (mo, so) = if self.fault.is_some() {
            (&nan_m, &nan_s)
        } else {
            (self.master.outputs(), self.slave.outputs())
        };
        let held_fb = if self.fault.is_some() {
            None
        } else {
            self.master.held()
        };
        let rec = TickRecord {
            t,
            q_intent: self.operator.intent.position(t),
            q_m,
            qd_m,
            q_s,
            qd_s,
            q_m_meas: y_m,
            q_s_meas: y_s,
            t_h,
            t_e,
            t_m,
            t_s,
            t1_true: self.forward.last_true_delay(),
            t2_true: self.feedback.last_true_delay(),
            t1_eff: if self.fault.is_some() {
                None
            } else {
                self.slave.held()
            }
            .map_or(f64::NAN, |p| t - p.sent),
            t2_eff: held_fb.map_or(f64::NAN, |p| t - p.sent),
            rtt_eff: held_fb
                .and_then(|p| p.echo)
                .map_or(f64::NAN, |e| t - e.sent),
            contact: if self.wall.in_contact(q_s) { 1.0 } else { 0.0 },
            safe_m: if self.fault.is_some() { 4.0 } else { mo.safe },
            safe_s: if self.fault.is_some() { 4.0 } else { so.safe },
            t_m_cmd,
            t_s_cmd,
            ..TickRecord::nan()
        }
        .with_master(mo)
        .with_slave(so);
        self.k += 1;
        Ok(rec)
    }

    /// The controllers' tick: the master with the feedback packet `fb_in`, then the slave
    /// with the forward packet that arrives this tick.
    fn controllers(
        &mut self,
        k: u64,
        y_m: f64,
        y_s: f64,
        fb_in: Option<&FeedbackPacket>,
    ) -> Result<(f64, f64)> {
        #[cfg(test)]
        if self.inject_fault_at == Some(k) {
            return Err(Error::numerical("injected fault"));
        }
        let (t_m_cmd, fwd) = self.master.step(y_m, fb_in)?;
        self.forward.send(k, fwd);
        let fwd_in = self.forward.receive(k);
        let (t_s_cmd, fb) = self.slave.step(y_s, fwd_in.as_ref())?;
        self.feedback.send(k, fb);
        Ok((t_m_cmd, t_s_cmd))
    }

    /// The tick and error of the controller fault that put the system in its own safe
    /// state, if any.
    pub fn fault(&self) -> Option<&(u64, Error)> {
        self.fault.as_ref()
    }

    /// The slave controller.
    pub fn slave(&self) -> &AnySlave {
        &self.slave
    }

    /// The master controller.
    pub fn master(&self) -> &AnyMaster {
        &self.master
    }

    /// The counters so far (the observers' for A1 only), last `fault_tick`: the tick of
    /// the [`System::fault`], `-1` for none.
    pub fn counters(&self) -> Vec<(&'static str, f64)> {
        let mut out = vec![("ticks", self.k as f64)];
        if let (Some(m), Some(sl)) = (self.master.a1(), self.slave.a1()) {
            let d = m.delay_observer();
            out.extend([
                ("ieaob_m_skipped", m.observer().skipped() as f64),
                ("ieaob_m_detections", m.observer().detections() as f64),
                ("ieaob_s_skipped", sl.observer().skipped() as f64),
                ("ieaob_s_detections", sl.observer().detections() as f64),
                ("ieaob_v_skipped", m.vim().observer().skipped() as f64),
                ("vim_truncated", m.vim().truncated() as f64),
                ("vim_env_fitted", m.vim().environment().fitted() as f64),
                ("delay_skipped", d.skipped() as f64),
                ("delay_reacquisitions", d.reacquisitions() as f64),
                ("ieaob_m_recoveries", m.observer().recoveries() as f64),
                ("ieaob_s_recoveries", sl.observer().recoveries() as f64),
                ("ieaob_v_recoveries", m.vim().observer().recoveries() as f64),
                (
                    "ieaob_m_health_faults",
                    m.supervisor().health_faults() as f64,
                ),
                (
                    "ieaob_s_health_faults",
                    sl.supervisor().health_faults() as f64,
                ),
                ("ieaob_v_health_faults", m.vim().health_faults() as f64),
            ]);
            for (side, sup, rejected) in [
                ("master", m.supervisor(), m.rejected()),
                ("slave", sl.supervisor(), sl.rejected()),
            ] {
                let names: [&'static str; 8] = if side == "master" {
                    [
                        "master_non_finite",
                        "master_out_of_range",
                        "master_frozen",
                        "master_gated",
                        "master_reacquired",
                        "master_packets_rejected",
                        "master_safe_entries",
                        "master_safe_ticks",
                    ]
                } else {
                    [
                        "slave_non_finite",
                        "slave_out_of_range",
                        "slave_frozen",
                        "slave_gated",
                        "slave_reacquired",
                        "slave_packets_rejected",
                        "slave_safe_entries",
                        "slave_safe_ticks",
                    ]
                };
                let (g, w) = (sup.guard().counts(), sup.watchdog());
                let values = [
                    g.non_finite,
                    g.out_of_range,
                    g.frozen,
                    g.gated,
                    g.reacquired,
                    rejected,
                    w.entries(),
                    w.safe_ticks(),
                ];
                out.extend(names.into_iter().zip(values.map(|v| v as f64)));
            }
        } else {
            out.extend([
                ("master_packets_rejected", self.master.rejected() as f64),
                ("slave_packets_rejected", self.slave.rejected() as f64),
            ]);
        }
        out.extend([
            ("forward_sent", self.forward.sent() as f64),
            ("forward_lost", self.forward.lost() as f64),
            ("forward_duplicated", self.forward.duplicated() as f64),
            ("forward_delivered", self.forward.delivered() as f64),
            ("forward_stale", self.forward.stale() as f64),
            ("forward_outage_lost", self.forward.outage_lost() as f64),
            ("forward_corrupted", self.forward.corrupted() as f64),
            ("feedback_sent", self.feedback.sent() as f64),
            ("feedback_lost", self.feedback.lost() as f64),
            ("feedback_duplicated", self.feedback.duplicated() as f64),
            ("feedback_delivered", self.feedback.delivered() as f64),
            ("feedback_stale", self.feedback.stale() as f64),
            ("feedback_outage_lost", self.feedback.outage_lost() as f64),
            ("feedback_corrupted", self.feedback.corrupted() as f64),
            (
                "fault_tick",
                self.fault.as_ref().map_or(-1.0, |(k, _)| *k as f64),
            ),
        ]);
        out
    }
}

/// The ticks of a run of `duration` at the tick `dt`: both `> 0`, `round(duration / dt)`
/// between 1 and 10¹⁰ (errors name `"dt"`, `"duration"`).
pub fn run_ticks(dt: f64, duration: f64) -> Result<f64> {
    validate::positive("dt", dt)?;
    validate::positive("duration", duration)?;
    let ticks = (duration / dt).round();
    if !(1.0..=1e10).contains(&ticks) {
        return Err(Error::config(
            "duration",
            duration,
            "must hold between 1 and 1e10 ticks",
        ));
    }
    Ok(ticks)
}

/// The devices start inside the working range (`safety.q_limit`, where a joint braking at
/// full torque would stop), the slave not pressed into the wall harder than its motor can
/// push, the safe states' damping exceeds each device's negative viscous term, and the
/// integrator can resolve the wall and the operator (the devices' and the safety settings
/// validated first, by the parts built before).
fn check_start(s: &SystemSettings) -> Result<()> {
    let safety = &s.master.safety;
    for (name, d) in [
        ("master_device", &s.master_device),
        ("slave_device", &s.slave_device),
    ] {
        if safety.damping <= -d.v_v {
            return Err(Error::config(
                "safety.damping",
                safety.damping,
                format!("must be > -{name}.v_v = {}", -d.v_v),
            ));
        }
        let mut reach = d.q0.abs();
        if d.q0 * d.qd0 >= 0.0 {
            reach += d.qd0 * d.qd0 * d.m / (2.0 * d.torque_limit);
        }
        if reach > safety.q_limit {
            let (field, v) = if d.q0.abs() > safety.q_limit {
                ("q0", d.q0)
            } else {
                ("qd0", d.qd0)
            };
            return Err(Error::config(
                format!("{name}.{field}"),
                v,
                format!(
                    "the joint must start where it can stop inside safety.q_limit = {} \
                     (it would stop at {reach} rad)",
                    safety.q_limit
                ),
            ));
        }
    }
    resolvable(
        ("wall.k_e", s.wall.k_e),
        ("wall.b_e", s.wall.b_e),
        "slave_device",
        &s.slave_device,
        s.dt,
    )?;
    resolvable(
        ("operator.k_h", s.operator.k_h),
        ("operator.b_h", s.operator.b_h),
        "master_device",
        &s.master_device,
        s.dt,
    )?;
    let (d, w) = (&s.slave_device, &s.wall);
    let push = w.k_e * (d.q0 - w.position);
    if push > d.torque_limit {
        return Err(Error::config(
            "slave_device.q0",
            d.q0,
            format!(
                "the slave must not start pressed into the wall harder than its motor can \
                 push (k_e (q0 - position) = {push} N·m > torque_limit = {})",
                d.torque_limit
            ),
        ));
    }
    Ok(())
}

/// The devices' semi-implicit Euler over a substep `h = dt/substeps` resolves a spring `k`
/// and a damper `b` on the device's inertia `m` while `k h²/m ≤ 1` and `b h/m ≤ 1`
/// (stable up to 4 and 2): a stiffer world is not simulated but made up by the integrator.
fn resolvable(
    spring: (&str, f64),
    damper: (&str, f64),
    device: &str,
    d: &DeviceSettings,
    dt: f64,
) -> Result<()> {
    let h = dt / f64::from(d.substeps.max(1));
    for ((field, v), ratio, what) in [
        (spring, spring.1 * h * h / d.m, "k h²/m"),
        (damper, damper.1 * h / d.m, "b h/m"),
    ] {
        if ratio > 1.0 {
            return Err(Error::config(
                field,
                v,
                format!(
                    "too stiff for the simulation: {what} = {ratio} > 1 with h = dt / \
                     {device}.substeps and m = {device}.m; raise {device}.substeps"
                ),
            ));
        }
    }
    Ok(())
}

/// What a change of a safe-state code means.
pub(crate) fn safe_event(code: f64) -> &'static str {
    match code as i64 {
        0 => "resume",
        1 => "safe:silence",
        2 => "safe:peer_silent",
        3 => "safe:sensor",
        _ => "fault",
    }
}

/// Run a whole scenario. A fault mid-run does not fail the call: the system holds the
/// devices in its safe state from the faulty tick, the controllers' columns are NaN, and
/// [`RunLog::fault`] holds it. Every safe-state entry and exit is an [`Event`]. Invalid
/// settings are an error; so is a run whose log does not fit in memory
/// ([`simulate_with`]).
pub fn simulate(settings: &SystemSettings) -> Result<RunLog> {
    simulate_with(settings, &mut stop::never)
}

/// [`simulate`], asking `stop` every [`stop::STOP_EVERY`] ticks whether to stop: when it
/// says so, the run ends with [`Error::Interrupted`].
///
/// The log (one `f64` per column and tick) is reserved before the first tick, fallibly
/// ([`memory::columns`]): a run too long for memory is an [`Error::Config`] for
/// `"duration"` saying how many bytes it needed, not an abort of the process.
pub fn simulate_with(settings: &SystemSettings, stop: &mut dyn FnMut() -> bool) -> Result<RunLog> {
    run_with(settings, &RunOptions::RECORD, stop)
}

/// [`simulate_with`], keeping what `options` asks for: the log (reserved as there), the
/// scores ([`crate::sim::score::Scorer`], fed every tick; invalid score settings are an
/// [`Error::Config`] naming them), or both. Without the log, the run's memory is O(1) in
/// its length (but for the scorer's rings, `docs/metrics.md`).
pub fn run_with(
    settings: &SystemSettings,
    options: &RunOptions,
    stop: &mut dyn FnMut() -> bool,
) -> Result<RunLog> {
    let mut sys = System::new(settings)?;
    let n = sys.ticks();
    let a1 = sys.master().a1().is_some();
    let mut scorer = options
        .scores
        .map(|s| Scorer::new(settings, &s, a1))
        .transpose()?;
    let keep = if options.record {
        TickRecord::recorded_by(a1)
    } else {
        Vec::new()
    };
    let names: Vec<&'static str> = keep.iter().map(|&i| TickRecord::NAMES[i]).collect();
    let mut columns = memory::columns(names.len(), n).map_err(|bytes| {
        Error::config(
            "duration",
            settings.duration,
            format!(
                "the log of {n} ticks x {} columns needs {}, which is not available; \
                 shorten the run, or soak it (no log)",
                names.len(),
                memory::bytes_text(bytes)
            ),
        )
    })?;
    let mut events = Vec::new();
    let mut last = (0.0, 0.0);
    for k in 0..n {
        stop::check(stop, k)?;
        let rec = sys.tick()?;
        for (side, now, before) in [
            ("master", rec.safe_m, &mut last.0),
            ("slave", rec.safe_s, &mut last.1),
        ] {
            // A baseline has no watchdog (NaN): no events. An entry and an exit are
            // events; a change of reason while safe is not (the entry's reason stands),
            // but the system's fault state is.
            let changed = (now == 0.0) != (*before == 0.0) || (now == 4.0 && *before != 4.0);
            if now.is_finite() && changed {
                if now == 4.0 {
                    if side == "master" {
                        events.push(Event {
                            tick: k,
                            side: "system",
                            what: "fault",
                        });
                    }
                } else {
                    events.push(Event {
                        tick: k,
                        side,
                        what: safe_event(now),
                    });
                }
            }
            if now.is_finite() {
                *before = now;
            }
        }
        if let Some(sc) = scorer.as_mut() {
            sc.push(&rec, sys.fault().is_some());
        }
        if options.record {
            let values = rec.values();
            for (c, &i) in columns.iter_mut().zip(&keep) {
                c.push(values[i]);
            }
        }
    }
    Ok(RunLog {
        names,
        columns,
        counters: sys.counters(),
        fault: sys.fault().cloned(),
        events,
        scores: scorer.map(|s| s.finish()),
    })
}

/// Run many scenarios on `threads` threads (at least 1; the work is handed out one run at a
/// time, so uneven runs balance). The results are in the order of `settings`; each run's
/// error (its settings, its log not fitting in memory) is its own.
pub fn simulate_many(settings: &[SystemSettings], threads: usize) -> Vec<Result<RunLog>> {
    simulate_many_with(settings, threads, &mut stop::never)
}

/// [`simulate_many`], stoppable: the calling thread waits for the workers, calling `poll`
/// every [`stop::POLL_INTERVAL`]; once it says stop, every worker stops within
/// [`stop::STOP_EVERY`] ticks, and each run not finished by then is
/// [`Error::Interrupted`].
pub fn simulate_many_with(
    settings: &[SystemSettings],
    threads: usize,
    poll: &mut dyn FnMut() -> bool,
) -> Vec<Result<RunLog>> {
    run_many_with(settings, threads, &RunOptions::RECORD, poll)
}

/// [`simulate_many_with`], each run keeping what `options` asks for ([`run_with`]).
pub fn run_many_with(
    settings: &[SystemSettings],
    threads: usize,
    options: &RunOptions,
    poll: &mut dyn FnMut() -> bool,
) -> Vec<Result<RunLog>> {
    use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
    use std::sync::mpsc::{self, RecvTimeoutError};
    let next = AtomicUsize::new(0);
    let stopped = AtomicBool::new(false);
    let threads = threads.clamp(1, settings.len().max(1));
    let mut parts: Vec<Vec<(usize, Result<RunLog>)>> = std::thread::scope(|scope| {
        // Each worker says when it is done (its sender is dropped if it panics).
        let (done_tx, done_rx) = mpsc::channel::<()>();
        let handles: Vec<_> = (0..threads)
            .map(|_| {
                let done_tx = done_tx.clone();
                let (next, stopped) = (&next, &stopped);
                scope.spawn(move || {
                    let mut done = Vec::new();
                    let mut stop = || stopped.load(Ordering::Relaxed);
                    while !stopped.load(Ordering::Relaxed) {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        let Some(s) = settings.get(i) else {
                            break;
                        };
                        done.push((i, run_with(s, options, &mut stop)));
                    }
                    // The receiver outlives every worker: this cannot fail.
                    let _ = done_tx.send(());
                    done
                })
            })
            .collect();
        drop(done_tx);
        let mut running = handles.len();
        while running > 0 {
            match done_rx.recv_timeout(stop::POLL_INTERVAL) {
                Ok(()) => running -= 1,
                Err(RecvTimeoutError::Timeout) => {
                    if !stopped.load(Ordering::Relaxed) && poll() {
                        stopped.store(true, Ordering::Relaxed);
                    }
                }
                Err(RecvTimeoutError::Disconnected) => break,
            }
        }
        handles
            .into_iter()
            .map(|h| {
                h.join().unwrap_or_else(|_| {
                    vec![(usize::MAX, Err(Error::numerical("worker panicked")))]
                })
            })
            .collect()
    });
    let mut out: Vec<Option<Result<RunLog>>> = (0..settings.len()).map(|_| None).collect();
    for (i, r) in parts.drain(..).flatten() {
        if let Some(slot) = out.get_mut(i) {
            *slot = Some(r);
        }
    }
    let interrupted = stopped.load(Ordering::Relaxed);
    out.into_iter()
        .map(|r| {
            r.unwrap_or_else(|| {
                Err(if interrupted {
                    Error::Interrupted
                } else {
                    Error::numerical("a worker thread failed")
                })
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::scenarios::paper_tuned;

    #[test]
    fn the_first_substep_reuses_the_torques_of_the_tick_bit_for_bit() {
        // Each tick's devices against copies stepped as before, every substep's external
        // torque evaluated: free motion, the wall (from ~1.45 s), the holds after 18 s.
        let mut s = paper_tuned(3);
        s.duration = 1e6;
        let mut sys = System::new(&s).unwrap();
        for _ in 0..19_000 {
            let (mut m, mut sl, mut hint) = (
                sys.master_dev.clone(),
                sys.slave_dev.clone(),
                sys.intent_hint,
            );
            let t = sys.k as f64 * sys.dt;
            let rec = sys.tick().unwrap();
            let op = &sys.operator;
            let wall = &sys.wall;
            let t_m = m.step(t, sys.dt, rec.t_m_cmd, |ts, q, qd| {
                op.torque_near(ts, q, qd, &mut hint)
            });
            let t_s = sl.step(t, sys.dt, rec.t_s_cmd, |_, q, qd| -wall.torque(q, qd));
            for (a, b) in [
                (t_m, rec.t_m),
                (t_s, rec.t_s),
                (m.q(), sys.master_dev.q()),
                (m.qd(), sys.master_dev.qd()),
                (sl.q(), sys.slave_dev.q()),
                (sl.qd(), sys.slave_dev.qd()),
            ] {
                assert_eq!(a.to_bits(), b.to_bits(), "tick {}", sys.k);
            }
            assert_eq!(m.stuck(), sys.master_dev.stuck());
            assert_eq!(sl.stuck(), sys.slave_dev.stuck());
            assert_eq!(hint, sys.intent_hint);
        }
        assert!(sys.fault().is_none());
    }

    #[test]
    fn a_comparison_controller_records_only_the_columns_it_has() {
        use crate::scenario::{Controller, Scenario};
        let mut s = Scenario::paper_tuned(0);
        s.duration = 0.2;
        let a1 = simulate(&s.to_system().unwrap()).unwrap();
        assert_eq!(a1.names, TickRecord::NAMES);
        for c in [
            Controller::A2,
            Controller::A3,
            Controller::Wave,
            Controller::Tdpa,
        ] {
            s.controller = c;
            let log = simulate(&s.to_system().unwrap()).unwrap();
            assert_eq!((log.names.len(), log.columns.len()), (30, 30), "{c:?}");
            for (name, col) in log.names.iter().zip(&log.columns) {
                let i = TickRecord::NAMES.iter().position(|n| n == name).unwrap();
                assert_eq!(TickRecord::RECORDED[i], Recorded::Always, "{c:?} {name}");
                // Each column as long as the run: every tick recorded.
                assert_eq!(col.len(), a1.columns[i].len());
            }
            // What the comparison controllers have is never left out: their estimates,
            // references and torques.
            for name in [
                "q_m_hat", "t_h_hat", "t_e_hat", "q_m_recv", "t_fb", "t_m_cmd",
            ] {
                let i = log.names.iter().position(|n| *n == name).unwrap();
                assert!(log.columns[i].iter().any(|v| v.is_finite()), "{c:?} {name}");
            }
        }
    }

    #[test]
    fn a_controller_fault_holds_both_devices_in_the_systems_safe_state() {
        let mut s = paper_tuned(0);
        s.duration = 9.0;
        let mut sys = System::new(&s).unwrap();
        // In contact (the second push, 6.3–11 s) at 7 s.
        sys.inject_fault_at = Some(7000);
        let mut recs = Vec::new();
        for _ in 0..sys.ticks() {
            recs.push(sys.tick().unwrap());
        }
        assert_eq!(sys.fault().map(|f| f.0), Some(7000));
        let (before, after) = recs.split_at(7000);
        assert!(before
            .iter()
            .all(|r| r.safe_m == 0.0 && r.t_h_hat.is_finite()));
        let q_hold = after[0].q_s_meas;
        for r in after {
            assert_eq!((r.safe_m, r.safe_s), (4.0, 4.0));
            assert!(r.t_h_hat.is_nan() && r.t_e_hat.is_nan());
            assert!(r.t_m.is_finite() && r.t_s.is_finite());
            assert!(r.t_m.abs() <= 0.5 && r.t_s.abs() <= 0.5);
            // Held against the wall's push with the PD alone: within 30 mrad.
            assert!((r.q_s - q_hold).abs() < 0.03, "{} {}", r.q_s, q_hold);
        }
        // The master is damped: its torque opposes its measured motion.
        let moving: Vec<_> = after
            .windows(2)
            .filter(|w| w[1].q_m_meas != w[0].q_m_meas)
            .collect();
        assert!(!moving.is_empty());
        for w in &moving {
            let dq = w[1].q_m_meas - w[0].q_m_meas;
            assert!(w[1].t_m_cmd * dq < 0.0, "{} {dq}", w[1].t_m_cmd);
        }
        assert!(after.iter().all(|r| r.t_s_cmd.abs() <= 0.5));
        let log = {
            let mut s2 = s.clone();
            s2.duration = 0.01;
            simulate(&s2).unwrap()
        };
        assert!(log.fault.is_none() && log.events.is_empty());
    }

    #[test]
    fn a_run_too_long_for_memory_is_a_config_error() {
        // 10¹⁰ ticks (the most a run may hold) of 64 columns: 5.1 TB, once an abort.
        let mut s = paper_tuned(0);
        s.duration = 1e7;
        let bytes = TickRecord::NAMES.len() as u128 * 8 * 10_000_000_000;
        match simulate(&s) {
            Err(Error::Config { field, reason, .. }) => {
                assert_eq!(field, "duration");
                assert!(reason.contains(&format!("{bytes} bytes")), "{reason}");
            }
            other => panic!("expected a config error, got {:?}", other.map(|_| ())),
        }
        // In a batch, it is that run's error; the others run.
        s.duration = 1e7;
        let mut short = paper_tuned(1);
        short.duration = 0.05;
        let out = simulate_many(&[short.clone(), s, short], 2);
        assert!(out[0].is_ok() && out[2].is_ok());
        assert!(matches!(out[1], Err(Error::Config { ref field, .. }) if field == "duration"));
    }

    #[test]
    fn a_stop_hook_ends_the_run() {
        let mut s = paper_tuned(0);
        s.duration = 1.0;
        let mut asked = 0u64;
        let r = simulate_with(&s, &mut || {
            asked += 1;
            asked == 3
        });
        assert_eq!(r.map(|_| ()), Err(Error::Interrupted));
        assert_eq!(asked, 3);
        let mut never = stop::never;
        assert_eq!(
            simulate_with(&s, &mut never).map(|l| l.columns[0].len()),
            Ok(1000)
        );
    }

    #[test]
    fn a_stopped_batch_stops_every_worker() {
        // Runs far longer than the poll interval; the first poll stops them.
        let mut s = paper_tuned(0);
        s.duration = 600.0;
        let mut polls = 0;
        let out = simulate_many_with(&[s.clone(), s.clone(), s], 2, &mut || {
            polls += 1;
            true
        });
        assert_eq!(polls, 1);
        assert_eq!(out.len(), 3);
        assert!(out.iter().all(|r| matches!(r, Err(Error::Interrupted))));
    }
}
