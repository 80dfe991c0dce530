//! One MuJoCo world: the model, its data, and the arm's controller.

use std::collections::{BTreeMap, HashMap};
use std::sync::Arc;

use drom_plugin_sdk::{
    ExecutionReport, Flow, JointInfo, ObjectState, Observation, PluginError, ResetRequest,
    RobotDescription, RobotState, TimedTrajectory,
};
use mujoco_rs::prelude::*;
use nalgebra::{Matrix3, Rotation3, SMatrix, SVector, UnitQuaternion, Vector3};
use serde_json::json;

use crate::config::Config;

const ARM_JOINTS: usize = 7;
/// Maximum finger separation, m (Franka's gripper).
const GRIPPER_OPEN_M: f64 = 0.08;
/// The servos' damping lags a moving target by kv/kp · q̇; commands lead by as much.
const SERVO_LAG_S: f64 = 0.1;
/// Progress is reported at least this often (simulated seconds).
const PROGRESS_PERIOD_S: f64 = 0.05;
/// After the last sample the arm holds its target this long so the motion settles.
const SETTLE_S: f64 = 0.3;
/// Weight of the joint-centring gradient in IK's null space (per IK call, rad · rad²).
/// Tracking calls IK at every 2 ms physics step, so this adds up to about the centring
/// the host's feasibility check applies per waypoint (0.02, some ten waypoints a
/// second): the arm then keeps the posture that check found trackable. At 0.02 per step
/// it drifted elsewhere and ran into joint 6's stop on paths the host had accepted
/// (grab_handle: 3 of 30 rollouts).
const NULL_SPACE_GAIN: f64 = 0.0005;
/// IK iterations per control step (the target moves little between steps).
const TRACKING_IK_ITERATIONS: usize = 30;
/// IK that ends further than this from a sample stops the execution.
const IK_GIVE_UP_M: f64 = 0.01;
/// Unlisted objects are parked on the floor, out of the robot's reach.
const PARK_X: f64 = -1.2;
const FLOOR_Z: f64 = -0.75;

type Jacobian = SMatrix<f64, 6, ARM_JOINTS>;

#[derive(Debug, Clone)]
struct SimObject {
    id: String,
    kind: String,
    body: usize,
    qpos: usize,
    dof: usize,
    half_height: f64,
}

#[derive(Debug, Clone)]
struct Ids {
    arm_qpos: [usize; ARM_JOINTS],
    arm_dof: [usize; ARM_JOINTS],
    arm_act: [usize; ARM_JOINTS],
    arm_range: [[f64; 2]; ARM_JOINTS],
    gripper_act: usize,
    finger_qpos: [usize; 2],
    finger_dof: [usize; 2],
    fingers: [usize; 2],
    robot_bodies: Vec<usize>,
    table_body: usize,
    tcp: usize,
    home_key: usize,
    objects: Vec<SimObject>,
    drawer_qpos: Option<usize>,
    drawer_interior: Option<usize>,
    /// The cabinet's index among the mocap bodies.
    drawer_mocap: Option<usize>,
    /// Bodies that are neither robot nor objects nor the drawer: table, cabinet, floor.
    environment: Vec<usize>,
}

/// A running simulation.
pub struct Sim {
    config: Config,
    models: HashMap<String, Arc<MjModel>>,
    scene: String,
    data: MjData<Arc<MjModel>>,
    scratch: MjData<Arc<MjModel>>,
    ids: Ids,
    /// Joint targets the servos hold.
    target: [f64; ARM_JOINTS],
    /// Gripper command in [−1, 1].
    gripper: f64,
}

fn load_model(config: &Config, scene: &str) -> Result<Arc<MjModel>, PluginError> {
    let path = config.scenes.get(scene).ok_or_else(|| {
        PluginError::invalid(format!(
            "no scene `{scene}`; scenes: {}",
            config.scenes.keys().cloned().collect::<Vec<_>>().join(", ")
        ))
    })?;
    if !path.is_file() {
        return Err(PluginError::invalid(format!(
            "scene `{scene}`: no file {}",
            path.display()
        )));
    }
    MjModel::from_xml(path).map(Arc::new).map_err(|error| {
        PluginError::failed(format!("scene `{scene}` ({}): {error}", path.display()))
    })
}

fn find(model: &MjModel, kind: MjtObjBase, what: &str, name: &str) -> Result<usize, PluginError> {
    model
        .name_to_id(kind, name)
        .ok_or_else(|| PluginError::invalid(format!("the model has no {what} `{name}`")))
}

fn resolve(model: &MjModel, config: &Config) -> Result<Ids, PluginError> {
    let joint = |name: &str| find(model, MjtObjBase::mjOBJ_JOINT, "joint", name);
    let mut arm_qpos = [0; ARM_JOINTS];
    let mut arm_dof = [0; ARM_JOINTS];
    let mut arm_act = [0; ARM_JOINTS];
    let mut arm_range = [[0.0; 2]; ARM_JOINTS];
    for i in 0..ARM_JOINTS {
        let name = format!("panda_joint{}", i + 1);
        let id = joint(&name)?;
        arm_qpos[i] = model.jnt_qposadr()[id] as usize;
        arm_dof[i] = model.jnt_dofadr()[id] as usize;
        arm_range[i] = model.jnt_range()[id];
        arm_act[i] = find(model, MjtObjBase::mjOBJ_ACTUATOR, "actuator", &name)?;
    }
    let finger_qpos = [
        model.jnt_qposadr()[joint("finger_joint1")?] as usize,
        model.jnt_qposadr()[joint("finger_joint2")?] as usize,
    ];
    let finger_dof = [
        model.jnt_dofadr()[joint("finger_joint1")?] as usize,
        model.jnt_dofadr()[joint("finger_joint2")?] as usize,
    ];
    let fingers = [
        find(model, MjtObjBase::mjOBJ_BODY, "body", "left_finger")?,
        find(model, MjtObjBase::mjOBJ_BODY, "body", "right_finger")?,
    ];
    let base = find(model, MjtObjBase::mjOBJ_BODY, "body", "link0")?;
    // Every body below the robot's base belongs to the robot.
    let parents = model.body_parentid();
    let robot_bodies: Vec<usize> = (0..model.ffi().nbody as usize)
        .filter(|&body| {
            let mut b = body;
            while b != 0 && b != base {
                b = parents[b] as usize;
            }
            b == base
        })
        .collect();
    let mut objects = Vec::new();
    for (kind, spec) in &config.objects {
        for id in &spec.bodies {
            let Some(body) = model.name_to_id(MjtObjBase::mjOBJ_BODY, id) else {
                continue; // Not every scene has every object.
            };
            let free = joint(&format!("{id}_joint"))?;
            objects.push(SimObject {
                id: id.clone(),
                kind: kind.clone(),
                body,
                qpos: model.jnt_qposadr()[free] as usize,
                dof: model.jnt_dofadr()[free] as usize,
                half_height: spec.half_height,
            });
        }
    }
    let drawer_qpos = match &config.drawer {
        Some(drawer) => model
            .name_to_id(MjtObjBase::mjOBJ_JOINT, &drawer.joint)
            .map(|id| model.jnt_qposadr()[id] as usize),
        None => None,
    };
    let drawer_interior = config
        .drawer
        .as_ref()
        .and_then(|d| model.name_to_id(MjtObjBase::mjOBJ_SITE, &d.interior_site));
    let drawer_body = config
        .drawer
        .as_ref()
        .and_then(|d| model.name_to_id(MjtObjBase::mjOBJ_JOINT, &d.joint))
        .map(|joint| model.jnt_bodyid()[joint] as usize);
    let drawer_mocap = config
        .drawer
        .as_ref()
        .and_then(|d| model.name_to_id(MjtObjBase::mjOBJ_BODY, &d.body))
        .and_then(|body| usize::try_from(model.body_mocapid()[body]).ok());
    let environment = (0..model.ffi().nbody as usize)
        .filter(|body| {
            !robot_bodies.contains(body)
                && !objects.iter().any(|o: &SimObject| o.body == *body)
                && Some(*body) != drawer_body
        })
        .collect();
    Ok(Ids {
        arm_qpos,
        arm_dof,
        arm_act,
        arm_range,
        gripper_act: find(model, MjtObjBase::mjOBJ_ACTUATOR, "actuator", "gripper")?,
        finger_qpos,
        finger_dof,
        fingers,
        robot_bodies,
        table_body: model
            .name_to_id(MjtObjBase::mjOBJ_GEOM, "table")
            .map_or(0, |geom| model.geom_bodyid()[geom] as usize),
        tcp: find(model, MjtObjBase::mjOBJ_SITE, "site", "tcp")?,
        home_key: find(
            model,
            MjtObjBase::mjOBJ_KEY,
            "keyframe",
            &config.home_keyframe,
        )?,
        objects,
        drawer_qpos,
        drawer_interior,
        drawer_mocap,
        environment,
    })
}

/// SplitMix64 in [0, 1): restarts must be deterministic, and need no crate.
fn unit_random(state: &mut u64) -> f64 {
    *state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 53) as f64
}

fn yaw_quat(yaw_deg: f64) -> [f64; 4] {
    let half = yaw_deg.to_radians() / 2.0;
    [half.cos(), 0.0, 0.0, half.sin()]
}

/// MuJoCo's `[w, x, y, z]` to nalgebra.
fn quat_wxyz(q: &[f64]) -> UnitQuaternion<f64> {
    UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[0], q[1], q[2], q[3]))
}

fn site_pose(data: &MjData<Arc<MjModel>>, site: usize) -> (Vector3<f64>, UnitQuaternion<f64>) {
    let p = data.site_xpos()[site];
    let m = data.site_xmat()[site];
    let rotation = Matrix3::new(m[0], m[1], m[2], m[3], m[4], m[5], m[6], m[7], m[8]);
    (
        Vector3::new(p[0], p[1], p[2]),
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(rotation)),
    )
}

impl Sim {
    pub fn new(config: Config) -> Result<Sim, PluginError> {
        let scene = config.scene.clone();
        let model = load_model(&config, &scene)?;
        let ids = resolve(&model, &config)?;
        let mut data = MjData::new(Arc::clone(&model));
        let scratch = MjData::new(Arc::clone(&model));
        data.reset_keyframe(ids.home_key)
            .map_err(|error| PluginError::failed(format!("home keyframe: {error}")))?;
        data.forward();
        let mut models = HashMap::new();
        models.insert(scene.clone(), model);
        let mut sim = Sim {
            config,
            models,
            scene,
            data,
            scratch,
            ids,
            target: [0.0; ARM_JOINTS],
            gripper: -1.0,
        };
        sim.hold();
        Ok(sim)
    }

    fn model(&self) -> &MjModel {
        self.data.model()
    }

    pub fn describe(&self) -> RobotDescription {
        let names = (1..=ARM_JOINTS).map(|i| format!("panda_joint{i}"));
        // Franka's published joint speed limits.
        let speeds = [2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61];
        RobotDescription {
            robot: self.config.robot.clone(),
            joints: names
                .zip(self.ids.arm_range)
                .zip(speeds)
                .map(|((name, [lower, upper]), max_velocity)| JointInfo {
                    name,
                    lower,
                    upper,
                    max_velocity,
                })
                .collect(),
            control_rate_hz: 1.0 / self.model().opt().timestep,
            simulated: true,
        }
    }

    fn arm_q(&self) -> [f64; ARM_JOINTS] {
        let qpos = self.data.qpos();
        std::array::from_fn(|i| qpos[self.ids.arm_qpos[i]])
    }

    pub fn robot_state(&self) -> RobotState {
        let (p, q) = site_pose(&self.data, self.ids.tcp);
        let qpos = self.data.qpos();
        let width = qpos[self.ids.finger_qpos[0]] + qpos[self.ids.finger_qpos[1]];
        RobotState {
            tcp: [p.x, p.y, p.z, q.i, q.j, q.k, q.w],
            gripper: (1.0 - 2.0 * width / GRIPPER_OPEN_M).clamp(-1.0, 1.0),
            joints: self.arm_q().to_vec(),
            time_s: self.data.time(),
        }
    }

    /// Holds the arm where it is.
    pub fn hold(&mut self) {
        self.target = self.arm_q();
        self.apply(&self.target.clone(), &[0.0; ARM_JOINTS]);
    }

    fn apply(&mut self, q: &[f64; ARM_JOINTS], qdot: &[f64; ARM_JOINTS]) {
        let ids = self.ids.clone();
        let ctrl = self.data.ctrl_mut();
        for i in 0..ARM_JOINTS {
            ctrl[ids.arm_act[i]] = q[i] + SERVO_LAG_S * qdot[i];
        }
        ctrl[ids.gripper_act] = 0.5 * GRIPPER_OPEN_M * (1.0 - self.gripper);
    }

    /// Damped least squares on the `tcp` site, from `seed`, with the arm's redundancy
    /// spent on staying away from joint limits (a gradient towards mid-range, projected
    /// into the Jacobian's null space). Returns the joints and the remaining position error.
    fn ik(
        &mut self,
        position: &Vector3<f64>,
        orientation: &UnitQuaternion<f64>,
        seed: &[f64; ARM_JOINTS],
        iterations: usize,
        centring_gain: f64,
    ) -> ([f64; ARM_JOINTS], f64) {
        let mut q = *seed;
        let mut error_m = f64::INFINITY;
        for iteration in 0..iterations {
            {
                let qpos = self.scratch.qpos_mut();
                for i in 0..ARM_JOINTS {
                    qpos[self.ids.arm_qpos[i]] = q[i];
                }
            }
            self.scratch.kinematics();
            self.scratch.com_pos();
            let (p, r) = site_pose(&self.scratch, self.ids.tcp);
            let ep = position - p;
            let er = (orientation * r.inverse()).scaled_axis();
            error_m = ep.norm();
            // One null-space step is always taken so the posture keeps drifting from the
            // limits while the task is tracked; after that, stop once converged.
            if iteration > 0 && error_m < 2e-5 && er.norm() < 2e-4 {
                break;
            }
            let (jacp, jacr) = self.scratch.jac_site(true, true, self.ids.tcp);
            let nv = self.model().ffi().nv as usize;
            let jacobian = Jacobian::from_fn(|row, col| {
                let dof = self.ids.arm_dof[col];
                if row < 3 {
                    jacp[row * nv + dof]
                } else {
                    jacr[(row - 3) * nv + dof]
                }
            });
            let error = SVector::<f64, 6>::new(ep.x, ep.y, ep.z, er.x, er.y, er.z);
            let damped = jacobian * jacobian.transpose() + SMatrix::<f64, 6, 6>::identity() * 1e-4;
            let Some(inverse) = damped.try_inverse() else {
                break;
            };
            let pseudo = jacobian.transpose() * inverse;
            let task = pseudo * error;
            let centring = SVector::<f64, ARM_JOINTS>::from_fn(|i, _| {
                let [lo, hi] = self.ids.arm_range[i];
                let span = hi - lo;
                // Grows steeply near a limit, small in the middle third.
                centring_gain * (0.5 * (lo + hi) - q[i]) / (span * span)
            });
            let null =
                (SMatrix::<f64, ARM_JOINTS, ARM_JOINTS>::identity() - pseudo * jacobian) * centring;
            let step = task + null;
            let scale = (0.3 / step.amax().max(1e-12)).min(1.0);
            for i in 0..ARM_JOINTS {
                let [lo, hi] = self.ids.arm_range[i];
                q[i] = (q[i] + scale * step[i]).clamp(lo, hi);
            }
        }
        (q, error_m)
    }

    pub fn execute(
        &mut self,
        trajectory: &TimedTrajectory,
        progress: &mut dyn FnMut(f64) -> Flow,
    ) -> Result<ExecutionReport, PluginError> {
        let dt = self.model().opt().timestep;
        let duration = trajectory.duration_s();
        let steps = (duration / dt).ceil() as usize;
        let progress_every = ((PROGRESS_PERIOD_S / dt).round() as usize).max(1);
        let mut max_error: f64 = 0.0;
        let mut collisions: Vec<String> = Vec::new();
        let mut commanded = self.target;
        let start_time = self.data.time();
        if progress(0.0) == Flow::Cancel {
            return Err(PluginError::cancelled(
                "cancelled before the motion started",
            ));
        }
        for step in 1..=steps {
            let t = (step as f64 * dt).min(duration);
            let sample = trajectory.at(t);
            let position = Vector3::new(sample[1], sample[2], sample[3]);
            let orientation = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                sample[7], sample[4], sample[5], sample[6],
            ));
            let (q, ik_error) = self.ik(
                &position,
                &orientation,
                &commanded,
                TRACKING_IK_ITERATIONS,
                NULL_SPACE_GAIN,
            );
            if ik_error > IK_GIVE_UP_M {
                self.hold();
                return Err(PluginError::failed(format!(
                    "unreachable at t = {t:.2} s: the closest joint configuration is {:.1} mm from ({:.3}, {:.3}, {:.3})",
                    ik_error * 1e3,
                    position.x,
                    position.y,
                    position.z
                )));
            }
            let qdot: [f64; ARM_JOINTS] = std::array::from_fn(|i| (q[i] - commanded[i]) / dt);
            commanded = q;
            self.gripper = sample[8];
            self.apply(&q, &qdot);
            self.data.step();
            let (reached, _) = site_pose(&self.data, self.ids.tcp);
            max_error = max_error.max((reached - position).norm());
            for hit in self.robot_hits() {
                if !collisions.contains(&hit) {
                    collisions.push(hit);
                }
            }
            if step % progress_every == 0 && progress(t / duration) == Flow::Cancel {
                self.hold();
                return Err(PluginError::cancelled(format!(
                    "cancelled at {t:.2} s of {duration:.2} s"
                )));
            }
        }
        self.target = commanded;
        self.apply(&commanded, &[0.0; ARM_JOINTS]);
        self.advance(SETTLE_S);
        progress(1.0);
        Ok(ExecutionReport {
            duration_s: self.data.time() - start_time,
            max_tracking_error_m: max_error,
            end: self.robot_state(),
            collisions,
        })
    }

    /// Steps the world for `seconds` with the current commands.
    fn advance(&mut self, seconds: f64) {
        let dt = self.model().opt().timestep;
        for _ in 0..(seconds / dt).round() as usize {
            self.data.step();
        }
        self.data.forward();
    }

    pub fn reset(&mut self, request: &ResetRequest) -> Result<(), PluginError> {
        if request.scene != self.scene {
            let model = match self.models.get(&request.scene) {
                Some(model) => Arc::clone(model),
                None => {
                    let model = load_model(&self.config, &request.scene)?;
                    self.models
                        .insert(request.scene.clone(), Arc::clone(&model));
                    model
                }
            };
            let ids = resolve(&model, &self.config)?;
            self.data = MjData::new(Arc::clone(&model));
            self.scratch = MjData::new(model);
            self.ids = ids;
            self.scene = request.scene.clone();
        }
        // Check the whole request before changing anything.
        let known: BTreeMap<&str, &SimObject> = self
            .ids
            .objects
            .iter()
            .map(|o| (o.id.as_str(), o))
            .collect();
        let drawer_id = self.config.drawer.as_ref().map(|d| d.id.as_str());
        for object in &request.objects {
            if Some(object.id.as_str()) == drawer_id {
                continue;
            }
            match known.get(object.id.as_str()) {
                None => {
                    return Err(PluginError::invalid(format!(
                        "scene `{}` has no object `{}`; it has: {}",
                        self.scene,
                        object.id,
                        known.keys().copied().collect::<Vec<_>>().join(", ")
                    )));
                }
                Some(sim) if sim.kind != object.kind => {
                    return Err(PluginError::invalid(format!(
                        "`{}` is a {} in scene `{}`, not a {}",
                        object.id, sim.kind, self.scene, object.kind
                    )));
                }
                Some(_) => {}
            }
            if object.pose.iter().any(|v| !v.is_finite()) {
                return Err(PluginError::invalid(format!(
                    "`{}`: pose is not finite",
                    object.id
                )));
            }
        }
        for name in request.joints.keys() {
            if self.config.drawer.as_ref().map(|d| &d.joint) != Some(name)
                || self.ids.drawer_qpos.is_none()
            {
                return Err(PluginError::invalid(format!(
                    "scene `{}` has no settable joint `{name}`",
                    self.scene
                )));
            }
        }
        if let Some(held) = &request.held
            && !request.objects.iter().any(|o| &o.id == held)
        {
            return Err(PluginError::invalid(format!(
                "`held` names `{held}`, which is not among the request's objects"
            )));
        }

        self.data
            .reset_keyframe(self.ids.home_key)
            .map_err(|error| PluginError::failed(format!("home keyframe: {error}")))?;
        let objects = self.ids.objects.clone();
        let mut parked = 0;
        for sim in &objects {
            let placed = request.objects.iter().find(|o| o.id == sim.id);
            let (position, quat) = match placed {
                Some(object) => {
                    let [x, y, z, yaw] = object.pose;
                    ([x, y, z + sim.half_height], yaw_quat(yaw))
                }
                None => {
                    parked += 1;
                    (
                        [PARK_X, 0.15 * parked as f64, FLOOR_Z + sim.half_height],
                        yaw_quat(0.0),
                    )
                }
            };
            let qpos = self.data.qpos_mut();
            qpos[sim.qpos..sim.qpos + 3].copy_from_slice(&position);
            qpos[sim.qpos + 3..sim.qpos + 7].copy_from_slice(&quat);
            self.data.qvel_mut()[sim.dof..sim.dof + 6].fill(0.0);
        }
        if let (Some(mocap), Some(drawer)) = (self.ids.drawer_mocap, &self.config.drawer) {
            let [x, y, z, yaw] = request
                .objects
                .iter()
                .find(|o| o.id == drawer.id)
                .map_or(drawer.pose, |o| o.pose);
            self.data.mocap_pos_mut()[mocap] = [x, y, z];
            self.data.mocap_quat_mut()[mocap] = yaw_quat(yaw);
        }
        if let Some(adr) = self.ids.drawer_qpos {
            let opening = self
                .config
                .drawer
                .as_ref()
                .and_then(|d| request.joints.get(&d.joint))
                .copied()
                .unwrap_or(0.0);
            self.data.qpos_mut()[adr] = opening;
        }
        self.gripper = request.gripper.unwrap_or(-1.0).clamp(-1.0, 1.0);
        self.data.forward();
        if let Some(tcp) = request.tcp {
            let position = Vector3::new(tcp[0], tcp[1], tcp[2]);
            let orientation = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                tcp[6], tcp[3], tcp[4], tcp[5],
            ));
            // A start far from home: many more iterations than a control step needs, and
            // restarts from seeded random configurations where the home branch fails.
            let mut rng = request.seed ^ 0x9e37_79b9_7f4a_7c15;
            let (mut q, mut error) = self.ik(&position, &orientation, &self.arm_q(), 500, 0.0);
            for _ in 0..30 {
                if error <= 1e-3 {
                    break;
                }
                let seed: [f64; ARM_JOINTS] = std::array::from_fn(|i| {
                    let [lo, hi] = self.ids.arm_range[i];
                    lo + unit_random(&mut rng) * (hi - lo)
                });
                (q, error) = self.ik(&position, &orientation, &seed, 500, 0.0);
            }
            if error > 1e-3 {
                return Err(PluginError::invalid(format!(
                    "start pose ({:.3}, {:.3}, {:.3}) is unreachable ({:.1} mm off)",
                    tcp[0],
                    tcp[1],
                    tcp[2],
                    error * 1e3
                )));
            }
            let arm_qpos = self.ids.arm_qpos;
            let qpos = self.data.qpos_mut();
            for (adr, value) in arm_qpos.iter().zip(q) {
                qpos[*adr] = value;
            }
            self.data.forward();
        }
        if let Some(held) = &request.held
            && let Some(sim) = objects.iter().find(|o| &o.id == held)
        {
            // The object between the pads, its faces square to the fingers.
            let (p, r) = site_pose(&self.data, self.ids.tcp);
            let (_, _, yaw) = r.euler_angles();
            let q = yaw_quat(yaw.to_degrees());
            let qpos = self.data.qpos_mut();
            qpos[sim.qpos..sim.qpos + 3].copy_from_slice(&[p.x, p.y, p.z]);
            qpos[sim.qpos + 3..sim.qpos + 7].copy_from_slice(&q);
            for finger in self.ids.finger_qpos {
                qpos[finger] = sim.half_height;
            }
            self.gripper = 1.0;
        }
        self.hold();
        // Let contacts settle and a closing gripper finish closing (on a handle, a held
        // object or nothing) before anything is measured.
        self.advance(0.2);
        for _ in 0..30 {
            let qvel = self.data.qvel();
            let moving = self
                .ids
                .finger_dof
                .iter()
                .any(|&dof| qvel[dof].abs() > 1e-3);
            if !moving {
                break;
            }
            self.advance(0.05);
        }
        self.hold();
        Ok(())
    }

    pub fn observe(&self) -> Observation {
        let mut objects: Vec<ObjectState> = self
            .ids
            .objects
            .iter()
            .filter(|sim| self.data.xpos()[sim.body][0] > PARK_X + 0.2)
            .map(|sim| {
                let p = self.data.xpos()[sim.body];
                let q = quat_wxyz(&self.data.xquat()[sim.body]);
                let x_axis = q * Vector3::x();
                ObjectState {
                    id: sim.id.clone(),
                    kind: sim.kind.clone(),
                    pose: [
                        p[0],
                        p[1],
                        p[2] - sim.half_height,
                        x_axis.y.atan2(x_axis.x).to_degrees(),
                    ],
                }
            })
            .collect();
        if let Some(drawer) = &self.config.drawer
            && self.ids.drawer_qpos.is_some()
        {
            let pose = match self.ids.drawer_mocap {
                Some(mocap) => {
                    let p = self.data.mocap_pos()[mocap];
                    let q = quat_wxyz(&self.data.mocap_quat()[mocap]);
                    let x_axis = q * Vector3::x();
                    [p[0], p[1], p[2], x_axis.y.atan2(x_axis.x).to_degrees()]
                }
                None => drawer.pose,
            };
            objects.push(ObjectState {
                id: drawer.id.clone(),
                kind: "drawer".to_string(),
                pose,
            });
        }
        Observation {
            objects,
            time_s: self.data.time(),
        }
    }

    /// Bodies each object touches (by body name), from the current contacts.
    fn touching(&self) -> BTreeMap<usize, Vec<usize>> {
        let model = self.model();
        let geom_body = model.geom_bodyid();
        let mut touching: BTreeMap<usize, Vec<usize>> = BTreeMap::new();
        for contact in self.data.contact() {
            let a = geom_body[contact.geom[0] as usize] as usize;
            let b = geom_body[contact.geom[1] as usize] as usize;
            touching.entry(a).or_default().push(b);
            touching.entry(b).or_default().push(a);
        }
        touching
    }

    /// Names of environment bodies a robot link other than the fingers touches now.
    fn robot_hits(&self) -> Vec<String> {
        let model = self.model();
        let geom_body = model.geom_bodyid();
        let mut hits = Vec::new();
        for contact in self.data.contact() {
            let a = geom_body[contact.geom[0] as usize] as usize;
            let b = geom_body[contact.geom[1] as usize] as usize;
            for (link, other) in [(a, b), (b, a)] {
                let is_link =
                    self.ids.robot_bodies.contains(&link) && !self.ids.fingers.contains(&link);
                if is_link && self.ids.environment.contains(&other) {
                    let name = self.label(other);
                    if !hits.contains(&name) {
                        hits.push(name);
                    }
                }
            }
        }
        hits
    }

    /// How snapshots and reports name a body: an object by its id, the table's body as
    /// `table`, anything else by its MJCF name.
    fn label(&self, body: usize) -> String {
        if let Some(object) = self.ids.objects.iter().find(|o| o.body == body) {
            return object.id.clone();
        }
        if body == self.ids.table_body {
            return "table".to_string();
        }
        self.model()
            .id_to_name(MjtObjBase::mjOBJ_BODY, body)
            .map_or_else(|| format!("body{body}"), str::to_string)
    }

    fn snapshot(&self) -> serde_json::Value {
        let touching = self.touching();
        let mut objects = serde_json::Map::new();
        let mut holding = Vec::new();
        for sim in &self.ids.objects {
            let p = self.data.xpos()[sim.body];
            let q = quat_wxyz(&self.data.xquat()[sim.body]);
            let up = (0..3)
                .map(|axis| (q * Vector3::ith(axis, 1.0)).z.abs())
                .fold(0.0, f64::max)
                .min(1.0);
            let v = &self.data.qvel()[sim.dof..sim.dof + 3];
            let speed = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            let x_axis = q * Vector3::x();
            let contacts: Vec<usize> = touching.get(&sim.body).cloned().unwrap_or_default();
            let by_fingers = self.ids.fingers.iter().all(|f| contacts.contains(f));
            if by_fingers {
                holding.push(sim.id.clone());
            }
            let names: Vec<String> = contacts.iter().map(|&body| self.label(body)).collect();
            objects.insert(
                sim.id.clone(),
                json!({
                    "type": sim.kind,
                    "x": p[0], "y": p[1], "z": p[2] - sim.half_height,
                    "centre_z": p[2],
                    "yaw_deg": x_axis.y.atan2(x_axis.x).to_degrees(),
                    "tilt_deg": up.acos().to_degrees(),
                    "speed_m_s": speed,
                    "touching": names,
                }),
            );
        }
        let qpos = self.data.qpos();
        let width = qpos[self.ids.finger_qpos[0]] + qpos[self.ids.finger_qpos[1]];
        let robot_hits_table = self.ids.robot_bodies.iter().any(|body| {
            touching
                .get(body)
                .is_some_and(|c| c.contains(&self.ids.table_body))
        });
        let mut joints = serde_json::Map::new();
        let mut drawer_state = serde_json::Value::Null;
        if let (Some(drawer), Some(adr)) = (&self.config.drawer, self.ids.drawer_qpos) {
            joints.insert(drawer.joint.clone(), json!(qpos[adr]));
            if let Some(site) = self.ids.drawer_interior {
                let (centre, rotation) = site_pose(&self.data, site);
                // The interior box in the world: its centre and axes, for inside-tests.
                let axes: Vec<[f64; 3]> = (0..3)
                    .map(|i| {
                        let a = rotation * Vector3::ith(i, 1.0);
                        [a.x, a.y, a.z]
                    })
                    .collect();
                let inside: Vec<String> = self
                    .ids
                    .objects
                    .iter()
                    .filter(|sim| {
                        let p = self.data.xpos()[sim.body];
                        let d = Vector3::new(p[0], p[1], p[2]) - centre;
                        (0..3).all(|i| {
                            (rotation * Vector3::ith(i, 1.0)).dot(&d).abs()
                                <= drawer.interior_half_size[i]
                        })
                    })
                    .map(|sim| sim.id.clone())
                    .collect();
                drawer_state = json!({
                    "opening_m": qpos[adr],
                    "interior_centre": [centre.x, centre.y, centre.z],
                    "interior_axes": axes,
                    "interior_half_size": drawer.interior_half_size,
                    "inside": inside,
                });
            }
        }
        // Every body both fingers touch, objects by id, others by body name.
        let finger_contacts: Vec<Vec<usize>> = self
            .ids
            .fingers
            .iter()
            .map(|f| touching.get(f).cloned().unwrap_or_default())
            .collect();
        let mut grasped: Vec<String> = finger_contacts[0]
            .iter()
            .filter(|body| finger_contacts[1].contains(body))
            .map(|&body| self.label(body))
            .collect();
        grasped.sort();
        grasped.dedup();
        let (p, _) = site_pose(&self.data, self.ids.tcp);
        json!({
            "time_s": self.data.time(),
            "scene": self.scene,
            "objects": objects,
            "gripper": {"width_m": width, "command": self.gripper, "holding": holding, "grasped": grasped},
            "drawer": drawer_state,
            "tcp": [p.x, p.y, p.z],
            "joints": joints,
            "robot_touches_table": robot_hits_table,
        })
    }

    /// `{"render": {"path": "frame.png", "camera": "overview", "width": 640, "height":
    /// 480}}`: an offscreen picture of the world now.
    fn render(&mut self, request: &serde_json::Value) -> Result<serde_json::Value, PluginError> {
        let path = request["path"]
            .as_str()
            .ok_or_else(|| PluginError::invalid("`render.path`: expected a file name"))?;
        let camera_name = request["camera"].as_str().unwrap_or("overview");
        let size = |key: &str, default: u64| {
            request[key].as_u64().unwrap_or(default).clamp(16, 4096) as u32
        };
        let (width, height) = (size("width", 640), size("height", 480));
        let camera = self
            .model()
            .name_to_id(MjtObjBase::mjOBJ_CAMERA, camera_name)
            .ok_or_else(|| {
                PluginError::invalid(format!("the scene has no camera `{camera_name}`"))
            })?;
        // The renderer holds a GL context, which may not move between threads, so it is
        // made for each frame rather than kept in the (shared) world.
        let mut renderer = mujoco_rs::renderer::MjRenderer::builder()
            .width(width)
            .height(height)
            .rgb(true)
            .depth(false)
            .camera(MjvCamera::new_fixed(camera))
            .build(self.data.model())
            .map_err(|error| {
                PluginError::failed(format!(
                    "offscreen rendering is unavailable ({error}); it needs EGL (Debian: libegl1 libegl-mesa0 libgl1-mesa-dri)"
                ))
            })?;
        renderer
            .sync_data(&mut self.data)
            .and_then(|()| renderer.render())
            .and_then(|()| renderer.save_rgb(path))
            .map_err(|error| PluginError::failed(format!("rendering {path}: {error}")))?;
        Ok(json!({"path": path, "width": width, "height": height}))
    }

    /// `{"snapshot": true}`: the world's state; `{"wait_s": s}`: hold still for `s`
    /// simulated seconds, then the snapshot.
    pub fn query(
        &mut self,
        question: &serde_json::Value,
    ) -> Result<serde_json::Value, PluginError> {
        if let Some(seconds) = question.get("wait_s") {
            let seconds = seconds
                .as_f64()
                .filter(|s| s.is_finite() && (0.0..=60.0).contains(s))
                .ok_or_else(|| {
                    PluginError::invalid("`wait_s` must be a number of seconds in [0, 60]")
                })?;
            self.advance(seconds);
            return Ok(self.snapshot());
        }
        if question.get("snapshot").is_some() {
            return Ok(self.snapshot());
        }
        if let Some(render) = question.get("render") {
            return self.render(render);
        }
        if question.get("inventory").is_some() {
            let mut by_type: BTreeMap<&str, Vec<&str>> = BTreeMap::new();
            for sim in &self.ids.objects {
                by_type.entry(&sim.kind).or_default().push(&sim.id);
            }
            if let Some(drawer) = &self.config.drawer
                && self.ids.drawer_qpos.is_some()
            {
                by_type.entry("drawer").or_default().push(&drawer.id);
            }
            // Where each type rests in this scene (bottom on the table; the drawer at its
            // cabinet's height): a rollout cannot place them elsewhere without a support.
            let mut resting_z: BTreeMap<&str, f64> = BTreeMap::new();
            for sim in &self.ids.objects {
                resting_z.insert(&sim.kind, 0.0);
            }
            if let Some(drawer) = &self.config.drawer
                && self.ids.drawer_qpos.is_some()
            {
                resting_z.insert("drawer", drawer.pose[2]);
            }
            return Ok(json!({"scene": self.scene, "objects": by_type, "resting_z": resting_z}));
        }
        Err(PluginError::invalid(format!(
            "unknown query {question}; ask {{\"snapshot\": true}}, {{\"inventory\": true}} or {{\"wait_s\": seconds}}"
        )))
    }
}
