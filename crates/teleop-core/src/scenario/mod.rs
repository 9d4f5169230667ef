//! One teleoperation experiment as the user states it: the one definition of every setting,
//! its default, and the named presets (`docs/architecture.md`).
//!
//! [`Scenario`] is the tree a scenario file holds (TOML, behind the `serde` feature:
//! `Scenario::from_toml`, `Scenario::to_toml`), the Python `teleop_asp.Scenario`
//! mirrors it field for field, and [`Scenario::to_system`] fans it out into the settings
//! the simulation and the controllers take ([`SystemSettings`]): the tick to every part
//! that needs it, the gains to both sides and the comparison controllers, each device's
//! torque limit to its controller, each side's model to its observer. One policy: an
//! unknown key is refused, a missing one takes the default, and the defaults are
//! [`Scenario::paper_tuned`]'s (`Scenario::default()` is it, but for its name).
//! [`Scenario::validate`] checks every value once, naming it by its dotted path
//! (`"wall.k_e"`, `"ieaob_s.q[5]"`).
//!
//! Parts the core already has a settings type for use it as it is ([`Gains`], [`Wall`],
//! [`VimSettings`], [`SafetySettings`], and the comparison controllers'); the others are
//! flat tables here ([`Device`], [`Intent`], [`Delay`], [`Loss`], [`Channel`], [`Smc`],
//! [`Observer`]) because the file states them flat (a `kind` and the settings of every
//! kind, the jump detector's settings beside the observer's). Covariances a file states by
//! their diagonals.

mod check;
#[cfg(feature = "serde")]
mod text;

use nalgebra::{SMatrix, SVector};

use crate::control::any::BaselineKind;
use crate::control::baselines::cdob::CdobSettings;
use crate::control::baselines::rbfnn::RbfnnSettings;
use crate::control::baselines::tdpa::TdpaSettings;
use crate::control::baselines::wave::WaveSettings;
use crate::control::master::{Master, MasterSettings, PredictorSettings};
use crate::control::safety::SafetySettings;
use crate::control::slave::{Slave, SlaveSettings};
use crate::control::smc::SmcSettings;
use crate::control::vim::VimSettings;
use crate::control::Gains;
use crate::estimation::delay_observer::DelayObserverSettings;
use crate::estimation::ieaob::{
    IeaobSettings, JumpSettings, Side, PHANTOM_X0_MASTER, PHANTOM_X0_SLAVE,
};
use crate::model::PhantomJoint1;
use crate::sim::channel::{ChannelSettings, DelayProcess, LossModel};
use crate::sim::device::DeviceSettings;
use crate::sim::system::{run_ticks, SensorFault, SensorFaultKind, System, SystemSettings};
use crate::sim::world::{self, Operator as WorldOperator, Wall};
use crate::{Error, Result};

/// Serde for a covariance a file states by its diagonal (a full matrix written loses its
/// off-diagonal terms).
#[cfg(feature = "serde")]
pub(crate) mod diagonal {
    use nalgebra::{DMatrix, DVector};
    use serde::{Deserialize, Deserializer, Serializer};

    /// The diagonal, as a list.
    pub fn serialize<S: Serializer>(m: &DMatrix<f64>, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(m.diagonal().iter())
    }

    /// A list, as the diagonal matrix.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<DMatrix<f64>, D::Error> {
        let v = Vec::<f64>::deserialize(d)?;
        Ok(DMatrix::from_diagonal(&DVector::from_vec(v)))
    }
}

/// Serde for an optional setting: `None` is `false` in a file (TOML has no null, and a
/// missing key takes the default, which need not be `None`).
#[cfg(feature = "serde")]
pub(crate) mod none_as_false {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    /// `None` as `false`, `Some(v)` as `v`.
    pub fn serialize<T: Serialize, S: Serializer>(v: &Option<T>, s: S) -> Result<S::Ok, S::Error> {
        match v {
            Some(v) => v.serialize(s),
            None => s.serialize_bool(false),
        }
    }

    /// `false` (or a missing key, where the default is `None`) as `None`.
    pub fn deserialize<'de, T: Deserialize<'de>, D: Deserializer<'de>>(
        d: D,
    ) -> Result<Option<T>, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Off<T> {
            Off(bool),
            On(T),
        }
        match Off::deserialize(d)? {
            Off::On(v) => Ok(Some(v)),
            Off::Off(false) => Ok(None),
            Off::Off(true) => Err(serde::de::Error::custom(
                "must be a value, or false for none",
            )),
        }
    }
}

/// Which controller pair runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "lowercase")
)]
pub enum Controller {
    /// The paper's scheme: ASP, IEAOB and the sliding term.
    #[default]
    A1,
    /// Direct force reflection (A1's master with the predictor off).
    Direct,
    /// A2, the communication disturbance observer.
    A2,
    /// A3, the RBF network.
    A3,
    /// Wave variables.
    Wave,
    /// The time-domain passivity approach.
    Tdpa,
}

/// A sensor fault a [`Device`] injects into its readings.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "lowercase")
)]
pub enum FaultKind {
    /// None.
    #[default]
    None,
    /// NaN.
    Nan,
    /// `+∞`.
    Inf,
    /// The last good reading, repeated.
    Frozen,
    /// The reading plus `fault_offset`.
    Offset,
}

/// One simulated 1-DOF Phantom joint (37) and the sensor fault it injects.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields)
)]
pub struct Device {
    /// Inertia, kg·m² (`> 0`).
    pub m: f64,
    /// Viscous friction, N·m·s/rad (finite; the paper prints a negative one).
    pub v_v: f64,
    /// Coulomb friction, N·m (`≥ 0`).
    pub v_c: f64,
    /// Integration substeps per tick (`1..=1000`).
    pub substeps: u32,
    /// Half-width of Karnopp's stick band, rad/s (`> 0`).
    pub stiction_velocity: f64,
    /// Encoder quantisation, rad (`≥ 0`).
    pub encoder_resolution: f64,
    /// Standard deviation of the reading's noise, rad (`≥ 0`).
    pub noise_sigma: f64,
    /// Motor saturation, N·m (`> 0`, may be infinite).
    pub torque_limit: f64,
    /// Initial position, rad.
    pub q0: f64,
    /// Initial velocity, rad/s.
    pub qd0: f64,
    /// The sensor fault injected during `[fault_start, fault_end)`.
    pub fault: FaultKind,
    /// Its start, s.
    pub fault_start: f64,
    /// Its end, s.
    pub fault_end: f64,
    /// The offset of an `offset` fault, rad.
    pub fault_offset: f64,
}

impl Default for Device {
    /// The Phantom joint of section IV.A ([`DeviceSettings::phantom`]), no fault.
    fn default() -> Self {
        let d = DeviceSettings::phantom();
        Self {
            m: d.m,
            v_v: d.v_v,
            v_c: d.v_c,
            substeps: d.substeps,
            stiction_velocity: d.stiction_velocity,
            encoder_resolution: d.encoder_resolution,
            noise_sigma: d.noise_sigma,
            torque_limit: d.torque_limit,
            q0: d.q0,
            qd0: d.qd0,
            fault: FaultKind::None,
            fault_start: 0.0,
            fault_end: 0.0,
            fault_offset: 0.0,
        }
    }
}

impl Device {
    /// The simulated device.
    pub fn settings(&self) -> DeviceSettings {
        DeviceSettings {
            m: self.m,
            v_v: self.v_v,
            v_c: self.v_c,
            substeps: self.substeps,
            stiction_velocity: self.stiction_velocity,
            encoder_resolution: self.encoder_resolution,
            noise_sigma: self.noise_sigma,
            torque_limit: self.torque_limit,
            q0: self.q0,
            qd0: self.qd0,
        }
    }

    /// The sensor faults it injects (none or one).
    pub fn faults(&self) -> Vec<SensorFault> {
        let kind = match self.fault {
            FaultKind::None => return Vec::new(),
            FaultKind::Nan => SensorFaultKind::Nan,
            FaultKind::Inf => SensorFaultKind::Infinite,
            FaultKind::Frozen => SensorFaultKind::Frozen,
            FaultKind::Offset => SensorFaultKind::Offset(self.fault_offset),
        };
        vec![SensorFault {
            start: self.fault_start,
            end: self.fault_end,
            kind,
        }]
    }
}

/// How the operator's intended motion is stated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "lowercase")
)]
pub enum IntentKind {
    /// Rest-to-rest moves through `(times, positions)`.
    #[default]
    Waypoints,
    /// `offset + amplitude · sin(2π t / period + phase)`.
    Sine,
    /// `positions` sampled every `trace_dt`.
    Trace,
}

/// The motion the operator intends (the settings of every kind; `kind` picks).
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields)
)]
pub struct Intent {
    /// Which.
    pub kind: IntentKind,
    /// Waypoint times, s.
    pub times: Vec<f64>,
    /// Waypoint positions, or the trace, rad.
    pub positions: Vec<f64>,
    /// Sine amplitude, rad.
    pub amplitude: f64,
    /// Sine period, s.
    pub period: f64,
    /// Sine phase, rad.
    pub phase: f64,
    /// Sine offset, rad.
    pub offset: f64,
    /// Sampling interval of the trace, s.
    pub trace_dt: f64,
}

impl Default for Intent {
    /// The motion of Fig. 4 ([`world::Intent::fig4`]).
    fn default() -> Self {
        let (times, positions) = match world::Intent::fig4() {
            world::Intent::Waypoints { times, positions } => (times, positions),
            _ => (Vec::new(), Vec::new()),
        };
        Self {
            kind: IntentKind::Waypoints,
            times,
            positions,
            amplitude: 0.45,
            period: 5.5,
            phase: 0.0,
            offset: 0.0,
            trace_dt: 1e-3,
        }
    }
}

impl Intent {
    fn settings(&self) -> world::Intent {
        match self.kind {
            IntentKind::Waypoints => world::Intent::Waypoints {
                times: self.times.clone(),
                positions: self.positions.clone(),
            },
            IntentKind::Sine => world::Intent::Sine {
                amplitude: self.amplitude,
                period: self.period,
                phase: self.phase,
                offset: self.offset,
            },
            IntentKind::Trace => world::Intent::Trace {
                dt: self.trace_dt,
                positions: self.positions.clone(),
            },
        }
    }
}

/// The operator: an impedance tracking the intended motion.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields)
)]
pub struct Operator {
    /// Stiffness, N·m/rad (`≥ 0`).
    pub k_h: f64,
    /// Damping, N·m·s/rad (`≥ 0`).
    pub b_h: f64,
    /// The intended motion.
    pub intent: Intent,
    /// When the hand lets go of the master, s (`≥ 0`): hands off from then on; `None`
    /// (`false` in a file): never.
    #[cfg_attr(feature = "serde", serde(default, with = "none_as_false"))]
    pub release_at: Option<f64>,
}

impl Default for Operator {
    /// `K_h = 0.5`, `B_h = 0.02` (DESIGN §5), the motion of Fig. 4, never released.
    fn default() -> Self {
        Self {
            k_h: 0.5,
            b_h: 0.02,
            intent: Intent::default(),
            release_at: None,
        }
    }
}

/// The delay process of one direction.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "snake_case")
)]
pub enum DelayKind {
    /// i.i.d. on `[low, high]`.
    #[default]
    Uniform,
    /// `value`.
    Constant,
    /// `delays[i]` from `times[i]` on.
    Piecewise,
    /// From `value`, reflected into `[low, high]`.
    RandomWalk,
    /// `trace[k]` for the packet sent at tick `k`.
    Trace,
    /// i.i.d. Pareto of tail index `alpha`, truncated to `[low, high]`.
    Pareto,
    /// A transport delay: the random walk from `value` smoothed with time constant
    /// `smoothing`; packets keep their order.
    Transport,
}

/// The delay of each packet of one direction (the settings of every kind; `kind` picks).
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields)
)]
pub struct Delay {
    /// Which.
    pub kind: DelayKind,
    /// Constant delay, or start of the random walk, s.
    pub value: f64,
    /// Lower bound, s.
    pub low: f64,
    /// Upper bound, s.
    pub high: f64,
    /// Switching times of the piecewise delay, s.
    pub times: Vec<f64>,
    /// Piecewise delays, s.
    pub delays: Vec<f64>,
    /// Intensity of the random walk, s/√s.
    pub sigma: f64,
    /// One delay per send tick, s.
    pub trace: Vec<f64>,
    /// Tail index of the Pareto delay.
    pub alpha: f64,
    /// Time constant of the transport delay's lag, s.
    pub smoothing: f64,
}

impl Default for Delay {
    /// Section IV.A: i.i.d. uniform on `[0.04, 0.2] s`.
    fn default() -> Self {
        Self {
            kind: DelayKind::Uniform,
            value: 0.1,
            low: 0.04,
            high: 0.2,
            times: vec![0.0],
            delays: vec![0.1],
            sigma: 0.01,
            trace: Vec::new(),
            alpha: 1.5,
            smoothing: 0.5,
        }
    }
}

/// The loss model of one direction.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "snake_case")
)]
pub enum LossKind {
    /// No loss.
    #[default]
    None,
    /// Each packet lost with probability `p`.
    Bernoulli,
    /// A two-state Markov chain.
    GilbertElliott,
}

/// Packet loss of one direction (the settings of every kind; `kind` picks).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields)
)]
pub struct Loss {
    /// Which.
    pub kind: LossKind,
    /// Bernoulli loss probability.
    pub p: f64,
    /// Gilbert–Elliott: good → bad per packet.
    pub p_good_to_bad: f64,
    /// Gilbert–Elliott: bad → good per packet.
    pub p_bad_to_good: f64,
    /// Gilbert–Elliott: loss in the good state.
    pub loss_good: f64,
    /// Gilbert–Elliott: loss in the bad state.
    pub loss_bad: f64,
}

impl Default for Loss {
    /// No loss.
    fn default() -> Self {
        Self {
            kind: LossKind::None,
            p: 0.0,
            p_good_to_bad: 0.0,
            p_bad_to_good: 1.0,
            loss_good: 0.0,
            loss_bad: 1.0,
        }
    }
}

/// One direction of the network.
#[derive(Debug, Clone, PartialEq, Default)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields)
)]
pub struct Channel {
    /// Delay of each packet.
    pub delay: Delay,
    /// Loss of packets.
    pub loss: Loss,
    /// Probability that a packet is delivered twice.
    pub duplicate: f64,
    /// Windows `[start, end]`, s, during which every packet sent is lost.
    pub outages: Vec<[f64; 2]>,
    /// Probability that a packet arrives with a damaged payload.
    pub corrupt: f64,
}

impl Channel {
    fn settings(&self) -> ChannelSettings {
        let d = &self.delay;
        let delay = match d.kind {
            DelayKind::Constant => DelayProcess::Constant { delay: d.value },
            DelayKind::Uniform => DelayProcess::Uniform {
                low: d.low,
                high: d.high,
            },
            DelayKind::Piecewise => DelayProcess::Piecewise {
                times: d.times.clone(),
                delays: d.delays.clone(),
            },
            DelayKind::RandomWalk => DelayProcess::RandomWalk {
                initial: d.value,
                sigma: d.sigma,
                low: d.low,
                high: d.high,
            },
            DelayKind::Trace => DelayProcess::Trace {
                delays: d.trace.clone(),
            },
            DelayKind::Pareto => DelayProcess::Pareto {
                low: d.low,
                high: d.high,
                alpha: d.alpha,
            },
            DelayKind::Transport => DelayProcess::Transport {
                initial: d.value,
                sigma: d.sigma,
                low: d.low,
                high: d.high,
                smoothing: d.smoothing,
            },
        };
        let l = &self.loss;
        let loss = match l.kind {
            LossKind::None => LossModel::None,
            LossKind::Bernoulli => LossModel::Bernoulli { p: l.p },
            LossKind::GilbertElliott => LossModel::GilbertElliott {
                p_good_to_bad: l.p_good_to_bad,
                p_bad_to_good: l.p_bad_to_good,
                loss_good: l.loss_good,
                loss_bad: l.loss_bad,
            },
        };
        ChannelSettings {
            delay,
            loss,
            duplicate: self.duplicate,
            outages: self.outages.iter().map(|w| (w[0], w[1])).collect(),
            corrupt: self.corrupt,
        }
    }
}

/// The sliding-mode term (36) and whether the master adds it.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields)
)]
pub struct Smc {
    /// Whether the master adds `T_sliding`.
    pub enabled: bool,
    /// Linear gain, 1/s.
    pub k_l: f64,
    /// Switching gain, N·m.
    pub k_s: f64,
    /// Boundary layer, N·m·s (0: the paper's `sgn`).
    pub phi: f64,
}

impl Default for Smc {
    /// `paper_tuned`'s: the printed gains, a boundary layer [`TUNED_PHI`].
    fn default() -> Self {
        Self {
            enabled: true,
            k_l: SmcSettings::PAPER.k_l,
            k_s: SmcSettings::PAPER.k_s,
            phi: TUNED_PHI,
        }
    }
}

/// Settings of one IEAOB (21), as a file states them: diagonals, the jump detector flat.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields)
)]
pub struct Observer {
    /// Initial estimate `[q, q̇, M, v_v, v_c, T_ext]`; `None`: the side's printed `X̂₀`.
    #[cfg_attr(feature = "serde", serde(default, with = "none_as_false"))]
    pub x0: Option<[f64; 6]>,
    /// Diagonal of the per-tick process noise.
    pub q: [f64; 6],
    /// Variance of the position measurement, rad².
    pub r: f64,
    /// Diagonal of the initial covariance.
    pub p0: [f64; 6],
    /// Width of the smooth sign of the friction model, rad/s.
    pub eps: f64,
    /// Whether the force-jump detector runs.
    pub detect: bool,
    /// Drift of its CUSUM.
    pub cusum_drift: f64,
    /// Its alarm threshold.
    pub cusum_threshold: f64,
    /// Variance added to `q` on a detection.
    pub jump_var_q: f64,
    /// Variance added to `q̇` on a detection.
    pub jump_var_qd: f64,
    /// Variance added to `T_ext` on a detection.
    pub jump_var_t: f64,
    /// Ticks after a detection without another.
    pub refractory: u32,
    /// Learn the parameters only while `|T̂_ext|` is below this, N·m; `None`: always.
    #[cfg_attr(feature = "serde", serde(default, with = "none_as_false"))]
    pub learn_gate: Option<f64>,
    /// The variance of `T_ext` while the parameters are held; `None`: `q[5]`.
    #[cfg_attr(feature = "serde", serde(default, with = "none_as_false"))]
    pub contact_q_t: Option<f64>,
}

impl Observer {
    /// The tuned settings of [`IeaobSettings::phantom`] (small parameter noise, the
    /// detector on), `x0` the side's.
    pub fn tuned() -> Self {
        let s = IeaobSettings::phantom(Side::Slave, 1e-3);
        let j = s.jump.unwrap_or_default();
        Self {
            x0: None,
            q: diagonal(&s.q),
            r: s.r[(0, 0)],
            p0: diagonal(&s.p0),
            eps: s.eps,
            detect: true,
            cusum_drift: j.drift,
            cusum_threshold: j.threshold,
            jump_var_q: j.var_q,
            jump_var_qd: j.var_qd,
            jump_var_t: j.var_t,
            refractory: j.refractory,
            learn_gate: None,
            contact_q_t: None,
        }
    }

    /// The settings printed in section IV.A, the jump detector off.
    pub fn paper() -> Self {
        let s = IeaobSettings::phantom_paper(Side::Slave, 1e-3);
        Self {
            q: diagonal(&s.q),
            r: s.r[(0, 0)],
            p0: diagonal(&s.p0),
            detect: false,
            ..Self::tuned()
        }
    }

    /// The core's settings for `side` at the tick `dt`.
    pub fn settings(&self, side: Side, dt: f64) -> IeaobSettings<1, 6> {
        let x0 = self.x0.unwrap_or(match side {
            Side::Master => PHANTOM_X0_MASTER,
            Side::Slave => PHANTOM_X0_SLAVE,
        });
        IeaobSettings {
            dt,
            x0: SVector::from(x0),
            q: SMatrix::from_diagonal(&SVector::from(self.q)),
            r: SMatrix::<f64, 1, 1>::new(self.r),
            p0: SMatrix::from_diagonal(&SVector::from(self.p0)),
            eps: self.eps,
            jump: self.detect.then_some(JumpSettings {
                drift: self.cusum_drift,
                threshold: self.cusum_threshold,
                var_q: self.jump_var_q,
                var_qd: self.jump_var_qd,
                var_t: self.jump_var_t,
                refractory: self.refractory,
            }),
            learn_gate: self.learn_gate,
            contact_q_t: self.contact_q_t,
        }
    }
}

fn diagonal(m: &SMatrix<f64, 6, 6>) -> [f64; 6] {
    core::array::from_fn(|i| m[(i, i)])
}

/// `paper_tuned`: the slave and VIM observers' per-tick variance of `T_e` (a wall spring
/// changes `T_e` with the joint's motion, which the default `10⁻¹²` cannot follow).
pub const TUNED_Q_T: f64 = 1e-10;
/// `paper_tuned`: the learning gate of the slave and VIM observers, N·m.
pub const TUNED_LEARN_GATE: f64 = 5e-3;
/// `paper_tuned`: the master observer's initial variance of its (known) parameters.
pub const TUNED_MASTER_P0_PARAMS: f64 = 1e-14;
/// `paper_tuned`: the sliding term's boundary layer, N·m·s.
pub const TUNED_PHI: f64 = 0.01;
/// `paper_tuned`: the delay observer's echo variance, rad² (the round trip jitters by
/// tens of ms from tick to tick).
pub const TUNED_DELAY_R: f64 = 1e-4;

/// `paper_tuned`: the observers' measurement variance, the encoder's `Δ²/12`, rad².
pub fn tuned_r() -> f64 {
    DeviceSettings::phantom().encoder_resolution.powi(2) / 12.0
}

/// The tuned observers of the master, the slave and the VIM (`paper_tuned`'s).
pub fn tuned_observers() -> [Observer; 3] {
    let base = Observer {
        r: tuned_r(),
        ..Observer::tuned()
    };
    let mut master = base;
    for v in &mut master.p0[2..5] {
        *v = TUNED_MASTER_P0_PARAMS;
    }
    let mut slave = base;
    slave.q[5] = TUNED_Q_T;
    slave.learn_gate = Some(TUNED_LEARN_GATE);
    [master, slave, slave]
}

/// Every setting of one teleoperation run (see the module documentation).
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields)
)]
pub struct Scenario {
    /// A label, also the directory `teleop-asp run` writes: a slug.
    pub name: String,
    /// Which controller pair runs.
    pub controller: Controller,
    /// Length of the run, s.
    pub duration: f64,
    /// Control tick, s.
    pub dt: f64,
    /// Seed of every random process.
    pub seed: u64,
    /// The master joint.
    pub master_device: Device,
    /// The slave joint.
    pub slave_device: Device,
    /// The operator.
    pub operator: Operator,
    /// The wall.
    pub wall: Wall,
    /// Master → slave.
    pub forward: Channel,
    /// Slave → master.
    pub feedback: Channel,
    /// Position and force gains (25).
    pub gains: Gains,
    /// The sliding-mode term (36).
    pub smc: Smc,
    /// The master's IEAOB.
    pub ieaob_m: Observer,
    /// The slave's IEAOB.
    pub ieaob_s: Observer,
    /// The VIM's IEAOB.
    pub ieaob_v: Observer,
    /// The round-trip delay observer (its `dt` is not its own: [`Scenario::to_system`]
    /// gives it the scenario's, and a file does not state it).
    pub delay_observer: DelayObserverSettings,
    /// The virtual internal model.
    pub vim: VimSettings,
    /// A1's Smith predictor: on or off, and where its round trip comes from.
    pub predictor: PredictorSettings,
    /// A2 (`controller = "a2"`).
    pub a2: CdobSettings,
    /// A3 (`controller = "a3"`).
    pub a3: RbfnnSettings,
    /// Wave variables (`controller = "wave"`).
    pub wave: WaveSettings,
    /// TDPA (`controller = "tdpa"`).
    pub tdpa: TdpaSettings,
    /// The guard, the watchdog and the soft limits.
    pub safety: SafetySettings,
}

impl Default for Scenario {
    /// [`Scenario::paper_tuned`] named `"custom"`.
    fn default() -> Self {
        Self {
            name: "custom".into(),
            ..Self::paper_tuned(0)
        }
    }
}

impl Scenario {
    /// The paper's experiment with the tuned observers (`docs/scenarios.md`).
    pub fn paper_tuned(seed: u64) -> Self {
        let [ieaob_m, ieaob_s, ieaob_v] = tuned_observers();
        Self {
            name: "paper_tuned".into(),
            controller: Controller::A1,
            duration: 18.0,
            dt: 1e-3,
            seed,
            master_device: Device::default(),
            slave_device: Device::default(),
            operator: Operator::default(),
            wall: Wall {
                position: 0.25,
                k_e: 1.0,
                b_e: 0.005,
            },
            forward: Channel::default(),
            feedback: Channel::default(),
            gains: Gains::PAPER,
            smc: Smc::default(),
            ieaob_m,
            ieaob_s,
            ieaob_v,
            delay_observer: DelayObserverSettings {
                r: TUNED_DELAY_R,
                ..DelayObserverSettings::new(2)
            },
            vim: VimSettings::default(),
            predictor: PredictorSettings::default(),
            a2: CdobSettings::paper(),
            a3: RbfnnSettings::paper(),
            wave: WaveSettings::paper(),
            tdpa: TdpaSettings::paper(),
            safety: SafetySettings::default(),
        }
    }

    /// Section IV.A as printed: the printed observers, delay observer and `sgn`.
    pub fn paper(seed: u64) -> Self {
        let o = Observer::paper();
        Self {
            name: "paper".into(),
            ieaob_m: o,
            ieaob_s: o,
            ieaob_v: o,
            delay_observer: DelayObserverSettings::paper(1e-3),
            smc: Smc {
                phi: 0.0,
                ..Smc::default()
            },
            ..Self::paper_tuned(seed)
        }
    }

    /// The named preset `name` (`"paper"`, `"paper_tuned"`) with `seed`.
    pub fn preset(name: &str, seed: u64) -> Result<Self> {
        match name {
            "paper" => Ok(Self::paper(seed)),
            "paper_tuned" => Ok(Self::paper_tuned(seed)),
            _ => Err(Error::config(
                "name",
                name,
                "must be 'paper' or 'paper_tuned'",
            )),
        }
    }

    /// The settings of the simulation and the controllers (see the module
    /// documentation), with the comparison controller's settings checked (errors name
    /// `"a2.g_d"` and so on; the rest is checked where it is used, [`Scenario::validate`]).
    pub fn to_system(&self) -> Result<SystemSettings> {
        match self.controller {
            Controller::A1 | Controller::Direct => {}
            Controller::A2 => self.a2.validate("a2")?,
            Controller::A3 => self.a3.validate("a3")?,
            Controller::Wave => self.wave.validate_for("wave", self.dt)?,
            Controller::Tdpa => self.tdpa.validate_for("tdpa", self.dt)?,
        }
        Ok(self.system())
    }

    /// [`Scenario::to_system`] without its checks (for the presets, which hold).
    pub fn system(&self) -> SystemSettings {
        let dt = self.dt;
        let asp = self.controller != Controller::Direct;
        let smc = (asp && self.smc.enabled).then_some(SmcSettings {
            k_l: self.smc.k_l,
            k_s: self.smc.k_s,
            phi: self.smc.phi,
        });
        let master = MasterSettings {
            gains: self.gains,
            ieaob: self.ieaob_m.settings(Side::Master, dt),
            ieaob_v: self.ieaob_v.settings(Side::Slave, dt),
            delay: DelayObserverSettings {
                dt,
                ..self.delay_observer.clone()
            },
            vim: self.vim,
            smc,
            asp,
            predictor: self.predictor,
            m_min: PhantomJoint1::DEFAULT_M_MIN,
            torque_limit: self.master_device.torque_limit,
            safety: self.safety,
        };
        let slave = SlaveSettings {
            gains: self.gains,
            ieaob: self.ieaob_s.settings(Side::Slave, dt),
            m_min: PhantomJoint1::DEFAULT_M_MIN,
            torque_limit: self.slave_device.torque_limit,
            safety: self.safety,
        };
        let s = SystemSettings {
            dt,
            duration: self.duration,
            seed: self.seed,
            master_device: self.master_device.settings(),
            slave_device: self.slave_device.settings(),
            operator: WorldOperator {
                k_h: self.operator.k_h,
                b_h: self.operator.b_h,
                intent: self.operator.intent.settings(),
                release_at: self.operator.release_at,
            },
            wall: self.wall,
            forward: self.forward.settings(),
            feedback: self.feedback.settings(),
            master,
            slave,
            baseline: None,
            master_sensor: self.master_device.faults(),
            slave_sensor: self.slave_device.faults(),
        };
        let kind = match self.controller {
            Controller::A1 | Controller::Direct => return s,
            Controller::A2 => BaselineKind::Cdob(self.a2),
            Controller::A3 => BaselineKind::Rbfnn(self.a3),
            Controller::Wave => BaselineKind::Wave(self.wave),
            Controller::Tdpa => BaselineKind::Tdpa(self.tdpa),
        };
        crate::sim::scenarios::with_baseline(s, kind)
    }

    /// Check every setting, each table whole (a bad value is refused whether its kind or
    /// its controller is in use or not): the error names the first invalid one by its
    /// dotted path and says why. The scenario's own tables are checked here, the rest by
    /// the parts they fan out to: A1's master and slave (built, whichever controller runs),
    /// and the system (built and dropped: the devices, the world, the channels, where the
    /// devices start).
    pub fn validate(&self) -> Result<()> {
        check::name(&self.name)?;
        run_ticks(self.dt, self.duration)?;
        self.master_device.check("master_device")?;
        self.slave_device.check("slave_device")?;
        self.operator.intent.check("operator.intent")?;
        self.forward.check("forward")?;
        self.feedback.check("feedback")?;
        check::delay_observer(&self.delay_observer, "delay_observer")?;
        SmcSettings {
            k_l: self.smc.k_l,
            k_s: self.smc.k_s,
            phi: self.smc.phi,
        }
        .validate("smc")?;
        self.a2.validate("a2")?;
        self.a3.validate("a3")?;
        self.wave.validate_for("wave", self.dt)?;
        self.tdpa.validate_for("tdpa", self.dt)?;
        let s = self.system();
        Master::new(s.master.clone())?;
        Slave::new(s.slave.clone())?;
        System::new(&s).map(drop)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_presets_are_valid_and_checked_fan_out_is_the_unchecked_one() {
        for s in [
            Scenario::paper(7),
            Scenario::paper_tuned(7),
            Scenario::default(),
        ] {
            s.validate().unwrap();
            let (a, b) = (s.to_system().unwrap(), s.system());
            assert_eq!(format!("{a:?}"), format!("{b:?}"));
        }
        assert_eq!(Scenario::default().name, "custom");
        assert_eq!(
            Scenario {
                name: "paper_tuned".into(),
                ..Scenario::default()
            },
            Scenario::paper_tuned(0)
        );
        // A comparison controller's settings are checked, named as in the file.
        let mut s = Scenario::paper_tuned(0);
        s.controller = Controller::A2;
        s.a2.g_d = -1.0;
        assert!(matches!(s.to_system(), Err(Error::Config { ref field, .. }) if field == "a2.g_d"));
    }
}
