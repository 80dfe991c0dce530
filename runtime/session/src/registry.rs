//! Skills and robots, loaded once and handed to every part of a session.

use std::path::Path;

use drom_core::Pose;
use drom_core::SceneFile;
use drom_core::robot::{RobotSet, load_robots};
use drom_core::skill::{SkillSet, load_skills};
use drom_planner::World;
use drom_script::{ScriptHost, SkillSignature};

use crate::SessionError;

/// The robots and skills of a session. A folder that does not load is in `errors` (of
/// the robot or skill set) and the others are served.
#[derive(Debug)]
pub struct Registry {
    /// `robots/<id>/robot.yaml`.
    pub robots: RobotSet,
    /// `skills/<id>/`.
    pub skills: SkillSet,
}

impl Registry {
    /// Loads `robots_dir`, then `skills_dir` against those robots.
    pub fn load(skills_dir: &Path, robots_dir: &Path) -> Result<Registry, SessionError> {
        if !skills_dir.is_dir() {
            return Err(SessionError::NoSkillsFolder(skills_dir.to_path_buf()));
        }
        let robots = load_robots(robots_dir);
        let skills = load_skills(skills_dir, &robots);
        Ok(Registry { robots, skills })
    }

    /// A copy of what loaded, without the load errors (a long-lived source or a thread
    /// keeps it; the errors stay with the registry that reports them).
    pub fn loaded(&self) -> Registry {
        Registry {
            robots: RobotSet {
                robots: self.robots.robots.clone(),
                errors: Vec::new(),
            },
            skills: SkillSet {
                skills: self.skills.skills.clone(),
                errors: Vec::new(),
            },
        }
    }

    /// Every load error, `path:line: field: what`, robots first.
    pub fn errors(&self) -> Vec<String> {
        self.robots
            .errors
            .iter()
            .map(ToString::to_string)
            .chain(self.skills.errors.iter().map(|f| f.error.to_string()))
            .collect()
    }

    /// The symbolic world of `scene` with every skill of the registry.
    pub fn world(&self, scene: &SceneFile) -> World {
        let specs: Vec<_> = self.skills.skills.iter().map(|s| s.spec.clone()).collect();
        World::new(&specs, scene)
    }

    /// Where scripts start: the home pose of `robot`, or else of the robot most skills
    /// run on (ties go to the first id).
    pub fn home_pose(&self, robot: Option<&str>) -> Pose {
        let busiest = || {
            let mut counts = std::collections::BTreeMap::<&str, usize>::new();
            for skill in &self.skills.skills {
                *counts.entry(skill.spec.robot.as_str()).or_default() += 1;
            }
            counts
                .into_iter()
                .max_by(|a, b| a.1.cmp(&b.1).then(b.0.cmp(a.0)))
                .map(|(id, _)| id)
        };
        robot
            .or_else(busiest)
            .and_then(|id| self.robots.get(id))
            .or_else(|| self.robots.robots.first())
            .map_or_else(Pose::identity, |r| r.home)
    }

    /// A script host that knows every skill's signature, its scripts starting at
    /// [`Registry::home_pose`] of `robot`.
    pub fn script_host(&self, robot: Option<&str>) -> ScriptHost {
        let signatures = self
            .skills
            .skills
            .iter()
            .map(|s| SkillSignature::of(&s.spec))
            .collect();
        ScriptHost::new(signatures, self.home_pose(robot))
    }
}
