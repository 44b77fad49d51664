//! Errors of robot loading and validation.

use thiserror::Error;

/// Why a robot description could not be loaded.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum RobotError {
    /// The file could not be read.
    #[error("{file}: cannot read: {source}")]
    Io {
        /// File path.
        file: String,
        /// Underlying I/O error.
        source: std::io::Error,
    },
    /// The file is not valid TOML / XML, or does not match the schema (missing or unknown keys,
    /// wrong types).
    #[error("{file}: {message}")]
    Parse {
        /// File path.
        file: String,
        /// Parser message, with the offending key and line where known.
        message: String,
    },
    /// A value is present but invalid.
    #[error("{file}: {location}field `{field}`: {reason}")]
    Invalid {
        /// File path.
        file: String,
        /// `joint 'name' (index i): ` or empty for robot-level fields.
        location: String,
        /// Field name as written in the file.
        field: String,
        /// What is wrong, with the offending numbers.
        reason: String,
    },
    /// The name is neither a file nor a bundled robot.
    #[error("no robot file `{0}` and no bundled robot of that name (bundled: {1})")]
    NotFound(String, String),
}

impl RobotError {
    /// Shorthand for [`RobotError::Invalid`].
    pub fn invalid(file: &str, joint: Option<(usize, &str)>, field: &str, reason: impl Into<String>) -> Self {
        let location = match joint {
            Some((i, name)) => format!("joint '{name}' (index {i}): "),
            None => String::new(),
        };
        RobotError::Invalid {
            file: file.to_string(),
            location,
            field: field.to_string(),
            reason: reason.into(),
        }
    }
}
