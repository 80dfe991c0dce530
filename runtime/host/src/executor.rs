//! The executor scripts run on when a robot is attached: for each skill call, perception
//! gives the scene, the trajectory source gives candidates (best first), the first one
//! that is feasible and inside the safety envelope is sent to the driver, and on a
//! simulator the skill's `success.rhai` judges the result.

use std::collections::BTreeMap;

use drom_core::skill::{Frame, Skill, StartFrame};
use drom_core::{ObjectId, ObjectPose, Pose, Scene, SceneObject, Waypoint};
use drom_plugin_sdk::{Driver, Perception, RobotState};
use drom_script::{Executor, Outcome, SkillCall, SuccessCheck, Verdict, slot_objects};
use serde_json::json;

use crate::robot::Robot;
use crate::rollout::first_feasible;
use crate::timing::TimingOptions;

/// A hand this close to a skill's start distribution starts the skill from where it is.
const APPROACH_TOLERANCE_M: f64 = 0.003;
const APPROACH_TOLERANCE_RAD: f64 = 2.0 * std::f64::consts::PI / 180.0;
/// Approaches that turn the hand more than this go by way of the robot's home pose.
const VIA_HOME_TURN_RAD: f64 = 45.0 * std::f64::consts::PI / 180.0;
/// Largest joint step between the poses of a move home: fine enough that IK tracking the
/// poses stays on the joint-space line.
const HOME_JOINT_STEP_RAD: f64 = 0.02;

/// What happens before a call asks for candidates.
enum Approach {
    /// Plan from where the hand now is (inside the skill's start distribution, or moved
    /// there); what was done, for the call's detail.
    FromHere(String),
    /// The hand holds the object the skill starts at, off the demonstrated grasp: plan
    /// from `nominal` and carry every waypoint through `grasp_offset` (nominal → actual
    /// hand pose, in the hand's frame).
    Regrip {
        nominal: Pose,
        grasp_offset: Pose,
        detail: String,
    },
}

/// Draws per call by default: 10 candidates all infeasible is common at the edge of a
/// skill's range, 30 much less so, and a draw costs a second or two.
pub const DEFAULT_DRAWS: usize = 3;

/// Candidate trajectories for a call in a scene from a start pose, best first.
pub type CandidateSource =
    Box<dyn FnMut(&SkillCall, &Scene, &Waypoint) -> Result<Vec<Vec<Waypoint>>, String> + Send>;

/// One executed call, for reports.
#[derive(Debug, Clone)]
pub struct Executed {
    /// The call.
    pub call: SkillCall,
    /// Its outcome.
    pub outcome: Outcome,
    /// The trajectory sent, `[t, pose, g]` samples; empty when none was feasible.
    pub samples: Vec<[f64; 9]>,
    /// Every candidate considered, best first.
    pub candidates: Vec<Vec<Waypoint>>,
    /// The arm's joints when the trajectory was sent; empty when none was.
    pub start_joints: Vec<f64>,
}

/// The world at one instant, as a live view draws it.
#[derive(Debug)]
pub struct Moment<'a> {
    /// The objects.
    pub scene: &'a Scene,
    /// The hand.
    pub tcp: Pose,
    /// The gripper as last commanded, −1 open / +1 closed.
    pub gripper: f64,
    /// The arm as a line through its joints, base to TCP; empty without kinematics.
    pub arm: Vec<[f64; 3]>,
    /// The simulator's picture of it, when the executor writes frames.
    pub picture: Option<&'a std::path::Path>,
}

/// The arm along an executed call: its line at sample times (seconds from the call's
/// start), fine enough to animate.
pub type ArmMotion = Vec<(f64, Vec<[f64; 3]>)>;

/// What a live view (a rerun recording, say) is told as the executor runs.
pub trait Observer: Send {
    /// The world before the first call.
    fn start(&mut self, moment: &Moment<'_>);
    /// A call done or refused: what was considered and sent, the arm on the way, and the
    /// world after.
    fn call(&mut self, executed: &Executed, motion: &ArmMotion, after: &Moment<'_>);
}

/// Arm frames per call an observer is given at most: smooth enough to watch, cheap to solve.
const OBSERVED_ARM_FRAMES: usize = 60;

/// Runs skill calls on a robot.
pub struct RobotExecutor {
    robot: Robot,
    skills: Vec<Skill>,
    checks: BTreeMap<String, SuccessCheck>,
    source: CandidateSource,
    timing: TimingOptions,
    state: RobotState,
    /// The gripper as last commanded, −1 open / +1 closed. The driver's measured opening
    /// cannot stand in for it: fingers closed on a 5 cm cube are still half open.
    gripper: f64,
    /// Whether the hand is known to be empty: the gripper open at the start, or the
    /// last call's skill leaves it empty by its own semantics ([`leaves_hand_empty`]).
    hand_known_empty: bool,
    scene: Scene,
    /// Whether the driver is a simulator (success checks and pictures), asked once.
    simulated: bool,
    /// How many times to ask the source for candidates when none of a draw is feasible.
    draws: usize,
    frames: Option<std::path::PathBuf>,
    /// The joints the arm started in, when its hand was then at the home pose: the home
    /// posture the skills' simulated starts share.
    home_joints: Option<Vec<f64>>,
    /// Every call executed, in order.
    pub log: Vec<Executed>,
    /// Pictures written (`frames`), in order.
    pub pictures: Vec<std::path::PathBuf>,
    observer: Option<Box<dyn Observer>>,
    started: bool,
}

/// A move's report, refused as `doing` when it failed or the arm touched anything.
/// The gripper a skill that starts with an empty hand starts with: as most of its
/// demonstrations do (a button is pressed with the fingers closed, a pick starts open).
/// `None` for a skill that may start holding something.
fn starting_gripper(skill: &Skill) -> Option<f64> {
    let hand_empty = skill
        .spec
        .requires
        .iter()
        .any(|literal| !literal.negated && literal.predicate == "hand_empty");
    if !hand_empty || skill.demos.is_empty() {
        return None;
    }
    let closed = skill
        .demos
        .iter()
        .filter(|demo| {
            demo.samples
                .first()
                .is_some_and(|sample| sample.gripper > 0.0)
        })
        .count();
    Some(if 2 * closed > skill.demos.len() {
        1.0
    } else {
        -1.0
    })
}

/// Whether a completed call of `skill` leaves the hand empty, by the skill's own
/// semantics: `hand_empty` among its effects, or required and not undone by them (a
/// button press).
fn leaves_hand_empty(skill: &Skill) -> bool {
    let has = |literals: &[drom_core::semantics::Literal], negated: bool| {
        literals
            .iter()
            .any(|literal| literal.predicate == "hand_empty" && literal.negated == negated)
    };
    has(&skill.spec.effects, false)
        || (has(&skill.spec.requires, false) && !has(&skill.spec.effects, true))
}

fn clear_of_collisions(
    report: Result<drom_plugin_sdk::ExecutionReport, String>,
    doing: &str,
) -> Result<(), String> {
    let report = report.map_err(|e| format!("{doing}: {e}"))?;
    if report.collisions.is_empty() {
        Ok(())
    } else {
        Err(format!(
            "{doing}, the arm hit {}",
            report.collisions.join(", ")
        ))
    }
}

fn scene_of(robot: &mut Robot) -> Result<Scene, String> {
    let Some(perception) = robot.perception.as_mut() else {
        return Ok(Scene::default());
    };
    let observation = perception
        .observe()
        .map_err(|e| format!("perception: {e}"))?;
    Ok(Scene {
        objects: observation
            .objects
            .into_iter()
            .map(|o| SceneObject {
                id: ObjectId(o.id),
                kind: o.kind,
                pose: ObjectPose {
                    position: [o.pose[0], o.pose[1], o.pose[2]],
                    yaw_rad: o.pose[3].to_radians(),
                },
            })
            .collect(),
    })
}

/// Before anything was commanded, fingers nearer closed than 6 cm of an 8 cm stroke (a
/// cube or a handle between them) count as closed.
fn initial_gripper(measured: f64) -> f64 {
    if measured > -0.5 { 1.0 } else { -1.0 }
}

fn pose_of(state: &RobotState) -> Pose {
    let t = state.tcp;
    Pose::from_xyz_quat([t[0], t[1], t[2]], [t[3], t[4], t[5], t[6]])
}

impl RobotExecutor {
    /// An executor for `robot`, judging calls of `skills` that have a `success.rhai` when
    /// the robot is simulated.
    pub fn new(
        mut robot: Robot,
        skills: Vec<Skill>,
        source: CandidateSource,
    ) -> Result<RobotExecutor, String> {
        let mut checks = BTreeMap::new();
        for skill in &skills {
            let path = skill.folder.join("success.rhai");
            if path.is_file() {
                checks.insert(skill.spec.id.0.clone(), SuccessCheck::load(&path)?);
            }
        }
        let state = robot.driver.state().map_err(|e| format!("driver: {e}"))?;
        let simulated = robot.driver.describe().is_ok_and(|d| d.simulated);
        let scene = scene_of(&mut robot)?;
        let gripper = initial_gripper(state.gripper);
        let at_home = pose_of(&state);
        let home_joints = (at_home.distance_m(&robot.spec.home) <= APPROACH_TOLERANCE_M
            && at_home.angle_rad(&robot.spec.home) <= APPROACH_TOLERANCE_RAD)
            .then(|| state.joints.clone());
        Ok(RobotExecutor {
            robot,
            skills,
            checks,
            source,
            timing: TimingOptions::default(),
            state,
            gripper,
            hand_known_empty: gripper < 0.0,
            scene,
            simulated,
            draws: DEFAULT_DRAWS,
            frames: None,
            home_joints,
            log: Vec::new(),
            pictures: Vec::new(),
            observer: None,
            started: false,
        })
    }

    /// Asks the candidate source up to `draws` times per call (at least once) while no
    /// candidate of a draw is feasible; a sampling source draws fresh noise each time.
    pub fn with_draws(mut self, draws: usize) -> RobotExecutor {
        self.draws = draws.max(1);
        self
    }

    /// On a simulator, writes a PNG of the world into `dir` before the first call and
    /// after every call (`step_00_start.png`, `step_01_pick_cube.png`, ...).
    pub fn with_frames(mut self, dir: std::path::PathBuf) -> RobotExecutor {
        self.frames = Some(dir);
        self
    }

    /// Tells `observer` the world before the first call and every call after it.
    pub fn with_observer(mut self, observer: Box<dyn Observer>) -> RobotExecutor {
        self.observer = Some(observer);
        self
    }

    /// The observer back, to keep it across runs.
    pub fn take_observer(&mut self) -> Option<Box<dyn Observer>> {
        self.observer.take()
    }

    fn moment<'a>(&'a self, picture: Option<&'a std::path::Path>) -> Moment<'a> {
        Moment {
            scene: &self.scene,
            tcp: pose_of(&self.state),
            gripper: self.gripper,
            arm: self
                .robot
                .chain
                .as_ref()
                .map(|chain| chain.link_origins(&self.state.joints))
                .unwrap_or_default(),
            picture,
        }
    }

    /// The arm along the trajectory `executed` sent, solved from the joints it started at.
    fn arm_motion(&self, executed: &Executed) -> ArmMotion {
        let Some(chain) = &self.robot.chain else {
            return Vec::new();
        };
        if executed.samples.is_empty() || executed.start_joints.len() != chain.dof() {
            return Vec::new();
        }
        let stride = executed.samples.len().div_ceil(OBSERVED_ARM_FRAMES).max(1);
        let mut joints = executed.start_joints.clone();
        let mut motion = Vec::new();
        for (index, sample) in executed.samples.iter().enumerate() {
            if index % stride != 0 && index + 1 != executed.samples.len() {
                continue;
            }
            let pose = Pose::from_xyz_quat(
                [sample[1], sample[2], sample[3]],
                [sample[4], sample[5], sample[6], sample[7]],
            );
            // A pose the solver misses still has its closest configuration: good enough
            // to draw.
            joints = chain
                .inverse(&pose, &joints)
                .unwrap_or_else(|(best, _)| best);
            motion.push((sample[0], chain.link_origins(&joints)));
        }
        motion
    }

    /// The picture written, if any.
    fn picture(&mut self, name: &str) -> Option<std::path::PathBuf> {
        let dir = self.frames.as_ref()?;
        if !self.simulated {
            return None;
        }
        if let Err(error) = std::fs::create_dir_all(dir) {
            tracing::warn!(%error, dir = %dir.display(), "cannot create the frames folder");
            return None;
        }
        let path = dir.join(format!("step_{:02}_{name}.png", self.pictures.len()));
        match self
            .robot
            .driver
            .query(&json!({"render": {"path": path.display().to_string()}}))
        {
            Ok(_) => {
                self.pictures.push(path.clone());
                Some(path)
            }
            Err(error) => {
                tracing::warn!(%error, "no picture");
                None
            }
        }
    }

    /// The robot.
    pub fn robot_mut(&mut self) -> &mut Robot {
        &mut self.robot
    }

    /// The robot and the candidate source back, for the next run.
    pub fn into_parts(self) -> (Robot, CandidateSource) {
        (self.robot, self.source)
    }

    /// Runs `trajectory` on the driver. After a failure the arm may have stopped
    /// anywhere on it: its state is read again before the error goes up, so whatever is
    /// planned next (a script's `catch { home() }`) starts from where the arm is.
    fn run_on_driver(
        &mut self,
        trajectory: &drom_plugin_sdk::TimedTrajectory,
    ) -> Result<drom_plugin_sdk::ExecutionReport, String> {
        match self
            .robot
            .driver
            .execute(trajectory, &mut |_| drom_plugin_sdk::Flow::Continue)
        {
            Ok(report) => Ok(report),
            Err(error) => Err(match self.refresh() {
                Ok(()) => format!("driver: {error}"),
                Err(unread) => format!("driver: {error}; and then {unread}"),
            }),
        }
    }

    fn refresh(&mut self) -> Result<(), String> {
        self.state = self
            .robot
            .driver
            .state()
            .map_err(|e| format!("driver: {e}"))?;
        self.scene = scene_of(&mut self.robot)?;
        Ok(())
    }

    /// Brings the hand to the middle of the skill's start distribution (where its
    /// training trajectories begin) when the previous call left it outside: after a pick
    /// the hand is wherever the cube was, turned with it, and a model conditioned on a
    /// start it never saw samples motions that jump. `starts`: the nearest start and the
    /// central one.
    fn approach(
        &mut self,
        skill: &str,
        starts: Option<(Pose, Pose)>,
        start_in_anchor: bool,
    ) -> Result<Approach, String> {
        let from = pose_of(&self.state);
        let Some((nearest, target)) = starts else {
            return Ok(Approach::FromHere(String::new()));
        };
        if from.distance_m(&nearest) <= APPROACH_TOLERANCE_M
            && from.angle_rad(&nearest) <= APPROACH_TOLERANCE_RAD
        {
            return Ok(Approach::FromHere(String::new()));
        }
        let (distance_m, angle_rad) = (from.distance_m(&target), from.angle_rad(&target));
        // A skill that starts at its object with the gripper closed starts holding it (a
        // handle), and moving there would drag the object. The grasp is rigid, so the
        // motion planned from the demonstrated grasp, carried through the actual one,
        // moves the object the same way.
        if start_in_anchor && self.gripper > 0.0 {
            return Ok(Approach::Regrip {
                nominal: target,
                grasp_offset: target.inverse().compose(&from),
                detail: format!(
                    "held {:.1} cm and {:.0}° off the demonstrated grasp, planned from it; ",
                    distance_m * 1e2,
                    angle_rad.to_degrees()
                ),
            });
        }
        // A large turn on the way, tracked in Cartesian space, can leave the arm's elbow
        // and wrist wherever the turn took them; home is a posture every skill starts well
        // from.
        let via_home = angle_rad > VIA_HOME_TURN_RAD;
        if via_home {
            let home = self.robot.spec.home;
            let report = self.move_home(&home);
            clear_of_collisions(report, &format!("going home before `{skill}`"))?;
        }
        let report = self.move_to(&target);
        clear_of_collisions(report, &format!("moving to the start of `{skill}`"))?;
        tracing::debug!(skill, joints = ?self.state.joints, tcp = ?self.state.tcp, "at the skill's start");
        Ok(Approach::FromHere(format!(
            "moved {:.1} cm and turned {:.0}° to the skill's start region{}; ",
            distance_m * 1e2,
            angle_rad.to_degrees(),
            if via_home { " by way of home" } else { "" }
        )))
    }

    /// Switches the gripper to `wanted` ([`starting_gripper`]) where the arm is, at rest.
    /// It is opened only when the hand is known to be empty: a script may call a pick
    /// while something is held, and opening would drop it.
    fn ready_gripper(&mut self, wanted: Option<f64>, id: &str) -> Result<String, String> {
        let Some(wanted) = wanted else {
            return Ok(String::new());
        };
        if (wanted > 0.0) == (self.gripper > 0.0) || (wanted < 0.0 && !self.hand_known_empty) {
            return Ok(String::new());
        }
        let here = pose_of(&self.state);
        let waypoints = [
            Waypoint::from_pose(&here, self.gripper),
            Waypoint::from_pose(&here, wanted),
            Waypoint::from_pose(&here, wanted),
        ];
        let report = self.send(&waypoints);
        clear_of_collisions(report, &format!("readying the gripper for `{id}`"))?;
        self.gripper = wanted;
        Ok(format!(
            "{} the gripper first, as the skill's demonstrations start; ",
            if wanted > 0.0 { "closed" } else { "opened" }
        ))
    }

    /// A straight Cartesian move from the current pose, gripper unchanged, timed within the
    /// robot's limits.
    fn move_to(&mut self, to: &Pose) -> Result<drom_plugin_sdk::ExecutionReport, String> {
        let from = pose_of(&self.state);
        let gripper = self.gripper;
        let n = 32;
        let waypoints: Vec<Waypoint> = (0..=n)
            .map(|k| {
                let s = k as f64 / n as f64;
                let pose = Pose {
                    position: from.position + (to.position - from.position) * s,
                    orientation: from.orientation.slerp(&to.orientation, s),
                };
                Waypoint::from_pose(&pose, gripper)
            })
            .collect();
        self.send(&waypoints)
    }

    /// Times `waypoints` within the robot's limits from the current joints, runs them and
    /// reads the new state.
    fn send(&mut self, waypoints: &[Waypoint]) -> Result<drom_plugin_sdk::ExecutionReport, String> {
        let (trajectory, _) =
            first_feasible(&self.robot, [waypoints], &self.state.joints, &self.timing)?;
        let report = self.run_on_driver(&trajectory)?;
        self.refresh()?;
        Ok(report)
    }

    /// To `home` along a straight line in joint space (to the posture the arm started in
    /// at home, else the home posture nearest the middle of the joint ranges), sent as
    /// the poses that line passes through. Home is far from where skills end, and a
    /// straight Cartesian line there from, say, a pulled drawer's handle folds the elbow
    /// onto its stop on the way.
    fn move_home(&mut self, home: &Pose) -> Result<drom_plugin_sdk::ExecutionReport, String> {
        let Some(chain) = &self.robot.chain else {
            return self.move_to(home);
        };
        let from = self.state.joints.clone();
        let to = match &self.home_joints {
            Some(joints) => joints.clone(),
            None => chain
                .inverse(home, &chain.mid_range())
                .map_err(|(_, (position, angle))| {
                    format!(
                        "home is out of reach ({:.1} mm, {:.1}° away)",
                        position * 1e3,
                        angle.to_degrees()
                    )
                })?,
        };
        if from.len() != to.len() {
            return self.move_to(home);
        }
        let widest = from
            .iter()
            .zip(&to)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        let n = ((widest / HOME_JOINT_STEP_RAD).ceil() as usize).max(8);
        let waypoints: Vec<Waypoint> = (0..=n)
            .map(|k| {
                let s = k as f64 / n as f64;
                let q: Vec<f64> = from.iter().zip(&to).map(|(a, b)| a + (b - a) * s).collect();
                Waypoint::from_pose(&chain.forward(&q), self.gripper)
            })
            .collect();
        self.send(&waypoints)
    }

    fn run_call(&mut self, call: &SkillCall, scene: &Scene) -> Result<Executed, String> {
        let skill = self
            .skills
            .iter()
            .find(|s| s.spec.id.0 == call.skill)
            .ok_or_else(|| format!("no skill `{}`", call.skill))?;
        if skill.spec.robot != self.robot.spec.id {
            return Err(format!(
                "skill `{}` is for the `{}` robot; the attached robot is `{}`: nothing moved",
                call.skill, skill.spec.robot, self.robot.spec.id
            ));
        }
        let slots = slot_objects(&skill.spec, &call.args, scene)?;
        // The slots' objects by id, for the success check.
        let mut ids: BTreeMap<String, String> = skill
            .spec
            .objects
            .iter()
            .zip(&slots)
            .map(|(slot, object)| (slot.name.clone(), object.id.0.clone()))
            .collect();
        let mut objects: Vec<ObjectPose> = slots.iter().map(|object| object.pose).collect();
        // A placing skill plans with its anchor moved to the first free spot.
        let here = pose_of(&self.state);
        let spot = match skill.spec.anchor {
            Frame::Object(slot) => slots.get(slot).and_then(|anchor| {
                let hand = [here.position.x, here.position.y, here.position.z];
                crate::placement::choose_spot(skill, anchor, scene, hand)
                    .map(|spot| spot.map(|spot| (slot, spot)))
            }),
            Frame::Base => None,
        }
        .transpose()?;
        let moved_scene;
        let scene = match &spot {
            Some((slot, spot)) => {
                objects[*slot] = spot.anchor;
                let mut moved = scene.clone();
                let anchor_id = &slots[*slot].id;
                for object in moved.objects.iter_mut().filter(|o| &o.id == anchor_id) {
                    object.pose = spot.anchor;
                }
                moved_scene = moved;
                &moved_scene
            }
            None => scene,
        };
        let start_in_anchor = skill.spec.augmentation.start.frame == StartFrame::Anchor;
        let start_gripper = starting_gripper(skill);
        let empties_hand = leaves_hand_empty(skill);
        let nearest = skill.nearest_start(&objects, &here);
        let central = skill.central_start(&objects, &here);
        let approach = self.approach(&call.skill, nearest.zip(central), start_in_anchor)?;
        let (start, grasp_offset, approach) = match approach {
            Approach::FromHere(detail) => {
                let readied = self.ready_gripper(start_gripper, &call.skill)?;
                (pose_of(&self.state), None, format!("{detail}{readied}"))
            }
            Approach::Regrip {
                nominal,
                grasp_offset,
                detail,
            } => (nominal, Some(grasp_offset), detail),
        };
        tracing::debug!(skill = %call.skill, here = ?here, start = ?start, regrip = grasp_offset.is_some(), gripper = self.gripper, approach, "planning from");
        let start = Waypoint::from_pose(&start, self.gripper);
        let mut candidates: Vec<Vec<Waypoint>> = Vec::new();
        let mut refusals = Vec::new();
        let mut chosen = None;
        for draw in 1..=self.draws {
            let drawn = match (self.source)(call, scene, &start) {
                Ok(drawn) => drawn,
                Err(why) => {
                    refusals.push(format!("draw {draw}: {why}"));
                    continue;
                }
            };
            // Planned from the demonstrated grasp, each waypoint carried through the
            // actual one.
            let drawn: Vec<Vec<Waypoint>> = match &grasp_offset {
                Some(offset) => drawn
                    .iter()
                    .map(|candidate| {
                        candidate
                            .iter()
                            .map(|w| Waypoint::from_pose(&w.pose().compose(offset), w.gripper()))
                            .collect()
                    })
                    .collect(),
                None => drawn,
            };
            let offset = candidates.len();
            let feasible = first_feasible(
                &self.robot,
                drawn.iter().map(Vec::as_slice),
                &self.state.joints,
                &self.timing,
            );
            candidates.extend(drawn);
            match feasible {
                Ok((trajectory, index)) => {
                    chosen = Some((trajectory, offset + index));
                    break;
                }
                Err(reasons) => refusals.push(format!("draw {draw}: {reasons}")),
            }
        }
        let (trajectory, index) = chosen.ok_or_else(|| {
            format!(
                "no feasible trajectory among {} candidates in {} draw{}: {}",
                candidates.len(),
                self.draws,
                if self.draws == 1 { "" } else { "s" },
                refusals.join("; ")
            )
        })?;
        let check = self
            .checks
            .get(&call.skill)
            .filter(|_| self.simulated)
            .cloned();
        let before = match &check {
            Some(_) => Some(
                self.robot
                    .driver
                    .query(&json!({"snapshot": true}))
                    .map_err(|e| format!("simulator: {e}"))?,
            ),
            None => None,
        };
        if let Some(held) = before
            .as_ref()
            .and_then(|b| b["gripper"]["holding"][0].as_str())
        {
            ids.insert("held".to_string(), held.to_string());
        }
        let start_joints = self.state.joints.clone();
        self.hand_known_empty = false;
        let report = self.run_on_driver(&trajectory)?;
        self.hand_known_empty = empties_hand;
        if let Some(last) = trajectory.samples().last() {
            self.gripper = if last[8] > 0.0 { 1.0 } else { -1.0 };
        }
        let mut detail = approach;
        if let Some((_, spot)) = &spot {
            detail.push_str(&format!("letting go at {}; ", spot.note));
        }
        detail.push_str(&format!(
            "candidate {} of {}, {:.1} s, tracking error ≤ {:.1} mm",
            index + 1,
            candidates.len(),
            report.duration_s,
            report.max_tracking_error_m * 1e3
        ));
        let mut success = true;
        if let (Some(check), Some(before)) = (check, before) {
            let after = self
                .robot
                .driver
                .query(&json!({"snapshot": true}))
                .map_err(|e| format!("simulator: {e}"))?;
            tracing::debug!(skill = call.skill, %before, %after, "the simulator around the call");
            let driver = &mut self.robot.driver;
            let mut wait = |seconds: f64| {
                driver
                    .query(&json!({"wait_s": seconds}))
                    .map_err(|e| e.to_string())
            };
            match check.evaluate(&ids, &before, &after, &mut wait)? {
                Verdict::Success => detail.push_str("; success check passed"),
                Verdict::Failure {
                    category,
                    detail: why,
                } => {
                    success = false;
                    detail.push_str(&format!("; {}: {why}", category.name()));
                }
            }
        }
        if !report.collisions.is_empty() {
            success = false;
            detail.push_str(&format!(
                "; collision: the arm hit {}",
                report.collisions.join(", ")
            ));
        }
        self.refresh()?;
        Ok(Executed {
            call: call.clone(),
            outcome: Outcome {
                success,
                detail,
                end_pose: Some(pose_of(&self.state)),
            },
            samples: trajectory.samples().to_vec(),
            candidates,
            start_joints,
        })
    }
}

impl Executor for RobotExecutor {
    fn execute(&mut self, call: &SkillCall, scene: &Scene) -> Result<Outcome, String> {
        if !self.started {
            self.started = true;
            let picture = self.picture("start");
            if let Some(mut observer) = self.observer.take() {
                observer.start(&self.moment(picture.as_deref()));
                self.observer = Some(observer);
            }
        }
        let executed = self.run_call(call, scene);
        let picture = self.picture(&call.skill);
        let result = match &executed {
            Ok(executed) => Ok(executed.outcome.clone()),
            Err(error) => Err(error.clone()),
        };
        let executed = executed.unwrap_or_else(|error| Executed {
            call: call.clone(),
            outcome: Outcome {
                success: false,
                detail: error,
                end_pose: None,
            },
            samples: Vec::new(),
            candidates: Vec::new(),
            start_joints: Vec::new(),
        });
        if let Some(mut observer) = self.observer.take() {
            let motion = self.arm_motion(&executed);
            observer.call(&executed, &motion, &self.moment(picture.as_deref()));
            self.observer = Some(observer);
        }
        self.log.push(executed);
        result
    }

    fn home(&mut self) -> Result<(), String> {
        let home = self.robot.spec.home;
        let report = self.move_home(&home)?;
        if !report.collisions.is_empty() {
            tracing::warn!(hit = ?report.collisions, "the arm touched something on its way home");
        }
        Ok(())
    }

    fn robot_pose(&self) -> Pose {
        pose_of(&self.state)
    }

    fn gripper(&self) -> f64 {
        self.gripper
    }

    fn scene(&self) -> Scene {
        self.scene.clone()
    }
}

#[cfg(test)]
mod tests {
    use std::path::PathBuf;

    use super::*;

    fn bundled(id: &str) -> Skill {
        let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
        let robots = drom_core::robot::load_robots(&root.join("robots"));
        drom_core::skill::load_skill(&root.join("skills").join(id), &robots).unwrap()
    }

    #[test]
    fn a_hand_empty_skill_starts_with_the_gripper_its_demonstrations_start_with() {
        assert_eq!(starting_gripper(&bundled("button")), Some(1.0));
        assert_eq!(starting_gripper(&bundled("pick_cube")), Some(-1.0));
        // A skill that starts holding something is never switched.
        assert_eq!(starting_gripper(&bundled("stack_cube")), None);
        assert_eq!(starting_gripper(&bundled("pour_liquid")), None);
    }

    #[test]
    fn a_skill_leaves_the_hand_empty_only_when_its_own_semantics_say_so() {
        // Required and not undone: a button press holds nothing after it.
        assert!(leaves_hand_empty(&bundled("button")));
        // Said by its effects: a stack lets go.
        assert!(leaves_hand_empty(&bundled("stack_cube")));
        // Undone by its effects: a pick holds its object.
        assert!(!leaves_hand_empty(&bundled("pick_cube")));
        assert!(!leaves_hand_empty(&bundled("grab_handle")));
        // No word on the hand: not known to be empty.
        assert!(!leaves_hand_empty(&bundled("stir")));
    }
}
