//! Pure-Rust core of **teleop-asp**: bilateral teleoperation over delayed networks,
//! after Chan, Liu, Huang and Wang, *Robust Adaptive Observer-Based Predictive Control for
//! a Non-Linear Delayed Bilateral Teleoperation System*.
//!
//! This crate never links Python; the bindings live in `teleop-py`. Every fallible call
//! returns [`Result`]: bad input is an [`Error`], never a panic.

#![deny(missing_docs)]

pub mod control;
pub mod error;
pub mod estimation;
pub mod linalg;
pub mod model;
pub mod net;
pub mod scenario;
pub mod sim;
pub mod validate;

pub use error::{Error, Result};
