//! Any controller pair behind one per-tick interface: A1 (or direct force reflection) and
//! the comparison controllers of [`crate::control::baselines`], chosen at run time, each
//! behind the soft limits of [`crate::control::limits`], which watch the encoder readings
//! independently of the controller and stop it for good when its joint would leave the
//! working range; the stopped side is then held with [`Limited::hold`].

use crate::control::baselines::cdob::{CdobMaster, CdobSettings, CdobSlave};
use crate::control::baselines::rbfnn::{RbfnnMaster, RbfnnSettings, RbfnnSlave};
use crate::control::baselines::tdpa::{TdpaMaster, TdpaSettings, TdpaSlave};
use crate::control::baselines::wave::{WaveMaster, WaveSettings, WaveSlave};
use crate::control::baselines::Common;
use crate::control::limits::{HoldKind, Limits, Stop};
use crate::control::link::{Controller, LinkEnd, MasterSide, Side, SlaveSide};
use crate::control::master::{Master, MasterSettings};
use crate::control::slave::{Slave, SlaveSettings};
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

/// One side's controller behind its soft limits: [`AnyMaster`] or [`AnySlave`].
#[derive(Debug, Clone)]
pub struct Limited<C> {
    ctl: C,
    limits: Limits,
}

impl<C> Limited<C> {
    /// `ctl` behind `limits` (errors of the limits prefixed with `side`): the
    /// controller's own error first, since it names the settings the limits share.
    fn guard(ctl: Result<C>, limits: Result<Limits>, side: &str) -> Result<Self> {
        let ctl = ctl?;
        Ok(Self {
            ctl,
            limits: limits.map_err(|e| e.prefixed(side))?,
        })
    }

    /// The torque that holds the stopped side from reading `y` (the master damped, the
    /// slave at its position at the stop, either braking at the working range;
    /// [`crate::control::limits`]).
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

    /// The controller itself.
    pub fn controller(&self) -> &C {
        &self.ctl
    }
}

impl<S: Side, C: Controller<S>> Controller<S> for Limited<C> {
    /// One tick of the controller (see [`Master::step`], [`Slave::step`]), behind the
    /// soft limits: once they stop the side (an [`crate::Error::Safety`]) or the
    /// controller fails, every later tick is an error too, and the device is to be held
    /// with [`Limited::hold`].
    fn step(&mut self, y: f64, packet: Option<&S::Rx>) -> Result<(f64, S::Tx)> {
        self.limits.check(y)?;
        let r = self.ctl.step(y, packet);
        if r.is_err() {
            self.limits.stop_for_controller();
        }
        r
    }

    fn link(&self) -> &LinkEnd<S> {
        self.ctl.link()
    }

    fn link_mut(&mut self) -> &mut LinkEnd<S> {
        self.ctl.link_mut()
    }

    fn new_session(&mut self) {
        self.ctl.new_session();
    }
}

/// One side's choice of controller: an enum of A1's and each baseline's (the variants
/// named as in [`BaselineKind`]), built from A1's settings or the baseline's, dispatching
/// [`Controller`] to the one it holds.
macro_rules! side {
    (
        $(#[$doc:meta])* $name:ident: $side:ty;
        $(#[$a1doc:meta])* A1($a1:ty, $a1s:ty);
        $($(#[$vdoc:meta])* $v:ident($ty:ty);)*
    ) => {
        $(#[$doc])*
        #[allow(clippy::large_enum_variant)]
        #[derive(Debug, Clone)]
        pub enum $name {
            $(#[$a1doc])*
            A1($a1),
            $($(#[$vdoc])* $v($ty),)*
        }

        impl $name {
            /// A1's controller from `a1`, or the baseline's if `baseline` is given.
            fn new(a1: $a1s, baseline: Option<&Baseline>) -> Result<Self> {
                Ok(match baseline {
                    None => Self::A1(<$a1>::new(a1)?),
                    Some(b) => match &b.kind {
                        $(BaselineKind::$v(s) => Self::$v(<$ty>::new(s, &b.common)?),)*
                    },
                })
            }
        }

        impl Controller<$side> for $name {
            fn step(
                &mut self,
                y: f64,
                packet: Option<&<$side as Side>::Rx>,
            ) -> Result<(f64, <$side as Side>::Tx)> {
                match self {
                    Self::A1(c) => c.step(y, packet),
                    $(Self::$v(c) => c.step(y, packet),)*
                }
            }

            fn link(&self) -> &LinkEnd<$side> {
                match self {
                    Self::A1(c) => c.link(),
                    $(Self::$v(c) => c.link(),)*
                }
            }

            fn link_mut(&mut self) -> &mut LinkEnd<$side> {
                match self {
                    Self::A1(c) => c.link_mut(),
                    $(Self::$v(c) => c.link_mut(),)*
                }
            }

            fn new_session(&mut self) {
                match self {
                    Self::A1(c) => c.new_session(),
                    $(Self::$v(c) => c.new_session(),)*
                }
            }
        }

        impl Limited<$name> {
            /// A1's controller, if this is A1.
            pub fn a1(&self) -> Option<&$a1> {
                match &self.ctl {
                    $name::A1(c) => Some(c),
                    _ => None,
                }
            }
        }
    };
}

side! {
    /// The master controller of [`AnyMaster`].
    MasterController: MasterSide;
    /// A1 or direct force reflection.
    A1(Master, MasterSettings);
    /// A2.
    Cdob(CdobMaster);
    /// A3.
    Rbfnn(RbfnnMaster);
    /// Wave variables.
    Wave(WaveMaster);
    /// TDPA.
    Tdpa(TdpaMaster);
}

side! {
    /// The slave controller of [`AnySlave`].
    SlaveController: SlaveSide;
    /// A1's slave (also direct force reflection's).
    A1(Slave, SlaveSettings);
    /// A2.
    Cdob(CdobSlave);
    /// A3.
    Rbfnn(RbfnnSlave);
    /// Wave variables.
    Wave(WaveSlave);
    /// TDPA.
    Tdpa(TdpaSlave);
}

/// The master side of any controller, behind its soft limits.
pub type AnyMaster = Limited<MasterController>;

/// The slave side of any controller, behind its soft limits.
pub type AnySlave = Limited<SlaveController>;

impl AnyMaster {
    /// A1's master from its settings, or the baseline's if `baseline` is given; the soft
    /// limits from A1's `safety`, model inertia (`ieaob.x0[2]`) and torque limit, which
    /// every controller shares; the stopped master is damped.
    pub fn new(a1: MasterSettings, baseline: Option<&Baseline>) -> Result<Self> {
        let limits = Limits::new(
            "master",
            HoldKind::Damp,
            &a1.safety,
            a1.ieaob.x0[2],
            a1.torque_limit,
            0.0,
            a1.ieaob.dt,
        );
        Limited::guard(MasterController::new(a1, baseline), limits, "master")
    }
}

impl AnySlave {
    /// A1's slave from its settings, or the baseline's if `baseline` is given; the soft
    /// limits as [`AnyMaster::new`], the hold's position gain the slave's `K_p`.
    pub fn new(a1: SlaveSettings, baseline: Option<&Baseline>) -> Result<Self> {
        let limits = Limits::new(
            "slave",
            HoldKind::Position,
            &a1.safety,
            a1.ieaob.x0[2],
            a1.torque_limit,
            a1.gains.k_p,
            a1.ieaob.dt,
        );
        Limited::guard(SlaveController::new(a1, baseline), limits, "slave")
    }
}
