//! The paper's experiment (section IV.A, DESIGN §5) as [`SystemSettings`], for Rust users,
//! tests and benchmarks: the presets of [`crate::scenario::Scenario`] (the one place their
//! values are stated) fanned out, and two changes of them.

use crate::control::any::{Baseline, BaselineKind};
use crate::control::baselines::Common;
use crate::scenario::Scenario;
use crate::sim::system::SystemSettings;

/// Section IV.A as printed ([`Scenario::paper`]).
pub fn paper(seed: u64) -> SystemSettings {
    Scenario::paper(seed).system()
}

/// The experiment with the tuned observers ([`Scenario::paper_tuned`],
/// `docs/scenarios.md` says why each value).
pub fn paper_tuned(seed: u64) -> SystemSettings {
    Scenario::paper_tuned(seed).system()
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
