//! The error type every fallible user-facing operation returns, and its exit codes.
//!
//! Bad input (a scene, a flag, a path) is exit code 2; a failure of the machine or of a check the
//! user asked for (`compare --max-error`) is exit code 1.

use std::fmt;

/// An error carrying a complete, user-readable message.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Error {
    /// The input was bad: a scene file, a sphere list, a flag value, an output path.
    Input(String),
    /// The run completed but a check the user asked for failed.
    Check(String),
}

impl Error {
    pub fn input(msg: impl Into<String>) -> Self {
        Error::Input(msg.into())
    }

    /// The process exit code for this error.
    pub fn exit_code(&self) -> u8 {
        match self {
            Error::Input(_) => 2,
            Error::Check(_) => 1,
        }
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::Input(m) | Error::Check(m) => f.write_str(m),
        }
    }
}

impl std::error::Error for Error {}

pub type Result<T> = std::result::Result<T, Error>;
