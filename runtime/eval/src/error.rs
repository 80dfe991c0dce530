//! What stops an evaluation.

use drom_session::SessionError;

use crate::labelled::LabelledError;

/// What stops an evaluation.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// The data file.
    #[error(transparent)]
    Labelled(#[from] LabelledError),
    /// A line the harness cannot use.
    #[error("{}:{line}: {problem}", .path.display())]
    Line {
        /// The data file.
        path: std::path::PathBuf,
        /// Its line.
        line: usize,
        /// What is wrong.
        problem: String,
    },
    /// The pipeline.
    #[error(transparent)]
    Session(#[from] SessionError),
    /// No layout of a request's objects fits.
    #[error("placing the objects of \"{text}\": {problem}")]
    Layout {
        /// The request.
        text: String,
        /// Why.
        problem: String,
    },
    /// The simulated robot.
    #[error("{0}")]
    Robot(String),
}
