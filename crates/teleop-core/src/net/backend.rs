//! Device backends: what a node reads its encoder from and writes its torque to, once a
//! tick.
//!
//! A [`Backend`] is read at the start of tick `k` ([`Backend::read`]), then given the
//! torque of that tick ([`Backend::write`]), which it holds until the next; at the end
//! of a run it is released ([`Backend::release`]: the motor off). A simulated backend
//! can also tell the truth about its plant ([`Backend::truth`]), which a real one
//! cannot: the node logs it where it has it and NaN where not.
//!
//! [`SimJoint`] is the simulated Phantom joint of [`crate::sim::device`] stepped once a
//! tick, with the operator model of [`crate::sim::world`] on the master side and the wall
//! on the slave side: the same code, the same settings and the same random streams as
//! the simulated system, so that two processes on a real clock reproduce the simulated
//! experiment. Another backend (a real device's SDK) implements the four methods.

use crate::sim::device::{Device, DeviceSettings};
use crate::sim::rng::{Rng, STREAM_MASTER_ENCODER, STREAM_SLAVE_ENCODER};
use crate::sim::system::SystemSettings;
use crate::sim::world::{Operator, Wall};
use crate::Result;

/// The true state of a simulated plant at the start of a tick, for the log.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Truth {
    /// Position, rad.
    pub q: f64,
    /// Velocity, rad/s.
    pub qd: f64,
    /// The external torque on the joint, N·m: the operator's `T_h` at the master, the
    /// wall's `T_e` (≥ 0 pushing back) at the slave.
    pub external: f64,
    /// The operator's intended position, rad (NaN at the slave).
    pub intent: f64,
    /// 1 when the slave is beyond the wall, else 0 (NaN at the master).
    pub contact: f64,
}

/// One device joint as a node drives it (see the module documentation). No method may
/// allocate or block for long: they run inside the real-time loop.
pub trait Backend {
    /// The encoder reading at the start of the tick at `t` (s since the run's start),
    /// rad. A failed read may be NaN: the controllers' guard refuses it.
    fn read(&mut self, t: f64) -> f64;

    /// Apply `torque` (N·m) over the tick starting at `t`; the torque applied (after the
    /// device's own saturation; a NaN torque applies 0).
    fn write(&mut self, t: f64, torque: f64) -> f64;

    /// The end of the run: no torque from now on.
    fn release(&mut self) {}

    /// The plant's true state at `t`, for a simulated device; `None` for a real one.
    fn truth(&self, _t: f64) -> Option<Truth> {
        None
    }

    /// The backend's name (`"sim"`, ...).
    fn name(&self) -> &'static str;
}

/// What acts on a simulated joint.
#[derive(Debug, Clone)]
enum Surroundings {
    /// The operator's hand (the master).
    Hand(Operator),
    /// The wall (the slave).
    Wall(Wall),
}

/// The `sim` backend: a simulated Phantom joint with its operator or wall, stepped once a
/// tick (see the module documentation).
#[derive(Debug, Clone)]
pub struct SimJoint {
    device: Device,
    around: Surroundings,
    dt: f64,
    released: bool,
}

impl SimJoint {
    /// The master's joint of `s` with its operator (the encoder noise from the master's
    /// encoder stream of `s.seed`, as in the simulated system).
    pub fn master(s: &SystemSettings) -> Result<Self> {
        s.operator.validate("operator")?;
        let around = Surroundings::Hand(s.operator.clone());
        Self::new(
            s,
            s.master_device,
            STREAM_MASTER_ENCODER,
            "master_device",
            around,
        )
    }

    /// The slave's joint of `s` against its wall.
    pub fn slave(s: &SystemSettings) -> Result<Self> {
        s.wall.validate("wall")?;
        let around = Surroundings::Wall(s.wall);
        Self::new(
            s,
            s.slave_device,
            STREAM_SLAVE_ENCODER,
            "slave_device",
            around,
        )
    }

    /// The joint `device` of `s` (its errors named under `field`), its encoder noise from
    /// the stream `stream` of `s.seed`, in `around`.
    fn new(
        s: &SystemSettings,
        device: DeviceSettings,
        stream: u64,
        field: &str,
        around: Surroundings,
    ) -> Result<Self> {
        Ok(Self {
            device: Device::new(device, Rng::new(s.seed, stream), field)?,
            around,
            dt: s.dt,
            released: false,
        })
    }

    /// The simulated device.
    pub fn device(&self) -> &Device {
        &self.device
    }
}

impl Backend for SimJoint {
    fn read(&mut self, _t: f64) -> f64 {
        self.device.measure()
    }

    fn write(&mut self, t: f64, torque: f64) -> f64 {
        let u = if self.released { 0.0 } else { torque };
        let dt = self.dt;
        match &self.around {
            Surroundings::Hand(op) => self.device.step(t, dt, u, |ts, q, qd| op.torque(ts, q, qd)),
            Surroundings::Wall(w) => self.device.step(t, dt, u, |_, q, qd| -w.torque(q, qd)),
        }
    }

    fn release(&mut self) {
        self.released = true;
    }

    fn truth(&self, t: f64) -> Option<Truth> {
        let (q, qd) = (self.device.q(), self.device.qd());
        Some(match &self.around {
            Surroundings::Hand(op) => Truth {
                q,
                qd,
                external: op.torque(t, q, qd),
                intent: op.intent.position(t),
                contact: f64::NAN,
            },
            Surroundings::Wall(w) => Truth {
                q,
                qd,
                external: w.torque(q, qd),
                intent: f64::NAN,
                contact: if w.in_contact(q) { 1.0 } else { 0.0 },
            },
        })
    }

    fn name(&self) -> &'static str {
        "sim"
    }
}
