//! Dynamic movement primitives and DMP-based augmentation (paper §3.1.2, Appendix A).
//!
//! - [`CartesianDmp`]: a position DMP exactly as the paper's Appendix A (canonical system,
//!   Gaussian basis, forcing term scaled by `g - y0`, weights by locally weighted
//!   regression) and a quaternion DMP for orientation (Ude et al. 2014: the orientation
//!   error is `2 log(g * q̄)`), sharing one phase. Temporal scaling through `τ`.
//! - [`DemoModel`]: one demonstration cut at its keyframes (gripper switches and declared
//!   via-points), one [`CartesianDmp`] per segment, the gripper replayed on the phase.
//!   Keyframes are stored relative to the skill's anchor object, so a new object pose
//!   moves them and the DMPs carry the demonstrated shape between them.
//! - [`augment_skill`]: `M` validated trajectories of `H` waypoints for one skill, shared
//!   equally among its demos, in parallel, byte-identical for a seed.
//!
//! Invariants: no I/O and no learning code here. Everything is `f64` until the dataset
//! writer converts.
//!
//! ```
//! use drom_core::Pose;
//! use drom_dmp::{CartesianDmp, DmpParams, Sample};
//!
//! // A straight 20 cm move in 2 s, fitted and rolled out to a goal 10 cm further away.
//! let down = Pose::from_xyz_rpy([0.0; 3], [std::f64::consts::PI, 0.0, 0.0]);
//! let demo: Vec<Sample> = (0..=60)
//!     .map(|k| {
//!         let s = k as f64 / 60.0;
//!         let blend = s * s * (3.0 - 2.0 * s);
//!         Sample { t_s: 2.0 * s, pose: down.translated([0.2 * blend, 0.0, 0.0]) }
//!     })
//!     .collect();
//! let dmp = CartesianDmp::fit(&demo, &DmpParams::default()).unwrap();
//! let goal = down.translated([0.3, 0.0, 0.0]);
//! let rollout = dmp.rollout(&demo[0].pose, &goal, &dmp.rollout_options());
//! assert!(rollout.last().unwrap().pose.distance_m(&goal) < 1e-3);
//! ```
#![warn(missing_docs)]

mod augment;
mod basis;
mod cartesian;
mod demo_model;
mod error;
mod resample;

pub use augment::{AugmentOptions, Rejections, SkillSamples, augment_skill, derive_seed};
pub use cartesian::{CartesianDmp, DmpParams, RolloutOptions, Sample, State};
pub use demo_model::{DemoModel, SkillModel, fit_skill};
pub use error::DmpError;
pub use resample::resample;
