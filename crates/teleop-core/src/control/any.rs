//! Any controller pair behind one per-tick interface: A1 (or direct force reflection) and
//! the comparison controllers of [`crate::control::baselines`], chosen at run time.

use crate::control::baselines::cdob::{CdobMaster, CdobSettings, CdobSlave};
use crate::control::baselines::rbfnn::{RbfnnMaster, RbfnnSettings, RbfnnSlave};
use crate::control::baselines::tdpa::{TdpaMaster, TdpaSettings, TdpaSlave};
use crate::control::baselines::wave::{WaveMaster, WaveSettings, WaveSlave};
use crate::control::baselines::Common;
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
    ($self:expr, $c:ident => $body:expr) => {
        match $self {
            Self::A1($c) => $body,
            Self::Cdob($c) => $body,
            Self::Rbfnn($c) => $body,
            Self::Wave($c) => $body,
            Self::Tdpa($c) => $body,
        }
    };
}

/// The master side of any controller.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
pub enum AnyMaster {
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
    /// A1's master from its settings, or the baseline's if `baseline` is given.
    pub fn new(a1: MasterSettings, baseline: Option<&Baseline>) -> Result<Self> {
        Ok(match baseline {
            None => Self::A1(Master::new(a1)?),
            Some(b) => match &b.kind {
                BaselineKind::Cdob(s) => Self::Cdob(CdobMaster::new(s, &b.common)?),
                BaselineKind::Rbfnn(s) => Self::Rbfnn(RbfnnMaster::new(s, &b.common)?),
                BaselineKind::Wave(s) => Self::Wave(WaveMaster::new(s, &b.common)?),
                BaselineKind::Tdpa(s) => Self::Tdpa(TdpaMaster::new(s, &b.common)?),
            },
        })
    }

    /// One tick (see [`Master::step`]).
    pub fn step(
        &mut self,
        y: f64,
        packet: Option<&FeedbackPacket>,
    ) -> Result<(f64, ForwardPacket)> {
        dispatch!(self, c => c.step(y, packet))
    }

    /// This tick's outputs (NaN where the controller has no such value).
    pub fn outputs(&self) -> &MasterOutputs {
        dispatch!(self, c => c.outputs())
    }

    /// The freshest slave packet held.
    pub fn held(&self) -> Option<&FeedbackPacket> {
        dispatch!(self, c => c.held())
    }

    /// Ticks done.
    pub fn tick(&self) -> u64 {
        dispatch!(self, c => c.tick())
    }

    /// Packets dropped as implausible.
    pub fn rejected(&self) -> u64 {
        dispatch!(self, c => c.rejected())
    }

    /// A1's master, if this is A1.
    pub fn a1(&self) -> Option<&Master> {
        match self {
            Self::A1(m) => Some(m),
            _ => None,
        }
    }
}

/// The slave side of any controller.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
pub enum AnySlave {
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
    /// A1's slave from its settings, or the baseline's if `baseline` is given.
    pub fn new(a1: SlaveSettings, baseline: Option<&Baseline>) -> Result<Self> {
        Ok(match baseline {
            None => Self::A1(Slave::new(a1)?),
            Some(b) => match &b.kind {
                BaselineKind::Cdob(s) => Self::Cdob(CdobSlave::new(s, &b.common)?),
                BaselineKind::Rbfnn(s) => Self::Rbfnn(RbfnnSlave::new(s, &b.common)?),
                BaselineKind::Wave(s) => Self::Wave(WaveSlave::new(s, &b.common)?),
                BaselineKind::Tdpa(s) => Self::Tdpa(TdpaSlave::new(s, &b.common)?),
            },
        })
    }

    /// One tick (see [`Slave::step`]).
    pub fn step(
        &mut self,
        y: f64,
        packet: Option<&ForwardPacket>,
    ) -> Result<(f64, FeedbackPacket)> {
        dispatch!(self, c => c.step(y, packet))
    }

    /// This tick's outputs (NaN where the controller has no such value).
    pub fn outputs(&self) -> &SlaveOutputs {
        dispatch!(self, c => c.outputs())
    }

    /// The freshest master packet held.
    pub fn held(&self) -> Option<&ForwardPacket> {
        dispatch!(self, c => c.held())
    }

    /// Ticks done.
    pub fn tick(&self) -> u64 {
        dispatch!(self, c => c.tick())
    }

    /// Packets dropped as implausible.
    pub fn rejected(&self) -> u64 {
        dispatch!(self, c => c.rejected())
    }

    /// A1's slave, if this is A1.
    pub fn a1(&self) -> Option<&Slave> {
        match self {
            Self::A1(s) => Some(s),
            _ => None,
        }
    }
}
