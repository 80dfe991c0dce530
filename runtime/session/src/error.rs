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
    /// A bug: code below panicked. The session catches it and serves on.
    #[error("internal error (a bug; the session serves on): {0}")]
    Panicked(String),
}

/// Runs `f`, turning a panic into [`SessionError::Panicked`] with its message, so that one
/// request or reload that hits a bug does not end a session.
pub fn guarded<T>(f: impl FnOnce() -> Result<T, SessionError>) -> Result<T, SessionError> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)).unwrap_or_else(|payload| {
        let message = payload
            .downcast_ref::<&str>()
            .map(|s| (*s).to_string())
            .or_else(|| payload.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "a panic without a message".to_string());
        Err(SessionError::Panicked(message))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_panic_becomes_an_error_with_its_message() {
        let caught = guarded::<()>(|| panic!("horizon 0 in {}", "pick_cube"));
        let text = caught.unwrap_err().to_string();
        assert!(
            text.contains("horizon 0 in pick_cube") && text.contains("serves on"),
            "{text}"
        );
        assert_eq!(guarded(|| Ok(3)).unwrap(), 3);
    }
}
