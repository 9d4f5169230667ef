//! Any controller pair behind one per-tick interface: A1 (or direct force reflection) and
//! the comparison controllers of [`crate::control::baselines`], chosen at run time, each
//! behind the soft limits of [`crate::control::limits`], which watch the encoder readings
//! independently of the controller and stop it for good when its joint would leave the
//! working range; the stopped side is then held with `hold`.

use crate::control::baselines::cdob::{CdobMaster, CdobSettings, CdobSlave};
use crate::control::baselines::rbfnn::{RbfnnMaster, RbfnnSettings, RbfnnSlave};
use crate::control::baselines::tdpa::{TdpaMaster, TdpaSettings, TdpaSlave};
use crate::control::baselines::wave::{WaveMaster, WaveSettings, WaveSlave};
use crate::control::baselines::Common;
use crate::control::limits::{HoldKind, Limits, Stop};
use crate::control::link::{Controller, LinkEnd};
use crate::control::master::{Master, MasterOutputs, MasterSettings};
use crate::control::packet::{FeedbackPacket, ForwardPacket};
use crate::control::slave::{Slave, SlaveOutputs, SlaveSettings};
use crate::Result;

/// A comparison controller's settings (built once per run: the size of the largest,
/// A3's centres, does not matter).
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BaselineKind {
    /// A2, the communication disturbance observer.
    Cdob(CdobSettings),
    /// A3, the RBF neural network.
    Rbfnn(RbfnnSettings),
    /// Wave variables.
    Wave(WaveSettings),
    /// The time-domain passivity approach.
    Tdpa(TdpaSettings),
}

/// A comparison controller and what it shares with A1.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Baseline {
    /// Which, with its settings.
    pub kind: BaselineKind,
    /// Tick, gains, the model, the torque limits.
    pub common: Common,
}

macro_rules! dispatch {
    ($ty:ident, $self:expr, $c:ident => $body:expr) => {
        match $self {
            $ty::A1($c) => $body,
            $ty::Cdob($c) => $body,
            $ty::Rbfnn($c) => $body,
            $ty::Wave($c) => $body,
            $ty::Tdpa($c) => $body,
        }
    };
}

/// The master side of any controller, behind its soft limits.
#[derive(Debug, Clone)]
pub struct AnyMaster {
    ctl: MasterCtl,
    limits: Limits,
}

/// The master controller itself.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
enum MasterCtl {
    /// A1 or direct force reflection.
    A1(Master),
    /// A2.
    Cdob(CdobMaster),
    /// A3.
    Rbfnn(RbfnnMaster),
    /// Wave variables.
    Wave(WaveMaster),
    /// TDPA.
    Tdpa(TdpaMaster),
}

impl AnyMaster {
    /// A1's master from its settings, or the baseline's if `baseline` is given; the soft
    /// limits from A1's `safety`, model inertia (`ieaob.x0[2]`) and torque limit, which
    /// every controller shares.
    pub fn new(a1: MasterSettings, baseline: Option<&Baseline>) -> Result<Self> {
        // Checked after the controller, which names its own settings (the limits share
        // them).
        let limits = Limits::new(
            "master",
            HoldKind::Damp,
            &a1.safety,
            a1.ieaob.x0[2],
            a1.torque_limit,
            0.0,
            a1.ieaob.dt,
        )
        .map_err(|e| e.prefixed("master"));
        let ctl = match baseline {
            None => MasterCtl::A1(Master::new(a1)?),
            Some(b) => match &b.kind {
                BaselineKind::Cdob(s) => MasterCtl::Cdob(CdobMaster::new(s, &b.common)?),
                BaselineKind::Rbfnn(s) => MasterCtl::Rbfnn(RbfnnMaster::new(s, &b.common)?),
                BaselineKind::Wave(s) => MasterCtl::Wave(WaveMaster::new(s, &b.common)?),
                BaselineKind::Tdpa(s) => MasterCtl::Tdpa(TdpaMaster::new(s, &b.common)?),
            },
        };
        Ok(Self {
            ctl,
            limits: limits?,
        })
    }

    /// The torque that holds a stopped master from reading `y` (damping, the brake at
    /// the working range; [`crate::control::limits`]).
    pub fn hold(&mut self, y: f64) -> f64 {
        self.limits.stop_for_controller();
        self.limits.hold(y)
    }

    /// Why the side stopped, `None` while it runs.
    pub fn stopped(&self) -> Option<Stop> {
        self.limits.stopped()
    }

    /// The soft limits.
    pub fn limits(&self) -> &Limits {
        &self.limits
    }

    /// A1's master, if this is A1.
    pub fn a1(&self) -> Option<&Master> {
        match &self.ctl {
            MasterCtl::A1(m) => Some(m),
            _ => None,
        }
    }
}

impl Controller for AnyMaster {
    type Rx = FeedbackPacket;
    type Tx = ForwardPacket;
    type Outputs = MasterOutputs;

    /// One tick (see [`Master::step`]), behind the soft limits: once they stop the side
    /// (an [`crate::Error::Safety`]) or the controller fails, every later tick is an error too, and
    /// the device is to be held with [`AnyMaster::hold`].
    fn step(&mut self, y: f64, packet: Option<&FeedbackPacket>) -> Result<(f64, ForwardPacket)> {
        self.limits.check(y)?;
        let r = dispatch!(MasterCtl, &mut self.ctl, c => c.step(y, packet));
        if r.is_err() {
            self.limits.stop_for_controller();
        }
        r
    }

    fn link(&self) -> &LinkEnd<FeedbackPacket, MasterOutputs> {
        dispatch!(MasterCtl, &self.ctl, c => c.link())
    }
}

/// The slave side of any controller, behind its soft limits.
#[derive(Debug, Clone)]
pub struct AnySlave {
    ctl: SlaveCtl,
    limits: Limits,
}

/// The slave controller itself.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
enum SlaveCtl {
    /// A1's slave (also direct force reflection's).
    A1(Slave),
    /// A2.
    Cdob(CdobSlave),
    /// A3.
    Rbfnn(RbfnnSlave),
    /// Wave variables.
    Wave(WaveSlave),
    /// TDPA.
    Tdpa(TdpaSlave),
}

impl AnySlave {
    /// A1's slave from its settings, or the baseline's if `baseline` is given; the soft
    /// limits as [`AnyMaster::new`], the hold's position gain the slave's `K_p`.
    pub fn new(a1: SlaveSettings, baseline: Option<&Baseline>) -> Result<Self> {
        // Checked after the controller, which names its own settings (the limits share
        // them).
        let limits = Limits::new(
            "slave",
            HoldKind::Position,
            &a1.safety,
            a1.ieaob.x0[2],
            a1.torque_limit,
            a1.gains.k_p,
            a1.ieaob.dt,
        )
        .map_err(|e| e.prefixed("slave"));
        let ctl = match baseline {
            None => SlaveCtl::A1(Slave::new(a1)?),
            Some(b) => match &b.kind {
                BaselineKind::Cdob(s) => SlaveCtl::Cdob(CdobSlave::new(s, &b.common)?),
                BaselineKind::Rbfnn(s) => SlaveCtl::Rbfnn(RbfnnSlave::new(s, &b.common)?),
                BaselineKind::Wave(s) => SlaveCtl::Wave(WaveSlave::new(s, &b.common)?),
                BaselineKind::Tdpa(s) => SlaveCtl::Tdpa(TdpaSlave::new(s, &b.common)?),
            },
        };
        Ok(Self {
            ctl,
            limits: limits?,
        })
    }

    /// The torque that holds a stopped slave from reading `y` (its position at the stop,
    /// the brake at the working range; [`crate::control::limits`]).
    pub fn hold(&mut self, y: f64) -> f64 {
        self.limits.stop_for_controller();
        self.limits.hold(y)
    }

    /// Why the side stopped, `None` while it runs.
    pub fn stopped(&self) -> Option<Stop> {
        self.limits.stopped()
    }

    /// The soft limits.
    pub fn limits(&self) -> &Limits {
        &self.limits
    }

    /// A1's slave, if this is A1.
    pub fn a1(&self) -> Option<&Slave> {
        match &self.ctl {
            SlaveCtl::A1(s) => Some(s),
            _ => None,
        }
    }
}

impl Controller for AnySlave {
    type Rx = ForwardPacket;
    type Tx = FeedbackPacket;
    type Outputs = SlaveOutputs;

    /// One tick (see [`Slave::step`]), behind the soft limits (see [`AnyMaster::step`]).
    fn step(&mut self, y: f64, packet: Option<&ForwardPacket>) -> Result<(f64, FeedbackPacket)> {
        self.limits.check(y)?;
        let r = dispatch!(SlaveCtl, &mut self.ctl, c => c.step(y, packet));
        if r.is_err() {
            self.limits.stop_for_controller();
        }
        r
    }

    fn link(&self) -> &LinkEnd<ForwardPacket, SlaveOutputs> {
        dispatch!(SlaveCtl, &self.ctl, c => c.link())
    }
}
