use std::fmt;
use std::path::{Path, PathBuf};

/// Where a problem was found: a file, and where known the line and the field.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Location {
    /// The file (or folder) at fault.
    pub path: PathBuf,
    /// 1-based line number, where known.
    pub line: Option<usize>,
    /// The field (a dotted YAML key path or a CSV column), where known.
    pub field: Option<String>,
}

impl Location {
    /// A location that names only a file or folder.
    pub fn file(path: impl Into<PathBuf>) -> Location {
        Location {
            path: path.into(),
            line: None,
            field: None,
        }
    }

    /// A location with a line and a field.
    pub fn at(path: impl Into<PathBuf>, line: Option<usize>, field: impl Into<String>) -> Location {
        Location {
            path: path.into(),
            line,
            field: Some(field.into()),
        }
    }
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.path.display())?;
        if let Some(line) = self.line {
            write!(f, ":{line}")?;
        }
        if let Some(field) = &self.field {
            write!(f, ": `{field}`")?;
        }
        Ok(())
    }
}

/// The one error type of `drom-core`: every variant says where and what.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A file or folder could not be read or written.
    #[error("{}: {action}", .path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// What was being done, e.g. "cannot read".
        action: &'static str,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// A file did not parse (YAML syntax, an unknown key, a wrong type, a bad CSV cell).
    #[error("{location}: {message}")]
    Parse {
        /// Where.
        location: Location,
        /// What the parser said, lower case.
        message: String,
    },
    /// A value parsed but is not acceptable.
    #[error("{location}: expected {expected}, found {found}")]
    Invalid {
        /// Where.
        location: Location,
        /// What an acceptable value looks like.
        expected: String,
        /// What was there.
        found: String,
    },
}

impl Error {
    pub(crate) fn io(path: &Path, action: &'static str, source: std::io::Error) -> Error {
        Error::Io {
            path: path.to_path_buf(),
            action,
            source,
        }
    }

    pub(crate) fn invalid(
        location: Location,
        expected: impl Into<String>,
        found: impl Into<String>,
    ) -> Error {
        Error::Invalid {
            location,
            expected: expected.into(),
            found: found.into(),
        }
    }

    /// Where the problem is.
    pub fn location(&self) -> Location {
        match self {
            Error::Io { path, .. } => Location::file(path),
            Error::Parse { location, .. } | Error::Invalid { location, .. } => location.clone(),
        }
    }
}
