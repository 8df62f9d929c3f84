//! Typed errors. Messages name the offending field and, where it helps, the valid alternatives.

/// Errors of the corrector library.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum Error {
    /// A request field is invalid (NaN, out of range, wrong shape).
    #[error("invalid {field}: {reason}")]
    Invalid { field: String, reason: String },
    /// The shipped or given robot model cannot be used.
    #[error("robot model: {0}")]
    Model(String),
    /// The caller's deadline passed before the correction finished (`Corrector::correct_until`).
    #[error("deadline exceeded after {steps_done} of {steps} steps")]
    Deadline { steps_done: usize, steps: usize },
    /// A step's numbers were not finite; nothing is returned rather than a wrong point.
    #[error("numerical failure at step {step}: {reason}")]
    Numeric { step: usize, reason: String },
}

impl Error {
    pub fn invalid(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self::Invalid {
            field: field.into(),
            reason: reason.into(),
        }
    }
}

pub type Result<T> = std::result::Result<T, Error>;
