//! Errors of robot loading and validation.

use thiserror::Error;

/// Why a robot description could not be loaded.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum RobotError {
    /// The file could not be read, does not parse, or holds an invalid value.
    #[error(transparent)]
    File(#[from] crate::files::FileError),
    /// The name is neither a file nor a bundled robot.
    #[error("no robot file `{0}` and no bundled robot of that name (bundled: {1})")]
    NotFound(String, String),
}

impl RobotError {
    /// Shorthand for a [`crate::files::FileError::Invalid`] about `joint` (or the robot).
    pub fn invalid(file: &str, joint: Option<(usize, &str)>, field: &str, reason: impl Into<String>) -> Self {
        let location = match joint {
            Some((i, name)) => format!("joint '{name}' (index {i}): "),
            None => String::new(),
        };
        RobotError::File(crate::files::FileError::invalid_at(file, location, field, reason))
    }
}
