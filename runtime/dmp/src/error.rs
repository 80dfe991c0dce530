use std::path::PathBuf;

/// What can go wrong fitting or augmenting.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum DmpError {
    /// A segment between two keyframes is too short to fit.
    #[error("{}: segment ending at t = {t_end_s:.3} s has {n_samples} samples; keyframes (gripper switches, via_s) need at least {min} samples between them", .demo.display())]
    SegmentTooShort {
        /// The demo file.
        demo: PathBuf,
        /// End time of the segment.
        t_end_s: f64,
        /// Samples in it.
        n_samples: usize,
        /// The minimum.
        min: usize,
    },
    /// Too few samples to fit a DMP at all.
    #[error("cannot fit a DMP to {n_samples} samples (need at least {min})")]
    TooFewSamples {
        /// Samples given.
        n_samples: usize,
        /// The minimum.
        min: usize,
    },
    /// Every draw for one trajectory was rejected.
    #[error(
        "skill `{skill}`, demo `{demo}`: {attempts} draws in a row were rejected (last: {last_reason}); widen the workspace or narrow the ranges"
    )]
    Exhausted {
        /// The skill.
        skill: String,
        /// The demo.
        demo: String,
        /// Draws made.
        attempts: usize,
        /// Why the last one failed.
        last_reason: String,
    },
}
