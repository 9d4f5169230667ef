//! Simulation of the teleoperation plant: the devices, the world around them and the
//! delayed network between them (DESIGN §4–§5, `docs/simulation.md`).
//!
//! - [`rng`]: a reproducible xoshiro256++ generator with named streams;
//! - [`channel`]: one direction of the network (delay, loss, duplication; the receiver
//!   keeps the freshest packet);
//! - [`device`]: a 1-DOF Phantom joint with Karnopp friction, encoder and saturation;
//! - [`world`]: the operator's impedance and intent, and the unilateral wall;
//! - [`system`]: the whole system run tick by tick, and its log;
//! - [`score`]: the scores of a run, streaming, tick by tick (`docs/metrics.md`);
//! - [`soak`]: a long run that keeps checks and extremes instead of the log;
//! - [`stop`]: the hook that stops a long call early (Ctrl-C);
//! - [`memory`]: the fallible allocation of what a run keeps;
//! - [`scenarios`]: the paper's experiment.

pub mod channel;
pub mod device;
pub mod memory;
pub mod rng;
pub mod scenarios;
pub mod score;
pub mod soak;
pub mod stop;
pub mod system;
pub mod world;
