//! Core types of DROM: everything the other rooms agree on, with no heavy dependencies.
//!
//! - [`Pose`], [`Waypoint`] and [`Trajectory`]: end-effector motion in the robot base frame.
//!   A waypoint is `[px, py, pz, qx, qy, qz, qw, g]` (metres, unit quaternion, gripper `-1`
//!   open / `+1` closed). A [`Trajectory`] is checked once when built (finite, unit and
//!   sign-continuous quaternions) so that downstream code can trust it.
//! - [`ObjectPose`] and [`Scene`]: what the robot knows about the objects around it.
//! - [`skill`]: skill folders (`skill.yaml`, `demos/*.csv` with their sidecars,
//!   `utterances.txt`) parsed into [`skill::Skill`]s; [`skill::load_skills`] returns what
//!   loaded *and* what failed, so one broken folder never takes the others down.
//! - [`plan`]: plans (Appendix B JSON plus a `for_each` loop form) and their expansion.
//! - [`semantics`]: a skill's symbolic `requires` / `effects`, for plan checking.
//! - [`robot`]: `robots/<id>/robot.yaml`, the robot's declared workspace and home pose.
//! - [`parallel`]: two halves of a batch at the same time, for neural passes on the CPU.
//! - [`Error`]: one error type that always says where (file, line, field) and what.
//!
//! What it deliberately does not do: DMPs, learning, plotting or talking to robots.
//!
//! ```
//! use drom_core::{Pose, Trajectory, Waypoint};
//!
//! let start = Pose::from_xyz_rpy([0.4, 0.0, 0.3], [std::f64::consts::PI, 0.0, 0.0]);
//! let waypoints: Vec<Waypoint> = (0..4)
//!     .map(|k| Waypoint::from_pose(&start.translated([0.0, 0.0, -0.01 * k as f64]), -1.0))
//!     .collect();
//! let trajectory = Trajectory::new(waypoints).unwrap();
//! assert_eq!(trajectory.len(), 4);
//! ```
#![deny(missing_docs)]

mod error;
pub mod fs;
pub mod generations;
pub mod hash;
pub mod parallel;
pub mod plan;
mod pose;
pub mod robot;
mod scene;
pub mod semantics;
pub mod skill;
mod start;
mod trajectory;
mod yaml_lines;

pub use error::{Error, Location};
pub use pose::{ObjectPose, Pose};
pub use scene::{ObjectId, Scene, SceneFile, SceneObject};
pub use trajectory::{DEFAULT_HORIZON, Trajectory, TrajectoryDefect, Waypoint, gripper_pattern};
