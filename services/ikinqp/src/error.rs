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
