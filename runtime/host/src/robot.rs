//! A robot as the host runs it: its driver (always behind the safety envelope), its
//! perception and its kinematics, opened from `robot.yaml`.

use drom_core::robot::{PluginUse, RobotSpec};

use crate::HostError;
use crate::envelope::{Guarded, SafetyEnvelope};
use crate::kinematics::Chain;
use crate::plugin::{Plugin, RemoteDriver, RemotePerception, SearchPath};
use crate::supervisor::{Deadlines, Stopper, Supervised};

/// An opened robot.
pub struct Robot {
    /// Its description.
    pub spec: RobotSpec,
    /// The driver, guarded by the envelope of `spec` (and its kinematics), on its own
    /// thread under the robot's deadlines.
    pub driver: Guarded<Supervised<RemoteDriver>>,
    /// Perception, when the robot declares one.
    pub perception: Option<RemotePerception>,
    /// Kinematics, when the robot declares them.
    pub chain: Option<Chain>,
}

/// The JSON config a plugin receives: the `config` of `robot.yaml`, plus `robot_folder`
/// (absolute) so the plugin can resolve its relative paths.
pub fn plugin_config(spec: &RobotSpec, plugin: &PluginUse) -> Result<serde_json::Value, HostError> {
    let mut config = serde_json::to_value(&plugin.config).map_err(|error| HostError::Robot {
        path: spec.path.clone(),
        message: format!("`{}` config is not JSON-compatible: {error}", plugin.plugin),
    })?;
    let folder = spec
        .path
        .parent()
        .map(|p| std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf()));
    match (&mut config, folder) {
        (serde_json::Value::Object(map), Some(folder)) => {
            map.insert(
                "robot_folder".to_string(),
                serde_json::Value::String(folder.display().to_string()),
            );
        }
        (serde_json::Value::Null, Some(folder)) => {
            config = serde_json::json!({"robot_folder": folder.display().to_string()});
        }
        _ => {}
    }
    Ok(config)
}

impl Robot {
    /// Loads the driver and perception plugins `spec` names from `search` and opens them.
    pub fn open(spec: &RobotSpec, search: &SearchPath) -> Result<Robot, HostError> {
        let driver_use = spec.driver.as_ref().ok_or_else(|| HostError::Robot {
            path: spec.path.clone(),
            message: "no `driver` declared: this robot can be planned for but not moved"
                .to_string(),
        })?;
        let driver_plugin = Plugin::find(&driver_use.plugin, search)?;
        let driver = driver_plugin.open_driver(&plugin_config(spec, driver_use)?)?;
        let perception = match &spec.perception {
            None => None,
            Some(use_) => {
                let plugin = if use_.plugin == driver_use.plugin {
                    driver_plugin.clone()
                } else {
                    Plugin::find(&use_.plugin, search)?
                };
                Some(plugin.open_perception(&plugin_config(spec, use_)?)?)
            }
        };
        let chain = spec.kinematics.as_ref().map(Chain::load).transpose()?;
        let envelope = SafetyEnvelope {
            workspace: spec.workspace,
            limits: spec.limits,
        };
        let supervised =
            Supervised::new(driver, Deadlines::of(&spec.limits)).map_err(|e| HostError::Call {
                plugin: driver_use.plugin.clone(),
                call: "open",
                error: drom_plugin_sdk::PluginError::failed(format!(
                    "cannot start the driver's thread: {e}"
                )),
            })?;
        let mut driver = Guarded::new(supervised, envelope);
        if let Some(chain) = &chain {
            driver = driver.with_chain(chain.clone());
        }
        Ok(Robot {
            spec: spec.clone(),
            driver,
            perception,
            chain,
        })
    }

    /// What stops this robot's motions: hand it to a Ctrl-C handler or a `:stop` command.
    pub fn stopper(&self) -> Stopper {
        self.driver.inner().stopper()
    }
}
