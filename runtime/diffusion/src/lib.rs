//! DROM's trajectory generator: one skill-conditioned temporal U-Net (MPD's architecture
//! with cross-attention on a language embedding and the objects' poses) trained with DDPM
//! on every skill's DMP dataset, sampled with DDIM, its candidates ranked for the robot.
//!
//! Library code names no backend: the caller passes a burn [`Device`](burn::prelude::Device)
//! (CPU `flex` by default, `wgpu` behind the `wgpu` feature).

mod average;
mod channels_last;
pub mod checkpoint;
pub mod config;
pub mod data;
mod error;
pub mod eval;
mod manifest;
pub mod model;
pub mod normalize;
mod parallel;
pub mod rank;
pub mod sample;
pub mod schedule;
pub mod train;

pub use checkpoint::{CheckpointManifest, check_skill_set, load, save};
pub use config::{
    Config, DiffusionConfig, LrSchedule, Prediction, ScheduleKind, TrainConfig, UnetConfig,
};
pub use data::{SkillConditioning, SkillMeta, SkillSource, TrainingSet};
pub use error::DiffusionError;
pub use model::{Conditioning, TemporalUnet};
pub use rank::{Candidate, RankLimits, Ranked, Rejection, rank};
pub use sample::{DiffusionModel, SampleOptions, SampleRequest};
pub use schedule::NoiseSchedule;
pub use train::{
    EpochRecord, Keep, StopReason, TrainBatch, TrainObserver, TrainOptions, TrainOutcome,
    loss_and_gradients, train,
};
