//! The controllers A1 is compared with (`../shared/BASELINES.md`), each behind the same
//! per-tick interface as [`crate::control::master::Master`] and
//! [`crate::control::slave::Slave`]:
//!
//! * `new(&Settings, &Common) -> Result<Self>`;
//! * `step(y, packet_in) -> Result<(torque, packet_out)>` with the same packet structs
//!   ([`crate::control::packet`]), controller-specific values in their `aux` fields;
//! * `outputs() -> &MasterOutputs` / `&SlaveOutputs`, NaN in the fields a controller
//!   does not have (no inertia estimate, no delay estimate, ...).
//!
//! * [`cdob`]: A2, acceleration control with disturbance and reaction-torque observers and
//!   a communication disturbance observer (Natori et al. 2010);
//! * [`rbfnn`]: A3, RBF neural-network adaptive control (Lewis et al. 1995);
//! * [`wave`]: wave variables (Niemeyer and Slotine);
//! * [`tdpa`]: the time-domain passivity approach (Hannaford and Ryu; Ryu, Artigas, Preusche).

pub mod cdob;
pub mod rbfnn;
pub mod tdpa;
pub mod wave;

use crate::control::Gains;
use crate::{validate, Result};

/// What every baseline shares with A1 on the same plant and scenario.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Common {
    /// Tick, s.
    pub dt: f64,
    /// The printed gains `K_p`, `K_v`, `K_f` (section IV.A).
    pub gains: Gains,
    /// The master's model inertia, kg·m² (exact: section IV.A).
    pub master_inertia: f64,
    /// The master's model viscous coefficient.
    pub master_vv: f64,
    /// The master's model Coulomb coefficient.
    pub master_vc: f64,
    /// The slave's model inertia, kg·m² (20 % low: section IV.A).
    pub slave_inertia: f64,
    /// The slave's model viscous coefficient (20 % low).
    pub slave_vv: f64,
    /// The slave's model Coulomb coefficient (20 % low).
    pub slave_vc: f64,
    /// The master's torque limit, N·m (`> 0`, may be infinite).
    pub master_torque_limit: f64,
    /// The slave's torque limit, N·m.
    pub slave_torque_limit: f64,
}

/// One side's model joint and torque limit, as [`Common`] states them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SideModel {
    /// Model inertia, kg·m².
    pub inertia: f64,
    /// Model viscous coefficient.
    pub vv: f64,
    /// Model Coulomb coefficient.
    pub vc: f64,
    /// Torque limit, N·m.
    pub torque_limit: f64,
}

impl Common {
    /// The master's model and torque limit.
    pub fn master(&self) -> SideModel {
        SideModel {
            inertia: self.master_inertia,
            vv: self.master_vv,
            vc: self.master_vc,
            torque_limit: self.master_torque_limit,
        }
    }

    /// The slave's model and torque limit.
    pub fn slave(&self) -> SideModel {
        SideModel {
            inertia: self.slave_inertia,
            vv: self.slave_vv,
            vc: self.slave_vc,
            torque_limit: self.slave_torque_limit,
        }
    }

    /// The paper's experiment: 1 ms, the printed gains, the master's model exact
    /// (`5e-3, −1.5e-3, 1e-3`), the slave's 20 % low (`4e-3, −1.2e-3, 0.8e-3`), 0.5 N·m.
    pub fn paper() -> Self {
        Self {
            dt: 1e-3,
            gains: Gains::PAPER,
            master_inertia: 5e-3,
            master_vv: -1.5e-3,
            master_vc: 1e-3,
            slave_inertia: 4e-3,
            slave_vv: -1.2e-3,
            slave_vc: 0.8e-3,
            master_torque_limit: 0.5,
            slave_torque_limit: 0.5,
        }
    }

    /// Check the values; errors name `"{prefix}.dt"` and so on.
    pub fn validate(&self, prefix: &str) -> Result<()> {
        validate::positive(&format!("{prefix}.dt"), self.dt)?;
        self.gains.validate(&format!("{prefix}.gains"))?;
        validate::positive(&format!("{prefix}.master_inertia"), self.master_inertia)?;
        validate::positive(&format!("{prefix}.slave_inertia"), self.slave_inertia)?;
        for (name, v) in crate::named_fields!(self, master_vv, master_vc, slave_vv, slave_vc) {
            validate::finite(&format!("{prefix}.{name}"), v)?;
        }
        for (name, v) in crate::named_fields!(self, master_torque_limit, slave_torque_limit) {
            validate::torque_limit(&format!("{prefix}.{name}"), v)?;
        }
        Ok(())
    }
}
