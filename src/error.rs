//! One error type for the library; the CLI maps each variant to an exit code.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A file exists but does not hold a usable image.
    #[error("{path}: cannot decode image: {reason}")]
    Decode { path: PathBuf, reason: String },
    /// The caller asked for something the engine cannot do with these inputs.
    #[error("invalid input: {0}")]
    InvalidInput(String),
    /// The inputs were fine but processing could not produce a trustworthy result.
    #[error("registration failed: {0}")]
    RegistrationFailed(String),
    /// Any other processing failure.
    #[error("processing failed: {0}")]
    Processing(String),
}

impl Error {
    /// Exit code contract (DESIGN §3): 1 processing failure, 2 bad usage or input.
    pub fn exit_code(&self) -> i32 {
        match self {
            Error::Io { .. } | Error::Decode { .. } | Error::InvalidInput(_) => 2,
            Error::RegistrationFailed(_) | Error::Processing(_) => 1,
        }
    }

    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            source,
        }
    }
}

pub type Result<T, E = Error> = std::result::Result<T, E>;
