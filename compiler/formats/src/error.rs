//! The error type shared by all readers.

use std::path::PathBuf;

/// What went wrong while reading or writing a file.
#[derive(Debug, thiserror::Error)]
pub enum FormatError {
    /// The file could not be opened, read or written.
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The bytes do not follow the format; `what` says where and how.
    #[error("{context}: {what}")]
    Invalid { context: String, what: String },
}

impl FormatError {
    pub fn invalid(context: impl Into<String>, what: impl Into<String>) -> Self {
        FormatError::Invalid {
            context: context.into(),
            what: what.into(),
        }
    }

    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        FormatError::Io {
            path: path.into(),
            source,
        }
    }
}
