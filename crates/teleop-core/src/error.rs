//! The error type of the core.

use core::fmt;

/// Errors of the core. Never a panic on bad input.
#[derive(Debug, Clone, PartialEq)]
pub enum Error {
    /// An invalid setting: which field, its value, and why.
    Config {
        /// Name of the offending setting, e.g. `"tau"` or `"q[3]"`.
        field: String,
        /// The offending value, as text.
        value: String,
        /// Why it was refused, e.g. `"must be finite and > 0"`.
        reason: String,
    },
    /// An invalid per-call input (wrong length, non-finite value where one is required).
    Input {
        /// Name of the offending argument.
        field: String,
        /// Why it was refused.
        reason: String,
    },
    /// A numerical failure (e.g. a covariance that is not positive definite).
    Numerical {
        /// What failed.
        reason: String,
    },
    /// A safety stop: a side stopped for good and its device is to be held
    /// (`crate::control::limits`). Built without allocating, on the tick it happens.
    Safety {
        /// `"master"` or `"slave"`.
        side: &'static str,
        /// Why: [`Safety::SoftLimit`] or [`Safety::OutOfRange`].
        why: Safety,
    },
    /// A long call stopped early because its caller's stop hook asked it to
    /// ([`crate::sim::stop`]; in Python, Ctrl-C).
    Interrupted,
}

/// Why a side stopped ([`Error::Safety`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Safety {
    /// At `q` (rad) moving at `qd` (rad/s) the joint cannot stop, braking at full torque,
    /// before `reach` (rad), past the working range `q_limit` (rad).
    SoftLimit {
        /// Position, rad.
        q: f64,
        /// Velocity, rad/s.
        qd: f64,
        /// Where it would stop, rad.
        reach: f64,
        /// The working range, rad.
        q_limit: f64,
    },
    /// A reading `q` (rad) consistent with the joint's motion lies beyond `q_range` (rad):
    /// the joint is out of range.
    OutOfRange {
        /// The reading, rad.
        q: f64,
        /// The plausible range, rad.
        q_range: f64,
    },
    /// The side's controller failed (the run's fault says how).
    Controller,
    /// The device's driver reported an error (OpenHaptics' `hdGetError`,
    /// [`crate::net::openhaptics`]): its code (`HD_COMM_ERROR` is `0x302`, ...) and the
    /// driver's own internal code. The motor is off from then on.
    Device {
        /// The driver's error code.
        code: u32,
        /// The driver's internal error code.
        internal: i32,
    },
}

/// Result type of the core.
pub type Result<T> = core::result::Result<T, Error>;

impl Error {
    /// An [`Error::Config`] for setting `field` holding `value`, refused because `reason`.
    pub fn config(
        field: impl Into<String>,
        value: impl fmt::Display,
        reason: impl Into<String>,
    ) -> Self {
        Error::Config {
            field: field.into(),
            value: value.to_string(),
            reason: reason.into(),
        }
    }

    /// An [`Error::Input`] for argument `field`, refused because `reason`.
    pub fn input(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Error::Input {
            field: field.into(),
            reason: reason.into(),
        }
    }

    /// The same error with `prefix.` put before a setting's or an input's field name, for
    /// settings nested in a larger configuration (`"q[5]"` → `"ieaob_s.q[5]"`).
    pub fn prefixed(self, prefix: &str) -> Self {
        match self {
            Error::Config {
                field,
                value,
                reason,
            } => Error::Config {
                field: format!("{prefix}.{field}"),
                value,
                reason,
            },
            Error::Input { field, reason } => Error::Input {
                field: format!("{prefix}.{field}"),
                reason,
            },
            other => other,
        }
    }

    /// An [`Error::Numerical`] failure described by `reason`.
    pub fn numerical(reason: impl Into<String>) -> Self {
        Error::Numerical {
            reason: reason.into(),
        }
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::Config {
                field,
                value,
                reason,
            } => write!(f, "invalid setting {field} = {value}: {reason}"),
            Error::Input { field, reason } => write!(f, "invalid input {field}: {reason}"),
            Error::Numerical { reason } => write!(f, "numerical failure: {reason}"),
            Error::Safety { side, why } => {
                write!(f, "safety stop: {side} ")?;
                match why {
                    Safety::SoftLimit {
                        q,
                        qd,
                        reach,
                        q_limit,
                    } => write!(
                        f,
                        "soft limit: at q = {q:.4} rad, q̇ = {qd:.3} rad/s it cannot stop before \
                         {reach:.4} rad, past q_limit = {q_limit} rad"
                    )?,
                    Safety::OutOfRange { q, q_range } => write!(
                        f,
                        "joint out of range: a reading of {q:.4} rad, consistent with the \
                         joint's motion, lies beyond q_range = {q_range} rad"
                    )?,
                    Safety::Controller => write!(f, "stopped: its controller failed")?,
                    Safety::Device { code, internal } => write!(
                        f,
                        "its device reported {} (0x{code:03x}, internal code {internal})",
                        crate::net::openhaptics::error_name(*code)
                    )?,
                }
                write!(f, "; the device is held (docs/faults.md)")
            }
            Error::Interrupted => write!(f, "interrupted by the caller"),
        }
    }
}

impl std::error::Error for Error {}

/// For tests: the field a configuration error names (anything else panics).
#[cfg(test)]
pub(crate) fn field_of<T: core::fmt::Debug>(r: Result<T>) -> String {
    match r {
        Err(Error::Config { field, .. }) => field,
        other => panic!("expected a config error, got {other:?}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn config_display_names_field_value_and_reason() {
        let e = Error::config("tau", -1.0, "must be finite and > 0");
        assert_eq!(
            e.to_string(),
            "invalid setting tau = -1: must be finite and > 0"
        );
        assert_eq!(
            e,
            Error::Config {
                field: "tau".into(),
                value: "-1".into(),
                reason: "must be finite and > 0".into()
            }
        );
    }

    #[test]
    fn input_and_numerical_display() {
        assert_eq!(
            Error::input("u", "expected shape (3,), got (2,)").to_string(),
            "invalid input u: expected shape (3,), got (2,)"
        );
        assert_eq!(
            Error::numerical("P is not positive definite").to_string(),
            "numerical failure: P is not positive definite"
        );
        assert_eq!(Error::Interrupted.to_string(), "interrupted by the caller");
        assert_eq!(Error::Interrupted.prefixed("a"), Error::Interrupted);
    }

    #[test]
    fn is_std_error() {
        fn takes(_: &dyn std::error::Error) {}
        takes(&Error::numerical("x"));
    }
}
