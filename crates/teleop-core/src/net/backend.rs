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
use crate::sim::system::{Sensor, SensorFault, SystemSettings};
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
    /// The encoder read through the scenario's sensor faults, as in the simulated system.
    sensor: Sensor,
    around: Surroundings,
    dt: f64,
    released: bool,
}

impl SimJoint {
    /// The master's joint of `s` with its operator (the encoder noise from the master's
    /// encoder stream of `s.seed`, and the faults of `s.master_sensor`, as in the
    /// simulated system).
    pub fn master(s: &SystemSettings) -> Result<Self> {
        s.operator.validate("operator")?;
        let around = Surroundings::Hand(s.operator.clone());
        Self::new(
            s,
            (s.master_device, "master_device"),
            (&s.master_sensor, "master_sensor"),
            STREAM_MASTER_ENCODER,
            around,
        )
    }

    /// The slave's joint of `s` against its wall.
    pub fn slave(s: &SystemSettings) -> Result<Self> {
        s.wall.validate("wall")?;
        let around = Surroundings::Wall(s.wall);
        Self::new(
            s,
            (s.slave_device, "slave_device"),
            (&s.slave_sensor, "slave_sensor"),
            STREAM_SLAVE_ENCODER,
            around,
        )
    }

    /// The joint `device` of `s` read through the sensor faults `sensor` (each with the
    /// field its errors are named under), its encoder noise from the stream `stream` of
    /// `s.seed`, in `around`.
    fn new(
        s: &SystemSettings,
        device: (DeviceSettings, &str),
        sensor: (&[SensorFault], &str),
        stream: u64,
        around: Surroundings,
    ) -> Result<Self> {
        let sensor = Sensor::new(sensor.0, sensor.1)?;
        Ok(Self {
            device: Device::new(device.0, Rng::new(s.seed, stream), device.1)?,
            sensor,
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
    fn read(&mut self, t: f64) -> f64 {
        let y = self.device.measure();
        self.sensor.read(t, y)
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::scenarios::paper_tuned;
    use crate::sim::system::SensorFaultKind;

    /// The simulated joint reads through the scenario's sensor faults as the simulated
    /// system does: beside a joint without them (the same seed, the same torques), an
    /// offset adds, a frozen sensor holds the last good reading, NaN and `+∞` replace it,
    /// and outside the faults the readings are the same.
    #[test]
    fn the_sim_joint_injects_the_sensor_faults() {
        let fault = |start: f64, kind| SensorFault {
            start,
            end: start + 0.01,
            kind,
        };
        let clean = paper_tuned(0);
        let mut s = clean.clone();
        s.master_sensor = vec![
            fault(0.010, SensorFaultKind::Offset(0.5)),
            fault(0.030, SensorFaultKind::Frozen),
            fault(0.050, SensorFaultKind::Nan),
            fault(0.065, SensorFaultKind::Infinite),
        ];
        let (mut a, mut b) = (
            SimJoint::master(&clean).unwrap(),
            SimJoint::master(&s).unwrap(),
        );
        let mut last_good = f64::NAN;
        for k in 0..100 {
            let t = k as f64 * s.dt;
            let (want, got) = (a.read(t), b.read(t));
            let in_fault = |start: f64| start <= t && t < start + 0.01;
            if in_fault(0.010) {
                assert_eq!(got, want + 0.5, "tick {k}");
            } else if in_fault(0.030) {
                assert_eq!(got, last_good, "tick {k}");
            } else if in_fault(0.050) {
                assert!(got.is_nan(), "tick {k}");
            } else if in_fault(0.065) {
                assert_eq!(got, f64::INFINITY, "tick {k}");
            } else {
                assert_eq!(got, want, "tick {k}");
                last_good = want;
            }
            a.write(t, 0.01);
            b.write(t, 0.01);
        }
        // A bad fault is refused, named as the simulated system names it.
        s.master_sensor[1].end = 0.0;
        match SimJoint::master(&s) {
            Err(crate::Error::Config { field, .. }) => assert_eq!(field, "master_sensor[1].end"),
            other => panic!("{other:?}"),
        }
    }
}
