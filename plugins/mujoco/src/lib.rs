//! DROM's MuJoCo plugin: a simulated Franka Panda on the paper's tables.
//!
//! - **Driver** (`SimDriver`): each trajectory sample's TCP pose is turned into joint
//!   targets by damped-least-squares IK on the model's own `tcp` site Jacobian, sent to
//!   the arm's position servos every physics step (500 Hz); the gripper command
//!   `g ∈ [−1, 1]` becomes a finger separation `0.04 (1 − g)` m. Physics is MuJoCo's:
//!   objects are picked up by friction between the finger pads and their faces.
//! - **Perception** (`SimPerception`): ground truth of the same world. Object poses are
//!   reported as the project defines them: bottom centre and yaw.
//! - **Reset** to a scene with objects at given poses (and optionally one already in the
//!   hand), **query** for success checks (`{"snapshot": true}`, `{"wait_s": 5}`).
//!
//! Driver and perception opened with the same `world` name share one simulation.
//!
//! ```yaml
//! driver:
//!   plugin: mujoco
//!   config:
//!     world: panda
//!     scenes: {cubes: mjcf/cubes.xml, drawer: mjcf/drawer.xml}
//!     scene: drawer
//!     objects: {cube: {bodies: [red, blue], half_height: 0.025}}
//!     drawer: {id: drawer, joint: drawer_slide, pose: [0.70, 0.0, 0.12, 180]}
//! ```
//! Relative scene paths are resolved against `robot_folder`, which the host adds.

mod config;
mod sim;

use std::collections::HashMap;
use std::sync::{Arc, Mutex, MutexGuard, OnceLock};

use drom_plugin_sdk::{
    Driver, ExecutionReport, Flow, Observation, Open, Perception, PluginError, ResetRequest,
    RobotDescription, RobotState, TimedTrajectory, export_plugin,
};

use crate::config::Config;
use crate::sim::Sim;

type World = Arc<Mutex<Sim>>;

/// Worlds by name, so that a driver and a perception source can share one simulation.
fn worlds() -> &'static Mutex<HashMap<String, World>> {
    static WORLDS: OnceLock<Mutex<HashMap<String, World>>> = OnceLock::new();
    WORLDS.get_or_init(Mutex::default)
}

fn open_world(config: &serde_json::Value, replace: bool) -> Result<World, PluginError> {
    let config = Config::parse(config)?;
    let mut worlds = worlds()
        .lock()
        .map_err(|_| PluginError::failed("world registry poisoned by an earlier panic"))?;
    if !replace && let Some(world) = worlds.get(&config.world) {
        return Ok(Arc::clone(world));
    }
    let name = config.world.clone();
    let world = Arc::new(Mutex::new(Sim::new(config)?));
    worlds.insert(name, Arc::clone(&world));
    Ok(world)
}

fn lock(world: &World) -> Result<MutexGuard<'_, Sim>, PluginError> {
    world
        .lock()
        .map_err(|_| PluginError::failed("simulation poisoned by an earlier panic"))
}

/// The simulated arm.
pub struct SimDriver {
    world: World,
}

impl Open for SimDriver {
    fn open(config: &serde_json::Value) -> Result<Self, PluginError> {
        // A driver owns its world: opening one starts a fresh simulation.
        Ok(SimDriver {
            world: open_world(config, true)?,
        })
    }
}

impl Driver for SimDriver {
    fn describe(&self) -> Result<RobotDescription, PluginError> {
        Ok(lock(&self.world)?.describe())
    }

    fn state(&mut self) -> Result<RobotState, PluginError> {
        Ok(lock(&self.world)?.robot_state())
    }

    fn execute(
        &mut self,
        trajectory: &TimedTrajectory,
        progress: &mut dyn FnMut(f64) -> Flow,
    ) -> Result<ExecutionReport, PluginError> {
        lock(&self.world)?.execute(trajectory, progress)
    }

    fn stop(&mut self) -> Result<(), PluginError> {
        lock(&self.world)?.hold();
        Ok(())
    }

    fn reset(&mut self, request: &ResetRequest) -> Result<(), PluginError> {
        lock(&self.world)?.reset(request)
    }

    fn query(&mut self, question: &serde_json::Value) -> Result<serde_json::Value, PluginError> {
        lock(&self.world)?.query(question)
    }
}

/// Ground truth of the world's objects.
pub struct SimPerception {
    world: World,
}

impl Open for SimPerception {
    fn open(config: &serde_json::Value) -> Result<Self, PluginError> {
        Ok(SimPerception {
            world: open_world(config, false)?,
        })
    }
}

impl Perception for SimPerception {
    fn observe(&mut self) -> Result<Observation, PluginError> {
        Ok(lock(&self.world)?.observe())
    }
}

export_plugin!(name: "mujoco", driver: SimDriver, perception: SimPerception);
