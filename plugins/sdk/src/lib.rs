//! The boundary between the DROM host and its plugins.
//!
//! A plugin is a `cdylib` that exports one symbol, [`ENTRY_SYMBOL`], returning a
//! [`abi::PluginTable`]: the ABI version first, then the plugin's name, version and kinds,
//! then one function table per kind (robot driver, perception). Everything crosses as
//! plain C: configs, descriptions and states as UTF-8 JSON, trajectories as flat `f64`
//! arrays, errors as a [`abi::Status`] code plus a UTF-8 message. No Rust type ever
//! crosses, so host and plugin may be built by different compilers.
//!
//! Plugin authors never write `unsafe`: they implement [`Driver`] and/or [`Perception`]
//! plus [`Open`], and call [`export_plugin!`]. Every call runs under `catch_unwind`; a
//! panic becomes [`ErrorKind::Panicked`] and the instance refuses further calls.
//!
//! ```ignore
//! use drom_plugin_sdk::{Driver, Open, PluginError, export_plugin};
//!
//! struct Echo { /* … */ }
//! impl Open for Echo {
//!     fn open(config: &serde_json::Value) -> Result<Self, PluginError> { /* … */ }
//! }
//! impl Driver for Echo { /* describe, state, execute, stop */ }
//!
//! export_plugin!(name: "echo", driver: Echo);
//! ```
//!
//! The host side (loading, calling through the tables) lives in `drom-host`; this crate
//! only defines the contract and the plugin-side glue.
#![deny(missing_docs)]

pub mod abi;
#[doc(hidden)]
pub mod export;
#[cfg(feature = "testing")]
pub mod testing;
mod types;

pub use types::*;

/// The name of the one symbol a plugin exports.
pub const ENTRY_SYMBOL: &str = "drom_plugin_entry";

/// The ABI this SDK speaks. A host refuses a plugin whose table starts with another.
pub const ABI_VERSION: u32 = 1;

/// Values per trajectory sample on the wire: `t, px, py, pz, qx, qy, qz, qw, g`.
pub const SAMPLE_WIDTH: usize = 9;

/// What the progress callback of [`Driver::execute`] tells the driver.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flow {
    /// Keep going.
    Continue,
    /// Stop as soon as safely possible and return [`ErrorKind::Cancelled`].
    Cancel,
}

/// A robot driver: a real arm, an emulator or a simulator.
///
/// Frames and units: positions in metres in the robot base frame, orientations as unit
/// quaternions `[x, y, z, w]`, time in seconds from the trajectory's start, gripper
/// commands in [−1 open, +1 closed].
///
/// # Implementation
/// `execute` blocks until the motion is over, calling `progress` at least every 10 ms of
/// wall time: it is how a stop reaches a motion in progress (Ctrl-C, `:stop`, the host's
/// watchdog). When it returns [`Flow::Cancel`] the driver brings the robot to a stop and
/// returns [`ErrorKind::Cancelled`]; the host then calls [`Driver::stop`]. The host runs
/// every call on one thread of its own and gives up on a driver that does not answer in
/// time (`robot.yaml` `limits.call_timeout_s`, or 2 s after a cancel), refusing every
/// later call. The host has checked the trajectory against the robot's limits before
/// calling; a driver still refuses what it cannot do.
pub trait Driver: Send {
    /// The robot: name, joints and limits.
    fn describe(&self) -> Result<RobotDescription, PluginError>;
    /// Where the robot is now.
    fn state(&mut self) -> Result<RobotState, PluginError>;
    /// Follows a timed TCP trajectory.
    fn execute(
        &mut self,
        trajectory: &TimedTrajectory,
        progress: &mut dyn FnMut(f64) -> Flow,
    ) -> Result<ExecutionReport, PluginError>;
    /// Brings the robot to rest where it is.
    fn stop(&mut self) -> Result<(), PluginError>;
    /// Simulators: restarts the scene with objects at given poses.
    fn reset(&mut self, request: &ResetRequest) -> Result<(), PluginError> {
        let _ = request;
        Err(PluginError::unsupported("reset"))
    }
    /// Simulators: answers a question about the world's state (used by success checks).
    fn query(&mut self, question: &serde_json::Value) -> Result<serde_json::Value, PluginError> {
        let _ = question;
        Err(PluginError::unsupported("query"))
    }
}

/// A perception source: reports the objects around the robot.
pub trait Perception: Send {
    /// The objects seen now, in the robot base frame.
    fn observe(&mut self) -> Result<Observation, PluginError>;
}

/// How the host creates an instance from the JSON config in `robot.yaml`.
pub trait Open: Sized {
    /// Opens the device or simulation described by `config`.
    fn open(config: &serde_json::Value) -> Result<Self, PluginError>;
}
