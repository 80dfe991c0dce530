//! What can go wrong in a session.

use std::path::PathBuf;

/// A session's error: which part failed, and what it said.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SessionError {
    /// The skills folder is not there.
    #[error(
        "skills folder {} does not exist (pass --skills DIR or run from the project root)",
        .0.display()
    )]
    NoSkillsFolder(PathBuf),
    /// MiniLM or the router.
    #[error(transparent)]
    Language(#[from] drom_language::LanguageError),
    /// The planner's backend.
    #[error(transparent)]
    Backend(#[from] drom_planner::BackendError),
    /// The diffusion checkpoint.
    #[error(transparent)]
    Diffusion(#[from] drom_diffusion::DiffusionError),
    /// A robot or its simulator.
    #[error("{0}")]
    Robot(String),
    /// The diffusion model could not be used.
    #[error("model: {0}")]
    Model(String),
    /// A file could not be read, written or moved.
    #[error("{0}")]
    Io(String),
    /// Training could not start or finish.
    #[error("{0}")]
    Training(String),
    /// The planner could not be used.
    #[error("planner: {0}")]
    Planner(String),
}
