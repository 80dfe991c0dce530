//! The simulator as the rest of the system uses it: opening a simulated robot, putting
//! it in a scene file's state, and the replay that validates augmented data.

use std::collections::BTreeMap;

use drom_core::Waypoint;
use drom_core::robot::RobotSpec;
use drom_core::skill::Skill;
use drom_host::plugin::SearchPath;
use drom_host::robot::Robot;
use drom_host::rollout::{SimSkill, first_feasible};
use drom_host::timing::TimingOptions;
use drom_plugin_sdk::Driver;
use drom_script::{FailureCategory, Verdict};

use crate::SessionError;

/// Opens a robot's driver, with a hint when the plugin is not built.
pub fn open_robot(spec: &RobotSpec) -> Result<Robot, SessionError> {
    Robot::open(spec, &SearchPath::from_env()).map_err(|error| {
        SessionError::Robot(format!(
            "{error}: the robot's plugins must be built next to `drom` (`cargo build --release -p drom-plugin-mujoco`) or found on DROM_PLUGIN_PATH"
        ))
    })
}

/// Puts a simulator in the state a scene file describes: the scene with a drawer if the
/// file has one, the file's objects the simulator knows at their poses. Returns the ids
/// it could not place.
pub fn reset_to_scene(
    robot: &mut Robot,
    scene: &drom_core::SceneFile,
) -> Result<Vec<String>, SessionError> {
    let name = if scene.scene.of_kind("drawer").next().is_some() {
        "drawer"
    } else {
        "cubes"
    };
    let inventory = drom_host::rollout::Inventory::of(robot, name).map_err(SessionError::Robot)?;
    let known: Vec<&String> = inventory.objects.values().flatten().collect();
    let mut skipped = Vec::new();
    let mut objects = Vec::new();
    for object in &scene.scene.objects {
        if !known.contains(&&object.id.0) {
            skipped.push(object.id.0.clone());
            continue;
        }
        let p = object.pose.position;
        objects.push(drom_plugin_sdk::ObjectState {
            id: object.id.0.clone(),
            kind: object.kind.clone(),
            pose: [p[0], p[1], p[2], object.pose.yaw_rad.to_degrees()],
        });
    }
    robot
        .driver
        .reset(&drom_plugin_sdk::ResetRequest::new(name, objects, 0))
        .map_err(|e| SessionError::Robot(format!("simulator reset: {e}")))?;
    Ok(skipped)
}

/// Bumped when what the replay checks changes, so entries it validated are rebuilt.
const REPLAY_VERSION: u32 = 2;

/// The paper's validation of augmented data in simulation, for `drom augment` and
/// `drom train`: every trajectory of a skill with a `simulation:` section is checked by
/// the executor's feasibility (IK over the URDF from the simulator's start configuration,
/// joint limits and speeds) and then run in the simulator and judged by `success.rhai`.
///
/// The simulator sets objects only at the heights they rest at (cubes on the table, the
/// drawer at its cabinet's), while augmentation also varies heights. A trajectory drawn at
/// another height is checked for feasibility as drawn, then run shifted vertically with
/// its objects to the simulator's heights: contact depends on the path relative to the
/// objects. Where even that shifted path is out of reach, or its objects would need
/// different shifts, feasibility alone decides.
pub struct SimReplay<'a> {
    /// The robots whose simulators replay the trajectories.
    pub robots: &'a drom_core::robot::RobotSet,
}

impl drom_dataset::Replay for SimReplay<'_> {
    fn tag(&self, skill: &Skill) -> Option<String> {
        skill.spec.simulation.as_ref()?;
        self.robots.get(&skill.spec.robot)?;
        Some(format!("sim-replay-v{REPLAY_VERSION}"))
    }

    /// The trajectories' two halves run at once, each in a simulator of its own: one
    /// skill's 300 replays took 275 s on one core. Each replay resets the simulator with
    /// its own index as the seed, so the verdicts do not depend on the cut.
    fn replay(
        &self,
        skill: &Skill,
        samples: &drom_dmp::SkillSamples,
    ) -> Result<Vec<Option<String>>, String> {
        let n = samples.trajectories.len();
        let at = n.div_ceil(2);
        let (first, second) = rayon::join(
            || self.replay_range(skill, samples, 0..at),
            || self.replay_range(skill, samples, at..n),
        );
        let mut verdicts = first?;
        verdicts.extend(second?);
        Ok(verdicts)
    }
}

impl SimReplay<'_> {
    /// [`drom_dataset::Replay::replay`] for the trajectories at `range`, in one simulator.
    fn replay_range(
        &self,
        skill: &Skill,
        samples: &drom_dmp::SkillSamples,
        range: std::ops::Range<usize>,
    ) -> Result<Vec<Option<String>>, String> {
        if range.is_empty() {
            return Ok(Vec::new());
        }
        let spec = self
            .robots
            .get(&skill.spec.robot)
            .ok_or_else(|| format!("robot `{}` is not loaded", skill.spec.robot))?;
        let mut robot = open_robot(spec).map_err(|e| e.to_string())?;
        let sim = SimSkill::new(skill).map_err(|e| e.to_string())?;
        let resting_z = sim.resting_z(&mut robot).map_err(|e| e.to_string())?;
        let kinds: Vec<&str> = skill.spec.objects.iter().map(|o| o.kind.as_str()).collect();
        let timing = TimingOptions::default();
        let unfeasible = || Some(FailureCategory::UnfeasibleTrajectory.name().to_string());
        let mut verdicts = Vec::with_capacity(range.len());
        for (index, (trajectory, objects)) in samples
            .trajectories
            .iter()
            .zip(&samples.contexts)
            .enumerate()
            .skip(range.start)
            .take(range.len())
        {
            let seed = index as u64;
            // One vertical shift must bring every resting object to its simulated height.
            let shifts: Vec<f64> = objects
                .iter()
                .zip(&kinds)
                .filter_map(|(o, kind)| resting_z.get(*kind).map(|z| z - o.position[2]))
                .collect();
            let shift = shifts.first().copied().unwrap_or(0.0);
            let common_shift = shifts.iter().all(|s| (s - shift).abs() < 1e-3);
            let settled: Vec<drom_core::ObjectPose> = objects
                .iter()
                .map(|o| drom_core::ObjectPose {
                    position: [o.position[0], o.position[1], o.position[2] + shift],
                    yaw_rad: o.yaw_rad,
                })
                .collect();
            let drawn = trajectory.waypoints();
            let Some(as_drawn) = self.set_up(&sim, &mut robot, &settled, drawn, &timing, seed)
            else {
                verdicts.push(unfeasible());
                continue;
            };
            let run = if shift.abs() < 1e-9 {
                Some(as_drawn)
            } else if common_shift {
                let shifted: Vec<Waypoint> = drawn
                    .iter()
                    .map(|w| {
                        let mut w = *w;
                        w.0[2] += shift;
                        w
                    })
                    .collect();
                self.set_up(&sim, &mut robot, &settled, &shifted, &timing, seed)
            } else {
                None
            };
            // Feasible as drawn; where the shifted copy cannot be set up, that decides.
            let Some((ids, before, timed)) = run else {
                verdicts.push(None);
                continue;
            };
            let outcome = sim
                .run(&mut robot, ids, &before, &timed)
                .map_err(|e| e.to_string())?;
            verdicts.push(match outcome.verdict {
                Verdict::Success => None,
                Verdict::Failure { category, .. } => Some(category.name().to_string()),
            });
        }
        Ok(verdicts)
    }

    /// Resets the simulator to `waypoints`' first pose with `objects` and times them
    /// from the arm's configuration there: `None` when either is not possible.
    #[allow(clippy::type_complexity)]
    fn set_up(
        &self,
        sim: &SimSkill,
        robot: &mut Robot,
        objects: &[drom_core::ObjectPose],
        waypoints: &[Waypoint],
        timing: &TimingOptions,
        seed: u64,
    ) -> Option<(
        BTreeMap<String, String>,
        serde_json::Value,
        drom_plugin_sdk::TimedTrajectory,
    )> {
        let first = waypoints.first()?;
        let (ids, before) = sim
            .reset(robot, objects, start_pose(first), first.gripper(), seed)
            .ok()?;
        let joints = robot.driver.state().map(|s| s.joints).unwrap_or_default();
        let (timed, _) = first_feasible(robot, [waypoints], &joints, timing).ok()?;
        Some((ids, before, timed))
    }
}

/// A waypoint's pose as the simulator's reset takes it, `[x, y, z, qx, qy, qz, qw]`.
pub fn start_pose(waypoint: &Waypoint) -> [f64; 7] {
    std::array::from_fn(|i| waypoint.0[i])
}
