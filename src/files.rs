//! Files: the one error type of every input-file loader and the one atomic writer.
//!
//! - [`FileError`]: why a robot, scene, experiment, family or settings file was refused
//!   (unreadable, not the schema, or a value out of range), naming the file and the field.
//!   Loaders that have other failure modes wrap it (`#[error(transparent)] File(FileError)`).
//! - [`write_atomic`] / [`write_atomic_with`] / [`write_json_atomic`]: every output file is
//!   written to a temporary name in its own directory, flushed to disk and renamed over the
//!   destination, so a crash or a full disk never leaves a half-written result.
//!
//! The cause of an I/O error is part of the message (`nosuch.toml: cannot read: No such file or
//! directory (os error 2)`) and is deliberately not exposed as `source()`, so that `{:#}` of an
//! `anyhow` chain does not print it twice.

use std::io::Write;
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};
use thiserror::Error;

/// Why an input file could not be loaded, or an output file not written.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum FileError {
    /// The file could not be read.
    #[error("{file}: cannot read: {cause}")]
    Read {
        /// File path as given.
        file: String,
        /// Underlying I/O error (not a `source()`: the message carries it).
        cause: std::io::Error,
    },
    /// The file (or its temporary twin) could not be written or renamed.
    #[error("{file}: cannot write: {cause}")]
    Write {
        /// File path.
        file: String,
        /// Underlying I/O error.
        cause: std::io::Error,
    },
    /// The file is not valid TOML / XML / CSV, or does not match the schema (missing or unknown
    /// keys, wrong types).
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
        /// Where inside the file, e.g. `joint 'j2' (index 1): `, or empty.
        location: String,
        /// Field name as written in the file (`jobs[3].command`, `q_max`).
        field: String,
        /// What is wrong, with the offending numbers.
        reason: String,
    },
}

impl FileError {
    /// A [`FileError::Parse`].
    pub fn parse(file: impl Into<String>, message: impl Into<String>) -> Self {
        FileError::Parse { file: file.into(), message: message.into() }
    }

    /// A [`FileError::Invalid`] without a location.
    pub fn invalid(file: impl Into<String>, field: impl Into<String>, reason: impl Into<String>) -> Self {
        FileError::Invalid {
            file: file.into(),
            location: String::new(),
            field: field.into(),
            reason: reason.into(),
        }
    }

    /// A [`FileError::Invalid`] at `location` (written before the field, e.g. `link 'l2': `).
    pub fn invalid_at(
        file: impl Into<String>,
        location: impl Into<String>,
        field: impl Into<String>,
        reason: impl Into<String>,
    ) -> Self {
        FileError::Invalid {
            file: file.into(),
            location: location.into(),
            field: field.into(),
            reason: reason.into(),
        }
    }

    /// The file this error is about.
    pub fn file(&self) -> &str {
        match self {
            FileError::Read { file, .. }
            | FileError::Write { file, .. }
            | FileError::Parse { file, .. }
            | FileError::Invalid { file, .. } => file,
        }
    }
}

/// Read a whole text file, with the file named in the error.
pub fn read_to_string(path: &Path) -> Result<String, FileError> {
    std::fs::read_to_string(path).map_err(|cause| FileError::Read { file: path.display().to_string(), cause })
}

/// Distinguishes temporary files of concurrent writers in one process.
static TMP_COUNTER: AtomicU64 = AtomicU64::new(0);

/// A temporary path next to `path` that keeps its extension (image encoders choose the format
/// from it): `.name.<pid>-<n>.tmp.<ext>`.
fn temporary_twin(path: &Path) -> std::path::PathBuf {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "out".into());
    let ext = path.extension().map(|e| format!(".{}", e.to_string_lossy())).unwrap_or_default();
    let n = TMP_COUNTER.fetch_add(1, Ordering::Relaxed);
    path.with_file_name(format!(".{name}.{}-{n}.tmp{ext}", std::process::id()))
}

/// Create the parent directory of `path` when it has one.
fn create_parent(path: &Path) -> Result<(), FileError> {
    match path.parent() {
        Some(dir) if !dir.as_os_str().is_empty() => std::fs::create_dir_all(dir)
            .map_err(|cause| FileError::Write { file: dir.display().to_string(), cause }),
        _ => Ok(()),
    }
}

/// Let `fill` write the temporary twin of `path` (it receives the temporary path), then flush it
/// to disk and rename it over `path`. On any error the temporary file is removed and `path` is
/// left as it was. `fill`'s own error is returned as `Err(Err(e))`, an I/O failure of the
/// writer as `Err(Ok(FileError))`.
pub fn write_atomic_with<E>(
    path: &Path,
    fill: impl FnOnce(&Path) -> Result<(), E>,
) -> Result<(), Result<FileError, E>> {
    create_parent(path).map_err(Ok)?;
    let tmp = temporary_twin(path);
    let wr = |cause| FileError::Write { file: path.display().to_string(), cause };
    if let Err(e) = fill(&tmp) {
        let _ = std::fs::remove_file(&tmp);
        return Err(Err(e));
    }
    let finish = || -> std::io::Result<()> {
        std::fs::File::open(&tmp)?.sync_all()?;
        std::fs::rename(&tmp, path)?;
        // Make the rename itself durable where the platform allows opening a directory.
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            if let Ok(d) = std::fs::File::open(dir) {
                let _ = d.sync_all();
            }
        }
        Ok(())
    };
    finish().map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        Ok(wr(e))
    })
}

/// Write `bytes` to `path` atomically (creating parent directories): temporary file in the same
/// directory, flushed, then renamed.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), FileError> {
    write_atomic_with(path, |tmp| -> std::io::Result<()> {
        let mut f = std::fs::File::create(tmp)?;
        f.write_all(bytes)?;
        f.flush()
    })
    .map_err(|e| match e {
        Ok(fe) => fe,
        Err(cause) => FileError::Write { file: path.display().to_string(), cause },
    })
}

/// Serialise `value` as pretty JSON (with a final newline) and write it atomically.
pub fn write_json_atomic<T: serde::Serialize + ?Sized>(path: &Path, value: &T) -> Result<(), FileError> {
    let mut text = serde_json::to_string_pretty(value).map_err(|e| FileError::Write {
        file: path.display().to_string(),
        cause: std::io::Error::other(e),
    })?;
    text.push('\n');
    write_atomic(path, text.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(tag: &str) -> std::path::PathBuf {
        std::env::temp_dir().join(format!("cuspidal-files-{tag}-{}", std::process::id()))
    }

    #[test]
    fn atomic_write_replaces_whole_file_and_leaves_no_temporary() {
        let d = scratch("replace");
        let p = d.join("sub/x.json");
        write_atomic(&p, b"first").unwrap();
        write_atomic(&p, b"second").unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "second");
        let left: Vec<_> = std::fs::read_dir(p.parent().unwrap()).unwrap().collect();
        assert_eq!(left.len(), 1, "temporary file left behind");
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn failed_fill_keeps_the_old_file() {
        let d = scratch("fail");
        let p = d.join("x.png");
        write_atomic(&p, b"old").unwrap();
        let r = write_atomic_with(&p, |tmp| {
            assert_eq!(tmp.extension().unwrap(), "png", "the temporary keeps the extension");
            std::fs::write(tmp, b"half").unwrap();
            Err::<(), _>("encoder failed")
        });
        assert!(matches!(r, Err(Err("encoder failed"))));
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "old");
        assert_eq!(std::fs::read_dir(&d).unwrap().count(), 1, "temporary file left behind");
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn read_error_names_the_cause_once() {
        let e = read_to_string(Path::new("/nonexistent/nosuch.toml")).unwrap_err();
        let chain = format!("{:#}", anyhow::Error::from(e));
        assert_eq!(chain.matches("No such file").count(), 1, "{chain}");
        assert!(chain.starts_with("/nonexistent/nosuch.toml: cannot read"), "{chain}");
    }
}
