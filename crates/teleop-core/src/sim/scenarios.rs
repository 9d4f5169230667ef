//! The paper's experiment (section IV.A, DESIGN §5) as [`SystemSettings`], for Rust users,
//! tests and benchmarks. The same values as `teleop_asp.scenarios.paper()` and
//! `paper_tuned()` (a Python test checks that both give the same run).

use nalgebra::{SMatrix, SVector};

use crate::control::any::{Baseline, BaselineKind};
use crate::control::baselines::Common;
use crate::control::master::MasterSettings;
use crate::control::safety::SafetySettings;
use crate::control::slave::SlaveSettings;
use crate::control::smc::SmcSettings;
use crate::control::vim::VimSettings;
use crate::control::Gains;
use crate::estimation::delay_observer::DelayObserverSettings;
use crate::estimation::ieaob::{IeaobSettings, Side};
use crate::model::PhantomJoint1;
use crate::sim::channel::ChannelSettings;
use crate::sim::device::DeviceSettings;
use crate::sim::system::SystemSettings;
use crate::sim::world::{Intent, Operator, Wall};

/// Tick of the experiment, s.
pub const DT: f64 = 1e-3;
/// Length of the experiment, s.
pub const DURATION: f64 = 18.0;
/// The operator's stiffness, N·m/rad (DESIGN §5; `docs/scenarios.md`).
pub const K_H: f64 = 0.5;
/// The operator's damping, N·m·s/rad.
pub const B_H: f64 = 0.02;
/// The wall's position, rad (section IV.A).
pub const WALL_POSITION: f64 = 0.25;
/// The wall's stiffness, N·m/rad.
pub const K_E: f64 = 1.0;
/// The wall's damping, N·m·s/rad.
pub const B_E: f64 = 0.005;
/// `paper_tuned`: the slave and VIM observers' per-tick variance of `T_e`.
pub const TUNED_Q_T: f64 = 1e-10;
/// `paper_tuned`: the learning gate of the slave and VIM observers, N·m.
pub const TUNED_LEARN_GATE: f64 = 5e-3;
/// `paper_tuned`: the master observer's initial variance of its (known) parameters.
pub const TUNED_MASTER_P0_PARAMS: f64 = 1e-14;
/// `paper_tuned`: the sliding term's boundary layer, N·m·s.
pub const TUNED_PHI: f64 = 0.01;
/// `paper_tuned`: the delay observer's echo variance, rad² (the paper's `R_t`): the
/// effective round trip jitters by tens of ms from tick to tick.
pub const TUNED_DELAY_R: f64 = 1e-4;

/// `paper_tuned`: the observers' measurement variance, that of the encoder's uniform
/// quantisation `Δ²/12`, rad².
pub fn tuned_r() -> f64 {
    DeviceSettings::phantom().encoder_resolution.powi(2) / 12.0
}

fn base(seed: u64, master: MasterSettings, slave: SlaveSettings) -> SystemSettings {
    SystemSettings {
        dt: DT,
        duration: DURATION,
        seed,
        master_device: DeviceSettings::phantom(),
        slave_device: DeviceSettings::phantom(),
        operator: Operator {
            k_h: K_H,
            b_h: B_H,
            intent: Intent::fig4(),
        },
        wall: Wall {
            position: WALL_POSITION,
            k_e: K_E,
            b_e: B_E,
        },
        forward: ChannelSettings::paper(),
        feedback: ChannelSettings::paper(),
        master,
        slave,
        baseline: None,
        master_sensor: Vec::new(),
        slave_sensor: Vec::new(),
    }
}

/// Section IV.A as printed: the printed `Q`, `R`, `P₀`, `X̂₀` of all three observers (no
/// jump detector, no learning gate), the printed delay observer, `K_l = K_s = 1.2` with
/// `sgn`, the printed gains.
pub fn paper(seed: u64) -> SystemSettings {
    let torque_limit = DeviceSettings::phantom().torque_limit;
    let master = MasterSettings {
        gains: Gains::PAPER,
        ieaob: IeaobSettings::phantom_paper(Side::Master, DT),
        ieaob_v: IeaobSettings::phantom_paper(Side::Slave, DT),
        delay: DelayObserverSettings::paper(DT),
        vim: VimSettings::default(),
        smc: Some(SmcSettings::PAPER),
        asp: true,
        m_min: PhantomJoint1::DEFAULT_M_MIN,
        torque_limit,
        safety: SafetySettings::default(),
    };
    let slave = SlaveSettings {
        gains: Gains::PAPER,
        ieaob: IeaobSettings::phantom_paper(Side::Slave, DT),
        m_min: PhantomJoint1::DEFAULT_M_MIN,
        torque_limit,
        safety: SafetySettings::default(),
    };
    base(seed, master, slave)
}

/// The slave and VIM observers of `paper_tuned`: the tuned defaults with `Q_T` and the
/// learning gate of this experiment.
pub fn tuned_slave_observer() -> IeaobSettings<1, 6> {
    let mut s = IeaobSettings::phantom(Side::Slave, DT);
    s.r[(0, 0)] = tuned_r();
    s.q[(5, 5)] = TUNED_Q_T;
    s.learn_gate = Some(TUNED_LEARN_GATE);
    s
}

/// The master observer of `paper_tuned`: the tuned defaults, its parameters known
/// (section IV.A: no parameter variation on the master), so their initial variance tiny.
pub fn tuned_master_observer() -> IeaobSettings<1, 6> {
    let mut s = IeaobSettings::phantom(Side::Master, DT);
    s.r[(0, 0)] = tuned_r();
    let mut d: SVector<f64, 6> = s.p0.diagonal();
    for v in d.iter_mut().take(5).skip(2) {
        *v = TUNED_MASTER_P0_PARAMS;
    }
    s.p0 = SMatrix::from_diagonal(&d);
    s
}

/// The experiment with the tuned observers (`docs/scenarios.md` says why each value):
/// the same plant, operator, wall and channel as [`paper`].
pub fn paper_tuned(seed: u64) -> SystemSettings {
    let torque_limit = DeviceSettings::phantom().torque_limit;
    let master = MasterSettings {
        gains: Gains::PAPER,
        ieaob: tuned_master_observer(),
        ieaob_v: tuned_slave_observer(),
        delay: DelayObserverSettings {
            r: TUNED_DELAY_R,
            ..DelayObserverSettings::new(2)
        },
        vim: VimSettings::default(),
        smc: Some(SmcSettings {
            phi: TUNED_PHI,
            ..SmcSettings::PAPER
        }),
        asp: true,
        m_min: PhantomJoint1::DEFAULT_M_MIN,
        torque_limit,
        safety: SafetySettings::default(),
    };
    let slave = SlaveSettings {
        gains: Gains::PAPER,
        ieaob: tuned_slave_observer(),
        m_min: PhantomJoint1::DEFAULT_M_MIN,
        torque_limit,
        safety: SafetySettings::default(),
    };
    base(seed, master, slave)
}

/// `settings` with direct force reflection in place of the predictor (and no sliding
/// term): the reference every delay-compensating scheme must beat.
pub fn direct(mut settings: SystemSettings) -> SystemSettings {
    settings.master.asp = false;
    settings.master.smc = None;
    settings
}

/// `settings` with the comparison controller `kind` in place of A1 on the same plant,
/// world, network and seed; what it shares with A1 (tick, gains, the model, which is the
/// slave's 20 % low, the torque limits) is taken from `settings`.
pub fn with_baseline(mut settings: SystemSettings, kind: BaselineKind) -> SystemSettings {
    let m = &settings.master.ieaob.x0;
    let s = &settings.slave.ieaob.x0;
    settings.baseline = Some(Baseline {
        kind,
        common: Common {
            dt: settings.dt,
            gains: settings.slave.gains,
            master_inertia: m[2],
            master_vv: m[3],
            master_vc: m[4],
            slave_inertia: s[2],
            slave_vv: s[3],
            slave_vc: s[4],
            master_torque_limit: settings.master.torque_limit,
            slave_torque_limit: settings.slave.torque_limit,
        },
    });
    settings
}
