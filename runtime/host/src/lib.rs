//! The DROM host: where trajectories meet robots.
//!
//! - [`plugin`]: finds plugin libraries on a [`plugin::SearchPath`], checks their ABI
//!   version and opens drivers and perception through their C tables
//!   ([`plugin::RemoteDriver`], [`plugin::RemotePerception`], both implementing the SDK's
//!   traits).
//! - [`envelope`]: the [`envelope::SafetyEnvelope`] every trajectory passes before a
//!   driver sees it, and [`envelope::Guarded`], the decorator that enforces it on any
//!   driver.
//! - [`kinematics`]: the arm's [`kinematics::Chain`] from its URDF: forward kinematics,
//!   IK, and the feasibility check of a timed trajectory.
//! - [`robot`]: a [`robot::Robot`] opened from `robot.yaml`: guarded driver, perception,
//!   kinematics.
//! - [`rollout`]: one skill alone in a simulator, judged by its `success.rhai`.
//! - [`supervisor`]: [`supervisor::Supervised`], every driver call on the driver's own
//!   thread under a deadline, the watchdog, and [`supervisor::Stopper`], which stops a
//!   motion in progress.
//! - [`timing`]: timing for untimed trajectories, checked against the joints.
//! - [`placement`]: where a placing skill lets go, beside what is already there.
//! - [`executor`]: [`executor::RobotExecutor`], the script executor that moves a robot.
//!
//! Invariant: the host knows plugins only through `drom-plugin-sdk`'s C ABI; no plugin
//! crate is a dependency (only the ABI benchmark links the example plugin).
#![deny(missing_docs)]

pub mod envelope;
mod error;
pub mod executor;
pub mod kinematics;
pub mod placement;
pub mod plugin;
pub mod robot;
pub mod rollout;
pub mod supervisor;
pub mod timing;

pub use error::HostError;
