use std::path::PathBuf;

/// Everything that can go wrong while training, loading or sampling the diffusion model.
#[derive(Debug, thiserror::Error)]
pub enum DiffusionError {
    #[error("invalid diffusion config: {0}")]
    Config(String),
    #[error("dataset: {0}")]
    Dataset(String),
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("checkpoint {path}: {reason}")]
    Checkpoint { path: PathBuf, reason: String },
    #[error(
        "checkpoint {path} was trained on a different skill set: {detail}; retrain with `drom train`"
    )]
    SkillSetMismatch { path: PathBuf, detail: String },
    #[error(
        "training diverged: the loss became {loss} at epoch {epoch}, step {step}; no checkpoint was written (try a lower learning rate)"
    )]
    NonFiniteLoss {
        epoch: usize,
        step: usize,
        loss: f32,
    },
    #[error("unknown skill `{skill}`; the model knows: {known}")]
    UnknownSkill { skill: String, known: String },
    #[error("sampling request: {0}")]
    Request(String),
}

impl DiffusionError {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> DiffusionError {
        DiffusionError::Io {
            path: path.into(),
            source,
        }
    }
}
