//! Training datasets: augmented trajectories in the cache, one entry per skill, and the
//! combined dataset the diffusion model trains on.
//!
//! Layout under [`drom_home`] (`DROM_HOME`, default the user's cache dir + `drom`):
//!
//! ```text
//! datasets/skills/<id>-<key>.safetensors   trajectories [M,H,8] f32, context [M,K,4] f32, demo_index [M] u32
//! datasets/skills/<id>-<key>.json          what produced it (EntryManifest)
//! datasets/dataset.safetensors             trajectories [N,H,8], context [N,K_max,4], context_mask [N,K_max] u8,
//!                                          skill_index [N] u32, demo_index [N] u32
//! datasets/manifest.json                   the skills in index order, each with its folder hash (Manifest)
//! ```
//!
//! An entry's key hashes everything that shapes its data (the skill folder's content, the
//! robot's workspace, seed, horizon, generator version), so a changed skill invalidates
//! its own entry and nothing else. Every file is written atomically (temporary file +
//! rename): a crash leaves the old file or the new one, never half of one.
//!
//! ```no_run
//! use drom_dataset::{BuildOptions, Cache, build};
//! use drom_core::{robot::load_robots, skill::load_skills};
//!
//! let robots = load_robots("robots".as_ref());
//! let skills = load_skills("skills".as_ref(), &robots);
//! let cache = Cache::new(drom_dataset::drom_home());
//! let report = build(&skills, &robots, &cache, &BuildOptions { seed: 7, horizon: 64, only: vec![] }, &|_| {});
//! println!("{} generated, {} cached", report.n_generated(), report.n_cached());
//! ```
#![warn(missing_docs)]

mod build;
mod cache;
mod error;
mod format;

pub use build::{
    BuildOptions, BuildReport, Combined, Replay, SkillOutcome, SkillReport, build, build_with,
};
pub use cache::{Cache, drom_home};
pub use error::DatasetError;
pub use format::{Dataset, EntryManifest, Manifest, ManifestSkill, read_dataset};

/// Bumped whenever the augmentation's output for the same inputs changes, so that stale
/// cache entries are not reused.
pub const GENERATOR_VERSION: u32 = 1;
