//! Robot descriptions: `robots/<id>/robot.yaml`.
//!
//! For now a robot declares its workspace (the box every trajectory must stay in) and its
//! home pose; drivers and limits arrive with the plugin host.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::yaml_lines::{Step, check_range};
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
    /// The file it came from.
    pub path: PathBuf,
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
    let file: RobotFile = crate::skill::parse_yaml(path, &text)?;
    let workspace = check_box(path, &text, &[Step::Key("workspace")], &file.workspace)?;
    let rpy = file.home.rpy_deg.map(f64::to_radians);
    Ok(RobotSpec {
        id: file.id,
        description: file.description,
        workspace,
        home: Pose::from_xyz_rpy(file.home.position, rpy),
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
