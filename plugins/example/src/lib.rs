//! The smallest complete DROM plugin, and the one `plugins/README.md` walks through.
//!
//! `kinematic` follows a trajectory exactly, in real time scaled by `time_scale` (0 for
//! instant), reporting progress every control tick; `fixed` perception reports the
//! objects listed in its config.
//!
//! ```yaml
//! # robots/<robot>/robot.yaml
//! driver:
//!   plugin: example
//!   config: {robot: panda, joints: 7, time_scale: 0.0}
//! perception:
//!   plugin: example
//!   config: {objects: [{id: red, type: cube, pose: [0.4, 0.0, 0.0, 0.0]}]}
//! ```

use drom_plugin_sdk::{
    Driver, ExecutionReport, Flow, JointInfo, ObjectState, Observation, Open, Perception,
    PluginError, RobotDescription, RobotState, TimedTrajectory, export_plugin,
};
use serde::Deserialize;

/// Control rate of the kinematic driver, Hz.
const RATE_HZ: f64 = 100.0;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct DriverConfig {
    robot: String,
    /// The host names the robot's folder to every plugin; this one needs no files.
    #[serde(default)]
    #[allow(dead_code)]
    robot_folder: Option<String>,
    #[serde(default = "default_joints")]
    joints: usize,
    /// Wall-clock seconds per trajectory second; 0 runs instantly.
    #[serde(default)]
    time_scale: f64,
    /// Where the TCP starts, `[px, py, pz, qx, qy, qz, qw]`.
    #[serde(default = "default_tcp")]
    tcp: [f64; 7],
    /// Fault injection for tests: the first trajectory stops this many seconds in and
    /// `execute` fails, the arm left where it stopped (as a real arm's reflex would).
    #[serde(default)]
    fail_once_at_s: Option<f64>,
    /// Fault injection for tests: the first `execute` sleeps this many wall-clock seconds
    /// before it starts, reporting no progress (a hung controller connection).
    #[serde(default)]
    hang_once_s: Option<f64>,
}

fn default_joints() -> usize {
    7
}

fn default_tcp() -> [f64; 7] {
    [0.3, 0.0, 0.45, 1.0, 0.0, 0.0, 0.0]
}

/// A driver without dynamics: the TCP is exactly where the trajectory says.
pub struct Kinematic {
    config: DriverConfig,
    state: RobotState,
    failed_once: bool,
    hung_once: bool,
    /// How many times `stop` was called, for `{"stops": true}`.
    stops: u64,
}

fn parse<T: serde::de::DeserializeOwned>(config: &serde_json::Value) -> Result<T, PluginError> {
    serde_json::from_value(config.clone())
        .map_err(|error| PluginError::invalid(format!("config: {error}")))
}

impl Open for Kinematic {
    fn open(config: &serde_json::Value) -> Result<Self, PluginError> {
        let config: DriverConfig = parse(config)?;
        if !(config.time_scale >= 0.0 && config.time_scale.is_finite()) {
            return Err(PluginError::invalid("config: `time_scale` must be ≥ 0"));
        }
        let state = RobotState {
            tcp: config.tcp,
            gripper: -1.0,
            joints: vec![0.0; config.joints],
            time_s: 0.0,
        };
        Ok(Kinematic {
            config,
            state,
            failed_once: false,
            hung_once: false,
            stops: 0,
        })
    }
}

impl Driver for Kinematic {
    fn describe(&self) -> Result<RobotDescription, PluginError> {
        Ok(RobotDescription {
            robot: self.config.robot.clone(),
            joints: (1..=self.config.joints)
                .map(|i| JointInfo {
                    name: format!("joint{i}"),
                    lower: -std::f64::consts::PI,
                    upper: std::f64::consts::PI,
                    max_velocity: 2.0,
                })
                .collect(),
            control_rate_hz: RATE_HZ,
            simulated: true,
        })
    }

    fn state(&mut self) -> Result<RobotState, PluginError> {
        Ok(self.state.clone())
    }

    fn execute(
        &mut self,
        trajectory: &TimedTrajectory,
        progress: &mut dyn FnMut(f64) -> Flow,
    ) -> Result<ExecutionReport, PluginError> {
        if let Some(seconds) = self.config.hang_once_s
            && !self.hung_once
        {
            self.hung_once = true;
            std::thread::sleep(std::time::Duration::from_secs_f64(seconds));
        }
        let duration = trajectory.duration_s();
        let ticks = (duration * RATE_HZ).ceil().max(1.0) as usize;
        let started = self.state.time_s;
        for tick in 0..=ticks {
            let t = (tick as f64 / RATE_HZ).min(duration);
            let sample = trajectory.at(t);
            self.state.tcp.copy_from_slice(&sample[1..8]);
            self.state.gripper = sample[8];
            self.state.time_s = started + t;
            if self.config.time_scale > 0.0 {
                std::thread::sleep(std::time::Duration::from_secs_f64(
                    self.config.time_scale / RATE_HZ,
                ));
            }
            if let Some(at) = self.config.fail_once_at_s
                && !self.failed_once
                && t >= at
            {
                self.failed_once = true;
                return Err(PluginError::failed(format!(
                    "injected fault: stopped at {t:.2} s of {duration:.2} s"
                )));
            }
            let fraction = if duration > 0.0 { t / duration } else { 1.0 };
            if progress(fraction) == Flow::Cancel {
                return Err(PluginError::cancelled(format!(
                    "cancelled at {t:.2} s of {duration:.2} s"
                )));
            }
        }
        Ok(ExecutionReport {
            duration_s: duration,
            max_tracking_error_m: 0.0,
            end: self.state.clone(),
            collisions: Vec::new(),
        })
    }

    fn stop(&mut self) -> Result<(), PluginError> {
        self.stops += 1;
        Ok(())
    }

    /// `{"stops": true}`: how many times the host called `stop`.
    fn query(&mut self, question: &serde_json::Value) -> Result<serde_json::Value, PluginError> {
        if question.get("stops").is_some() {
            return Ok(serde_json::json!({"stops": self.stops}));
        }
        Err(PluginError::unsupported("query (only {\"stops\": true})"))
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PerceptionConfig {
    #[serde(default)]
    objects: Vec<ObjectState>,
    #[serde(default)]
    #[allow(dead_code)]
    robot_folder: Option<String>,
}

/// Perception that sees exactly what its config lists.
pub struct Fixed {
    objects: Vec<ObjectState>,
}

impl Open for Fixed {
    fn open(config: &serde_json::Value) -> Result<Self, PluginError> {
        let config: PerceptionConfig = parse(config)?;
        Ok(Fixed {
            objects: config.objects,
        })
    }
}

impl Perception for Fixed {
    fn observe(&mut self) -> Result<Observation, PluginError> {
        Ok(Observation {
            objects: self.objects.clone(),
            time_s: 0.0,
        })
    }
}

export_plugin!(name: "example", driver: Kinematic, perception: Fixed);
