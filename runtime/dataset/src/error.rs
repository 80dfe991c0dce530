use std::path::PathBuf;

/// What can go wrong building or reading datasets.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum DatasetError {
    /// A file could not be read or written.
    #[error("{}: {action}", .path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What was being done.
        action: &'static str,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// A dataset file is not what it should be.
    #[error("{}: {problem}", .path.display())]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        problem: String,
    },
    /// Writing a file failed.
    #[error(transparent)]
    Core(#[from] drom_core::Error),
    /// Augmenting a skill failed.
    #[error("augmenting `{skill}` failed")]
    Augment {
        /// The skill.
        skill: String,
        /// The cause.
        #[source]
        source: drom_dmp::DmpError,
    },
    /// Replaying a skill's augmented trajectories failed, or none passed.
    #[error("replaying `{skill}`'s augmented trajectories: {problem}")]
    Replay {
        /// The skill.
        skill: String,
        /// What went wrong.
        problem: String,
    },
}
