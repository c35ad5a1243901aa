//! Errors that name the offending input field and the reason.
//!
//! Every user-facing failure carries a field path such as `loop.blocks[2].tf.den`
//! so the CLI (exit code 2) and the service (INVALID_ARGUMENT) can say exactly
//! what to fix.

use thiserror::Error;

/// A problem with user input or with what the input asks for.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum Error {
    /// The input is malformed: NaN, wrong dimension, missing conjugate, ...
    #[error("{field}: {reason}")]
    InvalidInput {
        /// Path of the offending field, e.g. `loop.blocks[2].tf.den`.
        field: String,
        /// What is wrong with it.
        reason: String,
    },
    /// The input is well formed but the requested computation cannot be done
    /// on it (e.g. an improper loop where a proper one is needed).
    #[error("{field}: {reason}")]
    Precondition {
        /// Path of the field the computation cannot use.
        field: String,
        /// Why the computation cannot be done.
        reason: String,
    },
    /// A numerical routine failed to converge (never expected on valid input).
    #[error("numerical failure in {what}: {reason}")]
    Numerical {
        /// The routine that failed.
        what: String,
        /// How it failed.
        reason: String,
    },
    /// The caller cancelled the work (a dropped call or stream).
    #[error("cancelled: {reason}")]
    Cancelled {
        /// What was cancelled, as a sentence.
        reason: String,
    },
    /// The caller's deadline passed before the work finished.
    #[error("deadline exceeded: {reason}")]
    DeadlineExceeded {
        /// What did not finish in time, as a sentence.
        reason: String,
    },
}

impl Error {
    /// [`Error::InvalidInput`] on `field`.
    pub fn invalid(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Error::InvalidInput {
            field: field.into(),
            reason: reason.into(),
        }
    }

    /// [`Error::Precondition`] on `field`.
    pub fn precondition(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Error::Precondition {
            field: field.into(),
            reason: reason.into(),
        }
    }

    /// [`Error::Numerical`] in the routine `what`.
    pub fn numerical(what: impl Into<String>, reason: impl Into<String>) -> Self {
        Error::Numerical {
            what: what.into(),
            reason: reason.into(),
        }
    }

    /// Whether the error means "stop now" (cancelled or out of time) rather
    /// than a problem with one candidate.
    pub fn is_interrupt(&self) -> bool {
        matches!(
            self,
            Error::Cancelled { .. } | Error::DeadlineExceeded { .. }
        )
    }

    /// The JSON field path an invalid-input or precondition error names.
    pub fn field(&self) -> Option<&str> {
        match self {
            Error::InvalidInput { field, .. } | Error::Precondition { field, .. } => Some(field),
            _ => None,
        }
    }

    /// The same error with `prefix` put in front of its field path,
    /// e.g. `tf.den` becomes `loop.blocks[2].tf.den`.
    pub fn within(self, prefix: &str) -> Self {
        let join = |field: String| {
            if field.is_empty() {
                prefix.to_string()
            } else if field.starts_with('[') {
                format!("{prefix}{field}")
            } else {
                format!("{prefix}.{field}")
            }
        };
        self.map_field(join)
    }

    /// The same error with its field path rewritten by `f` (errors without
    /// a field unchanged).
    pub fn map_field(self, f: impl FnOnce(String) -> String) -> Self {
        match self {
            Error::InvalidInput { field, reason } => Error::InvalidInput {
                field: f(field),
                reason,
            },
            Error::Precondition { field, reason } => Error::Precondition {
                field: f(field),
                reason,
            },
            other => other,
        }
    }
}

/// The crate's result type, with [`Error`](enum@Error).
pub type Result<T> = std::result::Result<T, Error>;
