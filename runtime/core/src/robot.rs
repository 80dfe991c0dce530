//! Robot descriptions: `robots/<id>/robot.yaml`.
//!
//! A robot declares its workspace (the box every trajectory must stay in), its home pose,
//! its kinematics (a URDF and the TCP's offset from the URDF's tip link), speed limits, and
//! which plugins drive and perceive it.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::yaml_lines::{Step, check_range, field_location};
use crate::{Error, Pose};

/// An axis-aligned box in the robot base frame, metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aabb {
    /// Lower corner.
    pub min: [f64; 3],
    /// Upper corner.
    pub max: [f64; 3],
}

impl Aabb {
    /// Whether `point` is inside (bounds included).
    pub fn contains(&self, point: [f64; 3]) -> bool {
        (0..3).all(|i| point[i] >= self.min[i] && point[i] <= self.max[i])
    }
}

/// A robot as `robot.yaml` describes it.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotSpec {
    /// The robot's id, the folder name.
    pub id: String,
    /// One line for people.
    pub description: String,
    /// Every commanded TCP position must lie inside this box.
    pub workspace: Aabb,
    /// The TCP pose the robot rests at.
    pub home: Pose,
    /// The arm's kinematic model, when the robot declares one.
    pub kinematics: Option<KinematicsSpec>,
    /// Speed limits every trajectory must respect.
    pub limits: MotionLimits,
    /// The driver plugin, when the robot can move.
    pub driver: Option<PluginUse>,
    /// The perception plugin.
    pub perception: Option<PluginUse>,
    /// The file it came from.
    pub path: PathBuf,
}

/// Where a robot's kinematics come from.
#[derive(Debug, Clone, PartialEq)]
pub struct KinematicsSpec {
    /// The URDF, resolved against the robot's folder.
    pub urdf: PathBuf,
    /// The chain's first link.
    pub base_link: String,
    /// The chain's last link (the flange or hand).
    pub tip_link: String,
    /// The TCP in the tip link's frame.
    pub tcp_offset: Pose,
    /// Per joint, base to tip: the largest acceleration a trajectory may ask, rad/s²
    /// (`limits.joint_acceleration_rad_s2`); empty when not checked.
    pub max_acceleration_rad_s2: Vec<f64>,
    /// Per joint: the largest jerk, rad/s³ (`limits.joint_jerk_rad_s3`); empty when not
    /// checked.
    pub max_jerk_rad_s3: Vec<f64>,
}

/// Cartesian speed limits, checked on every timed trajectory before a driver sees it.
/// Joint speed limits come from the URDF.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionLimits {
    /// TCP speed, m/s.
    pub max_tcp_speed_m_s: f64,
    /// TCP angular speed, rad/s.
    pub max_tcp_angular_speed_rad_s: f64,
    /// Fraction of each joint's URDF speed limit a trajectory may use, (0, 1].
    pub joint_speed_fraction: f64,
    /// How far a trajectory's first waypoint may be from the measured TCP: metres and
    /// radians. A trajectory that starts elsewhere would jump the arm there.
    pub start_tolerance_m: f64,
    /// See [`MotionLimits::start_tolerance_m`].
    pub start_tolerance_rad: f64,
    /// How far the first waypoint's joints (by IK from the measured ones) may be from the
    /// measured joints, radians, per joint.
    pub start_joint_tolerance_rad: f64,
    /// The watchdog stops a motion planned for `d` seconds still running after
    /// `watchdog_factor × d + watchdog_slack_s` seconds.
    pub watchdog_factor: f64,
    /// See [`MotionLimits::watchdog_factor`].
    pub watchdog_slack_s: f64,
    /// Every other driver call must answer within this, seconds; one that does not is
    /// treated as hung.
    pub call_timeout_s: f64,
}

impl Default for MotionLimits {
    /// Conservative values for a collaborative arm next to people.
    fn default() -> MotionLimits {
        MotionLimits {
            max_tcp_speed_m_s: 0.5,
            max_tcp_angular_speed_rad_s: 1.5,
            joint_speed_fraction: 0.8,
            start_tolerance_m: 0.005,
            start_tolerance_rad: 3f64.to_radians(),
            start_joint_tolerance_rad: 5f64.to_radians(),
            watchdog_factor: 1.5,
            watchdog_slack_s: 2.0,
            call_timeout_s: 30.0,
        }
    }
}

/// A plugin and the config it is opened with.
#[derive(Debug, Clone, PartialEq)]
pub struct PluginUse {
    /// The plugin's name (`mujoco`): the host looks for `libdrom_plugin_<name>.so`.
    pub plugin: String,
    /// Handed to the plugin as JSON.
    pub config: serde_yaml::Value,
}

/// Robots that loaded, and the folders that did not.
#[derive(Debug, Default)]
pub struct RobotSet {
    /// Robots that loaded, sorted by id.
    pub robots: Vec<RobotSpec>,
    /// One error per folder that failed.
    pub errors: Vec<Error>,
}

impl RobotSet {
    /// The robot with this id.
    pub fn get(&self, id: &str) -> Option<&RobotSpec> {
        self.robots.iter().find(|robot| robot.id == id)
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RobotFile {
    id: String,
    description: String,
    workspace: BoxFile,
    home: HomeFile,
    #[serde(default)]
    kinematics: Option<KinematicsFile>,
    #[serde(default)]
    limits: Option<LimitsFile>,
    #[serde(default)]
    driver: Option<PluginFile>,
    #[serde(default)]
    perception: Option<PluginFile>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct KinematicsFile {
    urdf: String,
    base_link: String,
    tip_link: String,
    #[serde(default)]
    tcp_offset: Option<HomeFile>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct LimitsFile {
    max_tcp_speed_m_s: f64,
    max_tcp_angular_speed_deg_s: f64,
    joint_speed_fraction: f64,
    #[serde(default)]
    start_tolerance_mm: Option<f64>,
    #[serde(default)]
    start_tolerance_deg: Option<f64>,
    #[serde(default)]
    start_joint_tolerance_deg: Option<f64>,
    #[serde(default)]
    joint_acceleration_rad_s2: Option<Vec<f64>>,
    #[serde(default)]
    joint_jerk_rad_s3: Option<Vec<f64>>,
    #[serde(default)]
    watchdog_factor: Option<f64>,
    #[serde(default)]
    watchdog_slack_s: Option<f64>,
    #[serde(default)]
    call_timeout_s: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PluginFile {
    plugin: String,
    #[serde(default)]
    config: serde_yaml::Value,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct BoxFile {
    pub(crate) x: [f64; 2],
    pub(crate) y: [f64; 2],
    pub(crate) z: [f64; 2],
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct HomeFile {
    position: [f64; 3],
    rpy_deg: [f64; 3],
}

/// Loads every `*/robot.yaml` below `dir`.
pub fn load_robots(dir: &Path) -> RobotSet {
    let mut set = RobotSet::default();
    let entries = match std::fs::read_dir(dir) {
        Ok(entries) => entries,
        Err(e) => {
            set.errors.push(Error::io(dir, "cannot list robots", e));
            return set;
        }
    };
    let mut folders: Vec<PathBuf> = entries
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| p.is_dir())
        .collect();
    folders.sort();
    for folder in folders {
        match load_robot(&folder.join("robot.yaml")) {
            Ok(robot) => set.robots.push(robot),
            Err(error) => set.errors.push(error),
        }
    }
    set
}

/// Loads one `robot.yaml`.
pub fn load_robot(path: &Path) -> Result<RobotSpec, Error> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, "cannot read", e))?;
    let file: RobotFile = crate::yaml_lines::parse_yaml(path, &text)?;
    let workspace = check_box(path, &text, &[Step::Key("workspace")], &file.workspace)?;
    let rpy = file.home.rpy_deg.map(f64::to_radians);
    let folder = path.parent().unwrap_or(Path::new("."));
    let mut kinematics = file.kinematics.map(|k| KinematicsSpec {
        urdf: folder.join(k.urdf),
        base_link: k.base_link,
        tip_link: k.tip_link,
        tcp_offset: k.tcp_offset.map_or_else(Pose::identity, |offset| {
            Pose::from_xyz_rpy(offset.position, offset.rpy_deg.map(f64::to_radians))
        }),
        max_acceleration_rad_s2: Vec::new(),
        max_jerk_rad_s3: Vec::new(),
    });
    let limits = match file.limits {
        None => MotionLimits::default(),
        Some(limits) => {
            let at = [Step::Key("limits")];
            let positive = |name: &str, value: f64, max: f64| {
                if value.is_finite() && value > 0.0 && value <= max {
                    Ok(())
                } else {
                    Err(Error::invalid(
                        field_location(path, &text, &at, name),
                        format!("a number in (0, {max}]"),
                        value.to_string(),
                    ))
                }
            };
            positive("max_tcp_speed_m_s", limits.max_tcp_speed_m_s, 5.0)?;
            positive(
                "max_tcp_angular_speed_deg_s",
                limits.max_tcp_angular_speed_deg_s,
                720.0,
            )?;
            positive("joint_speed_fraction", limits.joint_speed_fraction, 1.0)?;
            let defaults = MotionLimits::default();
            let optional = |name: &str, value: Option<f64>, max: f64, default: f64| {
                value.map_or(Ok(default), |v| positive(name, v, max).map(|()| v))
            };
            let per_joint = |name: &str, values: Option<Vec<f64>>, max: f64| {
                let values = values.unwrap_or_default();
                for &value in &values {
                    positive(name, value, max)?;
                }
                if !values.is_empty() && kinematics.is_none() {
                    return Err(Error::invalid(
                        field_location(path, &text, &at, name),
                        "joint limits only with a `kinematics` section",
                        format!("{} values", values.len()),
                    ));
                }
                Ok(values)
            };
            let acceleration = per_joint(
                "joint_acceleration_rad_s2",
                limits.joint_acceleration_rad_s2,
                1e3,
            )?;
            let jerk = per_joint("joint_jerk_rad_s3", limits.joint_jerk_rad_s3, 1e6)?;
            if let Some(kinematics) = kinematics.as_mut() {
                kinematics.max_acceleration_rad_s2 = acceleration;
                kinematics.max_jerk_rad_s3 = jerk;
            }
            MotionLimits {
                watchdog_factor: match limits.watchdog_factor {
                    Some(factor) if !(1.0..=100.0).contains(&factor) => {
                        return Err(Error::invalid(
                            field_location(path, &text, &at, "watchdog_factor"),
                            "a number in [1, 100]",
                            factor.to_string(),
                        ));
                    }
                    Some(factor) => factor,
                    None => defaults.watchdog_factor,
                },
                watchdog_slack_s: optional(
                    "watchdog_slack_s",
                    limits.watchdog_slack_s,
                    600.0,
                    defaults.watchdog_slack_s,
                )?,
                call_timeout_s: optional(
                    "call_timeout_s",
                    limits.call_timeout_s,
                    3600.0,
                    defaults.call_timeout_s,
                )?,
                max_tcp_speed_m_s: limits.max_tcp_speed_m_s,
                max_tcp_angular_speed_rad_s: limits.max_tcp_angular_speed_deg_s.to_radians(),
                joint_speed_fraction: limits.joint_speed_fraction,
                start_tolerance_m: optional(
                    "start_tolerance_mm",
                    limits.start_tolerance_mm,
                    50.0,
                    defaults.start_tolerance_m * 1e3,
                )? * 1e-3,
                start_tolerance_rad: optional(
                    "start_tolerance_deg",
                    limits.start_tolerance_deg,
                    30.0,
                    defaults.start_tolerance_rad.to_degrees(),
                )?
                .to_radians(),
                start_joint_tolerance_rad: optional(
                    "start_joint_tolerance_deg",
                    limits.start_joint_tolerance_deg,
                    30.0,
                    defaults.start_joint_tolerance_rad.to_degrees(),
                )?
                .to_radians(),
            }
        }
    };
    let plugin_use = |file: PluginFile| PluginUse {
        plugin: file.plugin,
        config: file.config,
    };
    Ok(RobotSpec {
        id: file.id,
        description: file.description,
        workspace,
        home: Pose::from_xyz_rpy(file.home.position, rpy),
        kinematics,
        limits,
        driver: file.driver.map(plugin_use),
        perception: file.perception.map(plugin_use),
        path: path.to_path_buf(),
    })
}

pub(crate) fn check_box(
    path: &Path,
    text: &str,
    at: &[Step<'_>],
    file: &BoxFile,
) -> Result<Aabb, Error> {
    let axes = [("x", file.x), ("y", file.y), ("z", file.z)];
    for (name, [lo, hi]) in axes {
        check_range(path, text, at, name, [lo, hi])?;
    }
    Ok(Aabb {
        min: [file.x[0], file.y[0], file.z[0]],
        max: [file.x[1], file.y[1], file.z[1]],
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const ROBOT_YAML: &str = "id: arm
description: a test arm
workspace: {x: [0, 1], y: [-1, 1], z: [0, 1]}
home: {position: [0.3, 0, 0.4], rpy_deg: [180, 0, 0]}
limits:
  max_tcp_speed_m_s: 0.5
  max_tcp_angular_speed_deg_s: 90
  joint_speed_fraction: 0.8
driver:
  plugin: example
  config: {robot: arm}
";

    fn load(text: &str) -> Result<RobotSpec, Error> {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("robot.yaml");
        std::fs::write(&path, text).unwrap();
        load_robot(&path)
    }

    #[test]
    fn limits_and_plugins_load() {
        let robot = load(ROBOT_YAML).unwrap();
        assert_eq!(robot.limits.max_tcp_speed_m_s, 0.5);
        assert!((robot.limits.max_tcp_angular_speed_rad_s - 90f64.to_radians()).abs() < 1e-12);
        assert_eq!(robot.driver.unwrap().plugin, "example");
        assert_eq!(robot.perception, None);
        assert_eq!(robot.kinematics, None);
    }

    #[test]
    fn start_tolerances_default_and_are_bounded() {
        let robot = load(ROBOT_YAML).unwrap();
        assert!((robot.limits.start_tolerance_m - 0.005).abs() < 1e-12);
        assert!((robot.limits.start_joint_tolerance_rad - 5f64.to_radians()).abs() < 1e-12);
        let tight = ROBOT_YAML.replace(
            "joint_speed_fraction: 0.8\n",
            "joint_speed_fraction: 0.8\n  start_tolerance_mm: 2\n  start_joint_tolerance_deg: 1\n",
        );
        let robot = load(&tight).unwrap();
        assert!((robot.limits.start_tolerance_m - 0.002).abs() < 1e-12);
        assert!((robot.limits.start_joint_tolerance_rad - 1f64.to_radians()).abs() < 1e-12);
        let loose = ROBOT_YAML.replace(
            "joint_speed_fraction: 0.8\n",
            "joint_speed_fraction: 0.8\n  start_tolerance_mm: 200\n",
        );
        let error = load(&loose).unwrap_err();
        assert_eq!(
            error.location().field.as_deref(),
            Some("limits.start_tolerance_mm"),
            "{error}"
        );
        assert!(error.to_string().contains("(0, 50]"), "{error}");
    }

    #[test]
    fn joint_dynamics_and_deadlines_load_and_are_checked() {
        let robot = load(ROBOT_YAML).unwrap();
        assert_eq!(robot.limits.watchdog_factor, 1.5);
        assert_eq!(robot.limits.call_timeout_s, 30.0);
        let with_kinematics = ROBOT_YAML.replace(
            "limits:\n",
            "kinematics: {urdf: arm.urdf, base_link: base, tip_link: tip}\nlimits:\n",
        );
        let dynamics = with_kinematics.replace(
            "joint_speed_fraction: 0.8\n",
            "joint_speed_fraction: 0.8\n  joint_acceleration_rad_s2: [10, 5]\n  joint_jerk_rad_s3: [100, 50]\n  watchdog_factor: 2\n  watchdog_slack_s: 0.5\n",
        );
        let robot = load(&dynamics).unwrap();
        let kinematics = robot.kinematics.unwrap();
        assert_eq!(kinematics.max_acceleration_rad_s2, vec![10.0, 5.0]);
        assert_eq!(kinematics.max_jerk_rad_s3, vec![100.0, 50.0]);
        assert_eq!(
            (robot.limits.watchdog_factor, robot.limits.watchdog_slack_s),
            (2.0, 0.5)
        );
        let field = |text: &str| {
            let error = load(text).unwrap_err();
            (error.location().field.clone(), error.to_string())
        };
        let (at, message) = field(&dynamics.replace("[10, 5]", "[10, -5]"));
        assert_eq!(
            at.as_deref(),
            Some("limits.joint_acceleration_rad_s2"),
            "{message}"
        );
        // Without kinematics there is no joint to limit.
        let (at, message) = field(&ROBOT_YAML.replace(
            "joint_speed_fraction: 0.8\n",
            "joint_speed_fraction: 0.8\n  joint_jerk_rad_s3: [100]\n",
        ));
        assert_eq!(at.as_deref(), Some("limits.joint_jerk_rad_s3"), "{message}");
        assert!(message.contains("kinematics"), "{message}");
        // A watchdog that would stop motions before their end.
        let (at, message) = field(&dynamics.replace("watchdog_factor: 2", "watchdog_factor: 0.5"));
        assert_eq!(at.as_deref(), Some("limits.watchdog_factor"), "{message}");
        assert!(message.contains("[1, 100]"), "{message}");
    }

    #[test]
    fn a_limit_out_of_range_names_file_line_and_field() {
        let error =
            load(&ROBOT_YAML.replace("joint_speed_fraction: 0.8", "joint_speed_fraction: 1.5"))
                .unwrap_err();
        let location = error.location();
        assert!(location.path.ends_with("robot.yaml"));
        assert_eq!(location.line, Some(8), "{error}");
        assert_eq!(
            location.field.as_deref(),
            Some("limits.joint_speed_fraction"),
            "{error}"
        );
        assert!(error.to_string().contains("(0, 1]"), "{error}");
    }

    #[test]
    fn an_unknown_plugin_key_is_refused() {
        let error =
            load(&ROBOT_YAML.replace("  plugin: example", "  plugin: example\n  library: x.so"))
                .unwrap_err();
        assert!(
            error.to_string().contains("unknown field `library`"),
            "{error}"
        );
    }
}
